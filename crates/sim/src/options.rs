//! Integrator options and their validation.

use crate::error::InvalidInput;

/// The integration method (an explicit Runge–Kutta pair, the linearly
/// implicit Rosenbrock method RODAS, or automatic switching between them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Method {
    /// Dormand–Prince 5(4) (Hairer's `dopri5`): 7 stages, FSAL (6 field
    /// evaluations per step), PI step-size control, 4th-order continuous
    /// extension at no extra cost. The default.
    #[default]
    Dopri5,
    /// Dormand–Prince 8(5,3) (Hairer's `dop853`, as in SciPy's `DOP853`):
    /// 12 stages, FSAL (12 field evaluations per step), error estimate
    /// combining the 5th- and 3rd-order estimators, step-size control with
    /// exponent 1/8, 7th-order continuous extension that costs 3 more field
    /// evaluations for each step on which it is used (see
    /// [`Integrator::prepare_dense`](crate::Integrator::prepare_dense)).
    /// Much cheaper than [`Method::Dopri5`] at tight tolerances.
    Dop853,
    /// The L-stable, stiffly accurate Rosenbrock method RODAS of order 4(3)
    /// (Hairer & Wanner, *Solving ODEs II*, §IV.7; Hairer's `rodas.f`):
    /// 6 stages, 5 field evaluations per trial step plus `f(t_new, y_new)`
    /// on acceptance, one Jacobian per accepted step (`df/dy` and `df/dt`,
    /// reused across rejected trials): the field's analytic one if it has
    /// one ([`VectorField::jacobian`](crate::VectorField::jacobian)), else
    /// finite differences, `N + 1` field evaluations) and one LU factorisation of `I / (h gamma) - J`
    /// per trial step. Error estimate from the embedded 3rd-order solution,
    /// `rodas.f`'s step-size control (`h_new / h` in `[0.2, 6]`, exponent
    /// 1/4, Gustafsson's predictive controller), 3rd-order continuous
    /// extension at no extra cost. For stiff problems.
    Rodas4,
    /// The L-stable, stiffly accurate implicit Runge–Kutta method Radau IIA
    /// of order 5 (3 stages; Hairer & Wanner, *Solving ODEs II*, §IV.8;
    /// Hairer's `radau5.f`): the collocation system solved by simplified
    /// Newton (3 field evaluations per iteration, one real and one complex
    /// `N x N` LU per iteration matrix), the Jacobian (analytic if the field
    /// has one, else `N` finite-difference evaluations) and the LUs reused
    /// across steps while Newton converges fast and the step size is kept;
    /// error estimate of order 3 and `radau5.f`'s tolerance map
    /// `rtol' = 0.1 rtol^(2/3)` (the solution itself is of order 5),
    /// Gustafsson's predictive controller, the collocation polynomial as
    /// continuous extension (no extra cost). For stiff problems at tight
    /// tolerances.
    Radau5,
    /// Stiffness-aware switching: starts with [`Method::Dop853`] and
    /// switches to [`Method::Rodas4`] for the rest of the run when
    /// `dop853.f`'s stiffness test fires (`h ||f(y_new) - f(Y_12)|| /
    /// ||y_new - Y_12|| > 6.1` on 15 accepted steps, the count reset by 6
    /// consecutive non-stiff ones; tested on every accepted step) or when
    /// 50 consecutive accepted steps are shorter than `1e-8` times the time
    /// scale (`t_bound - t0` given to [`Integrator::start`](crate::Integrator::start)).
    /// The switch time is recorded in [`Stats::stiff_switch_t`](crate::Stats::stiff_switch_t).
    Auto,
    /// As [`Method::Auto`], with [`Method::Radau5`] instead of
    /// [`Method::Rodas4`] after the switch.
    AutoRadau5,
}

