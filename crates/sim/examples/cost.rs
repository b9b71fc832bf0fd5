//! Measures accuracy and cost of the integrators (DOPRI5, DOP853 on
//! closed-form problems; RODAS, Auto and DOP853 on stiff ones); the numbers in the crate README come from
//! `cargo run --release -p nh3d-sim --example cost`.

use nh3d_sim::{infallible, simulate_zoh, solve, Grid, Method, Options, Stats};
use std::convert::Infallible;
use std::f64::consts::PI;
use std::time::Instant;

fn time_it<T>(reps: u32, mut f: impl FnMut() -> T) -> (T, f64) {
    let mut out = f();
    let start = Instant::now();
    for _ in 0..reps {
        out = std::hint::black_box(f());
    }
    (out, start.elapsed().as_secs_f64() / f64::from(reps))
}

fn row(name: &str, method: Method, rtol: f64, err: f64, s: Stats, secs: f64) {
    let m = match method {
        Method::Dopri5 => "DOPRI5",
        Method::Dop853 => "DOP853",
        Method::Rodas4 => "RODAS",
        Method::Radau5 => "Radau5",
        Method::Auto => "Auto",
        Method::AutoRadau5 => "AutoRadau5",
    };
    println!(
        "| {name} | {m} | {rtol:.0e} | {err:.1e} | {} | {} | {} | {:.1} |",
        s.accepted_steps,
        s.rejected_steps,
        s.field_evals,
        secs * 1e6
    );
}

/// A 5-dimensional linear test problem with closed-form solution: a damped
/// rotation (rate 1, damping 0.1), an undamped rotation at rate 3, and a
/// decay at rate 0.5.
fn linear5(_t: f64, y: &[f64; 5]) -> [f64; 5] {
    [
        -0.1 * y[0] + y[1],
        -y[0] - 0.1 * y[1],
        3.0 * y[3],
        -3.0 * y[2],
        -0.5 * y[4],
    ]
}

fn linear5_exact(t: f64) -> [f64; 5] {
    let d = (-0.1 * t).exp();
    [
        d * t.cos(),
        -d * t.sin(),
        (3.0 * t).cos(),
        -(3.0 * t).sin(),
        (-0.5 * t).exp(),
    ]
}

fn main() {
    println!(
        "| problem | method | rtol | max error | accepted | rejected | field evals | time (us) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for method in [Method::Dopri5, Method::Dop853] {
        run_all(method);
    }
    stiff();
}

fn robertson(_t: f64, y: &[f64; 3]) -> [f64; 3] {
    let r1 = 0.04 * y[0];
    let r2 = 1e4 * y[1] * y[2];
    let r3 = 3e7 * y[1] * y[1];
    [-r1 + r2, r1 - r2 - r3, r3]
}

fn vdp1000(_t: f64, y: &[f64; 2]) -> [f64; 2] {
    [y[1], 1000.0 * (1.0 - y[0] * y[0]) * y[1] - y[0]]
}

/// Stiff problems: Robertson to t = 1e11 (max relative error against the
/// IVP test set reference), Van der Pol mu = 1000 over one period (1614 s).
fn stiff() {
    let r11 = [
        0.2083340149701255e-7,
        0.8333360770334713e-13,
        0.999_999_979_166_505,
    ];
    for method in [
        Method::Rodas4,
        Method::Auto,
        Method::Radau5,
        Method::AutoRadau5,
    ] {
        let opts = Options {
            method,
            ..Options::with_tolerances(1e-6, 1e-20)
        };
        let (sol, secs) = time_it(20, || {
            solve(
                infallible(robertson),
                [1.0, 0.0, 0.0],
                Grid::new(0.0, 1e11, 1e11).unwrap(),
                &opts,
                &mut [],
            )
            .unwrap()
        });
        let y = sol.last().1;
        let err = (0..3)
            .map(|i| ((y[i] - r11[i]) / r11[i]).abs())
            .fold(0.0, f64::max);
        row(
            "Robertson to 1e11 (rel. error), atol 1e-20",
            method,
            1e-6,
            err,
            sol.stats,
            secs,
        );
    }
    for method in [
        Method::Rodas4,
        Method::Auto,
        Method::Radau5,
        Method::AutoRadau5,
        Method::Dop853,
    ] {
        let opts = Options {
            method,
            ..Options::with_tolerances(1e-6, 1e-9)
        };
        let reps = if method == Method::Dop853 { 2 } else { 20 };
        let (sol, secs) = time_it(reps, || {
            solve(
                infallible(vdp1000),
                [2.0, 0.0],
                Grid::new(0.0, 1614.0, 1614.0).unwrap(),
                &opts,
                &mut [],
            )
            .unwrap()
        });
        row(
            "Van der Pol mu=1000, one period, atol 1e-9",
            method,
            1e-6,
            f64::NAN,
            sol.stats,
            secs,
        );
        if let Some(ts) = sol.stats.stiff_switch_t {
            println!(
                "(Auto switched at t = {ts:.4}; {} Jacobians, {} LUs)",
                sol.stats.jacobian_evals, sol.stats.lu_decompositions
            );
        }
    }
}

