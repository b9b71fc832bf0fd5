//! Robustness study of the nominal nh3d law (audit package, part 4).
//!
//! The plant is the Cartesian model eq:cart_3d_sys with `r = r_tilde cos(theta)`
//! (eq:omega_actual), so `psi' = r_tilde`. The controller is the generated
//! law (`nh3d_generated::law`) fed through [`nh3d_law::Tracker`] from
//! *measured* Cartesian samples, run as a sampled-data loop
//! (through the one runner, [`nh3d_loop::run_sampled_with`]): at every control instant the state is
//! measured (optionally with Gaussian noise), converted and unwrapped, the law
//! is evaluated, and the input is applied (optionally `d` periods later) and
//! held. The continuous-time reference is the spherical closed loop
//! (`nh3d_generated::closed_loop_field`) run by [`nh3d_loop::run`].
//!
//! The study reports findings (how convergence degrades), not pass/fail.
//!
//! Modules: [`plot`] (figures), [`report`] (CSV tables, HTML report).

use std::collections::VecDeque;

use nh3d_generated as gen;
use nh3d_law::Tracker;
use nh3d_loop::{cartesian_plant, NominalLaw, Plant, Policy, Spec, Timing, Watch};
use nh3d_sim::SimError;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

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
    /// Initial condition index into [`PAPER_ICS`] (0-based).
    pub ic: usize,
    /// Control rate in Hz; `None` for the continuous reference.
    pub rate_hz: Option<f64>,
    /// Standard deviation of the noise on the measured `x, y, z` (m).
    pub sigma_pos: f64,
    /// Standard deviation of the noise on the measured `psi, theta` (rad).
    pub sigma_ang: f64,
    /// Seed of the noise generator (ChaCha8).
    pub seed: u64,
    /// Input delay in control periods.
    pub delay: usize,
    /// Simulated time (s).
    pub t_end: f64,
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
    /// The tracker (Cartesian to spherical conversion) failed otherwise.
    TrackerError {
        /// Time of the failing sample.
        t: f64,
        /// `LawError::kind()`.
        kind: &'static str,
    },
    /// The law itself returned a typed error.
    LawError {
        /// Time of the failing sample.
        t: f64,
        /// `LawError::kind()`.
        kind: &'static str,
    },
    /// The integrator failed.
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
            Outcome::TrackerError { t, kind } => format!("tracker-{kind}@{t:.2}s"),
            Outcome::LawError { t, kind } => format!("law-{kind}@{t:.2}s"),
            Outcome::SimFailed { msg } => format!("sim-failed: {msg}"),
        }
    }
}

/// Metrics of one run.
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
    /// Peak `|p|` over the last 5 s (the size of the residual motion).
    pub tail_p_max: f64,
    /// Peak `|v|` of the applied input.
    pub peak_v: f64,
    /// Peak `|q|` of the applied input.
    pub peak_q: f64,
    /// Peak `|r| = |r_tilde cos(theta)|` of the applied input.
    pub peak_r: f64,
}

/// One run: spec, outcome, metrics and a decimated trace `(t, |p|, V)`.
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
}

/// Spacing of the stored traces (s).
pub const TRACE_DT: f64 = 0.02;

/// The study's gains.
pub fn gains() -> gen::Gains {
    let [k1, k2, k3, k4, k5] = GAINS;
    gen::Gains { k1, k2, k3, k4, k5 }
}

/// Cartesian initial pose of IC `i` (target at the origin).
///
/// # Errors
/// The conversion's typed error (none for the paper's ICs).
pub fn initial_cartesian(i: usize) -> Result<[f64; 5], gen::LawError> {
    let s = gen::Spherical::from_array(PAPER_ICS[i]);
    let c = gen::spherical_to_cartesian(&s, &gen::Target::ORIGIN)?;
    Ok([c.x, c.y, c.z, c.psi, c.theta])
}

