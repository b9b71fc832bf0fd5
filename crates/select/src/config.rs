//! The configuration file (TOML): schema, parsing and validation.
//!
//! Every table uses `deny_unknown_fields`: a misspelt key is an error that
//! names the key and its line.

use core::f64::consts::PI;
use core::fmt;

use nh3d_certify::{
    Bounds, FilterConfig, TerminalRegion, Variant, DEFAULT_CONTROL_RATE, DEFAULT_HARD_BETA,
    DEFAULT_RANGE_RATE,
};
use nh3d_generated::Gains;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::SelectError;

/// The whole configuration file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SelectConfig {
    /// Actuator limits.
    pub limits: Limits,
    /// Region of initial conditions.
    pub region: Region,
    /// Requirements every start must meet.
    pub requirements: Requirements,
    /// Integrator settings (optional table).
    #[serde(default)]
    pub sim: SimSettings,
    /// Gain search settings (optional table; used by `--search-gains`).
    #[serde(default)]
    pub search: SearchSettings,
    /// What the controllers see of the plant (optional table): when set,
    /// every candidate (the nominal law too) runs as a sampled-data loop
    /// with this rate, measurement noise and input delay.
    #[serde(default)]
    pub sensing: Option<SensingSpec>,
    /// The candidates (`[[candidate]]`, at least one).
    pub candidate: Vec<CandidateSpec>,
}

/// `[sensing]`: the sensor and the actuator delay the candidates are
/// evaluated with (`nh3d_loop::Sensing`: Gaussian noise on the Cartesian
/// pose, drawn afresh at every control instant; the command delayed by
/// whole periods).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensingSpec {
    /// Control (and measurement) rate, Hz, in [1e-3, 1e6].
    pub rate: f64,
    /// Standard deviations of the measurement noise (default none).
    #[serde(default)]
    pub noise: NoiseSpec,
    /// Input delay in control periods (default 0), shorter than the horizon.
    #[serde(default)]
    pub delay: usize,
    /// Seed of the noise; start `i` gets its own stream derived from it and
    /// `i` ([`SensingSpec::for_start`]), the same for every candidate.
    /// Default 0.
    #[serde(default)]
    pub seed: u64,
}

/// `[sensing] noise = { pos = .., ang = .. }`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseSpec {
    /// On each of `x, y, z` (m, >= 0). Default 0.
    #[serde(default)]
    pub pos: f64,
    /// On each of `psi, theta` (rad, >= 0). Default 0.
    #[serde(default)]
    pub ang: f64,
}

/// Mixed into the sensing seed so that the noise streams are never the
/// scenario sampler's (`ChaCha8Rng::seed_from_u64(region.seed)`, stream
/// `i`), even when `[sensing] seed` equals `[region] seed`.
const NOISE_KEY: u64 = 0x6e68_3364_6e6f_6973; // "nh3dnois"

impl SensingSpec {
    /// The runner's sensing with the seed given in the file.
    #[must_use]
    pub fn sensing(&self) -> nh3d_loop::Sensing {
        nh3d_loop::Sensing {
            rate: self.rate,
            noise: nh3d_loop::Noise {
                pos: self.noise.pos,
                ang: self.noise.ang,
            },
            delay: self.delay,
            seed: self.seed,
        }
    }

    /// One line for reports: the runner's description
    /// (`nh3d_loop::Sensing::describe`) and how the seed is used.
    #[must_use]
    pub fn describe(&self) -> String {
        let base = self.sensing().describe();
        if self.noise.pos == 0.0 && self.noise.ang == 0.0 {
            base
        } else {
            format!("{base} (one noise stream per start, derived from the seed and the start index; the same for every candidate)")
        }
    }

    /// The sensing of start `index`: its noise seed is the first word of
    /// `ChaCha8Rng::seed_from_u64(seed ^ NOISE_KEY)` on stream `index`, a
    /// function of the seed and the start alone (so every candidate sees
    /// the same noise from the same start, and a run is reproducible).
    #[must_use]
    pub fn for_start(&self, index: usize) -> nh3d_loop::Sensing {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed ^ NOISE_KEY);
        rng.set_stream(index as u64);
        self.sensing().with_seed(rng.next_u64())
    }
}

/// `[limits]`: the actuator box.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    /// Minimum surge speed (m/s, `<= 0`).
    pub v_min: f64,
    /// Maximum surge speed (m/s, `> 0`).
    pub v_max: f64,
    /// Pitch-rate limit `|q|` (rad/s).
    pub q_max: f64,
    /// Physical yaw-rate limit `|r~ cos theta|` (rad/s).
    pub r_max: f64,
    /// Optional limit on the virtual yaw input `|r~|`.
    #[serde(default)]
    pub r_tilde_max: Option<f64>,
}

/// A closed interval `[lo, hi]`.
pub type Range = [f64; 2];

const FULL: Range = [-PI, PI];

fn full() -> Range {
    FULL
}

/// Deserializes `[f64; N]` from an array of exactly `N` numbers. serde's own
/// array impl stops reading after `N` elements, so `[1, 2, 3]` for a range
/// would be silently truncated (and a trailing `"x"` never type-checked).
fn exact_array<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    let n = v.len();
    v.try_into().map_err(|_| {
        serde::de::Error::invalid_length(n, &format!("an array of exactly {N} numbers").as_str())
    })
}

