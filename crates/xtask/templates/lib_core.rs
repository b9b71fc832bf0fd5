#![doc = include_str!("../README.md")]
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

// With the default `std` feature, `sqrt` goes to std's f64 method (the
// hardware instruction; the other math calls use the `libm` crate in every
// build, see `primitives`); the crate itself never uses anything else from std.
#[cfg(feature = "std")]
extern crate std;

// The checked API below is hand-written template code (crates/xtask/templates/
// lib.rs.tera): it validates inputs and outputs and calls the generated core
// in `raw`. It contains no formula of the control law; every formula lives in
// `raw`, printed from the proved IR.

pub mod primitives;
pub mod raw;
pub mod single;

use core::f64::consts::FRAC_PI_2;
use core::fmt;

/// Smallest admissible `cos(zeta)`: a spherical state with
/// `cos(zeta) <= COS_ZETA_MIN` (or `|zeta| >= pi/2`) is outside the domain D
/// and rejected with [`LawError::OutsideDomain`].
pub const COS_ZETA_MIN: f64 = 1e-12;

/// Largest admissible magnitude of `rho`, `delta`, `gamma` and `theta`.
/// Together with gains in `[GAIN_MIN, GAIN_MAX]` this is the range in which
/// every output of the checked functions is finite (the squares and products
/// in V and the law stay below f64's overflow): outside it a state is refused
/// with [`LawError::OutOfRange`] before any arithmetic, by this crate and the
/// reference law alike, so the two never disagree on overflow. The first
/// overflow found by sampling lies beyond 1e60 (conformance test
/// `range_limits_keep_every_output_finite`); the limit leaves ten orders of
/// margin and is far beyond any vehicle (metres, radians).
pub const STATE_MAX: f64 = 1e50;

/// Smallest admissible gain (see [`STATE_MAX`]); smaller gains are refused
/// with [`LawError::InvalidGain`].
pub const GAIN_MIN: f64 = 1e-50;

/// Largest admissible gain (see [`STATE_MAX`]); larger gains are refused
/// with [`LawError::InvalidGain`].
pub const GAIN_MAX: f64 = 1e50;

/// Relative tolerance of the singular axis: a Cartesian state whose
/// horizontal distance to the target is `<= AXIS_TOL * rho` (with `rho > 0`)
/// is on the vertical line through the target, where the spherical
/// coordinates are singular, and is rejected with [`LawError::OnSingularAxis`].
pub const AXIS_TOL: f64 = 1e-12;

