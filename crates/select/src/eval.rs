//! One candidate on one start: integration and the measured quantities.

use core::f64::consts::FRAC_PI_2;

use nh3d_certify::{Bounds, ControlError, Controller};
use nh3d_generated::{lyapunov, Gains, Spherical};
use nh3d_loop::{End, Flow, Level, Plant, Policy, Spec, StepEnd, Timing, Watch};
use nh3d_sim::SimError;
use serde::{Deserialize, Serialize};

use crate::config::{Candidate, Limits, SelectConfig};
use crate::scenario::Start;

/// A requirement a start can fail.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Requirement {
    /// The trajectory could not be integrated (a typed error: outside D,
    /// singular axis, step budget, step-size underflow, ...).
    Integration,
    /// `V <= eps` not reached by `settle_time`.
    SettleTime,
    /// An input outside the limits at some step end.
    InputLimits,
    /// `pi/2 - max |zeta|` below `min_singular_margin`.
    SingularMargin,
}

impl Requirement {
    /// All, in report order.
    pub const ALL: [Requirement; 4] = [
        Requirement::Integration,
        Requirement::SettleTime,
        Requirement::InputLimits,
        Requirement::SingularMargin,
    ];

    /// Kebab-case name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Requirement::Integration => "integration",
            Requirement::SettleTime => "settle-time",
            Requirement::InputLimits => "input-limits",
            Requirement::SingularMargin => "singular-margin",
        }
    }
}

/// What one trajectory measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Start index.
    pub index: usize,
    /// Initial state.
    pub ic: [f64; 5],
    /// `V(0)`.
    pub v0: f64,
    /// First `t` with `V(t) <= eps` (`None`: not reached before the end).
    pub settle: Option<f64>,
    /// Last time reached.
    pub t_final: f64,
    /// Smallest and largest surge speed `v` seen.
    pub v_range: [f64; 2],
    /// Peak `|q|`.
    pub peak_q: f64,
    /// Peak physical yaw rate `|r~ cos theta|`.
    pub peak_r: f64,
    /// Peak `|r~|`.
    pub peak_r_tilde: f64,
    /// Largest input excess over the limits, each component relative to
    /// its limit (`> 0`: outside; `<= 0`: inside, the margin).
    pub max_excess: f64,
    /// Step ends with an input outside the limits (beyond `input_tol`).
    pub bound_violations: u64,
    /// Largest relative increase `(V_{k+1} - V_k) / V_k` between
    /// consecutive step ends (negative if V always decreased).
    pub max_v_increase: f64,
    /// `pi/2 - max_t |zeta(t)|` (radians).
    pub singular_margin: f64,
    /// Integration failure: `(reason, message)`.
    pub failure: Option<(String, String)>,
    /// Field evaluations.
    pub field_evals: u64,
    /// Failed requirements.
    pub failed: Vec<Requirement>,
}

/// Relative input excess of `u = [v, q, r~]` at pitch `theta`
/// ([`Bounds::relative_excess`]); a non-finite input ranks as
/// infinitely far outside.
#[must_use]
pub fn excess(b: &Bounds, u: [f64; 3], theta: f64) -> f64 {
    let e = b.relative_excess(u, theta.cos());
    if e.is_nan() {
        f64::INFINITY
    } else {
        e
    }
}

fn sim_reason<E>(e: &SimError<E>) -> &'static str {
    match e {
        SimError::Invalid(_) => "invalid",
        SimError::StepSizeUnderflow { .. } => "step-size-underflow",
        SimError::TooManySteps { .. } => "too-many-steps",
        SimError::NonFiniteState { .. } => "non-finite-state",
        SimError::NonFiniteInput { .. } => "non-finite-input",
        SimError::Field { .. } => "field",
    }
}

/// Settings of one evaluation.
#[derive(Debug, Clone, Copy)]
pub struct EvalSettings {
    /// `V` level.
    pub eps: f64,
    /// Settle-time requirement.
    pub settle_time: f64,
    /// Integration horizon.
    pub t_end: f64,
    /// Relative tolerance.
    pub rtol: f64,
    /// Step budget.
    pub max_steps: u64,
    /// Input tolerance.
    pub input_tol: f64,
    /// Singular-margin requirement.
    pub min_margin: Option<f64>,
    /// Stop at the first input-limit violation (gain search).
    pub stop_on_violation: bool,
    /// Control rate (Hz) of the bounded candidates' sampled-data loop;
    /// `None`: continuous time (`[sim] control_rate = "continuous"`).
    pub control_rate: Option<f64>,
}

impl EvalSettings {
    /// From the configuration.
    #[must_use]
    pub fn of(cfg: &SelectConfig) -> Self {
        Self {
            eps: cfg.requirements.eps,
            settle_time: cfg.requirements.settle_time,
            t_end: cfg.t_end(),
            rtol: cfg.sim.rtol,
            max_steps: cfg.sim.max_steps,
            input_tol: cfg.requirements.input_tol,
            min_margin: cfg.requirements.min_singular_margin,
            stop_on_violation: false,
            control_rate: cfg.sim.control_rate.hz(),
        }
    }
}