/// [`exact_array`] for an optional key (absent: `None`, via `#[serde(default)]`).
fn exact_array_opt<'de, D: Deserializer<'de>, const N: usize>(
    d: D,
) -> Result<Option<[f64; N]>, D::Error> {
    exact_array(d).map(Some)
}

/// `[region]`: where the starts are drawn.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    /// Number of starts (1 ..= 100 000).
    pub samples: usize,
    /// Seed (ChaCha8, one stream per start).
    pub seed: u64,
    /// Boxes in spherical coordinates (`[[region.spherical]]`).
    #[serde(default)]
    pub spherical: Vec<SphericalBox>,
    /// Boxes in Cartesian coordinates (`[[region.cartesian]]`).
    #[serde(default)]
    pub cartesian: Vec<CartesianBox>,
    /// Near-singular shells `|tan zeta0| = T` (`[[region.shell]]`).
    #[serde(default)]
    pub shell: Vec<Shell>,
}

/// A box in spherical coordinates; `zeta` is given either directly or as
/// `tan_zeta` (sampled uniformly in `zeta` between the arctangents).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphericalBox {
    /// Relative share of the sample budget (> 0). Default 1.
    #[serde(default = "one")]
    pub weight: f64,
    /// Range `rho` (m, `lo > 0`), sampled log-uniformly.
    #[serde(deserialize_with = "exact_array")]
    pub rho: Range,
    /// `delta` (rad). Default `[-pi, pi]`.
    #[serde(default = "full")]
    #[serde(deserialize_with = "exact_array")]
    pub delta: Range,
    /// `gamma` (rad). Default `[-pi, pi]`.
    #[serde(default = "full")]
    #[serde(deserialize_with = "exact_array")]
    pub gamma: Range,
    /// `zeta` (rad, inside `(-pi/2, pi/2)`).
    #[serde(default)]
    #[serde(deserialize_with = "exact_array_opt")]
    pub zeta: Option<Range>,
    /// `tan zeta` (alternative to `zeta`).
    #[serde(default)]
    #[serde(deserialize_with = "exact_array_opt")]
    pub tan_zeta: Option<Range>,
    /// `theta` (rad). Default `[-pi, pi]`.
    #[serde(default = "full")]
    #[serde(deserialize_with = "exact_array")]
    pub theta: Range,
}

/// A box in Cartesian coordinates (target at the origin, level); mapped
/// with `nh3d_generated::cartesian_to_spherical` (draws on the singular
/// axis are redrawn).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CartesianBox {
    /// Relative share of the sample budget (> 0). Default 1.
    #[serde(default = "one")]
    pub weight: f64,
    /// `x` (m).
    #[serde(deserialize_with = "exact_array")]
    pub x: Range,
    /// `y` (m).
    #[serde(deserialize_with = "exact_array")]
    pub y: Range,
    /// `z` (m).
    #[serde(deserialize_with = "exact_array")]
    pub z: Range,
    /// Yaw `psi` (rad). Default `[-pi, pi]`.
    #[serde(default = "full")]
    #[serde(deserialize_with = "exact_array")]
    pub psi: Range,
    /// Pitch `theta` (rad). Default `[-pi, pi]`.
    #[serde(default = "full")]
    #[serde(deserialize_with = "exact_array")]
    pub theta: Range,
}

/// Near-singular shells: `tan zeta0 = +-T` for each `T` in `tan_zeta`
/// (round robin, random sign).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Shell {
    /// Relative share of the sample budget (> 0). Default 1.
    #[serde(default = "one")]
    pub weight: f64,
    /// The values `T = |tan zeta0|` (each > 0).
    pub tan_zeta: Vec<f64>,
    /// Range `rho` (m, `lo > 0`), sampled log-uniformly.
    #[serde(deserialize_with = "exact_array")]
    pub rho: Range,
    /// `delta` (rad). Default `[-pi, pi]`.
    #[serde(default = "full")]
    #[serde(deserialize_with = "exact_array")]
    pub delta: Range,
    /// `gamma` (rad). Default `[-pi, pi]`.
    #[serde(default = "full")]
    #[serde(deserialize_with = "exact_array")]
    pub gamma: Range,
    /// `theta` (rad). Default `[-pi, pi]`.
    #[serde(default = "full")]
    #[serde(deserialize_with = "exact_array")]
    pub theta: Range,
}

fn one() -> f64 {
    1.0
}

/// `[requirements]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Requirements {
    /// Level `eps` of the settle criterion `V(t) <= eps` (> 0).
    pub eps: f64,
    /// Largest admissible settle time (s, > 0): first `t` with `V <= eps`.
    pub settle_time: f64,
    /// Optional minimum margin from the singular set, in radians:
    /// `pi/2 - max_t |zeta(t)|` must be at least this.
    #[serde(default)]
    pub min_singular_margin: Option<f64>,
    /// Absolute tolerance of the input-limit check. Default 1e-6.
    #[serde(default = "input_tol")]
    pub input_tol: f64,
    /// A candidate qualifies when at least this fraction of the starts
    /// meets every requirement (in (0, 1]). Default 1.
    #[serde(default = "one")]
    pub min_fraction: f64,
    /// Optional ultimate bound (m, > 0): the position error `|p|` of the
    /// true state stays within this radius over the last
    /// `ultimate_window` seconds of the horizon. Given together with
    /// `ultimate_window`.
    #[serde(default)]
    pub ultimate_radius: Option<f64>,
    /// The window (s, in (0, horizon]) of the ultimate bound.
    #[serde(default)]
    pub ultimate_window: Option<f64>,
}

