//! An opt-in terminal region for a controller flown on a noisy sensor: inside
//! a ball around the target the vehicle holds still and the target is
//! declared reached.
//!
//! Why: near the target the spherical angles are ill-conditioned (a
//! millimetre of position noise turns the bearings by large angles when
//! `rho` is millimetres), so a law fed noisy measurements there commands
//! rates that follow the noise; a bounded variant then rides the corners of
//! its box, flipping sign from sample to sample (measured in the robustness
//! study, `cargo run --release -p nh3d-robustness`).
//!
//! The rule ([`TerminalRegion`]), evaluated once per control instant on the
//! *measured* range `rho`:
//! - **declare** the target reached after `confirm` consecutive samples with
//!   `rho < enter`; from then on the command is `u = 0` (hold still);
//! - **release** (resume the wrapped controller) after `confirm` consecutive
//!   samples with `rho > leave`, `leave > enter` (hysteresis: a single noisy
//!   sample neither declares nor releases).
//!
//! What it keeps and what it gives up:
//! - the input box holds trivially while held (`u = 0`; every `Bounds` has
//!   `v_min <= 0 < v_max`), and the wrapped controller's box otherwise;
//! - the kinematics eq:cart_3d_sys are driftless, so while held the true pose
//!   is frozen: the final position error is the true error at the
//!   declaration, below `enter` plus the measurement error of those samples
//!   (with an input delay of `d` periods the vehicle moves `d` periods more).
//!   The loop is *ultimately bounded* to about the entry ball;
//! - it gives up Theorem 1's asymptotic (exponential) convergence to the
//!   exact target pose: inside the ball neither the position nor the
//!   attitude converges further, and `V` of the true state stays at its
//!   value at the declaration.
//!
//! [`Terminal`] is for a sampled-data loop (`nh3d_loop::Timing::Sampled`):
//! its rule advances at every [`Control::input`] call, one per control
//! instant. In continuous time ([`Control::field`]) it does not advance.
//! Never on by default: a caller wraps a controller in it explicitly.

use core::fmt;

use nh3d_generated::{Gains, Spherical};
use nh3d_loop::Control;

/// A terminal region's parameters (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TerminalRegion {
    enter: f64,
    leave: f64,
    confirm: u32,
}

/// Why [`TerminalRegion::new`] refused its arguments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TerminalError {
    /// `enter` is not finite and positive.
    Enter {
        /// The value given (m).
        value: f64,
    },
    /// `leave` is not finite or not larger than `enter` (no hysteresis).
    Leave {
        /// The value given (m).
        value: f64,
        /// `enter` (m).
        enter: f64,
    },
    /// `confirm` is zero.
    Confirm,
}

impl fmt::Display for TerminalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TerminalError::Enter { value } => write!(
                f,
                "the terminal region's entry radius must be finite and > 0 m, got {value}"
            ),
            TerminalError::Leave { value, enter } => write!(
                f,
                "the terminal region's release radius must be finite and larger than the \
                 entry radius {enter} m (hysteresis), got {value}"
            ),
            TerminalError::Confirm => write!(
                f,
                "the terminal region needs at least one confirming sample, got 0"
            ),
        }
    }
}

impl std::error::Error for TerminalError {}

impl TerminalRegion {
    /// Declare after `confirm` consecutive measured ranges below `enter`
    /// (m); release after `confirm` consecutive ones above `leave` (m).
    ///
    /// # Errors
    /// [`TerminalError`] naming the bad value.
    pub fn new(enter: f64, leave: f64, confirm: u32) -> Result<Self, TerminalError> {
        if !(enter.is_finite() && enter > 0.0) {
            return Err(TerminalError::Enter { value: enter });
        }
        if !(leave.is_finite() && leave > enter) {
            return Err(TerminalError::Leave {
                value: leave,
                enter,
            });
        }
        if confirm == 0 {
            return Err(TerminalError::Confirm);
        }
        Ok(TerminalRegion {
            enter,
            leave,
            confirm,
        })
    }

