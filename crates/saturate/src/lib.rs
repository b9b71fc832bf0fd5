#![doc = include_str!("../README.md")]
#![allow(clippy::needless_range_loop)] // small fixed-size index arithmetic reads better with indices

use core::fmt;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus,
    SupportedConeT::NonnegativeConeT,
};
use nh3d_generated::{Gains, LawError, Spherical};

/// Floor on `|cos(theta)|` used to turn the physical yaw-rate bound
/// `|r~ cos(theta)| <= r_max` into a finite bound on `r~`:
/// `|r~| <= r_max / max(|cos(theta)|, COS_THETA_FLOOR)`.
///
/// The floored bound is never looser than the physical one, so every input the
/// filter returns satisfies `|r~ cos(theta)| <= r_max`; it only matters within
/// `1e-6` rad of `theta = pi/2 + k pi` and keeps `r~` finite there.
pub const COS_THETA_FLOOR: f64 = 1e-6;

/// Relative tolerance on the hard decrease accepted from the interior-point
/// solver: a QP answer is returned only if `a.u <= -kappa (1 - HARD_REL_TOL) d*`.
/// The closed-form fallback meets the same test.
pub const HARD_REL_TOL: f64 = 1e-6;

// ---------------------------------------------------------------- bounds ---

/// Why [`Bounds::new`] refused its arguments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BoundsError {
    /// A limit is NaN or infinite.
    NonFinite {
        /// `"v_min"`, `"v_max"`, `"q_max"`, `"r_max"` or `"r_tilde_max"`.
        field: &'static str,
    },
    /// A limit that must be strictly positive is not
    /// (`v_max`, `q_max`, `r_max`, `r_tilde_max`).
    NonPositive {
        /// Name of the limit.
        field: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// `v_min > v_max`.
    Inverted {
        /// The rejected minimum speed.
        v_min: f64,
        /// The rejected maximum speed.
        v_max: f64,
    },
    /// `v_min > 0`: a forward-only vehicle with a minimum speed. The
    /// feasibility proof of the hard decrease needs `v_min <= 0` (see the
    /// crate docs, "Why `v_min <= 0`"): with `v_min > 0` there are states
    /// where no admissible input decreases `V`.
    PositiveMinSpeed {
        /// The rejected minimum speed.
        v_min: f64,
    },
}

impl fmt::Display for BoundsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BoundsError::NonFinite { field } => write!(f, "bound `{field}` is not finite"),
            BoundsError::NonPositive { field, value } => {
                write!(f, "bound `{field}` = {value} must be > 0")
            }
            BoundsError::Inverted { v_min, v_max } => {
                write!(f, "v_min = {v_min} > v_max = {v_max}")
            }
            BoundsError::PositiveMinSpeed { v_min } => write!(
                f,
                "v_min = {v_min} > 0: the hard decrease of V is not always feasible (need v_min <= 0)"
            ),
        }
    }
}

impl std::error::Error for BoundsError {}

/// Input limits: `v_min <= v <= v_max`, `|q| <= q_max`,
/// `|r~ cos(theta)| <= r_max` (physical yaw rate) and optionally
/// `|r~| <= r_tilde_max`.
///
/// Only [`Bounds::new`] and [`Bounds::DEFAULT`] build one, so a `Bounds` is
/// always valid: finite, `v_min <= 0 < v_max`, `q_max, r_max > 0`,
/// `r_tilde_max > 0` if present.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    v_min: f64,
    v_max: f64,
    q_max: f64,
    r_max: f64,
    r_tilde_max: Option<f64>,
}

impl Bounds {
    /// `v` in `[0, 1]`, `|q| <= 1`, `|r~ cos(theta)| <= 1`, no extra bound on `r~`.
    pub const DEFAULT: Bounds = Bounds {
        v_min: 0.0,
        v_max: 1.0,
        q_max: 1.0,
        r_max: 1.0,
        r_tilde_max: None,
    };

    /// Validated bounds.
    ///
    /// # Errors
    ///
    /// [`BoundsError`]: non-finite values, non-positive `v_max`, `q_max`,
    /// `r_max`, `r_tilde_max`, `v_min > v_max`, or `v_min > 0`.
    pub fn new(
        v_min: f64,
        v_max: f64,
        q_max: f64,
        r_max: f64,
        r_tilde_max: Option<f64>,
    ) -> Result<Bounds, BoundsError> {
        let mut fields = vec![
            ("v_min", v_min),
            ("v_max", v_max),
            ("q_max", q_max),
            ("r_max", r_max),
        ];
        if let Some(rt) = r_tilde_max {
            fields.push(("r_tilde_max", rt));
        }
        for &(field, value) in &fields {
            if !value.is_finite() {
                return Err(BoundsError::NonFinite { field });
            }
        }
        if v_min > v_max {
            return Err(BoundsError::Inverted { v_min, v_max });
        }
        for &(field, value) in &fields[1..] {
            if value <= 0.0 {
                return Err(BoundsError::NonPositive { field, value });
            }
        }
        if v_min > 0.0 {
            return Err(BoundsError::PositiveMinSpeed { v_min });
        }
        Ok(Bounds {
            v_min,
            v_max,
            q_max,
            r_max,
            r_tilde_max,
        })
    }

    /// Minimum surge speed (`<= 0`).
    #[must_use]
    pub fn v_min(&self) -> f64 {
        self.v_min
    }
    /// Maximum surge speed (`> 0`).
    #[must_use]
    pub fn v_max(&self) -> f64 {
        self.v_max
    }
    /// Pitch-rate limit.
    #[must_use]
    pub fn q_max(&self) -> f64 {
        self.q_max
    }
    /// Physical yaw-rate limit on `r = r~ cos(theta)`.
    #[must_use]
    pub fn r_max(&self) -> f64 {
        self.r_max
    }
    /// Optional limit on `r~` itself.
    #[must_use]
    pub fn r_tilde_max(&self) -> Option<f64> {
        self.r_tilde_max
    }

    /// The bound `R(theta)` on `|r~|` at pitch `theta`:
    /// `min(r_tilde_max, r_max / max(|cos theta|, COS_THETA_FLOOR))`.
    /// Always finite and `> 0`.
    #[must_use]
    pub fn r_tilde_bound(&self, theta: f64) -> f64 {
        self.r_tilde_bound_from_cos(theta.cos())
    }

    /// [`Bounds::r_tilde_bound`] from `cos(theta)` (the filter takes it from
    /// the generated call that computes it anyway).
    #[must_use]
    pub fn r_tilde_bound_from_cos(&self, cos_theta: f64) -> f64 {
        let c = cos_theta.abs().max(COS_THETA_FLOOR);
        let phys = self.r_max / c;
        match self.r_tilde_max {
            Some(rt) => rt.min(phys),
            None => phys,
        }
    }

