//! One trajectory: its record, and the closed loop that integrates it
//! through the one runner, nh3d-loop (continuous time for the nominal law,
//! a sampled-data loop for the bounded variants as flown).

use core::cell::RefCell;
use core::fmt;

use nh3d_generated::{Gains, LawError, Spherical};
use nh3d_loop::{End, Flow, Level, Plant, Policy, Spec, StepEnd, Timing, Watch};
use nh3d_sim::{SimError, Stats, MAX_GRID_POINTS};
use serde::{Deserialize, Serialize};

use super::metric_d;
use super::monitor::Monitor;
use crate::config::Config;
use crate::sampling::{Sample, Stratum};
use crate::variant::{ControlError, Controller, PathCounts};

/// Outcome of one sampled trajectory and every quantity the checks measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleRecord {
    /// Sample index.
    pub index: usize,
    /// Stratum.
    pub stratum: Stratum,
    /// Initial state `[rho, delta, gamma, zeta, theta]`.
    pub ic: [f64; 5],
    /// Gains used.
    pub gains: [f64; 5],
    /// Rate used by the checks (`rate_c(gains) * rate_scale`).
    pub c: f64,
    /// `V(0)`.
    pub v0: f64,
    /// `|Theta(0)|_D`.
    pub theta0_d: f64,
    /// `|tan zeta_0|`.
    pub tan_zeta0: f64,
    /// `None` if the integration reached its end (or the stop level);
    /// otherwise the failure (step underflow, non-finite state, law error).
    pub failure: Option<Failure>,
    /// Max over checked times of `V(t) / (V(0) e^{-2ct})`.
    pub max_bound_ratio: f64,
    /// Where that max was attained.
    pub t_max_bound_ratio: f64,
    /// First checked time with ratio `> 1 + bound_tol`, and the ratio there.
    pub bound_violation: Option<(f64, f64)>,
    /// Max over checked times of `|Theta(t)|_D / (|Theta(0)|_D e^{-ct})` (the K of eq. ges_bound).
    pub max_k: f64,
    /// Where that max was attained.
    pub t_max_k: f64,
    /// Max `|zeta(t)|` over checked times.
    pub max_abs_zeta: f64,
    /// First checked time with `|zeta| >= pi/2` (or where V / the law refused the state as outside D).
    pub zeta_violation: Option<f64>,
    /// First time `V(t) <= settle_ratio * V(0)` (event located on the dense output).
    pub t_settle: Option<f64>,
    /// Time of the stop event `V(t) <= v_stop * V(0)`, if reached before `t_end`.
    pub t_stop: Option<f64>,
    /// Last time reached.
    pub t_final: f64,
    /// Horizon of this trajectory: `t_end`, or for the bounded variants
    /// [`bounded_horizon`](super::bounded_horizon) (longer for far starts).
    #[serde(default)]
    pub t_end: f64,
    /// `V(t_final) / V(0)`.
    pub final_ratio: f64,
    /// No failure, and the stop level was reached or `V(t_end)/V(0) <= e^{-2c t_end} (1 + bound_tol)`.
    pub converged: bool,
    /// Max `|v|` (surge) at the checked step ends.
    pub peak_v: f64,
    /// Max `|q|` (pitch rate).
    pub peak_q: f64,
    /// Max `|r|` (yaw rate).
    pub peak_r: f64,
    /// Number of states checked (step ends plus output samples).
    pub checks: u64,
    /// Field evaluations of the integrator (plant evaluations in a sampled
    /// loop), including those of the finite-difference Jacobians; for a
    /// failed run the count up to the failure.
    pub field_evals: u64,
    /// Jacobians of the field (the implicit methods; 0 for the explicit ones).
    #[serde(default)]
    pub jacobian_evals: u64,
    /// LU factorisations of the implicit methods' iteration matrices.
    #[serde(default)]
    pub lu_decompositions: u64,
    /// Accepted steps.
    pub accepted_steps: u64,
    /// Rejected steps.
    pub rejected_steps: u64,
    /// Step ends at which an input exceeded the box by more than
    /// [`INPUT_TOL`](crate::INPUT_TOL) (bounded variants; 0 for the nominal law, which has no box).
    #[serde(default)]
    pub input_violations: u64,
    /// First time of an input violation.
    #[serde(default)]
    pub first_input_violation: Option<f64>,
    /// Largest input excess over the box at the step ends (`<= 0`: inside).
    #[serde(default)]
    pub max_input_excess: f64,
    /// Consecutive step-end pairs with `V(t_{k+1}) > V(t_k) (1 + v_mono_tol)`.
    #[serde(default)]
    pub v_increases: u64,
    /// First time `V` increased.
    #[serde(default)]
    pub first_v_increase: Option<f64>,
    /// Largest relative increase `V(t_{k+1}) / V(t_k) - 1` between step ends.
    #[serde(default)]
    pub max_v_increase: f64,
    /// Controller paths over every evaluation (field evaluations and checks).
    #[serde(default)]
    pub paths: PathCounts,
}

