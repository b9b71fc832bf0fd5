//! The closed loop makes dV/dt = -W (eq:Vdo): checked numerically with a
//! finite-difference gradient of V (eq:V_def) at seeded random states, and a
//! negative test showing the same check catches a perturbed input.

mod common;

use common::{fd_gradient, random_gains, random_state, Rng};
use nh3d_law::{closed_loop_field, decay, law, lyapunov, open_loop_field, Gains, Spherical};

const STATES: usize = 4000;

/// Relative tolerance of the identity, `|grad V . f + W| <= TOL * scale` with
/// `scale = sum_i |dV/dx_i f_i| + W`. The 5-point stencil with h = 2.5e-4
/// has truncation error ~ h^4 |V^(5)| / 30 (about 2e-12 relative at the worst
/// state found with |zeta| <= 1.3; halving h cut the residual 16x there,
/// confirming it is truncation, not a defect of the law) and rounding error
/// ~ eps |V| / h ~ 1e-12 |V|. Measured worst over the 4000 states: about
/// 1.4e-11 (printed with --nocapture); TOL = 1e-9 leaves a ~70x margin and is
/// far below the relative residual a perturbed input produces (about 1e-2 at
/// the fixed state of the negative test).
const TOL: f64 = 1e-9;

fn v_of(g: &Gains) -> impl Fn(&[f64; 5]) -> f64 + '_ {
    move |x: &[f64; 5]| lyapunov(&Spherical::from_array(*x), g).expect("V defined near sample")
}

/// (residual, scale) of grad V . f + W for a given field f.
fn identity_residual(s: &Spherical, g: &Gains, f: &[f64; 5]) -> (f64, f64) {
    let grad = fd_gradient(v_of(g), &s.to_array());
    let w = decay(s, g).unwrap();
    let terms: Vec<f64> = grad.iter().zip(f).map(|(a, b)| a * b).collect();
    let dv: f64 = terms.iter().sum();
    let scale = terms.iter().map(|t| t.abs()).sum::<f64>() + w;
    (dv + w, scale)
}

#[test]
fn closed_loop_dv_dt_equals_minus_decay() {
    let mut rng = Rng::new(0x5eed_0001);
    let mut worst: f64 = 0.0;
    let mut worst_state = None;
    for _ in 0..STATES {
        let s = random_state(&mut rng);
        let g = random_gains(&mut rng);
        let f = closed_loop_field(&s, &g).unwrap();
        let (res, scale) = identity_residual(&s, &g, &f);
        let rel = res.abs() / scale;
        if rel > worst {
            worst = rel;
            worst_state = Some((s, g));
        }
        assert!(
            rel <= TOL,
            "identity fails at {s:?}, {g:?}: relative residual {rel:e}"
        );
    }
    println!("closed loop identity: worst relative residual {worst:e} over {STATES} states at {worst_state:?}");
}

#[test]
fn decay_bounds_v_as_in_eq_vdot_bound() {
    // eq:Vdot_bound: W >= 2 c V with c = min(k1, k1 k2, k1 k3, k4, k5)
    let mut rng = Rng::new(0x5eed_0002);
    for _ in 0..STATES {
        let s = random_state(&mut rng);
        let g = random_gains(&mut rng);
        let c = g.k1.min(g.k1 * g.k2).min(g.k1 * g.k3).min(g.k4).min(g.k5);
        let v = lyapunov(&s, &g).unwrap();
        let w = decay(&s, &g).unwrap();
        assert!(
            w >= 2.0 * c * v * (1.0 - 1e-12),
            "{s:?} {g:?}: W = {w}, 2cV = {}",
            2.0 * c * v
        );
    }
}

#[test]
fn open_loop_with_the_law_is_the_closed_loop() {
    let mut rng = Rng::new(0x5eed_0003);
    let mut worst: f64 = 0.0;
    for _ in 0..STATES {
        let s = random_state(&mut rng);
        if s.rho == 0.0 {
            continue;
        }
        let g = random_gains(&mut rng);
        let u = law(&s, &g).unwrap();
        let open = open_loop_field(&s, [u.v, u.q, u.r_tilde]).unwrap();
        let closed = closed_loop_field(&s, &g).unwrap();
        for (a, b) in open.iter().zip(&closed) {
            let d = (a - b).abs() / (1.0 + b.abs());
            worst = worst.max(d);
            assert!(d <= 1e-13, "{s:?}: open {open:?} closed {closed:?}");
        }
    }
    println!("open vs closed loop field: worst relative difference {worst:e}");
}

/// Negative test: the identity check is not vacuous. Perturbing the pitch
/// rate by 0.1 (and separately the yaw rate) changes dV/dt by
/// 0.1 dV/dtheta = 0.1 e2 (resp. -0.1 dV/dgamma = -0.1 e1), which the check
/// must flag at (nearly) every state.
#[test]
fn identity_check_detects_a_perturbed_input() {
    let mut rng = Rng::new(0x5eed_0004);
    let (mut tried, mut caught_q, mut caught_r) = (0usize, 0usize, 0usize);
    for _ in 0..STATES / 4 {
        let s = random_state(&mut rng);
        if s.rho == 0.0 {
            continue;
        }
        let g = random_gains(&mut rng);
        let u = law(&s, &g).unwrap();
        tried += 1;
        let f = open_loop_field(&s, [u.v, u.q + 0.1, u.r_tilde]).unwrap();
        let (res, scale) = identity_residual(&s, &g, &f);
        if res.abs() > TOL * scale {
            caught_q += 1;
        }
        let f = open_loop_field(&s, [u.v, u.q, u.r_tilde + 0.1]).unwrap();
        let (res, scale) = identity_residual(&s, &g, &f);
        if res.abs() > TOL * scale {
            caught_r += 1;
        }
    }
    println!(
        "perturbed input detected: q + 0.1 at {caught_q}/{tried}, r~ + 0.1 at {caught_r}/{tried}"
    );
    // misses are only possible where |e2| (resp. |e1|) is below ~1e-7 * scale
    assert!(
        caught_q as f64 >= 0.99 * tried as f64,
        "q: {caught_q}/{tried}"
    );
    assert!(
        caught_r as f64 >= 0.99 * tried as f64,
        "r: {caught_r}/{tried}"
    );

    // and at a fixed state the failure is gross, not marginal
    let s = Spherical {
        rho: 1.0,
        delta: 0.5,
        gamma: 0.3,
        zeta: 0.2,
        theta: -0.4,
    };
    let g = Gains::PAPER;
    let u = law(&s, &g).unwrap();
    let f = open_loop_field(&s, [u.v, u.q + 0.1, u.r_tilde]).unwrap();
    let (res, scale) = identity_residual(&s, &g, &f);
    println!(
        "perturbed q at a fixed state: relative residual {:e}",
        res.abs() / scale
    );
    assert!(
        res.abs() > 1e4 * TOL * scale,
        "residual {res:e}, scale {scale:e}"
    );
}