/// The ultimate-bound requirement (`[requirements] ultimate_radius`,
/// `ultimate_window`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UltimateBound {
    /// Radius of the ball around the target (m).
    pub radius: f64,
    /// The last `window` seconds of the horizon.
    pub window: f64,
}

impl Requirements {
    /// The ultimate bound, when both of its keys are set.
    #[must_use]
    pub fn ultimate(&self) -> Option<UltimateBound> {
        match (self.ultimate_radius, self.ultimate_window) {
            (Some(radius), Some(window)) => Some(UltimateBound { radius, window }),
            _ => None,
        }
    }
}

fn input_tol() -> f64 {
    1e-6
}

/// `[sim]`: integrator settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSettings {
    /// Integration horizon as a multiple of `requirements.settle_time`
    /// (>= 1). Default 1.5.
    #[serde(default = "t_end_factor")]
    pub t_end_factor: f64,
    /// Relative tolerance (in [1e-12, 1e-3]). Default 1e-6.
    #[serde(default = "rtol")]
    pub rtol: f64,
    /// Attempted-step budget per trajectory (>= 100). Default 5 000. In a
    /// sampled-data run it comes on top of two steps per control period
    /// (the integrator restarts at every sample), as in nh3d-certify.
    #[serde(default = "max_steps")]
    pub max_steps: u64,
    /// How the bounded candidates (saturated, clipped) are run: a
    /// sampled-data loop at this rate (`control_rate = 1000`, Hz, in
    /// [1e-3, 1e6]; default `nh3d_certify::DEFAULT_CONTROL_RATE`), as the
    /// certification flies them, or `control_rate = "continuous"`. The
    /// nominal candidates always run in continuous time.
    #[serde(default)]
    pub control_rate: ControlRate,
}

/// Largest number of control periods of one sampled-data trajectory
/// (`horizon * control_rate`): the sampled run keeps one sample per period.
pub const MAX_CONTROL_PERIODS: f64 = 1e7;

/// `[sim] control_rate`: how the bounded candidates are evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ControlRate {
    /// A sampled-data loop at this rate (Hz): the input is computed from the
    /// sampled state every `1 / rate` s and held (zero-order hold), the
    /// plant is integrated between samples, with the variant's held form
    /// (`nh3d_certify::Variant::for_sampled_data`: `|r~| <= r_max`, and the hold check).
    Hz(f64),
    /// Continuous time: the input is recomputed at every integrator stage
    /// (the evaluation before sampled-data runs existed). From
    /// near-singular starts the filtered loop inherits the nominal law's
    /// gains and often exhausts the step budget.
    Continuous,
}

impl ControlRate {
    /// The rate in Hz, `None` for continuous time.
    #[must_use]
    pub fn hz(self) -> Option<f64> {
        match self {
            ControlRate::Hz(hz) => Some(hz),
            ControlRate::Continuous => None,
        }
    }
}

impl Default for ControlRate {
    fn default() -> Self {
        ControlRate::Hz(DEFAULT_CONTROL_RATE)
    }
}

impl Serialize for ControlRate {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            ControlRate::Hz(hz) => s.serialize_f64(*hz),
            ControlRate::Continuous => s.serialize_str("continuous"),
        }
    }
}

