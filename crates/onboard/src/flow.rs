//! The exact flow of the plant under a held input.
//!
//! With `u = [v, q, r~]` held, the Cartesian model (eq. `spheric_3d_sys` in
//! Cartesian form: `x' = v cos(theta) cos(psi)`, `y' = v cos(theta) sin(psi)`,
//! `z' = v sin(theta)`, `psi' = r~`, `theta' = q`; `nh3d_law::cartesian_field`)
//! integrates in closed form: `theta(t) = theta0 + q t`,
//! `psi(t) = psi0 + r~ t`, and by the product-to-sum formulas
//!
//! ```text
//! x(t) - x0 = (v t / 2) [C(theta0 + psi0, q + r~) + C(theta0 - psi0, q - r~)]
//! y(t) - y0 = (v t / 2) [S(theta0 + psi0, q + r~) - S(theta0 - psi0, q - r~)]
//! z(t) - z0 =  v t sin(theta0 + q t / 2) sinc(q t / 2)
//! C(a, b) = cos(a + b t / 2) sinc(b t / 2),  S(a, b) = sin(a + b t / 2) sinc(b t / 2)
//! ```
//!
//! (`int_0^t cos(a + b s) ds = t cos(a + b t/2) sinc(b t/2)`). No quotient
//! cancels: every term is a product of bounded factors and `t`, and `sinc`
//! (nh3d-generated's primitive, a Taylor polynomial near 0) is accurate at
//! `b = 0`, so `q = 0`, `r~ = 0`, `q = +-r~` and tiny rates need no special
//! case.
//!
//! The spherical state follows by the generated coordinate maps
//! (`spherical_to_cartesian`, `cartesian_to_spherical`, Table
//! `tab:spherical_coords`) relative to the target turned to the start's
//! bearing (`psi* = -delta0`): the start is at bearing 0 there, so the
//! returned `delta = delta0 + atan2(.)` lies on the branch nearest the start
//! (`|delta - delta0| <= pi`) and `gamma = gamma0 - r~ t + (delta - delta0)`
//! continues the start's branch too; `theta = theta0 + q t` is not wrapped.
//! Turning the frame (instead of mapping at `psi* = 0` and unwrapping)
//! also keeps the start's `cos delta0`, `sin delta0` out of the arithmetic.
//!
//! Cost: the start map once per [`HeldFlow::new`] (two trigonometric calls),
//! then per [`HeldFlow::at`] two `sin_cos`, four `sin`, two `atan2`, two
//! `hypot` and a square root.

use core::f64::consts::TAU;

use nh3d_generated::primitives::{sin, sin_cos, sinc};
use nh3d_generated::{cartesian_to_spherical, spherical_to_cartesian, Cartesian, LawError};
use nh3d_generated::{Spherical, Target};

/// The flow of the plant from one state: the start's Cartesian pose in the
/// frame turned to its bearing, computed once, evaluated under any held
/// input at any time by [`HeldFlow::at`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeldFlow {
    start: Cartesian,
    frame: Target,
}

impl HeldFlow {
    /// The flow from `state`.
    ///
    /// # Errors
    ///
    /// As `nh3d_generated::spherical_to_cartesian`: a non-finite field,
    /// `rho < 0`, `zeta` outside D.
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn new(state: &Spherical) -> Result<HeldFlow, LawError> {
        let frame = Target {
            psi: -state.delta,
            ..Target::ORIGIN
        };
        let start = spherical_to_cartesian(state, &frame)?;
        Ok(HeldFlow { start, frame })
    }

    /// The start's `delta` (the frame is turned by it; exact).
    #[must_use]
    pub fn start_delta(&self) -> f64 {
        -self.frame.psi
    }

    /// The state reached after holding `u = [v, q, r~]` for `t` seconds
    /// (module docs).
    ///
    /// # Errors
    ///
    /// [`LawError::NonFinite`] (`"v"`, `"q"`, `"r_tilde"`, `"t"`) for a
    /// non-finite input or time; as `nh3d_generated::cartesian_to_spherical`
    /// when the held path reaches the vertical axis through the target
    /// (`OnSingularAxis`) or overflows.
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn at(&self, u: [f64; 3], t: f64) -> Result<Spherical, LawError> {
        for (field, x) in [("v", u[0]), ("q", u[1]), ("r_tilde", u[2]), ("t", t)] {
            if !x.is_finite() {
                return Err(LawError::NonFinite { field });
            }
        }
        let [v, q, r] = u;
        let p = &self.start;
        let half = 0.5 * t;
        // int_0^t of cos/sin(a + b s) ds = t cos/sin(a + b t/2) sinc(b t/2).
        let (s_sum, c_sum) = sin_cos(p.theta + p.psi + (q + r) * half);
        let (s_diff, c_diff) = sin_cos(p.theta - p.psi + (q - r) * half);
        let k_sum = sinc((q + r) * half);
        let k_diff = sinc((q - r) * half);
        let vt = v * t;
        let held = Cartesian {
            x: p.x + 0.5 * vt * (c_sum * k_sum + c_diff * k_diff),
            y: p.y + 0.5 * vt * (s_sum * k_sum - s_diff * k_diff),
            z: p.z + vt * sin(p.theta + q * half) * sinc(q * half),
            psi: p.psi + r * t,
            theta: p.theta + q * t,
        };
        cartesian_to_spherical(&held, &self.frame)
    }

    /// [`HeldFlow::at`], with `delta` (and `gamma` with it) moved by a
    /// multiple of `2 pi` to the branch nearest `delta_ref`: following a
    /// held path point by point (each point's reference the previous
    /// point's `delta`) keeps the angles continuous even where the path
    /// winds around the vertical axis, which [`HeldFlow::at`] (nearest the
    /// start) cannot see.
    ///
    /// # Errors
    ///
    /// As [`HeldFlow::at`]; [`LawError::NonFinite`] (`"delta_ref"`).
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn at_near(&self, u: [f64; 3], t: f64, delta_ref: f64) -> Result<Spherical, LawError> {
        if !delta_ref.is_finite() {
            return Err(LawError::NonFinite { field: "delta_ref" });
        }
        let mut s = self.at(u, t)?;
        let turns = libm::round((delta_ref - s.delta) / TAU);
        if turns != 0.0 {
            s.delta += TAU * turns;
            s.gamma += TAU * turns;
        }
        Ok(s)
    }
}

/// [`HeldFlow::new`]`(state)` then [`HeldFlow::at`]`(u, t)`.
///
/// # Errors
///
/// As those two.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn held_flow(state: &Spherical, u: [f64; 3], t: f64) -> Result<Spherical, LawError> {
    HeldFlow::new(state)?.at(u, t)
}
