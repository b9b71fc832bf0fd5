//! The one closed-loop runner of nh3d.
//!
//! `nh3d simulate`, `nh3d certify`, `nh3d select` and the robustness study
//! integrate the same closed loop; this crate is the one place that builds
//! it: the plant (the spherical closed-loop or open-loop field, or the
//! Cartesian model eq:cart_3d_sys fed through [`nh3d_law::Tracker`]), the
//! controller (anything implementing [`Control`]: the nominal law
//! [`NominalLaw`], or nh3d-certify's bounded variants), the events (step-end
//! checks, settle and stop levels of V, the barrier, a budget stop, progress),
//! the integrator options ([`Policy`]: one method choice, one tolerance rule,
//! one step, evaluation and output budget) and the driver (continuous time
//! through `nh3d_sim::solve_keep_partial`, sampled data through
//! `nh3d_sim::simulate_zoh_keep_partial`), so that a failed run keeps every
//! sample computed before its failure ([`Run::outcome`]).
//!
//! The crate knows nothing of the safety filter: the bounded variants live in
//! nh3d-certify, which implements [`Control`] for its `Controller` (the
//! robustness study flies them through [`run`] too).

use core::cell::{Cell, RefCell};
use core::fmt;

use nh3d_generated::{
    closed_loop_field, closed_loop_jacobian, law, lyapunov, open_loop_field,
    spherical_to_cartesian, Gains, LawError, Spherical, Target,
};
mod sensing;
use sensing::Sensor;
pub use sensing::{Noise, Sensing, SensingError};

use nh3d_sim::{
    simulate_zoh_keep_partial, solve_keep_partial, with_jacobian, Direction, Event, EventHit, Grid,
    InvalidInput, Jacobian, Method, Options, SimError, Stats,
};

/// The Cartesian model eq:cart_3d_sys with `psi' = r_tilde`
/// (eq:omega_actual), `u = [v, q, r_tilde]`: `nh3d_law::cartesian_field`,
/// the one copy.
pub use nh3d_law::cartesian_field as cartesian_plant;

/// The decay rate of Theorem 1 on a set of gains.
pub trait DecayRate {
    /// `c = min{k1, k1 k2, k1 k3, k4, k5}` of eq. Vdot_bound:
    /// `V(t) <= V(0) exp(-2 c t)` along the nominal closed loop.
    fn decay_rate(&self) -> f64;
}

impl DecayRate for Gains {
    fn decay_rate(&self) -> f64 {
        let Gains { k1, k2, k3, k4, k5 } = *self;
        k1.min(k1 * k2).min(k1 * k3).min(k4).min(k5)
    }
}

/// Derivative returned for a trial stage outside D: a large finite value
/// that makes the step's error estimate fail, so the step is rejected and
/// shrunk. A trajectory that really reaches the boundary then ends in a
/// typed step-underflow (or at the barrier event).
pub const STAGE_REJECT: f64 = 1e30;

/// Default step budget (attempted steps) of a run; a sampled run gets two
/// steps per control period on top.
pub const DEFAULT_MAX_STEPS: u64 = 1_000_000;

/// Largest number of output rows a run may keep (memory budget: a row is 9
/// `f64` here and about 340 bytes of CSV in `nh3d simulate`): a run asking
/// for more is refused before any work ([`SetupError::OutputBudget`]).
pub const MAX_OUTPUT_ROWS: usize = 1_000_000;

/// A controller the runner can close the loop with.
pub trait Control {
    /// The controller's error (the law's errors convert into it: the
    /// Cartesian plant's coordinate map can fail).
    type Error: From<LawError>;

    /// `u = [v, q, r~]` at the spherical state.
    ///
    /// # Errors
    /// Whatever the controller reports.
    fn input(&mut self, state: &Spherical, gains: &Gains) -> Result<[f64; 3], Self::Error>;

    /// The spherical closed-loop field at `state`.
    ///
    /// # Errors
    /// As [`Control::input`].
    fn field(&mut self, state: &Spherical, gains: &Gains) -> Result<[f64; 5], Self::Error>;

