//! The Dormand–Prince 8(5,3) method (`Method::Dop853`) against closed forms,
//! its convergence order, its 7th-order dense output, event location, the
//! sampled-data mode, and its cost against SciPy's `DOP853`.

use approx::{abs_diff_eq, assert_abs_diff_eq};
use nh3d_sim::{
    fallible, infallible, simulate_zoh, solve, Event, Grid, Integrator, Method, Options, SimError,
};
use std::convert::Infallible;
use std::f64::consts::PI;

fn oscillator(_t: f64, y: &[f64; 2]) -> [f64; 2] {
    [y[1], -y[0]]
}

/// Max error of the sampled oscillator solution against `(cos t, -sin t)`.
fn oscillator_error(samples: &[(f64, [f64; 2])]) -> f64 {
    samples
        .iter()
        .map(|(t, y)| (y[0] - t.cos()).abs().max((y[1] + t.sin()).abs()))
        .fold(0.0, f64::max)
}

fn dop853(rtol: f64, atol: f64) -> Options {
    Options {
        method: Method::Dop853,
        ..Options::with_tolerances(rtol, atol)
    }
}

/// Fixed-step DOP853: loose tolerance, `h_max` binding.
fn fixed_step(h: f64) -> Options {
    Options {
        h_max: h,
        ..dop853(1e-2, 1e-2)
    }
}

#[test]
fn default_method_is_dopri5() {
    assert_eq!(Options::default().method, Method::Dopri5);
    assert_eq!(Method::default(), Method::Dopri5);
}

/// The relative error at the output times (mostly dense output between
/// long steps) grows slowly as the tolerance tightens; SciPy's `DOP853` on
/// the same problem and grid measures the same 3.93, 6.86, 15.6 rtol (the
/// step-end error at t = 10 is 0.8-1.5 rtol).
#[test]
fn exponential_decay_relative_error_within_25_rtol() {
    for rtol in [1e-6, 1e-9, 1e-12] {
        let sol = solve(
            infallible(|_t, y: &[f64; 1]| [-y[0]]),
            [1.0],
            Grid::new(0.0, 10.0, 0.1).unwrap(),
            &dop853(rtol, rtol * 1e-3),
            &mut [],
        )
        .unwrap();
        assert_eq!(sol.samples.len(), 101);
        assert_eq!(sol.last().0, 10.0);
        let max_rel = sol
            .samples
            .iter()
            .map(|(t, y)| ((y[0] - (-t).exp()) / (-t).exp()).abs())
            .fold(0.0, f64::max);
        // Measured: 3.93, 6.86, 15.5 rtol.
        assert!(max_rel < 25.0 * rtol, "rtol {rtol:e}: {max_rel:e}");
    }
}

#[test]
fn harmonic_oscillator_ten_periods_error_within_10_rtol() {
    for rtol in [1e-6, 1e-9, 1e-12] {
        let sol = solve(
            infallible(oscillator),
            [1.0, 0.0],
            Grid::new(0.0, 20.0 * PI, 0.1).unwrap(),
            &dop853(rtol, rtol * 1e-3),
            &mut [],
        )
        .unwrap();
        assert_eq!(sol.last().0, 20.0 * PI);
        let err = oscillator_error(&sol.samples);
        // Measured: 4.75, 4.62, 4.46 rtol.
        assert!(err < 10.0 * rtol, "rtol {rtol:e}: {err:e}");
    }
}

/// In fixed-step mode the global error must scale like `h^8`: halving `h`
/// divides it by about 256.
#[test]
fn eighth_order_convergence_at_fixed_step() {
    let err_at = |h: f64| {
        let sol = solve(
            infallible(oscillator),
            [1.0, 0.0],
            Grid::new(0.0, 10.0, 10.0).unwrap(),
            &fixed_step(h),
            &mut [],
        )
        .unwrap();
        assert_eq!(sol.stats.rejected_steps, 0);
        let (t, y) = sol.last();
        (y[0] - t.cos()).abs().max((y[1] + t.sin()).abs())
    };
    let (e1, e2, e3) = (err_at(0.5), err_at(0.25), err_at(0.125));
    for (a, b) in [(e1, e2), (e2, e3)] {
        let ratio = a / b;
        // Measured: 256.4, 260.1.
        assert!(
            (180.0..360.0).contains(&ratio),
            "error ratio {ratio} (order {})",
            ratio.log2()
        );
    }
}

