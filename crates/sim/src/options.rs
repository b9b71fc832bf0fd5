//! Integrator options and their validation.

use crate::error::InvalidInput;

/// Options of the adaptive Dormand–Prince 5(4) integrator.
///
/// The local error of a step is accepted when the RMS norm
/// `sqrt(mean_i (err_i / (atol + rtol * max(|y_i|, |y_new_i|)))^2) <= 1`.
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
}

impl Default for Options {
    fn default() -> Self {
        Self {
            rtol: 1e-9,
            atol: 1e-12,
            h_max: f64::INFINITY,
            h_min: 0.0,
            max_steps: 1_000_000,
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
        Ok(())
    }
}
