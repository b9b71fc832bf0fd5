//! One trajectory: its record, and the two closed loops that integrate it
//! (continuous time for the nominal law, a sampled-data loop for the
//! bounded variants as flown).

use core::cell::{Cell, RefCell};
use core::fmt;

use nh3d_generated::{lyapunov, open_loop_field, Gains, LawError, Spherical};
use nh3d_sim::{simulate_zoh, solve, Direction, Event, Grid, Method, Options, SimError, Stats};
use serde::{Deserialize, Serialize};

use super::metric_d;
use super::monitor::Monitor;
use crate::config::Config;
use crate::sampling::{Sample, Stratum};
use crate::variant::{ControlError, Controller, PathCounts};

/// Derivative returned for a trial stage outside D (forces the step to be
/// rejected and shrunk).
const STAGE_REJECT: f64 = 1e30;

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
    /// Field evaluations of the integrator (for a failed run, which returns
    /// no counters, the lower bound `6 * accepted + 2`).
    pub field_evals: u64,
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
    pub ctl: &'a RefCell<Controller>,
    pub mon: &'a RefCell<Monitor>,
    pub g: &'a Gains,
    pub x0: [f64; 5],
    pub t_end: f64,
    /// `V(0)`.
    pub v0: f64,
    /// Settle and stop levels relative to `V(0)`.
    pub settle: f64,
    pub stop: f64,
    /// Integrator of the continuous loop.
    pub method: Method,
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

/// The closed loop in continuous time (the input recomputed at every field
/// evaluation), checked at every accepted step end (a recorded event that
/// never fires) and every output sample (spacing `cfg.dt_out`). Settle and
/// stop are events located on the dense output.
pub(super) fn integrate_continuous(r: &Loop<'_>) -> Result<Integrated, Failure> {
    let grid = Grid::new(0.0, r.t_end, r.cfg.dt_out).map_err(|e| Failure {
        t: 0.0,
        reason: FailureReason::Invalid,
        message: e.to_string(),
    })?;
    let opts = Options {
        rtol: r.cfg.rtol,
        atol: r.cfg.rtol * 1e-3,
        max_steps: r.cfg.max_steps,
        method: r.method,
        ..Options::default()
    };
    let (g, v0, settle, stop) = (*r.g, r.v0, r.settle, r.stop);
    let vratio =
        move |y: &[f64; 5]| lyapunov(&Spherical::from_array(*y), &g).map_or(f64::NAN, |v| v / v0);
    // Events hold non-Send boxed closures: they are built here, inside the worker.
    let mut events = [
        Event::recorded(|_t, y: &[f64; 5]| {
            let u = r.ctl.borrow_mut().input(&Spherical::from_array(*y), &g);
            let mut m = r.mon.borrow_mut();
            m.step_ends += 1;
            m.check(_t, y, &g, Some(u));
            1.0
        }),
        Event::recorded(move |_t, y: &[f64; 5]| vratio(y) - settle)
            .with_direction(Direction::Falling),
        Event::terminal(move |_t, y: &[f64; 5]| vratio(y) - stop)
            .with_direction(Direction::Falling),
    ];
    let field = |_t: f64, y: &[f64; 5]| {
        match r.ctl.borrow_mut().field(&Spherical::from_array(*y), &g) {
            Ok(f) => Ok(f),
            // A trial stage outside D (|zeta| >= pi/2; rho < 0, which the
            // exact nominal flow never reaches since rho' is a multiple of
            // rho; rho <= 0 where the bounded variants' open-loop field has
            // v / rho) is an overshoot of the trial step: it is turned into a
            // step rejection by a large finite derivative. A trajectory that
            // really reaches the boundary then ends in step-underflow (typed).
            Err(
                ControlError::Law(LawError::OutsideDomain { .. } | LawError::NegativeRange { .. })
                | ControlError::RhoNotPositive { .. },
            ) => Ok([STAGE_REJECT; 5]),
            Err(e) => Err(e),
        }
    };
    let sol = solve(field, r.x0, grid, &opts, &mut events).map_err(|e| {
        let mut f = failure_of(&e);
        // The record keeps the time of the last accepted step.
        f.t = r.mon.borrow().t_last;
        f
    })?;
    let mut m = r.mon.borrow_mut();
    for &(t, y) in &sol.samples {
        m.check(t, &y, &g, None);
    }
    let mut out = Integrated {
        samples: sol.samples.clone(),
        t_settle: None,
        t_stop: None,
        stats: sol.stats,
        t: 0.0,
        x: r.x0,
    };
    for hit in &sol.events {
        match hit.index {
            1 if out.t_settle.is_none() => out.t_settle = Some(hit.t),
            2 => out.t_stop = Some(hit.t),
            _ => {}
        }
    }
    (out.t, out.x) = sol.last();
    Ok(out)
}

