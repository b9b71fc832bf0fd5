//! The filter's configuration: the on-board parameters
//! ([`nh3d_onboard::FilterConfig`], validated there), Clarabel's iteration
//! limit and the choice of QP solver.

use core::fmt;
use core::str::FromStr;

use nh3d_onboard::ConfigError as OnboardConfigError;

/// Which solver answers the filter's QP.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Solver {
    /// The exact active-set solver of nh3d-onboard (KKT-certified, warm
    /// started, no_std): what the vehicle runs. The default.
    #[default]
    Exact,
    /// Clarabel (interior point) with the polish ([`crate::Polish`]): the
    /// solver of record, independent of the exact solver.
    Clarabel,
    /// Both on every QP; the answer is Clarabel's, the largest disagreement
    /// is recorded ([`crate::SafetyFilter::cross_check`]).
    CrossCheck,
}

impl Solver {
    /// Every solver, in CLI order.
    pub const ALL: [Solver; 3] = [Solver::Exact, Solver::Clarabel, Solver::CrossCheck];

    /// The CLI / TOML name: `exact`, `clarabel`, `cross-check`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Solver::Exact => "exact",
            Solver::Clarabel => "clarabel",
            Solver::CrossCheck => "cross-check",
        }
    }
}

impl fmt::Display for Solver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// An unknown solver name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownSolver(pub String);

impl fmt::Display for UnknownSolver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown QP solver `{}` (expected exact, clarabel or cross-check)",
            self.0
        )
    }
}

impl std::error::Error for UnknownSolver {}

impl FromStr for Solver {
    type Err = UnknownSolver;
    fn from_str(s: &str) -> Result<Solver, UnknownSolver> {
        Solver::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| UnknownSolver(s.to_string()))
    }
}

/// Why a [`FilterConfig`] constructor refused its arguments (the on-board
/// parameters' errors, [`nh3d_onboard::ConfigError`], and `max_iter`).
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

impl From<OnboardConfigError> for ConfigError {
    fn from(e: OnboardConfigError) -> Self {
        match e {
            OnboardConfigError::Alpha(x) => ConfigError::Alpha(x),
            OnboardConfigError::Kappa(x) => ConfigError::Kappa(x),
            OnboardConfigError::Weight { index, value } => ConfigError::Weight { index, value },
            OnboardConfigError::SlackPenalty(x) => ConfigError::SlackPenalty(x),
            OnboardConfigError::HardBeta(x) => ConfigError::HardBeta(x),
            OnboardConfigError::RangeRate(x) => ConfigError::RangeRate(x),
            OnboardConfigError::Hold(x) => ConfigError::Hold(x),
        }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let onboard = match *self {
            ConfigError::MaxIter => return write!(f, "max_iter must be > 0"),
            ConfigError::Alpha(x) => OnboardConfigError::Alpha(x),
            ConfigError::Kappa(x) => OnboardConfigError::Kappa(x),
            ConfigError::Weight { index, value } => OnboardConfigError::Weight { index, value },
            ConfigError::SlackPenalty(x) => OnboardConfigError::SlackPenalty(x),
            ConfigError::HardBeta(x) => OnboardConfigError::HardBeta(x),
            ConfigError::RangeRate(x) => OnboardConfigError::RangeRate(x),
            ConfigError::Hold(x) => OnboardConfigError::Hold(x),
        };
        onboard.fmt(f)
    }
}

impl std::error::Error for ConfigError {}

/// Parameters of the QP (the on-board ones, [`FilterConfig::onboard`]: soft
/// decay rate `alpha`, hard fraction `kappa`, weights `h`, slack penalty, hard
/// row form, range-rate cap, hold check), Clarabel's iteration limit and the
/// [`Solver`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterConfig {
    onboard: nh3d_onboard::FilterConfig,
    max_iter: u32,
    solver: Solver,
}

impl FilterConfig {
    /// [`nh3d_onboard::FilterConfig::DEFAULT`] (`alpha = 0.1`, `kappa = 0.5`,
    /// `h = [1, 1, 1]`, `slack_penalty = 100`, hard row `a.u <= -kappa d*`),
    /// `max_iter = 50`, [`Solver::Exact`].
    pub const DEFAULT: FilterConfig = FilterConfig {
        onboard: nh3d_onboard::FilterConfig::DEFAULT,
        max_iter: 50,
        solver: Solver::Exact,
    };