/// Why a checked function refused its input or its result.
///
/// The checked functions never panic and never return NaN or infinities:
/// every such case is one of these variants.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LawError {
    /// An input field is NaN or infinite.
    NonFinite {
        /// Name of the offending field (`"rho"`, `"target.x"`, `"v"`, ...).
        field: &'static str,
    },
    /// A gain is not finite or not in `[GAIN_MIN, GAIN_MAX]` (in particular
    /// not strictly positive).
    InvalidGain {
        /// `"k1"` ... `"k5"`.
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// A state field's magnitude exceeds [`STATE_MAX`], where outputs could
    /// overflow.
    OutOfRange {
        /// `"rho"`, `"delta"`, `"gamma"` or `"theta"`.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// The range `rho` is negative.
    NegativeRange {
        /// The rejected value.
        rho: f64,
    },
    /// `zeta` is outside the domain D: `|zeta| >= pi/2` or
    /// `cos(zeta) <= COS_ZETA_MIN`.
    OutsideDomain {
        /// The rejected value.
        zeta: f64,
    },
    /// The Cartesian state is on (within [`AXIS_TOL`] of) the vertical line
    /// through the target, where the spherical coordinates are singular.
    OnSingularAxis {
        /// Horizontal distance from the vehicle to the target.
        horizontal_range: f64,
    },
    /// The target's pitch `theta*` is not zero. Theorem 1 is not claimed for
    /// such a target: with `theta* != 0` the relative pitch `theta - theta*`
    /// of Table tab:spherical_coords does not obey eq:spheric_3d_sys, whose
    /// trigonometric terms contain the absolute pitch (finding F1 of
    /// docs/certificate.md: the printed form is refuted, the corrected
    /// dynamics are proved, the law is not), so the coordinate maps give no
    /// numbers for it.
    PitchedTarget {
        /// The rejected target pitch `theta*`.
        theta: f64,
    },
    /// An output came out NaN or infinite (overflow, or `1/rho` at `rho = 0`).
    NonFiniteOutput {
        /// Name of the output (`"v"`, `"a_v"`, ...).
        output: &'static str,
    },
    /// The single-precision law ([`single::law`]) was asked for a state in D
    /// but outside its validated accuracy region [`single::REGION`], where
    /// an `f32` evaluation is not within [`single::ERROR_BOUND`] of the law.
    /// Only [`single`] returns it.
    OutsideF32Region {
        /// The quantity whose bound fails (`"zeta"`, `"rho"`, `"k1"`, ...).
        quantity: &'static str,
        /// Its value.
        value: f64,
        /// The bound it violates (`|value| <= limit`, for a gain's lower
        /// bound `value >= limit`).
        limit: f64,
    },
}

impl LawError {
    /// A stable kebab-case name of the variant, for logs and tests:
    /// `"non-finite"`, `"invalid-gain"`, `"negative-range"`,
    /// `"outside-domain"`, `"singular-axis"`, `"pitched-target"`,
    /// `"out-of-range"`, `"non-finite-output"`, `"outside-f32-region"`.
    #[must_use]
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
            LawError::OutsideF32Region { .. } => "outside-f32-region",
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
                    "gain `{name}` = {value:?} is not finite and in [{GAIN_MIN:e}, {GAIN_MAX:e}]"
                )
            }
            LawError::OutOfRange { field, value } => write!(
                f,
                "`{field}` = {value:?} exceeds {STATE_MAX:e} in magnitude, where outputs could overflow"
            ),
            LawError::NegativeRange { rho } => write!(f, "range rho = {rho:?} is negative"),
            LawError::OutsideDomain { zeta } => write!(
                f,
                "zeta = {zeta:?} is outside the domain D (need |zeta| < pi/2 and cos(zeta) > {COS_ZETA_MIN:e})"
            ),
            LawError::OnSingularAxis { horizontal_range } => write!(
                f,
                "the vehicle is on the vertical line through the target (horizontal range {horizontal_range:e}), where spherical coordinates are singular"
            ),
            LawError::PitchedTarget { theta } => write!(
                f,
                "target pitch theta* = {theta:?} is not 0: Theorem 1 is not claimed for a pitched target (finding F1: the relative pitch theta - theta* does not obey eq:spheric_3d_sys)"
            ),
            LawError::NonFiniteOutput { output } => {
                write!(f, "output `{output}` is not finite (overflow or a singular point)")
            }
            LawError::OutsideF32Region {
                quantity,
                value,
                limit,
            } => write!(
                f,
                "{quantity} = {value} is outside the accuracy region of the f32 law (limit {limit}); use the f64 law"
            ),
        }
    }
}

impl core::error::Error for LawError {}

/// The five positive gains `k1 .. k5` of Theorem 1.
///
/// The fields are public for convenience; every checked function re-checks
/// them, so a `Gains` built by hand with a non-positive gain is rejected with
/// [`LawError::InvalidGain`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// Gain `k1`.
    pub k1: f64,
    /// Gain `k2`.
    pub k2: f64,
    /// Gain `k3`.
    pub k3: f64,
    /// Gain `k4`.
    pub k4: f64,
    /// Gain `k5`.
    pub k5: f64,
}

impl Gains {
    /// The gains of the paper's simulation examples:
    /// `k1 = 0.6, k2 = 0.5, k3 = 0.25, k4 = 1.0, k5 = 0.5`.
    pub const PAPER: Gains = Gains {
        k1: 0.6,
        k2: 0.5,
        k3: 0.25,
        k4: 1.0,
        k5: 0.5,
    };

