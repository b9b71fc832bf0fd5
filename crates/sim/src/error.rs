//! Typed errors of the simulation layer.

use core::convert::Infallible;
use core::fmt;

/// An option or argument that violates its documented precondition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InvalidInput {
    /// Which condition was violated.
    pub what: &'static str,
}

impl InvalidInput {
    /// An invalid-input error with the given description.
    #[must_use]
    pub const fn new(what: &'static str) -> Self {
        Self { what }
    }
}

impl fmt::Display for InvalidInput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid input: {}", self.what)
    }
}

impl std::error::Error for InvalidInput {}

/// Why a simulation stopped before reaching its end time (other than a
/// terminal event, which is a normal outcome).
///
/// `E` is the error type of the user's vector field (or, in sampled-data
/// mode, of the controller); use [`core::convert::Infallible`] when the
/// field cannot fail.
#[derive(Debug, Clone, PartialEq)]
pub enum SimError<E> {
    /// An option or argument was rejected before integrating.
    Invalid(InvalidInput),
    /// The step-size controller asked for a step below `h_min`, or so small
    /// that `t + h` cannot be distinguished from `t` (`0.1 |h| <= eps |t|`).
    StepSizeUnderflow {
        /// Time reached.
        t: f64,
        /// The step size that was refused.
        h: f64,
    },
    /// `max_steps` attempted steps were used up.
    TooManySteps {
        /// Time reached.
        t: f64,
    },
    /// The state (or its derivative) is not finite and could not be avoided
    /// by shortening the step: either the initial state or its derivative is
    /// non-finite, or every trial step down to the underflow limit produced
    /// non-finite values.
    NonFiniteState {
        /// Time reached (start of the failing step).
        t: f64,
    },
    /// The sampled-data controller returned a non-finite input.
    NonFiniteInput {
        /// Control instant.
        t: f64,
    },
    /// The vector field (in sampled-data mode: the controller) returned an
    /// error; integration stops at once.
    Field {
        /// Time at which the failing evaluation was requested.
        t: f64,
        /// The field's own error.
        source: E,
    },
}

impl<E> From<InvalidInput> for SimError<E> {
    fn from(e: InvalidInput) -> Self {
        Self::Invalid(e)
    }
}

impl SimError<Infallible> {
    /// Re-types an error of an infallible field into any error type.
    #[must_use]
    pub fn widen<E>(self) -> SimError<E> {
        match self {
            Self::Invalid(e) => SimError::Invalid(e),
            Self::StepSizeUnderflow { t, h } => SimError::StepSizeUnderflow { t, h },
            Self::TooManySteps { t } => SimError::TooManySteps { t },
            Self::NonFiniteState { t } => SimError::NonFiniteState { t },
            Self::NonFiniteInput { t } => SimError::NonFiniteInput { t },
            Self::Field { source, .. } => match source {},
        }
    }
}

impl<E: fmt::Display> fmt::Display for SimError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Invalid(e) => e.fmt(f),
            Self::StepSizeUnderflow { t, h } => {
                write!(f, "step size underflow at t = {t:e} (h = {h:e})")
            }
            Self::TooManySteps { t } => write!(f, "too many steps, stopped at t = {t:e}"),
            Self::NonFiniteState { t } => write!(f, "non-finite state at t = {t:e}"),
            Self::NonFiniteInput { t } => write!(f, "non-finite control input at t = {t:e}"),
            Self::Field { t, source } => write!(f, "vector field failed at t = {t:e}: {source}"),
        }
    }
}

impl<E: std::error::Error + 'static> std::error::Error for SimError<E> {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Invalid(e) => Some(e),
            Self::Field { source, .. } => Some(source),
            _ => None,
        }
    }
}
