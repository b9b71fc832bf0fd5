//! Turning a stream of Cartesian samples into a continuous spherical state.

use core::f64::consts::TAU;

use crate::law::check_outputs;
use crate::{cartesian_to_spherical, Cartesian, LawError, Spherical, Target};

/// `x` moved by a multiple of `2 pi` into `[-pi, pi]` (the one copy; the
/// first sample of a [`Tracker`] and `nh3d simulate`'s Cartesian starts).
#[must_use]
pub fn wrap(x: f64) -> f64 {
    x - TAU * (x / TAU).round()
}

/// `x` moved by the multiple of `2 pi` that puts it nearest `previous` (the
/// one copy; [`Tracker`] and `nh3d simulate`'s Cartesian plant).
#[must_use]
pub fn unwrap_near(x: f64, previous: f64) -> f64 {
    x + TAU * ((previous - x) / TAU).round()
}

/// Keeps the spherical angles continuous along a stream of Cartesian samples.
///
/// The law is not `2 pi`-periodic in `delta` (`delta^2` appears in V,
/// eq:V_def, and `delta` in eq:e1_def), and `gamma`, `theta` enter through
/// `e1`, `e2`, so the angles fed to it must be continuous in time: a jump of
/// `2 pi` in `delta` is a jump in the control.
///
/// * First sample after [`Tracker::new`] or [`Tracker::reset`]: `delta`,
///   `gamma`, `theta` are wrapped to `[-pi, pi]` (the initialisation the
///   paper recommends against unwinding).
/// * Every later sample: each of `delta`, `gamma`, `theta` is shifted by the
///   multiple of `2 pi` that puts it nearest its previous value, so it may
///   grow past `pi` (e.g. a vehicle circling the target three times ends with
///   `delta` changed by about `6 pi`).
/// * At the target (`rho == 0`), where `delta` and `zeta` are undefined, the
///   previous `delta` and `zeta` are kept; `gamma = delta - psi + psi*` is
///   recomputed from the kept `delta` and the current heading, and `theta`
///   from the current pitch (both unwrapped as usual), since heading and
///   pitch are still well defined there. At a first sample `rho == 0` gives
///   the convention of [`cartesian_to_spherical`] (`delta = zeta = 0`).
///
/// Unwrapping is only right if no angle changed by more than `pi` between two
/// samples. Call [`Tracker::reset`] (or make a new tracker)
/// * when the target changes (or use [`Tracker::set_target`], which resets);
/// * after a gap in the samples longer than one sample period, in which the
///   vehicle could have turned (or moved around the target) by more than `pi`;
/// * after [`Tracker::update`] returned an error (the failed sample does not
///   change the state, but the vehicle kept moving while no valid sample
///   was available).
///
/// ```
/// use nh3d_law::{Cartesian, Target, Tracker};
/// let mut tracker = Tracker::new(Target::ORIGIN);
/// let s = tracker
///     .update(&Cartesian { x: -1.0, y: 0.0, z: 0.5, psi: 0.0, theta: 0.0 })
///     .unwrap();
/// assert_eq!(s.delta, 0.0);
/// ```
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracker {
    target: Target,
    last: Option<Spherical>,
}

impl Tracker {
    /// A tracker for `target`, with no previous sample.
    pub fn new(target: Target) -> Self {
        Tracker { target, last: None }
    }

    /// A tracker for `target` that continues from `state` as its previous
    /// sample (no wrapping of the first update): a closed loop started at
    /// an unwound spherical state (`|delta| > pi`) keeps its angles.
    pub fn continuing_from(target: Target, state: Spherical) -> Self {
        Tracker {
            target,
            last: Some(state),
        }
    }

    /// The target the samples are converted relative to.
    pub fn target(&self) -> &Target {
        &self.target
    }

    /// The last state returned by [`Tracker::update`] since the last reset.
    pub fn last(&self) -> Option<&Spherical> {
        self.last.as_ref()
    }

    /// Forget the previous sample: the next one is wrapped to `[-pi, pi]`.
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// Change the target and reset.
    pub fn set_target(&mut self, target: Target) {
        self.target = target;
        self.reset();
    }

    /// Convert one Cartesian sample (see the type docs for the unwrapping).
    ///
    /// # Errors
    /// Those of [`cartesian_to_spherical`]; on error the tracker's state is
    /// unchanged.
    pub fn update(&mut self, c: &Cartesian) -> Result<Spherical, LawError> {
        let raw = cartesian_to_spherical(c, &self.target)?;
        let s = match self.last {
            None => Spherical {
                delta: wrap(raw.delta),
                gamma: wrap(raw.gamma),
                theta: wrap(raw.theta),
                ..raw
            },
            Some(prev) if raw.rho == 0.0 => Spherical {
                rho: 0.0,
                delta: prev.delta,
                // gamma = delta - psi + psi* with the kept delta
                gamma: unwrap_near(prev.delta - c.psi + self.target.psi, prev.gamma),
                zeta: prev.zeta,
                theta: unwrap_near(raw.theta, prev.theta),
            },
            Some(prev) => Spherical {
                delta: unwrap_near(raw.delta, prev.delta),
                gamma: unwrap_near(raw.gamma, prev.gamma),
                theta: unwrap_near(raw.theta, prev.theta),
                ..raw
            },
        };
        check_outputs(&[("delta", s.delta), ("gamma", s.gamma), ("theta", s.theta)])?;
        self.last = Some(s);
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn wrap_and_unwrap() {
        assert_eq!(wrap(0.5), 0.5);
        approx::assert_abs_diff_eq!(wrap(3.0 * PI + 0.25), -PI + 0.25, epsilon = 1e-12);
        assert!(wrap(PI).abs() <= PI);
        assert!((unwrap_near(-PI + 0.1, PI - 0.1) - (PI + 0.1)).abs() < 1e-12);
        approx::assert_abs_diff_eq!(
            unwrap_near(0.2, 20.0 * PI),
            20.0 * PI + 0.2,
            epsilon = 1e-12
        );
    }
}