    /// Gains from five values, each of which must be finite and in
    /// `[GAIN_MIN, GAIN_MAX]` (so `> 0`).
    ///
    /// # Errors
    ///
    /// [`LawError::InvalidGain`] naming the first offending gain.
    pub fn new(k1: f64, k2: f64, k3: f64, k4: f64, k5: f64) -> Result<Gains, LawError> {
        let gains = Gains { k1, k2, k3, k4, k5 };
        gains.check()?;
        Ok(gains)
    }

    fn check(&self) -> Result<(), LawError> {
        // Fast path: one branch for five admissible gains (`&`, not `&&`:
        // no early exits; NaN fails every comparison). Otherwise the ordered
        // checks below name the first bad gain.
        let ok = |x: f64| (GAIN_MIN..=GAIN_MAX).contains(&x);
        if ok(self.k1) & ok(self.k2) & ok(self.k3) & ok(self.k4) & ok(self.k5) {
            return Ok(());
        }
        for (name, value) in [
            ("k1", self.k1),
            ("k2", self.k2),
            ("k3", self.k3),
            ("k4", self.k4),
            ("k5", self.k5),
        ] {
            if !(GAIN_MIN..=GAIN_MAX).contains(&value) {
                return Err(LawError::InvalidGain { name, value });
            }
        }
        Ok(())
    }
}

/// Spherical state of the vehicle relative to the target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spherical {
    /// Range `rho >= 0` to the target.
    pub rho: f64,
    /// Angle `delta`.
    pub delta: f64,
    /// Angle `gamma`.
    pub gamma: f64,
    /// Angle `zeta`, `|zeta| < pi/2` in the domain D.
    pub zeta: f64,
    /// Angle `theta` (pitch relative to the target's).
    pub theta: f64,
}

impl Spherical {
    /// `[rho, delta, gamma, zeta, theta]`.
    #[must_use]
    pub fn to_array(&self) -> [f64; 5] {
        [self.rho, self.delta, self.gamma, self.zeta, self.theta]
    }

    /// From `[rho, delta, gamma, zeta, theta]` (no validation).
    #[must_use]
    pub fn from_array(a: [f64; 5]) -> Self {
        let [rho, delta, gamma, zeta, theta] = a;
        Spherical {
            rho,
            delta,
            gamma,
            zeta,
            theta,
        }
    }
}

/// Cartesian pose of the vehicle: position and heading (yaw `psi`, pitch `theta`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cartesian {
    /// Position `x`.
    pub x: f64,
    /// Position `y`.
    pub y: f64,
    /// Position `z`.
    pub z: f64,
    /// Yaw `psi`.
    pub psi: f64,
    /// Pitch `theta`.
    pub theta: f64,
}

/// Target pose `x*, y*, z*, psi*, theta*`. The checked functions accept only
/// `theta* = 0` ([`LawError::PitchedTarget`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    /// Position `x*`.
    pub x: f64,
    /// Position `y*`.
    pub y: f64,
    /// Position `z*`.
    pub z: f64,
    /// Yaw `psi*`.
    pub psi: f64,
    /// Pitch `theta*`.
    pub theta: f64,
}

impl Target {
    /// The origin with zero yaw and pitch.
    pub const ORIGIN: Target = Target {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        psi: 0.0,
        theta: 0.0,
    };
}

/// Control inputs of the law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inputs {
    /// Surge velocity `v`.
    pub v: f64,
    /// Pitch rate `q`.
    pub q: f64,
    /// Virtual yaw-rate input `r_tilde`.
    pub r_tilde: f64,
    /// Actual yaw rate `r`.
    pub r: f64,
}

/// The backstepping errors `e1`, `e2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Errors {
    /// Error `e1`.
    pub e1: f64,
    /// Error `e2`.
    pub e2: f64,
}

fn finite(field: &'static str, value: f64) -> Result<f64, LawError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(LawError::NonFinite { field })
    }
}

fn output(output: &'static str, value: f64) -> Result<f64, LawError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(LawError::NonFiniteOutput { output })
    }
}

