//! Accuracy of the adaptive Dormand–Prince 5(4) integrator against closed
//! forms: exponential decay, harmonic oscillator (10 periods), convergence
//! order and dense output.

use nh3d_sim::{infallible, solve, Grid, Integrator, Options};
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

#[test]
fn exponential_decay_relative_error_within_10_rtol() {
    for rtol in [1e-6, 1e-9, 1e-12] {
        let opts = Options::with_tolerances(rtol, rtol * 1e-3);
        let sol = solve(
            infallible(|_t, y: &[f64; 1]| [-y[0]]),
            [1.0],
            Grid::new(0.0, 10.0, 0.1).unwrap(),
            &opts,
            &mut [],
        )
        .unwrap();
        assert_eq!(sol.samples.len(), 101);
        assert_eq!(sol.samples[0], (0.0, [1.0]));
        assert_eq!(sol.last().0, 10.0);
        let max_rel = sol
            .samples
            .iter()
            .map(|(t, y)| ((y[0] - (-t).exp()) / (-t).exp()).abs())
            .fold(0.0, f64::max);
        // Measured: 4.6-4.8 rtol.
        assert!(max_rel < 10.0 * rtol, "rtol {rtol:e}: {max_rel:e}");
        assert!(sol.terminal.is_none());
    }
}

#[test]
fn harmonic_oscillator_ten_periods_error_within_10_rtol() {
    for rtol in [1e-6, 1e-9, 1e-12] {
        let opts = Options::with_tolerances(rtol, rtol * 1e-3);
        let sol = solve(
            infallible(oscillator),
            [1.0, 0.0],
            Grid::new(0.0, 20.0 * PI, 0.1).unwrap(),
            &opts,
            &mut [],
        )
        .unwrap();
        assert_eq!(sol.last().0, 20.0 * PI);
        let err = oscillator_error(&sol.samples);
        // Measured: about 5.5-5.8 rtol (global error grows linearly in t).
        assert!(err < 10.0 * rtol, "rtol {rtol:e}: {err:e}");
        // FSAL: 6 evaluations per attempted step plus 2 for the start.
        let s = sol.stats;
        assert_eq!(s.field_evals, 6 * (s.accepted_steps + s.rejected_steps) + 2);
    }
}

#[test]
fn global_error_proportional_to_tolerance() {
    let err_at = |rtol: f64| {
        let sol = solve(
            infallible(oscillator),
            [1.0, 0.0],
            Grid::new(0.0, 20.0 * PI, 0.1).unwrap(),
            &Options::with_tolerances(rtol, rtol * 1e-3),
            &mut [],
        )
        .unwrap();
        oscillator_error(&sol.samples)
    };
    let ratio = err_at(1e-7) / err_at(1e-10);
    // Tolerance proportionality: 1000x tighter tolerance, ~1000x smaller error.
    assert!((300.0..3000.0).contains(&ratio), "ratio {ratio}");
}

/// With `h_max` binding and a loose tolerance every step has size `h`
/// (fixed-step mode), so the global error must scale like `h^5`.
#[test]
fn fifth_order_convergence_at_fixed_step() {
    let err_at = |h: f64| {
        let opts = Options {
            rtol: 1e-2,
            atol: 1e-2,
            h_max: h,
            ..Options::default()
        };
        let sol = solve(
            infallible(oscillator),
            [1.0, 0.0],
            Grid::new(0.0, 10.0, 1.0).unwrap(),
            &opts,
            &mut [],
        )
        .unwrap();
        assert_eq!(sol.stats.rejected_steps, 0);
        let (t, y) = sol.last();
        (y[0] - t.cos()).abs().max((y[1] + t.sin()).abs())
    };
    let (e1, e2, e3) = (err_at(0.2), err_at(0.1), err_at(0.05));
    for (a, b) in [(e1, e2), (e2, e3)] {
        let order = (a / b).log2();
        // Measured: 5.07, 5.06.
        assert!((4.7..5.4).contains(&order), "observed order {order}");
    }
}

/// The continuous extension is 4th order: its error at mid-step points is
/// O(h^5) per step, i.e. of the same size as the step-end error.
#[test]
fn dense_output_at_off_step_points() {
    // Fixed step: interpolation error at mid-steps must fall like h^5.
    let mid_err = |h: f64| {
        let opts = Options {
            rtol: 1e-2,
            atol: 1e-2,
            h_max: h,
            ..Options::default()
        };
        let mut field = infallible(oscillator);
        let mut integ = Integrator::new::<Infallible>(0.0, [1.0, 0.0], &opts).unwrap();
        integ.start(&mut field, 2.0).unwrap();
        // Only the interpolation error: compare with the exact solution
        // through the step's own start value.
        let mut worst: f64 = 0.0;
        while integ.t() < 2.0 {
            let (t0, y0) = (integ.t(), *integ.y());
            integ.step(&mut field, 2.0).unwrap();
            for s in [0.25, 0.5, 0.75] {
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
    };
    let (a, b) = (mid_err(0.2), mid_err(0.1));
    let ratio = a / b;
    assert!(
        ratio > 24.0,
        "dense local error ratio {ratio} (a {a:e}, b {b:e})"
    );

    // Adaptive: samples on an output grid incommensurate with the steps.
    let rtol = 1e-10;
    let sol = solve(
        infallible(oscillator),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 0.013_7).unwrap(),
        &Options::with_tolerances(rtol, 1e-14),
        &mut [],
    )
    .unwrap();
    // Output costs no field evaluations and does not shorten steps.
    assert_eq!(sol.samples.len(), 731);
    let s = sol.stats;
    assert_eq!(s.field_evals, 6 * (s.accepted_steps + s.rejected_steps) + 2);
    assert!(s.accepted_steps < 731, "{s:?}");
    let err = oscillator_error(&sol.samples);
    assert!(err < 10.0 * rtol, "dense error {err:e}");
}

#[test]
fn grid_points_and_end_exact() {
    let g = Grid::new(0.0, 1.0, 0.1).unwrap();
    let t: Vec<f64> = g.times().collect();
    assert_eq!(t.len(), 11);
    assert_eq!(t[0], 0.0);
    assert_eq!(t[10], 1.0);
    assert_eq!(t[3], 3.0 * 0.1);
    let g = Grid::new(0.0, 1.05, 0.1).unwrap();
    assert_eq!(g.len(), 12);
    assert_eq!(g.time(11), 1.05);
    assert_eq!(g.time(10), 1.0);
    let g = Grid::new(0.0, 0.05, 0.1).unwrap();
    assert_eq!(g.times().collect::<Vec<_>>(), vec![0.0, 0.05]);
}
