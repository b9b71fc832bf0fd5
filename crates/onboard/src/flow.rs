//! The exact flow of the plant under a held input.
//!
//! With `u = [v, q, r~]` held, the Cartesian model (eq. `cart_3d_sys`:
//! `x' = v cos(psi) cos(theta)` (`x_dot`), `y' = v sin(psi) cos(theta)`
//! (`y_dot`), `z' = v sin(theta)`, `theta' = q`, and `psi' = r~` by
//! eq. `omega_actual`; `nh3d_law::cartesian_field`, the same kinematics as
//! eq. `spheric_3d_sys` in spherical coordinates)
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
//! Writing `sin/cos(a + phi)` by the angle-addition formulas with the
//! start's `sin/cos(a)` (once per [`HeldFlow::new`]) leaves three `sin_cos`
//! per time, of `phi = (q +- r~) t/2` and `q t/2`, whose sines also give the
//! `sinc`s. Along equally spaced times ([`HeldFlow::path`], the hold check's
//! points) even those come from rotation recurrences: three `sin_cos` per
//! path, a few multiplications per point (rounding grows by about one ulp
//! of the displacement per point).
//!
//! Cost: the start map and three `sin_cos` once per [`HeldFlow::new`]; per
//! [`HeldFlow::at`] three `sin_cos`; per point of a [`HeldPath`] about 40
//! flops; then the inverse map (generated `cartesian_to_spherical`: two
//! `atan2`, a square root), whose domain checks are done here on the
//! squared horizontal range the flow has anyway (saving the checked
//! wrapper's two `hypot`s).

use core::f64::consts::TAU;

use nh3d_generated::primitives::{sin_cos, sinc_of};
use nh3d_generated::{raw, spherical_to_cartesian, Cartesian, LawError, Spherical, Target};
use nh3d_generated::{AXIS_TOL, COS_ZETA_MIN};

/// The flow of the plant from one state: the start's Cartesian pose in the
/// frame turned to its bearing and its angle terms, computed once,
/// evaluated under any held input at any time by [`HeldFlow::at`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HeldFlow {
    start: Cartesian,
    frame: Target,
    /// `(sin, cos)` of `theta0 + psi0`, `theta0 - psi0`, `theta0`.
    sum: (f64, f64),
    diff: (f64, f64),
    theta: (f64, f64),
}

/// `(sin, cos)` of `a + phi` from those of `a` and `phi`.
fn rotated((sa, ca): (f64, f64), (sp, cp): (f64, f64)) -> (f64, f64) {
    (sa * cp + ca * sp, ca * cp - sa * sp)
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
        Ok(HeldFlow {
            start,
            frame,
            sum: sin_cos(start.theta + start.psi),
            diff: sin_cos(start.theta - start.psi),
            theta: sin_cos(start.theta),
        })
    }

    /// The start's `delta` (the frame is turned by it; exact).
    #[must_use]
    pub fn start_delta(&self) -> f64 {
        -self.frame.psi
    }

    /// The state reached after holding `u = [v, q, r~]` for `t` seconds
    /// (module docs), on the branch nearest the start.
    ///
    /// # Errors
    ///
    /// [`LawError::NonFinite`] (`"v"`, `"q"`, `"r_tilde"`, `"t"`) for a
    /// non-finite input or time; [`LawError::OnSingularAxis`] when the held
    /// path reaches the vertical axis through the target (horizontal range
    /// `<= AXIS_TOL rho`, the target itself included) and
    /// [`LawError::NonFiniteOutput`] on overflow, as
    /// `nh3d_generated::cartesian_to_spherical`.
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn at(&self, u: [f64; 3], t: f64) -> Result<Spherical, LawError> {
        check_input(u)?;
        if !t.is_finite() {
            return Err(LawError::NonFinite { field: "t" });
        }
        let [v, q, r] = u;
        let half = 0.5 * t;
        let angles = [(q + r) * half, (q - r) * half, q * half];
        let [p_sum, p_diff, p_q] = angles.map(sin_cos);
        let sincs = [
            sinc_of(angles[0], p_sum.0),
            sinc_of(angles[1], p_diff.0),
            sinc_of(angles[2], p_q.0),
        ];
        self.spherical(&self.displaced(v * t, [p_sum, p_diff, p_q], sincs, u, t))
    }

    /// The held pose after `t`, from `vt = v t`, `(sin, cos)` of the three
    /// half-angles `(q +- r~) t/2`, `q t/2`, and their `sinc`s.
    fn displaced(
        &self,
        vt: f64,
        [p_sum, p_diff, p_q]: [(f64, f64); 3],
        [k_sum, k_diff, k_q]: [f64; 3],
        u: [f64; 3],
        t: f64,
    ) -> Cartesian {
        let p = &self.start;
        // int_0^t of cos/sin(a + b s) ds = t cos/sin(a + b t/2) sinc(b t/2).
        let (s_sum, c_sum) = rotated(self.sum, p_sum);
        let (s_diff, c_diff) = rotated(self.diff, p_diff);
        let (s_mid, _) = rotated(self.theta, p_q);
        Cartesian {
            x: p.x + 0.5 * vt * (c_sum * k_sum + c_diff * k_diff),
            y: p.y + 0.5 * vt * (s_sum * k_sum - s_diff * k_diff),
            z: p.z + vt * s_mid * k_q,
            psi: p.psi + u[2] * t,
            theta: p.theta + u[1] * t,
        }
    }

    /// The generated inverse map in the start's frame, with the checked
    /// wrapper's domain checks on the squared horizontal range.
    fn spherical(&self, c: &Cartesian) -> Result<Spherical, LawError> {
        let h2 = c.x * c.x + c.y * c.y;
        let rho2 = h2 + c.z * c.z;
        // horizontal range <= AXIS_TOL rho (rho = 0 included): the spherical
        // coordinates are singular there.
        // (False for a NaN too, so an overflowed pose is refused here.)
        let off_axis = h2 > AXIS_TOL * AXIS_TOL * rho2;
        if !off_axis {
            return Err(LawError::OnSingularAxis {
                horizontal_range: libm::sqrt(h2),
            });
        }
        let f = &self.frame;
        let o = raw::cartesian_to_spherical(
            c.x, c.y, c.z, c.psi, c.theta, f.x, f.y, f.z, f.psi, f.theta,
        );
        let s = Spherical {
            rho: o.rho,
            delta: o.delta,
            gamma: o.gamma,
            zeta: o.zeta,
            theta: o.theta_rel,
        };
        for (output, x) in [
            ("rho", s.rho),
            ("delta", s.delta),
            ("gamma", s.gamma),
            ("zeta", s.zeta),
            ("theta_rel", s.theta),
        ] {
            if !x.is_finite() {
                return Err(LawError::NonFiniteOutput { output });
            }
        }
        // cos(zeta) = h / rho > AXIS_TOL = COS_ZETA_MIN: in D (to rounding
        // of the atan2; the checked functions the state goes to next
        // re-check it).
        const _: () = assert!(AXIS_TOL <= COS_ZETA_MIN);
        Ok(s)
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
        self.at(u, t).map(|s| nearest_branch(s, delta_ref))
    }

    /// The held path under `u` at `dt, 2 dt, 3 dt, ...` ([`HeldPath::next`]).
    ///
    /// # Errors
    ///
    /// [`LawError::NonFinite`] (`"v"`, `"q"`, `"r_tilde"`, `"dt"`).
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn path(&self, u: [f64; 3], dt: f64) -> Result<HeldPath<'_>, LawError> {
        check_input(u)?;
        if !dt.is_finite() {
            return Err(LawError::NonFinite { field: "dt" });
        }
        let [_, q, r] = u;
        let half = 0.5 * dt;
        let step = [(q + r) * half, (q - r) * half, q * half];
        Ok(HeldPath {
            flow: self,
            u,
            dt,
            k: 0,
            step,
            rot: step.map(sin_cos),
            now: [(0.0, 1.0); 3],
            delta: self.start_delta(),
        })
    }
}