/// Below this `|zeta|` the domain check needs no cosine: for
/// `|zeta| < pi/2 - 1e-11`, `cos(zeta) = sin(pi/2 - |zeta|) > sin(1e-11)`,
/// which exceeds `COS_ZETA_MIN` by a factor of almost 10 (far more than the
/// rounding of the subtraction or of `libm::cos`). Closer to `pi/2` the
/// cosine is computed and compared as documented.
const ZETA_NO_COS_CHECK: f64 = FRAC_PI_2 - 1e-11;

fn check_zeta(zeta: f64) -> Result<(), LawError> {
    let z = libm::fabs(zeta);
    if z < ZETA_NO_COS_CHECK || (z < FRAC_PI_2 && libm::cos(zeta) > COS_ZETA_MIN) {
        Ok(())
    } else {
        Err(LawError::OutsideDomain { zeta })
    }
}

fn check_state(s: &Spherical) -> Result<(), LawError> {
    // Fast path: one branch for the common case, which every check below
    // accepts: all fields finite and within STATE_MAX, rho >= 0, and |zeta|
    // below ZETA_NO_COS_CHECK (NaN fails every comparison; `&`, not `&&`, so
    // no early exits). Otherwise the ordered checks name the first failure.
    let within = |x: f64| libm::fabs(x) <= STATE_MAX;
    if (0.0 <= s.rho)
        & (s.rho <= STATE_MAX)
        & within(s.delta)
        & within(s.gamma)
        & within(s.theta)
        & (libm::fabs(s.zeta) < ZETA_NO_COS_CHECK)
    {
        return Ok(());
    }
    finite("rho", s.rho)?;
    finite("delta", s.delta)?;
    finite("gamma", s.gamma)?;
    finite("zeta", s.zeta)?;
    finite("theta", s.theta)?;
    if s.rho < 0.0 {
        return Err(LawError::NegativeRange { rho: s.rho });
    }
    for (field, value) in [
        ("rho", s.rho),
        ("delta", s.delta),
        ("gamma", s.gamma),
        ("theta", s.theta),
    ] {
        if libm::fabs(value) > STATE_MAX {
            return Err(LawError::OutOfRange { field, value });
        }
    }
    check_zeta(s.zeta)
}

/// A finite target with zero pitch: the only targets Theorem 1 covers
/// (finding F1, see [`LawError::PitchedTarget`]).
fn check_target(t: &Target) -> Result<(), LawError> {
    finite("target.x", t.x)?;
    finite("target.y", t.y)?;
    finite("target.z", t.z)?;
    finite("target.psi", t.psi)?;
    finite("target.theta", t.theta)?;
    if t.theta != 0.0 {
        return Err(LawError::PitchedTarget { theta: t.theta });
    }
    Ok(())
}

/// A generated function of the state and the gains (the contract signature).
type StateGainsFn<T> = fn(f64, f64, f64, f64, f64, f64, f64, f64, f64, f64) -> T;

fn with_state_gains<T>(f: StateGainsFn<T>, s: &Spherical, g: &Gains) -> Result<T, LawError> {
    check_state(s)?;
    g.check()?;
    Ok(f(
        s.rho, s.delta, s.gamma, s.zeta, s.theta, g.k1, g.k2, g.k3, g.k4, g.k5,
    ))
}

/// The feedback law of Theorem 1: surge velocity, pitch rate and yaw rate.
///
/// `rho = 0` is allowed (the law is continuous there).
///
/// # Errors
///
/// [`LawError::NonFinite`], [`LawError::NegativeRange`],
/// [`LawError::OutsideDomain`], [`LawError::InvalidGain`] for bad inputs;
/// [`LawError::NonFiniteOutput`] if an output overflows.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn law(state: &Spherical, gains: &Gains) -> Result<Inputs, LawError> {
    let o = with_state_gains(raw::law, state, gains)?;
    // Fast path: one branch when all four outputs are finite; otherwise
    // `output` names the first that is not.
    if o.v.is_finite() & o.q.is_finite() & o.r_tilde.is_finite() & o.r.is_finite() {
        return Ok(Inputs {
            v: o.v,
            q: o.q,
            r_tilde: o.r_tilde,
            r: o.r,
        });
    }
    Ok(Inputs {
        v: output("v", o.v)?,
        q: output("q", o.q)?,
        r_tilde: output("r_tilde", o.r_tilde)?,
        r: output("r", o.r)?,
    })
}

