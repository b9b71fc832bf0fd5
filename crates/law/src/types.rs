//! Plain data types: gains, states, inputs.

use nalgebra::Vector5;

use crate::LawError;

/// The five control gains `k1, ..., k5` of Theorem 1, each finite and `> 0`.
///
/// The fields are public for convenience; every function that takes gains
/// checks them again, so a hand-built invalid `Gains` is reported as
/// [`LawError::InvalidGain`], never evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// Surge gain (eq:v_ctrl); overall decay rate factor.
    pub k1: f64,
    /// Azimuth gain in the backstepping target angle (eq:e1_def, eq:N_def).
    pub k2: f64,
    /// Elevation gain in eta (eq:eta_def) and C.
    pub k3: f64,
    /// Yaw error gain (eq:yaw_ctrl).
    pub k4: f64,
    /// Pitch error gain (eq:pitch_ctrl).
    pub k5: f64,
}

impl Gains {
    /// The gains used in the paper's simulations:
    /// `(k1, k2, k3, k4, k5) = (0.6, 0.5, 0.25, 1.0, 0.5)`.
    pub const PAPER: Gains = Gains {
        k1: 0.6,
        k2: 0.5,
        k3: 0.25,
        k4: 1.0,
        k5: 0.5,
    };

    /// Checked constructor: each gain must be finite and `> 0`, else
    /// [`LawError::InvalidGain`] naming the first offending gain.
    pub fn new(k1: f64, k2: f64, k3: f64, k4: f64, k5: f64) -> Result<Gains, LawError> {
        let g = Gains { k1, k2, k3, k4, k5 };
        g.validate()?;
        Ok(g)
    }

    /// Check that every gain is finite and in `[GAIN_MIN, GAIN_MAX]` (in the
    /// order `k1..k5`).
    pub fn validate(&self) -> Result<(), LawError> {
        for (name, value) in [
            ("k1", self.k1),
            ("k2", self.k2),
            ("k3", self.k3),
            ("k4", self.k4),
            ("k5", self.k5),
        ] {
            // A NaN is in no range.
            if !(crate::error::GAIN_MIN..=crate::error::GAIN_MAX).contains(&value) {
                return Err(LawError::InvalidGain { name, value });
            }
        }
        Ok(())
    }
}

impl Default for Gains {
    /// [`Gains::PAPER`].
    fn default() -> Self {
        Gains::PAPER
    }
}

/// The spherical state `Theta = (rho, delta, gamma, zeta, theta)` of
/// eq:spheric_3d_sys (Table tab:spherical_coords), relative to the target.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Spherical {
    /// Distance to the target, `>= 0`.
    pub rho: f64,
    /// Azimuth angle (rad); not wrapped, the law is not 2 pi-periodic in it.
    pub delta: f64,
    /// Line-of-sight angle about the z-axis (rad).
    pub gamma: f64,
    /// Elevation angle (rad), domain `|zeta| < pi/2`.
    pub zeta: f64,
    /// Pitch angle relative to the target pitch (rad).
    pub theta: f64,
}

impl Spherical {
    /// `[rho, delta, gamma, zeta, theta]`.
    pub fn to_array(&self) -> [f64; 5] {
        [self.rho, self.delta, self.gamma, self.zeta, self.theta]
    }

    /// Inverse of [`Spherical::to_array`].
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

    /// The state as an nalgebra column vector `(rho, delta, gamma, zeta, theta)`.
    pub fn to_vector(&self) -> Vector5<f64> {
        Vector5::from(self.to_array())
    }

    /// Inverse of [`Spherical::to_vector`].
    pub fn from_vector(v: &Vector5<f64>) -> Self {
        Spherical::from_array([v[0], v[1], v[2], v[3], v[4]])
    }
}

/// The Cartesian pose of eq:cart_3d_sys: position, yaw `psi`, pitch `theta`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Cartesian {
    /// Position x.
    pub x: f64,
    /// Position y.
    pub y: f64,
    /// Position z (the singular axis is the vertical through the target).
    pub z: f64,
    /// Yaw (rad).
    pub psi: f64,
    /// Pitch (rad).
    pub theta: f64,
}

/// The target pose `(x*, y*, z*, psi*, theta*)` of the caption of
/// Table tab:spherical_coords.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Target {
    /// Target x*.
    pub x: f64,
    /// Target y*.
    pub y: f64,
    /// Target z*.
    pub z: f64,
    /// Target yaw psi* (rad).
    pub psi: f64,
    /// Target pitch theta* (rad). The coordinate maps accept only `0`
    /// ([`crate::LawError::PitchedTarget`], finding F1).
    pub theta: f64,
}

impl Target {
    /// The origin with zero yaw and pitch (the table itself, without the caption's offsets).
    pub const ORIGIN: Target = Target {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        psi: 0.0,
        theta: 0.0,
    };
}

/// The control inputs of Theorem 1.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Inputs {
    /// Forward surge velocity (eq:v_ctrl).
    pub v: f64,
    /// Pitch rate (eq:pitch_ctrl).
    pub q: f64,
    /// Scaled yaw rate `r~ = d psi / dt` (eq:yaw_ctrl).
    pub r_tilde: f64,
    /// The actual yaw rate input `r = r~ cos(theta)` (eq:omega_actual).
    pub r: f64,
}

/// The backstepping errors `e1` (eq:e1_def) and `e2` (eq:e2_def).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Errors {
    /// `e1 = gamma + atan(k2 delta cos zeta)`.
    pub e1: f64,
    /// `e2 = theta + atan(eta(delta, zeta))`.
    pub e2: f64,
}
