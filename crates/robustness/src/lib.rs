#![doc = include_str!("../README.md")]

use nh3d_certify::{
    Bounds, ControlError, Controller, PathCounts, Terminal, TerminalRegion, Variant, INPUT_TOL,
};
use nh3d_generated as gen;
use nh3d_loop::{Control, Noise, NominalLaw, Plant, Policy, Sensing, Spec, Timing, Watch};
use nh3d_sim::SimError;

pub mod plot;
pub mod report;

/// The gains of the study, `(k1, .., k5) = (0.6, 0.5, 0.25, 1, 0.5)`.
pub const GAINS: [f64; 5] = [0.6, 0.5, 0.25, 1.0, 0.5];

/// The paper's three initial conditions `Theta_i(0) = (rho, delta, gamma, zeta, theta)`.
pub const PAPER_ICS: [[f64; 5]; 3] = [
    [
        1.0,
        -core::f64::consts::FRAC_PI_2,
        -3.0 * core::f64::consts::FRAC_PI_4,
        core::f64::consts::FRAC_PI_4,
        core::f64::consts::FRAC_PI_4,
    ],
    [
        1.0,
        core::f64::consts::FRAC_PI_2,
        core::f64::consts::FRAC_PI_2,
        -core::f64::consts::FRAC_PI_4,
        -core::f64::consts::FRAC_PI_2,
    ],
    [
        1.0,
        core::f64::consts::PI,
        0.0,
        0.0,
        core::f64::consts::FRAC_PI_2,
    ],
];

/// Position error below which the vehicle counts as "arrived".
pub const ARRIVE_TOL: f64 = 1e-2;

/// Length of the tail window (s): the last seconds of a run, where the
/// residual motion, the final error ball and the chattering are measured.
pub const TAIL_S: f64 = 5.0;

/// The input box of the bounded variants, and the box every variant's
/// inputs are checked against: `nh3d_saturate::Bounds::DEFAULT`,
/// `v` in `[0, 1]` m/s, `|q| <= 1` rad/s, `|r~ cos theta| <= 1` rad/s, the
/// box `nh3d certify` certifies by default (`--bounds v=0:1,q=1,r=1`) and
/// the `[limits]` of `examples/select/park_auv.toml`.
pub const BOX: Bounds = Bounds::DEFAULT;

/// A face of the box counts as "sat on" when the input is within this
/// fraction of its limit (the corner count of the tail window).
pub const ON_FACE: f64 = 1e-6;

/// Which controller a run flies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kind {
    /// The nominal law of Theorem 1, unbounded.
    Nominal,
    /// The bounded CLF-QP redesign (`Variant::saturated(BOX, None)`), flown
    /// as a sampled loop (`Variant::for_sampled_data`: held `|r~| <= r_max`,
    /// the hold check).
    Saturated,
    /// The nominal inputs clipped to the box (`Variant::Clipped`), as
    /// flown.
    Clipped,
    /// [`Kind::Saturated`] inside the opt-in terminal region of
    /// nh3d-certify (`Terminal`, `TerminalRegion::for_noise(sigma_pos)`):
    /// noisy runs only.
    SaturatedTerminal,
}

impl Kind {
    /// The three variants compared at every condition.
    pub const VARIANTS: [Kind; 3] = [Kind::Nominal, Kind::Saturated, Kind::Clipped];

    /// Name used in tables and legends.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Kind::Nominal => "nominal",
            Kind::Saturated => "saturated",
            Kind::Clipped => "clipped",
            Kind::SaturatedTerminal => "saturated+terminal",
        }
    }

    /// The variant as flown at `rate` Hz (the form `nh3d simulate --variant
    /// ... --rate` builds).
    ///
    /// # Errors
    /// The filter's configuration error (none for the default filter).
    pub fn variant(self, rate: f64) -> Result<Variant, String> {
        let v = match self {
            Kind::Nominal => Variant::Nominal,
            Kind::Saturated | Kind::SaturatedTerminal => {
                Variant::saturated(BOX, None).map_err(|e| e.to_string())?
            }
            Kind::Clipped => Variant::Clipped { bounds: BOX },
        };
        Ok(v.for_sampled_data(rate))
    }
}