fn run_all(method: Method) {
    let with = |rtol: f64| Options {
        method,
        ..Options::with_tolerances(rtol, rtol * 1e-3)
    };
    for rtol in [1e-6, 1e-9, 1e-12] {
        let opts = with(rtol);
        let (sol, secs) = time_it(200, || {
            solve(
                infallible(|_t, y: &[f64; 2]| [y[1], -y[0]]),
                [1.0, 0.0],
                Grid::new(0.0, 20.0 * PI, 0.1).unwrap(),
                &opts,
                &mut [],
            )
            .unwrap()
        });
        let err = sol
            .samples
            .iter()
            .map(|(t, y)| (y[0] - t.cos()).abs().max((y[1] + t.sin()).abs()))
            .fold(0.0, f64::max);
        row(
            "oscillator, 10 periods, dt_out 0.1",
            method,
            rtol,
            err,
            sol.stats,
            secs,
        );
    }
    {
        // Output only at the end (as in the closed-loop benchmark).
        let rtol = 1e-9;
        let opts = with(rtol);
        let (sol, secs) = time_it(200, || {
            solve(
                infallible(|_t, y: &[f64; 2]| [y[1], -y[0]]),
                [1.0, 0.0],
                Grid::new(0.0, 20.0 * PI, 20.0 * PI).unwrap(),
                &opts,
                &mut [],
            )
            .unwrap()
        });
        let err = oscillator_end_error(&sol.samples);
        row(
            "oscillator, 10 periods, output at end",
            method,
            rtol,
            err,
            sol.stats,
            secs,
        );
        let (sol, secs) = time_it(200, || {
            solve(
                infallible(linear5),
                [1.0, 0.0, 1.0, 0.0, 1.0],
                Grid::new(0.0, 60.0, 60.0).unwrap(),
                &opts,
                &mut [],
            )
            .unwrap()
        });
        let (t, y) = sol.last();
        let exact = linear5_exact(t);
        let err = y
            .iter()
            .zip(exact)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        row(
            "5-dim linear, 60 s, output at end",
            method,
            rtol,
            err,
            sol.stats,
            secs,
        );
    }
    {
        let rtol = 1e-9;
        let opts = with(rtol);
        let (sol, secs) = time_it(200, || {
            solve(
                infallible(|_t, y: &[f64; 2]| [y[1], (1.0 - y[0] * y[0]) * y[1] - y[0]]),
                [2.0, 0.0],
                Grid::new(0.0, 20.0, 0.01).unwrap(),
                &opts,
                &mut [],
            )
            .unwrap()
        });
        row(
            "Van der Pol mu=1, 20 s, dt_out 0.01",
            method,
            rtol,
            f64::NAN,
            sol.stats,
            secs,
        );
        let (gain, period) = (2.5, 0.01);
        let (sol, secs) = time_it(200, || {
            simulate_zoh(
                |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
                |_t, x: &[f64; 1]| Ok::<_, Infallible>([-gain * x[0]]),
                [1.0],
                Grid::new(0.0, 5.0, period).unwrap(),
                &opts,
                &mut [],
            )
            .unwrap()
        });
        let a = (-period).exp() - gain * (1.0 - (-period).exp());
        let err = sol
            .samples
            .iter()
            .enumerate()
            .map(|(k, s)| (s.x[0] - a.powi(k as i32)).abs())
            .fold(0.0, f64::max);
        row(
            "ZOH x'=-x+u, u=-2.5x, 100 Hz, 5 s",
            method,
            rtol,
            err,
            sol.stats,
            secs,
        );
    }
}

fn oscillator_end_error(samples: &[(f64, [f64; 2])]) -> f64 {
    let (t, y) = samples[samples.len() - 1];
    (y[0] - t.cos()).abs().max((y[1] + t.sin()).abs())
}