    /// The region sized for Gaussian position noise of `sigma_pos` (m) per
    /// axis: `enter = 3 sigma_pos`, `leave = 6 sigma_pos`, 10 confirming
    /// samples. At the target the measured range is `sigma_pos` times a
    /// chi variable with 3 degrees of freedom: below `3 sigma_pos` with
    /// probability 0.97 per sample, so 10 in a row happen within a few
    /// tenths of a second at 100 Hz; a spurious release needs 10 samples in
    /// a row more than `3 sigma_pos` beyond the held position.
    ///
    /// # Errors
    /// [`TerminalError::Enter`] for `sigma_pos` not finite and positive.
    pub fn for_noise(sigma_pos: f64) -> Result<Self, TerminalError> {
        Self::new(3.0 * sigma_pos, 6.0 * sigma_pos, 10)
    }

    /// Entry radius (m).
    #[must_use]
    pub fn enter(&self) -> f64 {
        self.enter
    }

    /// Release radius (m).
    #[must_use]
    pub fn leave(&self) -> f64 {
        self.leave
    }

    /// Consecutive samples that confirm a declaration or a release.
    #[must_use]
    pub fn confirm(&self) -> u32 {
        self.confirm
    }

    /// `enter 0.03 m, leave 0.06 m, 10 samples`.
    #[must_use]
    pub fn describe(&self) -> String {
        format!(
            "declare after {} samples with measured range < {} m, release after {} samples > {} m",
            self.confirm, self.enter, self.confirm, self.leave
        )
    }
}

/// What a [`Terminal`] has done so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TerminalStatus {
    /// Holding still now (the target declared reached).
    pub held: bool,
    /// Declarations so far.
    pub declarations: u32,
    /// Releases so far.
    pub releases: u32,
    /// Control instants (input calls, 0-based) of the first declaration.
    pub first_declared: Option<u64>,
    /// Input calls answered with the hold (`u = 0`).
    pub held_calls: u64,
    /// Input calls so far.
    pub calls: u64,
}

/// A controller wrapped in a [`TerminalRegion`] (module docs).
#[derive(Debug)]
pub struct Terminal<C> {
    inner: C,
    region: TerminalRegion,
    streak: u32,
    status: TerminalStatus,
}

impl<C> Terminal<C> {
    /// `inner` with the terminal `region`.
    pub fn new(inner: C, region: TerminalRegion) -> Self {
        Terminal {
            inner,
            region,
            streak: 0,
            status: TerminalStatus::default(),
        }
    }

    /// The wrapped controller.
    pub fn inner(&self) -> &C {
        &self.inner
    }

    /// The region.
    pub fn region(&self) -> &TerminalRegion {
        &self.region
    }

    /// What the rule has done so far.
    pub fn status(&self) -> TerminalStatus {
        self.status
    }

    /// Advances the rule with the measured range `rho`; whether to hold.
    fn advance(&mut self, rho: f64) -> bool {
        let s = &mut self.status;
        let r = &self.region;
        // A NaN range counts as outside: it never declares arrival.
        let towards_switch = if s.held {
            rho > r.leave || rho.is_nan()
        } else {
            rho < r.enter
        };
        self.streak = if towards_switch { self.streak + 1 } else { 0 };
        if self.streak >= r.confirm {
            self.streak = 0;
            if s.held {
                s.held = false;
                s.releases += 1;
            } else {
                s.held = true;
                s.declarations += 1;
                s.first_declared.get_or_insert(s.calls);
            }
        }
        s.calls += 1;
        if s.held {
            s.held_calls += 1;
        }
        s.held
    }
}

impl<C: Control> Control for Terminal<C> {
    type Error = C::Error;

    fn input(&mut self, state: &Spherical, gains: &Gains) -> Result<[f64; 3], C::Error> {
        if self.advance(state.rho) {
            Ok([0.0; 3])
        } else {
            self.inner.input(state, gains)
        }
    }

    /// Continuous time does not advance the rule: the held field (zero, the
    /// kinematics being driftless at `u = 0`) or the wrapped one.
    fn field(&mut self, state: &Spherical, gains: &Gains) -> Result<[f64; 5], C::Error> {
        if self.status.held {
            Ok([0.0; 5])
        } else {
            self.inner.field(state, gains)
        }
    }