impl SampleRecord {
    /// The record of `sample` before anything is measured: the maxima at
    /// their neutral values, no failure, `c` the rate of the checks.
    pub(super) fn start(sample: &Sample, c: f64, t_end: f64) -> SampleRecord {
        SampleRecord {
            index: sample.index,
            stratum: sample.stratum,
            ic: sample.ic,
            gains: sample.gains,
            c,
            v0: f64::NAN,
            theta0_d: metric_d(&sample.ic),
            tan_zeta0: sample.ic[3].tan().abs(),
            failure: None,
            max_bound_ratio: f64::NEG_INFINITY,
            t_max_bound_ratio: 0.0,
            bound_violation: None,
            max_k: f64::NEG_INFINITY,
            t_max_k: 0.0,
            max_abs_zeta: 0.0,
            zeta_violation: None,
            t_settle: None,
            t_stop: None,
            t_final: 0.0,
            t_end,
            final_ratio: f64::NAN,
            converged: false,
            peak_v: 0.0,
            peak_q: 0.0,
            peak_r: 0.0,
            checks: 0,
            field_evals: 0,
            jacobian_evals: 0,
            lu_decompositions: 0,
            accepted_steps: 0,
            rejected_steps: 0,
            input_violations: 0,
            first_input_violation: None,
            max_input_excess: f64::NEG_INFINITY,
            v_increases: 0,
            first_v_increase: None,
            max_v_increase: f64::NEG_INFINITY,
            paths: PathCounts::default(),
        }
    }
}

impl SampleRecord {
    /// Copies the integrator's counters (nh3d_sim::Stats) into the record.
    pub(super) fn set_counters(&mut self, stats: &Stats) {
        self.field_evals = stats.field_evals;
        self.jacobian_evals = stats.jacobian_evals;
        self.lu_decompositions = stats.lu_decompositions;
        self.accepted_steps = stats.accepted_steps;
        self.rejected_steps = stats.rejected_steps;
    }
}

/// A failed integration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// Time reached.
    pub t: f64,
    /// Why (serialised as its stable name, see [`FailureReason`]).
    pub reason: FailureReason,
    /// Full message.
    pub message: String,
}

/// Why an integration failed. Serialised (summary.json) as the stable
/// names `"invalid"`, `"step-underflow"`, `"too-many-steps"`,
/// `"non-finite-state"`, `"non-finite-input"`, `"zero-initial-V"`,
/// `"law:<kind>"`, `"rho-not-positive"`, `"filter"`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "String", try_from = "String")]
pub enum FailureReason {
    /// The integration set-up was invalid (grid, options).
    Invalid,
    /// The step size fell below its floor.
    StepUnderflow,
    /// The step budget was exhausted.
    TooManySteps,
    /// The state became non-finite.
    NonFiniteState,
    /// The controller returned a non-finite input.
    NonFiniteInput,
    /// `V(0)` is not positive.
    ZeroInitialV,
    /// The law refused a state outside D (`|zeta| >= pi/2`): also a barrier violation.
    OutsideDomain,
    /// Another error of the law, by its `LawError::kind()`.
    Law(String),
    /// `rho <= 0` for a bounded variant.
    RhoNotPositive,
    /// The safety filter failed.
    Filter,
}

impl FailureReason {
    fn of_law(e: &LawError) -> FailureReason {
        match e {
            LawError::OutsideDomain { .. } => FailureReason::OutsideDomain,
            other => FailureReason::Law(other.kind().to_owned()),
        }
    }