struct Monitor {
    bounds: Bounds,
    tol: f64,
    v_range: [f64; 2],
    peak_q: f64,
    peak_r: f64,
    peak_rt: f64,
    max_excess: f64,
    violations: u64,
    max_abs_zeta: f64,
}

impl Monitor {
    fn input(&mut self, u: [f64; 3], theta: f64) {
        self.v_range[0] = self.v_range[0].min(u[0]);
        self.v_range[1] = self.v_range[1].max(u[0]);
        self.peak_q = self.peak_q.max(u[1].abs());
        self.peak_r = self.peak_r.max((u[2] * theta.cos()).abs());
        self.peak_rt = self.peak_rt.max(u[2].abs());
        self.max_excess = self.max_excess.max(excess(&self.bounds, u, theta));
        let a = self.bounds.excess(u, theta.cos());
        if a.is_nan() || a > self.tol {
            self.violations += 1;
        }
    }
}

/// Integrates `cand` from `start` and measures everything.
///
/// The loop is built by the one runner (`nh3d_loop::run`), with the
/// integration policy of nh3d-certify: the nominal law in continuous time on
/// `closed_loop_field` with `Method::AutoRadau5` (DOP853, switching to Radau
/// IIA of order 5 when stiff). The bounded candidates (saturated, clipped) run as flown when
/// `s.control_rate` is set: a sampled-data loop in which the input of
/// `variant.for_sampled_data(rate)` (held `|r~| <= r_max`, hold check) is
/// computed from the sampled state every `1 / rate` s and held while
/// `open_loop_field` is integrated by DOPRI5; the input checked at a step
/// end is the one actually held over that step. With
/// `s.control_rate = None` they run in continuous time (DOPRI5) with the
/// input recomputed at every field evaluation. A trial stage outside D
/// (`|zeta| >= pi/2`, or `rho <= 0` for the open-loop field) is rejected
/// so that the step is shrunk; a trajectory that really reaches the
/// boundary ends in a typed integrator error. Inputs, `V` and `zeta` are
/// checked at every accepted step end (and at `t = 0`); the run stops at
/// the first `V <= eps` (a terminal event located on the dense output) or
/// at `t_end`.
#[must_use]
pub fn evaluate(cand: &Candidate, limits: &Limits, start: &Start, s: &EvalSettings) -> Trajectory {
    let g: Gains = cand.gains;
    let mut tr = Trajectory {
        index: start.index,
        ic: start.ic,
        v0: f64::NAN,
        settle: None,
        t_final: 0.0,
        v_range: [f64::INFINITY, f64::NEG_INFINITY],
        peak_q: 0.0,
        peak_r: 0.0,
        peak_r_tilde: 0.0,
        max_excess: f64::NEG_INFINITY,
        bound_violations: 0,
        max_v_increase: f64::NEG_INFINITY,
        singular_margin: FRAC_PI_2 - start.ic[3].abs(),
        failure: None,
        field_evals: 0,
        failed: Vec::new(),
    };
    let bounds = match Bounds::new(
        limits.v_min,
        limits.v_max,
        limits.q_max,
        limits.r_max,
        limits.r_tilde_max,
    ) {
        Ok(b) => b,
        Err(e) => {
            tr.failure = Some(("limits".into(), e.to_string()));
            tr.failed.push(Requirement::Integration);
            return tr;
        }
    };
    let mut mon = Monitor {
        bounds,
        tol: s.input_tol,
        v_range: tr.v_range,
        peak_q: 0.0,
        peak_r: 0.0,
        peak_rt: 0.0,
        max_excess: f64::NEG_INFINITY,
        violations: 0,
        max_abs_zeta: start.ic[3].abs(),
    };
    let sampled = s
        .control_rate
        .filter(|_| !matches!(cand.variant, nh3d_certify::Variant::Nominal));
    let result = integrate(cand, &g, start, s, sampled, &mut mon, &mut tr);
    if let Err((reason, message)) = result {
        tr.failure = Some((reason, message));
    }
    tr.v_range = mon.v_range;
    tr.peak_q = mon.peak_q;
    tr.peak_r = mon.peak_r;
    tr.peak_r_tilde = mon.peak_rt;
    tr.max_excess = mon.max_excess;
    tr.bound_violations = mon.violations;
    tr.singular_margin = FRAC_PI_2 - mon.max_abs_zeta;
    if tr.failure.is_some() {
        tr.failed.push(Requirement::Integration);
    }
    if tr.settle.is_none_or(|t| t > s.settle_time) {
        tr.failed.push(Requirement::SettleTime);
    }
    if tr.bound_violations > 0 {
        tr.failed.push(Requirement::InputLimits);
    }
    if let Some(m) = s.min_margin {
        if tr.singular_margin < m {
            tr.failed.push(Requirement::SingularMargin);
        }
    }
    tr
}