    fn is_smooth(&self) -> bool {
        false
    }

    fn rejects_stage(error: &C::Error) -> bool {
        C::rejects_stage(error)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nh3d_loop::NominalLaw;

    fn at(rho: f64) -> Spherical {
        Spherical::from_array([rho, 0.3, -0.2, 0.1, 0.05])
    }

    /// The commands for the measured ranges `rhos`.
    fn commands(t: &mut Terminal<NominalLaw>, rhos: &[f64]) -> Vec<[f64; 3]> {
        rhos.iter()
            .map(|&r| t.input(&at(r), &Gains::PAPER).unwrap())
            .collect()
    }

    #[test]
    fn declares_after_confirming_samples_and_releases_with_hysteresis() {
        let region = TerminalRegion::new(0.03, 0.06, 3).unwrap();
        let mut t = Terminal::new(NominalLaw, region);
        // Two inside, one outside: the streak restarts, nothing declared.
        let u = commands(&mut t, &[0.02, 0.02, 0.04, 0.02, 0.02]);
        assert!(u.iter().all(|u| *u != [0.0; 3]), "{u:?}");
        assert_eq!(t.status().declarations, 0);
        // The third in a row declares: that command is already the hold.
        let u = commands(&mut t, &[0.02]);
        assert_eq!(u[0], [0.0; 3]);
        let s = t.status();
        assert!(s.held);
        assert_eq!((s.declarations, s.first_declared), (1, Some(5)));
        // Between enter and leave, or a short excursion beyond leave: held.
        let u = commands(&mut t, &[0.05, 0.05, 0.07, 0.07, 0.05]);
        assert!(u.iter().all(|u| *u == [0.0; 3]), "{u:?}");
        // Three in a row beyond leave release it: the wrapped law answers.
        let u = commands(&mut t, &[0.07, 0.07, 0.07]);
        assert_eq!(u[..2], [[0.0; 3]; 2]);
        assert_eq!(
            u[2],
            NominalLaw.input(&at(0.07), &Gains::PAPER).unwrap(),
            "released"
        );
        let s = t.status();
        assert!(!s.held);
        assert_eq!((s.releases, s.held_calls, s.calls), (1, 8, 14));
        // A NaN range never declares.
        let mut t = Terminal::new(NominalLaw, region);
        let _ = t.input(&at(f64::NAN), &Gains::PAPER);
        assert_eq!(t.status().declarations, 0);
    }

    #[test]
    fn without_the_confirming_streak_nothing_is_declared() {
        // Companion: the same ranges alternating across `enter` never hold.
        let region = TerminalRegion::new(0.03, 0.06, 2).unwrap();
        let mut t = Terminal::new(NominalLaw, region);
        let u = commands(&mut t, &[0.02, 0.04, 0.02, 0.04, 0.02, 0.04]);
        assert!(u.iter().all(|u| *u != [0.0; 3]));
        assert_eq!(
            t.status(),
            TerminalStatus {
                calls: 6,
                ..TerminalStatus::default()
            }
        );
    }

    #[test]
    fn bad_regions_are_typed_errors() {
        assert_eq!(
            TerminalRegion::new(0.0, 1.0, 1),
            Err(TerminalError::Enter { value: 0.0 })
        );
        assert!(matches!(
            TerminalRegion::new(f64::NAN, 1.0, 1),
            Err(TerminalError::Enter { .. })
        ));
        assert_eq!(
            TerminalRegion::new(0.1, 0.1, 1),
            Err(TerminalError::Leave {
                value: 0.1,
                enter: 0.1
            })
        );
        assert_eq!(
            TerminalRegion::new(0.1, 0.2, 0),
            Err(TerminalError::Confirm)
        );
        assert!(TerminalRegion::for_noise(-1e-3).is_err());
        let r = TerminalRegion::for_noise(1e-2).unwrap();
        assert!((r.enter() - 0.03).abs() < 1e-15 && (r.leave() - 0.06).abs() < 1e-15);
        assert_eq!(r.confirm(), 10);
        assert!(TerminalError::Confirm.to_string().contains("at least one"));
    }
}
