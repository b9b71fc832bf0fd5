//! Configuration of a certification run and the crate's error type.

use core::fmt;
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// Configuration of [`run`](crate::run).
///
/// Build it with `Config { samples: 500, ..Config::default() }`; every
/// field is re-checked by [`Config::validate`] (which `run` calls first).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Config {
    /// Number of sampled initial conditions (>= 1). Default 10 000.
    pub samples: usize,
    /// Seed of the sampler (ChaCha8, one stream per sample). Default 20240613.
    pub seed: u64,
    /// Gains `k1..k5` of every stratum except `random-gains`. Default the
    /// paper's `0.6, 0.5, 0.25, 1, 0.5`.
    pub gains: [f64; 5],
    /// Integration horizon in seconds (> 0). Default 60.
    pub t_end: f64,
    /// Relative tolerance of the Dormand–Prince integrator (>= 1e-14, < 1e-3).
    /// Default 1e-9.
    pub rtol: f64,
    /// Stop a trajectory when `V(t) <= v_stop * V(0)` (in (0, 1)). Default 1e-12.
    pub v_stop: f64,
    /// Relative slack of the exponential bound check
    /// `V(t) <= V(0) e^{-2ct} (1 + bound_tol)` (>= 0). Default 1e-6: see the
    /// crate documentation for the integration-error argument.
    pub bound_tol: f64,
    /// Output grid spacing of the checks in seconds (> 0, <= t_end). Default 0.05.
    /// The checks also run at every accepted integrator step.
    pub dt_out: f64,
    /// Level of the reported settle time: first `t` with
    /// `V(t) <= settle_ratio * V(0)` (in [v_stop, 1)). Default 1e-6.
    pub settle_ratio: f64,
    /// Multiplies the rate `c` used by the checks (> 0). Default 1 (the
    /// proved rate). Values > 1 claim a faster decay than Theorem 1 proves;
    /// they exist to show that the checker can fail (its negative test).
    pub rate_scale: f64,
    /// Integration budget: attempted steps per trajectory (>= 100). Default
    /// 100 000, about 200 times the median need. A trajectory that exhausts it
    /// is a failure (`too-many-steps`), reported, never silently dropped:
    /// near-singular starts (`tan zeta0 >= 100`) and far starts (`rho0` of
    /// hundreds of metres: the law's `rho^2` terms) drive the nominal law's
    /// closed loop at frequencies the explicit integrator must resolve, with
    /// steps down to about 1e-11 s at `tan zeta0 = 1000`.
    pub max_steps: u64,
    /// Control rate in Hz of the bounded variants (saturated, clipped):
    /// `Some(hz)` runs them as a sampled-data loop, the input computed from
    /// the sampled state every `1/hz` s and held (zero-order hold), the plant
    /// integrated between samples; `None` recomputes the input at every field
    /// evaluation (continuous time). The nominal law always runs in continuous
    /// time. Default `Some(1000.0)`: a digital controller's loop, and the only
    /// form that can be integrated from near-singular starts, where the
    /// filtered continuous-time closed loop inherits the nominal law's
    /// gains (up to ~1e8 rad/s per rad at tan zeta0 = 100) and slides on
    /// a boundary layer that no integrator resolves within 200,000 steps
    /// (crates/saturate/README.md, finding 3). In [1e-3, 1e6] when set.
    #[serde(default)]
    pub control_rate: Option<f64>,
    /// The sensing of the certified loop ([`SensingConfig`]): `Some` runs
    /// every variant (the nominal law too) as a sampled-data loop at
    /// [`SensingConfig::rate`] whose controller sees a noisy, delayed
    /// measurement; `None` (the default) is exact state feedback, the
    /// theorem's loop. Not serialised when `None`, so the summaries of
    /// exact-feedback runs keep their bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensing: Option<SensingConfig>,
}

/// The sensing of a certified loop: the configuration of
/// [`nh3d_loop::Sensing`] without its seed, which is derived per sample
/// ([`SensingConfig::for_sample`]) so that every sample has its own
/// reproducible noise stream, the same in a single run and in any shard.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensingConfig {
    /// Control (and measurement) rate in Hz, for every variant (it replaces
    /// [`Config::control_rate`] of the bounded variants). In [1e-3, 1e6].
    pub rate: f64,
    /// Standard deviation of the Gaussian noise on each of `x, y, z` (m).
    pub noise_pos: f64,
    /// Standard deviation of the Gaussian noise on each of `psi, theta` (rad).
    pub noise_ang: f64,
    /// Input delay in control periods (shorter than `t_end`).
    pub delay: usize,
}