    /// Why the controller failed.
    #[must_use]
    pub fn of_control(e: &ControlError) -> FailureReason {
        match e {
            ControlError::Law(l) => FailureReason::of_law(l),
            ControlError::RhoNotPositive { .. } => FailureReason::RhoNotPositive,
            ControlError::Filter(_) => FailureReason::Filter,
        }
    }
}

impl fmt::Display for FailureReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FailureReason::Invalid => f.write_str("invalid"),
            FailureReason::StepUnderflow => f.write_str("step-underflow"),
            FailureReason::TooManySteps => f.write_str("too-many-steps"),
            FailureReason::NonFiniteState => f.write_str("non-finite-state"),
            FailureReason::NonFiniteInput => f.write_str("non-finite-input"),
            FailureReason::ZeroInitialV => f.write_str("zero-initial-V"),
            FailureReason::OutsideDomain => f.write_str("law:outside-domain"),
            FailureReason::Law(kind) => write!(f, "law:{kind}"),
            FailureReason::RhoNotPositive => f.write_str("rho-not-positive"),
            FailureReason::Filter => f.write_str("filter"),
        }
    }
}

impl From<FailureReason> for String {
    fn from(r: FailureReason) -> String {
        r.to_string()
    }
}

impl TryFrom<String> for FailureReason {
    type Error = String;

    fn try_from(s: String) -> Result<FailureReason, String> {
        Ok(match s.as_str() {
            "invalid" => FailureReason::Invalid,
            "step-underflow" => FailureReason::StepUnderflow,
            "too-many-steps" => FailureReason::TooManySteps,
            "non-finite-state" => FailureReason::NonFiniteState,
            "non-finite-input" => FailureReason::NonFiniteInput,
            "zero-initial-V" => FailureReason::ZeroInitialV,
            "law:outside-domain" => FailureReason::OutsideDomain,
            "rho-not-positive" => FailureReason::RhoNotPositive,
            "filter" => FailureReason::Filter,
            other => match other.strip_prefix("law:") {
                Some(kind) if !kind.is_empty() => FailureReason::Law(kind.to_owned()),
                _ => return Err(format!("unknown failure reason {other:?}")),
            },
        })
    }
}

/// `V(t)/V(0)` along one trajectory, decimated, for the envelope figure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope {
    /// Sample index.
    pub index: usize,
    /// Stratum.
    pub stratum: Stratum,
    /// Rate of the sample.
    pub c: f64,
    /// `(t, V(t)/V(0))`.
    pub points: Vec<(f64, f64)>,
}

pub(super) fn failure_of(e: &SimError<ControlError>) -> Failure {
    let (t, reason) = match e {
        SimError::Invalid(_) => (f64::NAN, FailureReason::Invalid),
        SimError::StepSizeUnderflow { t, .. } => (*t, FailureReason::StepUnderflow),
        SimError::TooManySteps { t } => (*t, FailureReason::TooManySteps),
        SimError::NonFiniteState { t } => (*t, FailureReason::NonFiniteState),
        SimError::NonFiniteInput { t } => (*t, FailureReason::NonFiniteInput),
        SimError::Field { t, source } => (*t, FailureReason::of_control(source)),
    };
    Failure {
        t,
        reason,
        message: e.to_string(),
    }
}

/// What both closed loops need.
pub(super) struct Loop<'a> {
    pub cfg: &'a Config,
    pub ctl: &'a mut Controller,
    pub mon: &'a RefCell<Monitor>,
    pub g: &'a Gains,
    pub x0: [f64; 5],
    pub t_end: f64,
    /// `V(0)`.
    pub v0: f64,
    /// Settle and stop levels relative to `V(0)`.
    pub settle: f64,
    pub stop: f64,
}

/// What an integration hands back.
pub(super) struct Integrated {
    /// Output-grid samples `(t, state)`, already checked.
    pub samples: Vec<(f64, [f64; 5])>,
    pub t_settle: Option<f64>,
    pub t_stop: Option<f64>,
    pub stats: Stats,
    /// Final time and state.
    pub t: f64,
    pub x: [f64; 5],
}