/// Which part of the study a run belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// Continuous-time reference (no sampling).
    Continuous,
    /// (a) zero-order hold, no noise, no delay.
    Zoh,
    /// (b) measurement noise at a fixed rate.
    Noise,
    /// (c) input delay at a fixed rate.
    Delay,
}

impl Group {
    /// Name used in the CSV tables.
    pub fn name(self) -> &'static str {
        match self {
            Group::Continuous => "continuous",
            Group::Zoh => "zoh",
            Group::Noise => "noise",
            Group::Delay => "delay",
        }
    }
}

/// One closed-loop run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSpec {
    /// Part of the study.
    pub group: Group,
    /// The controller.
    pub kind: Kind,
    /// Initial condition index into [`PAPER_ICS`] (0-based).
    pub ic: usize,
    /// Control rate in Hz; `None` for the continuous reference.
    pub rate_hz: Option<f64>,
    /// Standard deviation of the noise on the measured `x, y, z` (m).
    pub sigma_pos: f64,
    /// Standard deviation of the noise on the measured `psi, theta` (rad).
    pub sigma_ang: f64,
    /// Seed of the noise stream (`nh3d_loop::Sensing::seed`).
    pub seed: u64,
    /// Input delay in control periods.
    pub delay: usize,
    /// Simulated time (s).
    pub t_end: f64,
}

impl RunSpec {
    /// The sensing of a sampled run (`None` for the continuous reference).
    #[must_use]
    pub fn sensing(&self) -> Option<Sensing> {
        self.rate_hz.map(|rate| Sensing {
            rate,
            noise: Noise {
                pos: self.sigma_pos,
                ang: self.sigma_ang,
            },
            delay: self.delay,
            seed: self.seed,
        })
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Reached `t_end`.
    Completed,
    /// The measured state was on (or numerically at) the vertical axis
    /// through the target, or outside the domain D: a typed
    /// `OnSingularAxis` / `OutsideDomain` error stopped the loop.
    SingularAxis {
        /// Time of the failing sample.
        t: f64,
    },
    /// The controller (coordinate map, law or filter) returned another
    /// typed error (`ControlError::kind`).
    ControlError {
        /// Time of the failing sample.
        t: f64,
        /// `ControlError::kind()`.
        kind: String,
    },
    /// The integrator failed (or the run could not be set up).
    SimFailed {
        /// Message.
        msg: String,
    },
}

impl Outcome {
    /// Short name for tables.
    pub fn name(&self) -> String {
        match self {
            Outcome::Completed => "completed".into(),
            Outcome::SingularAxis { t } => format!("singular-axis@{t:.2}s"),
            Outcome::ControlError { t, kind } => format!("{kind}@{t:.2}s"),
            Outcome::SimFailed { msg } => format!("sim-failed: {msg}"),
        }
    }
}

/// Metrics of one run (every control instant of a sampled run).
#[derive(Clone, Debug, PartialEq)]
pub struct Metrics {
    /// Last simulated time (the run may have stopped early).
    pub t_last: f64,
    /// Position error `|p|` at `t_last`.
    pub final_p: f64,
    /// `V` of the true state at `t_last` (NaN if undefined there).
    pub final_v: f64,
    /// First time `|p| <= ARRIVE_TOL`.
    pub t_reach: Option<f64>,
    /// Time after which `|p| <= ARRIVE_TOL` for the rest of the run.
    pub t_settle: Option<f64>,
    /// Peak `|p|` over the last [`TAIL_S`] s (the size of the residual
    /// motion, the run's final error ball).
    pub tail_p_max: f64,
    /// Peak `|v|` of the applied input.
    pub peak_v: f64,
    /// Peak `|q|` of the applied input.
    pub peak_q: f64,
    /// Peak `|r| = |r_tilde cos(theta)|` of the applied input.
    pub peak_r: f64,
    /// Control instants (applied inputs checked).
    pub instants: usize,
    /// Of those, instants whose applied input lies outside [`BOX`] by more
    /// than `INPUT_TOL` (at the true pitch).
    pub outside_box: usize,
    /// Largest excess over the box (`Bounds::excess`; `<= 0` inside).
    pub max_excess: f64,
    /// Near-target behaviour over the last [`TAIL_S`] s.
    pub tail: Tail,
}

/// What the controller does over the tail window (near the target).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Tail {
    /// Control instants in the window.
    pub instants: usize,
    /// Sign changes of the applied `q` per second.
    pub q_flips_per_s: f64,
    /// Sign changes of the applied `r~` per second.
    pub r_flips_per_s: f64,
    /// Fraction of instants on a corner of the box (`|q|` and `|r|` both
    /// within [`ON_FACE`] of their limits).
    pub corner_fraction: f64,
    /// Instants whose input the filter's hold check scaled down.
    pub hold_scaled: usize,
    /// Of those, instants where it held the vehicle still (`u = 0`).
    pub hold_stopped: usize,
    /// Instants where the stall repair held the scaled steepest vertex.
    pub hold_repaired: usize,
    /// Instants held by the terminal region.
    pub terminal_held: usize,
}