/// Integrates `cand` from `start` through the one runner
/// ([`nh3d_loop::run`], the method choice, tolerances and stage rejection
/// that nh3d-certify uses): continuous time, or the sampled-data loop at
/// `rate` Hz with `variant.for_sampled_data(rate)`. Every accepted step end
/// (and `t = 0`) is checked with the input applied there (held over the step
/// in the sampled loop); the settle crossing `V = eps` is a terminal event
/// located on the dense output.
fn integrate(
    cand: &Candidate,
    g: &Gains,
    start: &Start,
    s: &EvalSettings,
    rate: Option<f64>,
    mon: &mut Monitor,
    tr: &mut Trajectory,
) -> Result<(), (String, String)> {
    let (variant, timing) = match rate {
        Some(rate) => (
            cand.variant.for_sampled_data(rate),
            Timing::Sampled { rate },
        ),
        None => (cand.variant, Timing::Continuous),
    };
    let mut ctl = Controller::new(&variant).map_err(|e| (e.kind(), e.to_string()))?;
    let s0 = Spherical::from_array(start.ic);
    let v0 = lyapunov(&s0, g).map_err(|e| (format!("law:{}", e.kind()), e.to_string()))?;
    tr.v0 = v0;
    if v0 <= s.eps {
        let u0 = ctl.input(&s0, g).map_err(|e| (e.kind(), e.to_string()))?;
        mon.input(u0, s0.theta);
        tr.settle = Some(0.0);
        return Ok(());
    }
    let spec = Spec {
        plant: Plant::Spherical,
        timing,
        gains: *g,
        start: s0,
        t_end: s.t_end,
        // Only the end is kept: the checks run at the step ends.
        dt_out: s.t_end,
        policy: Policy {
            rtol: s.rtol,
            max_steps: s.max_steps,
            ..Policy::default()
        },
    };
    let mut ends = StepEnds {
        mon,
        v_prev: f64::NAN,
        max_v_increase: f64::NEG_INFINITY,
        t_last: 0.0,
        abort: None,
    };
    let stop_on_violation = s.stop_on_violation;
    let mut check = |e: StepEnd<'_, ControlError>| {
        let t = e.t;
        ends.t_last = t;
        ends.mon.max_abs_zeta = ends.mon.max_abs_zeta.max(e.x[3].abs());
        match e.u {
            Ok(u) => ends.mon.input(*u, e.x[4]),
            Err(err) => {
                ends.abort = Some((err.kind(), format!("{err} at t = {t:e}")));
                return Flow::Stop;
            }
        }
        if stop_on_violation && ends.mon.violations > 0 {
            ends.abort = Some((
                "input-limits".into(),
                format!("input outside the limits at t = {t:e}"),
            ));
            return Flow::Stop;
        }
        match lyapunov(&Spherical::from_array(*e.x), g) {
            Ok(v) => {
                if ends.v_prev > 0.0 {
                    ends.max_v_increase = ends.max_v_increase.max((v - ends.v_prev) / ends.v_prev);
                }
                ends.v_prev = v;
                Flow::Continue
            }
            Err(err) => {
                ends.abort = Some((format!("law:{}", err.kind()), format!("{err} at t = {t:e}")));
                Flow::Stop
            }
        }
    };
    let watch = Watch {
        step_end: Some(&mut check),
        stop: Some(Level::Absolute(s.eps)),
        ..Watch::default()
    };
    let run = nh3d_loop::run(&spec, &mut ctl, watch)
        .map_err(|e| ("invalid".to_owned(), e.to_string()))?;
    tr.field_evals = run.stats.field_evals;
    tr.max_v_increase = ends.max_v_increase;
    tr.t_final = run.last().map_or(ends.t_last, |smp| smp.t.max(ends.t_last));
    match run.outcome {
        Ok(End::Stopped { t }) => {
            tr.settle = Some(t);
            tr.t_final = t;
            Ok(())
        }
        Ok(End::Horizon) => Ok(()),
        Ok(_) => Err(ends.abort.unwrap_or_else(|| {
            (
                "aborted".to_owned(),
                "stopped by the step-end check".to_owned(),
            )
        })),
        Err(SimError::Field { t, source }) => {
            Err((source.kind(), format!("{source} at t = {t:e}")))
        }
        Err(e) => Err((sim_reason(&e).to_owned(), e.to_string())),
    }
}

/// What the step-end check keeps between step ends.
struct StepEnds<'m> {
    mon: &'m mut Monitor,
    /// `V` at the previous step end (NaN before the first).
    v_prev: f64,
    max_v_increase: f64,
    /// Last step end checked.
    t_last: f64,
    /// Why the run must stop (a `V` evaluation failed, or the first input
    /// violation with `stop_on_violation`).
    abort: Option<(String, String)>,
}

/// `Bounds` of the limits (for the replay command).
#[must_use]
pub fn bounds_arg(b: &Bounds) -> String {
    let mut s = format!(
        "v={}:{},q={},r={}",
        b.v_min(),
        b.v_max(),
        b.q_max(),
        b.r_max()
    );
    if let Some(rt) = b.r_tilde_max() {
        s.push_str(&format!(",rt={rt}"));
    }
    s
}