/// Options of the adaptive integrators.
///
/// With [`Method::Dopri5`] the local error of a step is accepted when the
/// RMS norm `sqrt(mean_i (err_i / sc_i)^2) <= 1`, with
/// `sc_i = atol + rtol * max(|y_i|, |y_new_i|)`. With [`Method::Dop853`]
/// the norm is `dop853.f`'s / SciPy's combination of the 5th-order estimate
/// `e5` and the 3rd-order estimate `e3`:
/// `sum(e5/sc)^2 / sqrt(N * (sum(e5/sc)^2 + 0.01 sum(e3/sc)^2))`.
/// With [`Method::Rodas4`] it is the RMS norm of `y_new - y_embedded`; with
/// [`Method::Radau5`] the RMS norm of `radau5.f`'s error estimate with the
/// scale built from `radau5.f`'s transformed tolerances
/// (`rtol' = 0.1 rtol^(2/3)`, `atol' = atol rtol' / rtol`).
///
/// Build it with struct-update syntax from [`Options::default`] (or
/// [`Options::with_tolerances`]), e.g.
/// `Options { method: Method::Dop853, ..Options::default() }`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Options {
    /// Relative tolerance; finite and at least `10 * f64::EPSILON`. Default `1e-9`.
    pub rtol: f64,
    /// Absolute tolerance; finite and non-negative. Default `1e-12`.
    pub atol: f64,
    /// Largest step size; positive (may be `f64::INFINITY`). Default `f64::INFINITY`.
    pub h_max: f64,
    /// Smallest step size the step-size controller may propose before the
    /// integration fails with [`SimError::StepSizeUnderflow`](crate::SimError::StepSizeUnderflow);
    /// finite, non-negative and below `h_max`. Default `0` (only the
    /// floating-point limit `0.1 |h| <= eps |t|` applies). A step shortened
    /// to land exactly on an output or control instant is never compared
    /// against `h_min`.
    pub h_min: f64,
    /// Largest number of attempted (accepted plus rejected) steps per run; at
    /// least 1. Default `1_000_000`.
    pub max_steps: u64,
    /// The integration method. Default [`Method::Dopri5`].
    pub method: Method,
    /// [`simulate_zoh`](crate::simulate_zoh) only: keep every `k`-th control
    /// instant in [`ZohSolution::samples`](crate::ZohSolution::samples) (the
    /// first and the last are always kept), so a long run at a high control
    /// rate does not hold every sample in memory. At least 1. Default `1`
    /// (every instant). Events and the controller are unaffected.
    pub zoh_keep_every: usize,
}

impl Default for Options {
    fn default() -> Self {
        Self {
            rtol: 1e-9,
            atol: 1e-12,
            h_max: f64::INFINITY,
            h_min: 0.0,
            max_steps: 1_000_000,
            method: Method::Dopri5,
            zoh_keep_every: 1,
        }
    }
}

impl Options {
    /// Default options with the given tolerances.
    #[must_use]
    pub fn with_tolerances(rtol: f64, atol: f64) -> Self {
        Self {
            rtol,
            atol,
            ..Self::default()
        }
    }

    /// Checks every field; returns the first violated condition.
    ///
    /// # Errors
    /// [`InvalidInput`] naming the offending option.
    pub fn validate(&self) -> Result<(), InvalidInput> {
        if !(self.rtol.is_finite() && self.rtol >= 10.0 * f64::EPSILON) {
            return Err(InvalidInput::new(
                "rtol must be finite and at least 10 * f64::EPSILON",
            ));
        }
        if !(self.atol.is_finite() && self.atol >= 0.0) {
            return Err(InvalidInput::new("atol must be finite and non-negative"));
        }
        if self.h_max.is_nan() || self.h_max <= 0.0 {
            return Err(InvalidInput::new("h_max must be positive"));
        }
        if !(self.h_min.is_finite() && self.h_min >= 0.0 && self.h_min < self.h_max) {
            return Err(InvalidInput::new(
                "h_min must be finite, non-negative and below h_max",
            ));
        }
        if self.max_steps == 0 {
            return Err(InvalidInput::new("max_steps must be at least 1"));
        }
        if self.zoh_keep_every == 0 {
            return Err(InvalidInput::new("zoh_keep_every must be at least 1"));
        }
        Ok(())
    }
}