/// One row per control instant: `(t, |p|, V_true, applied u, theta)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Row {
    /// Time.
    pub t: f64,
    /// Position error `|p|` of the true state.
    pub p: f64,
    /// `V` of the true state.
    pub v: f64,
    /// The applied input `[v, q, r~]` (held from `t` on).
    pub u: [f64; 3],
    /// True pitch.
    pub theta: f64,
}

/// What the controller reported at one control instant (sampled runs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Call {
    /// The hold check scaled the input down.
    pub hold_scaled: bool,
    /// It held the vehicle still.
    pub hold_stopped: bool,
    /// The stall repair held the scaled steepest vertex.
    pub hold_repaired: bool,
    /// The terminal region holds.
    pub terminal_held: bool,
}

/// One run: spec, outcome, metrics and traces.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// What was run.
    pub spec: RunSpec,
    /// How it ended.
    pub outcome: Outcome,
    /// Metrics.
    pub metrics: Metrics,
    /// `(t, |p|, V_true)`, about every [`TRACE_DT`] seconds.
    pub trace: Vec<(f64, f64, f64)>,
    /// Every control instant of the last [`INPUT_TRACE_S`] s: `(t, |p|, u)`.
    pub input_trace: Vec<(f64, f64, [f64; 3])>,
    /// Control instant (s) at which the terminal region first declared the
    /// target reached ([`Kind::SaturatedTerminal`]).
    pub declared_at: Option<f64>,
}

/// Spacing of the stored traces (s).
pub const TRACE_DT: f64 = 0.02;

/// Length of the undecimated input trace kept at the end of a run (s).
pub const INPUT_TRACE_S: f64 = 1.0;

/// The study's gains.
pub fn gains() -> gen::Gains {
    let [k1, k2, k3, k4, k5] = GAINS;
    gen::Gains { k1, k2, k3, k4, k5 }
}

/// The largest value of `rows[..].p` over the window `[t_last - window,
/// t_last]` (0 for no rows; NaN counts as infinitely far).
#[must_use]
pub fn tail_max(rows: &[Row], window: f64) -> f64 {
    let t_last = rows.last().map_or(0.0, |r| r.t);
    rows.iter()
        .filter(|r| r.t >= t_last - window)
        .map(|r| if r.p.is_nan() { f64::INFINITY } else { r.p })
        .fold(0.0, f64::max)
}

/// The ball that holds on at least a fraction `p` of the runs: the
/// nearest-rank `p`-quantile of `values` (the smallest `x` with at least
/// `ceil(p n)` values `<= x`). A NaN (a run that failed) counts as
/// infinitely far: it is in no ball. `None` for no values or `p` outside
/// `(0, 1]`.
#[must_use]
pub fn ball_percentile(values: &[f64], p: f64) -> Option<f64> {
    if values.is_empty() || !(p > 0.0 && p <= 1.0) {
        return None;
    }
    let mut v: Vec<f64> = values
        .iter()
        .map(|&x| if x.is_nan() { f64::INFINITY } else { x })
        .collect();
    v.sort_by(f64::total_cmp);
    #[allow(
        clippy::cast_precision_loss,
        clippy::cast_possible_truncation,
        clippy::cast_sign_loss
    )]
    let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    Some(v[rank - 1])
}