impl<'de> Deserialize<'de> for ControlRate {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = ControlRate;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("`sim.control_rate` as a rate in Hz (a number) or \"continuous\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<ControlRate, E> {
                Ok(ControlRate::Hz(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<ControlRate, E> {
                Ok(ControlRate::Hz(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<ControlRate, E> {
                Ok(ControlRate::Hz(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<ControlRate, E> {
                if v == "continuous" {
                    Ok(ControlRate::Continuous)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}

fn t_end_factor() -> f64 {
    1.5
}
fn rtol() -> f64 {
    1e-6
}
fn max_steps() -> u64 {
    5_000
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            t_end_factor: t_end_factor(),
            rtol: rtol(),
            max_steps: max_steps(),
            control_rate: ControlRate::default(),
        }
    }
}

/// `[search]`: settings of `--search-gains`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchSettings {
    /// Smallest and largest rate `c` searched. Default `[1e-3, 10]`.
    #[serde(default = "c_range")]
    #[serde(deserialize_with = "exact_array")]
    pub c: Range,
    /// Bisection steps on `log c` per gain shape (1 ..= 40). Default 10.
    #[serde(default = "bisections")]
    pub bisections: u32,
}

fn c_range() -> Range {
    [1e-3, 10.0]
}
fn bisections() -> u32 {
    10
}

impl Default for SearchSettings {
    fn default() -> Self {
        Self {
            c: c_range(),
            bisections: bisections(),
        }
    }
}

/// Kind of a candidate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Kind {
    /// The law of Theorem 1, unbounded.
    Nominal,
    /// The CLF-QP safety filter (nh3d-saturate) inside `[limits]`.
    Saturated,
    /// The nominal inputs clamped to `[limits]`.
    Clipped,
}

/// `[[candidate]]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CandidateSpec {
    /// Unique name (default: the kind, numbered if repeated).
    #[serde(default)]
    pub name: Option<String>,
    /// `"nominal"`, `"saturated"` or `"clipped"`.
    pub kind: Kind,
    /// Gains `[k1, k2, k3, k4, k5]` (each > 0). Default the paper's.
    #[serde(default)]
    #[serde(deserialize_with = "exact_array_opt")]
    pub gains: Option<[f64; 5]>,
    /// Saturated only: soft decay rate `alpha` (>= 0). Default 0.1.
    #[serde(default)]
    pub alpha: Option<f64>,
    /// Saturated only: hard fraction `kappa` in (0, 1). Default 0.5.
    #[serde(default)]
    pub kappa: Option<f64>,
    /// Saturated only: input weights `H = [h_v, h_q, h_r]`. Default `[1, 1, 1]`.
    #[serde(default)]
    #[serde(deserialize_with = "exact_array_opt")]
    pub h: Option<[f64; 3]>,
    /// Saturated only: `beta` of the hard row `-kappa min(d*, beta V)`.
    /// Default 0.5 (nh3d_certify::DEFAULT_HARD_BETA).
    #[serde(default)]
    pub hard_beta: Option<f64>,
    /// Saturated only: range-rate speed cap `|v| <= range_rate * rho` (1/s,
    /// > 0). Default 10 (nh3d_certify::DEFAULT_RANGE_RATE, as certified).
    #[serde(default)]
    pub range_rate: Option<f64>,
    /// Saturated only: QP solver, `"exact"` (default: nh3d-onboard's exact
    /// solver, as flown), `"clarabel"` or `"cross-check"` (`nh3d_saturate::Solver`).
    #[serde(default)]
    pub solver: Option<String>,
    /// Any kind, opt-in: a terminal region (`nh3d_certify::Terminal`): hold
    /// `u = 0` once the measured range has stayed below `enter` for
    /// `confirm` control instants, resume after `confirm` above `leave`.
    /// `{ enter = 0.03, leave = 0.06, confirm = 10 }` (m, m, samples) or
    /// `"auto"` (`TerminalRegion::for_noise` of `[sensing] noise.pos`).
    #[serde(default)]
    pub terminal: Option<TerminalSpec>,
}

/// `[[candidate]] terminal`: the region given, or sized for the sensing noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TerminalSpec {
    /// `"auto"`: `enter = 3 sigma_pos`, `leave = 6 sigma_pos`, 10 samples
    /// (`nh3d_certify::TerminalRegion::for_noise`); needs a `[sensing]`
    /// table with `noise.pos > 0`.
    Auto,
    /// `{ enter = .., leave = .., confirm = .. }`.
    Region(TerminalTable),
}

impl Serialize for TerminalSpec {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            TerminalSpec::Auto => s.serialize_str("auto"),
            TerminalSpec::Region(t) => t.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for TerminalSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = TerminalSpec;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(
                    "`terminal` as \"auto\" or a table { enter = m, leave = m, confirm = samples }",
                )
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<TerminalSpec, E> {
                if v == "auto" {
                    Ok(TerminalSpec::Auto)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                m: A,
            ) -> Result<TerminalSpec, A::Error> {
                TerminalTable::deserialize(serde::de::value::MapAccessDeserializer::new(m))
                    .map(TerminalSpec::Region)
            }
        }
        d.deserialize_any(V)
    }
}

/// `terminal = { enter, leave, confirm }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerminalTable {
    /// Entry radius (m, > 0): declare below it.
    pub enter: f64,
    /// Release radius (m, > enter): resume above it.
    pub leave: f64,
    /// Consecutive control instants that confirm (>= 1).
    pub confirm: u32,
}

/// A validated candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Unique name.
    pub name: String,
    /// The variant (input computation).
    pub variant: Variant,
    /// Gains of the (underlying) nominal law.
    pub gains: Gains,
    /// The terminal region it is wrapped in (`nh3d_certify::Terminal`),
    /// evaluated on a sampled loop; `None`: the variant alone.
    pub terminal: Option<TerminalRegion>,
}

impl Candidate {
    /// `"nominal"`, `"saturated"` or `"clipped"`.
    #[must_use]
    pub fn kind(&self) -> &'static str {
        self.variant.name()
    }

    /// The kind as the table shows it: `"saturated + terminal"` with a
    /// terminal region.
    #[must_use]
    pub fn label(&self) -> String {
        match self.terminal {
            Some(_) => format!("{} + terminal", self.kind()),
            None => self.kind().to_owned(),
        }
    }

    /// A one-line description of its parameters.
    #[must_use]
    pub fn describe(&self) -> String {
        let g = &self.gains;
        let gs = format!("k = ({}, {}, {}, {}, {})", g.k1, g.k2, g.k3, g.k4, g.k5);
        let base = match &self.variant {
            Variant::Saturated { config, .. } => format!(
                "CLF-QP alpha {}, kappa {}, H {:?}, hard beta {}, range rate {}, QP solver {}, {gs}",
                config.alpha(),
                config.kappa(),
                config.h(),
                config
                    .hard_beta()
                    .map_or_else(|| "none".to_owned(), |b| b.to_string()),
                config
                    .range_rate()
                    .map_or_else(|| "none".to_owned(), |b| b.to_string()),
                config.solver()
            ),
            Variant::Clipped { .. } => format!("nominal clamped to the box, {gs}"),
            Variant::Nominal => format!("law of Theorem 1, {gs}"),
        };
        match &self.terminal {
            Some(t) => format!(
                "{base}; terminal region: {}, u = 0 while held",
                t.describe()
            ),
            None => base,
        }
    }
}

/// Most `[[candidate]]` tables a configuration may have: each one is a full
/// closed-loop evaluation of every start, so more is a mistake, not a study.
pub const MAX_CANDIDATES: usize = 1000;

/// 1-based line of byte `offset` in `text`.
#[must_use]
pub fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// The 1-based line of the value at `path` in the file, from the parser's
/// spans: `path` is a dotted key with array indices, as in the messages
/// (`candidate[1].gains`, `region.spherical[0].zeta`, `requirements.eps`).
/// If the path ends at a key the file does not set (a default), the line of
/// the deepest part it does set. `None` only for a text that does not parse.
fn line_of_path(text: &str, path: &str) -> Option<usize> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut span = root.span();
    let mut here: Option<&DeValue<'_>>;
    let mut table: Option<&DeTable<'_>> = Some(root.get_ref());
    for part in path.split('.') {
        let (key, indices) = match part.find('[') {
            Some(b) => (&part[..b], &part[b..]),
            None => (part, ""),
        };
        let Some(t) = table.take() else { break };
        let Some((_, v)) = t.iter().find(|(k, _)| k.get_ref().as_ref() == key) else {
            break;
        };
        span = v.span();
        here = Some(v.get_ref());
        for ix in indices.split(['[', ']']).filter(|x| !x.is_empty()) {
            let (Ok(i), Some(DeValue::Array(a))) = (ix.parse::<usize>(), here) else {
                break;
            };
            let Some(e) = a.get(i) else { break };
            span = e.span();
            here = Some(e.get_ref());
        }
        table = match here {
            Some(DeValue::Table(t)) => Some(t),
            _ => None,
        };
    }
    Some(line_of(text, span.start))
}