/// The closed loop through the one runner ([`nh3d_loop::run`]): in
/// continuous time (the input recomputed at every field evaluation; the
/// method of [`nh3d_loop::Policy::method`]: `Method::AutoRadau5` for the nominal
/// law, DOPRI5 for the bounded variants) or as a sampled-data loop at
/// `rate` Hz (the input computed from the sampled state and held; the plant,
/// the open-loop field, smooth for a held input, integrated by DOPRI5 between
/// samples). Checked at every accepted step end (a recorded event that never
/// fires; in a sampled loop with the input actually held over the step) and
/// every output sample (spacing `cfg.dt_out`). Settle and stop are events
/// located on the dense output (relative to `V(0)` in continuous time,
/// absolute levels in the sampled loop, as each loop has always located
/// them). A trial stage outside D is rejected ([`nh3d_loop::STAGE_REJECT`]).
///
/// On failure the counters of the run up to the failure are returned beside it.
pub(super) fn integrate(r: Loop<'_>, timing: Timing) -> Result<Integrated, Box<(Failure, Stats)>> {
    let spec = Spec {
        plant: Plant::Spherical,
        timing,
        gains: *r.g,
        start: Spherical::from_array(r.x0),
        t_end: r.t_end,
        dt_out: r.cfg.dt_out,
        policy: Policy {
            rtol: r.cfg.rtol,
            max_steps: r.cfg.max_steps,
            max_field_evals: None,
            // Config::validate bounds the output grid (1e7 points).
            max_rows: MAX_GRID_POINTS,
        },
    };
    let (settle, stop) = match timing {
        Timing::Continuous => (
            Level::Relative {
                v0: r.v0,
                ratio: r.settle,
            },
            Level::Relative {
                v0: r.v0,
                ratio: r.stop,
            },
        ),
        Timing::Sampled(_) => (
            Level::Absolute(r.settle * r.v0),
            Level::Absolute(r.stop * r.v0),
        ),
    };
    let g = *r.g;
    let mon = r.mon;
    let mut check = |e: StepEnd<'_, ControlError>| {
        let mut m = mon.borrow_mut();
        m.step_ends += 1;
        m.check(e.t, e.x, &g, Some(e.u.clone()));
        Flow::Continue
    };
    let watch = Watch {
        step_end: Some(&mut check),
        settle: Some(settle),
        stop: Some(stop),
        ..Watch::default()
    };
    let run = nh3d_loop::run(&spec, r.ctl, watch).map_err(|e| {
        let f = Failure {
            t: 0.0,
            reason: FailureReason::Invalid,
            message: e.to_string(),
        };
        Box::new((f, Stats::default()))
    })?;
    if let Err(e) = &run.outcome {
        let mut f = failure_of(e);
        // The record keeps the time of the last accepted step.
        f.t = mon.borrow().t_last;
        return Err(Box::new((f, run.stats)));
    }
    let mut m = mon.borrow_mut();
    for smp in &run.samples {
        m.check(smp.t, &smp.x, &g, None);
    }
    let t_stop = match run.outcome {
        Ok(End::Stopped { t }) => Some(t),
        _ => None,
    };
    let last = run.last().map_or((0.0, r.x0), |s| (s.t, s.x));
    Ok(Integrated {
        samples: run.samples.iter().map(|s| (s.t, s.x)).collect(),
        t_settle: run.settle,
        t_stop,
        stats: run.stats,
        t: last.0,
        x: last.1,
    })
}

#[cfg(test)]
mod tests {
    use super::FailureReason;

    #[test]
    fn failure_reasons_keep_their_stable_names() {
        let all = [
            (FailureReason::Invalid, "invalid"),
            (FailureReason::StepUnderflow, "step-underflow"),
            (FailureReason::TooManySteps, "too-many-steps"),
            (FailureReason::NonFiniteState, "non-finite-state"),
            (FailureReason::NonFiniteInput, "non-finite-input"),
            (FailureReason::ZeroInitialV, "zero-initial-V"),
            (FailureReason::OutsideDomain, "law:outside-domain"),
            (FailureReason::Law("non-finite".into()), "law:non-finite"),
            (FailureReason::RhoNotPositive, "rho-not-positive"),
            (FailureReason::Filter, "filter"),
        ];
        for (reason, name) in all {
            let json = serde_json::to_string(&reason).unwrap();
            assert_eq!(json, format!("\"{name}\""));
            let back: FailureReason = serde_json::from_str(&json).unwrap();
            assert_eq!(back, reason);
        }
        for bad in ["\"step underflow\"", "\"law:\"", "\"\""] {
            assert!(serde_json::from_str::<FailureReason>(bad).is_err(), "{bad}");
        }
    }
}
