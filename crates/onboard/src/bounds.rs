//! The input box: validated limits, `R(theta)`, `d*` and the steepest vertex.

use core::fmt;

use nh3d_generated::primitives;

/// Floor on `|cos(theta)|` used to turn the physical yaw-rate bound
/// `|r~ cos(theta)| <= r_max` into a finite bound on `r~`:
/// `|r~| <= r_max / max(|cos(theta)|, COS_THETA_FLOOR)`.
///
/// The floored bound is never looser than the physical one, so every input the
/// filter returns satisfies `|r~ cos(theta)| <= r_max`; it only matters within
/// `1e-6` rad of `theta = pi/2 + k pi` and keeps `r~` finite there.
pub const COS_THETA_FLOOR: f64 = 1e-6;

/// Why [`Bounds::new`] refused its arguments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BoundsError {
    /// A limit is NaN or infinite.
    NonFinite {
        /// `"v_min"`, `"v_max"`, `"q_max"`, `"r_max"` or `"r_tilde_max"`.
        field: &'static str,
    },
    /// A limit that must be strictly positive is not
    /// (`v_max`, `q_max`, `r_max`, `r_tilde_max`).
    NonPositive {
        /// Name of the limit.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// `v_min > v_max`.
    Inverted {
        /// The rejected minimum speed.
        v_min: f64,
        /// The rejected maximum speed.
        v_max: f64,
    },
    /// `v_min > 0`: a forward-only vehicle with a minimum speed. The
    /// feasibility proof of the hard decrease needs `v_min <= 0` (see the
    /// nh3d-saturate docs, "Why `v_min <= 0`"): with `v_min > 0` there are
    /// states where no admissible input decreases `V`.
    PositiveMinSpeed {
        /// The rejected minimum speed.
        v_min: f64,
    },
}

impl fmt::Display for BoundsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BoundsError::NonFinite { field } => write!(f, "bound `{field}` is not finite"),
            BoundsError::NonPositive { field, value } => {
                write!(f, "bound `{field}` = {value:?} must be > 0")
            }
            BoundsError::Inverted { v_min, v_max } => {
                write!(f, "v_min = {v_min:?} > v_max = {v_max:?}")
            }
            BoundsError::PositiveMinSpeed { v_min } => write!(
                f,
                "v_min = {v_min:?} > 0: the hard decrease of V is not always feasible (need v_min <= 0)"
            ),
        }
    }
}

impl core::error::Error for BoundsError {}

/// Input limits: `v_min <= v <= v_max`, `|q| <= q_max`,
/// `|r~ cos(theta)| <= r_max` (physical yaw rate) and optionally
/// `|r~| <= r_tilde_max`.
///
/// Only [`Bounds::new`] and [`Bounds::DEFAULT`] build one, so a `Bounds` is
/// always valid: finite, `v_min <= 0 < v_max`, `q_max, r_max > 0`,
/// `r_tilde_max > 0` if present.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    v_min: f64,
    v_max: f64,
    q_max: f64,
    r_max: f64,
    r_tilde_max: Option<f64>,
}

impl Bounds {
    /// `v` in `[0, 1]`, `|q| <= 1`, `|r~ cos(theta)| <= 1`, no extra bound on `r~`.
    pub const DEFAULT: Bounds = Bounds {
        v_min: 0.0,
        v_max: 1.0,
        q_max: 1.0,
        r_max: 1.0,
        r_tilde_max: None,
    };

    /// Validated bounds.
    ///
    /// # Errors
    ///
    /// [`BoundsError`]: non-finite values, non-positive `v_max`, `q_max`,
    /// `r_max`, `r_tilde_max`, `v_min > v_max`, or `v_min > 0`.
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn new(
        v_min: f64,
        v_max: f64,
        q_max: f64,
        r_max: f64,
        r_tilde_max: Option<f64>,
    ) -> Result<Bounds, BoundsError> {
        // `r_tilde_max` is checked with the others when present (a NaN stand-in
        // would be reported as `r_tilde_max`, so use a valid placeholder).
        let rt = r_tilde_max.unwrap_or(1.0);
        let fields = [
            ("v_min", v_min),
            ("v_max", v_max),
            ("q_max", q_max),
            ("r_max", r_max),
            ("r_tilde_max", rt),
        ];
        for (field, value) in fields {
            if !value.is_finite() {
                return Err(BoundsError::NonFinite { field });
            }
        }
        if v_min > v_max {
            return Err(BoundsError::Inverted { v_min, v_max });
        }
        for (field, value) in [fields[1], fields[2], fields[3], fields[4]] {
            if value <= 0.0 {
                return Err(BoundsError::NonPositive { field, value });
            }
        }
        if v_min > 0.0 {
            return Err(BoundsError::PositiveMinSpeed { v_min });
        }
        Ok(Bounds {
            v_min,
            v_max,
            q_max,
            r_max,
            r_tilde_max,
        })
    }

