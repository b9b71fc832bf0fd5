//! The spherical coordinate map of Table tab:spherical_coords (general
//! target, as in the table caption) and its inverse.

use crate::law::{check_finite, check_outputs, check_state};
use crate::{Cartesian, LawError, Spherical, Target, AXIS_TOL};

/// A finite target with zero pitch: the only targets Theorem 1 covers
/// (finding F1, see [`LawError::PitchedTarget`]).
fn check_target(t: &Target) -> Result<(), LawError> {
    check_finite(&[
        ("target.x", t.x),
        ("target.y", t.y),
        ("target.z", t.z),
        ("target.psi", t.psi),
        ("target.theta", t.theta),
    ])?;
    if t.theta != 0.0 {
        return Err(LawError::PitchedTarget { theta: t.theta });
    }
    Ok(())
}

fn checked_spherical(s: Spherical) -> Result<Spherical, LawError> {
    check_outputs(&[
        ("rho", s.rho),
        ("delta", s.delta),
        ("gamma", s.gamma),
        ("zeta", s.zeta),
        ("theta", s.theta),
    ])?;
    Ok(s)
}

/// Cartesian pose to spherical state relative to `target`
/// (Table tab:spherical_coords, general-target caption):
///
/// ```text
/// rho   = sqrt((x-x*)^2 + (y-y*)^2 + (z-z*)^2)
/// delta = atan2(y* - y, x* - x) - psi*
/// gamma = delta - psi + psi*
/// zeta  = asin((z - z*)/rho)        computed as atan2(z - z*, horizontal range)
/// theta = theta - theta*
/// ```
///
/// The angles are returned exactly as these formulas give them, not wrapped:
/// `delta` lies in `[-pi - psi*, pi - psi*]`, `gamma` and `theta` carry
/// whatever multiple of `2 pi` `psi` and `theta` carry. Use [`crate::Tracker`]
/// for a stream of samples (wrapping, then unwrapping).
///
/// Convention at the target itself (`rho == 0` exactly, i.e. `x == x*`,
/// `y == y*`, `z == z*`), where `delta` and `zeta` are undefined:
/// `rho = 0, delta = 0, zeta = 0, gamma = -(psi - psi*), theta = theta - theta*`
/// (so that `gamma = delta - psi + psi*` still holds and
/// [`spherical_to_cartesian`] inverts it).
///
/// `atan2(z - z*, h)` equals `asin((z - z*)/rho)` for `h > 0` and is accurate
/// near `|zeta| = pi/2`, where `asin` is ill-conditioned.
///
/// Only level targets (`theta* = 0`) are accepted: the spherical dynamics
/// eq:spheric_3d_sys contain the absolute pitch, so they hold for the relative
/// `theta - theta*` only when `theta* = 0` (finding F1 of the certificate);
/// for `theta* != 0` Theorem 1 says nothing, and this function returns
/// [`LawError::PitchedTarget`] instead of numbers no proof covers.
///
/// # Errors
/// [`LawError::NonFinite`] (`"x"`, `"y"`, `"z"`, `"psi"`, `"theta"`, then
/// `"target.x"`, ...), [`LawError::PitchedTarget`] if `target.theta != 0`
/// (also `-0.0` is accepted as zero), [`LawError::OnSingularAxis`] if the horizontal range
/// is `<= AXIS_TOL * rho` with `rho > 0`, [`LawError::NonFiniteOutput`] if a
/// difference overflows.
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn cartesian_to_spherical(c: &Cartesian, target: &Target) -> Result<Spherical, LawError> {
    check_finite(&[
        ("x", c.x),
        ("y", c.y),
        ("z", c.z),
        ("psi", c.psi),
        ("theta", c.theta),
    ])?;
    check_target(target)?;
    let dx = c.x - target.x;
    let dy = c.y - target.y;
    let dz = c.z - target.z;
    // horizontal range sqrt((x-x*)^2 + (y-y*)^2) = rho cos(zeta)
    let horizontal = dx.hypot(dy);
    // tab:spherical_coords: rho = sqrt((x-x*)^2 + (y-y*)^2 + (z-z*)^2)
    let rho = horizontal.hypot(dz);
    // tab:spherical_coords: theta - theta*
    let theta = c.theta - target.theta;
    if rho == 0.0 {
        // at the target: documented convention
        return checked_spherical(Spherical {
            rho: 0.0,
            delta: 0.0,
            gamma: -(c.psi - target.psi),
            zeta: 0.0,
            theta,
        });
    }
    if !rho.is_finite() {
        return Err(LawError::NonFiniteOutput { output: "rho" });
    }
    if horizontal <= AXIS_TOL * rho {
        return Err(LawError::OnSingularAxis {
            horizontal_range: horizontal,
        });
    }
    // tab:spherical_coords: delta = atan2(y* - y, x* - x) - psi*
    let delta = (target.y - c.y).atan2(target.x - c.x) - target.psi;
    // tab:spherical_coords: gamma = delta - psi + psi*
    let gamma = delta - c.psi + target.psi;
    // tab:spherical_coords: zeta = asin((z - z*)/rho), as atan2 (see above)
    let zeta = dz.atan2(horizontal);
    checked_spherical(Spherical {
        rho,
        delta,
        gamma,
        zeta,
        theta,
    })
}

/// Spherical state relative to `target` back to the Cartesian pose: the
/// inverse of [`cartesian_to_spherical`], derived from the table:
///
/// ```text
/// x     = x* - rho cos(zeta) cos(delta + psi*)
/// y     = y* - rho cos(zeta) sin(delta + psi*)
/// z     = z* + rho sin(zeta)
/// psi   = delta - gamma + psi*
/// theta = theta_rel + theta*
/// ```
///
/// (from `atan2(y*-y, x*-x) = delta + psi*`, horizontal range `rho cos zeta`,
/// `z - z* = rho sin zeta`, `gamma = delta - psi + psi*`). With the target at
/// the origin: `x = -rho cos(zeta) cos(delta)`, `y = -rho cos(zeta) sin(delta)`,
/// `z = rho sin(zeta)`, `psi = delta - gamma`.
///
/// As for [`cartesian_to_spherical`], only level targets are accepted.
///
/// # Errors
/// [`LawError::NonFinite`] (state, then target), [`LawError::PitchedTarget`]
/// if `target.theta != 0`, [`LawError::NegativeRange`],
/// [`LawError::OutsideDomain`], [`LawError::NonFiniteOutput`] (`"x"`, `"y"`,
/// `"z"`, `"psi"`, `"theta"`).
#[cfg_attr(feature = "no-panic", no_panic::no_panic)]
pub fn spherical_to_cartesian(s: &Spherical, target: &Target) -> Result<Cartesian, LawError> {
    check_finite(&[
        ("rho", s.rho),
        ("delta", s.delta),
        ("gamma", s.gamma),
        ("zeta", s.zeta),
        ("theta", s.theta),
    ])?;
    check_target(target)?;
    check_state(s)?;
    let (sin_zeta, cos_zeta) = s.zeta.sin_cos();
    let (sin_bearing, cos_bearing) = (s.delta + target.psi).sin_cos();
    let c = Cartesian {
        x: target.x - s.rho * cos_zeta * cos_bearing,
        y: target.y - s.rho * cos_zeta * sin_bearing,
        z: target.z + s.rho * sin_zeta,
        psi: s.delta - s.gamma + target.psi,
        theta: s.theta + target.theta,
    };
    check_outputs(&[
        ("x", c.x),
        ("y", c.y),
        ("z", c.z),
        ("psi", c.psi),
        ("theta", c.theta),
    ])?;
    Ok(c)
}
