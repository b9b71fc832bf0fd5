//! The generated checked `closed_loop_jacobian` against central finite
//! differences of the generated `closed_loop_field` (random states of D,
//! random gains, and the near-singular shells tan zeta = 10, 100, 1000),
//! with the companion that a transposed or perturbed Jacobian fails; typed
//! errors for bad input, finite at rho = 0 and e = 0. The 50-digit check is
//! `derive/tests/test_jacobian.py`.

use nh3d_generated::{closed_loop_field, closed_loop_jacobian, Gains, LawError, Spherical};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FD_TOL: f64 = 1e-6;

fn points() -> Vec<([f64; 5], Gains)> {
    let mut rng = ChaCha8Rng::seed_from_u64(20261217);
    let pi = core::f64::consts::PI;
    let mut out = Vec::new();
    for k in 0..300 {
        let zeta = match k % 4 {
            0 => 10f64.atan(),
            1 => -(100f64.atan()),
            2 => 1000f64.atan(),
            _ => rng.random_range(-1.4..1.4),
        };
        let y = [
            rng.random_range(0.05..5.0),
            rng.random_range(-pi..pi),
            rng.random_range(-pi..pi),
            zeta,
            rng.random_range(-pi..pi),
        ];
        let g = Gains::new(
            rng.random_range(0.2..3.0),
            rng.random_range(0.2..3.0),
            rng.random_range(0.2..3.0),
            rng.random_range(0.2..3.0),
            rng.random_range(0.2..3.0),
        )
        .unwrap();
        out.push((y, g));
    }
    out
}

/// Largest `|J_ij - FD_ij| / max(1, max_k |J_ik|)`; central differences with
/// a step relative to `|y_j|`, and to `cos zeta` for zeta (near the pole the
/// field varies on that scale).
fn fd_mismatch(jac: impl Fn(&[f64; 5], &Gains) -> [[f64; 5]; 5]) -> f64 {
    let mut worst = 0.0f64;
    for (y, g) in points() {
        let j = jac(&y, &g);
        for c in 0..5 {
            let scale = if c == 3 { y[3].cos() } else { 1.0 };
            let h = 1e-6 * scale * y[c].abs().max(1.0);
            let (mut up, mut dn) = (y, y);
            up[c] += h;
            dn[c] -= h;
            let fu = closed_loop_field(&Spherical::from_array(up), &g).unwrap();
            let fd = closed_loop_field(&Spherical::from_array(dn), &g).unwrap();
            for r in 0..5 {
                let row = j[r].iter().fold(1.0f64, |m, v| m.max(v.abs()));
                let d = (fu[r] - fd[r]) / (up[c] - dn[c]);
                worst = worst.max((j[r][c] - d).abs() / row);
            }
        }
    }
    worst
}

fn generated(y: &[f64; 5], g: &Gains) -> [[f64; 5]; 5] {
    closed_loop_jacobian(&Spherical::from_array(*y), g).unwrap()
}

#[test]
fn jacobian_matches_finite_differences_including_the_shells() {
    let m = fd_mismatch(generated);
    println!("max FD mismatch {m:.3e}");
    assert!(m < FD_TOL, "{m}");
}

#[test]
fn a_transposed_or_perturbed_jacobian_fails_the_check() {
    let transposed = |y: &[f64; 5], g: &Gains| {
        let j = generated(y, g);
        core::array::from_fn(|r| core::array::from_fn(|c| j[c][r]))
    };
    assert!(fd_mismatch(transposed) > FD_TOL);
    let perturbed = |y: &[f64; 5], g: &Gains| {
        let mut j = generated(y, g);
        j[2][4] *= 1.0 + 1e-3;
        j
    };
    assert!(fd_mismatch(perturbed) > FD_TOL);
}

#[test]
fn jacobian_is_finite_at_rho_zero_and_e_zero_and_typed_on_bad_input() {
    let g = Gains::PAPER;
    // rho = 0 (the field is smooth there) and gamma = -atan(k2 delta cos zeta),
    // theta chosen near e2 = 0: dsinc's series branch.
    let zeta: f64 = 0.4;
    let delta: f64 = 0.3;
    let gamma = -(g.k2 * delta * zeta.cos()).atan();
    for rho in [0.0, 1e-300, 2.0] {
        let j = closed_loop_jacobian(
            &Spherical {
                rho,
                delta,
                gamma,
                zeta,
                theta: 0.0,
            },
            &g,
        )
        .unwrap();
        assert!(j.iter().flatten().all(|v| v.is_finite()));
    }
    let bad = |s: Spherical| closed_loop_jacobian(&s, &g).unwrap_err();
    let ok = Spherical::from_array([1.0, 0.1, 0.2, 0.3, 0.4]);
    assert!(matches!(
        bad(Spherical { zeta: 1.6, ..ok }),
        LawError::OutsideDomain { .. }
    ));
    assert!(matches!(
        bad(Spherical {
            delta: f64::NAN,
            ..ok
        }),
        LawError::NonFinite { field: "delta" }
    ));
    assert!(matches!(
        bad(Spherical { rho: -1.0, ..ok }),
        LawError::NegativeRange { .. }
    ));
}
