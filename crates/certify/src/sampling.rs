//! The sampling design: strata, fixed fractions, per-sample ChaCha8 streams.

use core::f64::consts::PI;

use nh3d_generated::{cartesian_to_spherical, Cartesian, Spherical, Target};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::config::{CertifyError, Config};

/// `|tan zeta_0|` of the three near-singular shells.
pub const SHELL_TANS: [f64; 3] = [10.0, 100.0, 1000.0];

/// Largest `|tan zeta_0|` of the bulk strata: the polar cap beyond it is
/// covered only by the shell at 1000.
const TAN_CAP: f64 = 1000.0;

/// A stratum of the sampling design.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Stratum {
    /// Cartesian pose: position direction uniform on the sphere, range
    /// log-uniform, heading and pitch uniform; mapped to spherical.
    Cartesian,
    /// Spherical state sampled directly (zeta uniform).
    Spherical,
    /// Spherical with `|delta|` in `[pi, 20]` (unwound azimuth).
    Unwound,
    /// Near-singular shell `|tan zeta_0| = 10`.
    Shell10,
    /// Near-singular shell `|tan zeta_0| = 100`.
    Shell100,
    /// Near-singular shell `|tan zeta_0| = 1000`.
    Shell1000,
    /// Spherical state with random gains (each paper gain times a
    /// log-uniform factor in `[10^-0.5, 10^0.5]`).
    RandomGains,
}

/// Strata and their fixed fractions of the sample budget, in index order.
pub const STRATA: [(Stratum, f64); 7] = [
    (Stratum::Cartesian, 0.35),
    (Stratum::Spherical, 0.35),
    (Stratum::Unwound, 0.10),
    (Stratum::Shell10, 0.05),
    (Stratum::Shell100, 0.05),
    (Stratum::Shell1000, 0.05),
    (Stratum::RandomGains, 0.05),
];

impl Stratum {
    /// Kebab-case name (as in the JSON summary).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Cartesian => "cartesian",
            Self::Spherical => "spherical",
            Self::Unwound => "unwound",
            Self::Shell10 => "shell-tan-10",
            Self::Shell100 => "shell-tan-100",
            Self::Shell1000 => "shell-tan-1000",
            Self::RandomGains => "random-gains",
        }
    }
}

/// The sampling design, as stated in the report and the crate docs.
pub const SAMPLING_DESIGN: &str = "\
Every sample i in 0..N has its own random stream: ChaCha8Rng::seed_from_u64(seed) with set_stream(i), \
so a sample is reproducible on its own and the result does not depend on thread scheduling. \
The budget N is split into strata with fixed fractions (largest-remainder rounding, contiguous index blocks, in this order): \
cartesian 35%, spherical 35%, unwound 10%, shell-tan-10 5%, shell-tan-100 5%, shell-tan-1000 5%, random-gains 5%. \
Range: rho0 = 10^u, u uniform in [-3, 3] (log-uniform over six decades, 1 mm to 1 km) in every stratum. \
cartesian: position direction uniform on the unit sphere (z uniform in [-1, 1], azimuth uniform), so all octants are covered; \
heading psi and pitch theta uniform in [-pi, pi]; mapped to spherical with nh3d_generated::cartesian_to_spherical (target at the origin, level); \
a draw with |tan zeta0| > 1000 (probability about 5e-7) is redrawn, so the polar cap beyond 1000 is covered only by the shell. \
spherical: delta, gamma, theta uniform in [-pi, pi], zeta uniform in [-atan(1000), atan(1000)]. \
unwound: as spherical but |delta| uniform in [pi, 20] with a random sign (delta is not wrapped by the law). \
shell-tan-T (T = 10, 100, 1000): tan zeta0 = +-T with a random sign, i.e. a start at horizontal range rho0/sqrt(1+T^2) from the vertical through the target; delta, gamma, theta uniform in [-pi, pi]. \
random-gains: as spherical, with each gain k_i = paper k_i * 10^w, w uniform in [-0.5, 0.5] independently (the checks use that sample's own c). \
All other strata use the configured gains.";

/// One sampled initial condition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// Sample index.
    pub index: usize,
    /// Its stratum.
    pub stratum: Stratum,
    /// Initial spherical state `[rho, delta, gamma, zeta, theta]`.
    pub ic: [f64; 5],
    /// Gains `k1..k5` used for this sample.
    pub gains: [f64; 5],
}