    /// Whether the input is a smooth function of the state (the nominal
    /// law); a bounded variant (QP active-set changes, clipping) is only
    /// piecewise smooth. Chooses the method ([`Policy::method`]).
    fn is_smooth(&self) -> bool;

    /// Whether `error` at a trial stage is an overshoot out of D that the
    /// integrator should reject ([`STAGE_REJECT`]) rather than stop on.
    fn rejects_stage(error: &Self::Error) -> bool;

    /// The Jacobian `d field / d state` of the spherical closed loop
    /// (row-major), where the controller has an analytic one (the nominal
    /// law: the generated `closed_loop_jacobian`); `None` (the default)
    /// lets the stiff integrator difference the field instead.
    fn jacobian(
        &mut self,
        _state: &Spherical,
        _gains: &Gains,
    ) -> Option<Result<[[f64; 5]; 5], Self::Error>> {
        None
    }
}

/// The nominal law of Theorem 1 (`nh3d_generated::law`,
/// `closed_loop_field`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NominalLaw;

impl Control for NominalLaw {
    type Error = LawError;

    fn input(&mut self, state: &Spherical, gains: &Gains) -> Result<[f64; 3], LawError> {
        let u = law(state, gains)?;
        Ok([u.v, u.q, u.r_tilde])
    }

    fn field(&mut self, state: &Spherical, gains: &Gains) -> Result<[f64; 5], LawError> {
        closed_loop_field(state, gains)
    }

    fn is_smooth(&self) -> bool {
        true
    }

    fn rejects_stage(error: &LawError) -> bool {
        matches!(
            error,
            LawError::OutsideDomain { .. } | LawError::NegativeRange { .. }
        )
    }

    fn jacobian(
        &mut self,
        state: &Spherical,
        gains: &Gains,
    ) -> Option<Result<[[f64; 5]; 5], LawError>> {
        Some(closed_loop_jacobian(state, gains))
    }
}

/// Which model is integrated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Plant {
    /// The spherical coordinates `[rho, delta, gamma, zeta, theta]`.
    Spherical,
    /// The Cartesian model `[x, y, z, psi, theta]` ([`cartesian_plant`]),
    /// the controller fed through [`nh3d_law::Tracker`] (angles unwrapped
    /// along the trajectory, continuing from the start).
    Cartesian,
}

/// When the controller is evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Timing {
    /// At every field evaluation (continuous time).
    Continuous,
    /// Sampled data: measured at [`Sensing::rate`] Hz (with its noise and
    /// delay), the input held in between (zero-order hold).
    Sampled(Sensing),
}

impl Timing {
    /// Exact state feedback at `rate` Hz ([`Sensing::exact`]).
    #[must_use]
    pub fn sampled(rate: f64) -> Self {
        Timing::Sampled(Sensing::exact(rate))
    }
}

/// The integration policy: one method choice, one tolerance rule and one
/// set of budgets for every command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Policy {
    /// Relative tolerance; the absolute tolerance is `1e-3 rtol`.
    pub rtol: f64,
    /// Step budget ([`DEFAULT_MAX_STEPS`]); a sampled run adds two steps per
    /// control period.
    pub max_steps: u64,
    /// Field (plant) evaluation budget; `None`: unlimited. A run that
    /// exceeds it stops at the next step end with [`End::Budget`].
    pub max_field_evals: Option<u64>,
    /// Output-row budget ([`MAX_OUTPUT_ROWS`]).
    pub max_rows: usize,
}

impl Default for Policy {
    fn default() -> Self {
        Policy {
            rtol: 1e-9,
            max_steps: DEFAULT_MAX_STEPS,
            max_field_evals: None,
            max_rows: MAX_OUTPUT_ROWS,
        }
    }
}

