//! The sampled-data hold check (nh3d-saturate's docs, finding 5).
//!
//! The hard row guarantees `dV/dt < 0` at the sample instant only. With a
//! hold period `h` ([`crate::FilterConfig::with_hold`]) the filter predicts
//! the hold with the input held, `V` from `nh3d_generated::lyapunov` at
//! [`HOLD_SUBSTEPS`] equally spaced points of it (the end included), and
//! accepts `s u` for the largest `s = 2^-k`, `k <= HOLD_HALVINGS`, along
//! which `V` is non-increasing from point to point. Scaled inputs stay in
//! the box (convex, contains 0).
//!
//! **The prediction is the plant's exact flow** ([`crate::flow::HeldFlow`]:
//! under a held input the kinematics integrate in closed form). Before, it
//! was RK4 with [`HOLD_SUBSTEPS`] substeps of the open-loop field
//! (`nh3d_generated::open_loop_field`, eq. `spheric_3d_sys`), kept as
//! [`HoldPrediction::Rk4`] for the bench and the tests. Why it is still
//! sound, and not weaker: the acceptance test is the same (`V`
//! non-increasing at the same checked points, the same halvings, the same
//! repair), and what is checked is now the state the plant really reaches
//! at those points (to rounding, tested against DOP853 at `rtol = 1e-13` in
//! `tests/flow.rs`), instead of an RK4 estimate of it whose error was
//! `O(h^5)` per substep with a constant that grows with the field's
//! derivatives (like powers of `v / (rho cos zeta)` near the singular set).
//! On the 200 QP-path states of qp_bench both predictions decide alike; the
//! check is not weaker, only the prediction better. Between the
//! checked points `V` is still not checked, so the V check at every
//! integration step of the certification stays a measured result.
//!
//! `V` is not `2 pi`-periodic in `delta`, `gamma`, so each checked point
//! continues the previous point's branch ([`crate::flow::HeldFlow::at_near`]).
//! Where the bearing swings by more than `pi` between two points (the path
//! passes within a hair of the vertical axis) no point-wise rule can tell
//! the branch; the check rejects (halves) any candidate whose bearing moves
//! by more than `pi/2` between two points, so it never accepts on a guessed
//! branch when the swing between points is below `3 pi / 2` (a swing beyond
//! that needs the path to wind around the axis within a quarter hold).
//!
//! **Repair of the `u = 0` stall.** Before, when no halving passed, the filter
//! returned `u = 0`. The kinematics are driftless, so the state then does not
//! move, the next sample sees the same state and the same answer: the loop
//! stops for good (counted as `hold_stopped` by nh3d-certify, never handled).
//! Now the check first tries the steepest vertex `w` of the box (`a.w = -d*`,
//! the largest first-order decrease available, `d* > 0` at every
//! `Theta != 0`) with up to [`HOLD_REPAIR_HALVINGS`] halvings: along `s w`,
//! `V(h) - V(0) = -s h d* + O(s^2 h^2)`, so a small enough `s` passes
//! unless rounding of `V` hides the decrease. Only if that also fails is
//! `u = 0` returned ([`HoldAction::Stopped`]). The acceptance test is the
//! same for both directions (V non-increasing at every checked point), so
//! nothing is weakened.
//!
//! **Cost.** Per candidate input, three `sin_cos` and [`HOLD_SUBSTEPS`]
//! points of the flow ([`crate::flow::HeldPath`]: a few multiplications and
//! the inverse coordinate map each) and of `lyapunov`; the start's
//! coordinate map, its angle terms and `V` at the sample once per check
//! (not per halving). RK4 needed `4 x HOLD_SUBSTEPS = 16` open-loop
//! field evaluations per candidate. The check stops at the first `V` rise,
//! so a failing halving costs less than a passing one. Measured by
//! `cargo run --release -p nh3d-saturate --bin qp_bench` (the hold check
//! alone, both predictions, side by side, on the certified answers of 200
//! QP-path states, machine loaded): 782 ns with the exact flow, 1,319 ns
//! with RK4 (x0.59), the same action on all 200. What is left is mostly the
//! five `lyapunov` evaluations and the inverse map's two `atan2` per point;
//! fewer would mean fewer checked points, a weaker check. See
//! nh3d-saturate's README, "The hold check by the exact flow: measured".

use core::f64::consts::FRAC_PI_2;

use crate::flow::HeldFlow;
use nh3d_generated::{lyapunov, open_loop_field, Gains, Spherical};

/// Checked points of the predicted hold, equally spaced over it, the end
/// included (also the substeps of the RK4 prediction,
/// [`HoldPrediction::Rk4`]).
pub const HOLD_SUBSTEPS: usize = 4;

/// How the hold check predicts the held trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum HoldPrediction {
    /// The plant's closed-form flow under the held input
    /// ([`crate::flow::HeldFlow`]): exact up to rounding. The default.
    #[default]
    ExactFlow,
    /// RK4 with [`HOLD_SUBSTEPS`] substeps of the open-loop field (the
    /// prediction before the exact flow; kept as the reference of the
    /// bench and the tests).
    Rk4,
}

/// Most halvings of the path's answer by the hold check.
pub const HOLD_HALVINGS: u32 = 12;

/// Most halvings of the steepest vertex in the stall repair.
pub const HOLD_REPAIR_HALVINGS: u32 = 30;

/// What the hold check did to the path's answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HoldAction {
    /// No hold check configured, or the answer passed unscaled.
    Kept,
    /// The answer scaled by `hold_scale = 2^-k`, `k >= 1`.
    Scaled,
    /// No halving of the answer passed; the steepest vertex scaled by
    /// `hold_scale` did (the stall repair).
    Steepest,
    /// Nothing passed: `u = 0` (the vehicle holds still; `V` constant).
    Stopped,
}