fn check_input(u: [f64; 3]) -> Result<(), LawError> {
    for (field, x) in [("v", u[0]), ("q", u[1]), ("r_tilde", u[2])] {
        if !x.is_finite() {
            return Err(LawError::NonFinite { field });
        }
    }
    Ok(())
}

/// `s` with `delta`, `gamma` moved by the multiple of `2 pi` that brings
/// `delta` nearest `delta_ref`.
fn nearest_branch(mut s: Spherical, delta_ref: f64) -> Spherical {
    let gap = delta_ref - s.delta;
    // Within half a turn already (the usual case): no rounding needed.
    if gap.abs() > 0.5 * TAU {
        let turns = libm::round(gap / TAU);
        s.delta += TAU * turns;
        s.gamma += TAU * turns;
    }
    s
}

/// Equally spaced points of a held path ([`HeldFlow::path`]): the `k`-th
/// call of [`HeldPath::next`] returns the state at `k dt`, its angles
/// continuing the previous point's branch ([`HeldFlow::at_near`]).
#[derive(Clone, Copy, Debug)]
pub struct HeldPath<'f> {
    flow: &'f HeldFlow,
    u: [f64; 3],
    dt: f64,
    k: u32,
    /// The half-angle steps `(q +- r~) dt/2`, `q dt/2` and their `(sin, cos)`.
    step: [f64; 3],
    rot: [(f64, f64); 3],
    /// `(sin, cos)` of `k` steps.
    now: [(f64, f64); 3],
    delta: f64,
}

impl HeldPath<'_> {
    /// The state at the next point.
    ///
    /// # Errors
    ///
    /// As [`HeldFlow::at`].
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    #[allow(clippy::should_implement_trait)] // fallible, and never ends: not an Iterator
    pub fn next(&mut self) -> Result<Spherical, LawError> {
        self.k = self.k.saturating_add(1);
        let k = f64::from(self.k);
        let t = k * self.dt;
        for i in 0..3 {
            self.now[i] = rotated(self.now[i], self.rot[i]);
        }
        let sincs = [0, 1, 2].map(|i| sinc_of(k * self.step[i], self.now[i].0));
        let c = self
            .flow
            .displaced(self.u[0] * t, self.now, sincs, self.u, t);
        let s = nearest_branch(self.flow.spherical(&c)?, self.delta);
        self.delta = s.delta;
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
