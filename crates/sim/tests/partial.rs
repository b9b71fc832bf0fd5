//! `solve_keep_partial` and `simulate_zoh_keep_partial`: on success the same
//! result as `solve` / `simulate_zoh`; on failure the rows computed before it.

use approx::assert_relative_eq;
use nh3d_sim::{
    fallible, infallible, simulate_zoh, simulate_zoh_keep_partial, solve, solve_keep_partial,
    Event, Failed, Grid, Method, Options, SimError,
};
use std::convert::Infallible;

#[test]
fn success_is_the_same_as_solve() {
    for method in [
        Method::Dopri5,
        Method::Dop853,
        Method::Rodas4,
        Method::Radau5,
        Method::Auto,
        Method::AutoRadau5,
    ] {
        let opts = Options {
            method,
            ..Options::default()
        };
        let osc = |_t: f64, y: &[f64; 2]| [y[1], -y[0]];
        let grid = Grid::new(0.0, 10.0, 0.25).unwrap();
        let mut e1 = [Event::recorded(|_t, y: &[f64; 2]| y[0])];
        let mut e2 = [Event::recorded(|_t, y: &[f64; 2]| y[0])];
        let a = solve(infallible(osc), [1.0, 0.0], grid, &opts, &mut e1).unwrap();
        let b = solve_keep_partial(infallible(osc), [1.0, 0.0], grid, &opts, &mut e2).unwrap();
        assert_eq!(a, b, "{method:?}");
    }
}

#[test]
fn blow_up_keeps_the_samples_before_it() {
    // y' = y^2, y(0) = 1: y = 1 / (1 - t) blows up at t = 1.
    let r = solve_keep_partial(
        infallible(|_t, y: &[f64; 1]| [y[0] * y[0]]),
        [1.0],
        Grid::new(0.0, 2.0, 0.1).unwrap(),
        &Options::default(),
        &mut [],
    );
    let Err(Failed { partial, error }) = r else {
        panic!("expected a failure, got {r:?}");
    };
    assert!(
        matches!(
            error,
            SimError::StepSizeUnderflow { .. } | SimError::NonFiniteState { .. }
        ),
        "{error:?}"
    );
    // Grid times 0, 0.1, ..., 0.9 lie before the blow-up; each is kept.
    assert_eq!(partial.samples.len(), 10, "{:?}", partial.samples);
    for (k, (t, y)) in partial.samples.iter().enumerate() {
        assert_eq!(*t, Grid::new(0.0, 2.0, 0.1).unwrap().time(k));
        assert_relative_eq!(y[0], 1.0 / (1.0 - t), max_relative = 1e-6);
    }
    assert!(partial.terminal.is_none());
    assert!(partial.stats.accepted_steps > 0 && partial.stats.field_evals > 0);
    // `solve` reports the same error.
    let e = solve(
        infallible(|_t, y: &[f64; 1]| [y[0] * y[0]]),
        [1.0],
        Grid::new(0.0, 2.0, 0.1).unwrap(),
        &Options::default(),
        &mut [],
    )
    .unwrap_err();
    assert_eq!(e, error);
}

#[test]
fn invalid_options_and_failing_start_keep_nothing() {
    let bad = Options {
        rtol: -1.0,
        ..Options::default()
    };
    let decay = |_t: f64, y: &[f64; 1]| [-y[0]];
    let grid = Grid::new(0.0, 1.0, 0.1).unwrap();
    let f = solve_keep_partial(infallible(decay), [1.0], grid, &bad, &mut []).unwrap_err();
    assert!(matches!(f.error, SimError::Invalid(_)));
    assert!(f.partial.samples.is_empty());
    let f = solve_keep_partial(
        fallible(|_t, _y: &[f64; 1]| Err::<[f64; 1], _>("no")),
        [1.0],
        grid,
        &Options::default(),
        &mut [],
    )
    .unwrap_err();
    assert!(matches!(f.error, SimError::Field { source: "no", .. }));
    assert!(f.partial.samples.is_empty());
    assert_eq!(f.partial.stats.field_evals, 1);
}

#[test]
fn zoh_controller_failure_keeps_the_instants_before_it() {
    // x' = -x + u, u = -x; the controller refuses from t = 0.5 on.
    let grid = Grid::new(0.0, 2.0, 0.1).unwrap();
    let controller = |t: f64, x: &[f64; 1]| {
        if t < 0.45 {
            Ok([-x[0]])
        } else {
            Err("refused")
        }
    };
    let plant = |_t: f64, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]];
    let r = simulate_zoh_keep_partial(plant, controller, [1.0], grid, &Options::default(), &mut []);
    let Err(Failed { partial, error }) = r else {
        panic!("expected a failure, got {r:?}");
    };
    assert!(
        matches!(error, SimError::Field { t, source: "refused" } if t == grid.time(5)),
        "{error:?}"
    );
    // Instants 0..=4 were computed; the plant was integrated up to t_5.
    let times: Vec<f64> = partial.samples.iter().map(|s| s.t).collect();
    assert_eq!(times, (0..5).map(|k| grid.time(k)).collect::<Vec<_>>());
    assert_eq!(partial.stats.controller_evals, 6);
    // Success: identical to simulate_zoh.
    let ok = |_t: f64, x: &[f64; 1]| Ok::<_, Infallible>([-x[0]]);
    let a = simulate_zoh(plant, ok, [1.0], grid, &Options::default(), &mut []).unwrap();
    let b =
        simulate_zoh_keep_partial(plant, ok, [1.0], grid, &Options::default(), &mut []).unwrap();
    assert_eq!(a, b);
}
