//! The Rosenbrock method RODAS (`Method::Rodas4`) and stiffness-aware
//! switching (`Method::Auto`): Robertson's kinetics against published
//! reference values, Van der Pol with mu = 1000 against DOP853, the
//! convergence order, dense output, events, the sampled-data mode.
//!
//! Measured numbers quoted in the comments are printed by the tests
//! (`cargo test -p nh3d-sim --test rodas -- --nocapture`).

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

/// Robertson's problem (Robertson 1966; Hairer & Wanner, *Solving ODEs II*,
/// §IV.1 and §IV.10). References:
/// - `t = 40`: `(0.7158270687, 9.185534764e-6, 0.2841637457)`, the values
///   of Hairer & Wanner §IV.1 (reproduced by independent Radau runs to 12
///   digits);
/// - `t = 1e11`: `(0.2083340149701255e-7, 0.8333360770334713e-13,
///   0.9999999791665050)`, the reference solution of the IVP test set
///   (Mazzia & Magherini, *Test Set for IVP Solvers*, problem ROBER, also
///   in Hairer's `testset`).
///
/// The tiny components need an absolute tolerance far below them (1e-20)
/// to be accurate to 1e-6 relative. Measured at rtol 1e-6: 1.1e-7 relative
/// at t = 40 in 131 steps, 7.3e-8 at t = 1e11 in 495 steps (0 rejected).
#[test]
fn robertson_matches_the_literature_to_1e_6_relative() {
    let o = opts(Method::Rodas4, 1e-6, 1e-20);
    let (y40, s40) = run_to(robertson, [1.0, 0.0, 0.0], 40.0, &o).unwrap();
    let r40 = [0.7158270687, 9.185534764e-6, 0.2841637457];
    let e40 = max_rel(&y40, &r40);
    let (y11, s11) = run_to(robertson, [1.0, 0.0, 0.0], 1e11, &o).unwrap();
    let r11 = [
        0.2083340149701255e-7,
        0.8333360770334713e-13,
        0.9999999791665050,
    ];
    let e11 = max_rel(&y11, &r11);
    println!("Robertson t=40: rel err {e40:.2e}, {s40:?}");
    println!("Robertson t=1e11: rel err {e11:.2e}, {s11:?}");
    assert!(e40 < 1e-6, "{y40:?}");
    assert!(e11 < 1e-6, "{y11:?}");
    // Mass is conserved (the method is linearly invariant).
    assert_abs_diff_eq!(y11.iter().sum::<f64>(), 1.0, epsilon = 1e-12);
    // A small number of steps over 11 decades of time.
    assert!(s40.accepted_steps < 200, "{s40:?}");
    assert!(s11.accepted_steps < 700, "{s11:?}");
    assert_eq!(s11.jacobian_evals, s11.accepted_steps);
    assert_eq!(
        s11.lu_decompositions,
        s11.accepted_steps + s11.rejected_steps
    );
    // Cost model: 2 at the start, 6 per accepted and 5 per rejected step,
    // N + 1 = 4 per Jacobian.
    assert_eq!(
        s11.field_evals,
        2 + 6 * s11.accepted_steps + 5 * s11.rejected_steps + 4 * s11.jacobian_evals
    );
}

/// The explicit methods cannot do Robertson's problem on a long interval.
#[test]
fn robertson_exhausts_dop853() {
    let o = Options {
        max_steps: 20_000,
        ..opts(Method::Dop853, 1e-6, 1e-12)
    };
    let r = run_to(robertson, [1.0, 0.0, 0.0], 1e5, &o);
    assert!(matches!(r, Err(SimError::TooManySteps { .. })), "{r:?}");
}

const MU: f64 = 1000.0;

fn van_der_pol(_t: f64, y: &[f64; 2]) -> [f64; 2] {
    [y[1], MU * (1.0 - y[0] * y[0]) * y[1] - y[0]]
}

/// One period of the relaxation oscillation, `T ≈ (3 - 2 ln 2) mu + 7.01
/// mu^(-1/3) ≈ 1614`.
const VDP_PERIOD: f64 = 1614.0;