    /// Minimum surge speed (`<= 0`).
    #[must_use]
    pub fn v_min(&self) -> f64 {
        self.v_min
    }
    /// Maximum surge speed (`> 0`).
    #[must_use]
    pub fn v_max(&self) -> f64 {
        self.v_max
    }
    /// Pitch-rate limit.
    #[must_use]
    pub fn q_max(&self) -> f64 {
        self.q_max
    }
    /// Physical yaw-rate limit on `r = r~ cos(theta)`.
    #[must_use]
    pub fn r_max(&self) -> f64 {
        self.r_max
    }
    /// Optional limit on `r~` itself.
    #[must_use]
    pub fn r_tilde_max(&self) -> Option<f64> {
        self.r_tilde_max
    }

    /// The same bounds with the speed limits capped by `cap > 0`:
    /// `v_max' = min(v_max, cap)`, `v_min' = max(v_min, -cap)` (the range-rate
    /// cap `cap = lambda rho`). Still valid (`v_min' <= 0 < v_max'`); a cap that
    /// is not finite and `> 0` is replaced by the smallest positive normal.
    #[must_use]
    pub fn with_speed_cap(&self, cap: f64) -> Bounds {
        let cap = if cap.is_finite() && cap > 0.0 {
            cap.max(f64::MIN_POSITIVE)
        } else {
            f64::MIN_POSITIVE
        };
        Bounds {
            v_min: self.v_min.max(-cap),
            v_max: self.v_max.min(cap),
            ..*self
        }
    }

    /// The bound `R(theta)` on `|r~|` at pitch `theta`:
    /// `min(r_tilde_max, r_max / max(|cos theta|, COS_THETA_FLOOR))`.
    /// Always finite and `> 0` (for a NaN `theta`, the floored value).
    #[must_use]
    pub fn r_tilde_bound(&self, theta: f64) -> f64 {
        self.r_tilde_bound_from_cos(primitives::cos(theta))
    }

    /// [`Bounds::r_tilde_bound`] from `cos(theta)` (the filter takes it from
    /// the generated call that computes it anyway).
    #[must_use]
    pub fn r_tilde_bound_from_cos(&self, cos_theta: f64) -> f64 {
        let c = cos_theta.abs().max(COS_THETA_FLOOR);
        let phys = self.r_max / c;
        match self.r_tilde_max {
            Some(rt) => rt.min(phys),
            None => phys,
        }
    }

    /// Lower and upper bounds `([v_min, -q_max, -R], [v_max, q_max, R])` of
    /// the input box at pitch `theta`.
    #[must_use]
    pub fn input_box(&self, theta: f64) -> ([f64; 3], [f64; 3]) {
        self.input_box_from_cos(primitives::cos(theta))
    }

    /// [`Bounds::input_box`] from `cos(theta)`.
    #[must_use]
    pub fn input_box_from_cos(&self, cos_theta: f64) -> ([f64; 3], [f64; 3]) {
        let r = self.r_tilde_bound_from_cos(cos_theta);
        ([self.v_min, -self.q_max, -r], [self.v_max, self.q_max, r])
    }

    /// Largest excess of `u = [v, q, r~]` over these bounds at pitch cosine
    /// `cos_theta`: the maximum of `v_min - v`, `v - v_max`, `|q| - q_max`,
    /// `|r~ cos theta| - r_max` and (if set) `|r~| - r_tilde_max`, in the
    /// inputs' own units. `<= 0` when `u` is within the physical limits
    /// (the floored box of [`Bounds::input_box`] is inside them, so every
    /// filter answer has excess `<= 0`). NaN if `u` or `cos_theta` is not
    /// finite (a NaN is never reported as "inside").
    #[must_use]
    pub fn excess(&self, u: [f64; 3], cos_theta: f64) -> f64 {
        self.excess_scaled(u, cos_theta, [1.0; 4])
    }