/// Sign changes along `xs` (zeros are skipped: `+, 0, -` is one change).
#[must_use]
pub fn sign_flips(xs: &[f64]) -> usize {
    let mut last = 0.0f64;
    let mut flips = 0;
    for &x in xs {
        if x != 0.0 && x.is_finite() {
            if last != 0.0 && (x > 0.0) != (last > 0.0) {
                flips += 1;
            }
            last = x;
        }
    }
    flips
}

fn is_axis_kind(kind: &str) -> bool {
    kind == "singular-axis" || kind == "outside-domain"
}

fn outcome_of<E: core::fmt::Display>(e: &SimError<E>, kind: impl Fn(&E) -> String) -> Outcome {
    match e {
        SimError::Field { t, source } => {
            let k = kind(source);
            if is_axis_kind(k.trim_start_matches("law:")) {
                Outcome::SingularAxis { t: *t }
            } else {
                Outcome::ControlError { t: *t, kind: k }
            }
        }
        other => Outcome::SimFailed {
            msg: other.to_string(),
        },
    }
}

/// The metrics of the rows of one run, with the controller's reports
/// `calls` (aligned with `rows`; empty in continuous time).
#[must_use]
pub fn metrics_of(rows: &[Row], calls: &[Call]) -> Metrics {
    let t_last = rows.last().map_or(0.0, |r| r.t);
    let final_p = rows.last().map_or(f64::NAN, |r| r.p);
    let final_v = rows.last().map_or(f64::NAN, |r| r.v);
    let t_reach = rows.iter().find(|r| r.p <= ARRIVE_TOL).map(|r| r.t);
    let t_settle = match rows.iter().rposition(|r| r.p > ARRIVE_TOL || r.p.is_nan()) {
        None => rows.first().map(|r| r.t),
        Some(k) if k + 1 < rows.len() => Some(rows[k + 1].t),
        Some(_) => None,
    };
    let peak = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| f(r).abs()).fold(0.0, f64::max);
    let excess: Vec<f64> = rows
        .iter()
        .map(|r| {
            let e = BOX.excess(r.u, r.theta.cos());
            if e.is_nan() {
                f64::INFINITY
            } else {
                e
            }
        })
        .collect();
    let start = rows.partition_point(|r| r.t < t_last - TAIL_S);
    let tail_rows = &rows[start..];
    let tail_calls = calls.get(start..).unwrap_or(&[]);
    let span = tail_rows.last().map_or(0.0, |r| r.t) - tail_rows.first().map_or(0.0, |r| r.t);
    let per_s = |n: usize| {
        #[allow(clippy::cast_precision_loss)]
        let n = n as f64;
        if span > 0.0 {
            n / span
        } else {
            0.0
        }
    };
    let on = |x: f64, lim: f64| x.abs() >= lim * (1.0 - ON_FACE);
    let corners = tail_rows
        .iter()
        .filter(|r| on(r.u[1], BOX.q_max()) && on(r.u[2] * r.theta.cos(), BOX.r_max()))
        .count();
    let count = |f: fn(&Call) -> bool| tail_calls.iter().filter(|c| f(c)).count();
    #[allow(clippy::cast_precision_loss)]
    let tail = Tail {
        instants: tail_rows.len(),
        q_flips_per_s: per_s(sign_flips(
            &tail_rows.iter().map(|r| r.u[1]).collect::<Vec<_>>(),
        )),
        r_flips_per_s: per_s(sign_flips(
            &tail_rows.iter().map(|r| r.u[2]).collect::<Vec<_>>(),
        )),
        corner_fraction: if tail_rows.is_empty() {
            0.0
        } else {
            corners as f64 / tail_rows.len() as f64
        },
        hold_scaled: count(|c| c.hold_scaled),
        hold_stopped: count(|c| c.hold_stopped),
        hold_repaired: count(|c| c.hold_repaired),
        terminal_held: count(|c| c.terminal_held),
    };
    Metrics {
        t_last,
        final_p,
        final_v,
        t_reach,
        t_settle,
        tail_p_max: tail_max(rows, TAIL_S),
        peak_v: peak(&|r| r.u[0]),
        peak_q: peak(&|r| r.u[1]),
        peak_r: peak(&|r| r.u[2] * r.theta.cos()),
        instants: rows.len(),
        outside_box: excess.iter().filter(|&&e| e > INPUT_TOL).count(),
        max_excess: excess.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        tail,
    }
}