/// Parses a configuration (TOML text) and validates it.
///
/// # Errors
/// [`SelectError::Config`] with the 1-based line and the parser's message
/// (an unknown key is named: "unknown field `x`, expected one of ...");
/// [`SelectError::Invalid`] for a value outside its documented range.
pub fn parse(text: &str) -> Result<SelectConfig, SelectError> {
    let cfg: SelectConfig = toml::from_str(text).map_err(|e| SelectError::Config {
        line: e.span().map(|s| line_of(text, s.start)),
        message: e.message().trim().to_owned(),
    })?;
    cfg.validate(text)?;
    Ok(cfg)
}

fn invalid(text: &str, key: &str, message: String) -> SelectError {
    SelectError::Invalid {
        line: line_of_path(text, key),
        key: key.to_owned(),
        message,
    }
}

fn range_ok(r: Range) -> bool {
    r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]
}

impl SelectConfig {
    /// Checks every value; `text` (the file) is used only to find lines.
    ///
    /// # Errors
    /// [`SelectError::Invalid`] naming the key.
    pub fn validate(&self, text: &str) -> Result<(), SelectError> {
        self.bounds()
            .map_err(|e| invalid(text, "limits", format!("{e}")))?;
        let r = &self.region;
        if r.samples == 0 || r.samples > 100_000 {
            return Err(invalid(
                text,
                "region.samples",
                "must be in 1 ..= 100000".into(),
            ));
        }
        if r.spherical.is_empty() && r.cartesian.is_empty() && r.shell.is_empty() {
            return Err(invalid(
                text,
                "region",
                "needs at least one [[region.spherical]], [[region.cartesian]] or [[region.shell]]"
                    .into(),
            ));
        }
        let bad_range = |key: &str, rr: Range| -> Result<(), SelectError> {
            if range_ok(rr) {
                Ok(())
            } else {
                Err(invalid(
                    text,
                    key,
                    format!("{rr:?} must be finite with lo <= hi"),
                ))
            }
        };
        let weight = |key: &str, w: f64| -> Result<(), SelectError> {
            if w.is_finite() && w > 0.0 {
                Ok(())
            } else {
                Err(invalid(text, key, format!("{w} must be finite and > 0")))
            }
        };
        let rho = |key: &str, rr: Range| -> Result<(), SelectError> {
            bad_range(key, rr)?;
            if rr[0] > 0.0 {
                Ok(())
            } else {
                Err(invalid(text, key, format!("{rr:?}: rho must be > 0")))
            }
        };
        for (i, b) in r.spherical.iter().enumerate() {
            let key = |k: &str| format!("region.spherical[{i}]{k}");
            weight(&key(".weight"), b.weight)?;
            rho(&key(".rho"), b.rho)?;
            bad_range(&key(".delta"), b.delta)?;
            bad_range(&key(".gamma"), b.gamma)?;
            bad_range(&key(".theta"), b.theta)?;
            match (b.zeta, b.tan_zeta) {
                (Some(z), None) => {
                    bad_range(&key(".zeta"), z)?;
                    if z[0] <= -PI / 2.0 || z[1] >= PI / 2.0 {
                        return Err(invalid(
                            text,
                            &key(".zeta"),
                            format!("{z:?} must lie inside (-pi/2, pi/2)"),
                        ));
                    }
                }
                (None, Some(t)) => bad_range(&key(".tan_zeta"), t)?,
                _ => {
                    return Err(invalid(
                        text,
                        &key(""),
                        "give exactly one of `zeta` and `tan_zeta`".into(),
                    ))
                }
            }
        }
        for (i, b) in r.cartesian.iter().enumerate() {
            let key = |k: &str| format!("region.cartesian[{i}]{k}");
            weight(&key(".weight"), b.weight)?;
            for (k, rr) in [
                ("x", b.x),
                ("y", b.y),
                ("z", b.z),
                ("psi", b.psi),
                ("theta", b.theta),
            ] {
                bad_range(&key(&format!(".{k}")), rr)?;
            }
            if b.x[0] == 0.0 && b.x[1] == 0.0 && b.y[0] == 0.0 && b.y[1] == 0.0 {
                return Err(invalid(
                    text,
                    &key(""),
                    "x = y = 0 is the singular vertical axis through the target".into(),
                ));
            }
        }
        for (i, s) in r.shell.iter().enumerate() {
            let key = |k: &str| format!("region.shell[{i}]{k}");
            weight(&key(".weight"), s.weight)?;
            rho(&key(".rho"), s.rho)?;
            bad_range(&key(".delta"), s.delta)?;
            bad_range(&key(".gamma"), s.gamma)?;
            bad_range(&key(".theta"), s.theta)?;
            if s.tan_zeta.is_empty() || !s.tan_zeta.iter().all(|t| t.is_finite() && *t > 0.0) {
                return Err(invalid(
                    text,
                    &key(".tan_zeta"),
                    "needs at least one value, each finite and > 0".into(),
                ));
            }
        }
        let q = &self.requirements;
        if !(q.eps.is_finite() && q.eps > 0.0) {
            return Err(invalid(
                text,
                "requirements.eps",
                "must be finite and > 0".into(),
            ));
        }
        if !(q.settle_time.is_finite() && q.settle_time > 0.0 && q.settle_time <= 1e5) {
            return Err(invalid(
                text,
                "requirements.settle_time",
                "must be finite, > 0 and <= 1e5".into(),
            ));
        }
        if let Some(m) = q.min_singular_margin {
            if !(m.is_finite() && (0.0..PI / 2.0).contains(&m)) {
                return Err(invalid(
                    text,
                    "requirements.min_singular_margin",
                    "must be in [0, pi/2) (radians)".into(),
                ));
            }
        }
        if !(q.input_tol.is_finite() && q.input_tol >= 0.0) {
            return Err(invalid(
                text,
                "requirements.input_tol",
                "must be finite and >= 0".into(),
            ));
        }
        if !(q.min_fraction > 0.0 && q.min_fraction <= 1.0) {
            return Err(invalid(
                text,
                "requirements.min_fraction",
                "must be in (0, 1]".into(),
            ));
        }
        match (q.ultimate_radius, q.ultimate_window) {
            (None, None) => {}
            (Some(_), None) => {
                return Err(invalid(
                    text,
                    "requirements.ultimate_radius",
                    "needs `ultimate_window` (s) too: the bound holds over the last ultimate_window seconds".into(),
                ))
            }
            (None, Some(_)) => {
                return Err(invalid(
                    text,
                    "requirements.ultimate_window",
                    "needs `ultimate_radius` (m) too".into(),
                ))
            }
            (Some(r), Some(w)) => {
                if !(r.is_finite() && r > 0.0) {
                    return Err(invalid(
                        text,
                        "requirements.ultimate_radius",
                        format!("{r} must be finite and > 0 (m)"),
                    ));
                }
                // Checked after `sim.t_end_factor` below (the horizon).
                if !(w.is_finite() && w > 0.0) {
                    return Err(invalid(
                        text,
                        "requirements.ultimate_window",
                        format!("{w} must be finite and > 0 (s)"),
                    ));
                }
            }
        }
        let s = &self.sim;
        if !(s.t_end_factor.is_finite() && s.t_end_factor >= 1.0) {
            return Err(invalid(
                text,
                "sim.t_end_factor",
                "must be finite and >= 1".into(),
            ));
        }
        if !(1e-12..=1e-3).contains(&s.rtol) {
            return Err(invalid(text, "sim.rtol", "must be in [1e-12, 1e-3]".into()));
        }
        if s.max_steps < 100 {
            return Err(invalid(
                text,
                "sim.max_steps",
                "must be at least 100".into(),
            ));
        }
        if let ControlRate::Hz(hz) = s.control_rate {
            if !(hz.is_finite() && (1e-3..=1e6).contains(&hz)) {
                return Err(invalid(
                    text,
                    "sim.control_rate",
                    format!("{hz} must be a finite rate in [1e-3, 1e6] Hz (or \"continuous\")"),
                ));
            }
            let periods = self.t_end() * hz;
            if periods > MAX_CONTROL_PERIODS {
                return Err(invalid(
                text,
                    "sim.control_rate",
                    format!(
                        "{hz} Hz over the horizon {} s (settle_time * t_end_factor) is {periods:.3e} control periods per trajectory; at most {MAX_CONTROL_PERIODS:e}",
                        self.t_end()
                    ),
                ));
            }
        }
        if let Some(w) = q.ultimate_window {
            if w > self.t_end() {
                return Err(invalid(
                    text,
                    "requirements.ultimate_window",
                    format!(
                        "{w} s is longer than the horizon {} s (settle_time * t_end_factor)",
                        self.t_end()
                    ),
                ));
            }
        }
        if let Some(sn) = &self.sensing {
            self.validate_sensing(sn, text)?;
        }
        let se = &self.search;
        if !(range_ok(se.c) && se.c[0] > 0.0) {
            return Err(invalid(
                text,
                "search.c",
                "must be finite with 0 < lo <= hi".into(),
            ));
        }
        if !(1..=40).contains(&se.bisections) {
            return Err(invalid(
                text,
                "search.bisections",
                "must be in 1 ..= 40".into(),
            ));
        }
        if self.candidate.is_empty() {
            return Err(invalid(
                text,
                "candidate",
                "at least one [[candidate]] is needed".into(),
            ));
        }
        if self.candidate.len() > MAX_CANDIDATES {
            return Err(invalid(
                text,
                &format!("candidate[{MAX_CANDIDATES}]"),
                format!(
                    "{} [[candidate]] tables; at most {MAX_CANDIDATES} (each runs every start of the region)",
                    self.candidate.len()
                ),
            ));
        }
        self.candidates(text).map(|_| ())
    }

