//! The exact solver on hand-made problems: the worst-case set count, the
//! optimum from every warm start, degenerate vertices, typed failures.
#![allow(clippy::needless_range_loop)]

use nh3d_onboard::qp::{MAX_REGULAR_SETS, N_ROWS};
use nh3d_onboard::{ActiveSet, QpError, ScaledQp, MAX_KKT_SOLVES};

/// `min 1/2 |x|^2 - 2 x_0` with the box `|w_i| <= 1` and decay rows
/// `g = [1, 1, 1] / 3`: optimum `x_0 = 1` on the box (the decay rows are
/// slack when `h7` is loose), or on the hard row and two box faces when it
/// is tight (`h7 = -0.5`: `[0.5, -1, -1]`, found by hand from the KKT system).
fn toy(h7: f64) -> ScaledQp {
    ScaledQp {
        p: [1.0; 4],
        q: [-2.0, 0.0, 0.0, 0.0],
        g: [1.0 / 3.0; 3],
        h: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 10.0, h7],
    }
}

fn regular_sets(qp: &ScaledQp) -> u32 {
    (0u8..=255).filter(|&m| qp.is_regular(ActiveSet(m))).count() as u32
}

#[test]
fn regular_set_count_is_the_stated_worst_case() {
    let qp = toy(1.0);
    assert_eq!(regular_sets(&qp), MAX_REGULAR_SETS);
    // A zero g_i makes fewer sets regular, never more.
    for zero in 0..3 {
        let mut z = qp;
        z.g[zero] = 0.0;
        assert!(regular_sets(&z) < MAX_REGULAR_SETS);
    }
}

#[test]
fn optimum_from_every_warm_start() {
    for (h7, want) in [(10.0, [1.0, 0.0, 0.0, 0.0]), (-0.5, [0.5, -1.0, -1.0, 0.0])] {
        let qp = toy(h7);
        let mut max_solves = 0;
        for m in 0u8..=255 {
            let s = qp.solve(ActiveSet(m)).expect("certified optimum");
            max_solves = max_solves.max(s.kkt_solves);
            for i in 0..4 {
                assert!(
                    (s.x[i] - want[i]).abs() <= 1e-12,
                    "h7 {h7}, warm {m:#b}: {:?}",
                    s.x
                );
            }
            assert!(s.certificate.max_row_residual <= 1e-10);
            assert!(s.certificate.min_multiplier >= -1e-10);
            // Warm-started from its own answer: one solve.
            assert_eq!(qp.solve(s.active).unwrap().kkt_solves, 1);
        }
        assert!(max_solves <= MAX_KKT_SOLVES);
        println!("toy h7 = {h7}: at most {max_solves} KKT solves over 256 warm starts");
    }
}

/// Companion: the solver refuses what it cannot certify (non-finite data, a
/// Hessian that is not positive definite, infeasible rows) with a typed error.
#[test]
fn refuses_invalid_or_infeasible_problems() {
    let mut bad = toy(1.0);
    bad.q[1] = f64::NAN;
    assert_eq!(bad.solve(ActiveSet::EMPTY), Err(QpError::InvalidData));
    let mut bad = toy(1.0);
    bad.p[2] = 0.0;
    assert_eq!(bad.solve(ActiveSet::EMPTY), Err(QpError::InvalidData));
    // Hard row g.w <= -2 with |w_i| <= 1 and g = 1/3: infeasible (g.w >= -1).
    assert_eq!(toy(-2.0).solve(ActiveSet::EMPTY), Err(QpError::NoKktPoint));
    let _ = N_ROWS;
}
