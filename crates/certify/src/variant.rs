//! Controller variants shared by `nh3d simulate` and the certification:
//! the nominal law, the bounded CLF-QP redesign (`nh3d-saturate`) and the
//! naive clipped baseline.

use core::fmt;

use nh3d_generated::{
    closed_loop_field, closed_loop_jacobian, law, open_loop_field, Gains, LawError, Spherical,
};
use nh3d_saturate::{
    clipped, Bounds, FilterConfig, FilterError, FilterPath, HoldAction, SafetyFilter, Solver,
};
use nh3d_sim::{Jacobian, VectorField};
use serde::{Deserialize, Serialize};

/// `beta` of the hard row `a.u <= -kappa min(d*, beta V)` used by
/// [`Variant::saturated`] (finding 2 of nh3d-saturate). With `kappa = 0.5`,
/// `kappa beta = 0.25 <= 2c = 0.3` for the paper gains, so near the origin
/// the nominal law passes through. Measured against the form
/// (`hard_beta = None`) in the crate README.
pub const DEFAULT_HARD_BETA: f64 = 0.5;

/// Range-rate speed cap `|v| <= lambda rho` of [`Variant::saturated`]
/// (1/s; `FilterConfig::with_range_rate`). Measured (`nh3d certify --variant
/// saturated --samples 12`, 1 kHz hold): without it 2 of 12 trajectories have
/// V increase between samples (max 1.2e-3 relative: `v = v_max` at a range of
/// millimetres turns the bearings at hundreds of rad/s); with 2, 5 or 10
/// none does, and the convergence times move by less than 0.1 s.
pub const DEFAULT_RANGE_RATE: f64 = 10.0;

/// Absolute tolerance of the input-bound check (`u` may exceed a bound by at
/// most this much).
pub const INPUT_TOL: f64 = 1e-9;

/// The nominal closed loop (`closed_loop_field`) as an `nh3d_sim` field
/// that carries the generated analytic Jacobian (`closed_loop_jacobian`;
/// the field is autonomous, `df/dt = 0`): the implicit methods (`Rodas4`,
/// `Radau5`, the stiff part of `Auto` and `AutoRadau5`) then use it instead
/// of finite-difference field evaluations. The one home of this
/// field for every closed-loop run: `solve(NominalField::new(gains), ...)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NominalField {
    /// The law's gains.
    pub gains: Gains,
}

impl NominalField {
    /// The nominal closed loop with `gains`.
    pub fn new(gains: Gains) -> Self {
        Self { gains }
    }
}

impl VectorField<5> for NominalField {
    type Error = LawError;
    fn eval(&mut self, _t: f64, y: &[f64; 5]) -> Result<[f64; 5], LawError> {
        closed_loop_field(&Spherical::from_array(*y), &self.gains)
    }
    fn jacobian(&mut self, _t: f64, y: &[f64; 5]) -> Option<Result<Jacobian<5>, LawError>> {
        Some(
            closed_loop_jacobian(&Spherical::from_array(*y), &self.gains).map(Jacobian::autonomous),
        )
    }
}

/// A controller variant: how `u = (v, q, r~)` is computed from the spherical state.
///
/// The plant of `Saturated` and `Clipped` is the open-loop spherical field
/// (`nh3d_generated::open_loop_field`) with that `u`: by default run as
/// flown, a sampled-data loop with the input held between samples
/// ([`Variant::for_sampled_data`]); in continuous time (the input recomputed
/// at every field evaluation) only when asked for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Variant {
    /// The law of Theorem 1, unbounded (`closed_loop_field`).
    Nominal,
    /// The CLF-QP safety filter of nh3d-saturate around the nominal law.
    Saturated {
        /// Input box.
        bounds: Bounds,
        /// QP parameters.
        config: FilterConfig,
    },
    /// The nominal inputs clamped componentwise to the box (naive baseline).
    Clipped {
        /// Input box.
        bounds: Bounds,
    },
}

impl Variant {
    /// The saturated variant with the default filter (`FilterConfig::DEFAULT`
    /// with `alpha` replaced if given, hard row with [`DEFAULT_HARD_BETA`],
    /// range-rate cap [`DEFAULT_RANGE_RATE`]).
    ///
    /// # Errors
    /// The filter's configuration error (an invalid `alpha`).
    pub fn saturated(
        bounds: Bounds,
        alpha: Option<f64>,
    ) -> Result<Variant, nh3d_saturate::ConfigError> {
        let d = FilterConfig::DEFAULT;
        let config = FilterConfig::new(
            alpha.unwrap_or(d.alpha()),
            d.kappa(),
            d.h(),
            d.slack_penalty(),
            d.max_iter(),
        )?
        .with_hard_beta(Some(DEFAULT_HARD_BETA))?
        .with_range_rate(Some(DEFAULT_RANGE_RATE))?;
        Ok(Variant::Saturated { bounds, config })
    }