/// Key of the noise streams, so that they are not the sampler's streams
/// (`ChaCha8Rng::seed_from_u64(seed)`, stream `index`) of the same seed.
const NOISE_KEY: u64 = 0x6e68_3364_6e6f_6973; // "nh3dnois"

impl SensingConfig {
    /// The runner's sensing of sample `index` of a run seeded `run_seed`:
    /// its noise seed is the first word of
    /// `ChaCha8Rng::seed_from_u64(run_seed ^ NOISE_KEY)` on stream `index`,
    /// a function of the run's seed and the sample alone.
    #[must_use]
    pub fn for_sample(&self, run_seed: u64, index: usize) -> nh3d_loop::Sensing {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(run_seed ^ NOISE_KEY);
        rng.set_stream(index as u64);
        nh3d_loop::Sensing {
            rate: self.rate,
            noise: nh3d_loop::Noise {
                pos: self.noise_pos,
                ang: self.noise_ang,
            },
            delay: self.delay,
            seed: rng.next_u64(),
        }
    }

    /// Whether the controller sees the true state (no noise, no delay): a
    /// plain sampled-data loop.
    #[must_use]
    pub fn is_exact(&self) -> bool {
        self.noise_pos == 0.0 && self.noise_ang == 0.0 && self.delay == 0
    }

    /// One line for reports: rate, noise, delay, and how the noise is seeded.
    #[must_use]
    pub fn describe(&self, run_seed: u64) -> String {
        let exact = nh3d_loop::Sensing {
            noise: nh3d_loop::Noise::NONE,
            ..self.for_sample(run_seed, 0)
        };
        // "R Hz, no noise, D": the runner's wording, with the noise of a
        // certification (one stream per sample) in place of one seed.
        let line = exact.describe();
        if self.noise_pos == 0.0 && self.noise_ang == 0.0 {
            return line;
        }
        line.replacen(
            "no noise",
            &format!(
                "Gaussian noise {} m (position) / {} rad (attitude), one noise stream per \
                 sample seeded from the run's seed {run_seed} and the sample index",
                self.noise_pos, self.noise_ang
            ),
            1,
        )
    }
}

/// Default [`Config::control_rate`] (Hz).
pub const DEFAULT_CONTROL_RATE: f64 = 1000.0;

impl Default for Config {
    fn default() -> Self {
        Self {
            samples: 10_000,
            seed: 20_240_613,
            gains: [0.6, 0.5, 0.25, 1.0, 0.5],
            t_end: 60.0,
            rtol: 1e-9,
            v_stop: 1e-12,
            bound_tol: 1e-6,
            dt_out: 0.05,
            settle_ratio: 1e-6,
            rate_scale: 1.0,
            max_steps: 100_000,
            control_rate: Some(DEFAULT_CONTROL_RATE),
            sensing: None,
        }
    }
}