/// The backstepping errors `e1`, `e2`.
///
/// # Errors
///
/// As [`law`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn errors(state: &Spherical, gains: &Gains) -> Result<Errors, LawError> {
    let o = with_state_gains(raw::errors, state, gains)?;
    Ok(Errors {
        e1: output("e1", o.e1)?,
        e2: output("e2", o.e2)?,
    })
}

/// The strict barrier control Lyapunov function `V`.
///
/// # Errors
///
/// As [`law`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn lyapunov(state: &Spherical, gains: &Gains) -> Result<f64, LawError> {
    let o = with_state_gains(raw::lyapunov, state, gains)?;
    output("V", o.v)
}

/// The gradient of `V`: `[dV/drho, dV/ddelta, dV/dgamma, dV/dzeta, dV/dtheta]`.
///
/// # Errors
///
/// As [`law`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn lyapunov_gradient(state: &Spherical, gains: &Gains) -> Result<[f64; 5], LawError> {
    let o = with_state_gains(raw::lyapunov_gradient, state, gains)?;
    Ok([
        output("dV_drho", o.dv_drho)?,
        output("dV_ddelta", o.dv_ddelta)?,
        output("dV_dgamma", o.dv_dgamma)?,
        output("dV_dzeta", o.dv_dzeta)?,
        output("dV_dtheta", o.dv_dtheta)?,
    ])
}

/// The input row `a = [a_v, a_q, a_r_tilde]` with
/// `dV/dt = a_v v + a_q q + a_r_tilde r_tilde` along the open-loop system.
///
/// `a_v` contains `1/rho`, so at `rho = 0` this returns
/// [`LawError::NonFiniteOutput`] (`"a_v"`) rather than an infinity.
///
/// # Errors
///
/// As [`law`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn input_row(state: &Spherical, gains: &Gains) -> Result<[f64; 3], LawError> {
    let o = with_state_gains(raw::input_row, state, gains)?;
    Ok([
        output("a_v", o.a_v)?,
        output("a_q", o.a_q)?,
        output("a_r_tilde", o.a_r_tilde)?,
    ])
}

/// What a CLF safety filter needs at one state: `V` and the input row `a`,
/// from one generated call ([`filter_terms`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterTerms {
    /// The strict barrier CLF `V`, bit-identical to [`lyapunov`].
    pub lyapunov: f64,
    /// The input row `[a_v, a_q, a_r_tilde]` of [`input_row`], with
    /// `dV/dt = a_v v + a_q q + a_r_tilde r_tilde`, computed through `V`'s
    /// arctangents and square root (proved equal, P8), so equal to
    /// [`input_row`]'s up to rounding.
    pub input_row: [f64; 3],
    /// `cos(theta)`, the library cosine [`input_row`] uses (the physical yaw
    /// rate is `r = r_tilde cos(theta)`, eq:omega_actual), for a filter's
    /// bound on `|r_tilde cos(theta)|`.
    pub cos_theta: f64,
}

/// The law together with [`FilterTerms`], from one generated call
/// ([`law_and_filter_terms`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawAndFilterTerms {
    /// The nominal inputs, bit-identical to [`law`].
    pub inputs: Inputs,
    /// The strict barrier CLF `V` of [`lyapunov`], computed through the law's
    /// arctangents and square root (proved equal, P8), so equal to
    /// [`lyapunov`]'s up to rounding.
    pub lyapunov: f64,
    /// The input row `[a_v, a_q, a_r_tilde]` of [`input_row`], computed the
    /// same way, equal to [`input_row`]'s up to rounding.
    pub input_row: [f64; 3],
    /// `cos(theta)`, as in [`FilterTerms::cos_theta`].
    pub cos_theta: f64,
}

