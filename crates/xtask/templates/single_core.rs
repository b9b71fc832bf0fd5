//! Single precision: the law of Theorem 1 in `f32`, for flight computers
//! whose FPU is single precision only (Cortex-M4F/M7 class), where `f64` is
//! emulated in software.
//!
//! The same names and the same typed errors as the crate root ([`law`],
//! [`Gains`], [`Spherical`], [`Inputs`], [`LawError`]), computed by
//! [`raw::law`]: the same IR printed in `f32` with libm's `f32` functions.
//!
//! Near the singular set the law sums terms of order `tan^4(zeta)` that
//! cancel, so `f32` is accurate in most of the domain D and meaningless near
//! its barrier. [`law`] therefore answers only inside [`REGION`], where the
//! normwise relative error of `(v, q, r_tilde)` against the exact law at the
//! same `f32` inputs was measured to stay within [`ERROR_BOUND`]
//! (docs/f32.md, the conformance test `tests/tests/single.rs`); outside it
//! the answer is [`LawError::OutsideF32Region`], never a number.

pub mod primitives;
pub mod raw;

use crate::LawError;

/// The error of `(v, q, r_tilde)` that [`law`] stays within inside
/// [`REGION`]: `max |u32 - u| / max(max |u|, ERROR_FLOOR * accuracy_scale)`
/// over the three components, `u` the exact law at the same (`f32`)
/// inputs. That is a normwise relative error wherever the inputs are not
/// tiny compared with [`accuracy_scale`], and an absolute error of at most
/// `ERROR_BOUND * ERROR_FLOOR * accuracy_scale` close to the equilibrium,
/// where every input tends to zero and no relative bound can hold (`e1`,
/// `e2` are differences of angles stored with an absolute precision of
/// `f32::EPSILON` times their size).
pub const ERROR_BOUND: f64 = 1e-3;

/// The fraction of [`accuracy_scale`] below which [`ERROR_BOUND`] bounds
/// the absolute rather than the relative error.
pub const ERROR_FLOOR: f64 = 1e-3;

/// The size against which the error near the equilibrium is measured:
/// `k_max * (1 + |delta| + |gamma| + |theta|)`, the largest gain times the
/// size of the angles (in rad/s, like `q` and `r_tilde`; the absolute error
/// of the angle differences `e1`, `e2` in `f32` grows with the angles).
#[must_use]
pub fn accuracy_scale(state: &Spherical, gains: &Gains) -> f64 {
    let k_max = gains
        .k1
        .max(gains.k2)
        .max(gains.k3)
        .max(gains.k4)
        .max(gains.k5);
    let angles = libm::fabsf(state.delta) + libm::fabsf(state.gamma) + libm::fabsf(state.theta);
    f64::from(k_max) * (1.0 + f64::from(angles))
}

/// The accuracy region of the `f32` law: simple inequalities on the state
/// and gains, each one comparison, checked by [`law`] before it computes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct F32Region {
    /// Largest admissible `|zeta|` (that is, `|tan zeta| <= tan(zeta_max)`).
    pub zeta_max: f32,
    /// Largest admissible range `rho`.
    pub rho_max: f32,
    /// Largest admissible `|delta|`.
    pub delta_max: f32,
    /// Largest admissible `|gamma|` and `|theta|` (the unwound angles).
    pub angle_max: f32,
    /// Every gain must lie in `[gain_min, gain_max]`.
    pub gain_min: f32,
    /// See `gain_min`.
    pub gain_max: f32,
}

/// The validated region: `|tan zeta| <= 150` (as `|zeta| <= 1.5641297`,
/// `atan(150)` rounded down to `f32`), `rho <= 1e4`, `|delta| <= 100`,
/// `|gamma|`, `|theta| <= 50`, every gain in `[1e-3, 1e3]`. Measured over
/// the golden vectors, the conformance sample and a dense sweep toward the
/// barrier (docs/f32.md; `cargo run --release -p nh3d-bench --bin f32_map`
/// prints the numbers): the worst error inside stays below [`ERROR_BOUND`],
/// and beyond `|tan zeta| = 1000` it exceeds it.
pub const REGION: F32Region = F32Region {
    zeta_max: 1.564_129_7,
    rho_max: 1.0e4,
    delta_max: 100.0,
    angle_max: 50.0,
    gain_min: 1.0e-3,
    gain_max: 1.0e3,
};

impl F32Region {
    /// `Ok` when `state` and `gains` lie inside the region; otherwise
    /// [`LawError::OutsideF32Region`] naming the first inequality that fails.
    /// The state and gains must already be finite (as [`law`] checks first).
    ///
    /// # Errors
    ///
    /// [`LawError::OutsideF32Region`].
    pub fn check(&self, state: &Spherical, gains: &Gains) -> Result<(), LawError> {
        let within = |quantity: &'static str, value: f32, limit: f32| {
            if libm::fabsf(value) <= limit {
                Ok(())
            } else {
                Err(LawError::OutsideF32Region {
                    quantity,
                    value: f64::from(value),
                    limit: f64::from(limit),
                })
            }
        };
        within("zeta", state.zeta, self.zeta_max)?;
        within("rho", state.rho, self.rho_max)?;
        within("delta", state.delta, self.delta_max)?;
        within("gamma", state.gamma, self.angle_max)?;
        within("theta", state.theta, self.angle_max)?;
        for (quantity, value) in [
            ("k1", gains.k1),
            ("k2", gains.k2),
            ("k3", gains.k3),
            ("k4", gains.k4),
            ("k5", gains.k5),
        ] {
            within(quantity, value, self.gain_max)?;
            if value < self.gain_min {
                return Err(LawError::OutsideF32Region {
                    quantity,
                    value: f64::from(value),
                    limit: f64::from(self.gain_min),
                });
            }
        }
        Ok(())
    }
}