    /// [`Bounds::excess`] with each face relative to its limit: `v` by the
    /// span `v_max - v_min`, `q` by `q_max`, `r` by `r_max`, `r~` by
    /// `r_tilde_max` (a dimensionless ranking of how far outside).
    #[must_use]
    pub fn relative_excess(&self, u: [f64; 3], cos_theta: f64) -> f64 {
        let span = self.v_max - self.v_min;
        let rt = self.r_tilde_max.unwrap_or(1.0);
        self.excess_scaled(u, cos_theta, [span, self.q_max, self.r_max, rt])
    }

    /// The faces `[v, q, r, r~]` divided by `scale`; NaN for non-finite input.
    fn excess_scaled(&self, u: [f64; 3], cos_theta: f64, scale: [f64; 4]) -> f64 {
        if !(u[0].is_finite() && u[1].is_finite() && u[2].is_finite() && cos_theta.is_finite()) {
            return f64::NAN;
        }
        let mut e = ((self.v_min - u[0]) / scale[0])
            .max((u[0] - self.v_max) / scale[0])
            .max((u[1].abs() - self.q_max) / scale[1])
            .max(((u[2] * cos_theta).abs() - self.r_max) / scale[2]);
        if let Some(rt) = self.r_tilde_max {
            e = e.max((u[2].abs() - rt) / scale[3]);
        }
        e
    }
}

/// The nominal input clamped componentwise to the input box at pitch `theta`
/// (the naive saturation baseline). Non-finite components are not repaired.
#[must_use]
pub fn clipped(u_nom: [f64; 3], bounds: &Bounds, theta: f64) -> [f64; 3] {
    let (lo, hi) = bounds.input_box(theta);
    clamp_to_box(u_nom, lo, hi)
}

/// `u` clamped componentwise to `[lo, hi]` (`lo <= hi`; never panics, unlike
/// `f64::clamp`, and passes NaN through).
#[must_use]
pub fn clamp_to_box(u: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> [f64; 3] {
    let c = |x: f64, l: f64, h: f64| {
        if x < l {
            l
        } else if x > h {
            h
        } else {
            x
        }
    };
    [
        c(u[0], lo[0], hi[0]),
        c(u[1], lo[1], hi[1]),
        c(u[2], lo[2], hi[2]),
    ]
}

/// `d*(Theta) = -min over the input box of a.u`, in closed form:
/// `max(-a_v v_min, -a_v v_max) + |a_q| q_max + |a_r~| R(theta)`.
///
/// `d* >= 0` always; `d* > 0` at every `Theta != 0` in D for every valid
/// [`Bounds`] (proof in the nh3d-saturate docs).
#[must_use]
pub fn d_star(a: [f64; 3], bounds: &Bounds, theta: f64) -> f64 {
    (-a[0] * bounds.v_min).max(-a[0] * bounds.v_max)
        + a[1].abs() * bounds.q_max
        + a[2].abs() * bounds.r_tilde_bound(theta)
}

/// The box vertex minimising `a.u` (so `a.u = -d*`); ties (`a_i = 0`) pick `0`.
#[must_use]
pub fn steepest_vertex(a: [f64; 3], bounds: &Bounds, theta: f64) -> [f64; 3] {
    let (lo, hi) = bounds.input_box(theta);
    box_steepest_vertex(a, lo, hi)
}

/// [`steepest_vertex`] of the box `[lo, hi]` (which contains 0).
#[must_use]
pub fn box_steepest_vertex(a: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> [f64; 3] {
    let pick = |ai: f64, l: f64, h: f64| {
        if ai < 0.0 {
            h
        } else if ai > 0.0 {
            l
        } else {
            0.0
        }
    };
    [
        pick(a[0], lo[0], hi[0]),
        pick(a[1], lo[1], hi[1]),
        pick(a[2], lo[2], hi[2]),
    ]
}