    /// Lower and upper bounds `([v_min, -q_max, -R], [v_max, q_max, R])` of
    /// the input box at pitch `theta`.
    #[must_use]
    pub fn input_box(&self, theta: f64) -> ([f64; 3], [f64; 3]) {
        self.input_box_from_cos(theta.cos())
    }

    /// [`Bounds::input_box`] from `cos(theta)`.
    #[must_use]
    pub fn input_box_from_cos(&self, cos_theta: f64) -> ([f64; 3], [f64; 3]) {
        let r = self.r_tilde_bound_from_cos(cos_theta);
        ([self.v_min, -self.q_max, -r], [self.v_max, self.q_max, r])
    }
}

/// The one input-excess measure of the workspace (certify, simulate,
/// report, select): how far `u = [v, q, r~]` at pitch `theta` is outside
/// the box, over its faces `v_min <= v <= v_max`, `|q| <= q_max`,
/// `|r~ cos theta| <= r_max` and, if set, `|r~| <= r_tilde_max`.
impl Bounds {
    /// Largest absolute excess over the faces (`<= 0`: inside, by the
    /// margin); NaN for a non-finite `u` or `theta`.
    #[must_use]
    pub fn input_excess(&self, u: [f64; 3], theta: f64) -> f64 {
        self.excess_with(u, theta, [1.0; 4])
    }

    /// Largest excess with each face relative to its limit (`v` by the span
    /// `v_max - v_min`); NaN for a non-finite `u` or `theta`.
    #[must_use]
    pub fn relative_input_excess(&self, u: [f64; 3], theta: f64) -> f64 {
        let span = self.v_max - self.v_min;
        let rt = self.r_tilde_max.unwrap_or(1.0);
        self.excess_with(u, theta, [span, self.q_max, self.r_max, rt])
    }

    /// Faces divided by `scale = [v, q, r, r~]`.
    fn excess_with(&self, u: [f64; 3], theta: f64, scale: [f64; 4]) -> f64 {
        if !(u.iter().all(|x| x.is_finite()) && theta.is_finite()) {
            return f64::NAN;
        }
        let mut e = ((self.v_min - u[0]) / scale[0])
            .max((u[0] - self.v_max) / scale[0])
            .max((u[1].abs() - self.q_max) / scale[1])
            .max(((u[2] * theta.cos()).abs() - self.r_max) / scale[2]);
        if let Some(rt) = self.r_tilde_max {
            e = e.max((u[2].abs() - rt) / scale[3]);
        }
        e
    }
}

/// The nominal input clamped componentwise to the input box at pitch `theta`
/// (the naive saturation baseline). Non-finite components are not repaired.
#[must_use]
pub fn clipped(u_nom: [f64; 3], bounds: &Bounds, theta: f64) -> [f64; 3] {
    let (lo, hi) = bounds.input_box(theta);
    clamp_to_box(u_nom, lo, hi)
}

fn clamp_to_box(u_nom: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> [f64; 3] {
    [
        u_nom[0].clamp(lo[0], hi[0]),
        u_nom[1].clamp(lo[1], hi[1]),
        u_nom[2].clamp(lo[2], hi[2]),
    ]
}

/// `d*(Theta) = -min over the input box of a.u`, in closed form:
/// `max(-a_v v_min, -a_v v_max) + |a_q| q_max + |a_r~| R(theta)`.
///
/// `d* >= 0` always; `d* > 0` at every `Theta != 0` in D for every valid
/// [`Bounds`] (proof in the crate docs).
#[must_use]
pub fn d_star(a: [f64; 3], bounds: &Bounds, theta: f64) -> f64 {
    (-a[0] * bounds.v_min).max(-a[0] * bounds.v_max)
        + a[1].abs() * bounds.q_max
        + a[2].abs() * bounds.r_tilde_bound(theta)
}

/// The box vertex minimising `a.u` (so `a.u = -d*`); ties (`a_i = 0`) pick
/// `0` for `q`, `r~` and `v_min` ... `0` for `v` (`0` is in `[v_min, v_max]`).
#[must_use]
pub fn steepest_vertex(a: [f64; 3], bounds: &Bounds, theta: f64) -> [f64; 3] {
    let (lo, hi) = bounds.input_box(theta);
    box_steepest_vertex(a, lo, hi)
}

/// [`steepest_vertex`] of the box `[lo, hi]` (which contains 0).
fn box_steepest_vertex(a: [f64; 3], lo: [f64; 3], hi: [f64; 3]) -> [f64; 3] {
    let mut w = [0.0; 3];
    for i in 0..3 {
        w[i] = if a[i] < 0.0 {
            hi[i]
        } else if a[i] > 0.0 {
            lo[i]
        } else {
            0.0
        };
    }
    w
}

// ---------------------------------------------------------------- config ---

/// Why [`FilterConfig::new`] refused its arguments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ConfigError {
    /// `alpha` must be finite and `>= 0`.
    Alpha(f64),
    /// `kappa` must satisfy `0 < kappa < 1`.
    Kappa(f64),
    /// Each weight `h[i]` must be finite and `> 0`.
    Weight {
        /// Index (0 = v, 1 = q, 2 = r~).
        index: usize,
        /// The rejected value.
        value: f64,
    },
    /// `slack_penalty` must be finite and `> 0`.
    SlackPenalty(f64),
    /// `max_iter` must be `> 0`.
    MaxIter,
    /// `hard_beta` must be finite and `> 0` when set.
    HardBeta(f64),
    /// `range_rate` must be finite and `> 0` when set.
    RangeRate(f64),
    /// `hold` must be finite and `> 0` when set.
    Hold(f64),
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ConfigError::Alpha(x) => write!(f, "alpha = {x} must be finite and >= 0"),
            ConfigError::Kappa(x) => write!(f, "kappa = {x} must satisfy 0 < kappa < 1"),
            ConfigError::Weight { index, value } => {
                write!(f, "weight h[{index}] = {value} must be finite and > 0")
            }
            ConfigError::SlackPenalty(x) => {
                write!(f, "slack_penalty = {x} must be finite and > 0")
            }
            ConfigError::MaxIter => write!(f, "max_iter must be > 0"),
            ConfigError::HardBeta(x) => write!(f, "hard_beta = {x} must be finite and > 0"),
            ConfigError::RangeRate(x) => write!(f, "range_rate = {x} must be finite and > 0"),
            ConfigError::Hold(x) => write!(f, "hold = {x} s must be finite and > 0"),
        }
    }
}

impl std::error::Error for ConfigError {}

/// Parameters of the QP: soft decay rate `alpha`, hard fraction `kappa`,
/// diagonal input weights `h = [h_v, h_q, h_r~]`, slack penalty, and the
/// interior-point iteration limit, and the form of the hard row
/// (`hard_beta`, see [`FilterConfig::with_hard_beta`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterConfig {
    alpha: f64,
    kappa: f64,
    h: [f64; 3],
    slack_penalty: f64,
    max_iter: u32,
    hard_beta: Option<f64>,
    range_rate: Option<f64>,
    hold: Option<f64>,
}

