//! Every failure is a typed error, never a panic.

use nh3d_sim::{fallible, infallible, simulate_zoh, solve, Grid, Integrator, Options, SimError};
use std::convert::Infallible;

fn decay(_t: f64, y: &[f64; 1]) -> [f64; 1] {
    [-y[0]]
}

#[test]
fn blow_up_before_t_1_is_a_typed_error() {
    // y' = y^2, y(0) = 1: y = 1 / (1 - t) blows up at t = 1.
    let r = solve(
        infallible(|_t, y: &[f64; 1]| [y[0] * y[0]]),
        [1.0],
        Grid::new(0.0, 2.0, 0.1).unwrap(),
        &Options::default(),
        &mut [],
    );
    match r {
        Err(SimError::StepSizeUnderflow { t, .. } | SimError::NonFiniteState { t }) => {
            assert!(t < 1.0 && t > 1.0 - 1e-6, "stopped at {t}");
        }
        other => panic!("expected underflow, got {other:?}"),
    }
}

#[test]
fn h_min_triggers_underflow_early() {
    let opts = Options {
        h_min: 1e-6,
        ..Options::default()
    };
    let r = solve(
        infallible(|_t, y: &[f64; 1]| [y[0] * y[0]]),
        [1.0],
        Grid::new(0.0, 2.0, 0.1).unwrap(),
        &opts,
        &mut [],
    );
    match r {
        Err(SimError::StepSizeUnderflow { t, h }) => {
            assert!(h < 1e-6 && t < 1.0 && t > 0.99, "t {t} h {h}");
        }
        other => panic!("expected underflow, got {other:?}"),
    }
}

#[test]
fn field_that_returns_nan_everywhere_past_a_point() {
    // Finite for t < 0.5, NaN afterwards: the integrator cannot get past it.
    let r = solve(
        infallible(|t, y: &[f64; 1]| if t < 0.5 { [-y[0]] } else { [f64::NAN] }),
        [1.0],
        Grid::new(0.0, 1.0, 0.1).unwrap(),
        &Options::default(),
        &mut [],
    );
    match r {
        Err(SimError::NonFiniteState { t }) => assert!((0.499..0.5).contains(&t), "t {t}"),
        other => panic!("expected NonFiniteState, got {other:?}"),
    }
}

#[test]
fn non_finite_initial_state_or_derivative() {
    let grid = Grid::new(0.0, 1.0, 0.1).unwrap();
    let r = solve(
        infallible(decay),
        [f64::NAN],
        grid,
        &Options::default(),
        &mut [],
    );
    assert!(matches!(r, Err(SimError::NonFiniteState { t }) if t == 0.0));
    let r = solve(
        infallible(|_t, _y: &[f64; 1]| [f64::INFINITY]),
        [1.0],
        grid,
        &Options::default(),
        &mut [],
    );
    assert!(matches!(r, Err(SimError::NonFiniteState { t }) if t == 0.0));
}

#[derive(Debug, Clone, PartialEq)]
struct OutsideDomain(f64);

#[test]
fn field_error_stops_cleanly() {
    let r = solve(
        fallible(|_t, y: &[f64; 1]| {
            if y[0] > 0.5 {
                Ok([-y[0]])
            } else {
                Err(OutsideDomain(y[0]))
            }
        }),
        [1.0],
        Grid::new(0.0, 5.0, 0.1).unwrap(),
        &Options::default(),
        &mut [],
    );
    match r {
        Err(SimError::Field { t, source }) => {
            assert!(source.0 <= 0.5);
            // y = e^{-t} reaches 0.5 at ln 2; the failing stage lies beyond it.
            assert!(t > 0.5 && t < 1.0, "t {t}");
        }
        other => panic!("expected field error, got {other:?}"),
    }
}