/// The spherical state the tracker produces from the first (noise-free)
/// Cartesian sample of IC `i`: the paper's `Theta_i(0)` up to wrapping into
/// `[-pi, pi]` (for IC 3, `delta = pi` may come back as `-pi`).
pub fn initial_spherical(i: usize) -> Result<gen::Spherical, String> {
    let c = initial_cartesian(i).map_err(|e| e.to_string())?;
    let mut tr = Tracker::new(nh3d_law::Target::ORIGIN);
    let s = tr.update(&cart(&c)).map_err(|e| e.to_string())?;
    Ok(gen::Spherical::from_array(s.to_array()))
}

fn cart(y: &[f64; 5]) -> nh3d_law::Cartesian {
    nh3d_law::Cartesian {
        x: y[0],
        y: y[1],
        z: y[2],
        psi: y[3],
        theta: y[4],
    }
}

/// Why the controller stopped.
#[derive(Clone, Copy, Debug, PartialEq)]
enum CtlError {
    Tracker(nh3d_law::LawError),
    Law(gen::LawError),
}

fn is_axis_kind(kind: &str) -> bool {
    kind == "singular-axis" || kind == "outside-domain"
}

fn outcome_of(e: &SimError<CtlError>) -> Outcome {
    match e {
        SimError::Field { t, source } => {
            let (kind, tracker) = match source {
                CtlError::Tracker(e) => (e.kind(), true),
                CtlError::Law(e) => (e.kind(), false),
            };
            if is_axis_kind(kind) {
                Outcome::SingularAxis { t: *t }
            } else if tracker {
                Outcome::TrackerError { t: *t, kind }
            } else {
                Outcome::LawError { t: *t, kind }
            }
        }
        other => Outcome::SimFailed {
            msg: format!("{other:?}"),
        },
    }
}

/// One logged control instant: `(t, true state, applied input, V_true)`.
type LogRow = (f64, [f64; 5], [f64; 3], f64);

/// One metrics row: `(t, |p|, V_true, applied input, theta)`.
type Row = (f64, f64, f64, [f64; 3], f64);

fn metrics_of(rows: &[Row]) -> Metrics {
    let t_last = rows.last().map_or(0.0, |r| r.0);
    let final_p = rows.last().map_or(f64::NAN, |r| r.1);
    let final_v = rows.last().map_or(f64::NAN, |r| r.2);
    let t_reach = rows.iter().find(|r| r.1 <= ARRIVE_TOL).map(|r| r.0);
    let t_settle = match rows.iter().rposition(|r| r.1 > ARRIVE_TOL || r.1.is_nan()) {
        None => rows.first().map(|r| r.0),
        Some(k) if k + 1 < rows.len() => Some(rows[k + 1].0),
        Some(_) => None,
    };
    let tail_p_max = rows
        .iter()
        .filter(|r| r.0 >= t_last - 5.0)
        .map(|r| r.1)
        .fold(0.0, f64::max);
    let peak = |f: &dyn Fn(&Row) -> f64| rows.iter().map(|r| f(r).abs()).fold(0.0, f64::max);
    Metrics {
        t_last,
        final_p,
        final_v,
        t_reach,
        t_settle,
        tail_p_max,
        peak_v: peak(&|r| r.3[0]),
        peak_q: peak(&|r| r.3[1]),
        peak_r: peak(&|r| r.3[2] * r.4.cos()),
    }
}

fn decimate(rows: &[Row]) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    let mut next = f64::NEG_INFINITY;
    for (k, r) in rows.iter().enumerate() {
        if r.0 >= next - 1e-9 || k + 1 == rows.len() {
            out.push((r.0, r.1, r.2));
            next = r.0 + TRACE_DT;
        }
    }
    out
}

/// The integration policy of the study: nh3d-loop's (rtol 1e-9, atol
/// 1e-3 rtol, the method choice of every command).
pub fn policy() -> Policy {
    Policy::default()
}