/// `V` and the input row `a` in one call: the generated `raw::filter_terms`
/// evaluates the expressions of [`lyapunov`] and [`input_row`] with their
/// common subexpressions computed once (also those written in two algebraic
/// forms, each such merge proved: two arctangents instead of four), after one
/// validation of the inputs.
///
/// `a_v` contains `1/rho`, so at `rho = 0` this returns
/// [`LawError::NonFiniteOutput`] (`"a_v"`) rather than an infinity. Outputs
/// are checked in the order `V`, `a_v`, `a_q`, `a_r_tilde`; the error names
/// the first non-finite one.
///
/// # Errors
///
/// As [`law`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn filter_terms(state: &Spherical, gains: &Gains) -> Result<FilterTerms, LawError> {
    let o = with_state_gains(raw::filter_terms, state, gains)?;
    Ok(FilterTerms {
        lyapunov: output("V", o.v_lyap)?,
        input_row: [
            output("a_v", o.a_v)?,
            output("a_q", o.a_q)?,
            output("a_r_tilde", o.a_r_tilde)?,
        ],
        // Finite: theta was checked finite.
        cos_theta: o.cos_theta,
    })
}

/// The law, `V` and the input row `a` in one call: the generated
/// `raw::law_and_filter_terms` evaluates the expressions of [`law`],
/// [`lyapunov`] and [`input_row`] with their common subexpressions computed
/// once (also those written in other algebraic forms, computed with the
/// law's, each such merge proved: two arctangents instead of five), after one
/// validation of the inputs.
///
/// Unlike [`law`], this fails at `rho = 0`: `a_v` contains `1/rho`, so the
/// result there is [`LawError::NonFiniteOutput`] (`"a_v"`). Outputs are
/// checked in the order `v`, `q`, `r_tilde`, `r`, `V`, `a_v`, `a_q`,
/// `a_r_tilde`; the error names the first non-finite one.
///
/// # Errors
///
/// As [`law`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn law_and_filter_terms(
    state: &Spherical,
    gains: &Gains,
) -> Result<LawAndFilterTerms, LawError> {
    let o = with_state_gains(raw::law_and_filter_terms, state, gains)?;
    Ok(LawAndFilterTerms {
        inputs: Inputs {
            v: output("v", o.v)?,
            q: output("q", o.q)?,
            r_tilde: output("r_tilde", o.r_tilde)?,
            r: output("r", o.r)?,
        },
        lyapunov: output("V", o.v_lyap)?,
        input_row: [
            output("a_v", o.a_v)?,
            output("a_q", o.a_q)?,
            output("a_r_tilde", o.a_r_tilde)?,
        ],
        // Finite: theta was checked finite.
        cos_theta: o.cos_theta,
    })
}

/// The decay `W`, so that `dV/dt = -W` along the closed loop.
///
/// # Errors
///
/// As [`law`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn decay(state: &Spherical, gains: &Gains) -> Result<f64, LawError> {
    let o = with_state_gains(raw::decay, state, gains)?;
    output("W", o.w)
}

/// The closed-loop vector field
/// `[rho_dot, delta_dot, gamma_dot, zeta_dot, theta_dot]` under the law
/// (with `v / rho` cancelled, so it is defined at `rho = 0`).
///
/// # Errors
///
/// As [`law`].
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn closed_loop_field(state: &Spherical, gains: &Gains) -> Result<[f64; 5], LawError> {
    let o = with_state_gains(raw::closed_loop_field, state, gains)?;
    field_array([o.rho_dot, o.delta_dot, o.gamma_dot, o.zeta_dot, o.theta_dot])
}