impl Config {
    /// Checks every field.
    ///
    /// # Errors
    /// [`CertifyError::InvalidConfig`] naming the first offending field.
    pub fn validate(&self) -> Result<(), CertifyError> {
        let bad = |field: &'static str, reason: &str| {
            Err(CertifyError::InvalidConfig {
                field,
                reason: reason.to_owned(),
            })
        };
        if self.samples == 0 {
            return bad("samples", "must be at least 1");
        }
        if self.samples > 100_000_000 {
            return bad("samples", "must be at most 1e8");
        }
        const NAMES: [&str; 5] = ["gains.k1", "gains.k2", "gains.k3", "gains.k4", "gains.k5"];
        for (name, k) in NAMES.iter().zip(self.gains) {
            if !(k.is_finite() && k > 0.0) {
                return bad(name, "every gain must be finite and > 0");
            }
        }
        if !(self.t_end.is_finite() && self.t_end > 0.0) {
            return bad("t_end", "must be finite and > 0");
        }
        if !(self.rtol.is_finite() && (1e-14..1e-3).contains(&self.rtol)) {
            return bad("rtol", "must be in [1e-14, 1e-3)");
        }
        if !(self.v_stop > 0.0 && self.v_stop < 1.0) {
            return bad("v_stop", "must be in (0, 1)");
        }
        if !(self.bound_tol.is_finite() && self.bound_tol >= 0.0) {
            return bad("bound_tol", "must be finite and >= 0");
        }
        if !(self.dt_out.is_finite() && self.dt_out > 0.0 && self.dt_out <= self.t_end) {
            return bad("dt_out", "must be finite, > 0 and <= t_end");
        }
        if self.t_end / self.dt_out > 1e7 {
            return bad("dt_out", "the output grid would have more than 1e7 points");
        }
        if !(self.settle_ratio >= self.v_stop && self.settle_ratio < 1.0) {
            return bad("settle_ratio", "must be in [v_stop, 1)");
        }
        if !(self.rate_scale.is_finite() && self.rate_scale > 0.0) {
            return bad("rate_scale", "must be finite and > 0");
        }
        if self.max_steps < 100 {
            return bad("max_steps", "must be at least 100");
        }
        if let Some(hz) = self.control_rate {
            if !(hz.is_finite() && (1e-3..=1e6).contains(&hz)) {
                return bad("control_rate", "must be finite and in [1e-3, 1e6] Hz");
            }
            if hz * self.t_end < 1.0 {
                return bad("control_rate", "must give at least one period within t_end");
            }
        }
        if let Some(sensing) = &self.sensing {
            if sensing.rate.is_finite() && !(1e-3..=1e6).contains(&sensing.rate) {
                return bad("sensing.rate", "must be finite and in [1e-3, 1e6] Hz");
            }
            if sensing.rate * self.t_end < 1.0 {
                return bad("sensing.rate", "must give at least one period within t_end");
            }
            // The runner's own checks (one home for what a sensing may be).
            if let Err(e) = sensing.for_sample(self.seed, 0).validate(self.t_end) {
                let field = match e {
                    nh3d_loop::SensingError::Rate { .. } => "sensing.rate",
                    nh3d_loop::SensingError::Noise { name: "pos", .. } => "sensing.noise_pos",
                    nh3d_loop::SensingError::Noise { .. } => "sensing.noise_ang",
                    nh3d_loop::SensingError::DelayBeyondHorizon { .. } => "sensing.delay",
                };
                return bad(field, &e.to_string());
            }
        }
        Ok(())
    }
}

/// Everything that can go wrong in this crate (it never panics on bad input).
#[derive(Debug, Clone, PartialEq)]
pub enum CertifyError {
    /// A [`Config`] field violates its documented range.
    InvalidConfig {
        /// The field (`"samples"`, `"gains.k2"`, `"rtol"`, ...).
        field: &'static str,
        /// What is required.
        reason: String,
    },
    /// The sampler could not produce an initial condition in D.
    Sampling {
        /// Sample index.
        index: usize,
        /// Why.
        reason: String,
    },
    /// Reading or writing a file failed.
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The operating-system error.
        message: String,
    },
    /// Serialising the summary, the timing or a partial result failed.
    Json(String),
    /// `docs/certificate.json` could not be parsed.
    Certificate(String),
    /// Drawing a figure failed.
    Plot {
        /// Figure file name.
        figure: &'static str,
        /// The plotting backend's error.
        reason: String,
    },
}

impl CertifyError {
    /// Stable kebab-case name of the variant.
    #[must_use]
    pub fn kind(&self) -> &'static str {
        match self {
            Self::InvalidConfig { .. } => "invalid-config",
            Self::Sampling { .. } => "sampling",
            Self::Io { .. } => "io",
            Self::Json(_) => "json",
            Self::Certificate(_) => "certificate",
            Self::Plot { .. } => "plot",
        }
    }
}

impl fmt::Display for CertifyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidConfig { field, reason } => {
                write!(f, "invalid certify config: `{field}` {reason}")
            }
            Self::Sampling { index, reason } => {
                write!(f, "sampling failed for sample {index}: {reason}")
            }
            Self::Io { path, message } => write!(f, "{}: {message}", path.display()),
            Self::Json(m) => write!(f, "serialisation failed: {m}"),
            Self::Certificate(m) => write!(f, "certificate.json: {m}"),
            Self::Plot { figure, reason } => write!(f, "drawing {figure} failed: {reason}"),
        }
    }
}

impl std::error::Error for CertifyError {}