    /// The form of the variant run as a sampled-data loop at `rate_hz`:
    /// - the held `r~` must satisfy `|r~ cos theta(t)| <= r_max` for every
    ///   pitch the vehicle passes through during the hold, which
    ///   `|r~| <= r_max` guarantees: the bounds' `r_tilde_max` becomes
    ///   `min(r_tilde_max, r_max)` (in continuous time the filter may use
    ///   `|r~| <= r_max / |cos theta|`);
    /// - the saturated filter gets the hold check for the period `1/rate_hz`
    ///   ([`Variant::with_hold`], `FilterConfig::with_hold`): the input is
    ///   halved until the predicted hold keeps `V` non-increasing.
    ///
    /// The nominal law is returned unchanged; so is a variant whose rate is
    /// not finite and positive.
    #[must_use]
    pub fn for_sampled_data(&self, rate_hz: f64) -> Variant {
        let hold = |b: &Bounds| {
            let rt = b.r_tilde_max().map_or(b.r_max(), |rt| rt.min(b.r_max()));
            Bounds::new(b.v_min(), b.v_max(), b.q_max(), b.r_max(), Some(rt)).unwrap_or(*b)
        };
        let period = 1.0 / rate_hz;
        if !(period.is_finite() && period > 0.0) {
            return *self;
        }
        match self {
            Variant::Nominal => Variant::Nominal,
            Variant::Saturated { bounds, config } => Variant::Saturated {
                bounds: hold(bounds),
                config: config.with_hold(Some(period)).unwrap_or(*config),
            },
            Variant::Clipped { bounds } => Variant::Clipped {
                bounds: hold(bounds),
            },
        }
    }

    /// The saturated variant with the filter's hold check for a sampled loop
    /// of period `period` s (`FilterConfig::with_hold`); other variants and
    /// `None` unchanged in kind.
    ///
    /// # Errors
    /// [`nh3d_saturate::ConfigError::Hold`] for a non-positive period.
    pub fn with_hold(&self, period: Option<f64>) -> Result<Variant, nh3d_saturate::ConfigError> {
        match self {
            Variant::Saturated { bounds, config } => Ok(Variant::Saturated {
                bounds: *bounds,
                config: config.with_hold(period)?,
            }),
            other => Ok(*other),
        }
    }

    /// `"nominal"`, `"saturated"` or `"clipped"`.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Variant::Nominal => "nominal",
            Variant::Saturated { .. } => "saturated",
            Variant::Clipped { .. } => "clipped",
        }
    }

    /// The input box (`None` for the nominal law).
    #[must_use]
    pub fn bounds(&self) -> Option<&Bounds> {
        match self {
            Variant::Nominal => None,
            Variant::Saturated { bounds, .. } | Variant::Clipped { bounds } => Some(bounds),
        }
    }

    /// A serialisable description.
    #[must_use]
    pub fn info(&self) -> VariantInfo {
        let b = self.bounds();
        let cfg = match self {
            Variant::Saturated { config, .. } => Some(config),
            _ => None,
        };
        VariantInfo {
            name: self.name().to_owned(),
            v_min: b.map(Bounds::v_min),
            v_max: b.map(Bounds::v_max),
            q_max: b.map(Bounds::q_max),
            r_max: b.map(Bounds::r_max),
            r_tilde_max: b.and_then(Bounds::r_tilde_max),
            alpha: cfg.map(FilterConfig::alpha),
            kappa: cfg.map(FilterConfig::kappa),
            hard_beta: cfg.and_then(FilterConfig::hard_beta),
            range_rate: cfg.and_then(FilterConfig::range_rate),
            hold_period: cfg.and_then(FilterConfig::hold),
            solver: cfg.map(|c| c.solver().name().to_owned()),
        }
    }
}

