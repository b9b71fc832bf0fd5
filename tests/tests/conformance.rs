//! Generated vs hand-written vs 50-digit reference, one generic suite.

use approx::{assert_relative_ne, relative_eq};
use nh3d_conformance::*;

/// Each implementation must be within 1e-13 of the 50-digit truth
/// (normwise relative, golden tests below).
const AGREEMENT_TOL: f64 = 1e-13;
/// Two implementations each within `AGREEMENT_TOL` of the truth differ by at
/// most twice that (triangle inequality); the million-state comparison has no
/// 50-digit truth, so it is held to this bound.
const PAIR_TOL: f64 = 2.0 * AGREEMENT_TOL;

#[derive(Default, Debug)]
struct Worst {
    err: f64,
    at: Option<(Kind, State, GainVec)>,
}

/// Error measure for the agreement test: the normwise relative error, divided
/// by max(1, tan^2 zeta). Near the singular set the printed law is a sum of
/// terms of order tan^4(zeta) that cancel to a result several orders smaller,
/// so any f64 evaluation of it (both implementations alike, see the 50-digit
/// comparison) carries a relative error growing like tan^2(zeta) * eps. Away
/// from the barrier (tan^2 zeta <= 1) this is the plain normwise error.
fn conditioned(err: f64, zeta: f64) -> f64 {
    err / zeta.tan().powi(2).max(1.0)
}

#[test]
fn generated_and_reference_agree_on_a_million_states() {
    let n = 1_000_000;
    let mut worst = Worst::default();
    let mut worst_plain = Worst::default();
    let mut compared = 0usize;
    for (kind, s, g) in sample(n, 0x5eed_0001) {
        let a = Generated::law(s, g);
        let b = Reference::law(s, g);
        match (a, b) {
            (Ok(a), Ok(b)) => {
                let plain = normwise_rel(&a, &b);
                let e = conditioned(plain, s[3]);
                compared += 1;
                if e > worst.err || e.is_nan() {
                    worst = Worst {
                        err: e,
                        at: Some((kind, s, g)),
                    };
                }
                if s[3].cos() >= 1e-4 && plain > worst_plain.err {
                    worst_plain = Worst {
                        err: plain,
                        at: Some((kind, s, g)),
                    };
                }
            }
            (Err(x), Err(y)) => assert_eq!(x, y, "both refuse {s:?}, with different errors"),
            (a, b) => panic!("only one implementation accepts {s:?} {g:?}: {a:?} vs {b:?}"),
        }
    }
    println!("generated vs reference: {compared} of {n} states compared");
    println!(
        "  worst normwise relative error / max(1, tan^2 zeta): {:.3e} at {:?}",
        worst.err, worst.at
    );
    println!(
        "  worst plain normwise relative error with cos(zeta) >= 1e-4: {:.3e} at {:?}",
        worst_plain.err, worst_plain.at
    );
    assert!(compared > n * 9 / 10);
    assert!(
        worst.err <= PAIR_TOL,
        "worst {:.3e} at {:?}",
        worst.err,
        worst.at
    );
}

#[test]
fn the_agreement_measure_detects_a_wrong_law() {
    let s = [1.2, 0.3, -0.4, 0.5, 0.6];
    let a = Generated::law(s, PAPER_GAINS).unwrap();
    let mut b = Reference::law(s, PAPER_GAINS).unwrap();
    assert!(conditioned(normwise_rel(&a, &b), s[3]) <= PAIR_TOL);
    b[2] *= 1.0 + 1e-11;
    assert!(conditioned(normwise_rel(&a, &b), s[3]) > PAIR_TOL);
}

fn golden_suite<I: LawImpl>() -> (f64, f64, f64) {
    let rows = golden();
    assert!(rows.len() >= 2000);
    let (mut wu, mut wv, mut we) = (0.0f64, 0.0f64, 0.0f64);
    for row in &rows {
        let u = I::law(row.state, row.gains)
            .unwrap_or_else(|e| panic!("{}: {e} at {:?}", I::NAME, row.state));
        let v = I::lyapunov(row.state, row.gains).expect("V");
        let e = I::errors(row.state, row.gains).expect("errors");
        wu = wu.max(normwise_rel(&u, &row.inputs));
        wv = wv.max(normwise_rel(&[v], &[row.v_lyap]));
        // e1, e2 are differences of O(|gamma|) quantities: their f64 error is
        // absolute, so it is measured against the size of the angles.
        let angle_scale = 1.0 + row.state[2].abs().max(row.state[4].abs());
        we = we.max(
            normwise_rel(&e, &row.errors)
                * e.iter()
                    .chain(&row.errors)
                    .fold(0.0f64, |m, x| m.max(x.abs()))
                / angle_scale,
        );
    }
    println!("{} vs 50-digit reference ({} states): law (v, q, r~, r) {wu:.3e}, V {wv:.3e}, (e1, e2) {we:.3e} (relative to 1 + max(|gamma|, |theta|))", I::NAME, rows.len());
    (wu, wv, we)
}