/// A bounded variant as a sampled-data loop: the input is computed from the
/// sampled state at `rate` Hz and held; the plant (the open-loop field, smooth
/// for a held input) is integrated between samples by DOPRI5. Every accepted
/// step end is checked with the input actually applied over that step.
pub(super) fn integrate_sampled(r: &Loop<'_>, rate: f64) -> Result<Integrated, Failure> {
    let period = 1.0 / rate;
    let grid = Grid::new(0.0, r.t_end, period).map_err(|e| Failure {
        t: 0.0,
        reason: FailureReason::Invalid,
        message: e.to_string(),
    })?;
    // The integrator takes at least one step per period: the budget is
    // `max_steps` on top of that floor.
    let periods = (r.t_end * rate).ceil() as u64;
    // Every step end is checked by the recorded event below; the solution
    // keeps only the instants of the output grid (dt_out), not one per period
    // (a 9,000 s horizon at 1 kHz would be 650 MB of samples).
    let every = ((r.cfg.dt_out * rate).round() as usize).max(1);
    let opts = Options {
        rtol: r.cfg.rtol,
        atol: r.cfg.rtol * 1e-3,
        max_steps: r.cfg.max_steps.saturating_add(2 * periods),
        method: Method::Dopri5,
        zoh_keep_every: every,
        ..Options::default()
    };
    let held = Cell::new([0.0f64; 3]);
    let g = *r.g;
    let v_of = move |y: &[f64; 5]| lyapunov(&Spherical::from_array(*y), &g).unwrap_or(f64::NAN);
    let plant = |_t: f64, y: &[f64; 5], u: &[f64; 3]| {
        // A trial stage outside D or at rho <= 0 (the field has v / rho) is an
        // overshoot of the trial step, rejected through a large finite
        // derivative, as in continuous time.
        open_loop_field(&Spherical::from_array(*y), *u).unwrap_or([STAGE_REJECT; 5])
    };
    let controller = |_t: f64, y: &[f64; 5]| -> Result<[f64; 3], ControlError> {
        let u = r.ctl.borrow_mut().input(&Spherical::from_array(*y), &g)?;
        held.set(u);
        Ok(u)
    };
    // Absolute V levels, as the sampled loop has always located them.
    let (settle, stop) = (r.settle * r.v0, r.stop * r.v0);
    let mut events = [
        Event::recorded(|t, y: &[f64; 5]| {
            let mut m = r.mon.borrow_mut();
            m.step_ends += 1;
            m.check(t, y, &g, Some(Ok(held.get())));
            1.0
        }),
        Event::recorded(move |_t, y: &[f64; 5]| v_of(y) - settle)
            .with_direction(Direction::Falling),
        Event::terminal(move |_t, y: &[f64; 5]| v_of(y) - stop).with_direction(Direction::Falling),
    ];
    let sol = simulate_zoh(plant, controller, r.x0, grid, &opts, &mut events).map_err(|e| {
        let mut f = failure_of(&e);
        f.t = r.mon.borrow().t_last;
        f
    })?;
    let mut checked = Vec::with_capacity(sol.samples.len());
    let mut m = r.mon.borrow_mut();
    for smp in &sol.samples {
        m.check(smp.t, &smp.x, &g, None);
        checked.push((smp.t, smp.x));
    }
    let mut t_settle = None;
    let mut t_stop = None;
    for hit in &sol.events {
        match hit.index {
            1 if t_settle.is_none() => t_settle = Some(hit.t),
            2 => t_stop = Some(hit.t),
            _ => {}
        }
    }
    let last = sol.samples.last().map_or((0.0, r.x0), |s| (s.t, s.x));
    Ok(Integrated {
        samples: checked,
        t_settle,
        t_stop,
        stats: sol.stats,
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