fn decimate(rows: &[Row]) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    let mut next = f64::NEG_INFINITY;
    for (k, r) in rows.iter().enumerate() {
        if r.t >= next - 1e-9 || k + 1 == rows.len() {
            out.push((r.t, r.p, r.v));
            next = r.t + TRACE_DT;
        }
    }
    out
}

/// The integration policy of the study: nh3d-loop's (rtol 1e-9, atol
/// 1e-3 rtol, the method choice of every command).
pub fn policy() -> Policy {
    Policy::default()
}

/// What the study reads off a controller after each call.
trait Inspect {
    fn counts(&self) -> PathCounts;
    fn terminal_held(&self) -> bool;
}

impl Inspect for Controller {
    fn counts(&self) -> PathCounts {
        self.counts
    }
    fn terminal_held(&self) -> bool {
        false
    }
}

impl Inspect for Terminal<Controller> {
    fn counts(&self) -> PathCounts {
        self.inner().counts
    }
    fn terminal_held(&self) -> bool {
        self.status().held
    }
}

/// A controller that records what it did at every control instant.
struct Probe<C> {
    ctl: C,
    calls: Vec<Call>,
}

impl<C: Control + Inspect> Control for Probe<C> {
    type Error = C::Error;

    fn input(&mut self, s: &gen::Spherical, g: &gen::Gains) -> Result<[f64; 3], C::Error> {
        let before = self.ctl.counts();
        let u = self.ctl.input(s, g);
        let after = self.ctl.counts();
        self.calls.push(Call {
            hold_scaled: after.hold_scaled > before.hold_scaled,
            hold_stopped: after.hold_stopped > before.hold_stopped,
            hold_repaired: after.hold_repaired > before.hold_repaired,
            terminal_held: self.ctl.terminal_held(),
        });
        u
    }

    fn field(&mut self, s: &gen::Spherical, g: &gen::Gains) -> Result<[f64; 5], C::Error> {
        self.ctl.field(s, g)
    }

    fn is_smooth(&self) -> bool {
        self.ctl.is_smooth()
    }

    fn rejects_stage(e: &C::Error) -> bool {
        C::rejects_stage(e)
    }
}

/// Runs one spec.
pub fn run(spec: &RunSpec) -> RunResult {
    let fail = |msg: String| RunResult {
        spec: *spec,
        outcome: Outcome::SimFailed { msg },
        metrics: metrics_of(&[], &[]),
        trace: Vec::new(),
        input_trace: Vec::new(),
        declared_at: None,
    };
    let s0 = gen::Spherical::from_array(PAPER_ICS[spec.ic]);
    match spec.sensing() {
        None => run_continuous(spec, &s0),
        Some(sensing) => {
            let variant = match spec.kind.variant(sensing.rate) {
                Ok(v) => v,
                Err(e) => return fail(e),
            };
            let ctl = match Controller::new(&variant) {
                Ok(c) => c,
                Err(e) => return fail(e.to_string()),
            };
            if spec.kind == Kind::SaturatedTerminal {
                match TerminalRegion::for_noise(spec.sigma_pos) {
                    Ok(region) => {
                        let (mut res, term) =
                            run_sampled(spec, sensing, &s0, Terminal::new(ctl, region));
                        #[allow(clippy::cast_precision_loss)]
                        let declared = term
                            .status()
                            .first_declared
                            .map(|k| k as f64 / sensing.rate);
                        res.declared_at = declared;
                        res
                    }
                    Err(e) => fail(e.to_string()),
                }
            } else {
                run_sampled(spec, sensing, &s0, ctl).0
            }
        }
    }
}