/// Number of samples of each stratum for a budget of `n` (same order as
/// [`STRATA`]): largest-remainder rounding of the fixed fractions, so the
/// counts sum to `n`.
#[must_use]
pub fn stratum_counts(n: usize) -> [usize; 7] {
    let mut counts = [0usize; 7];
    let mut rema = [0f64; 7];
    let mut total = 0;
    for (k, (_, frac)) in STRATA.iter().enumerate() {
        let exact = frac * n as f64;
        let fl = exact.floor();
        // Truncation intended: 0 <= exact <= n.
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        let c = fl as usize;
        counts[k] = c;
        rema[k] = exact - fl;
        total += c;
    }
    let mut order: Vec<usize> = (0..7).collect();
    order.sort_by(|&a, &b| rema[b].total_cmp(&rema[a]).then(a.cmp(&b)));
    for &k in order.iter().cycle().take(n.saturating_sub(total)) {
        counts[k] += 1;
    }
    counts
}

/// The stratum of sample `index` for a budget of `n` (`None` if `index >= n`).
#[must_use]
pub fn stratum_of(index: usize, n: usize) -> Option<Stratum> {
    let counts = stratum_counts(n);
    let mut start = 0;
    for (k, c) in counts.iter().enumerate() {
        if index < start + c {
            return Some(STRATA[k].0);
        }
        start += c;
    }
    None
}

fn log_uniform_rho(rng: &mut ChaCha8Rng) -> f64 {
    10f64.powf(rng.random_range(-3.0..=3.0))
}

fn angle(rng: &mut ChaCha8Rng) -> f64 {
    rng.random_range(-PI..=PI)
}

fn sign(rng: &mut ChaCha8Rng) -> f64 {
    if rng.random::<bool>() {
        1.0
    } else {
        -1.0
    }
}

fn spherical_bulk(rng: &mut ChaCha8Rng) -> [f64; 5] {
    let zmax = TAN_CAP.atan();
    let rho = log_uniform_rho(rng);
    let delta = angle(rng);
    let gamma = angle(rng);
    let zeta = rng.random_range(-zmax..=zmax);
    let theta = angle(rng);
    [rho, delta, gamma, zeta, theta]
}

/// Draws sample `index` of a run with configuration `cfg` (deterministic in
/// `(cfg.seed, cfg.samples, index, cfg.gains)`).
///
/// # Errors
/// [`CertifyError::Sampling`] if `index >= cfg.samples` or if the Cartesian
/// stratum could not produce a state in D after 1000 redraws.
pub fn draw_sample(cfg: &Config, index: usize) -> Result<Sample, CertifyError> {
    let stratum = stratum_of(index, cfg.samples).ok_or_else(|| CertifyError::Sampling {
        index,
        reason: format!("index beyond the budget of {} samples", cfg.samples),
    })?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    rng.set_stream(index as u64);
    let mut gains = cfg.gains;
    let ic = match stratum {
        Stratum::Cartesian => {
            let mut found = None;
            for _ in 0..1000 {
                let rho = log_uniform_rho(&mut rng);
                let uz: f64 = rng.random_range(-1.0..=1.0);
                let phi = angle(&mut rng);
                let h = (1.0 - uz * uz).max(0.0).sqrt();
                let c = Cartesian {
                    x: rho * h * phi.cos(),
                    y: rho * h * phi.sin(),
                    z: rho * uz,
                    psi: angle(&mut rng),
                    theta: angle(&mut rng),
                };
                if let Ok(s) = cartesian_to_spherical(&c, &Target::ORIGIN) {
                    if s.zeta.tan().abs() <= TAN_CAP && s.rho > 0.0 {
                        found = Some(s.to_array());
                        break;
                    }
                }
            }
            found.ok_or_else(|| CertifyError::Sampling {
                index,
                reason: "no Cartesian draw in D with |tan zeta| <= 1000 after 1000 tries".into(),
            })?
        }
        Stratum::Spherical => spherical_bulk(&mut rng),
        Stratum::Unwound => {
            let mut s = spherical_bulk(&mut rng);
            s[1] = sign(&mut rng) * rng.random_range(PI..=20.0);
            s
        }
        Stratum::Shell10 | Stratum::Shell100 | Stratum::Shell1000 => {
            let t = match stratum {
                Stratum::Shell10 => SHELL_TANS[0],
                Stratum::Shell100 => SHELL_TANS[1],
                _ => SHELL_TANS[2],
            };
            let rho = log_uniform_rho(&mut rng);
            let zeta = sign(&mut rng) * t.atan();
            [rho, angle(&mut rng), angle(&mut rng), zeta, angle(&mut rng)]
        }
        Stratum::RandomGains => {
            let s = spherical_bulk(&mut rng);
            for k in &mut gains {
                *k *= 10f64.powf(rng.random_range(-0.5..=0.5));
            }
            s
        }
    };
    // Every sample must be in D: rho > 0, |zeta| < pi/2.
    let s = Spherical::from_array(ic);
    if !(s.rho > 0.0 && s.zeta.abs() < core::f64::consts::FRAC_PI_2) {
        return Err(CertifyError::Sampling {
            index,
            reason: format!("sampled state {ic:?} is outside D"),
        });
    }
    Ok(Sample {
        index,
        stratum,
        ic,
        gains,
    })
}
