//! Finding 3 of crates/saturate/README.md: why the bounded variants are
//! certified as a sampled-data loop. From a near-singular start
//! (tan zeta0 = 100, a sample of the certification's shell-100 stratum) the
//! saturated variant's continuous-time closed loop cannot be integrated: each
//! method exhausts its step budget within 0.07 s, because the filter follows
//! the nominal law's enormous gains on a thin boundary layer (the closed-loop
//! Jacobian printed below). The same controller sampled at 1 kHz (held input)
//! converges.
//!
//! `cargo run --release -p nh3d-certify --example continuous_vs_sampled [STEPS]`
//! (STEPS: step budget of the continuous-time runs, default 50000).

use std::time::Instant;

use nh3d_certify::{Bounds, Controller, Variant, DEFAULT_CONTROL_RATE};
use nh3d_generated::{lyapunov, open_loop_field, Gains, Spherical};
use nh3d_sim::{simulate_zoh, solve, Direction, Event, Grid, Method, Options};

const IC: [f64; 5] = [
    4.944017387961316,
    2.3026176938800846,
    0.14326308994704062,
    1.5607966601082315,
    -1.4935559152759579,
];

fn sph(y: &[f64; 5]) -> Spherical {
    Spherical::from_array(*y)
}

fn main() {
    let steps: u64 = match std::env::args().nth(1).map(|a| a.parse()) {
        None => 50_000,
        Some(Ok(n)) if n >= 100 => n,
        Some(_) => {
            eprintln!("usage: continuous_vs_sampled [STEPS >= 100]");
            std::process::exit(2);
        }
    };
    let g = Gains::PAPER;
    let variant = match Variant::saturated(Bounds::DEFAULT, None) {
        Ok(v) => v,
        Err(e) => {
            eprintln!("variant: {e}");
            std::process::exit(1);
        }
    };
    println!(
        "start sph:{},{},{},{},{} (tan zeta0 = {:.1}), saturated, v in [0,1], |q|,|r| <= 1",
        IC[0],
        IC[1],
        IC[2],
        IC[3],
        IC[4],
        IC[3].tan()
    );
    for method in [Method::Dopri5, Method::Auto, Method::Rodas4] {
        let Ok(mut ctl) = Controller::new(&variant) else {
            return;
        };
        let field = |_t: f64, y: &[f64; 5]| ctl.field(&sph(y), &g);
        let opts = Options {
            rtol: 1e-6,
            atol: 1e-9,
            max_steps: steps,
            method,
            ..Options::default()
        };
        let t0 = Instant::now();
        let Ok(grid) = Grid::new(0.0, 60.0, 1.0) else {
            return;
        };
        let res = solve(field, IC, grid, &opts, &mut []);
        let wall = t0.elapsed().as_secs_f64();
        match res {
            Ok(s) => println!(
                "continuous {method:?}: reached t = 60 ({:?}), {wall:.2} s",
                s.stats
            ),
            Err(e) => println!("continuous {method:?}, {steps} steps: {e} ({wall:.2} s)"),
        }
    }
    // Where the continuous-time runs stall: integrate to t = 0.05 s (reachable)
    // and look at the closed-loop Jacobian there.
    if let Ok(mut ctl) = Controller::new(&variant) {
        let field = |_t: f64, y: &[f64; 5]| ctl.field(&sph(y), &g);
        let opts = Options {
            rtol: 1e-6,
            atol: 1e-9,
            max_steps: 10_000_000,
            method: Method::Rodas4,
            ..Options::default()
        };
        if let Ok(grid) = Grid::new(0.0, 0.05, 0.05) {
            if let Ok(s) = solve(field, IC, grid, &opts, &mut []) {
                if let Some((_, x)) = s.samples.last() {
                    jacobian_report(&variant, x, &g);
                }
            }
        }
    }
    // The same controller as flown: sampled at 1 kHz, input held.
    let held = variant.for_sampled_data(DEFAULT_CONTROL_RATE);
    let Ok(mut ctl) = Controller::new(&held) else {
        return;
    };
    let period = 1.0 / DEFAULT_CONTROL_RATE;
    let plant =
        |_t: f64, y: &[f64; 5], u: &[f64; 3]| open_loop_field(&sph(y), *u).unwrap_or([f64::NAN; 5]);
    let controller = |_t: f64, y: &[f64; 5]| ctl.input(&sph(y), &g);
    let mut events =
        [
            Event::terminal(|_t, y: &[f64; 5]| lyapunov(&sph(y), &g).unwrap_or(f64::NAN) - 1e-6)
                .with_direction(Direction::Falling),
        ];
    let t0 = Instant::now();
    let Ok(grid) = Grid::new(0.0, 60.0, period) else {
        return;
    };
    let opts = Options {
        rtol: 1e-6,
        atol: 1e-9,
        max_steps: 10_000_000,
        ..Options::default()
    };
    match simulate_zoh(plant, controller, IC, grid, &opts, &mut events) {
        Ok(sol) => {
            let wall = t0.elapsed().as_secs_f64();
            match &sol.terminal {
                Some(h) => println!(
                    "sampled at {DEFAULT_CONTROL_RATE} Hz: V <= 1e-6 at t = {:.2} s ({wall:.2} s wall, {} plant evaluations)",
                    h.t, sol.stats.field_evals
                ),
                None => println!("sampled at {DEFAULT_CONTROL_RATE} Hz: V <= 1e-6 not reached by t = 60 ({wall:.2} s wall)"),
            }
        }
        Err(e) => println!("sampled at {DEFAULT_CONTROL_RATE} Hz: {e}"),
    }
}

/// Largest |eigenvalue| of the finite-difference Jacobian of the
/// continuous-time closed loop at `x`.
fn jacobian_report(variant: &Variant, x: &[f64; 5], g: &Gains) {
    let Ok(mut ctl) = Controller::new(variant) else {
        return;
    };
    let mut j = nalgebra::Matrix5::<f64>::zeros();
    for k in 0..5 {
        let h = 1e-7 * (1.0 + x[k].abs());
        let (mut xp, mut xm) = (*x, *x);
        xp[k] += h;
        xm[k] -= h;
        let (Ok(fp), Ok(fm)) = (ctl.field(&sph(&xp), g), ctl.field(&sph(&xm), g)) else {
            return;
        };
        for i in 0..5 {
            j[(i, k)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    let stiff = j
        .complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max);
    println!(
        "continuous-time closed loop at t = 0.05 s: largest |eigenvalue| of df/dx = {stiff:.3e} 1/s, d(gamma')/d(gamma) = {:.3e}",
        j[(2, 2)]
    );
}