/// Runs one spec.
pub fn run(spec: &RunSpec) -> RunResult {
    let g = gains();
    let s0 = match initial_spherical(spec.ic) {
        Ok(s) => s,
        Err(msg) => {
            return RunResult {
                spec: *spec,
                outcome: Outcome::SimFailed { msg },
                metrics: metrics_of(&[]),
                trace: Vec::new(),
            }
        }
    };
    match spec.rate_hz {
        None => run_continuous(spec, &s0, &g),
        Some(rate) => run_sampled(spec, rate, &g),
    }
}

fn run_continuous(spec: &RunSpec, s0: &gen::Spherical, g: &gen::Gains) -> RunResult {
    let loop_spec = Spec {
        plant: Plant::Spherical,
        timing: Timing::Continuous,
        gains: *g,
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
                metrics: metrics_of(&[]),
                trace: Vec::new(),
            }
        }
    };
    // The rows up to a failure are kept (and measured) too.
    let rows: Vec<Row> = run
        .samples
        .iter()
        .map(|smp| {
            let s = gen::Spherical::from_array(smp.x);
            let v = gen::lyapunov(&s, g).unwrap_or(f64::NAN);
            let u = gen::law(&s, g).map_or([f64::NAN; 3], |u| [u.v, u.q, u.r_tilde]);
            (smp.t, s.rho, v, u, s.theta)
        })
        .collect();
    let outcome = match run.outcome {
        Ok(_) => Outcome::Completed,
        Err(e) => Outcome::SimFailed {
            msg: format!("{e:?}"),
        },
    };
    RunResult {
        spec: *spec,
        outcome,
        metrics: metrics_of(&rows),
        trace: decimate(&rows),
    }
}