    /// `[sensing]`: the runner's checks (`nh3d_loop::Sensing::validate`)
    /// naming the key, the rate range and period budget of
    /// `sim.control_rate`, and no second rate in `[sim]`.
    fn validate_sensing(&self, sn: &SensingSpec, text: &str) -> Result<(), SelectError> {
        use nh3d_loop::SensingError;
        let t_end = self.t_end();
        if let Err(e) = sn.sensing().validate(t_end) {
            let key = match e {
                SensingError::Rate { .. } => "sensing.rate".to_owned(),
                SensingError::Noise { name, .. } => format!("sensing.noise.{name}"),
                SensingError::DelayBeyondHorizon { .. } => "sensing.delay".to_owned(),
            };
            return Err(invalid(text, &key, e.to_string()));
        }
        let hz = sn.rate;
        if !(1e-3..=1e6).contains(&hz) {
            return Err(invalid(
                text,
                "sensing.rate",
                format!("{hz} must be a rate in [1e-3, 1e6] Hz"),
            ));
        }
        let periods = t_end * hz;
        if periods > MAX_CONTROL_PERIODS {
            return Err(invalid(
                text,
                "sensing.rate",
                format!(
                    "{hz} Hz over the horizon {t_end} s is {periods:.3e} control periods per trajectory; at most {MAX_CONTROL_PERIODS:e}"
                ),
            ));
        }
        // One rate per evaluation: `[sensing] rate` is it.
        let sim_rate_set = text
            .parse::<toml::Table>()
            .ok()
            .and_then(|t| t.get("sim")?.get("control_rate").cloned())
            .is_some();
        if sim_rate_set && self.sim.control_rate != ControlRate::Hz(hz) {
            return Err(invalid(
                text,
                "sim.control_rate",
                format!(
                    "conflicts with `sensing.rate = {hz}`: with [sensing] every candidate runs at the sensing rate; drop `sim.control_rate` or make it equal"
                ),
            ));
        }
        Ok(())
    }

