//! Cost of integrating the nominal closed loop from near-singular starts
//! (tan zeta0 = 10, 100, 1000) with each integrator of nh3d-sim.
//! `cargo run --release -p nh3d-bench --example near_singular`

use std::time::Instant;

use nh3d_generated::{closed_loop_field, lyapunov, Gains, Spherical};
use nh3d_sim::{fallible, solve, Grid, Method, Options};

fn main() {
    let g = Gains::PAPER;
    for tan_z0 in [10.0f64, 100.0, 1000.0] {
        let y0 = [1.0, 0.7, -0.4, tan_z0.atan(), 0.3];
        let v0 = lyapunov(&Spherical::from_array(y0), &g).unwrap();
        for (name, method) in [
            ("DOP853", Method::Dop853),
            ("Rodas4", Method::Rodas4),
            ("Auto", Method::Auto),
        ] {
            let opts = Options {
                method,
                max_steps: 200_000,
                ..Options::with_tolerances(1e-9, 1e-12)
            };
            let field =
                fallible(|_t, y: &[f64; 5]| closed_loop_field(&Spherical::from_array(*y), &g));
            let t0 = Instant::now();
            let res = solve(
                field,
                y0,
                Grid::new(0.0, 30.0, 30.0).unwrap(),
                &opts,
                &mut [],
            );
            let dt = t0.elapsed().as_secs_f64() * 1e3;
            match res {
                Ok(sol) => {
                    let (_, y) = *sol.samples.last().unwrap();
                    let v = lyapunov(&Spherical::from_array(y), &g).unwrap();
                    println!(
                        "tan zeta0 {tan_z0:>6}: {name:<7} {dt:>9.1} ms, {:>7} steps, {:>8} evals, V(30)/V(0) = {:.3e}, switch at {:?}",
                        sol.stats.accepted_steps, sol.stats.field_evals, v / v0, sol.stats.stiff_switch_t
                    );
                }
                Err(e) => println!("tan zeta0 {tan_z0:>6}: {name:<7} {dt:>9.1} ms, failed: {e}"),
            }
        }
    }
}