#[test]
fn generated_matches_the_golden_vectors() {
    let (u, v, e) = golden_suite::<Generated>();
    assert!(
        u <= AGREEMENT_TOL && v <= AGREEMENT_TOL && e <= AGREEMENT_TOL,
        "law {u:.3e}, V {v:.3e}, e {e:.3e}"
    );
}

#[test]
fn reference_matches_the_golden_vectors() {
    let (u, v, e) = golden_suite::<Reference>();
    assert!(
        u <= AGREEMENT_TOL && v <= AGREEMENT_TOL && e <= AGREEMENT_TOL,
        "law {u:.3e}, V {v:.3e}, e {e:.3e}"
    );
}

#[test]
fn the_golden_comparison_detects_a_wrong_vector() {
    // Companion of the two tests above: a perturbed reference value must fail.
    let mut rows = golden();
    rows[0].inputs[1] *= 1.0 + 1e-10;
    let row = &rows[0];
    let u = Generated::law(row.state, row.gains).unwrap();
    assert_relative_ne!(
        Normwise(&u),
        Normwise(&row.inputs),
        max_relative = AGREEMENT_TOL
    );
}

#[test]
fn generated_input_row_times_law_is_minus_w() {
    // eq:Vdo in floating point: a(Theta) . u(Theta) = -W(Theta). The residual is
    // measured against the size of the terms, |a_v v| + |a_q q| + |a_r r~| + W.
    // Near the barrier (cos zeta -> 0) the identity is ill-conditioned in f64:
    // cos(theta) ~ 1/B is tiny and known only to an absolute eps, and it
    // multiplies terms of order tan^2(zeta). So the 1e-12 bound is asserted where
    // cos(zeta) >= 1e-1, and the near-barrier worst case is reported with the
    // conditioning-scaled residual rel * cos(zeta)^2.
    let (mut worst, mut worst_shell) = ((0.0f64, [0.0; 5]), (0.0f64, [0.0; 5]));
    for (_kind, s, g) in sample(200_000, 0x5eed_0002) {
        if s[0] == 0.0 {
            continue; // a_v has 1/rho
        }
        let st = nh3d_generated::Spherical::from_array(s);
        let gains = nh3d_generated::Gains::new(g[0], g[1], g[2], g[3], g[4]).unwrap();
        let (Ok(a), Ok(u), Ok(w)) = (
            nh3d_generated::input_row(&st, &gains),
            nh3d_generated::law(&st, &gains),
            nh3d_generated::decay(&st, &gains),
        ) else {
            continue;
        };
        let terms = [a[0] * u.v, a[1] * u.q, a[2] * u.r_tilde];
        let scale = terms.iter().map(|t| t.abs()).sum::<f64>() + w;
        let rel = (terms.iter().sum::<f64>() + w).abs() / scale;
        let cz = s[3].cos();
        if cz >= 1e-1 {
            if rel > worst.0 {
                worst = (rel, s);
            }
        } else if rel * cz * cz > worst_shell.0 {
            worst_shell = (rel * cz * cz, s);
        }
    }
    println!(
        "a(Theta).u(Theta) + W: worst relative residual {:.3e} (cos zeta >= 1e-1) at {:?}",
        worst.0, worst.1
    );
    println!(
        "a(Theta).u(Theta) + W near the barrier: worst rel * cos(zeta)^2 = {:.3e} at {:?}",
        worst_shell.0, worst_shell.1
    );
    assert!(worst.0 <= 1e-12);
    assert!(worst_shell.0 <= 1e-12);
}

#[test]
fn the_decay_identity_check_detects_a_wrong_input() {
    let s = nh3d_generated::Spherical::from_array([1.3, 0.4, -0.7, 0.3, 0.2]);
    let g = nh3d_generated::Gains::PAPER;
    let a = nh3d_generated::input_row(&s, &g).unwrap();
    let u = nh3d_generated::law(&s, &g).unwrap();
    let w = nh3d_generated::decay(&s, &g).unwrap();
    let wrong_q = u.q * (1.0 + 1e-9);
    let terms = [a[0] * u.v, a[1] * wrong_q, a[2] * u.r_tilde];
    let rel =
        (terms.iter().sum::<f64>() + w).abs() / (terms.iter().map(|t| t.abs()).sum::<f64>() + w);
    assert!(rel > 1e-12, "{rel:e}");
}