impl FilterConfig {
    /// `alpha = 0.1`, `kappa = 0.5`, `h = [1, 1, 1]`, `slack_penalty = 100`,
    /// `max_iter = 50`, hard row `a.u <= -kappa d*` (`hard_beta = None`,
    /// the form).
    pub const DEFAULT: FilterConfig = FilterConfig {
        alpha: 0.1,
        kappa: 0.5,
        h: [1.0, 1.0, 1.0],
        slack_penalty: 100.0,
        max_iter: 50,
        hard_beta: None,
        range_rate: None,
        hold: None,
    };

    /// Validated configuration.
    ///
    /// # Errors
    ///
    /// [`ConfigError`] naming the offending parameter.
    pub fn new(
        alpha: f64,
        kappa: f64,
        h: [f64; 3],
        slack_penalty: f64,
        max_iter: u32,
    ) -> Result<FilterConfig, ConfigError> {
        if !(alpha.is_finite() && alpha >= 0.0) {
            return Err(ConfigError::Alpha(alpha));
        }
        if !(kappa > 0.0 && kappa < 1.0) {
            return Err(ConfigError::Kappa(kappa));
        }
        for (index, &value) in h.iter().enumerate() {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::Weight { index, value });
            }
        }
        if !(slack_penalty.is_finite() && slack_penalty > 0.0) {
            return Err(ConfigError::SlackPenalty(slack_penalty));
        }
        if max_iter == 0 {
            return Err(ConfigError::MaxIter);
        }
        Ok(FilterConfig {
            alpha,
            kappa,
            h,
            slack_penalty,
            max_iter,
            hard_beta: None,
            range_rate: None,
            hold: None,
        })
    }

    /// The same configuration with the hard row
    /// `a.u <= -kappa min(d*, beta V)` (`Some(beta)`, `beta > 0`) or the
    /// issue's `a.u <= -kappa d*` (`None`). See the crate docs, finding 2:
    /// the `min` form is still strictly negative at every `Theta != 0`
    /// (`d* > 0` and `V > 0`), feasible (`kappa min(d*, beta V) <= kappa d* < d*`),
    /// and gives `dV/dt <= -kappa beta V` (exponential decay at rate
    /// `>= kappa beta`) where `beta V < d*`; near the origin it lets the
    /// nominal law through when `W >= kappa beta V` (e.g. `kappa beta <= 2c`).
    ///
    /// # Errors
    ///
    /// [`ConfigError::HardBeta`] if `beta` is not finite and `> 0`.
    pub fn with_hard_beta(self, beta: Option<f64>) -> Result<FilterConfig, ConfigError> {
        if let Some(b) = beta {
            if !(b.is_finite() && b > 0.0) {
                return Err(ConfigError::HardBeta(b));
            }
        }
        Ok(FilterConfig {
            hard_beta: beta,
            ..self
        })
    }

    /// The same configuration with the range-rate speed cap
    /// `|v| <= lambda rho` (`Some(lambda)`, `lambda > 0`, in 1/s) on top of the
    /// box, or none (`None`, the form). See the crate docs, finding 4:
    /// without it the filter may drive `v = v_max` at a range of millimetres,
    /// where the bearing angles turn at `v / rho` (hundreds of rad/s), which a
    /// sampled-data loop cannot follow. The nominal law itself has
    /// `v / rho = k1 N B` (0.6 1/s at the origin for the paper's gains), so
    /// it still passes near the target when `lambda >= k1 N B`.
    ///
    /// # Errors
    ///
    /// [`ConfigError::RangeRate`] if `lambda` is not finite and `> 0`.
    pub fn with_range_rate(self, lambda: Option<f64>) -> Result<FilterConfig, ConfigError> {
        if let Some(l) = lambda {
            if !(l.is_finite() && l > 0.0) {
                return Err(ConfigError::RangeRate(l));
            }
        }
        Ok(FilterConfig {
            range_rate: lambda,
            ..self
        })
    }

    /// The same configuration for a sampled-data loop that holds each input
    /// for `period` seconds (`Some`), or continuous use (`None`). With a
    /// period, the filter predicts the hold (RK4, [`HOLD_SUBSTEPS`] substeps of
    /// the open-loop field with the input held) and halves the input until
    /// `V` is non-increasing at every substep (at most [`HOLD_HALVINGS`]
    /// times, else it returns `u = 0`: the kinematics are driftless, so the
    /// vehicle holding still keeps `V` constant). See the crate docs,
    /// finding 5: the hard row only guarantees the decrease at the sample
    /// instant, and near the singular set a held corner input can make `V`
    /// rise before the next sample.
    ///
    /// # Errors
    ///
    /// [`ConfigError::Hold`] if `period` is not finite and `> 0`.
    pub fn with_hold(self, period: Option<f64>) -> Result<FilterConfig, ConfigError> {
        if let Some(h) = period {
            if !(h.is_finite() && h > 0.0) {
                return Err(ConfigError::Hold(h));
            }
        }
        Ok(FilterConfig {
            hold: period,
            ..self
        })
    }

    /// The hold period of the sampled-data check, if any.
    #[must_use]
    pub fn hold(&self) -> Option<f64> {
        self.hold
    }

    /// `lambda` of the range-rate speed cap `|v| <= lambda rho`, if any.
    #[must_use]
    pub fn range_rate(&self) -> Option<f64> {
        self.range_rate
    }

    /// `beta` of the hard row `a.u <= -kappa min(d*, beta V)`; `None` for
    /// the issue's `a.u <= -kappa d*`.
    #[must_use]
    pub fn hard_beta(&self) -> Option<f64> {
        self.hard_beta
    }

    /// The level `L` of the hard row `a.u <= -kappa L`: `min(d*, beta V)`
    /// with `hard_beta = Some(beta)`, else `d*`. `0 < L <= d*` whenever
    /// `d* > 0` and `V > 0`.
    #[must_use]
    pub fn hard_level(&self, d_star: f64, v: f64) -> f64 {
        match self.hard_beta {
            Some(b) => d_star.min(b * v),
            None => d_star,
        }
    }

    /// Soft decay rate.
    #[must_use]
    pub fn alpha(&self) -> f64 {
        self.alpha
    }
    /// Fraction of the best achievable decrease that is enforced.
    #[must_use]
    pub fn kappa(&self) -> f64 {
        self.kappa
    }
    /// Diagonal input weights.
    #[must_use]
    pub fn h(&self) -> [f64; 3] {
        self.h
    }
    /// Penalty `p` on the normalised slack (objective term `p sigma^2 / 2`).
    #[must_use]
    pub fn slack_penalty(&self) -> f64 {
        self.slack_penalty
    }
    /// Interior-point iteration limit.
    #[must_use]
    pub fn max_iter(&self) -> u32 {
        self.max_iter
    }
}