#[test]
fn too_many_steps() {
    let opts = Options {
        max_steps: 10,
        ..Options::default()
    };
    let r = solve(
        infallible(decay),
        [1.0],
        Grid::new(0.0, 100.0, 1.0).unwrap(),
        &opts,
        &mut [],
    );
    assert!(matches!(r, Err(SimError::TooManySteps { .. })));
}

#[test]
fn invalid_options_rejected() {
    let bad = [
        Options {
            rtol: 0.0,
            ..Options::default()
        },
        Options {
            rtol: -1e-6,
            ..Options::default()
        },
        Options {
            rtol: f64::NAN,
            ..Options::default()
        },
        Options {
            rtol: f64::INFINITY,
            ..Options::default()
        },
        Options {
            rtol: 1e-17,
            ..Options::default()
        },
        Options {
            atol: -1.0,
            ..Options::default()
        },
        Options {
            atol: f64::NAN,
            ..Options::default()
        },
        Options {
            h_max: 0.0,
            ..Options::default()
        },
        Options {
            h_max: f64::NAN,
            ..Options::default()
        },
        Options {
            h_min: -1.0,
            ..Options::default()
        },
        Options {
            h_min: f64::INFINITY,
            ..Options::default()
        },
        Options {
            h_min: 1.0,
            h_max: 0.5,
            ..Options::default()
        },
        Options {
            max_steps: 0,
            ..Options::default()
        },
    ];
    let grid = Grid::new(0.0, 1.0, 0.1).unwrap();
    for opts in bad {
        assert!(opts.validate().is_err(), "{opts:?}");
        let r = solve(infallible(decay), [1.0], grid, &opts, &mut []);
        assert!(matches!(r, Err(SimError::Invalid(_))), "{opts:?}");
        let r = simulate_zoh(
            |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
            |_t, x: &[f64; 1]| Ok::<_, Infallible>([-x[0]]),
            [1.0],
            grid,
            &opts,
            &mut [],
        );
        assert!(matches!(r, Err(SimError::Invalid(_))), "{opts:?}");
    }
    assert!(Options::default().validate().is_ok());
}

#[test]
fn invalid_grids_rejected() {
    assert!(Grid::new(0.0, 0.0, 0.1).is_err());
    assert!(Grid::new(1.0, 0.0, 0.1).is_err());
    assert!(Grid::new(0.0, 1.0, 0.0).is_err());
    assert!(Grid::new(0.0, 1.0, -0.1).is_err());
    assert!(Grid::new(0.0, 1.0, f64::NAN).is_err());
    assert!(Grid::new(f64::NAN, 1.0, 0.1).is_err());
    assert!(Grid::new(0.0, f64::INFINITY, 0.1).is_err());
    assert!(Grid::new(0.0, 1.0, 1e-300).is_err());
}

#[test]
fn integrator_misuse_is_an_error() {
    let mut f = infallible(decay);
    let mut integ = Integrator::new::<Infallible>(0.0, [1.0], &Options::default()).unwrap();
    assert!(matches!(integ.step(&mut f, 1.0), Err(SimError::Invalid(_))));
    assert!(matches!(
        integ.start(&mut f, 0.0),
        Err(SimError::Invalid(_))
    ));
    integ.start(&mut f, 1.0).unwrap();
    assert!(matches!(
        integ.start(&mut f, 1.0),
        Err(SimError::Invalid(_))
    ));
    assert!(matches!(integ.step(&mut f, 0.0), Err(SimError::Invalid(_))));
    assert!(Integrator::new::<Infallible>(f64::NAN, [1.0], &Options::default()).is_err());
}

#[test]
fn error_display_and_source() {
    use std::error::Error;
    #[derive(Debug)]
    struct E;
    impl std::fmt::Display for E {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("boom")
        }
    }
    impl Error for E {}
    let e: SimError<E> = SimError::Field { t: 1.0, source: E };
    assert!(e.to_string().contains("boom"));
    assert!(e.source().is_some());
    let e: SimError<E> = SimError::TooManySteps { t: 1.0 };
    assert!(e.source().is_none());
}