/// Serialisable description of a [`Variant`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VariantInfo {
    /// `"nominal"`, `"saturated"` or `"clipped"`.
    pub name: String,
    /// Minimum surge speed.
    pub v_min: Option<f64>,
    /// Maximum surge speed.
    pub v_max: Option<f64>,
    /// Pitch-rate limit.
    pub q_max: Option<f64>,
    /// Physical yaw-rate limit (`|r~ cos theta|`).
    pub r_max: Option<f64>,
    /// Optional limit on `r~`.
    pub r_tilde_max: Option<f64>,
    /// Soft decay rate of the QP.
    pub alpha: Option<f64>,
    /// Hard fraction of the QP.
    pub kappa: Option<f64>,
    /// `beta` of the hard row `-kappa min(d*, beta V)` (`None`: `-kappa d*`).
    pub hard_beta: Option<f64>,
    /// `lambda` of the range-rate speed cap `|v| <= lambda rho`, if any.
    #[serde(default)]
    pub range_rate: Option<f64>,
    /// Hold-check period in seconds (the saturated variant flown as a
    /// sampled loop, `FilterConfig::with_hold`), if any.
    #[serde(default)]
    pub hold_period: Option<f64>,
    /// QP solver of the saturated variant: `exact`, `clarabel` or
    /// `cross-check` (`nh3d_saturate::Solver`).
    #[serde(default)]
    pub solver: Option<String>,
}

/// How often each code path produced the input (over every controller
/// evaluation: field evaluations and step-end checks).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PathCounts {
    /// Nominal law returned unchanged (nominal variant, or filter passthrough).
    pub passthrough: u64,
    /// QP answer (exact solver or Clarabel, `VariantInfo::solver`).
    pub qp: u64,
    /// Closed-form fallback of the filter.
    pub fallback: u64,
    /// Clipped nominal inputs (clipped variant).
    pub clipped: u64,
    /// Evaluations whose input the sampled-data hold check scaled down
    /// (saturated variant run as a sampled loop; counted on top of the path).
    #[serde(default)]
    pub hold_scaled: u64,
    /// Of those, evaluations where it found no scale that keeps V from rising
    /// and held the vehicle still (`u = 0`). The kinematics are driftless, so
    /// a run can stay there: such a trajectory ends not converged, and this
    /// count says why.
    #[serde(default)]
    pub hold_stopped: u64,
    /// Evaluations where no halving of the answer passed the hold check and
    /// the stall repair held the scaled steepest vertex instead
    /// (`nh3d_onboard::hold`); counted in `hold_scaled` too.
    #[serde(default)]
    pub hold_repaired: u64,
    /// QPs answered by both solvers (`--solver cross-check`).
    #[serde(default)]
    pub cross_checked: u64,
    /// Their largest disagreement, `max_i |u_exact - u_clarabel| / box width`.
    #[serde(default)]
    pub cross_max_disagreement: f64,
    /// The largest on QPs where Clarabel's answer was polished (both answers
    /// KKT-checked; `nh3d_saturate::CrossCheck`).
    #[serde(default)]
    pub cross_max_disagreement_polished: f64,
    /// QPs where Clarabel's interior-point answer was used unpolished.
    #[serde(default)]
    pub cross_unpolished: u64,
    /// The largest disagreement on those (Clarabel's error: the exact answer
    /// is KKT-certified).
    #[serde(default)]
    pub cross_max_disagreement_unpolished: f64,
    /// QPs where one solver answered and the other fell back.
    #[serde(default)]
    pub cross_path_mismatches: u64,
}

impl core::ops::Add for PathCounts {
    type Output = PathCounts;

    /// Componentwise sum (maximum for the cross-check disagreements).
    fn add(self, o: PathCounts) -> PathCounts {
        PathCounts {
            passthrough: self.passthrough + o.passthrough,
            qp: self.qp + o.qp,
            fallback: self.fallback + o.fallback,
            clipped: self.clipped + o.clipped,
            hold_scaled: self.hold_scaled + o.hold_scaled,
            hold_stopped: self.hold_stopped + o.hold_stopped,
            hold_repaired: self.hold_repaired + o.hold_repaired,
            cross_checked: self.cross_checked + o.cross_checked,
            cross_max_disagreement: self.cross_max_disagreement.max(o.cross_max_disagreement),
            cross_max_disagreement_polished: self
                .cross_max_disagreement_polished
                .max(o.cross_max_disagreement_polished),
            cross_unpolished: self.cross_unpolished + o.cross_unpolished,
            cross_max_disagreement_unpolished: self
                .cross_max_disagreement_unpolished
                .max(o.cross_max_disagreement_unpolished),
            cross_path_mismatches: self.cross_path_mismatches + o.cross_path_mismatches,
        }
    }
}

