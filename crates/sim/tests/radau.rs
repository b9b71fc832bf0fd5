//! Radau IIA of order 5 (`Method::Radau5`): Robertson's kinetics and Van
//! der Pol (mu = 1000) against reference values, the convergence order (a
//! 4th-order method fails the same check), Jacobian and LU reuse, dense
//! output, events, the sampled-data mode, typed failures.
//!
//! Measured numbers quoted in the comments are printed by the tests
//! (`cargo test -p nh3d-sim --test radau -- --nocapture`).

// Literature reference values are kept verbatim.
#![allow(clippy::excessive_precision)]

use approx::{abs_diff_eq, assert_abs_diff_eq};
use nh3d_sim::{
    infallible, simulate_zoh, solve, Event, Grid, Integrator, Method, Options, SimError, Stats,
};
use std::convert::Infallible;
use std::f64::consts::PI;

fn opts(method: Method, rtol: f64, atol: f64) -> Options {
    Options {
        method,
        ..Options::with_tolerances(rtol, atol)
    }
}

fn robertson(_t: f64, y: &[f64; 3]) -> [f64; 3] {
    let r1 = 0.04 * y[0];
    let r2 = 1e4 * y[1] * y[2];
    let r3 = 3e7 * y[1] * y[1];
    [-r1 + r2, r1 - r2 - r3, r3]
}

fn run_to<const N: usize>(
    f: fn(f64, &[f64; N]) -> [f64; N],
    y0: [f64; N],
    t_end: f64,
    o: &Options,
) -> Result<([f64; N], Stats), SimError<Infallible>> {
    let sol = solve(
        infallible(f),
        y0,
        Grid::new(0.0, t_end, t_end).unwrap(),
        o,
        &mut [],
    )?;
    let (t, y) = sol.last();
    assert_eq!(t, t_end);
    Ok((y, sol.stats))
}

fn max_rel(y: &[f64], r: &[f64]) -> f64 {
    y.iter()
        .zip(r)
        .map(|(a, b)| ((a - b) / b).abs())
        .fold(0.0, f64::max)
}