    /// The validated input box.
    ///
    /// # Errors
    /// The box's error.
    pub fn bounds(&self) -> Result<Bounds, nh3d_certify::BoundsError> {
        let l = &self.limits;
        Bounds::new(l.v_min, l.v_max, l.q_max, l.r_max, l.r_tilde_max)
    }

    /// The candidates, validated and uniquely named.
    ///
    /// # Errors
    /// [`SelectError::Invalid`] naming the key.
    pub fn candidates(&self, text: &str) -> Result<Vec<Candidate>, SelectError> {
        let bounds = self
            .bounds()
            .map_err(|e| invalid(text, "limits", format!("{e}")))?;
        let mut out: Vec<Candidate> = Vec::new();
        // Linear in the candidate count: names seen, and unnamed ones per kind.
        let mut names = std::collections::HashSet::new();
        let mut unnamed_of_kind = std::collections::HashMap::new();
        for (i, c) in self.candidate.iter().enumerate() {
            let key = |k: &str| format!("candidate[{i}].{k}");
            let g = c.gains.unwrap_or([0.6, 0.5, 0.25, 1.0, 0.5]);
            let gains = Gains::new(g[0], g[1], g[2], g[3], g[4])
                .map_err(|e| invalid(text, &key("gains"), e.to_string()))?;
            let variant = match c.kind {
                Kind::Saturated => {
                    let d = FilterConfig::DEFAULT;
                    let cfg = FilterConfig::new(
                        c.alpha.unwrap_or(d.alpha()),
                        c.kappa.unwrap_or(d.kappa()),
                        c.h.unwrap_or(d.h()),
                        d.slack_penalty(),
                        d.max_iter(),
                    )
                    .and_then(|f| f.with_hard_beta(Some(c.hard_beta.unwrap_or(DEFAULT_HARD_BETA))))
                    .map_err(|e| invalid(text, &key("alpha"), e.to_string()))?
                    .with_range_rate(Some(c.range_rate.unwrap_or(DEFAULT_RANGE_RATE)))
                    .map_err(|e| invalid(text, &key("range_rate"), e.to_string()))?;
                    let solver = match c.solver.as_deref() {
                        None => nh3d_saturate::Solver::Exact,
                        Some(name) => name.parse().map_err(|e: nh3d_saturate::UnknownSolver| {
                            invalid(text, &key("solver"), e.to_string())
                        })?,
                    };
                    let cfg = cfg.with_solver(solver);
                    Variant::Saturated {
                        bounds,
                        config: cfg,
                    }
                }
                Kind::Nominal | Kind::Clipped => {
                    for (k, set) in [
                        ("alpha", c.alpha.is_some()),
                        ("kappa", c.kappa.is_some()),
                        ("h", c.h.is_some()),
                        ("hard_beta", c.hard_beta.is_some()),
                        ("range_rate", c.range_rate.is_some()),
                        ("solver", c.solver.is_some()),
                    ] {
                        if set {
                            return Err(invalid(text, &key(k),
                                format!(
                                    "`{}` applies only to kind = \"saturated\" (candidate {i} is {:?})",
                                    k, c.kind
                                ),
                            ));
                        }
                    }
                    if c.kind == Kind::Nominal {
                        Variant::Nominal
                    } else {
                        Variant::Clipped { bounds }
                    }
                }
            };
            let terminal = match c.terminal {
                None => None,
                Some(t) => Some(self.terminal_region(t, &key("terminal"), i, text)?),
            };
            let name = c.name.clone().unwrap_or_else(|| {
                let base = match terminal {
                    Some(_) => format!("{}-terminal", variant.name()),
                    None => variant.name().to_owned(),
                };
                let n = unnamed_of_kind
                    .entry((c.kind, terminal.is_some()))
                    .or_insert(0_usize);
                *n += 1;
                if *n == 1 {
                    base
                } else {
                    format!("{base}-{n}")
                }
            });
            if name.is_empty() || name.len() > 64 {
                return Err(invalid(
                    text,
                    &key("name"),
                    "must be 1 to 64 characters".into(),
                ));
            }
            if !names.insert(name.clone()) {
                return Err(invalid(
                    text,
                    &key("name"),
                    format!("duplicate candidate name {name:?}"),
                ));
            }
            out.push(Candidate {
                name,
                variant,
                gains,
                terminal,
            });
        }
        Ok(out)
    }