/// Van der Pol, mu = 1000, over one period: RODAS in a few hundred steps,
/// DOP853 in vastly more (its step is bounded by stability, `h |lambda| <
/// 6`, on the slow branches), and both agree at t = 1000 (a slow phase)
/// with the SciPy Radau reference `(-1.8636462548081643,
/// 7.535430865435212e-4)`.
#[test]
fn van_der_pol_mu_1000_rodas_vs_dop853() {
    let o = opts(Method::Rodas4, 1e-6, 1e-9);
    let (_, sr) = run_to(van_der_pol, [2.0, 0.0], VDP_PERIOD, &o).unwrap();
    let (y1000, _) = run_to(van_der_pol, [2.0, 0.0], 1000.0, &o).unwrap();
    let od = opts(Method::Dop853, 1e-6, 1e-9);
    let (_, sd) = run_to(van_der_pol, [2.0, 0.0], VDP_PERIOD, &od).unwrap();
    let ratio_steps = (sd.accepted_steps + sd.rejected_steps) as f64
        / (sr.accepted_steps + sr.rejected_steps) as f64;
    let ratio_evals = sd.field_evals as f64 / sr.field_evals as f64;
    println!("vdP mu=1000 one period: RODAS {sr:?}");
    println!("vdP mu=1000 one period: DOP853 {sd:?}");
    println!("ratios: steps {ratio_steps:.0}, field evals {ratio_evals:.0}");
    println!("RODAS y(1000) = {y1000:?}");
    assert!(sr.accepted_steps + sr.rejected_steps < 1000, "{sr:?}");
    assert!(ratio_steps > 100.0, "{ratio_steps}");
    assert!(ratio_evals > 100.0, "{ratio_evals}");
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

/// Fixed-step RODAS (`h_max` binding, loose tolerance): the global error
/// falls by ~16 when `h` is halved (order 4).
fn fixed_step_error<const N: usize>(
    f: fn(f64, &[f64; N]) -> [f64; N],
    y0: [f64; N],
    t_end: f64,
    exact: [f64; N],
    steps: u32,
) -> f64 {
    let h = t_end / f64::from(steps);
    let o = Options {
        h_max: h,
        ..opts(Method::Rodas4, 1e-1, 1e-1)
    };
    let (y, s) = run_to(f, y0, t_end, &o).unwrap();
    assert_eq!(s.rejected_steps, 0);
    assert!(s.accepted_steps <= u64::from(steps) + 1, "{s:?}");
    y.iter()
        .zip(&exact)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

#[test]
fn order_four_in_fixed_step_mode() {
    // Non-autonomous scalar: y' = y cos t, y = exp(sin t) (exercises df/dt).
    let na = |n| {
        fixed_step_error(
            |t, y: &[f64; 1]| [y[0] * t.cos()],
            [1.0],
            5.0,
            [5f64.sin().exp()],
            n,
        )
    };
    // Autonomous nonlinear with a closed form: y' = -y^2, y = 1 / (1 + t),
    // paired with the oscillator.
    let au = |n| {
        fixed_step_error(
            |_t, y: &[f64; 3]| [-y[0] * y[0], y[2], -y[1]],
            [1.0, 1.0, 0.0],
            5.0,
            [1.0 / 6.0, 5f64.cos(), -5f64.sin()],
            n,
        )
    };
    let decay = |n| fixed_step_error(|_t, y: &[f64; 1]| [-y[0]], [1.0], 5.0, [(-5f64).exp()], n);
    for (name, e) in [
        ("autonomous", &au as &dyn Fn(u32) -> f64),
        ("decay", &decay),
    ] {
        let (e1, e2, e3) = (e(40), e(80), e(160));
        let (r1, r2) = (e1 / e2, e2 / e3);
        println!("order test {name}: errors {e1:.3e} {e2:.3e} {e3:.3e}, ratios {r1:.2} {r2:.2}");
        assert!((14.0..18.0).contains(&r1), "{name}: {r1}");
        assert!((14.0..18.0).contains(&r2), "{name}: {r2}");
    }
    // The non-autonomous problem converges faster than h^4 at these step
    // sizes (measured ratios 35, 29, 27 for n = 20 -> 40 -> 80 -> 160):
    // at least 4th order.
    let (e1, e2, e3) = (na(40), na(80), na(160));
    println!("order test y'=y cos t: errors {e1:.3e} {e2:.3e} {e3:.3e}");
    assert!(e1 / e2 > 14.0 && e2 / e3 > 14.0);
}

/// A stiff, non-autonomous linear problem (Prothero–Robinson):
/// `y' = -L (y - cos t) - sin t`, `y = cos t`, `L = 1e6`; RODAS takes steps
/// set by the accuracy of `cos t`, not by `1 / L`. The step ends are
/// accurate (measured max 6.1e-8 at rtol 1e-8); the 3rd-order continuous
/// extension is much less so on this problem (measured 4.2e-3 on a 0.37
/// grid, worst inside long steps near s = 0.2), which the README records.
#[test]
fn prothero_robinson_stiff_non_autonomous() {
    let o = opts(Method::Rodas4, 1e-8, 1e-10);
    let mut f = infallible(|t: f64, y: &[f64; 1]| [-1e6 * (y[0] - t.cos()) - t.sin()]);
    let mut it = Integrator::new::<Infallible>(0.0, [1.0], &o).unwrap();
    it.start(&mut f, 10.0).unwrap();
    let mut end_err = 0.0f64;
    while it.t() < 10.0 {
        it.step(&mut f, 10.0).unwrap();
        end_err = end_err.max((it.y()[0] - it.t().cos()).abs());
    }
    let sol = solve(
        infallible(|t: f64, y: &[f64; 1]| [-1e6 * (y[0] - t.cos()) - t.sin()]),
        [1.0],
        Grid::new(0.0, 10.0, 0.37).unwrap(),
        &o,
        &mut [],
    )
    .unwrap();
    let dense_err = sol
        .samples
        .iter()
        .map(|(t, y)| (y[0] - t.cos()).abs())
        .fold(0.0, f64::max);
    println!(
        "Prothero-Robinson: step-end err {end_err:.2e}, dense err {dense_err:.2e}, {:?}",
        it.stats()
    );
    assert!(end_err < 1e-7, "{end_err}");
    assert!(dense_err < 1e-2, "{dense_err}");
    assert!(it.stats().accepted_steps < 500, "{:?}", it.stats());
}

/// Dense output on an incommensurate grid (3rd-order continuous extension)
/// and an event located on it, for the oscillator.
#[test]
fn dense_output_and_event() {
    let rtol = 1e-10;
    let sol = solve(
        infallible(|_t, y: &[f64; 2]| [y[1], -y[0]]),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 0.0137).unwrap(),
        &opts(Method::Rodas4, rtol, 1e-13),
        &mut [],
    )
    .unwrap();
    let err = sol
        .samples
        .iter()
        .map(|(t, y)| (y[0] - t.cos()).abs().max((y[1] + t.sin()).abs()))
        .fold(0.0, f64::max);
    println!(
        "dense output: max err {err:.2e} ({:.1} rtol), {} samples, {:?}",
        err / rtol,
        sol.samples.len(),
        sol.stats
    );
    assert!(sol.samples.len() > 700);
    assert!(err < 100.0 * rtol, "{err}");

    let mut ev = [Event::terminal(|_t, y: &[f64; 2]| y[0])];
    let sol = solve(
        infallible(|_t, y: &[f64; 2]| [y[1], -y[0]]),
        [1.0, 0.0],
        Grid::new(0.0, 10.0, 0.5).unwrap(),
        &opts(Method::Rodas4, rtol, 1e-13),
        &mut ev,
    )
    .unwrap();
    let hit = sol.terminal.unwrap();
    println!("event: t_e - pi/2 = {:.2e}", hit.t - PI / 2.0);
    assert!(abs_diff_eq!(hit.t, PI / 2.0, epsilon = 1e-8), "{}", hit.t);
    assert_eq!(sol.last().0, hit.t);
}

/// The continuous extension has order 3: its error at mid-step falls like
/// h^4 (local), i.e. by ~16 when the (fixed) step is halved.
#[test]
fn dense_output_local_order() {
    let mid_err = |h: f64| {
        let o = Options {
            h_max: h,
            ..opts(Method::Rodas4, 1e-1, 1e-1)
        };
        let mut f = infallible(|_t, y: &[f64; 1]| [-y[0]]);
        let mut it = Integrator::new::<Infallible>(0.0, [1.0], &o).unwrap();
        it.start(&mut f, 1.0).unwrap();
        it.step(&mut f, 1.0).unwrap();
        let (t0, t1) = (it.t_prev(), it.t());
        assert_abs_diff_eq!(t1 - t0, h, epsilon = 1e-15);
        // Local: compare with the exact flow from the step's start.
        let tm = t0 + 0.4 * h;
        let y0 = 1.0; // first step starts at y(0) = 1
        (it.dense(tm)[0] - y0 * (-(tm - t0)).exp()).abs()
    };
    let (e1, e2) = (mid_err(0.2), mid_err(0.1));
    println!("dense local error {e1:.3e} {e2:.3e} ratio {:.2}", e1 / e2);
    assert!((12.0..40.0).contains(&(e1 / e2)), "{}", e1 / e2);
}

/// Sampled-data mode with RODAS against the exact discretisation of
/// `x' = -x + u`, `u_k = -2.5 x_k`.
#[test]
fn zoh_with_rodas() {
    let (dt, k) = (0.01, 2.5);
    let sol = simulate_zoh(
        |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
        |_t, x: &[f64; 1]| Ok::<_, Infallible>([-k * x[0]]),
        [1.0],
        Grid::new(0.0, 5.0, dt).unwrap(),
        &opts(Method::Rodas4, 1e-9, 1e-12),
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
    println!("ZOH RODAS: err {err:.2e}, {:?}", sol.stats);
    assert!(err < 1e-9, "{err}");
}

/// `Auto` switches to RODAS on Van der Pol with mu = 1000 early in the run
/// (the first slow branch) and then costs about as much as RODAS alone.
#[test]
fn auto_switches_on_van_der_pol() {
    let oa = opts(Method::Auto, 1e-6, 1e-9);
    let (ya, sa) = run_to(van_der_pol, [2.0, 0.0], 1000.0, &oa).unwrap();
    let or = opts(Method::Rodas4, 1e-6, 1e-9);
    let (yr, sr) = run_to(van_der_pol, [2.0, 0.0], 1000.0, &or).unwrap();
    println!("Auto vdP: {sa:?}");
    println!("Rodas4 vdP: {sr:?}");
    let ts = sa.stiff_switch_t.expect("Auto must switch on vdP mu=1000");
    assert!(ts > 0.0 && ts < 10.0, "{ts}");
    assert!(sa.jacobian_evals > 0 && sa.lu_decompositions > 0);
    assert!(sa.field_evals < 2 * sr.field_evals, "{sa:?} vs {sr:?}");
    assert!(abs_diff_eq!(ya[0], yr[0], epsilon = 1e-4), "{ya:?} {yr:?}");
    assert_eq!(sr.stiff_switch_t, None);
}

/// `Auto` does not switch on the (non-stiff) harmonic oscillator and then
/// takes exactly DOP853's steps.
#[test]
fn auto_does_not_switch_on_the_oscillator() {
    let run = |m| {
        solve(
            infallible(|_t, y: &[f64; 2]| [y[1], -y[0]]),
            [1.0, 0.0],
            Grid::new(0.0, 20.0 * PI, 0.1).unwrap(),
            &opts(m, 1e-9, 1e-12),
            &mut [],
        )
        .unwrap()
    };
    let (a, d) = (run(Method::Auto), run(Method::Dop853));
    assert_eq!(a.stats.stiff_switch_t, None);
    assert_eq!(a.stats.jacobian_evals, 0);
    assert_eq!(a.stats, d.stats);
    assert_eq!(a.samples, d.samples);
}

#[test]
fn integrator_reports_the_active_method() {
    let o = opts(Method::Auto, 1e-6, 1e-9);
    let mut f = infallible(van_der_pol);
    let mut it = Integrator::new::<Infallible>(0.0, [2.0, 0.0], &o).unwrap();
    assert_eq!(it.active_method(), Method::Dop853);
    it.start(&mut f, 100.0).unwrap();
    while it.t() < 100.0 && it.active_method() == Method::Dop853 {
        it.step(&mut f, 100.0).unwrap();
    }
    assert_eq!(it.active_method(), Method::Rodas4);
    it.step(&mut f, 100.0).unwrap();
    assert!(it.stats().stiff_switch_t.is_some());
    assert!(it.dense_ready());
}

/// Field errors and blow-up are typed with RODAS too.
#[test]
fn rodas_failures_are_typed() {
    let r = solve(
        infallible(|_t, y: &[f64; 1]| [y[0] * y[0]]),
        [1.0],
        Grid::new(0.0, 2.0, 0.1).unwrap(),
        &opts(Method::Rodas4, 1e-8, 1e-10),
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
        &opts(Method::Rodas4, 1e-8, 1e-10),
        &mut [],
    );
    assert!(
        matches!(r, Err(SimError::Field { source: "out", .. })),
        "{r:?}"
    );
}
