//! Sampled-data (zero-order-hold) mode against the exact discrete-time solution.

use approx::{abs_diff_eq, assert_abs_diff_eq};
use nh3d_sim::{simulate_zoh, Event, Grid, Options, SimError};
use std::convert::Infallible;

/// x' = -x + u, u_k = -k x_k held over T: x_{k+1} = (e^{-T} - k (1 - e^{-T})) x_k.
#[test]
fn scalar_linear_plant_matches_exact_discretisation() {
    let (gain, period, t_end) = (2.5, 0.01, 5.0);
    let sol = simulate_zoh(
        |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
        |_t, x: &[f64; 1]| Ok::<_, Infallible>([-gain * x[0]]),
        [1.0],
        Grid::new(0.0, t_end, period).unwrap(),
        &Options::default(),
        &mut [],
    )
    .unwrap();
    assert_eq!(sol.samples.len(), 501);
    let a = (-period).exp() - gain * (1.0 - (-period).exp());
    let mut x = 1.0;
    let mut worst: f64 = 0.0;
    for (k, s) in sol.samples.iter().enumerate() {
        assert_abs_diff_eq!(s.t, k as f64 * period, epsilon = 1e-12);
        worst = worst.max((s.x[0] - x).abs());
        assert_eq!(s.u[0], -gain * s.x[0]);
        x *= a;
    }
    assert!(worst < 1e-9, "max deviation {worst:e}");
    assert_eq!(sol.samples.last().unwrap().t, t_end);
    assert_eq!(sol.stats.controller_evals, 501);
    assert!(sol.terminal.is_none());
}

/// The held input is piecewise constant, so over one period the exact
/// solution is x(t) = u + (x_k - u) e^{-(t - t_k)}; a terminal event inside
/// a period must be located on it.
#[test]
fn event_inside_a_period() {
    let (gain, period) = (1.0, 0.1);
    let sol = simulate_zoh(
        |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
        |_t, x: &[f64; 1]| Ok::<_, Infallible>([-gain * x[0]]),
        [1.0],
        Grid::new(0.0, 10.0, period).unwrap(),
        &Options::with_tolerances(1e-12, 1e-15),
        &mut [Event::terminal(|_t, x: &[f64; 1]| x[0] - 0.5)],
    )
    .unwrap();
    let hit = sol.terminal.unwrap();
    // Reconstruct exactly: find the period containing the crossing.
    let a = (-period).exp() - gain * (1.0 - (-period).exp());
    let mut xk: f64 = 1.0;
    let mut k = 0;
    loop {
        let next = xk * a;
        if next < 0.5 {
            break;
        }
        xk = next;
        k += 1;
    }
    let u = -gain * xk;
    let tau = -((0.5 - u) / (xk - u)).ln();
    let t_exact = k as f64 * period + tau;
    assert!(
        abs_diff_eq!(hit.t, t_exact, epsilon = 1e-10),
        "{} vs {t_exact}",
        hit.t
    );
    let last = sol.samples.last().unwrap();
    assert_eq!(last.t, hit.t);
    assert_abs_diff_eq!(last.u[0], u, epsilon = 1e-12);
}

#[derive(Debug, PartialEq)]
struct Refused;

#[test]
fn controller_error_and_non_finite_input() {
    let r = simulate_zoh(
        |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
        |t, x: &[f64; 1]| if t < 0.25 { Ok([-x[0]]) } else { Err(Refused) },
        [1.0],
        Grid::new(0.0, 1.0, 0.1).unwrap(),
        &Options::default(),
        &mut [],
    );
    match r {
        Err(SimError::Field { t, source }) => {
            assert_eq!(source, Refused);
            assert_abs_diff_eq!(t, 0.3, epsilon = 1e-12);
        }
        other => panic!("expected controller error, got {other:?}"),
    }
    let r = simulate_zoh(
        |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
        |_t, _x: &[f64; 1]| Ok::<_, Infallible>([f64::NAN]),
        [1.0],
        Grid::new(0.0, 1.0, 0.1).unwrap(),
        &Options::default(),
        &mut [],
    );
    assert!(matches!(r, Err(SimError::NonFiniteInput { t }) if t == 0.0));
}

/// A 2-state plant with a 2-input controller: double integrator with PD
/// feedback, compared with the exact ZOH discretisation (matrix exponential
/// of a nilpotent matrix).
#[test]
fn double_integrator_pd() {
    let (kp, kd, period) = (4.0, 3.0, 0.05);
    let sol = simulate_zoh(
        |_t, x: &[f64; 2], u: &[f64; 2]| [x[1] + u[1], u[0]],
        |_t, x: &[f64; 2]| Ok::<_, Infallible>([-kp * x[0] - kd * x[1], 0.0]),
        [1.0, 0.0],
        Grid::new(0.0, 3.0, period).unwrap(),
        &Options::default(),
        &mut [],
    )
    .unwrap();
    let mut x = [1.0, 0.0];
    let mut worst: f64 = 0.0;
    for s in &sol.samples {
        worst = worst.max((s.x[0] - x[0]).abs()).max((s.x[1] - x[1]).abs());
        let u = -kp * x[0] - kd * x[1];
        x = [
            x[0] + period * x[1] + 0.5 * period * period * u,
            x[1] + period * u,
        ];
    }
    assert!(worst < 1e-9, "{worst:e}");
}

/// `zoh_keep_every = k` keeps instants 0, k, 2k, ... and the last, each equal
/// to the full run's sample there (the integration is the same); 0 is refused.
#[test]
fn keep_every_decimates_the_samples_without_changing_them() {
    let run = |keep: usize| {
        simulate_zoh(
            |_t, x: &[f64; 1], u: &[f64; 1]| [-x[0] + u[0]],
            |_t, x: &[f64; 1]| Ok::<_, Infallible>([-2.5 * x[0]]),
            [1.0],
            Grid::new(0.0, 5.0, 0.01).unwrap(),
            &Options {
                zoh_keep_every: keep,
                ..Options::default()
            },
            &mut [],
        )
    };
    let full = run(1).unwrap();
    let kept = run(7).unwrap();
    let want: Vec<usize> = (0..501).filter(|k| k % 7 == 0 || *k == 500).collect();
    assert_eq!(kept.samples.len(), want.len());
    for (s, &k) in kept.samples.iter().zip(&want) {
        assert_eq!(*s, full.samples[k], "instant {k}");
    }
    assert_eq!(kept.stats.controller_evals, full.stats.controller_evals);
    assert!(matches!(run(0), Err(SimError::Invalid(_))));
}