// ---------------------------------------------------------------- output ---

/// Why the filter used the closed-form fallback instead of the QP answer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FallbackReason {
    /// Clarabel ended with a status other than `Solved` / `AlmostSolved`.
    Status(SolverStatus),
    /// Clarabel reported success but the answer (after clamping to the box)
    /// failed the hard-decrease check or was not finite.
    Verification,
    /// Clarabel refused the data update (should not happen: presolve,
    /// zero-dropping and chordal decomposition are off).
    DataUpdate,
    /// `d*(Theta) = 0`: no admissible input decreases `V` (only at
    /// `Theta = 0` for valid bounds; the clipped nominal input is returned).
    NoDecreaseAvailable,
}

/// Which code path produced the input.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Path {
    /// The nominal input met every constraint; returned bit-for-bit, the solver
    /// was not called (with the hold check, times [`Filtered::hold_scale`]).
    Passthrough,
    /// The Clarabel QP answer (status `Solved` or `AlmostSolved`).
    Qp(SolverStatus),
    /// The closed-form fallback: within the bounds and meeting the hard decrease.
    Fallback(FallbackReason),
}

/// Result of one filter step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Filtered {
    /// The input `[v, q, r~]`.
    pub u: [f64; 3],
    /// Which path produced it.
    pub path: Path,
    /// Violation of the soft decay in `dV/dt` units:
    /// `max(0, a.u + alpha V)`.
    pub slack: f64,
    /// `d*(Theta)`.
    pub d_star: f64,
    /// `a(Theta).u = dV/dt` under `u`.
    pub a_dot_u: f64,
    /// `V(Theta)`.
    pub v: f64,
    /// The input row `a(Theta)`.
    pub a: [f64; 3],
    /// Factor the hold check ([`FilterConfig::with_hold`]) applied to the
    /// path's answer: 1 when it passed as computed or without a hold check,
    /// `2^-k` after `k` halvings, 0 when the vehicle is held still. Below 1
    /// the hard row holds only scaled: `a.u <= -hold_scale kappa L` (and
    /// `a.u = 0` at 0); what the check ensures instead is that `V` does not
    /// rise over the predicted hold.
    pub hold_scale: f64,
}

/// Why a filter step failed.
#[derive(Clone, Debug, PartialEq)]
pub enum FilterError {
    /// The generated law refused the state or the gains, or an output was
    /// not finite (for example `a_v` at `rho = 0`, outside D).
    Law(LawError),
    /// A nominal input passed to [`SafetyFilter::filter_nominal`] is not finite.
    NonFiniteNominal,
    /// Clarabel refused to build the solver (message from Clarabel).
    SolverSetup(String),
}

impl fmt::Display for FilterError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FilterError::Law(e) => write!(f, "law: {e}"),
            FilterError::NonFiniteNominal => write!(f, "nominal input is not finite"),
            FilterError::SolverSetup(m) => write!(f, "clarabel setup failed: {m}"),
        }
    }
}

impl std::error::Error for FilterError {}

impl From<LawError> for FilterError {
    fn from(e: LawError) -> Self {
        FilterError::Law(e)
    }
}

// --------------------------------------------------------------- problem ---

/// The QP data at one state, in the units the crate docs define (inputs in
/// physical units, decay rows normalised by `|a|`). Used by the filter and
/// public so that tests can hand the same problem to an independent solver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpData {
    /// Nominal input.
    pub u_nom: [f64; 3],
    /// Input row `a(Theta)`.
    pub a: [f64; 3],
    /// `V(Theta)`.
    pub v: f64,
    /// `d*(Theta)`.
    pub d_star: f64,
    /// Box lower bounds.
    pub lo: [f64; 3],
    /// Box upper bounds.
    pub hi: [f64; 3],
}

impl QpData {
    /// Problem data from the nominal input, the row, `V`, the bounds and pitch.
    #[must_use]
    pub fn new(u_nom: [f64; 3], a: [f64; 3], v: f64, bounds: &Bounds, theta: f64) -> QpData {
        QpData::from_cos(u_nom, a, v, bounds, theta.cos())
    }

    /// [`QpData::new`] from `cos(theta)` instead of `theta`.
    #[must_use]
    pub fn from_cos(
        u_nom: [f64; 3],
        a: [f64; 3],
        v: f64,
        bounds: &Bounds,
        cos_theta: f64,
    ) -> QpData {
        let (lo, hi) = bounds.input_box_from_cos(cos_theta);
        // d* from the box just built (one cos(theta), not two): the steepest
        // vertex's decrease, as in `d_star`.
        let d_star = (-a[0] * lo[0]).max(-a[0] * hi[0]) + a[1].abs() * hi[1] + a[2].abs() * hi[2];
        QpData {
            u_nom,
            a,
            v,
            d_star,
            lo,
            hi,
        }
    }

    /// `|a|` (Euclidean).
    #[must_use]
    pub fn a_norm(&self) -> f64 {
        let [x, y, z] = self.a;
        (x * x + y * y + z * z).sqrt()
    }