/// Why a controller evaluation failed (a typed failure, never a NaN).
#[derive(Clone, Debug, PartialEq)]
pub enum ControlError {
    /// The generated law refused the state (outside D, non-finite output, ...).
    Law(LawError),
    /// `rho <= 0` for a bounded variant: the open-loop field has `v / rho`.
    RhoNotPositive {
        /// The rejected distance.
        rho: f64,
    },
    /// The safety filter failed (solver setup, non-finite nominal input).
    Filter(String),
}

impl ControlError {
    /// Stable reason: `law:<kind>`, `rho-not-positive` or `filter`.
    #[must_use]
    pub fn kind(&self) -> String {
        match self {
            ControlError::Law(e) => format!("law:{}", e.kind()),
            ControlError::RhoNotPositive { .. } => "rho-not-positive".to_owned(),
            ControlError::Filter(_) => "filter".to_owned(),
        }
    }
}

impl fmt::Display for ControlError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ControlError::Law(e) => write!(f, "law: {e}"),
            ControlError::RhoNotPositive { rho } => write!(
                f,
                "rho = {rho} <= 0: the open-loop field (v / rho) is undefined at the target"
            ),
            ControlError::Filter(m) => write!(f, "safety filter: {m}"),
        }
    }
}

impl std::error::Error for ControlError {}

impl From<LawError> for ControlError {
    fn from(e: LawError) -> Self {
        ControlError::Law(e)
    }
}

impl From<FilterError> for ControlError {
    fn from(e: FilterError) -> Self {
        match e {
            FilterError::Law(l) => ControlError::Law(l),
            other => ControlError::Filter(other.to_string()),
        }
    }
}

/// A [`Variant`] ready to run: owns the safety filter (built once, reused
/// for every evaluation along a trajectory) and counts the paths.
pub struct Controller {
    variant: Variant,
    filter: Option<SafetyFilter>,
    /// Path counts so far.
    pub counts: PathCounts,
}

impl fmt::Debug for Controller {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Controller")
            .field("variant", &self.variant)
            .field("counts", &self.counts)
            .finish_non_exhaustive()
    }
}

impl Controller {
    /// Builds the controller (and the Clarabel solver for `Saturated`).
    ///
    /// # Errors
    /// [`ControlError::Filter`] if the solver cannot be built.
    pub fn new(variant: &Variant) -> Result<Controller, ControlError> {
        let filter = match variant {
            Variant::Saturated { bounds, config } => Some(SafetyFilter::new(*bounds, *config)?),
            _ => None,
        };
        Ok(Controller {
            variant: *variant,
            filter,
            counts: PathCounts::default(),
        })
    }

    /// The variant.
    #[must_use]
    pub fn variant(&self) -> &Variant {
        &self.variant
    }

    /// `u = [v, q, r~]` at `state`.
    ///
    /// # Errors
    /// The law's error; [`ControlError::RhoNotPositive`] for a bounded
    /// variant at `rho <= 0`; the filter's error.
    pub fn input(&mut self, state: &Spherical, g: &Gains) -> Result<[f64; 3], ControlError> {
        if !matches!(self.variant, Variant::Nominal)
            && state.rho.partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater)
        {
            return Err(ControlError::RhoNotPositive { rho: state.rho });
        }
        match (&self.variant, &mut self.filter) {
            (Variant::Saturated { .. }, Some(f)) => {
                let out = f.filter(state, g)?;
                match out.path {
                    FilterPath::Passthrough => self.counts.passthrough += 1,
                    FilterPath::Qp(_) => self.counts.qp += 1,
                    FilterPath::Fallback(_) => self.counts.fallback += 1,
                }
                if out.hold == HoldAction::Steepest {
                    self.counts.hold_repaired += 1;
                }
                if f.config().solver() == Solver::CrossCheck {
                    let c = f.cross_check();
                    self.counts.cross_checked = c.qps;
                    self.counts.cross_max_disagreement = c.max_disagreement;
                    self.counts.cross_max_disagreement_polished = c.max_disagreement_polished;
                    self.counts.cross_unpolished = c.unpolished;
                    self.counts.cross_max_disagreement_unpolished = c.max_disagreement_unpolished;
                    self.counts.cross_path_mismatches = c.path_mismatches;
                }
                if out.hold_scale < 1.0 {
                    self.counts.hold_scaled += 1;
                }
                if out.hold_scale == 0.0 {
                    self.counts.hold_stopped += 1;
                }
                Ok(out.u)
            }
            (Variant::Clipped { bounds }, _) => {
                let n = law(state, g)?;
                self.counts.clipped += 1;
                Ok(clipped([n.v, n.q, n.r_tilde], bounds, state.theta))
            }
            _ => {
                let n = law(state, g)?;
                self.counts.passthrough += 1;
                Ok([n.v, n.q, n.r_tilde])
            }
        }
    }

    /// The closed-loop field at `state`: `closed_loop_field` for the
    /// nominal law, `open_loop_field(state, input(state))` otherwise.
    ///
    /// # Errors
    /// As [`Controller::input`]; the open-loop field's error.
    pub fn field(&mut self, state: &Spherical, g: &Gains) -> Result<[f64; 5], ControlError> {
        if matches!(self.variant, Variant::Nominal) {
            return Ok(closed_loop_field(state, g)?);
        }
        let u = self.input(state, g)?;
        Ok(open_loop_field(state, u)?)
    }
}