    /// `candidate[i].terminal` resolved: `"auto"` from `[sensing]
    /// noise.pos`; refused where the rule cannot act (a continuous-time
    /// evaluation: it advances once per control instant).
    fn terminal_region(
        &self,
        spec: TerminalSpec,
        key: &str,
        i: usize,
        text: &str,
    ) -> Result<TerminalRegion, SelectError> {
        if self.sensing.is_none() && self.sim.control_rate == ControlRate::Continuous {
            return Err(invalid(
                text,
                key,
                format!(
                    "candidate {i} has a terminal region, which acts once per control instant: it needs a sampled loop (`[sensing]` or a numeric `sim.control_rate`), not `sim.control_rate = \"continuous\"`"
                ),
            ));
        }
        match spec {
            TerminalSpec::Auto => {
                let pos = match self.sensing {
                    None => {
                        return Err(invalid(
                            text,
                            key,
                            "\"auto\" sizes the region for the sensing noise (enter 3 sigma, leave 6 sigma of `[sensing] noise.pos`), and there is no [sensing] table: give `{ enter, leave, confirm }` for exact sensing".into(),
                        ))
                    }
                    Some(sn) => sn.noise.pos,
                };
                TerminalRegion::for_noise(pos).map_err(|_| {
                    invalid(
                        text,
                        key,
                        format!("\"auto\" sizes the region for the sensing noise (enter 3 sigma, leave 6 sigma of `[sensing] noise.pos`), and noise.pos = {pos}: give `{{ enter, leave, confirm }}`"),
                    )
                })
            }
            TerminalSpec::Region(t) => {
                TerminalRegion::new(t.enter, t.leave, t.confirm).map_err(|e| {
                    let part = match e {
                        nh3d_certify::TerminalError::Enter { .. } => "enter",
                        nh3d_certify::TerminalError::Leave { .. } => "leave",
                        nh3d_certify::TerminalError::Confirm => "confirm",
                    };
                    invalid(text, &format!("{key}.{part}"), e.to_string())
                })
            }
        }
    }

    /// Integration horizon `settle_time * t_end_factor`.
    #[must_use]
    pub fn t_end(&self) -> f64 {
        self.requirements.settle_time * self.sim.t_end_factor
    }
}