/// The Jacobian of [`closed_loop_field`] with respect to the state,
/// row-major: `j[i][k] = d f_i / d x_k` for `x = [rho, delta, gamma, zeta,
/// theta]`, generated by differentiating the field's proved expressions
/// symbolically (`raw::closed_loop_jacobian`). The field is autonomous, so
/// `df/dt = 0`. Defined at `rho = 0`, like the field.
///
/// # Errors
///
/// As [`law`]; [`LawError::NonFiniteOutput`] names the first non-finite entry.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn closed_loop_jacobian(state: &Spherical, gains: &Gains) -> Result<[[f64; 5]; 5], LawError> {
    let o = with_state_gains(raw::closed_loop_jacobian, state, gains)?;
    Ok([
        [
            output("d_rho_dot_d_rho", o.d_rho_dot_d_rho)?,
            output("d_rho_dot_d_delta", o.d_rho_dot_d_delta)?,
            output("d_rho_dot_d_gamma", o.d_rho_dot_d_gamma)?,
            output("d_rho_dot_d_zeta", o.d_rho_dot_d_zeta)?,
            output("d_rho_dot_d_theta", o.d_rho_dot_d_theta)?,
        ],
        [
            output("d_delta_dot_d_rho", o.d_delta_dot_d_rho)?,
            output("d_delta_dot_d_delta", o.d_delta_dot_d_delta)?,
            output("d_delta_dot_d_gamma", o.d_delta_dot_d_gamma)?,
            output("d_delta_dot_d_zeta", o.d_delta_dot_d_zeta)?,
            output("d_delta_dot_d_theta", o.d_delta_dot_d_theta)?,
        ],
        [
            output("d_gamma_dot_d_rho", o.d_gamma_dot_d_rho)?,
            output("d_gamma_dot_d_delta", o.d_gamma_dot_d_delta)?,
            output("d_gamma_dot_d_gamma", o.d_gamma_dot_d_gamma)?,
            output("d_gamma_dot_d_zeta", o.d_gamma_dot_d_zeta)?,
            output("d_gamma_dot_d_theta", o.d_gamma_dot_d_theta)?,
        ],
        [
            output("d_zeta_dot_d_rho", o.d_zeta_dot_d_rho)?,
            output("d_zeta_dot_d_delta", o.d_zeta_dot_d_delta)?,
            output("d_zeta_dot_d_gamma", o.d_zeta_dot_d_gamma)?,
            output("d_zeta_dot_d_zeta", o.d_zeta_dot_d_zeta)?,
            output("d_zeta_dot_d_theta", o.d_zeta_dot_d_theta)?,
        ],
        [
            output("d_theta_dot_d_rho", o.d_theta_dot_d_rho)?,
            output("d_theta_dot_d_delta", o.d_theta_dot_d_delta)?,
            output("d_theta_dot_d_gamma", o.d_theta_dot_d_gamma)?,
            output("d_theta_dot_d_zeta", o.d_theta_dot_d_zeta)?,
            output("d_theta_dot_d_theta", o.d_theta_dot_d_theta)?,
        ],
    ])
}

/// The open-loop vector field for inputs `[v, q, r_tilde]`.
///
/// The open-loop field divides by `rho`; at `rho = 0` the result is
/// [`LawError::NonFiniteOutput`] unless the generated expression is finite there.
///
/// # Errors
///
/// As [`law`]; [`LawError::NonFinite`] (`"v"`, `"q"`, `"r_tilde"`) for a
/// non-finite input.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn open_loop_field(state: &Spherical, inputs: [f64; 3]) -> Result<[f64; 5], LawError> {
    check_state(state)?;
    let [v, q, r_tilde] = inputs;
    let v = finite("v", v)?;
    let q = finite("q", q)?;
    let r_tilde = finite("r_tilde", r_tilde)?;
    let s = state;
    let o = raw::open_loop_field(s.rho, s.delta, s.gamma, s.zeta, s.theta, v, q, r_tilde);
    field_array([o.rho_dot, o.delta_dot, o.gamma_dot, o.zeta_dot, o.theta_dot])
}

