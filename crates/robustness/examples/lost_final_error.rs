//! How the saturated variant loses its final error under 1 mm / 1 mrad
//! noise at 100 Hz: three of the study's runs that reach 1 cm and end
//! outside it, |p| and V of the true state once a second from t = 9 s.
//!
//! `cargo run --release -p nh3d-robustness --example lost_final_error`

use nh3d_robustness::{run, Group, Kind, RunSpec};

fn main() {
    // (initial condition, seed): runs.csv of the full study lists them with
    // final |p| > 1e-2 m.
    for (ic, seed) in [(0usize, 20u64), (1, 34), (1, 1)] {
        let spec = RunSpec {
            group: Group::Noise,
            kind: Kind::Saturated,
            ic,
            rate_hz: Some(100.0),
            sigma_pos: 1e-3,
            sigma_ang: 1e-3,
            seed,
            delay: 0,
            t_end: 30.0,
        };
        let r = run(&spec);
        println!(
            "IC {} seed {seed}: first within 1 cm at {:?} s, final |p| {:.3e} m",
            ic + 1,
            r.metrics.t_reach,
            r.metrics.final_p
        );
        let mut next = 9.0;
        for &(t, p, v) in &r.trace {
            if t >= next - 1e-9 {
                println!("  t {t:5.2} s  |p| {p:.3e} m  V {v:.3e}");
                next += 1.0;
            }
        }
    }
}
