//! The filter's parameters, validated.

use core::fmt;

use crate::hold::HoldPrediction;

/// Why a [`FilterConfig`] constructor refused its arguments.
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
            ConfigError::Alpha(x) => write!(f, "alpha = {x:?} must be finite and >= 0"),
            ConfigError::Kappa(x) => write!(f, "kappa = {x:?} must satisfy 0 < kappa < 1"),
            ConfigError::Weight { index, value } => {
                write!(f, "weight h[{index}] = {value:?} must be finite and > 0")
            }
            ConfigError::SlackPenalty(x) => {
                write!(f, "slack_penalty = {x:?} must be finite and > 0")
            }
            ConfigError::HardBeta(x) => write!(f, "hard_beta = {x:?} must be finite and > 0"),
            ConfigError::RangeRate(x) => write!(f, "range_rate = {x:?} must be finite and > 0"),
            ConfigError::Hold(x) => write!(f, "hold = {x:?} s must be finite and > 0"),
        }
    }
}

impl core::error::Error for ConfigError {}

/// Parameters of the QP: soft decay rate `alpha`, hard fraction `kappa`,
/// diagonal input weights `h = [h_v, h_q, h_r~]`, slack penalty, the form of
/// the hard row (`hard_beta`), the range-rate speed cap and the sampled-data
/// hold check. Only the constructors build one, so it is always valid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilterConfig {
    alpha: f64,
    kappa: f64,
    h: [f64; 3],
    slack_penalty: f64,
    hard_beta: Option<f64>,
    range_rate: Option<f64>,
    hold: Option<f64>,
    hold_prediction: HoldPrediction,
}

impl FilterConfig {
    /// `alpha = 0.1`, `kappa = 0.5`, `h = [1, 1, 1]`, `slack_penalty = 100`,
    /// hard row `a.u <= -kappa d*` (`hard_beta = None`), no range-rate cap,
    /// no hold check.
    pub const DEFAULT: FilterConfig = FilterConfig {
        alpha: 0.1,
        kappa: 0.5,
        h: [1.0, 1.0, 1.0],
        slack_penalty: 100.0,
        hard_beta: None,
        range_rate: None,
        hold: None,
        hold_prediction: HoldPrediction::ExactFlow,
    };

    /// Validated configuration.
    ///
    /// # Errors
    ///
    /// [`ConfigError`] naming the offending parameter.
    #[cfg_attr(feature = "no-panic", no_panic::no_panic)]
    pub fn new(
        alpha: f64,
        kappa: f64,
        h: [f64; 3],
        slack_penalty: f64,
    ) -> Result<FilterConfig, ConfigError> {
        if !(alpha.is_finite() && alpha >= 0.0) {
            return Err(ConfigError::Alpha(alpha));
        }
        if !(kappa > 0.0 && kappa < 1.0) {
            return Err(ConfigError::Kappa(kappa));
        }
        for (index, value) in [(0, h[0]), (1, h[1]), (2, h[2])] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError::Weight { index, value });
            }
        }
        if !(slack_penalty.is_finite() && slack_penalty > 0.0) {
            return Err(ConfigError::SlackPenalty(slack_penalty));
        }
        Ok(FilterConfig {
            alpha,
            kappa,
            h,
            slack_penalty,
            hard_beta: None,
            range_rate: None,
            hold: None,
            hold_prediction: HoldPrediction::ExactFlow,
        })
    }

    /// The same configuration with the hard row
    /// `a.u <= -kappa min(d*, beta V)` (`Some(beta)`, `beta > 0`) or
    /// `a.u <= -kappa d*` (`None`); nh3d-saturate's docs, finding 2.
    ///
    /// # Errors
    ///
    /// [`ConfigError::HardBeta`] if `beta` is not finite and `> 0`.
    pub fn with_hard_beta(self, beta: Option<f64>) -> Result<FilterConfig, ConfigError> {
        positive(beta, ConfigError::HardBeta)?;
        Ok(FilterConfig {
            hard_beta: beta,
            ..self
        })
    }

    /// The same configuration with the range-rate speed cap
    /// `|v| <= lambda rho` (`Some(lambda)`, 1/s) or none; nh3d-saturate's
    /// docs, finding 4.
    ///
    /// # Errors
    ///
    /// [`ConfigError::RangeRate`] if `lambda` is not finite and `> 0`.
    pub fn with_range_rate(self, lambda: Option<f64>) -> Result<FilterConfig, ConfigError> {
        positive(lambda, ConfigError::RangeRate)?;
        Ok(FilterConfig {
            range_rate: lambda,
            ..self
        })
    }

    /// The same configuration for a sampled-data loop that holds each input
    /// for `period` seconds (`Some`: the hold check of [`crate::hold`]), or
    /// continuous use (`None`).
    ///
    /// # Errors
    ///
    /// [`ConfigError::Hold`] if `period` is not finite and `> 0`.
    pub fn with_hold(self, period: Option<f64>) -> Result<FilterConfig, ConfigError> {
        positive(period, ConfigError::Hold)?;
        Ok(FilterConfig {
            hold: period,
            ..self
        })
    }

    /// The same configuration with the hold check's prediction `p`
    /// (default [`HoldPrediction::ExactFlow`]; [`HoldPrediction::Rk4`] is the
    /// earlier prediction, kept for the bench and the tests).
    #[must_use]
    pub fn with_hold_prediction(self, p: HoldPrediction) -> FilterConfig {
        FilterConfig {
            hold_prediction: p,
            ..self
        }
    }

    /// How the hold check predicts the hold.
    #[must_use]
    pub fn hold_prediction(&self) -> HoldPrediction {
        self.hold_prediction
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
    /// `a.u <= -kappa d*`.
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
}

fn positive(x: Option<f64>, err: fn(f64) -> ConfigError) -> Result<(), ConfigError> {
    match x {
        Some(v) if !(v.is_finite() && v > 0.0) => Err(err(v)),
        _ => Ok(()),
    }
}
