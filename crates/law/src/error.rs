//! The typed error of every fallible function in this crate.

use core::fmt;

/// Smallest admissible `cos(zeta)`.
///
/// The domain of the law is `|zeta| < pi/2` (eq:domainD). In floating point
/// `cos(zeta)` never reaches `0` for a finite `zeta` (the `f64` nearest to
/// `pi/2` has a cosine of about `6.1e-17`), so the domain check also rejects
/// any state with `cos(zeta) <= COS_ZETA_MIN`.
pub const COS_ZETA_MIN: f64 = 1e-12;

/// Largest admissible `|rho|`, `|delta|`, `|gamma|`, `|theta|`: with gains in
/// `[GAIN_MIN, GAIN_MAX]`, every output is finite inside this range, so a
/// state beyond it is refused with [`LawError::OutOfRange`] up front. The same
/// range as the generated crate's (one definition of where the law may
/// overflow, checked by the conformance suite on both implementations).
pub const STATE_MAX: f64 = 1e50;

/// Smallest admissible gain (see [`STATE_MAX`]).
pub const GAIN_MIN: f64 = 1e-50;

/// Largest admissible gain (see [`STATE_MAX`]).
pub const GAIN_MAX: f64 = 1e50;

/// Relative tolerance for the singular axis (the vertical through the target).
///
/// A Cartesian position whose horizontal range to the target is
/// `<= AXIS_TOL * rho` (with `rho > 0`) is reported as
/// [`LawError::OnSingularAxis`]: there `delta` and `gamma` are undefined
/// (Table tab:spherical_coords) and `cos(zeta) <= AXIS_TOL`.
pub const AXIS_TOL: f64 = 1e-12;

/// Why a function of this crate refused its input or its result.
///
/// No function of this crate panics or returns a non-finite number in `Ok`;
/// every such case is one of these variants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LawError {
    /// An input is NaN or infinite; `field` names it (`"rho"`, `"delta"`,
    /// `"gamma"`, `"zeta"`, `"theta"`, `"x"`, ..., `"target.x"`, ..., `"v"`,
    /// `"q"`, `"r_tilde"`).
    NonFinite {
        /// Name of the offending input.
        field: &'static str,
    },
    /// A gain is not finite or not in `[GAIN_MIN, GAIN_MAX]` (Theorem 1
    /// requires `k1, ..., k5 > 0`; the bounds keep every output finite).
    InvalidGain {
        /// `"k1"`, ..., `"k5"`.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// `|rho|`, `|delta|`, `|gamma|` or `|theta|` exceeds [`STATE_MAX`].
    OutOfRange {
        /// The state field.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The range `rho` is negative.
    NegativeRange {
        /// The rejected value.
        rho: f64,
    },
    /// `zeta` is outside the domain `|zeta| < pi/2` (eq:domainD), or
    /// `cos(zeta) <= COS_ZETA_MIN`.
    OutsideDomain {
        /// The rejected value.
        zeta: f64,
    },
    /// A Cartesian position lies on the vertical through the target
    /// (horizontal range `<= AXIS_TOL * rho`, `rho > 0`), where the spherical
    /// coordinates are undefined.
    OnSingularAxis {
        /// The horizontal range to the target.
        horizontal_range: f64,
    },
    /// The target's pitch `theta*` is not zero. Theorem 1 is not claimed for
    /// such a target: with `theta* != 0` the caption's relative pitch
    /// `theta - theta*` of Table tab:spherical_coords does not obey
    /// eq:spheric_3d_sys, whose trigonometric terms contain the absolute pitch
    /// (finding F1 of docs/certificate.md: the printed form is refuted, the
    /// corrected dynamics are proved, the law is not). So the coordinate maps
    /// give no numbers for it.
    PitchedTarget {
        /// The rejected target pitch `theta*`.
        theta: f64,
    },
    /// The inputs were admissible but a result overflowed or became NaN;
    /// `output` names the first such result.
    NonFiniteOutput {
        /// Name of the offending output (`"v"`, `"q"`, `"V"`, `"rho_dot"`, ...).
        output: &'static str,
    },
}

impl LawError {
    /// A short stable name of the variant, for logs and for comparing two
    /// implementations: `"non-finite"`, `"invalid-gain"`, `"negative-range"`,
    /// `"outside-domain"`, `"singular-axis"`, `"pitched-target"`,
    /// `"out-of-range"`, `"non-finite-output"`.
    pub fn kind(&self) -> &'static str {
        match self {
            LawError::NonFinite { .. } => "non-finite",
            LawError::InvalidGain { .. } => "invalid-gain",
            LawError::OutOfRange { .. } => "out-of-range",
            LawError::NegativeRange { .. } => "negative-range",
            LawError::OutsideDomain { .. } => "outside-domain",
            LawError::OnSingularAxis { .. } => "singular-axis",
            LawError::PitchedTarget { .. } => "pitched-target",
            LawError::NonFiniteOutput { .. } => "non-finite-output",
        }
    }
}

impl fmt::Display for LawError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LawError::NonFinite { field } => write!(f, "input `{field}` is not finite"),
            LawError::InvalidGain { name, value } => {
                write!(
                    f,
                    "gain `{name}` = {value:?} must be finite and in [{GAIN_MIN:e}, {GAIN_MAX:e}]"
                )
            }
            LawError::OutOfRange { field, value } => write!(
                f,
                "`{field}` = {value:?} exceeds {STATE_MAX:e} in magnitude (outputs could overflow)"
            ),
            LawError::NegativeRange { rho } => write!(f, "range rho = {rho:?} is negative"),
            LawError::OutsideDomain { zeta } => write!(
                f,
                "elevation zeta = {zeta:?} is outside the domain |zeta| < pi/2 \
                 (cos(zeta) must exceed {COS_ZETA_MIN:e})"
            ),
            LawError::OnSingularAxis { horizontal_range } => write!(
                f,
                "position is on the vertical through the target \
                 (horizontal range {horizontal_range:e}); spherical coordinates are undefined"
            ),
            LawError::PitchedTarget { theta } => write!(
                f,
                "target pitch theta* = {theta:?} is not 0: Theorem 1 is not claimed for a pitched \
                 target (finding F1: the relative pitch theta - theta* does not obey \
                 eq:spheric_3d_sys)"
            ),
            LawError::NonFiniteOutput { output } => {
                write!(f, "output `{output}` is not finite (overflow or NaN)")
            }
        }
    }
}

impl std::error::Error for LawError {}