fn run_sampled(spec: &RunSpec, rate: f64, g: &gen::Gains) -> RunResult {
    let fail = |msg: String| RunResult {
        spec: *spec,
        outcome: Outcome::SimFailed { msg },
        metrics: metrics_of(&[]),
        trace: Vec::new(),
    };
    let x0 = match initial_cartesian(spec.ic) {
        Ok(x) => x,
        Err(e) => return fail(e.to_string()),
    };
    let Ok(instants) = usize::try_from((spec.t_end * rate).ceil() as u64 + 1) else {
        return fail("too many control instants".into());
    };
    let noisy = spec.sigma_pos > 0.0 || spec.sigma_ang > 0.0;
    let (np, na) = match (
        Normal::new(0.0, spec.sigma_pos),
        Normal::new(0.0, spec.sigma_ang),
    ) {
        (Ok(a), Ok(b)) => (a, b),
        _ => return fail("invalid noise sigma".into()),
    };
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut meas_tracker = Tracker::new(nh3d_law::Target::ORIGIN);
    let mut true_tracker = Tracker::new(nh3d_law::Target::ORIGIN);
    // Commands in flight: before the first delayed command arrives the
    // actuators hold zero (the vehicle is at rest).
    let mut pipeline: VecDeque<[f64; 3]> = std::iter::repeat_n([0.0; 3], spec.delay).collect();
    let mut log: Vec<LogRow> = Vec::with_capacity(instants.min(1 << 20));
    let controller = |t: f64, x: &[f64; 5]| -> Result<[f64; 3], CtlError> {
        let mut m = *x;
        if noisy {
            for (k, mk) in m.iter_mut().enumerate() {
                *mk += if k < 3 {
                    np.sample(&mut rng)
                } else {
                    na.sample(&mut rng)
                };
            }
        }
        let v_true = true_tracker
            .update(&cart(x))
            .ok()
            .and_then(|s| gen::lyapunov(&gen::Spherical::from_array(s.to_array()), g).ok())
            .unwrap_or(f64::NAN);
        let s = meas_tracker.update(&cart(&m)).map_err(CtlError::Tracker)?;
        let u = gen::law(&gen::Spherical::from_array(s.to_array()), g).map_err(CtlError::Law)?;
        pipeline.push_back([u.v, u.q, u.r_tilde]);
        let applied = pipeline.pop_front().unwrap_or([0.0; 3]);
        log.push((t, *x, applied, v_true));
        Ok(applied)
    };
    // Only the study's own log is used: the runner keeps the end of the run.
    let res = nh3d_loop::run_sampled_with(
        |_t: f64, y: &[f64; 5], u: &[f64; 3]| cartesian_plant(y, u),
        controller,
        x0,
        spec.t_end,
        rate,
        spec.t_end,
        &policy(),
    );
    let outcome = match &res {
        Ok(run) => match &run.outcome {
            Ok(_) => Outcome::Completed,
            Err(e) => outcome_of(e),
        },
        Err(e) => return fail(e.to_string()),
    };
    let rows: Vec<_> = log
        .iter()
        .map(|(t, x, u, v)| {
            (
                *t,
                (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt(),
                *v,
                *u,
                x[4],
            )
        })
        .collect();
    RunResult {
        spec: *spec,
        outcome,
        metrics: metrics_of(&rows),
        trace: decimate(&rows),
    }
}

/// Size of the study.
#[derive(Clone, Debug, PartialEq)]
pub struct Config {
    /// Simulated time (s).
    pub t_end: f64,
    /// Initial conditions (indices into [`PAPER_ICS`]).
    pub ics: Vec<usize>,
    /// (a) control rates (Hz).
    pub zoh_rates: Vec<f64>,
    /// (b) rate of the noise runs (Hz).
    pub noise_rate: f64,
    /// (b) `(sigma_pos (m), sigma_ang (rad))` levels.
    pub noise_levels: Vec<(f64, f64)>,
    /// (b) seeds per level.
    pub seeds: Vec<u64>,
    /// (c) rate of the delay runs (Hz).
    pub delay_rate: f64,
    /// (c) delays in control periods.
    pub delays: Vec<usize>,
}

impl Config {
    /// The full study of the audit package.
    pub fn full() -> Self {
        Config {
            t_end: 30.0,
            ics: vec![0, 1, 2],
            zoh_rates: vec![50.0, 100.0, 500.0],
            noise_rate: 100.0,
            noise_levels: vec![(1e-3, 1e-3), (1e-2, 1e-2), (5e-2, 5e-2)],
            seeds: vec![1, 2, 3, 4, 5],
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

    /// Every run of the study, in order.
    pub fn specs(&self) -> Vec<RunSpec> {
        let base = |group, ic, rate_hz| RunSpec {
            group,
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
            out.push(base(Group::Continuous, ic, None));
            for &r in &self.zoh_rates {
                out.push(base(Group::Zoh, ic, Some(r)));
            }
            for &(sp, sa) in &self.noise_levels {
                for &seed in &self.seeds {
                    out.push(RunSpec {
                        sigma_pos: sp,
                        sigma_ang: sa,
                        seed,
                        ..base(Group::Noise, ic, Some(self.noise_rate))
                    });
                }
            }
            for &d in &self.delays {
                out.push(RunSpec {
                    delay: d,
                    ..base(Group::Delay, ic, Some(self.delay_rate))
                });
            }
        }
        out
    }
}

/// Runs every spec of `cfg` (on up to two threads).
pub fn run_all(cfg: &Config) -> Vec<RunResult> {
    let specs = cfg.specs();
    let mid = specs.len() / 2;
    let (a, b) = specs.split_at(mid);
    std::thread::scope(|s| {
        let h = s.spawn(|| a.iter().map(run).collect::<Vec<_>>());
        let mut rb: Vec<_> = b.iter().map(run).collect();
        let mut ra = h.join().unwrap_or_else(|_| a.iter().map(run).collect());
        ra.append(&mut rb);
        ra
    })
}