fn run_continuous(spec: &RunSpec, s0: &gen::Spherical) -> RunResult {
    let g = gains();
    let loop_spec = Spec {
        plant: Plant::Spherical,
        timing: Timing::Continuous,
        gains: g,
        start: *s0,
        t_end: spec.t_end,
        dt_out: TRACE_DT / 2.0,
        policy: policy(),
    };
    let run = match nh3d_loop::run(&loop_spec, &mut NominalLaw, Watch::default()) {
        Ok(run) => run,
        Err(e) => {
            return RunResult {
                spec: *spec,
                outcome: Outcome::SimFailed { msg: e.to_string() },
                metrics: metrics_of(&[], &[]),
                trace: Vec::new(),
                input_trace: Vec::new(),
                declared_at: None,
            }
        }
    };
    // The rows up to a failure are kept (and measured) too.
    let rows: Vec<Row> = run
        .samples
        .iter()
        .map(|smp| {
            let s = gen::Spherical::from_array(smp.x);
            let v = gen::lyapunov(&s, &g).unwrap_or(f64::NAN);
            let u = gen::law(&s, &g).map_or([f64::NAN; 3], |u| [u.v, u.q, u.r_tilde]);
            Row {
                t: smp.t,
                p: s.rho,
                v,
                u,
                theta: s.theta,
            }
        })
        .collect();
    let outcome = match &run.outcome {
        Ok(_) => Outcome::Completed,
        Err(e) => outcome_of(e, |e: &gen::LawError| e.kind().to_string()),
    };
    RunResult {
        spec: *spec,
        outcome,
        metrics: metrics_of(&rows, &[]),
        trace: decimate(&rows),
        input_trace: Vec::new(),
        declared_at: None,
    }
}

/// The sampled loop of `spec` through the one runner: the Cartesian plant,
/// `sensing` (the controller sees the noisy measurement, its command
/// delayed), every control instant kept; metrics on the true state.
fn run_sampled<C>(spec: &RunSpec, sensing: Sensing, s0: &gen::Spherical, ctl: C) -> (RunResult, C)
where
    C: Control<Error = ControlError> + Inspect,
{
    let g = gains();
    let loop_spec = Spec {
        plant: Plant::Cartesian,
        timing: Timing::Sampled(sensing),
        gains: g,
        start: *s0,
        t_end: spec.t_end,
        dt_out: 1.0 / sensing.rate,
        policy: policy(),
    };
    let mut probe = Probe {
        ctl,
        calls: Vec::new(),
    };
    let result = nh3d_loop::run(&loop_spec, &mut probe, Watch::default());
    let Probe { ctl, calls } = probe;
    let run = match result {
        Ok(run) => run,
        Err(e) => {
            let r = RunResult {
                spec: *spec,
                outcome: Outcome::SimFailed { msg: e.to_string() },
                metrics: metrics_of(&[], &[]),
                trace: Vec::new(),
                input_trace: Vec::new(),
                declared_at: None,
            };
            return (r, ctl);
        }
    };
    let outcome = match &run.outcome {
        Ok(_) => Outcome::Completed,
        Err(e) => outcome_of(e, ControlError::kind),
    };
    // V of the true state, its angles unwrapped along the true trajectory.
    let mut tracker = nh3d_loop::tracker_from(s0);
    let rows: Vec<Row> = run
        .samples
        .iter()
        .map(|smp| {
            let x = smp.x;
            let v = nh3d_loop::track(&mut tracker, &x)
                .and_then(|s| gen::lyapunov(&s, &g))
                .unwrap_or(f64::NAN);
            Row {
                t: smp.t,
                p: (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt(),
                v,
                u: smp.u.unwrap_or([f64::NAN; 3]),
                theta: x[4],
            }
        })
        .collect();
    let calls = &calls[..calls.len().min(rows.len())];
    let t_last = rows.last().map_or(0.0, |r| r.t);
    let input_trace = rows
        .iter()
        .filter(|r| r.t >= t_last - INPUT_TRACE_S)
        .map(|r| (r.t, r.p, r.u))
        .collect();
    let r = RunResult {
        spec: *spec,
        outcome,
        metrics: metrics_of(&rows, calls),
        trace: decimate(&rows),
        input_trace,
        declared_at: None,
    };
    (r, ctl)
}

/// Size of the study.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// Simulated time (s).
    pub t_end: f64,
    /// Initial conditions (indices into [`PAPER_ICS`]).
    pub ics: Vec<usize>,
    /// The controllers compared at every sampled condition.
    pub kinds: Vec<Kind>,
    /// Also fly [`Kind::SaturatedTerminal`] at every noise level.
    pub terminal: bool,
    /// (a) control rates (Hz).
    pub zoh_rates: Vec<f64>,
    /// (b) rate of the noise runs (Hz).
    pub noise_rate: f64,
    /// (b) `(sigma_pos (m), sigma_ang (rad))` levels.
    pub noise_levels: Vec<(f64, f64)>,
    /// (b) seeds per level (every variant sees the same noise stream for a
    /// given seed).
    pub seeds: Vec<u64>,
    /// (c) rate of the delay runs (Hz).
    pub delay_rate: f64,
    /// (c) delays in control periods.
    pub delays: Vec<usize>,
}

