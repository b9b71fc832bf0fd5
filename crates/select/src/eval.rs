//! One candidate on one start: integration and the measured quantities.

use core::f64::consts::FRAC_PI_2;

use nh3d_certify::{Bounds, ControlError, Controller, Terminal};
use nh3d_generated::{lyapunov, Gains, Spherical};
use nh3d_loop::{End, Flow, Level, Plant, Policy, Spec, StepEnd, Timing, Watch};
use nh3d_sim::SimError;
use serde::{Deserialize, Serialize};

use crate::config::{Candidate, Limits, SelectConfig, SensingSpec, UltimateBound};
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
    /// The position error `|p|` of the true state left the ball of
    /// `ultimate_radius` in the last `ultimate_window` seconds of the
    /// horizon (or the run did not reach the horizon).
    UltimateBound,
}

impl Requirement {
    /// All, in report order.
    pub const ALL: [Requirement; 5] = [
        Requirement::Integration,
        Requirement::SettleTime,
        Requirement::InputLimits,
        Requirement::SingularMargin,
        Requirement::UltimateBound,
    ];

    /// Kebab-case name.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Requirement::Integration => "integration",
            Requirement::SettleTime => "settle-time",
            Requirement::InputLimits => "input-limits",
            Requirement::SingularMargin => "singular-margin",
            Requirement::UltimateBound => "ultimate-bound",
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
    /// Largest position error `|p|` of the true state (m) over the last
    /// `ultimate_window` seconds of the horizon, at every step end there
    /// (at least one per control period in a sampled run); `None` when the
    /// run stopped early (at `V <= eps`, without an ultimate bound, or
    /// failed) or no window is set.
    pub tail_max_p: Option<f64>,
    /// `|p|` of the true state at the last step end (m).
    pub final_p: f64,
    /// The noise seed of this start (`[sensing]`, [`crate::SensingSpec::for_start`]).
    pub sensing_seed: Option<u64>,
    /// With a terminal region: what its rule did on this run (`None`:
    /// no terminal region, or the run never reached the loop).
    #[serde(default)]
    pub terminal: Option<TerminalRecord>,
    /// Integration failure: `(reason, message)`.
    pub failure: Option<(String, String)>,
    /// Field evaluations.
    pub field_evals: u64,
    /// Failed requirements.
    pub failed: Vec<Requirement>,
}

/// What a candidate's terminal region did on one run
/// (`nh3d_certify::TerminalStatus`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TerminalRecord {
    /// Declarations (the target declared reached, `u = 0` from then on).
    pub declarations: u32,
    /// Releases (the wrapped controller resumed).
    pub releases: u32,
    /// Time of the first declaration (s); `None`: never declared.
    pub first_declared_t: Option<f64>,
    /// Held at the end of the run.
    pub held_at_end: bool,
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
    /// Ignored when `sensing` is set.
    pub control_rate: Option<f64>,
    /// `[sensing]`: every candidate (the nominal law too) runs sampled at
    /// its rate, on the Cartesian plant, with its noise (a stream per
    /// start) and delay; runs go to the horizon.
    pub sensing: Option<SensingSpec>,
    /// The ultimate-bound requirement; runs go to the horizon.
    pub ultimate: Option<UltimateBound>,
}