impl Policy {
    /// The method: a smooth controller in continuous time gets
    /// `Method::AutoRadau5` (DOP853, switching to the L-stable Radau IIA of
    /// order 5 when stiffness is detected: the nominal closed loop is stiff
    /// from near-singular starts, Jacobian entries up to ~1e14 at
    /// tan zeta0 = 1000; chosen over `Method::Auto`, which switches to
    /// Rodas4, by `stiff_bench`: 5x fewer field evaluations there, see
    /// crates/bench/README.md); a piecewise-smooth input (the bounded
    /// variants) and a held input (each period a fresh smooth problem) get
    /// DOPRI5.
    #[must_use]
    pub fn method(timing: Timing, smooth: bool) -> Method {
        match (timing, smooth) {
            (Timing::Continuous, true) => Method::AutoRadau5,
            _ => Method::Dopri5,
        }
    }

    /// The integrator options of a run to `t_end`.
    #[must_use]
    pub fn options(&self, timing: Timing, smooth: bool, t_end: f64) -> Options {
        let max_steps = match timing {
            Timing::Continuous => self.max_steps,
            // The integrator takes at least one step per control period:
            // the budget comes on top of two per period.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            Timing::Sampled(sensing) => {
                let periods = (t_end * sensing.rate).ceil().max(0.0) as u64;
                self.max_steps.saturating_add(periods.saturating_mul(2))
            }
        };
        Options {
            rtol: self.rtol,
            atol: self.rtol * 1e-3,
            max_steps,
            method: Self::method(timing, smooth),
            ..Options::default()
        }
    }

    /// The number of output rows a run to `t_end` keeps (one per `dt_out`,
    /// plus the end), checked against [`Policy::max_rows`] before any work.
    ///
    /// # Errors
    /// [`SetupError::Grid`] for an invalid grid, [`SetupError::OutputBudget`]
    /// when the rows exceed the budget.
    pub fn output_rows(&self, t_end: f64, dt_out: f64) -> Result<usize, SetupError> {
        let rows = (t_end / dt_out).ceil() + 1.0;
        if !(rows.is_finite() && rows >= 0.0) {
            return Err(SetupError::Grid(InvalidInput::new(
                "the output grid needs finite t_end > 0 and dt_out > 0",
            )));
        }
        if rows > self.max_rows as f64 {
            return Err(SetupError::OutputBudget {
                rows,
                max_rows: self.max_rows,
            });
        }
        #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
        Ok(rows as usize)
    }
}

/// A run that cannot start.
#[derive(Clone, Debug, PartialEq)]
pub enum SetupError {
    /// The output or control grid is invalid.
    Grid(InvalidInput),
    /// The output grid has more rows than the budget.
    OutputBudget {
        /// Rows asked for (`t_end / dt_out + 1`).
        rows: f64,
        /// The budget ([`Policy::max_rows`]).
        max_rows: usize,
    },
    /// The start cannot be mapped to the plant's coordinates.
    Start(LawError),
    /// The sensing configuration cannot be run.
    Sensing(SensingError),
}

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetupError::Grid(e) => write!(f, "invalid grid: {e}"),
            SetupError::OutputBudget { rows, max_rows } => write!(
                f,
                "the output grid would hold {rows:.3e} rows, more than the budget of {max_rows} \
                 (raise dt_out or shorten t_end)"
            ),
            SetupError::Start(e) => write!(f, "the start cannot be mapped to the plant: {e}"),
            SetupError::Sensing(e) => write!(f, "invalid sensing: {e}"),
        }
    }
}

impl std::error::Error for SetupError {}

/// A level of V for an event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Level {
    /// `V = level`.
    Absolute(f64),
    /// `V / v0 = ratio`.
    Relative {
        /// `V(0)`.
        v0: f64,
        /// The ratio.
        ratio: f64,
    },
}

impl Level {
    /// The event function at `V = v` (NaN where V is undefined).
    fn g(self, v: f64) -> f64 {
        match self {
            Level::Absolute(level) => v - level,
            Level::Relative { v0, ratio } => v / v0 - ratio,
        }
    }
}

/// What a step-end check sees: the accepted step end `(t, x)` in the
/// plant's coordinates and the input (in continuous time computed at `x`,
/// in a sampled loop the one held over the step).
#[derive(Debug)]
pub struct StepEnd<'r, E> {
    /// Time.
    pub t: f64,
    /// Plant state.
    pub x: &'r [f64; 5],
    /// Input `[v, q, r~]`.
    pub u: &'r Result<[f64; 3], E>,
}