/// The five positive gains `k1 .. k5` of Theorem 1, in `f32`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// Gain `k1`.
    pub k1: f32,
    /// Gain `k2`.
    pub k2: f32,
    /// Gain `k3`.
    pub k3: f32,
    /// Gain `k4`.
    pub k4: f32,
    /// Gain `k5`.
    pub k5: f32,
}

impl Gains {
    /// The gains of the paper's simulation examples, as [`crate::Gains::PAPER`].
    pub const PAPER: Gains = Gains {
        k1: 0.6,
        k2: 0.5,
        k3: 0.25,
        k4: 1.0,
        k5: 0.5,
    };

    /// Gains from five values, each of which must be finite and `> 0`.
    ///
    /// # Errors
    ///
    /// [`LawError::InvalidGain`] naming the first offending gain.
    pub fn new(k1: f32, k2: f32, k3: f32, k4: f32, k5: f32) -> Result<Gains, LawError> {
        let gains = Gains { k1, k2, k3, k4, k5 };
        gains.check()?;
        Ok(gains)
    }

    fn check(&self) -> Result<(), LawError> {
        for (name, value) in [
            ("k1", self.k1),
            ("k2", self.k2),
            ("k3", self.k3),
            ("k4", self.k4),
            ("k5", self.k5),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(LawError::InvalidGain {
                    name,
                    value: f64::from(value),
                });
            }
        }
        Ok(())
    }
}

/// Spherical state of the vehicle relative to the target, in `f32`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spherical {
    /// Range `rho >= 0` to the target.
    pub rho: f32,
    /// Angle `delta`.
    pub delta: f32,
    /// Angle `gamma`.
    pub gamma: f32,
    /// Angle `zeta`.
    pub zeta: f32,
    /// Angle `theta` (pitch relative to the target's).
    pub theta: f32,
}

impl Spherical {
    /// `[rho, delta, gamma, zeta, theta]`.
    #[must_use]
    pub fn to_array(&self) -> [f32; 5] {
        [self.rho, self.delta, self.gamma, self.zeta, self.theta]
    }

    /// From `[rho, delta, gamma, zeta, theta]` (no validation).
    #[must_use]
    pub fn from_array(a: [f32; 5]) -> Self {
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

/// Control inputs of the law, in `f32`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inputs {
    /// Surge velocity `v`.
    pub v: f32,
    /// Pitch rate `q`.
    pub q: f32,
    /// Virtual yaw-rate input `r_tilde`.
    pub r_tilde: f32,
    /// Actual yaw rate `r`.
    pub r: f32,
}

fn finite(field: &'static str, value: f32) -> Result<f32, LawError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(LawError::NonFinite { field })
    }
}

fn output(output: &'static str, value: f32) -> Result<f32, LawError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(LawError::NonFiniteOutput { output })
    }
}

/// The feedback law of Theorem 1 in `f32`: surge velocity, pitch rate and yaw
/// rate, within [`ERROR_BOUND`] of the exact law inside [`REGION`].
///
/// # Errors
///
/// [`LawError::NonFinite`], [`LawError::NegativeRange`],
/// [`LawError::OutsideDomain`] (`|zeta| >= pi/2`), [`LawError::InvalidGain`]
/// for bad inputs, as [`crate::law`]; [`LawError::OutsideF32Region`] for an
/// input in D but outside [`REGION`]; [`LawError::NonFiniteOutput`] if an
/// output overflows.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn law(state: &Spherical, gains: &Gains) -> Result<Inputs, LawError> {
    let s = state;
    finite("rho", s.rho)?;
    finite("delta", s.delta)?;
    finite("gamma", s.gamma)?;
    finite("zeta", s.zeta)?;
    finite("theta", s.theta)?;
    if s.rho < 0.0 {
        return Err(LawError::NegativeRange {
            rho: f64::from(s.rho),
        });
    }
    // `FRAC_PI_2` in f32 is the smallest f32 above pi/2, so this rejects
    // exactly the f32 values outside D.
    if libm::fabsf(s.zeta) >= core::f32::consts::FRAC_PI_2 {
        return Err(LawError::OutsideDomain {
            zeta: f64::from(s.zeta),
        });
    }
    gains.check()?;
    REGION.check(s, gains)?;
    let g = gains;
    let o = raw::law(
        s.rho, s.delta, s.gamma, s.zeta, s.theta, g.k1, g.k2, g.k3, g.k4, g.k5,
    );
    Ok(Inputs {
        v: output("v", o.v)?,
        q: output("q", o.q)?,
        r_tilde: output("r_tilde", o.r_tilde)?,
        r: output("r", o.r)?,
    })
}