    /// True if `u` is in the box and meets the soft and the hard constraint
    /// with zero slack (exact comparisons).
    #[must_use]
    pub fn admits(&self, u: [f64; 3], cfg: &FilterConfig) -> bool {
        let in_box = (0..3).all(|i| u[i] >= self.lo[i] && u[i] <= self.hi[i]);
        let au = dot(self.a, u);
        in_box
            && au <= -cfg.alpha * self.v
            && au <= -cfg.kappa * cfg.hard_level(self.d_star, self.v)
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Closed-form fallback: the point `u = c + t (w - c)` on the segment from the
/// clipped nominal `c` to the steepest vertex `w` (where `a.w = -d*`) with the
/// smallest `t` in `[0, 1]` such that `a.u <= tau`, where
/// `tau = min(-kappa L, max(-alpha V, -d*))` (`L` the hard level,
/// [`FilterConfig::hard_level`]). It is in the box (convexity),
/// meets the hard decrease and, when the box allows it, the soft decay.
/// If rounding makes the check fail, the vertex itself (`t = 1`) is returned.
#[must_use]
pub fn fallback(data: &QpData, cfg: &FilterConfig) -> [f64; 3] {
    let c = clamp_to_box(data.u_nom, data.lo, data.hi);
    let w = box_steepest_vertex(data.a, data.lo, data.hi);
    let ac = dot(data.a, c);
    let aw = dot(data.a, w);
    let level = cfg.hard_level(data.d_star, data.v);
    let tau = (-cfg.kappa * level).min((-cfg.alpha * data.v).max(-data.d_star));
    let t = if ac <= tau {
        0.0
    } else if ac > aw {
        ((ac - tau) / (ac - aw)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    let mut u = [0.0; 3];
    for i in 0..3 {
        u[i] = (c[i] + t * (w[i] - c[i])).clamp(data.lo[i], data.hi[i]);
    }
    if u.iter().all(|x| x.is_finite()) && hard_ok(dot(data.a, u), level, cfg) {
        u
    } else {
        w
    }
}

/// `a.u <= -kappa (1 - HARD_REL_TOL) L` with `L` the hard level
/// ([`FilterConfig::hard_level`]).
fn hard_ok(au: f64, level: f64, cfg: &FilterConfig) -> bool {
    au <= -cfg.kappa * (1.0 - HARD_REL_TOL) * level
}

/// True if holding `u` for `h` seconds from `state` keeps `V` non-increasing
/// at every RK4 substep ([`HOLD_SUBSTEPS`]); false if a substep leaves D.
fn hold_keeps_v(state: &Spherical, gains: &Gains, u: [f64; 3], h: f64) -> bool {
    use nh3d_generated::{lyapunov, open_loop_field};
    let field = |x: &[f64; 5]| open_loop_field(&Spherical::from_array(*x), u).ok();
    let along = |x: &[f64; 5], k: &[f64; 5], c: f64| {
        let mut y = *x;
        for i in 0..5 {
            y[i] += c * k[i];
        }
        y
    };
    let dt = h / HOLD_SUBSTEPS as f64;
    let mut x = state.to_array();
    // The substeps' V come from `lyapunov`; start from the same function (the
    // fused V the filter used differs from it by rounding, which the last
    // halvings could not outweigh).
    let Ok(mut v_prev) = lyapunov(state, gains) else {
        return false;
    };
    for _ in 0..HOLD_SUBSTEPS {
        let Some(k1) = field(&x) else { return false };
        let Some(k2) = field(&along(&x, &k1, 0.5 * dt)) else {
            return false;
        };
        let Some(k3) = field(&along(&x, &k2, 0.5 * dt)) else {
            return false;
        };
        let Some(k4) = field(&along(&x, &k3, dt)) else {
            return false;
        };
        for i in 0..5 {
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        match lyapunov(&Spherical::from_array(x), gains) {
            Ok(v) if v <= v_prev => v_prev = v,
            _ => return false,
        }
    }
    true
}

// ---------------------------------------------------------------- polish ---

/// Relative tolerance of the polish step's optimality check (primal rows and
/// multiplier signs, in the solver's scaled units where the data are of order
/// one).
pub const POLISH_TOL: f64 = 1e-10;

/// RK4 substeps of the hold prediction ([`FilterConfig::with_hold`]).
pub const HOLD_SUBSTEPS: usize = 4;

/// Most halvings of the input by the hold check ([`FilterConfig::with_hold`]).
pub const HOLD_HALVINGS: u32 = 12;

/// Most equality-constrained solves of one polish ([`ScaledQp::polish`]).
pub const POLISH_ROUNDS: usize = 8;

/// The QP in the solver's scaled variables `x = [w_v, w_q, w_r~, sigma']`:
/// `min 1/2 x' diag(p) x + q' x` s.t. `G x <= h`, rows as in the filter
/// (0..6 the box, 6 the soft decay, 7 the hard decrease).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaledQp {
    /// Diagonal of the (positive definite) Hessian.
    pub p: [f64; 4],
    /// Linear term.
    pub q: [f64; 4],
    /// `g_i = a_i T_i / d*`: the input part of the two decay rows.
    pub g: [f64; 3],
    /// Right-hand sides.
    pub h: [f64; N_CON],
}

impl ScaledQp {
    /// Row `i` of `G`.
    #[must_use]
    pub fn row(&self, i: usize) -> [f64; 4] {
        let [g0, g1, g2] = self.g;
        match i {
            0..=5 => {
                let mut r = [0.0; 4];
                r[i / 2] = if i.is_multiple_of(2) { 1.0 } else { -1.0 };
                r
            }
            6 => [g0, g1, g2, -1.0],
            _ => [g0, g1, g2, 0.0],
        }
    }

    /// Solution polishing (as in OSQP), made robust by a few active-set
    /// corrections: starting from the active set guessed from the
    /// interior-point answer (`z_i > s_i`), solve the equality-constrained QP
    /// on it exactly; add the most violated row or drop the most negative
    /// multiplier and repeat (at most [`POLISH_ROUNDS`] solves). A point is
    /// returned only if it passes the KKT test: every row holds and every
    /// multiplier is `>= 0` (to [`POLISH_TOL`]). The QP is strictly convex, so
    /// such a point is its unique optimum. The interior-point answer is only
    /// within the solver tolerance of it in objective, which on near-LP
    /// instances (nominal inputs ~1e11 near the singular set, where one input's
    /// linear cost is 1e-9 of the others') is a visible distance along a flat
    /// edge. A degenerate guess (more than four active rows, or dependent
    /// ones, as at a vertex where more rows meet than there are variables) is
    /// first cut to its largest subset with a regular KKT system; the rows
    /// left out must then hold at the answer like any inactive row. `None` if
    /// no round passes.
    #[must_use]
    pub fn polish(&self, guess: &[bool; N_CON]) -> Option<[f64; 4]> {
        let mut active = *guess;
        for _ in 0..POLISH_ROUNDS {
            let (x, lambda) = match self.solve_equality(&active) {
                Some(sol) => sol,
                None => {
                    active = self.regular_subset(&active)?;
                    continue;
                }
            };
            // Most violated inactive row (relative to its magnitude).
            let mut worst_row = None;
            let mut worst_viol = 0.0;
            for i in (0..N_CON).filter(|&i| !active[i]) {
                let gi = self.row(i);
                let gx: f64 = (0..4).map(|l| gi[l] * x[l]).sum();
                let mag: f64 = (0..4).map(|l| (gi[l] * x[l]).abs()).sum::<f64>() + self.h[i].abs();
                let viol = (gx - self.h[i]) / (1.0 + mag);
                if viol > POLISH_TOL && viol > worst_viol {
                    worst_viol = viol;
                    worst_row = Some(i);
                }
            }
            // Most negative multiplier.
            let lam_scale = lambda.iter().flatten().fold(1.0f64, |a, l| a.max(l.abs()));
            let mut worst_dual = None;
            let mut worst_lam = -POLISH_TOL * lam_scale;
            for (i, l) in lambda.iter().enumerate() {
                if let Some(l) = *l {
                    if l < worst_lam {
                        worst_lam = l;
                        worst_dual = Some(i);
                    }
                }
            }
            match (worst_row, worst_dual) {
                (None, None) => return x.iter().all(|v| v.is_finite()).then_some(x),
                (Some(i), dual) => {
                    active[i] = true;
                    // A row that makes the set dependent (a degenerate vertex)
                    // comes in with the most negative multiplier going out,
                    // or the rounds would cycle between the two sets.
                    if let Some(j) = dual {
                        if self.solve_equality(&active).is_none() {
                            active[j] = false;
                        }
                    }
                }
                (None, Some(j)) => active[j] = false,
            }
        }
        None
    }

    /// The largest subset of the `active` rows (at most four; among subsets
    /// of one size the first by bit mask over the rows) whose
    /// equality-constrained KKT system is regular. The empty set always is
    /// (`P` is a positive diagonal), so `None` only if `P` is not.
    fn regular_subset(&self, active: &[bool; N_CON]) -> Option<[bool; N_CON]> {
        let rows: Vec<usize> = (0..N_CON).filter(|&i| active[i]).collect();
        let n = rows.len();
        for size in (0..=n.min(4)).rev() {
            // Subsets of `size` rows as bit masks over `rows`, in increasing order.
            for mask in 0u32..(1 << n) {
                if mask.count_ones() as usize != size {
                    continue;
                }
                let mut sub = [false; N_CON];
                for (k, &r) in rows.iter().enumerate() {
                    sub[r] = mask & (1 << k) != 0;
                }
                if self.solve_equality(&sub).is_some() {
                    return Some(sub);
                }
            }
        }
        None
    }

    /// The minimiser of the objective subject to `G_i x = h_i` for the active
    /// rows, and the rows' multipliers (`None` for inactive rows), from the
    /// KKT system `[P G_A'; G_A 0] [x; lambda] = [-q; h_A]` by LU with full
    /// pivoting. (Not the range-space form `G_A P^-1 G_A'`: `P` spans up to
    /// 26 orders of magnitude when an input's scale `T_i = d*/|a_i|` is tiny,
    /// and `P^-1` would swamp the system.) `None` if more than four rows are
    /// active or the system is singular.
    fn solve_equality(&self, active: &[bool; N_CON]) -> Option<([f64; 4], [Option<f64>; N_CON])> {
        let mut rows = [0usize; 4];
        let mut n = 0;
        for i in (0..N_CON).filter(|&i| active[i]) {
            if n == 4 {
                return None;
            }
            rows[n] = i;
            n += 1;
        }
        let rows = &rows[..n];
        // Unused multiplier slots get an identity row (their value is 0).
        let mut k = nalgebra::SMatrix::<f64, 8, 8>::zeros();
        let mut rhs = nalgebra::SVector::<f64, 8>::zeros();
        for l in 0..4 {
            k[(l, l)] = self.p[l];
            rhs[l] = -self.q[l];
        }
        for j in n..4 {
            k[(4 + j, 4 + j)] = 1.0;
        }
        for (j, &rj) in rows.iter().enumerate() {
            let gj = self.row(rj);
            for l in 0..4 {
                k[(4 + j, l)] = gj[l];
                k[(l, 4 + j)] = gj[l];
            }
            rhs[4 + j] = self.h[rj];
        }
        let sol = k.full_piv_lu().solve(&rhs)?;
        let x = [sol[0], sol[1], sol[2], sol[3]];
        let mut lambda = [None; N_CON];
        for (j, &rj) in rows.iter().enumerate() {
            lambda[rj] = Some(sol[4 + j]);
        }
        Some((x, lambda))
    }
}

/// Interior-point statistics of the last QP solve.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct QpStats {
    /// Clarabel iterations.
    pub iterations: u32,
    /// Whether the polish step ([`ScaledQp::polish`]) produced the answer.
    pub polished: bool,
    /// Clarabel's own answer `[v, q, r~]` (before polishing, clamped to the
    /// box), kept so that tests can compare both with an exact solver.
    pub ipm_u: [f64; 3],
}

// ---------------------------------------------------------------- filter ---

const N_VAR: usize = 4;
const N_CON: usize = 8;

/// The CLF-QP safety filter. Owns one Clarabel solver, built once in
/// [`SafetyFilter::new`] and updated in place each step
/// (`update_P`, `update_q`, `update_A`, `update_b`).
pub struct SafetyFilter {
    bounds: Bounds,
    cfg: FilterConfig,
    /// Box scales `S = [max(|v_min|, v_max), q_max, r_max]`.
    scale: [f64; 3],
    solver: DefaultSolver<f64>,
    q_buf: Vec<f64>,
    p_buf: Vec<f64>,
    a_buf: Vec<f64>,
    b_buf: Vec<f64>,
    solves: u64,
    last: QpStats,
}

impl fmt::Debug for SafetyFilter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("SafetyFilter")
            .field("bounds", &self.bounds)
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

/// Clarabel's stopping tolerances (gap and feasibility). Looser than
/// Clarabel's default 1e-8: the interior point only has to identify the
/// active set; [`ScaledQp::polish`] then solves the QP exactly on it.
/// Measured (`tests/oracle.rs`): the same 10,000 of 10,000 answers polished
/// at 1e-8 and 1e-6, one iteration fewer at the median.
pub const IPM_TOL: f64 = 1e-7;

fn settings(max_iter: u32) -> DefaultSettings<f64> {
    // Iterative refinement is off for the same reason (the answer is polished);
    // on this 4-variable problem it costs about a third of the solve time.
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .equilibrate_enable(false)
        .iterative_refinement_enable(false)
        .tol_gap_abs(IPM_TOL)
        .tol_gap_rel(IPM_TOL)
        .tol_feas(IPM_TOL)
        .max_iter(max_iter)
        .build()
        .unwrap_or_default()
}

impl SafetyFilter {
    /// Build the filter and its solver (once).
    ///
    /// # Errors
    ///
    /// [`FilterError::SolverSetup`] if Clarabel refuses the initial problem.
    pub fn new(bounds: Bounds, cfg: FilterConfig) -> Result<SafetyFilter, FilterError> {
        let scale = [
            bounds.v_min.abs().max(bounds.v_max),
            bounds.q_max,
            bounds.r_max,
        ];
        let raw = [
            cfg.h[0] * scale[0] * scale[0],
            cfg.h[1] * scale[1] * scale[1],
            cfg.h[2] * scale[2] * scale[2],
            cfg.slack_penalty,
        ];
        let c = raw.iter().copied().fold(0.0, f64::max);
        let p_diag = [raw[0] / c, raw[1] / c, raw[2] / c, raw[3] / c];
        let p = CscMatrix::new(
            N_VAR,
            N_VAR,
            vec![0, 1, 2, 3, 4],
            vec![0, 1, 2, 3],
            p_diag.to_vec(),
        );
        // Rows: 0..6 the box (upper, lower per input), 6 the soft decay, 7 the
        // hard decrease. No `sigma' >= 0` row: it is implied at the optimum
        // (see `solve_qp`).
        let g = 1.0 / 3f64.sqrt();
        let a_buf = vec![1.0, -1.0, g, g, 1.0, -1.0, g, g, 1.0, -1.0, g, g, -1.0];
        let a = CscMatrix::new(
            N_CON,
            N_VAR,
            vec![0, 4, 8, 12, 13],
            vec![0, 1, 6, 7, 2, 3, 6, 7, 4, 5, 6, 7, 6],
            a_buf.clone(),
        );
        let q_buf = vec![0.0; N_VAR];
        let b_buf = vec![1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 0.0, -0.1];
        let cones = [NonnegativeConeT(N_CON)];
        let solver = DefaultSolver::new(&p, &q_buf, &a, &b_buf, &cones, settings(cfg.max_iter))
            .map_err(|e| FilterError::SolverSetup(format!("{e:?}")))?;
        Ok(SafetyFilter {
            bounds,
            cfg,
            scale,
            solver,
            q_buf,
            p_buf: p_diag.to_vec(),
            a_buf,
            b_buf,
            solves: 0,
            last: QpStats::default(),
        })
    }

    /// The bounds.
    #[must_use]
    pub fn bounds(&self) -> &Bounds {
        &self.bounds
    }

    /// The box the filter enforces at range `rho`: [`SafetyFilter::bounds`]
    /// with the speed limits capped by the range rate
    /// ([`FilterConfig::with_range_rate`]): `v_max' = min(v_max, lambda rho)`,
    /// `v_min' = max(v_min, -lambda rho)`. Still valid bounds for `rho > 0`
    /// (`v_min' <= 0 < v_max'`), so the feasibility proof applies unchanged.
    #[must_use]
    pub fn effective_bounds(&self, rho: f64) -> Bounds {
        match self.cfg.range_rate {
            Some(l) if rho.is_finite() && rho > 0.0 => {
                let cap = (l * rho).max(f64::MIN_POSITIVE);
                Bounds {
                    v_min: self.bounds.v_min.max(-cap),
                    v_max: self.bounds.v_max.min(cap),
                    ..self.bounds
                }
            }
            _ => self.bounds,
        }
    }

    /// Statistics of the last Clarabel solve (iterations, polished or not).
    #[must_use]
    pub fn last_qp(&self) -> QpStats {
        self.last
    }

    /// Run Clarabel again on the QP it solved last (its data are still
    /// loaded; no update, no polish) and return the status and iterations.
    /// A diagnostic for benchmarks: the solver's own share of a QP step
    /// (`qp_bench`). Clarabel does not warm-start, so this is a full solve.
    /// Counted in [`SafetyFilter::qp_solves`].
    pub fn resolve_last_qp(&mut self) -> (SolverStatus, u32) {
        self.solves += 1;
        self.solver.solve();
        (self.solver.solution.status, self.solver.solution.iterations)
    }

    /// How many times Clarabel's `solve` has been called by this filter.
    #[must_use]
    pub fn qp_solves(&self) -> u64 {
        self.solves
    }

    /// The configuration.
    #[must_use]
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The QP data at `state` for the nominal input `u_nom`.
    ///
    /// # Errors
    ///
    /// [`FilterError::Law`] if the generated `input_row` or `lyapunov`
    /// refuse the state (including `rho = 0`, where `a_v` is not finite).
    pub fn qp_data(
        &self,
        state: &Spherical,
        gains: &Gains,
        u_nom: [f64; 3],
    ) -> Result<QpData, FilterError> {
        let t = nh3d_generated::filter_terms(state, gains)?;
        Ok(self.data_at(state, u_nom, t.input_row, t.lyapunov, t.cos_theta))
    }

    /// The problem data; `cos_theta` is the generated call's `cos(theta)`
    /// (the same library cosine as `theta.cos()`, not computed twice).
    fn data_at(
        &self,
        state: &Spherical,
        u_nom: [f64; 3],
        a: [f64; 3],
        v: f64,
        cos_theta: f64,
    ) -> QpData {
        QpData::from_cos(u_nom, a, v, &self.effective_bounds(state.rho), cos_theta)
    }

    /// Filter the paper's nominal law (Theorem 1) at `state`. The law, `V`
    /// and the input row come from one generated call
    /// (`nh3d_generated::law_and_filter_terms`: the law bit-identical to
    /// `law`, `V` and the input row equal to `lyapunov` / `input_row` up to
    /// rounding; shared and proved-equal subexpressions computed once).
    ///
    /// # Errors
    ///
    /// [`FilterError::Law`] for a state outside D (including `rho = 0`), bad
    /// gains, or a non-finite law output.
    pub fn filter(&mut self, state: &Spherical, gains: &Gains) -> Result<Filtered, FilterError> {
        let t = nh3d_generated::law_and_filter_terms(state, gains)?;
        let n = t.inputs;
        let data = self.data_at(
            state,
            [n.v, n.q, n.r_tilde],
            t.input_row,
            t.lyapunov,
            t.cos_theta,
        );
        Ok(self.filter_data(state, gains, &data))
    }

    /// Filter an arbitrary finite nominal input `u_nom = [v, q, r~]`.
    ///
    /// # Errors
    ///
    /// As [`SafetyFilter::filter`]; [`FilterError::NonFiniteNominal`].
    pub fn filter_nominal(
        &mut self,
        state: &Spherical,
        gains: &Gains,
        u_nom: [f64; 3],
    ) -> Result<Filtered, FilterError> {
        if !u_nom.iter().all(|x| x.is_finite()) {
            return Err(FilterError::NonFiniteNominal);
        }
        let data = self.qp_data(state, gains, u_nom)?;
        Ok(self.filter_data(state, gains, &data))
    }

    /// The filter proper, on the problem data at `state`, then the hold check.
    fn filter_data(&mut self, state: &Spherical, gains: &Gains, data: &QpData) -> Filtered {
        let out = self.filter_instant(data);
        match self.cfg.hold {
            Some(h) => self.hold_check(state, gains, data, out, h),
            None => out,
        }
    }

    fn filter_instant(&mut self, data: &QpData) -> Filtered {
        let u_nom = data.u_nom;
        if data.admits(u_nom, &self.cfg) {
            return self.finish(data, u_nom, Path::Passthrough);
        }
        if data.d_star.is_nan() || data.d_star <= 0.0 {
            let u = clamp_to_box(u_nom, data.lo, data.hi);
            return self.finish(data, u, Path::Fallback(FallbackReason::NoDecreaseAvailable));
        }
        match self.solve_qp(data) {
            Ok((u, status)) => self.finish(data, u, Path::Qp(status)),
            Err(reason) => {
                let u = fallback(data, &self.cfg);
                self.finish(data, u, Path::Fallback(reason))
            }
        }
    }

    /// Halve `out.u` until the predicted hold keeps `V` non-increasing
    /// ([`FilterConfig::with_hold`]). Scaled inputs stay in the box: it is
    /// convex and contains 0.
    fn hold_check(
        &self,
        state: &Spherical,
        gains: &Gains,
        data: &QpData,
        out: Filtered,
        h: f64,
    ) -> Filtered {
        let mut scale = 1.0;
        for _ in 0..=HOLD_HALVINGS {
            let u = out.u.map(|x| x * scale);
            if hold_keeps_v(state, gains, u, h) {
                let mut o = self.finish(data, u, out.path);
                o.hold_scale = scale;
                return o;
            }
            scale *= 0.5;
        }
        let mut o = self.finish(data, [0.0; 3], out.path);
        o.hold_scale = 0.0;
        o
    }

    fn finish(&self, data: &QpData, u: [f64; 3], path: Path) -> Filtered {
        let au = dot(data.a, u);
        Filtered {
            hold_scale: 1.0,
            u,
            path,
            slack: (au + self.cfg.alpha * data.v).max(0.0),
            d_star: data.d_star,
            a_dot_u: au,
            v: data.v,
            a: data.a,
        }
    }

    fn solve_qp(&mut self, data: &QpData) -> Result<([f64; 3], SolverStatus), FallbackReason> {
        let ds = data.d_star;
        // Per-state variable scales T_i = min(S_i, d*/|a_i|): u_i = T_i w_i.
        // Each input's share of the normalised row a_i T_i / d* is then at most
        // 1 in magnitude, and at least one share is >= 1/3 (d* is a sum of
        // three terms |a_i| * extent_i), so the decay rows are well scaled even
        // when one a_i is many orders larger than the others.
        let mut t = [0.0; 3];
        let mut g = [0.0; 3];
        for i in 0..3 {
            let ai = data.a[i].abs();
            t[i] = if ai > 0.0 {
                self.scale[i].min(ds / ai)
            } else {
                self.scale[i]
            };
            g[i] = data.a[i] * t[i] / ds;
        }
        // Objective in w: 1/2 sum h_i T_i^2 (w_i - w_nom_i)^2 + 1/2 p sigma^2,
        // divided by the largest coefficient of P and q.
        let p_raw = [
            self.cfg.h[0] * t[0] * t[0],
            self.cfg.h[1] * t[1] * t[1],
            self.cfg.h[2] * t[2] * t[2],
            self.cfg.slack_penalty,
        ];
        // Soft row a.u/d* - sigma <= -beta with beta = alpha V / d*. On the box
        // a.u/d* >= -1, so sigma >= beta' = max(beta - 1, 0) at every feasible
        // point: substitute sigma = beta' + sigma' (objective gains the linear
        // term p beta' sigma', the row's right side becomes -min(beta, 1), and
        // sigma' >= 0 is implied). Far from the origin beta is huge (V grows
        // like tan^2 zeta, d* only like |a|), and the shift keeps every entry
        // of b of order one. `sigma' >= 0` need not be a row: if beta >= 1 the
        // soft row itself gives sigma' >= g.w + 1 >= 0 on the box; if beta < 1
        // (beta' = 0) the objective p sigma'^2/2 is smallest at 0 and a negative
        // sigma' only tightens the row, so the optimum has sigma' >= 0.
        let beta = self.cfg.alpha * data.v / ds;
        let hard_level = self.cfg.hard_level(ds, data.v);
        let beta_excess = (beta - 1.0).max(0.0);
        let q_raw = [
            -self.cfg.h[0] * t[0] * data.u_nom[0],
            -self.cfg.h[1] * t[1] * data.u_nom[1],
            -self.cfg.h[2] * t[2] * data.u_nom[2],
            self.cfg.slack_penalty * beta_excess,
        ];
        let c = p_raw
            .iter()
            .chain(&q_raw)
            .fold(0.0f64, |m, x| m.max(x.abs()));
        for i in 0..N_VAR {
            self.p_buf[i] = p_raw[i] / c;
            self.q_buf[i] = q_raw[i] / c;
        }
        for i in 0..3 {
            self.a_buf[4 * i + 2] = g[i];
            self.a_buf[4 * i + 3] = g[i];
        }
        self.a_buf[12] = -1.0;
        self.b_buf.copy_from_slice(&[
            data.hi[0] / t[0],
            -data.lo[0] / t[0],
            data.hi[1] / t[1],
            -data.lo[1] / t[1],
            data.hi[2] / t[2],
            -data.lo[2] / t[2],
            -beta.min(1.0),
            -self.cfg.kappa * hard_level / ds,
        ]);
        if !(self
            .p_buf
            .iter()
            .chain(&self.q_buf)
            .chain(&self.a_buf)
            .chain(&self.b_buf))
        .all(|x| x.is_finite())
        {
            return Err(FallbackReason::Verification);
        }
        self.solver
            .update_P(&self.p_buf)
            .and_then(|()| self.solver.update_q(&self.q_buf))
            .and_then(|()| self.solver.update_A(&self.a_buf))
            .and_then(|()| self.solver.update_b(&self.b_buf))
            .map_err(|_| FallbackReason::DataUpdate)?;
        self.solves += 1;
        self.solver.solve();
        let status = self.solver.solution.status;
        if !matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved) {
            return Err(FallbackReason::Status(status));
        }
        let sol = &self.solver.solution;
        let mut active = [false; N_CON];
        for i in 0..N_CON {
            active[i] = sol.z[i] > sol.s[i];
        }
        let scaled = ScaledQp {
            p: [self.p_buf[0], self.p_buf[1], self.p_buf[2], self.p_buf[3]],
            q: [self.q_buf[0], self.q_buf[1], self.q_buf[2], self.q_buf[3]],
            g,
            h: [
                self.b_buf[0],
                self.b_buf[1],
                self.b_buf[2],
                self.b_buf[3],
                self.b_buf[4],
                self.b_buf[5],
                self.b_buf[6],
                self.b_buf[7],
            ],
        };
        let polished = scaled.polish(&active);
        let x = polished.unwrap_or([sol.x[0], sol.x[1], sol.x[2], sol.x[3]]);
        let mut ipm_u = [0.0; 3];
        for i in 0..3 {
            ipm_u[i] = (sol.x[i] * t[i]).clamp(data.lo[i], data.hi[i]);
        }
        self.last = QpStats {
            iterations: sol.iterations,
            polished: polished.is_some(),
            ipm_u,
        };
        let mut u = [0.0; 3];
        for i in 0..3 {
            u[i] = (x[i] * t[i]).clamp(data.lo[i], data.hi[i]);
        }
        if u.iter().all(|x| x.is_finite()) && hard_ok(dot(data.a, u), hard_level, &self.cfg) {
            Ok((u, status))
        } else {
            Err(FallbackReason::Verification)
        }
    }
}