/// Whether a run goes on after a step-end check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// Stop the run ([`End::Aborted`]).
    Stop,
}

/// A step-end check (the state at `t = 0` included).
pub type StepEndCheck<'w, E> = dyn FnMut(StepEnd<'_, E>) -> Flow + 'w;

/// The events of a run.
pub struct Watch<'w, E> {
    /// Called at `t = 0` and at every accepted step end.
    pub step_end: Option<&'w mut StepEndCheck<'w, E>>,
    /// Recorded (not terminal) crossing of V falling through this level
    /// ([`Run::settle`], the first one).
    pub settle: Option<Level>,
    /// V falling through this level stops the run ([`End::Stopped`]).
    pub stop: Option<Level>,
    /// `cos zeta` falling below this stops the run ([`End::Barrier`]).
    pub barrier_cos: Option<f64>,
    /// Called with `t` at every accepted step end (a progress bar).
    pub progress: Option<&'w dyn Fn(f64)>,
}

impl<E> Default for Watch<'_, E> {
    fn default() -> Self {
        Watch {
            step_end: None,
            settle: None,
            stop: None,
            barrier_cos: None,
            progress: None,
        }
    }
}

/// One closed-loop run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spec {
    /// The integrated model.
    pub plant: Plant,
    /// Continuous or sampled.
    pub timing: Timing,
    /// Gains.
    pub gains: Gains,
    /// Initial state (spherical; mapped to the plant's coordinates).
    pub start: Spherical,
    /// Horizon.
    pub t_end: f64,
    /// Output spacing (a sampled run keeps the control instant nearest
    /// every `dt_out`).
    pub dt_out: f64,
    /// Method, tolerances and budgets.
    pub policy: Policy,
}

/// One kept sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time.
    pub t: f64,
    /// Plant state.
    pub x: [f64; 5],
    /// The input held from `t` on (sampled runs); `None` in continuous time.
    pub u: Option<[f64; 3]>,
}

/// How a run that did not fail ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum End {
    /// The horizon was reached.
    Horizon,
    /// V reached the stop level at `t`.
    Stopped {
        /// Time.
        t: f64,
    },
    /// `cos zeta` reached the barrier level at `t`.
    Barrier {
        /// Time.
        t: f64,
    },
    /// A step-end check stopped the run.
    Aborted {
        /// Time.
        t: f64,
    },
    /// The field-evaluation budget was exhausted.
    Budget {
        /// Time reached.
        t: f64,
        /// Field evaluations made.
        field_evals: u64,
    },
}

/// What a run hands back: the samples up to its end or failure.
#[derive(Debug)]
pub struct Run<E> {
    /// Output samples (the output grid, and the stop point), also after a
    /// failure (up to the last accepted step).
    pub samples: Vec<Sample>,
    /// First recorded crossing of [`Watch::settle`].
    pub settle: Option<f64>,
    /// How it ended, or why it failed.
    pub outcome: Result<End, SimError<E>>,
    /// Integration counters (field evaluations, Jacobians, LU
    /// factorisations, steps), also after a failure.
    pub stats: Stats,
}

impl<E> Run<E> {
    /// The last sample.
    #[must_use]
    pub fn last(&self) -> Option<&Sample> {
        self.samples.last()
    }
}

/// Indices of the events a run builds.
#[derive(Default)]
struct Slots {
    step_end: Option<usize>,
    settle: Option<usize>,
    stop: Option<usize>,
    barrier: Option<usize>,
    abort: Option<usize>,
}

/// Why the step-end event asked the run to stop.
#[derive(Clone, Copy, PartialEq)]
enum StopRequest {
    None,
    Check,
    Budget,
}

fn cartesian_of(s: &Spherical) -> Result<[f64; 5], LawError> {
    let c = spherical_to_cartesian(s, &Target::ORIGIN)?;
    Ok([c.x, c.y, c.z, c.psi, c.theta])
}