/// Interpolation error of the continuous extension at off-step points,
/// measured against the exact solution through each step's start value.
fn dense_local_error(h: f64, prepare: bool) -> f64 {
    let mut field = infallible(oscillator);
    let mut integ = Integrator::new::<Infallible>(0.0, [1.0, 0.0], &fixed_step(h)).unwrap();
    integ.start(&mut field, 4.0).unwrap();
    let mut worst: f64 = 0.0;
    while integ.t() < 4.0 {
        let (t0, y0) = (integ.t(), *integ.y());
        integ.step(&mut field, 4.0).unwrap();
        assert!(!integ.dense_ready());
        if prepare {
            integ.prepare_dense(&mut field).unwrap();
            assert!(integ.dense_ready());
        }
        for s in [0.1, 0.25, 0.5, 0.75, 0.9] {
            let t = t0 + s * (integ.t() - t0);
            let y = integ.dense(t);
            let dt = t - t0;
            let exact = [
                y0[0] * dt.cos() + y0[1] * dt.sin(),
                -y0[0] * dt.sin() + y0[1] * dt.cos(),
            ];
            worst = worst.max((y[0] - exact[0]).abs().max((y[1] - exact[1]).abs()));
        }
    }
    worst
}

/// The continuous extension is of order 7: its local error at off-step
/// points is O(h^8), so halving `h` divides it by about 256.
#[test]
fn dense_output_seventh_order_at_off_step_points() {
    let (a, b, c) = (
        dense_local_error(0.5, true),
        dense_local_error(0.25, true),
        dense_local_error(0.125, true),
    );
    for (x, y) in [(a, b), (b, c)] {
        let ratio = x / y;
        // Measured: 256.5, 256.5.
        assert!(
            (180.0..360.0).contains(&ratio),
            "dense local error ratio {ratio} ({x:e} / {y:e})"
        );
    }
    // Without `prepare_dense` it is the cubic Hermite interpolant: O(h^4).
    let (a, b) = (
        dense_local_error(0.25, false),
        dense_local_error(0.125, false),
    );
    let ratio = a / b;
    // Measured: 15.99.
    assert!((12.0..20.0).contains(&ratio), "Hermite ratio {ratio}");
    assert!(a > 1e3 * dense_local_error(0.25, true));
}

#[test]
fn dense_output_on_incommensurate_grid_within_10_rtol() {
    let rtol = 1e-10;
    let sol = solve(
        infallible(oscillator),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 0.013_7).unwrap(),
        &dop853(rtol, 1e-14),
        &mut [],
    )
    .unwrap();
    assert_eq!(sol.samples.len(), 731);
    let s = sol.stats;
    // A step pays the 3 extra stages only if it contains an output time
    // strictly inside it.
    let base = 12 * (s.accepted_steps + s.rejected_steps) + 2;
    assert!(s.field_evals > base && s.field_evals <= base + 3 * s.accepted_steps);
    let err = oscillator_error(&sol.samples);
    // Measured: 1.90e-10 (SciPy DOP853 with t_eval: 1.90e-10), 533 evaluations.
    assert!(err < 10.0 * rtol, "dense error {err:e}");
}

#[test]
fn output_only_at_the_end_costs_no_dense_stages() {
    let sol = solve(
        infallible(oscillator),
        [1.0, 0.0],
        Grid::new(0.0, 20.0 * PI, 20.0 * PI).unwrap(),
        &dop853(1e-9, 1e-12),
        &mut [],
    )
    .unwrap();
    let s = sol.stats;
    assert_eq!(
        s.field_evals,
        12 * (s.accepted_steps + s.rejected_steps) + 2
    );
}