/// Result of the hold check.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Held {
    /// The input to hold.
    pub u: [f64; 3],
    /// Factor applied to the direction (`1` unchanged, `0` stopped).
    pub scale: f64,
    /// What was done.
    pub action: HoldAction,
}

/// Halve `u` until the predicted hold of length `h` keeps `V`
/// non-increasing, else repair with the steepest vertex `w` (module docs);
/// the prediction is the exact flow.
#[must_use]
pub fn hold_check(state: &Spherical, gains: &Gains, u: [f64; 3], w: [f64; 3], h: f64) -> Held {
    hold_check_with(HoldPrediction::ExactFlow, state, gains, u, w, h)
}

/// [`hold_check`] with the given prediction.
#[must_use]
pub fn hold_check_with(
    prediction: HoldPrediction,
    state: &Spherical,
    gains: &Gains,
    u: [f64; 3],
    w: [f64; 3],
    h: f64,
) -> Held {
    // The checked points' V come from `lyapunov`; start from the same
    // function (the fused V the filter used differs from it by rounding,
    // which the last halvings could not outweigh).
    let Ok(v0) = lyapunov(state, gains) else {
        return stopped();
    };
    // The start's map is the same for every candidate: once per check.
    let flow = match prediction {
        HoldPrediction::ExactFlow => match HeldFlow::new(state) {
            Ok(f) => Some(f),
            Err(_) => return stopped(),
        },
        HoldPrediction::Rk4 => None,
    };
    let keeps = |us: [f64; 3]| match &flow {
        Some(f) => flow_keeps_v(f, gains, v0, us, h),
        None => rk4_keeps_v(state, gains, v0, us, h),
    };
    let mut scale = 1.0;
    for k in 0..=HOLD_HALVINGS {
        let us = [u[0] * scale, u[1] * scale, u[2] * scale];
        if keeps(us) {
            let action = if k == 0 {
                HoldAction::Kept
            } else {
                HoldAction::Scaled
            };
            return Held {
                u: us,
                scale,
                action,
            };
        }
        scale *= 0.5;
    }
    let mut scale = 1.0;
    for _ in 0..=HOLD_REPAIR_HALVINGS {
        let ws = [w[0] * scale, w[1] * scale, w[2] * scale];
        if keeps(ws) {
            return Held {
                u: ws,
                scale,
                action: HoldAction::Steepest,
            };
        }
        scale *= 0.5;
    }
    stopped()
}

fn stopped() -> Held {
    Held {
        u: [0.0; 3],
        scale: 0.0,
        action: HoldAction::Stopped,
    }
}

/// True if holding `u` for `h` seconds from `state` keeps `V` non-increasing
/// at each of the [`HOLD_SUBSTEPS`] equally spaced points of the exact flow
/// ([`HeldFlow`]), starting from `v0 = V(state)`; false if a point leaves D,
/// reaches the vertical axis or a value is not finite.
#[must_use]
pub fn hold_keeps_v(state: &Spherical, gains: &Gains, v0: f64, u: [f64; 3], h: f64) -> bool {
    match HeldFlow::new(state) {
        Ok(f) => flow_keeps_v(&f, gains, v0, u, h),
        Err(_) => false,
    }
}

fn flow_keeps_v(flow: &HeldFlow, gains: &Gains, v0: f64, u: [f64; 3], h: f64) -> bool {
    // Points t_k = k h / n, k = 1..n; V is not 2 pi-periodic in delta,
    // gamma: each point continues the previous point's branch.
    let Ok(mut path) = flow.path(u, h / HOLD_SUBSTEPS as f64) else {
        return false;
    };
    let mut v_prev = v0;
    let mut delta_prev = flow.start_delta();
    for _ in 0..HOLD_SUBSTEPS {
        let Ok(x) = path.next() else {
            return false;
        };
        // A bearing swing of more than pi/2 between two points (a pass
        // within a hair of the vertical axis) leaves the branch ambiguous:
        // reject the candidate rather than guess (module docs).
        if (x.delta - delta_prev).abs() > FRAC_PI_2 {
            return false;
        }
        delta_prev = x.delta;
        match lyapunov(&x, gains) {
            Ok(v) if v <= v_prev => v_prev = v,
            _ => return false,
        }
    }
    true
}

/// [`hold_keeps_v`] with the RK4 prediction ([`HoldPrediction::Rk4`]):
/// `V` checked at every substep; false if a substep leaves D or a value is
/// not finite.
#[must_use]
pub fn rk4_keeps_v(state: &Spherical, gains: &Gains, v0: f64, u: [f64; 3], h: f64) -> bool {
    let field = |x: &[f64; 5]| open_loop_field(&Spherical::from_array(*x), u).ok();
    let along = |x: &[f64; 5], k: &[f64; 5], c: f64| {
        let mut y = *x;
        for i in 0..5 {
            y[i] += c * k[i];
        }
        y
    };
    let dt = h / HOLD_SUBSTEPS as f64;
    let mut x = state.to_array();
    let mut v_prev = v0;
    for _ in 0..HOLD_SUBSTEPS {
        let Some(k1) = field(&x) else { return false };
        let Some(k2) = field(&along(&x, &k1, 0.5 * dt)) else {
            return false;
        };
        let Some(k3) = field(&along(&x, &k2, 0.5 * dt)) else {
            return false;
        };
        let Some(k4) = field(&along(&x, &k3, dt)) else {
            return false;
        };
        for i in 0..5 {
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        match lyapunov(&Spherical::from_array(x), gains) {
            Ok(v) if v <= v_prev => v_prev = v,
            _ => return false,
        }
    }
    true
}