/// Robertson's problem against the references of `tests/rodas.rs`
/// (Hairer & Wanner §IV.1 at t = 40; the IVP test set at t = 1e11), within
/// 1e-6 relative at rtol 1e-6, atol 1e-20 (measured 4.5e-9 in 76 steps and
/// 1.1e-8 in 311 steps; RODAS: 131 and 495). Newton contracts slowly here
/// (`theta > 0.001` on most steps), so `radau5.f`'s rule recomputes the
/// Jacobian on most steps (measured 284 for 312 attempted).
#[test]
fn robertson_matches_the_literature() {
    let o = opts(Method::Radau5, 1e-6, 1e-20);
    let (y40, s40) = run_to(robertson, [1.0, 0.0, 0.0], 40.0, &o).unwrap();
    let r40 = [0.7158270687, 9.185534764e-6, 0.2841637457];
    let (y11, s11) = run_to(robertson, [1.0, 0.0, 0.0], 1e11, &o).unwrap();
    let r11 = [
        0.2083340149701255e-7,
        0.8333360770334713e-13,
        0.9999999791665050,
    ];
    let (e40, e11) = (max_rel(&y40, &r40), max_rel(&y11, &r11));
    println!("Robertson t=40: rel err {e40:.2e}, {s40:?}");
    println!("Robertson t=1e11: rel err {e11:.2e}, {s11:?}");
    assert!(e40 < 1e-6, "{y40:?}");
    assert!(e11 < 1e-6, "{y11:?}");
    assert_abs_diff_eq!(y11.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
    assert!(s11.accepted_steps < 400, "{s11:?}");
    // At most one Jacobian per attempted step (plus the first), two LUs
    // (real and complex) per factorisation.
    assert!(s11.jacobian_evals <= s11.accepted_steps + s11.rejected_steps + 1);
    assert_eq!(s11.lu_decompositions % 2, 0);
}

/// Jacobian and LU reuse: on a linear problem Newton converges at once
/// (`theta <= 0.001`), so the first Jacobian serves the whole run and the
/// LUs are redone only when the step size changes (measured at rtol 1e-9:
/// 1 Jacobian, 28 LUs, i.e. 14 step-size changes, in 1088 steps).
#[test]
fn jacobian_and_lus_are_reused() {
    let (_, s) = run_to(
        |_t, y: &[f64; 2]| [y[1], -y[0]],
        [1.0, 0.0],
        20.0 * PI,
        &opts(Method::Radau5, 1e-9, 1e-12),
    )
    .unwrap();
    println!("oscillator: {s:?}");
    assert_eq!(s.jacobian_evals, 1, "{s:?}");
    assert!(10 * s.lu_decompositions < s.accepted_steps, "{s:?}");
}

const MU: f64 = 1000.0;

fn van_der_pol(_t: f64, y: &[f64; 2]) -> [f64; 2] {
    [y[1], MU * (1.0 - y[0] * y[0]) * y[1] - y[0]]
}

/// Van der Pol, mu = 1000: one period (1614 s) in a few hundred steps, and
/// y(1000) against the SciPy Radau reference of `tests/rodas.rs`.
#[test]
fn van_der_pol_mu_1000() {
    let o = opts(Method::Radau5, 1e-6, 1e-9);
    let (_, s) = run_to(van_der_pol, [2.0, 0.0], 1614.0, &o).unwrap();
    let (y1000, _) = run_to(van_der_pol, [2.0, 0.0], 1000.0, &o).unwrap();
    println!("vdP mu=1000 one period: {s:?}; y(1000) = {y1000:?}");
    assert!(s.accepted_steps + s.rejected_steps < 1000, "{s:?}");
    let r1000 = [-1.8636462548081643, 7.535430865435212e-4];
    assert!(
        abs_diff_eq!(y1000[0], r1000[0], epsilon = 1e-4),
        "{y1000:?}"
    );
    assert!(
        abs_diff_eq!(y1000[1], r1000[1], epsilon = 1e-6),
        "{y1000:?}"
    );
}

/// Fixed-step global error (`h_max` binding, loose tolerance) on linear
/// problems, where the simplified Newton iteration with the exact Jacobian
/// solves the collocation system exactly: the error of `method` with
/// `steps` steps.
fn fixed_step_error(method: Method, steps: u32) -> f64 {
    let t_end = 5.0;
    let h = t_end / f64::from(steps);
    let o = Options {
        h_max: h,
        ..opts(method, 1e-1, 1e-1)
    };
    // Oscillator and decay.
    let (y, s) = run_to(
        |_t, y: &[f64; 3]| [y[1], -y[0], -y[2]],
        [1.0, 0.0, 1.0],
        t_end,
        &o,
    )
    .unwrap();
    assert_eq!(s.rejected_steps, 0, "{s:?}");
    assert!(s.accepted_steps <= u64::from(steps) + 1, "{s:?}");
    let exact = [t_end.cos(), -t_end.sin(), (-t_end).exp()];
    y.iter()
        .zip(&exact)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// The error ratios when halving `h` twice; order 5 gives 32.
fn halving_ratios(method: Method) -> (f64, f64) {
    let (e1, e2, e3) = (
        fixed_step_error(method, 20),
        fixed_step_error(method, 40),
        fixed_step_error(method, 80),
    );
    println!("{method:?}: errors {e1:.3e} {e2:.3e} {e3:.3e}");
    (e1 / e2, e2 / e3)
}

fn is_fifth_order((r1, r2): (f64, f64)) -> bool {
    (28.0..36.0).contains(&r1) && (28.0..36.0).contains(&r2)
}

#[test]
fn order_five_in_fixed_step_mode() {
    let r = halving_ratios(Method::Radau5);
    println!("Radau5 ratios {r:?}");
    assert!(is_fifth_order(r), "{r:?}");
}

/// Companion: the same check rejects a 4th-order method (RODAS, ratios ~16).
#[test]
fn order_check_rejects_a_fourth_order_method() {
    let r = halving_ratios(Method::Rodas4);
    println!("Rodas4 ratios {r:?}");
    assert!(!is_fifth_order(r), "{r:?}");
}

/// Tolerance proportionality on the oscillator (10 periods): the global
/// error follows rtol (`radau5.f`'s map `rtol' = 0.1 rtol^(2/3)` makes the
/// order-3 estimate track the order-5 solution), within 30 rtol.
#[test]
fn oscillator_error_follows_rtol() {
    for rtol in [1e-6, 1e-9, 1e-12] {
        let t_end = 20.0 * PI;
        let (y, s) = run_to(
            |_t, y: &[f64; 2]| [y[1], -y[0]],
            [1.0, 0.0],
            t_end,
            &opts(Method::Radau5, rtol, rtol * 1e-3),
        )
        .unwrap();
        let err = (y[0] - 1.0).abs().max(y[1].abs());
        println!(
            "oscillator rtol {rtol:e}: err {err:.2e} ({:.2} rtol), {s:?}",
            err / rtol
        );
        assert!(err < 30.0 * rtol, "{err}");
    }
}

/// Prothero–Robinson (`L = 1e6`): the step is set by `cos t`, not by
/// `1 / L` (measured 9 steps over 10 s at rtol 1e-8; RODAS 136). The step
/// ends are accurate to the controller's tolerance `rtol' = 0.1 rtol^(2/3)`
/// = 4.6e-7, not to rtol: measured 5.1e-7 (RODAS 6.1e-8), which the README
/// records.
#[test]
fn prothero_robinson_stiff_non_autonomous() {
    let o = opts(Method::Radau5, 1e-8, 1e-10);
    let mut f = infallible(|t: f64, y: &[f64; 1]| [-1e6 * (y[0] - t.cos()) - t.sin()]);
    let mut it = Integrator::new::<Infallible>(0.0, [1.0], &o).unwrap();
    it.start(&mut f, 10.0).unwrap();
    let mut end_err = 0.0f64;
    while it.t() < 10.0 {
        it.step(&mut f, 10.0).unwrap();
        end_err = end_err.max((it.y()[0] - it.t().cos()).abs());
    }
    println!(
        "Prothero-Robinson: step-end err {end_err:.2e}, {:?}",
        it.stats()
    );
    assert!(end_err < 1e-6, "{end_err}");
    assert!(it.stats().accepted_steps < 50, "{:?}", it.stats());
}

/// Dense output (the collocation polynomial) on an incommensurate grid,
/// and an event located on it.
#[test]
fn dense_output_and_event() {
    let rtol = 1e-10;
    let sol = solve(
        infallible(|_t, y: &[f64; 2]| [y[1], -y[0]]),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 0.0137).unwrap(),
        &opts(Method::Radau5, rtol, 1e-13),
        &mut [],
    )
    .unwrap();
    let err = sol
        .samples
        .iter()
        .map(|(t, y)| (y[0] - t.cos()).abs().max((y[1] + t.sin()).abs()))
        .fold(0.0, f64::max);
    println!(
        "dense output: max err {err:.2e} ({:.1} rtol), {:?}",
        err / rtol,
        sol.stats
    );
    assert!(err < 100.0 * rtol, "{err}");

    let mut ev = [Event::terminal(|_t, y: &[f64; 2]| y[0])];
    let sol = solve(
        infallible(|_t, y: &[f64; 2]| [y[1], -y[0]]),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 0.5).unwrap(),
        &opts(Method::Radau5, rtol, 1e-13),
        &mut ev,
    )
    .unwrap();
    let hit = sol.terminal.unwrap();
    println!("event: t_e - pi/2 = {:.2e}", hit.t - PI / 2.0);
    assert!(abs_diff_eq!(hit.t, PI / 2.0, epsilon = 1e-8), "{}", hit.t);
}