/// A Cartesian-state tracker continuing from the spherical start (the
/// angles of the start kept, not wrapped).
#[must_use]
pub fn tracker_from(s: &Spherical) -> nh3d_law::Tracker {
    nh3d_law::Tracker::continuing_from(
        nh3d_law::Target::ORIGIN,
        nh3d_law::Spherical::from_array(s.to_array()),
    )
}

/// The spherical state of a Cartesian sample, unwrapped by `tracker`.
pub fn track(tracker: &mut nh3d_law::Tracker, x: &[f64; 5]) -> Result<Spherical, LawError> {
    let c = nh3d_law::Cartesian {
        x: x[0],
        y: x[1],
        z: x[2],
        psi: x[3],
        theta: x[4],
    };
    let s = tracker.update(&c).map_err(law_error)?;
    Ok(Spherical::from_array(s.to_array()))
}

/// The hand-written law's error as the generated law's (the same variants).
fn law_error(e: nh3d_law::LawError) -> LawError {
    use nh3d_law::LawError as L;
    match e {
        L::NonFinite { field } => LawError::NonFinite { field },
        L::InvalidGain { name, value } => LawError::InvalidGain { name, value },
        L::NegativeRange { rho } => LawError::NegativeRange { rho },
        L::OutsideDomain { zeta } => LawError::OutsideDomain { zeta },
        L::OnSingularAxis { horizontal_range } => LawError::OnSingularAxis { horizontal_range },
        L::PitchedTarget { theta } => LawError::PitchedTarget { theta },
        L::OutOfRange { field, value } => LawError::OutOfRange { field, value },
        L::NonFiniteOutput { output } => LawError::NonFiniteOutput { output },
    }
}

/// The state of a plant sample as the controller sees it.
struct View {
    plant: Plant,
    tracker: nh3d_law::Tracker,
}

impl View {
    fn new(plant: Plant, start: &Spherical) -> Self {
        View {
            plant,
            tracker: tracker_from(start),
        }
    }

    fn spherical(&mut self, x: &[f64; 5]) -> Result<Spherical, LawError> {
        match self.plant {
            Plant::Spherical => Ok(Spherical::from_array(*x)),
            Plant::Cartesian => track(&mut self.tracker, x),
        }
    }

    fn v(&mut self, x: &[f64; 5], g: &Gains) -> f64 {
        self.spherical(x)
            .and_then(|s| lyapunov(&s, g))
            .unwrap_or(f64::NAN)
    }
}

/// `cos zeta` of a plant state.
fn cos_zeta(plant: Plant, x: &[f64; 5]) -> f64 {
    match plant {
        Plant::Spherical => x[3].cos(),
        Plant::Cartesian => {
            let rho = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
            if rho == 0.0 {
                1.0
            } else {
                x[0].hypot(x[1]) / rho
            }
        }
    }
}

