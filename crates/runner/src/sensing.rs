//! What the controller of a sampled-data loop sees of the plant: the
//! sampling rate, Gaussian measurement noise on the Cartesian pose, and a
//! delay between the command and the actuators.
//!
//! The measurement model is the one a vehicle's navigation filter hands a
//! controller: the pose `[x, y, z, psi, theta]` of eq. cart_3d_sys plus
//! independent zero-mean Gaussian errors, `sigma_pos` (m) on each of
//! `x, y, z` and `sigma_ang` (rad) on each of `psi, theta`, drawn afresh at
//! every control instant from a ChaCha8 stream seeded by [`Sensing::seed`]
//! (so a run is reproducible, and two variants run with the same seed see
//! the same noise). The measured pose is mapped to spherical coordinates by
//! its own [`nh3d_law::Tracker`] (angles unwrapped along the measurements),
//! the controller's command enters a first-in first-out line of
//! [`Sensing::delay`] periods, and the command leaving it is held
//! (zero-order hold) until the next instant. Until the first command
//! arrives the actuators hold zero (the vehicle at rest).
//!
//! What is checked and reported stays the *true* state: the runner's events
//! and step-end checks see the plant, not the measurement.

use core::fmt;
use std::collections::VecDeque;

use nh3d_generated::{LawError, Spherical};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Standard deviations of the measurement noise.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Noise {
    /// On each of `x, y, z` (m).
    pub pos: f64,
    /// On each of `psi, theta` (rad).
    pub ang: f64,
}

impl Noise {
    /// No noise.
    pub const NONE: Noise = Noise { pos: 0.0, ang: 0.0 };

    /// Whether any noise is drawn.
    #[must_use]
    pub fn is_none(&self) -> bool {
        self.pos == 0.0 && self.ang == 0.0
    }
}

/// The sensing of a sampled-data loop (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sensing {
    /// Control rate (Hz): the plant is measured and the input updated at
    /// `k / rate`.
    pub rate: f64,
    /// Measurement noise.
    pub noise: Noise,
    /// Input delay in control periods.
    pub delay: usize,
    /// Seed of the noise stream.
    pub seed: u64,
}

impl Sensing {
    /// Exact state feedback at `rate` Hz: no noise, no delay.
    #[must_use]
    pub fn exact(rate: f64) -> Self {
        Sensing {
            rate,
            noise: Noise::NONE,
            delay: 0,
            seed: 0,
        }
    }

    /// Whether the controller sees the true state at once (no noise, no
    /// delay): the loop is then the plain zero-order hold.
    #[must_use]
    pub fn is_exact(&self) -> bool {
        self.noise.is_none() && self.delay == 0
    }

    /// The same sensing with another seed (one stream per certified sample).
    #[must_use]
    pub fn with_seed(self, seed: u64) -> Self {
        Sensing { seed, ..self }
    }

    /// Checks the sensing for a run to `t_end`.
    ///
    /// # Errors
    /// [`SensingError`] naming the first bad value: a rate that is not
    /// finite and positive, a noise level that is negative or not finite, a
    /// delay that reaches the horizon (no command would ever act).
    pub fn validate(&self, t_end: f64) -> Result<(), SensingError> {
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(SensingError::Rate { value: self.rate });
        }
        for (name, value) in [("pos", self.noise.pos), ("ang", self.noise.ang)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SensingError::Noise { name, value });
            }
        }
        #[allow(clippy::cast_precision_loss)]
        let delay_s = self.delay as f64 / self.rate;
        if self.delay > 0 && delay_s >= t_end {
            return Err(SensingError::DelayBeyondHorizon {
                delay: self.delay,
                delay_s,
                t_end,
            });
        }
        Ok(())
    }

    /// One line for reports: `100 Hz, noise 0.01 m / 0.01 rad, delay 2
    /// periods (20 ms), seed 7`.
    #[must_use]
    pub fn describe(&self) -> String {
        let noise = if self.noise.is_none() {
            "no noise".to_string()
        } else {
            format!(
                "Gaussian noise {} m (position) / {} rad (attitude), seed {}",
                self.noise.pos, self.noise.ang, self.seed
            )
        };
        #[allow(clippy::cast_precision_loss)]
        let delay = match self.delay {
            0 => "no delay".to_string(),
            d => format!(
                "delay {d} period{} ({} ms)",
                if d == 1 { "" } else { "s" },
                1e3 * d as f64 / self.rate
            ),
        };
        format!("{} Hz, {noise}, {delay}", self.rate)
    }
}

/// A sensing configuration that cannot be run.
#[derive(Clone, Debug, PartialEq)]
pub enum SensingError {
    /// The control rate is not finite and positive.
    Rate {
        /// The value given (Hz).
        value: f64,
    },
    /// A noise level is negative or not finite.
    Noise {
        /// `pos` or `ang`.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// The delay is as long as the run or longer.
    DelayBeyondHorizon {
        /// Periods.
        delay: usize,
        /// The same in seconds.
        delay_s: f64,
        /// The horizon (s).
        t_end: f64,
    },
}

impl fmt::Display for SensingError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SensingError::Rate { value } => {
                write!(f, "the control rate must be finite and > 0 Hz, got {value}")
            }
            SensingError::Noise { name, value } => write!(
                f,
                "the noise level {name} must be finite and >= 0, got {value}"
            ),
            SensingError::DelayBeyondHorizon {
                delay,
                delay_s,
                t_end,
            } => write!(
                f,
                "a delay of {delay} periods ({delay_s} s) is not shorter than the horizon \
                 t_end = {t_end} s: no command would act"
            ),
        }
    }
}

impl std::error::Error for SensingError {}

/// The measurement and the delay line of one run (module docs).
pub(crate) struct Sensor {
    noise: Option<(Normal<f64>, Normal<f64>, ChaCha8Rng)>,
    tracker: nh3d_law::Tracker,
    line: VecDeque<[f64; 3]>,
}

impl Sensor {
    /// `sensing` must have passed [`Sensing::validate`].
    pub(crate) fn new(sensing: &Sensing, start: &Spherical) -> Self {
        let noise = if sensing.noise.is_none() {
            None
        } else {
            // Validated: both levels finite and >= 0, so `Normal::new` holds.
            Normal::new(0.0, sensing.noise.pos)
                .ok()
                .zip(Normal::new(0.0, sensing.noise.ang).ok())
                .map(|(p, a)| (p, a, ChaCha8Rng::seed_from_u64(sensing.seed)))
        };
        Sensor {
            noise,
            tracker: crate::tracker_from(start),
            line: core::iter::repeat_n([0.0; 3], sensing.delay).collect(),
        }
    }

    /// The measured spherical state of the true Cartesian pose `pose`.
    pub(crate) fn measure(&mut self, pose: &[f64; 5]) -> Result<Spherical, LawError> {
        let mut m = *pose;
        if let Some((pos, ang, rng)) = self.noise.as_mut() {
            for (k, mk) in m.iter_mut().enumerate() {
                *mk += if k < 3 {
                    pos.sample(rng)
                } else {
                    ang.sample(rng)
                };
            }
        }
        crate::track(&mut self.tracker, &m)
    }

    /// The command that reaches the actuators now, `command` entering the
    /// delay line.
    pub(crate) fn actuate(&mut self, command: [f64; 3]) -> [f64; 3] {
        self.line.push_back(command);
        self.line.pop_front().unwrap_or(command)
    }
}
