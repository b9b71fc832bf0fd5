//! An analytic Jacobian ([`VectorField::jacobian`], [`with_jacobian`]) in
//! RODAS and `Method::Auto`: the same trajectory within the tolerance as with
//! finite differences, fewer field evaluations, honest counters; a wrong
//! Jacobian shows (a different trajectory / more work), and a failing one
//! stops the run with a typed error.

use nh3d_sim::{
    fallible, infallible, solve, with_jacobian, Grid, Jacobian, Method, Options, SimError,
    Solution, VectorField,
};
use std::convert::Infallible;

fn robertson(_t: f64, y: &[f64; 3]) -> [f64; 3] {
    let r1 = 0.04 * y[0];
    let r2 = 1e4 * y[1] * y[2];
    let r3 = 3e7 * y[1] * y[1];
    [-r1 + r2, r1 - r2 - r3, r3]
}

fn robertson_jacobian(y: &[f64; 3]) -> [[f64; 3]; 3] {
    [
        [-0.04, 1e4 * y[2], 1e4 * y[1]],
        [0.04, -1e4 * y[2] - 6e7 * y[1], -1e4 * y[1]],
        [0.0, 6e7 * y[1], 0.0],
    ]
}

fn run<F: VectorField<3>>(f: F, method: Method) -> Solution<3>
where
    F::Error: core::fmt::Debug,
{
    try_run(f, method).unwrap()
}

fn try_run<F: VectorField<3>>(f: F, method: Method) -> Result<Solution<3>, SimError<F::Error>> {
    let o = Options {
        method,
        max_steps: 100_000,
        ..Options::with_tolerances(1e-8, 1e-12)
    };
    solve(
        f,
        [1.0, 0.0, 0.0],
        Grid::new(0.0, 40.0, 40.0).unwrap(),
        &o,
        &mut [],
    )
}

fn analytic(wrong: bool) -> impl VectorField<3, Error = Infallible> {
    with_jacobian(infallible(robertson), move |_t, y: &[f64; 3]| {
        let mut j = robertson_jacobian(y);
        if wrong {
            j[1][2] *= 3.0;
        }
        Ok(Jacobian::autonomous(j))
    })
}

fn max_rel(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1e-12))
        .fold(0.0, f64::max)
}

#[test]
fn analytic_jacobian_same_trajectory_fewer_evaluations() {
    for method in [Method::Rodas4, Method::Auto] {
        let fd = run(infallible(robertson), method);
        let an = run(analytic(false), method);
        let (_, y_fd) = fd.last();
        let (_, y_an) = an.last();
        let d = max_rel(&y_fd, &y_an);
        println!(
            "{method:?}: FD {} evals {} jac {} steps; analytic {} evals {} jac {} steps; max rel diff {d:.2e}",
            fd.stats.field_evals,
            fd.stats.jacobian_evals,
            fd.stats.accepted_steps,
            an.stats.field_evals,
            an.stats.jacobian_evals,
            an.stats.accepted_steps
        );
        assert!(d < 1e-6, "{method:?}: {d}");
        assert_eq!(fd.stats.analytic_jacobian_evals, 0);
        assert!(fd.stats.jacobian_evals > 0);
        assert_eq!(an.stats.analytic_jacobian_evals, an.stats.jacobian_evals);
        assert!(an.stats.field_evals < fd.stats.field_evals);
    }
}

#[test]
fn a_wrong_analytic_jacobian_changes_the_run() {
    // RODAS's order conditions assume the exact J: with one entry 3x too
    // large it runs out of steps (100,000) on Robertson, or at best needs many
    // times the steps of the right one.
    let good = run(analytic(false), Method::Rodas4);
    match try_run(analytic(true), Method::Rodas4) {
        Err(SimError::TooManySteps { .. }) => {}
        Ok(bad) => assert!(
            bad.stats.accepted_steps > 2 * good.stats.accepted_steps,
            "{} vs {}",
            bad.stats.accepted_steps,
            good.stats.accepted_steps
        ),
        Err(e) => panic!("{e:?}"),
    }
}

#[test]
fn explicit_methods_never_ask_for_the_jacobian() {
    let f = with_jacobian(
        infallible(|_t, y: &[f64; 1]| [-y[0]]),
        |_t, _y: &[f64; 1]| panic!("an explicit method asked for a Jacobian"),
    );
    let sol = solve(
        f,
        [1.0],
        Grid::new(0.0, 1.0, 1.0).unwrap(),
        &Options {
            method: Method::Dop853,
            ..Options::with_tolerances(1e-8, 1e-10)
        },
        &mut [],
    )
    .unwrap();
    assert_eq!(sol.stats.jacobian_evals, 0);
}

#[test]
fn a_failing_or_non_finite_jacobian_is_a_typed_error() {
    let o = Options {
        method: Method::Rodas4,
        ..Options::with_tolerances(1e-8, 1e-10)
    };
    let grid = Grid::new(0.0, 1.0, 1.0).unwrap();
    let field = fallible(|_t, y: &[f64; 1]| Ok::<_, &str>([-y[0]]));
    let failing = with_jacobian(field, |_t, _y: &[f64; 1]| Err("no Jacobian here"));
    match solve(failing, [1.0], grid, &o, &mut []) {
        Err(SimError::Field { source, .. }) => assert_eq!(source, "no Jacobian here"),
        other => panic!("{other:?}"),
    }
    let nan = with_jacobian(field, |_t, _y: &[f64; 1]| {
        Ok(Jacobian::autonomous([[f64::NAN]]))
    });
    assert!(matches!(
        solve(nan, [1.0], grid, &o, &mut []),
        Err(SimError::NonFiniteState { .. })
    ));
}