/// Runs the closed loop of `spec` with controller `ctl`, watched by `watch`.
///
/// The controller is borrowed for the run (its counters, e.g. the bounded
/// variants' path counts, stay with the caller). Nothing is integrated when
/// the output would exceed the row budget.
///
/// # Errors
/// [`SetupError`] before any work; integration failures are in
/// [`Run::outcome`] beside the samples computed up to them.
pub fn run<C: Control>(
    spec: &Spec,
    ctl: &mut C,
    watch: Watch<'_, C::Error>,
) -> Result<Run<C::Error>, SetupError> {
    let policy = &spec.policy;
    policy.output_rows(spec.t_end, spec.dt_out)?;
    if let Timing::Sampled(sensing) = &spec.timing {
        sensing.validate(spec.t_end).map_err(SetupError::Sensing)?;
    }
    let x0 = match spec.plant {
        Plant::Spherical => spec.start.to_array(),
        Plant::Cartesian => cartesian_of(&spec.start).map_err(SetupError::Start)?,
    };
    let smooth = ctl.is_smooth();
    let opts = policy.options(spec.timing, smooth, spec.t_end);
    let g = spec.gains;
    let plant = spec.plant;
    let ctl = RefCell::new(ctl);
    let field_evals = Cell::new(0u64);
    let held = Cell::new([0.0f64; 3]);
    let request = Cell::new(StopRequest::None);
    let mut slots = Slots::default();
    let mut events: Vec<Event<'_, 5>> = Vec::new();

    let Watch {
        step_end,
        settle,
        stop,
        barrier_cos,
        progress,
    } = watch;
    let budget = policy.max_field_evals;
    if step_end.is_some() || progress.is_some() || budget.is_some() {
        let mut check = step_end;
        let mut view = View::new(plant, &spec.start);
        let timing = spec.timing;
        let (ctl, held, request, field_evals) = (&ctl, &held, &request, &field_evals);
        slots.step_end = Some(events.len());
        events.push(Event::recorded(move |t, x: &[f64; 5]| {
            if let Some(check) = check.as_deref_mut() {
                let u = match timing {
                    Timing::Continuous => view
                        .spherical(x)
                        .map_err(C::Error::from)
                        .and_then(|s| ctl.borrow_mut().input(&s, &g)),
                    Timing::Sampled(_) => Ok(held.get()),
                };
                if check(StepEnd { t, x, u: &u }) == Flow::Stop
                    && request.get() == StopRequest::None
                {
                    request.set(StopRequest::Check);
                }
            }
            if let Some(p) = progress {
                p(t);
            }
            if budget.is_some_and(|b| field_evals.get() > b) && request.get() == StopRequest::None {
                request.set(StopRequest::Budget);
            }
            1.0
        }));
    }
    let v_event = |level: Level| {
        let mut view = View::new(plant, &spec.start);
        move |_t: f64, x: &[f64; 5]| level.g(view.v(x, &g))
    };
    if let Some(level) = settle {
        slots.settle = Some(events.len());
        events.push(Event::recorded(v_event(level)).with_direction(Direction::Falling));
    }
    if let Some(level) = stop {
        slots.stop = Some(events.len());
        events.push(Event::terminal(v_event(level)).with_direction(Direction::Falling));
    }
    if let Some(level) = barrier_cos {
        slots.barrier = Some(events.len());
        events.push(Event::terminal(move |_t, x: &[f64; 5]| {
            cos_zeta(plant, x) - level
        }));
    }
    if slots.step_end.is_some() {
        let request = &request;
        slots.abort = Some(events.len());
        events.push(
            Event::terminal(move |_t, _x: &[f64; 5]| {
                if request.get() == StopRequest::None {
                    1.0
                } else {
                    -1.0
                }
            })
            .with_direction(Direction::Falling),
        );
    }

    let (samples, hits, terminal, stats, error) = match spec.timing {
        Timing::Continuous => {
            let grid = Grid::new(0.0, spec.t_end, spec.dt_out).map_err(SetupError::Grid)?;
            let mut view = View::new(plant, &spec.start);
            let field = |_t: f64, x: &[f64; 5]| -> Result<[f64; 5], C::Error> {
                field_evals.set(field_evals.get() + 1);
                let f = match plant {
                    Plant::Spherical => ctl.borrow_mut().field(&Spherical::from_array(*x), &g),
                    Plant::Cartesian => view
                        .spherical(x)
                        .map_err(C::Error::from)
                        .and_then(|s| ctl.borrow_mut().input(&s, &g))
                        .map(|u| cartesian_plant(x, &u)),
                };
                match f {
                    Err(e) if C::rejects_stage(&e) => Ok([STAGE_REJECT; 5]),
                    other => other,
                }
            };
            // The one place where the closed-loop field meets the
            // integrator: with the analytic Jacobian of the controller (the
            // nominal law's generated `closed_loop_jacobian`) on the
            // spherical plant, finite differences otherwise. Probed once at
            // the start so that a controller without one takes the plain path.
            let analytic = plant == Plant::Spherical
                && ctl
                    .borrow_mut()
                    .jacobian(&Spherical::from_array(x0), &g)
                    .is_some();
            let result = if analytic {
                let jacobian = |_t: f64, x: &[f64; 5]| -> Result<Jacobian<5>, C::Error> {
                    match ctl.borrow_mut().jacobian(&Spherical::from_array(*x), &g) {
                        Some(j) => j.map(Jacobian::autonomous),
                        // Whether a controller has a Jacobian does not change
                        // between calls; were it to, the run stops typed.
                        None => Err(C::Error::from(LawError::NonFiniteOutput {
                            output: "closed_loop_jacobian",
                        })),
                    }
                };
                solve_keep_partial(with_jacobian(field, jacobian), x0, grid, &opts, &mut events)
            } else {
                solve_keep_partial(field, x0, grid, &opts, &mut events)
            };
            let (sol, error) = match result {
                Ok(sol) => (sol, None),
                Err(failed) => (*failed.partial, Some(failed.error)),
            };
            let samples = sol
                .samples
                .iter()
                .map(|&(t, x)| Sample { t, x, u: None })
                .collect();
            (samples, sol.events, sol.terminal, sol.stats, error)
        }
        Timing::Sampled(sensing) => {
            let rate = sensing.rate;
            let grid = Grid::new(0.0, spec.t_end, 1.0 / rate).map_err(SetupError::Grid)?;
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let keep = ((spec.dt_out * rate).round() as usize).max(1);
            let opts = Options {
                zoh_keep_every: keep,
                ..opts
            };
            let plant_fn = |_t: f64, x: &[f64; 5], u: &[f64; 3]| {
                field_evals.set(field_evals.get() + 1);
                match plant {
                    // A trial stage outside D or at rho <= 0 (the field has
                    // v / rho) is an overshoot of the trial step: rejected.
                    Plant::Spherical => {
                        open_loop_field(&Spherical::from_array(*x), *u).unwrap_or([STAGE_REJECT; 5])
                    }
                    Plant::Cartesian => cartesian_plant(x, u),
                }
            };
            let mut view = View::new(plant, &spec.start);
            let mut sensor = (!sensing.is_exact()).then(|| Sensor::new(&sensing, &spec.start));
            let controller = |_t: f64, x: &[f64; 5]| -> Result<[f64; 3], C::Error> {
                let u = match sensor.as_mut() {
                    None => {
                        let s = view.spherical(x)?;
                        ctl.borrow_mut().input(&s, &g)?
                    }
                    // The controller sees the measurement; the held input is
                    // the command that leaves the delay line.
                    Some(sensor) => {
                        let pose = match plant {
                            Plant::Cartesian => *x,
                            Plant::Spherical => cartesian_of(&Spherical::from_array(*x))?,
                        };
                        let measured = sensor.measure(&pose)?;
                        let command = ctl.borrow_mut().input(&measured, &g)?;
                        sensor.actuate(command)
                    }
                };
                held.set(u);
                Ok(u)
            };
            let (sol, error) =
                match simulate_zoh_keep_partial(plant_fn, controller, x0, grid, &opts, &mut events)
                {
                    Ok(sol) => (sol, None),
                    Err(failed) => (*failed.partial, Some(failed.error)),
                };
            let samples = sol
                .samples
                .iter()
                .map(|s| Sample {
                    t: s.t,
                    x: s.x,
                    u: Some(s.u),
                })
                .collect();
            (samples, sol.events, sol.terminal, sol.stats, error)
        }
    };
    drop(events);
    let settle = slots
        .settle
        .and_then(|k| hits.iter().find(|h| h.index == k).map(|h| h.t));
    let outcome = match error {
        Some(e) => Err(e),
        None => Ok(end_of(terminal.as_ref(), &slots, request.get(), &stats)),
    };
    Ok(Run {
        samples,
        settle,
        outcome,
        stats,
    })
}

fn end_of(
    terminal: Option<&EventHit<5>>,
    slots: &Slots,
    request: StopRequest,
    stats: &Stats,
) -> End {
    let Some(h) = terminal else {
        return End::Horizon;
    };
    let t = h.t;
    if Some(h.index) == slots.stop {
        End::Stopped { t }
    } else if Some(h.index) == slots.barrier {
        End::Barrier { t }
    } else if request == StopRequest::Budget {
        End::Budget {
            t,
            field_evals: stats.field_evals,
        }
    } else {
        End::Aborted { t }
    }
}

#[cfg(test)]
mod tests;