#[test]
fn cos_crossing_zero_located_to_1e_10() {
    let sol = solve(
        infallible(oscillator),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 0.1).unwrap(),
        &dop853(1e-12, 1e-14),
        &mut [Event::terminal(|_t, y: &[f64; 2]| y[0])],
    )
    .unwrap();
    let hit = sol.terminal.expect("terminal event");
    assert!(
        abs_diff_eq!(hit.t, PI / 2.0, epsilon = 1e-10),
        "t_e - pi/2 = {:e}",
        hit.t - PI / 2.0
    );
    assert_abs_diff_eq!(hit.y[0], 0.0, epsilon = 1e-11);
    assert_abs_diff_eq!(hit.y[1], -1.0, epsilon = 1e-10);
    assert_eq!(sol.last(), (hit.t, hit.y));
    assert_eq!(sol.samples.len(), 17);

    // The same at the default tolerance with output only at the end: the
    // extra dense stages are paid only on the step with the crossing.
    let sol = solve(
        infallible(oscillator),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 10.0).unwrap(),
        &dop853(1e-9, 1e-12),
        &mut [Event::terminal(|_t, y: &[f64; 2]| y[0])],
    )
    .unwrap();
    let hit = sol.terminal.expect("terminal event");
    // Measured: 1.3e-10, 7 steps, 89 evaluations.
    assert!(
        abs_diff_eq!(hit.t, PI / 2.0, epsilon = 1e-9),
        "{:e}",
        hit.t - PI / 2.0
    );
    let s = sol.stats;
    assert_eq!(
        s.field_evals,
        12 * (s.accepted_steps + s.rejected_steps) + 3 + 2
    );
}

/// `x' = -x + u`, `u_k = -k x_k` against the exact discretisation.
#[test]
fn zoh_scalar_linear_plant_matches_exact_discretisation() {
    let (gain, period, t_end) = (2.5, 0.01, 5.0);
    let sol = simulate_zoh(
        |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
        |_t, x: &[f64; 1]| Ok::<_, Infallible>([-gain * x[0]]),
        [1.0],
        Grid::new(0.0, t_end, period).unwrap(),
        &dop853(1e-9, 1e-12),
        &mut [],
    )
    .unwrap();
    assert_eq!(sol.samples.len(), 501);
    let a = (-period).exp() - gain * (1.0 - (-period).exp());
    let worst = sol
        .samples
        .iter()
        .enumerate()
        .map(|(k, s)| (s.x[0] - a.powi(k as i32)).abs())
        .fold(0.0, f64::max);
    // Measured: 2.2e-15.
    assert!(worst < 1e-9, "max deviation {worst:e}");
}

#[test]
fn zoh_event_inside_a_period() {
    let (gain, period) = (1.0, 0.1);
    let sol = simulate_zoh(
        |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
        |_t, x: &[f64; 1]| Ok::<_, Infallible>([-gain * x[0]]),
        [1.0],
        Grid::new(0.0, 10.0, period).unwrap(),
        &dop853(1e-12, 1e-15),
        &mut [Event::terminal(|_t, x: &[f64; 1]| x[0] - 0.5)],
    )
    .unwrap();
    let hit = sol.terminal.unwrap();
    // Exact: x_k = (2 e^{-T} - 1)^k, inside the period x = u + (x_k - u) e^{-s}
    // with u = -x_k, so x = x_k (2 e^{-s} - 1).
    let a: f64 = 2.0 * (-period).exp() - 1.0;
    let k = (hit.t / period).floor();
    let xk = a.powi(k as i32);
    assert!(xk > 0.5 && xk * a < 0.5);
    let s_exact = -((0.5 / xk + 1.0) / 2.0).ln();
    let t_exact = k * period + s_exact;
    assert!(
        abs_diff_eq!(hit.t, t_exact, epsilon = 1e-10),
        "{:e}",
        hit.t - t_exact
    );
    assert_abs_diff_eq!(hit.y[0], 0.5, epsilon = 1e-12);
}

/// Same cost as SciPy 1.x `solve_ivp(fun, (0, 10), [1.0], method="DOP853",
/// rtol=1e-9, atol=1e-12)` on `y' = -y`, which reports `nfev = 290`
/// (2 start-up evaluations + 24 accepted steps x 12, no rejection; run once
/// by hand with the workspace venv). The implementations differ only in how
/// the last step is fitted to `t_end`, so a few percent are allowed. The
/// oscillator over 10 periods is the second reference (`nfev = 1802`).
#[test]
fn field_evaluations_match_scipy_dop853() {
    let sol = solve(
        infallible(|_t, y: &[f64; 1]| [-y[0]]),
        [1.0],
        Grid::new(0.0, 10.0, 10.0).unwrap(),
        &dop853(1e-9, 1e-12),
        &mut [],
    )
    .unwrap();
    let nfev = sol.stats.field_evals as f64;
    // Measured: 290 (24 accepted, 0 rejected).
    assert!(
        abs_diff_eq!(nfev / 290.0, 1.0, epsilon = 0.05),
        "nfev {nfev} vs 290"
    );

    let sol = solve(
        infallible(oscillator),
        [1.0, 0.0],
        Grid::new(0.0, 20.0 * PI, 20.0 * PI).unwrap(),
        &dop853(1e-9, 1e-12),
        &mut [],
    )
    .unwrap();
    let nfev = sol.stats.field_evals as f64;
    // Measured: 1802 (150 accepted, 0 rejected).
    assert!(
        abs_diff_eq!(nfev / 1802.0, 1.0, epsilon = 0.05),
        "nfev {nfev} vs 1802"
    );
}