    /// Validated configuration ([`Solver::Exact`]).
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
        let onboard = nh3d_onboard::FilterConfig::new(alpha, kappa, h, slack_penalty)?;
        if max_iter == 0 {
            return Err(ConfigError::MaxIter);
        }
        Ok(FilterConfig {
            onboard,
            max_iter,
            solver: Solver::Exact,
        })
    }

    /// The same configuration answered by `solver`.
    #[must_use]
    pub fn with_solver(self, solver: Solver) -> FilterConfig {
        FilterConfig { solver, ..self }
    }

    /// The QP solver.
    #[must_use]
    pub fn solver(&self) -> Solver {
        self.solver
    }

    /// The on-board parameters (everything but `max_iter` and the solver).
    #[must_use]
    pub fn onboard(&self) -> &nh3d_onboard::FilterConfig {
        &self.onboard
    }

    fn map(
        self,
        f: impl FnOnce(
            nh3d_onboard::FilterConfig,
        ) -> Result<nh3d_onboard::FilterConfig, OnboardConfigError>,
    ) -> Result<FilterConfig, ConfigError> {
        Ok(FilterConfig {
            onboard: f(self.onboard)?,
            ..self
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
        self.map(|c| c.with_hard_beta(beta))
    }

    /// The same configuration with the range-rate speed cap
    /// `|v| <= lambda rho` (`Some(lambda)`, `lambda > 0`, in 1/s) on top of the
    /// box, or none (`None`, the form). See the crate docs, finding 4.
    ///
    /// # Errors
    ///
    /// [`ConfigError::RangeRate`] if `lambda` is not finite and `> 0`.
    pub fn with_range_rate(self, lambda: Option<f64>) -> Result<FilterConfig, ConfigError> {
        self.map(|c| c.with_range_rate(lambda))
    }

    /// The same configuration for a sampled-data loop that holds each input
    /// for `period` seconds (`Some`), or continuous use (`None`). With a
    /// period, the filter predicts the hold and scales the input until `V` is
    /// non-increasing along it ([`nh3d_onboard::hold`]; crate docs, finding 5).
    ///
    /// # Errors
    ///
    /// [`ConfigError::Hold`] if `period` is not finite and `> 0`.
    pub fn with_hold(self, period: Option<f64>) -> Result<FilterConfig, ConfigError> {
        self.map(|c| c.with_hold(period))
    }

    /// The same configuration with the hold check's prediction
    /// ([`nh3d_onboard::HoldPrediction`]: the exact flow by default, RK4 the
    /// earlier one, kept for the bench and the tests).
    #[must_use]
    pub fn with_hold_prediction(self, p: nh3d_onboard::HoldPrediction) -> FilterConfig {
        FilterConfig {
            onboard: self.onboard.with_hold_prediction(p),
            ..self
        }
    }

    /// The hold period of the sampled-data check, if any.
    #[must_use]
    pub fn hold(&self) -> Option<f64> {
        self.onboard.hold()
    }

    /// `lambda` of the range-rate speed cap `|v| <= lambda rho`, if any.
    #[must_use]
    pub fn range_rate(&self) -> Option<f64> {
        self.onboard.range_rate()
    }

    /// `beta` of the hard row `a.u <= -kappa min(d*, beta V)`; `None` for
    /// the issue's `a.u <= -kappa d*`.
    #[must_use]
    pub fn hard_beta(&self) -> Option<f64> {
        self.onboard.hard_beta()
    }

    /// The level `L` of the hard row ([`nh3d_onboard::FilterConfig::hard_level`]).
    #[must_use]
    pub fn hard_level(&self, d_star: f64, v: f64) -> f64 {
        self.onboard.hard_level(d_star, v)
    }

    /// Soft decay rate.
    #[must_use]
    pub fn alpha(&self) -> f64 {
        self.onboard.alpha()
    }
    /// Fraction of the best achievable decrease that is enforced.
    #[must_use]
    pub fn kappa(&self) -> f64 {
        self.onboard.kappa()
    }
    /// Diagonal input weights.
    #[must_use]
    pub fn h(&self) -> [f64; 3] {
        self.onboard.h()
    }
    /// Penalty `p` on the normalised slack (objective term `p sigma^2 / 2`).
    #[must_use]
    pub fn slack_penalty(&self) -> f64 {
        self.onboard.slack_penalty()
    }
    /// Interior-point iteration limit (Clarabel).
    #[must_use]
    pub fn max_iter(&self) -> u32 {
        self.max_iter
    }
}
