//! The hold check's stall repair: an answer no halving of which keeps `V`
//! from rising used to give `u = 0` (the driftless vehicle then never moves
//! again); now the scaled steepest vertex is held if it passes the same test.

use nh3d_generated::{filter_terms, lyapunov, Gains, Spherical};
use nh3d_onboard::hold::{hold_check, hold_keeps_v, HoldAction};
use nh3d_onboard::{box_steepest_vertex, Bounds};

fn state() -> Spherical {
    Spherical {
        rho: 1.0,
        delta: 0.4,
        gamma: -0.3,
        zeta: 1.3,
        theta: 0.2,
    }
}

#[test]
fn an_ascent_answer_is_repaired_with_the_steepest_vertex() {
    let (s, g, h) = (state(), Gains::PAPER, 1e-3);
    let t = filter_terms(&s, &g).unwrap();
    let (lo, hi) = Bounds::DEFAULT.input_box_from_cos(t.cos_theta);
    let w = box_steepest_vertex(t.input_row, lo, hi);
    // The opposite vertex direction: a.u > 0, V rises for every scale.
    let ascent = box_steepest_vertex(t.input_row.map(|x| -x), lo, hi);
    assert!(
        t.input_row
            .iter()
            .zip(ascent)
            .map(|(a, u)| a * u)
            .sum::<f64>()
            > 0.0
    );
    let held = hold_check(&s, &g, ascent, w, h);
    assert_eq!(held.action, HoldAction::Steepest, "{held:?}");
    assert!(held.scale > 0.0 && held.scale <= 1.0);
    assert_eq!(held.u, w.map(|x| x * held.scale));
    // Soundness: the repaired input passes the same test (V non-increasing
    // at every predicted substep), and V really falls over the hold.
    let v0 = lyapunov(&s, &g).unwrap();
    assert!(hold_keeps_v(&s, &g, v0, held.u, h));
    // Companion: the ascent direction itself fails at every halving, so the
    // old rule (return 0) would have stalled here.
    let mut scale = 1.0;
    for _ in 0..=nh3d_onboard::HOLD_HALVINGS {
        assert!(!hold_keeps_v(&s, &g, v0, ascent.map(|x| x * scale), h));
        scale *= 0.5;
    }
}

#[test]
fn a_descending_answer_is_kept() {
    let (s, g) = (state(), Gains::PAPER);
    let t = filter_terms(&s, &g).unwrap();
    let (lo, hi) = Bounds::DEFAULT.input_box_from_cos(t.cos_theta);
    let w = box_steepest_vertex(t.input_row, lo, hi);
    let held = hold_check(&s, &g, w, w, 1e-3);
    assert_eq!(held.action, HoldAction::Kept);
    assert_eq!(held.u, w);
}

#[test]
fn both_predictions_decide_alike_here() {
    // The exact flow and the earlier RK4 prediction on the two cases above:
    // the same action and scale (RK4's error over a 1 ms hold is far below
    // the decisions' margins here).
    use nh3d_onboard::hold::hold_check_with;
    use nh3d_onboard::HoldPrediction;
    let (s, g, h) = (state(), Gains::PAPER, 1e-3);
    let t = filter_terms(&s, &g).unwrap();
    let (lo, hi) = Bounds::DEFAULT.input_box_from_cos(t.cos_theta);
    let w = box_steepest_vertex(t.input_row, lo, hi);
    let ascent = box_steepest_vertex(t.input_row.map(|x| -x), lo, hi);
    for u in [ascent, w] {
        let exact = hold_check_with(HoldPrediction::ExactFlow, &s, &g, u, w, h);
        let rk4 = hold_check_with(HoldPrediction::Rk4, &s, &g, u, w, h);
        assert_eq!(exact, rk4);
        assert_eq!(exact, hold_check(&s, &g, u, w, h));
    }
}