impl EvalSettings {
    /// Whether every run goes on to the horizon (the settle time then a
    /// recorded crossing, not a stop): with sensing (what happens after
    /// the first `V <= eps` is what noise acts on) or an ultimate bound
    /// (it needs the tail of the horizon).
    #[must_use]
    pub fn to_horizon(&self) -> bool {
        self.sensing.is_some() || self.ultimate.is_some()
    }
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
            sensing: cfg.sensing,
            ultimate: cfg.requirements.ultimate(),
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
///
/// With `s.sensing` every candidate, the nominal law too, runs as that
/// sampled-data loop at the sensing rate, on the Cartesian plant
/// (eq. cart_3d_sys: the vehicle may pass over the target, where the
/// spherical coordinates end), the controller fed the noisy measurement of
/// start `start.index`'s stream and its command delayed
/// ([`nh3d_loop::Sensing`]); every check sees the true state. With sensing
/// or an ultimate bound the run goes on to the horizon (the settle time is
/// then the first crossing of `V = eps`) and the largest `|p|` over the
/// last `ultimate_window` seconds is kept.
#[must_use]
pub fn evaluate(cand: &Candidate, limits: &Limits, start: &Start, s: &EvalSettings) -> Trajectory {
    let g: Gains = cand.gains;
    let sensing = s.sensing.map(|sn| sn.for_start(start.index));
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
        tail_max_p: None,
        final_p: start.ic[0],
        sensing_seed: sensing.map(|sn| sn.seed),
        terminal: None,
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
    let nominal = matches!(cand.variant, nh3d_certify::Variant::Nominal);
    // A terminal region advances once per control instant: such a
    // candidate, the nominal law too, runs sampled (config validation
    // refuses it with `control_rate = "continuous"`).
    let sampled_exact = !nominal || cand.terminal.is_some();
    let how = match (sensing, s.control_rate) {
        (Some(sn), _) => How {
            timing: Timing::Sampled(sn),
            plant: Plant::Cartesian,
        },
        (None, Some(rate)) if sampled_exact => How {
            timing: Timing::sampled(rate),
            plant: Plant::Spherical,
        },
        _ => How {
            timing: Timing::Continuous,
            plant: Plant::Spherical,
        },
    };
    let result = integrate(cand, &g, start, s, how, &mut mon, &mut tr);
    if let Err((reason, message)) = result {
        tr.failure = Some((reason, message));
        tr.tail_max_p = None;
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
    if let Some(u) = s.ultimate {
        if !ultimate_met(tr.tail_max_p, &u) {
            tr.failed.push(Requirement::UltimateBound);
        }
    }
    tr
}

/// Whether a start meets the ultimate bound: its tail was measured (the run
/// reached the horizon) and stayed within the radius.
#[must_use]
pub fn ultimate_met(tail_max_p: Option<f64>, u: &UltimateBound) -> bool {
    tail_max_p.is_some_and(|p| p <= u.radius)
}

/// How one candidate is run on one start.
#[derive(Clone, Copy)]
struct How {
    timing: Timing,
    plant: Plant,
}

/// `|p|` and `|zeta|` of a plant state (spherical `[rho, delta, gamma,
/// zeta, theta]` or Cartesian `[x, y, z, psi, theta]`).
fn range_and_elevation(plant: Plant, x: &[f64; 5]) -> (f64, f64) {
    match plant {
        Plant::Spherical => (x[0], x[3].abs()),
        Plant::Cartesian => {
            let horizontal = x[0].hypot(x[1]);
            (horizontal.hypot(x[2]), x[2].abs().atan2(horizontal))
        }
    }
}

/// Integrates `cand` from `start` through the one runner
/// ([`nh3d_loop::run`], the method choice, tolerances and stage rejection
/// that nh3d-certify uses) as `how` says: continuous time, or the
/// sampled-data loop (exact or with sensing) with
/// `variant.for_sampled_data(rate)`. Every accepted step end (and `t = 0`)
/// is checked with the input applied there (held over the step in the
/// sampled loop); the settle crossing `V = eps` is a terminal event located
/// on the dense output, or a recorded one when the run goes to the horizon.
fn integrate(
    cand: &Candidate,
    g: &Gains,
    start: &Start,
    s: &EvalSettings,
    how: How,
    mon: &mut Monitor,
    tr: &mut Trajectory,
) -> Result<(), (String, String)> {
    let variant = match how.timing {
        Timing::Sampled(sn) => cand.variant.for_sampled_data(sn.rate),
        Timing::Continuous => cand.variant,
    };
    let mut ctl = Controller::new(&variant).map_err(|e| (e.kind(), e.to_string()))?;
    let s0 = Spherical::from_array(start.ic);
    let v0 = lyapunov(&s0, g).map_err(|e| (format!("law:{}", e.kind()), e.to_string()))?;
    tr.v0 = v0;
    let to_horizon = s.to_horizon();
    if v0 <= s.eps {
        if !to_horizon {
            let u0 = ctl.input(&s0, g).map_err(|e| (e.kind(), e.to_string()))?;
            mon.input(u0, s0.theta);
            tr.settle = Some(0.0);
            return Ok(());
        }
        // No falling crossing to record: settled at the start.
        tr.settle = Some(0.0);
    }
    let spec = Spec {
        plant: how.plant,
        timing: how.timing,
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
        tail_max_p: f64::NEG_INFINITY,
        last_p: start.ic[0],
        abort: None,
    };
    let stop_on_violation = s.stop_on_violation;
    // The tail of the ultimate bound: step ends at `t >= t_end - window`
    // (less a rounding allowance for the control grid).
    let tail_from = s
        .ultimate
        .map_or(f64::INFINITY, |u| s.t_end - u.window - 1e-9 * s.t_end);
    let plant = how.plant;
    let mut true_tracker = nh3d_loop::tracker_from(&s0);
    let mut check = |e: StepEnd<'_, ControlError>| {
        let t = e.t;
        ends.t_last = t;
        let (p, abs_zeta) = range_and_elevation(plant, e.x);
        ends.last_p = p;
        if t >= tail_from {
            ends.tail_max_p = ends.tail_max_p.max(p);
        }
        ends.mon.max_abs_zeta = ends.mon.max_abs_zeta.max(abs_zeta);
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
        let v = match plant {
            Plant::Spherical => lyapunov(&Spherical::from_array(*e.x), g),
            // The true pose may pass over the target (the vertical axis,
            // where V is undefined): the V check skips those step ends.
            Plant::Cartesian => match nh3d_loop::track(&mut true_tracker, e.x) {
                Ok(sph) => lyapunov(&sph, g),
                Err(_) => {
                    ends.v_prev = f64::NAN;
                    return Flow::Continue;
                }
            },
        };
        match v {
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
        settle: to_horizon.then_some(Level::Absolute(s.eps)),
        stop: (!to_horizon).then_some(Level::Absolute(s.eps)),
        ..Watch::default()
    };
    let run = match (cand.terminal, how.timing) {
        (Some(region), Timing::Sampled(sn)) => {
            let mut held = Terminal::new(ctl, region);
            let run = nh3d_loop::run(&spec, &mut held, watch);
            let st = held.status();
            tr.terminal = Some(TerminalRecord {
                declarations: st.declarations,
                releases: st.releases,
                // Control instant k is at t = k / rate.
                first_declared_t: st.first_declared.map(|k| k as f64 / sn.rate),
                held_at_end: st.held,
            });
            run
        }
        _ => nh3d_loop::run(&spec, &mut ctl, watch),
    }
    .map_err(|e| ("invalid".to_owned(), e.to_string()))?;
    tr.field_evals = run.stats.field_evals;
    tr.max_v_increase = ends.max_v_increase;
    tr.final_p = ends.last_p;
    tr.t_final = run.last().map_or(ends.t_last, |smp| smp.t.max(ends.t_last));
    if to_horizon && tr.settle.is_none() {
        tr.settle = run.settle;
    }
    match run.outcome {
        Ok(End::Stopped { t }) => {
            tr.settle = Some(t);
            tr.t_final = t;
            Ok(())
        }
        Ok(End::Horizon) => {
            if s.ultimate.is_some() && ends.tail_max_p.is_finite() {
                tr.tail_max_p = Some(ends.tail_max_p);
            }
            Ok(())
        }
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
    /// Largest `|p|` at the step ends of the ultimate-bound window.
    tail_max_p: f64,
    /// `|p|` at the last step end.
    last_p: f64,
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