fn round_trip_suite<I: LawImpl>() -> f64 {
    let mut worst = 0.0f64;
    for (_k, s, _g) in sample(100_000, 0x5eed_0003) {
        let (rho, delta, gamma, zeta, theta) = (s[0].max(1e-3), s[1], s[2], s[3], s[4]);
        if zeta.cos() < 1e-6 {
            continue;
        }
        let target = [s[1] * 3.0, s[2] * 2.0, -s[4], 0.25 * s[1], 0.0];
        let wrap = |a: f64| {
            (a + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU) - core::f64::consts::PI
        };
        let sph = [rho, wrap(delta), wrap(gamma), zeta, theta];
        let c = I::sph_to_cart(sph, target).unwrap();
        let back = I::cart_to_sph(c, target).unwrap();
        let c2 = I::sph_to_cart(back, target).unwrap();
        let scale = 1.0 + c.iter().map(|x| x.abs()).fold(0.0, f64::max);
        let e = c
            .iter()
            .zip(&c2)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
            / scale;
        worst = worst.max(e);
    }
    println!(
        "{}: Cartesian -> spherical -> Cartesian worst relative error {worst:.3e}",
        I::NAME
    );
    worst
}

#[test]
fn coordinate_round_trips() {
    assert!(round_trip_suite::<Generated>() < 1e-12);
    assert!(round_trip_suite::<Reference>() < 1e-12);
}

fn error_kinds_suite<I: LawImpl>() {
    let g = PAPER_GAINS;
    let ok = [1.0, 0.5, 0.2, 0.3, 0.1];
    assert_eq!(
        I::law([f64::NAN, 0.5, 0.2, 0.3, 0.1], g).unwrap_err(),
        "non-finite"
    );
    assert_eq!(
        I::law(ok, [0.6, 0.0, 0.25, 1.0, 0.5]).unwrap_err(),
        "invalid-gain"
    );
    assert_eq!(
        I::law(ok, [0.6, 0.5, f64::INFINITY, 1.0, 0.5]).unwrap_err(),
        "invalid-gain"
    );
    assert_eq!(
        I::law([-1.0, 0.5, 0.2, 0.3, 0.1], g).unwrap_err(),
        "negative-range"
    );
    assert_eq!(
        I::law([1.0, 0.5, 0.2, core::f64::consts::FRAC_PI_2, 0.1], g).unwrap_err(),
        "outside-domain"
    );
    assert_eq!(
        I::law([1.0, 0.5, 0.2, -2.0, 0.1], g).unwrap_err(),
        "outside-domain"
    );
    assert_eq!(
        I::cart_to_sph([0.0, 0.0, 1.0, 0.1, 0.2], [0.0; 5]).unwrap_err(),
        "singular-axis"
    );
    assert_eq!(
        I::cart_to_sph([2.0, 3.0, 1.0 + 1e-15, 0.1, 0.2], [2.0, 3.0, 0.0, 0.0, 0.0]).unwrap_err(),
        "singular-axis"
    );
    // Finding F1: no numbers for a pitched target, in either map.
    assert_eq!(
        I::cart_to_sph([1.0, 2.0, 0.5, 0.1, 0.2], [0.0, 0.0, 0.0, 0.0, 0.3]).unwrap_err(),
        "pitched-target"
    );
    assert_eq!(
        I::sph_to_cart([1.0, 0.5, 0.2, 0.3, 0.1], [0.0, 0.0, 0.0, 0.0, -0.3]).unwrap_err(),
        "pitched-target"
    );
    assert_eq!(
        I::law([1e200, 1e200, 0.2, 0.3, 0.1], g).unwrap_err(),
        "out-of-range"
    );
    // At the target the law is continuous: zero surge, finite q and r~.
    let u = I::law([0.0, 0.5, 0.2, 0.3, 0.1], g).unwrap();
    assert_eq!(u[0], 0.0);
    assert!(u.iter().all(|x| x.is_finite()));
}

#[test]
fn every_error_kind_is_produced() {
    error_kinds_suite::<Generated>();
    error_kinds_suite::<Reference>();
}

#[test]
fn law_at_the_target_is_the_limit_of_nearby_states() {
    for (_k, s, g) in sample(2_000, 0x5eed_0004).into_iter().take(2_000) {
        if s[3].cos() < 1e-3 {
            continue;
        }
        let at = Generated::law([0.0, s[1], s[2], s[3], s[4]], g).unwrap();
        let near = Generated::law([1e-12, s[1], s[2], s[3], s[4]], g).unwrap();
        assert!(
            relative_eq!(Normwise(&near), Normwise(&at), max_relative = 1e-10),
            "{s:?}: {at:?} vs {near:?}"
        );
    }
}