#[test]
fn dop853_is_cheaper_than_dopri5_at_tight_tolerance() {
    let run = |method| {
        solve(
            infallible(oscillator),
            [1.0, 0.0],
            Grid::new(0.0, 20.0 * PI, 20.0 * PI).unwrap(),
            &Options {
                method,
                ..Options::with_tolerances(1e-9, 1e-12)
            },
            &mut [],
        )
        .unwrap()
        .stats
        .field_evals
    };
    let (d5, d8) = (run(Method::Dopri5), run(Method::Dop853));
    // Measured: dopri5 8174, dop853 1802.
    assert!(2 * d8 < d5, "dopri5 {d5}, dop853 {d8}");
}

#[test]
fn blow_up_and_field_errors_are_typed() {
    // y' = y^2, y(0) = 1 blows up at t = 1.
    let r = solve(
        infallible(|_t, y: &[f64; 1]| [y[0] * y[0]]),
        [1.0],
        Grid::new(0.0, 2.0, 0.1).unwrap(),
        &dop853(1e-9, 1e-12),
        &mut [],
    );
    match r {
        Err(SimError::StepSizeUnderflow { t, .. } | SimError::NonFiniteState { t }) => {
            // Measured: stops at 1 + 9.6e-11 (the numerical solution, about
            // 1e10 there, cannot resolve the pole better).
            assert!(abs_diff_eq!(t, 1.0, epsilon = 1e-6), "stopped at {t}");
        }
        other => panic!("expected underflow, got {other:?}"),
    }
    // A field that refuses y <= 0.5 (reached at t = ln 2).
    let r = solve(
        fallible(|_t, y: &[f64; 1]| if y[0] > 0.5 { Ok([-y[0]]) } else { Err(y[0]) }),
        [1.0],
        Grid::new(0.0, 5.0, 0.1).unwrap(),
        &dop853(1e-9, 1e-12),
        &mut [],
    );
    match r {
        Err(SimError::Field { t, source }) => {
            assert!(source <= 0.5);
            assert!(t > 0.5 && t < 1.0, "t {t}");
        }
        other => panic!("expected field error, got {other:?}"),
    }
}

#[test]
fn prepare_dense_is_idempotent_and_free_for_dopri5() {
    let mut field = infallible(oscillator);
    let mut integ = Integrator::new::<Infallible>(0.0, [1.0, 0.0], &dop853(1e-9, 1e-12)).unwrap();
    // Before the first step: nothing to prepare, dense is the initial state.
    integ.prepare_dense(&mut field).unwrap();
    assert_eq!(integ.stats().field_evals, 0);
    assert_eq!(integ.dense(0.3), [1.0, 0.0]);
    integ.start(&mut field, 10.0).unwrap();
    integ.step(&mut field, 10.0).unwrap();
    let n = integ.stats().field_evals;
    assert_eq!(n, 2 + 12);
    integ.prepare_dense(&mut field).unwrap();
    integ.prepare_dense(&mut field).unwrap();
    assert_eq!(integ.stats().field_evals, n + 3);
    // Continuity at the step ends.
    assert_eq!(integ.dense(integ.t_prev()), [1.0, 0.0]);
    let (t, y) = (integ.t(), *integ.y());
    let d = integ.dense(t);
    assert_abs_diff_eq!(d[0], y[0], epsilon = 1e-15);
    assert_abs_diff_eq!(d[1], y[1], epsilon = 1e-15);

    let mut integ = Integrator::new::<Infallible>(0.0, [1.0, 0.0], &Options::default()).unwrap();
    integ.start(&mut field, 10.0).unwrap();
    integ.step(&mut field, 10.0).unwrap();
    let n = integ.stats().field_evals;
    assert!(integ.dense_ready());
    integ.prepare_dense(&mut field).unwrap();
    assert_eq!(integ.stats().field_evals, n);
}