fn field_array(field: [f64; 5]) -> Result<[f64; 5], LawError> {
    let [rho_dot, delta_dot, gamma_dot, zeta_dot, theta_dot] = field;
    Ok([
        output("rho_dot", rho_dot)?,
        output("delta_dot", delta_dot)?,
        output("gamma_dot", gamma_dot)?,
        output("zeta_dot", zeta_dot)?,
        output("theta_dot", theta_dot)?,
    ])
}

/// Spherical coordinates of a Cartesian pose relative to a target.
///
/// Only level targets (`target.theta == 0`) are accepted: for `theta* != 0`
/// the spherical dynamics the law was proved for do not hold (finding F1),
/// so the result would be numbers no proof covers.
///
/// At the target itself (`x == x*`, `y == y*`, `z == z*` exactly) the angles
/// `delta` and `zeta` are undefined; by convention this returns `rho = 0`,
/// `delta = 0`, `zeta = 0`, `gamma = -(psi - psi*)`, `theta = theta - theta*`.
///
/// # Errors
///
/// [`LawError::NonFinite`] for a non-finite input;
/// [`LawError::PitchedTarget`] if `target.theta != 0`;
/// [`LawError::OnSingularAxis`] when the vehicle is on the vertical line
/// through the target (horizontal range `<= AXIS_TOL * rho`, `rho > 0`), or so
/// close to it that the result would be outside the domain D;
/// [`LawError::NonFiniteOutput`] on overflow.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn cartesian_to_spherical(c: &Cartesian, target: &Target) -> Result<Spherical, LawError> {
    finite("x", c.x)?;
    finite("y", c.y)?;
    finite("z", c.z)?;
    finite("psi", c.psi)?;
    finite("theta", c.theta)?;
    check_target(target)?;
    let dx = output("rho", c.x - target.x)?;
    let dy = output("rho", c.y - target.y)?;
    let dz = output("rho", c.z - target.z)?;
    if dx == 0.0 && dy == 0.0 && dz == 0.0 {
        return Ok(Spherical {
            rho: 0.0,
            delta: 0.0,
            gamma: output("gamma", -(c.psi - target.psi))?,
            zeta: 0.0,
            theta: output("theta_rel", c.theta - target.theta)?,
        });
    }
    let horizontal_range = libm::hypot(dx, dy);
    let rho = libm::hypot(horizontal_range, dz);
    if horizontal_range <= AXIS_TOL * rho {
        return Err(LawError::OnSingularAxis { horizontal_range });
    }
    let o = raw::cartesian_to_spherical(
        c.x,
        c.y,
        c.z,
        c.psi,
        c.theta,
        target.x,
        target.y,
        target.z,
        target.psi,
        target.theta,
    );
    let s = Spherical {
        rho: output("rho", o.rho)?,
        delta: output("delta", o.delta)?,
        gamma: output("gamma", o.gamma)?,
        zeta: output("zeta", o.zeta)?,
        theta: output("theta_rel", o.theta_rel)?,
    };
    if check_zeta(s.zeta).is_err() {
        return Err(LawError::OnSingularAxis { horizontal_range });
    }
    Ok(s)
}

/// Cartesian pose of a spherical state relative to a target (the inverse of
/// [`cartesian_to_spherical`]). Only level targets are accepted, as there.
///
/// # Errors
///
/// [`LawError::NonFinite`], [`LawError::PitchedTarget`], [`LawError::NegativeRange`],
/// [`LawError::OutsideDomain`] for a bad state or target;
/// [`LawError::NonFiniteOutput`] on overflow.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn spherical_to_cartesian(s: &Spherical, target: &Target) -> Result<Cartesian, LawError> {
    check_state(s)?;
    check_target(target)?;
    let o = raw::spherical_to_cartesian(
        s.rho,
        s.delta,
        s.gamma,
        s.zeta,
        s.theta,
        target.x,
        target.y,
        target.z,
        target.psi,
        target.theta,
    );
    Ok(Cartesian {
        x: output("x", o.x)?,
        y: output("y", o.y)?,
        z: output("z", o.z)?,
        psi: output("psi", o.psi)?,
        theta: output("theta_abs", o.theta_abs)?,
    })
}