impl Config {
    /// The full study: 3 initial conditions x 40 seeds = 120 noisy starts
    /// per variant and noise level, so that the 95% ball is the 114th of
    /// 120 sorted values.
    pub fn full() -> Self {
        Config {
            t_end: 30.0,
            ics: vec![0, 1, 2],
            kinds: Kind::VARIANTS.to_vec(),
            terminal: true,
            zoh_rates: vec![50.0, 100.0, 500.0],
            noise_rate: 100.0,
            noise_levels: vec![(1e-3, 1e-3), (1e-2, 1e-2), (5e-2, 5e-2)],
            seeds: (1..=40).collect(),
            delay_rate: 100.0,
            // 1, 2, 5, 10 periods as in the audit issue; 25 and 50 locate the onset.
            delays: vec![1, 2, 5, 10, 25, 50],
        }
    }

    /// A reduced study for tests: one IC, fewer levels and seeds.
    pub fn reduced() -> Self {
        Config {
            ics: vec![0],
            zoh_rates: vec![500.0],
            noise_levels: vec![(1e-2, 1e-2)],
            seeds: vec![1],
            delays: vec![5],
            ..Config::full()
        }
    }

    /// The controllers of the noise runs.
    pub fn noise_kinds(&self) -> Vec<Kind> {
        let mut k = self.kinds.clone();
        if self.terminal {
            k.push(Kind::SaturatedTerminal);
        }
        k
    }

    /// Every run of the study, in order.
    pub fn specs(&self) -> Vec<RunSpec> {
        let base = |group, kind, ic, rate_hz| RunSpec {
            group,
            kind,
            ic,
            rate_hz,
            sigma_pos: 0.0,
            sigma_ang: 0.0,
            seed: 0,
            delay: 0,
            t_end: self.t_end,
        };
        let mut out = Vec::new();
        for &ic in &self.ics {
            out.push(base(Group::Continuous, Kind::Nominal, ic, None));
            for &kind in &self.kinds {
                for &r in &self.zoh_rates {
                    out.push(base(Group::Zoh, kind, ic, Some(r)));
                }
            }
            for &(sp, sa) in &self.noise_levels {
                for &seed in &self.seeds {
                    for kind in self.noise_kinds() {
                        out.push(RunSpec {
                            sigma_pos: sp,
                            sigma_ang: sa,
                            seed,
                            ..base(Group::Noise, kind, ic, Some(self.noise_rate))
                        });
                    }
                }
            }
            for &kind in &self.kinds {
                for &d in &self.delays {
                    out.push(RunSpec {
                        delay: d,
                        ..base(Group::Delay, kind, ic, Some(self.delay_rate))
                    });
                }
            }
        }
        out
    }
}

/// Runs every spec of `cfg` (in parallel on rayon's pool; results in
/// the order of [`Config::specs`]).
pub fn run_all(cfg: &Config) -> Vec<RunResult> {
    use rayon::prelude::*;
    cfg.specs().par_iter().map(run).collect()
}