/// The runner closes the loop with a [`Controller`]: smooth (hence
/// `Method::AutoRadau5` in continuous time) for the nominal law only; a trial stage
/// outside D (`|zeta| >= pi/2`, `rho < 0`, and `rho <= 0` where the bounded
/// variants' open-loop field has `v / rho`) is an overshoot of the trial step,
/// rejected rather than stopped on.
impl nh3d_loop::Control for Controller {
    type Error = ControlError;

    fn input(&mut self, state: &Spherical, g: &Gains) -> Result<[f64; 3], ControlError> {
        Controller::input(self, state, g)
    }

    fn field(&mut self, state: &Spherical, g: &Gains) -> Result<[f64; 5], ControlError> {
        Controller::field(self, state, g)
    }

    fn is_smooth(&self) -> bool {
        matches!(self.variant, Variant::Nominal)
    }

    fn jacobian(
        &mut self,
        state: &Spherical,
        g: &Gains,
    ) -> Option<Result<[[f64; 5]; 5], ControlError>> {
        matches!(self.variant, Variant::Nominal)
            .then(|| closed_loop_jacobian(state, g).map_err(ControlError::Law))
    }

    fn rejects_stage(error: &ControlError) -> bool {
        matches!(
            error,
            ControlError::Law(LawError::OutsideDomain { .. } | LawError::NegativeRange { .. })
                | ControlError::RhoNotPositive { .. }
        )
    }
}

#[cfg(test)]
mod nominal_field_tests {
    use super::*;
    use nh3d_sim::{fallible, solve, Grid, Method, Options};

    #[test]
    fn nominal_field_is_the_generated_field_and_jacobian() {
        let g = Gains::PAPER;
        let y = [1.0, 0.7, -0.4, 100f64.atan(), 0.3];
        let s = Spherical::from_array(y);
        let mut f = NominalField::new(g);
        assert_eq!(f.eval(0.0, &y).unwrap(), closed_loop_field(&s, &g).unwrap());
        let j = f.jacobian(3.0, &y).unwrap().unwrap();
        assert_eq!(j.dy, closed_loop_jacobian(&s, &g).unwrap());
        assert_eq!(j.dt, [0.0; 5]);
        let bad = [1.0, 0.7, -0.4, 1.6, 0.3];
        assert!(matches!(
            f.jacobian(0.0, &bad),
            Some(Err(LawError::OutsideDomain { .. }))
        ));
    }

    #[test]
    fn nominal_field_same_trajectory_as_finite_differences_with_fewer_evaluations() {
        let g = Gains::PAPER;
        let y0 = [1.0, 0.7, -0.4, 100f64.atan(), 0.3];
        let opts = Options {
            method: Method::Auto,
            max_steps: 200_000,
            ..Options::with_tolerances(1e-9, 1e-12)
        };
        let grid = Grid::new(0.0, 5.0, 5.0).unwrap();
        let fd = fallible(|_t, y: &[f64; 5]| closed_loop_field(&Spherical::from_array(*y), &g));
        let a = solve(fd, y0, grid, &opts, &mut []).unwrap();
        let b = solve(NominalField::new(g), y0, grid, &opts, &mut []).unwrap();
        let (ya, yb) = (a.last().1, b.last().1);
        for i in 0..5 {
            assert!(
                (ya[i] - yb[i]).abs() <= 1e-7 * (1.0 + ya[i].abs()),
                "{ya:?} vs {yb:?}"
            );
        }
        assert_eq!(a.stats.analytic_jacobian_evals, 0);
        assert!(b.stats.analytic_jacobian_evals > 0);
        assert!(b.stats.field_evals < a.stats.field_evals);
    }
}
