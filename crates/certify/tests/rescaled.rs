//! The rescaled-time integration (`rescaled_field`) is the same ODE: on easy
//! trajectories, some with `|f|_inf > SPEED_LIMIT` at the start (so that
//! `tau != t`), the state at fixed physical times agrees with the unscaled
//! integration to the integration tolerance.

use nh3d_certify::rescaled_field;

/// The rescaling is off by default (`SPEED_LIMIT` is infinite); its machinery is
/// tested with a finite limit.
const SPEED_LIMIT: f64 = 10.0;
use nh3d_generated::{closed_loop_field, Gains, Spherical};
use nh3d_sim::{solve, Direction, Event, Grid, Options};

const GAINS: Gains = Gains {
    k1: 0.6,
    k2: 0.5,
    k3: 0.25,
    k4: 1.0,
    k5: 0.5,
};

fn opts(rtol: f64) -> Options {
    Options {
        rtol,
        atol: rtol * 1e-3,
        ..Options::default()
    }
}

/// State at `t` from the unscaled integration.
fn unscaled(ic: [f64; 5], t: f64, rtol: f64) -> [f64; 5] {
    let sol = solve(
        |_t: f64, y: &[f64; 5]| closed_loop_field(&Spherical::from_array(*y), &GAINS),
        ic,
        Grid::new(0.0, t, t).unwrap(),
        &opts(rtol),
        &mut [],
    )
    .unwrap();
    let (tf, y) = sol.last();
    assert_eq!(tf, t);
    y
}

/// State at physical time `t` from the rescaled integration (terminal event on
/// the carried t), and the tau reached.
fn rescaled(ic: [f64; 5], t: f64, rtol: f64) -> ([f64; 5], f64, f64) {
    let z0 = [ic[0], ic[1], ic[2], ic[3], ic[4], 0.0];
    let sol =
        solve(
            |_tau: f64, z: &[f64; 6]| rescaled_field(z, &GAINS, SPEED_LIMIT),
            z0,
            Grid::new(0.0, 1e4, 1e4).unwrap(),
            &opts(rtol),
            &mut [Event::terminal(move |_tau, z: &[f64; 6]| z[5] - t)
                .with_direction(Direction::Rising)],
        )
        .unwrap();
    let hit = sol.terminal.expect("t reached");
    let z = hit.y;
    ([z[0], z[1], z[2], z[3], z[4]], z[5], hit.t)
}

#[test]
fn rescaled_time_is_the_same_ode() {
    let ics = [
        [1.0, 0.3, -0.5, 0.2, 1.0],
        [0.05, -2.0, 2.5, -0.6, -1.2],
        [40.0, 1.0, 0.5, 0.9, 2.0],
        [120.0, -0.4, -2.9, -1.1, 0.3],
        [3.0, 0.2, 1.0, 1.37, -0.5],
    ];
    let rtol = 1e-10;
    let mut scaled_any = false;
    for ic in ics {
        for t in [0.5, 3.0, 10.0] {
            let a = unscaled(ic, t, rtol);
            let (b, tb, tau) = rescaled(ic, t, rtol);
            scaled_any |= tau > t * (1.0 + 1e-6);
            assert!(
                (tb - t).abs() < 1e-9 * (1.0 + t),
                "{ic:?} t={t}: carried t {tb}"
            );
            // The event is located to ~1e-12 in tau, i.e. <= 1e-12 in t; the
            // states then agree to the global error of both runs.
            let scale = ic.iter().fold(1.0_f64, |m, x| m.max(x.abs()));
            for k in 0..5 {
                let d = (a[k] - b[k]).abs();
                assert!(
                    d <= 1e-6 * scale,
                    "{ic:?} t={t} component {k}: unscaled {} rescaled {} (diff {d:e}, tau {tau})",
                    a[k],
                    b[k]
                );
            }
            let va = nh3d_generated::lyapunov(&Spherical::from_array(a), &GAINS).unwrap();
            let vb = nh3d_generated::lyapunov(&Spherical::from_array(b), &GAINS).unwrap();
            assert!((va - vb).abs() <= 1e-7 * va, "{ic:?} t={t}: V {va} vs {vb}");
        }
    }
    // At least one case really ran with tau != t.
    assert!(scaled_any);
}

#[test]
fn rescaled_field_is_capped() {
    let z = [500.0, 1.0, 0.5, 1.4, 2.0, 0.0];
    let f = rescaled_field(&z, &GAINS, SPEED_LIMIT).unwrap();
    let m = f[..5].iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    assert!((m - SPEED_LIMIT).abs() <= 1e-12 * SPEED_LIMIT, "{f:?}");
    assert!(f[5] > 0.0 && f[5] < 1.0);
    let z = [0.1, 0.1, 0.1, 0.1, 0.1, 0.0];
    let f = rescaled_field(&z, &GAINS, SPEED_LIMIT).unwrap();
    assert_eq!(f[5], 1.0);
}
