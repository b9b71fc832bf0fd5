//! Measures the certification throughput:
//! `cargo run --release -p nh3d-certify --example timing -- [samples]`.
//!
//! Prints samples/s, the median field evaluations per trajectory and the
//! verdict counts for the default configuration (10 000 samples unless
//! given on the command line).

use nh3d_certify::{run, Config};

fn main() {
    let samples = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000);
    let cfg = Config {
        samples,
        ..Config::default()
    };
    match run(&cfg, &|_| {}) {
        Ok(nh3d_certify::Certification { summary: s, timing }) => {
            println!(
                "{} samples in {:.3} s on {} threads: {:.0} samples/s (tolerance study {:.3} s extra)",
                s.samples, timing.wall_s, timing.threads, timing.samples_per_s, timing.tolerance_study_s
            );
            println!(
                "field evaluations: median {} per trajectory, total {}",
                s.median_field_evals, s.total_field_evals
            );
            println!(
                "bound violations {:?}, barrier violations {}, failures {}, converged {}/{}, reached stop {}",
                s.bound_violations, s.barrier_violations, s.failures, s.converged, s.samples, s.reached_stop
            );
            println!(
                "max bound ratio {:.9?}, K estimate {:.4?} (sample {:?}), tolerance study max |dratio| {:e}, max |dK| {:e}",
                s.max_bound_ratio, s.k_estimate, s.k_estimate_index, s.tolerance_study.max_abs_diff, s.tolerance_study.max_k_diff
            );
            let mut reasons = std::collections::BTreeMap::<String, usize>::new();
            for r in &s.records {
                if let Some(f) = &r.failure {
                    *reasons.entry(f.reason.to_string()).or_default() += 1;
                }
            }
            println!("failure reasons: {reasons:?}");
            for st in &s.strata {
                println!(
                    "  {:<15} n={:<5} fail={} bv={:?} conv={} stop={} settled={} med_settle={:?} max_ratio={:.6?} K={:.3?} peak v={:.3e} q={:.3e} r={:.3e} med_evals={} max_evals={}",
                    st.stratum.name(), st.count, st.failures, st.bound_violations, st.converged, st.reached_stop, st.settled,
                    st.median_settle.map(|t| (t * 100.0).round() / 100.0), st.max_bound_ratio, st.max_k, st.peak_v, st.peak_q, st.peak_r,
                    st.median_field_evals, st.max_field_evals
                );
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