/// Sampled-data mode against the exact discretisation of `x' = -x + u`,
/// `u_k = -2.5 x_k`: `x_{k+1} = (e^{-T} - 2.5 (1 - e^{-T})) x_k`.
#[test]
fn zoh_with_radau() {
    let (dt, k) = (0.01, 2.5);
    let sol = simulate_zoh(
        |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
        |_t, x: &[f64; 1]| Ok::<_, Infallible>([-k * x[0]]),
        [1.0],
        Grid::new(0.0, 5.0, dt).unwrap(),
        &opts(Method::Radau5, 1e-9, 1e-12),
        &mut [],
    )
    .unwrap();
    let a = (-dt).exp() - k * (1.0 - (-dt).exp());
    let mut x = 1.0f64;
    let mut err = 0.0f64;
    for s in &sol.samples {
        err = err.max((s.x[0] - x).abs());
        x *= a;
    }
    println!("ZOH Radau5: err {err:.2e}, {:?}", sol.stats);
    assert!(err < 1e-9, "{err}");
}

/// Blow-up and field errors are typed.
#[test]
fn radau_failures_are_typed() {
    let r = solve(
        infallible(|_t, y: &[f64; 1]| [y[0] * y[0]]),
        [1.0],
        Grid::new(0.0, 2.0, 0.1).unwrap(),
        &opts(Method::Radau5, 1e-8, 1e-10),
        &mut [],
    );
    assert!(
        matches!(
            r,
            Err(SimError::StepSizeUnderflow { .. } | SimError::NonFiniteState { .. })
        ),
        "{r:?}"
    );
    let r = solve(
        |t, y: &[f64; 1]| if t < 0.5 { Ok([-y[0]]) } else { Err("out") },
        [1.0],
        Grid::new(0.0, 1.0, 0.1).unwrap(),
        &opts(Method::Radau5, 1e-8, 1e-10),
        &mut [],
    );
    assert!(
        matches!(r, Err(SimError::Field { source: "out", .. })),
        "{r:?}"
    );
}

/// A component that decays to 0 far below atol: the step ends stay
/// non-negative and the dense output within atol of them (measured
/// undershoot -5.9e-16 at atol 1e-12: interpolation error, kept; only a
/// negative subnormal value, rounding, is cleared to 0, as measured in
/// `nh3d certify`: `rho = -1.7e-322` on the polynomial and `-5e-324` at a
/// step end, which the law refuses).
#[test]
fn a_component_decaying_to_zero_stays_non_negative_at_step_ends() {
    let sol = solve(
        infallible(|_t, y: &[f64; 2]| [-1e6 * y[0], -y[1]]),
        [1.0, 1.0],
        Grid::new(0.0, 1.0, 1e-4).unwrap(),
        &opts(Method::Radau5, 1e-9, 1e-12),
        &mut [],
    )
    .unwrap();
    let min = sol
        .samples
        .iter()
        .map(|(_, y)| y[0])
        .fold(f64::INFINITY, f64::min);
    let (_, end) = sol.last();
    println!(
        "decay to 0: min dense value {min:e}, y(1) = {:e}, {:?}",
        end[0], sol.stats
    );
    assert!(min >= -1e-12, "{min:e}");
    assert!(end[0] >= 0.0 && end[0] < 1e-30, "{:e}", end[0]);
    assert_abs_diff_eq!(end[1], (-1f64).exp(), epsilon = 1e-8);
}
