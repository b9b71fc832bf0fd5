//! The sampled-data hold check (nh3d-saturate's docs, finding 5).
//!
//! The hard row guarantees `dV/dt < 0` at the sample instant only. With a
//! hold period `h` ([`crate::FilterConfig::with_hold`]) the filter predicts
//! the hold: RK4 with [`HOLD_SUBSTEPS`] substeps of the open-loop field
//! (`nh3d_generated::open_loop_field`, eq. `spheric_3d_sys`) with the input
//! held, `V` from `nh3d_generated::lyapunov` at every substep, and accepts
//! `s u` for the largest `s = 2^-k`, `k <= HOLD_HALVINGS`, along which `V` is
//! non-increasing at every substep. Scaled inputs stay in the box (convex,
//! contains 0).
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
//! same for both directions (V non-increasing at every predicted substep),
//! so nothing is weakened.
//!
//! **Cost.** One RK4 prediction is `4 x HOLD_SUBSTEPS = 16` open-loop field
//! evaluations and `HOLD_SUBSTEPS = 4` `lyapunov` evaluations; `V` at the
//! sample is computed once per check (before: once per halving). The check
//! stops at the first `V` rise, so a failing halving costs less than a
//! passing one.

use nh3d_generated::{lyapunov, open_loop_field, Gains, Spherical};

/// RK4 substeps of the hold prediction.
pub const HOLD_SUBSTEPS: usize = 4;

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
/// non-increasing, else repair with the steepest vertex `w` (module docs).
#[must_use]
pub fn hold_check(state: &Spherical, gains: &Gains, u: [f64; 3], w: [f64; 3], h: f64) -> Held {
    // The substeps' V come from `lyapunov`; start from the same function (the
    // fused V the filter used differs from it by rounding, which the last
    // halvings could not outweigh).
    let Ok(v0) = lyapunov(state, gains) else {
        return stopped();
    };
    let mut scale = 1.0;
    for k in 0..=HOLD_HALVINGS {
        let us = [u[0] * scale, u[1] * scale, u[2] * scale];
        if hold_keeps_v(state, gains, v0, us, h) {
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
        if hold_keeps_v(state, gains, v0, ws, h) {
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
/// at every RK4 substep, starting from `v0 = V(state)`; false if a substep
/// leaves D or a value is not finite.
#[must_use]
pub fn hold_keeps_v(state: &Spherical, gains: &Gains, v0: f64, u: [f64; 3], h: f64) -> bool {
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
