//! `nh3d simulate`: closed-loop trajectories of the shipped (generated) law.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use nh3d_generated as law;
use nh3d_generated::{Cartesian, Gains, LawError, Spherical, Target};
// The angle helper of nh3d_law::Tracker (one copy).
use nh3d_law::wrap;
use nh3d_loop::{DecayRate, End, Level, Policy, Sensing, Spec, Timing, Watch};
use nh3d_sim::{Grid, SimError};

use nh3d_certify::{ControlError, Controller, PathCounts, Variant};
use nh3d_report::OutputSet;

use crate::args::{parse_gains, parse_tuple, SensingOpts, VariantOpts, PAPER_GAINS};
use crate::CliError;

/// Which model is integrated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Plant {
    /// The closed-loop spherical field (`closed_loop_field`).
    Spherical,
    /// The Cartesian model eq:cart_3d_sys (`psi' = r_tilde`), the controller
    /// fed through the generated `cartesian_to_spherical` with `delta`
    /// unwrapped along the trajectory.
    Cartesian,
}

/// Options of `nh3d simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// Initial condition `sph:rho,delta,gamma,zeta,theta` or
    /// `cart:x,y,z,psi,theta` (repeatable; default: the paper's three).
    #[arg(long = "ic", allow_hyphen_values = true)]
    ics: Vec<String>,
    /// Gains `k1,k2,k3,k4,k5`.
    #[arg(long, default_value = PAPER_GAINS, allow_hyphen_values = true)]
    gains: String,
    /// End time (s).
    #[arg(long, default_value_t = 30.0)]
    t_end: f64,
    /// Output sampling period (s).
    #[arg(long, default_value_t = 0.01)]
    dt_out: f64,
    /// Controller variant, its input box and QP options.
    #[command(flatten)]
    variant: VariantOpts,
    /// Integrated model.
    #[arg(long, value_enum, default_value_t = Plant::Spherical)]
    plant: Plant,
    /// Sampled-data run: the controller is evaluated at this rate (Hz) and
    /// its output held (zero-order hold).
    #[arg(long)]
    rate: Option<f64>,
    /// Measurement noise and input delay of the sampled loop.
    #[command(flatten)]
    sensing: SensingOpts,
    /// Seed of the measurement noise of `--noise` (ChaCha8; the same seed,
    /// the same noise for every variant) [default: 1].
    #[arg(long)]
    seed: Option<u64>,
    /// Field-evaluation budget per trajectory: a run that needs more stops
    /// with FAILED and the reason (the rows computed so far are written).
    #[arg(long, default_value_t = DEFAULT_MAX_EVALS)]
    max_evals: u64,
    /// Output directory.
    #[arg(long, default_value = "out/simulate")]
    out: PathBuf,
}

impl SimulateArgs {
    /// The defaults of `nh3d simulate` (the paper's three initial conditions
    /// and gains), writing into `out`.
    #[must_use]
    pub fn paper(out: PathBuf) -> Self {
        Self {
            ics: Vec::new(),
            gains: PAPER_GAINS.to_owned(),
            t_end: 30.0,
            dt_out: 0.01,
            variant: VariantOpts::nominal(),
            plant: Plant::Spherical,
            rate: None,
            sensing: SensingOpts::default(),
            seed: None,
            max_evals: DEFAULT_MAX_EVALS,
            out,
        }
    }
}

/// Seed of the measurement noise when `--seed` is not given.
pub const DEFAULT_NOISE_SEED: u64 = 1;

/// Stop when V falls below this (success).
pub const V_STOP: f64 = 1e-12;
/// Stop when cos(zeta) falls below this (failure: the barrier was reached).
pub const COS_ZETA_STOP: f64 = 1e-9;
/// Relative tolerance of the adaptive integrator.
pub const RTOL: f64 = 1e-9;
/// Resolution of the progress bar (steps over `[0, t_end]`).
const PROGRESS_STEPS: u64 = 1000;

pub use crate::traj::{Ic, Outcome, Row, Trajectory};

fn law_msg(e: &LawError) -> String {
    e.to_string()
}

/// Parses one `--ic`.
pub fn parse_ic(text: &str) -> Result<Ic, String> {
    let bad = |m: String| format!("--ic {text}: {m}");
    let sph = if let Some(rest) = text.strip_prefix("sph:") {
        let a = parse_tuple("--ic sph", ["rho", "delta", "gamma", "zeta", "theta"], rest)
            .map_err(bad)?;
        Spherical::from_array(a)
    } else if let Some(rest) = text.strip_prefix("cart:") {
        let a = parse_tuple("--ic cart", ["x", "y", "z", "psi", "theta"], rest).map_err(bad)?;
        let c = Cartesian {
            x: a[0],
            y: a[1],
            z: a[2],
            psi: a[3],
            theta: a[4],
        };
        let s = law::cartesian_to_spherical(&c, &Target::ORIGIN).map_err(|e| {
            bad(match e {
                LawError::OnSingularAxis { .. } => {
                    "on (or too close to) the vertical z-axis through the target, \
                     where the spherical coordinates are singular"
                        .to_string()
                }
                other => law_msg(&other),
            })
        })?;
        // The first sample is wrapped to [-pi, pi] (as nh3d_law::Tracker does).
        Spherical {
            delta: wrap(s.delta),
            gamma: wrap(s.gamma),
            theta: wrap(s.theta),
            ..s
        }
    } else {
        return Err(bad(
            "expected sph:rho,delta,gamma,zeta,theta or cart:x,y,z,psi,theta".into(),
        ));
    };
    // The domain is the law's own (nh3d_generated's checks, the same as
    // eval's and the C ABI's): finite, rho >= 0, |zeta| < pi/2 with
    // cos(zeta) > COS_ZETA_MIN, magnitudes within STATE_MAX.
    law::spherical_to_cartesian(&sph, &Target::ORIGIN).map_err(|e| bad(law_msg(&e)))?;
    // Inside D but inside simulate's barrier stop margin: the run would stop
    // at its first step, so say so instead of simulating nothing.
    if sph.zeta.cos() <= COS_ZETA_STOP {
        return Err(bad(format!(
            "zeta = {:?} is in the domain D, but cos(zeta) = {:e} is within simulate's barrier \
             stop margin cos(zeta) <= {COS_ZETA_STOP:e}: the run would end at once",
            sph.zeta,
            sph.zeta.cos()
        )));
    }
    Ok(Ic {
        label: text.to_string(),
        sph,
    })
}

/// The paper's three initial conditions.
pub fn paper_ics() -> Vec<Ic> {
    let mk = |label: &str, a: [f64; 5]| Ic {
        label: label.to_string(),
        sph: Spherical::from_array(a),
    };
    vec![
        mk(
            "Theta_1(0) = (1, -pi/2, -3pi/4, pi/4, pi/4)",
            [1.0, -FRAC_PI_2, -3.0 * FRAC_PI_4, FRAC_PI_4, FRAC_PI_4],
        ),
        mk(
            "Theta_2(0) = (1, pi/2, pi/2, -pi/4, -pi/2)",
            [1.0, FRAC_PI_2, FRAC_PI_2, -FRAC_PI_4, -FRAC_PI_2],
        ),
        mk(
            "Theta_3(0) = (1, pi, 0, 0, pi/2)",
            [1.0, PI, 0.0, 0.0, FRAC_PI_2],
        ),
    ]
}

fn row_with_cart(
    t: f64,
    s: &Spherical,
    cart: [f64; 5],
    u: [f64; 3],
    g: &Gains,
) -> Result<Row, String> {
    let lyapunov = law::lyapunov(s, g).map_err(|e| law_msg(&e))?;
    Ok(Row {
        t,
        cart,
        sph: s.to_array(),
        // The physical yaw rate r = r~ cos theta (eq:omega_actual).
        applied: [u[0], u[1], u[2] * s.theta.cos()],
        lyapunov,
    })
}

/// Integration setup shared by the runs.
#[derive(Clone, Copy, Debug)]
pub struct Setup {
    /// Gains.
    pub gains: Gains,
    /// End time.
    pub t_end: f64,
    /// Output period.
    pub dt_out: f64,
    /// Model.
    pub plant: Plant,
    /// Sampled-data loop: its rate and what the controller sees
    /// (`None`: continuous time, exact state feedback).
    pub sampling: Option<Sensing>,
    /// Controller variant.
    pub variant: Variant,
}

/// Field-evaluation budget of one `nh3d simulate` trajectory (`--max-evals`):
/// a bounded variant in continuous time solves a QP at every evaluation and
/// can creep on a thin boundary layer for minutes; the run stops with a
/// clear error instead.
pub const DEFAULT_MAX_EVALS: u64 = 2_000_000;

/// The runner's policy for `nh3d simulate`: the defaults of nh3d-loop (the
/// method choice and tolerance rule certify uses) at [`RTOL`], with the
/// evaluation budget.
#[must_use]
pub fn policy(max_evals: u64) -> Policy {
    Policy {
        rtol: RTOL,
        max_field_evals: Some(max_evals),
        ..Policy::default()
    }
}

fn ctl_msg(e: &SimError<ControlError>) -> String {
    match e {
        SimError::Field { t, source } => format!("controller failed at t = {t:e}: {source}"),
        other => other.to_string(),
    }
}

/// Simulates one initial condition with the default policy (no progress bar).
pub fn simulate_one(ic: &Ic, st: &Setup) -> Trajectory {
    simulate_one_with(ic, st, &policy(DEFAULT_MAX_EVALS), None)
}

/// Simulates one initial condition through the one runner
/// ([`nh3d_loop::run`]): the variant's controller (a sampled-data run holds
/// r~ and checks the hold: `Variant::for_sampled_data`) on the chosen plant,
/// stopped at `V < V_STOP` or at the barrier `cos zeta < COS_ZETA_STOP`.
/// Rows record the applied input; on a failure the rows computed up to it
/// are kept and the outcome says why.
pub fn simulate_one_with(
    ic: &Ic,
    st: &Setup,
    policy: &Policy,
    progress: Option<&dyn Fn(f64)>,
) -> Trajectory {
    let mut rows = Vec::new();
    let mut paths = PathCounts::default();
    let outcome =
        run_loop(ic, st, policy, progress, &mut rows, &mut paths).unwrap_or_else(Outcome::Failed);
    Trajectory {
        ic: ic.clone(),
        rows,
        outcome,
        paths,
    }
}

fn run_loop(
    ic: &Ic,
    st: &Setup,
    policy: &Policy,
    progress: Option<&dyn Fn(f64)>,
    rows: &mut Vec<Row>,
    paths: &mut PathCounts,
) -> Result<Outcome, String> {
    let g = st.gains;
    let (variant, timing) = match st.sampling {
        Some(sensing) => (
            st.variant.for_sampled_data(sensing.rate),
            Timing::Sampled(sensing),
        ),
        None => (st.variant, Timing::Continuous),
    };
    let mut ctl = Controller::new(&variant).map_err(|e| e.to_string())?;
    let spec = Spec {
        plant: match st.plant {
            Plant::Spherical => nh3d_loop::Plant::Spherical,
            Plant::Cartesian => nh3d_loop::Plant::Cartesian,
        },
        timing,
        gains: g,
        start: ic.sph,
        t_end: st.t_end,
        dt_out: st.dt_out,
        policy: *policy,
    };
    let watch = Watch {
        stop: Some(Level::Absolute(V_STOP)),
        barrier_cos: Some(COS_ZETA_STOP),
        progress,
        ..Watch::default()
    };
    let run = nh3d_loop::run(&spec, &mut ctl, watch).map_err(|e| e.to_string())?;
    // The output rows: the spherical state of every sample (Cartesian
    // samples unwrapped along the trajectory), the input applied there.
    let mut tracker = nh3d_loop::tracker_from(&ic.sph);
    for smp in &run.samples {
        let (s, cart) = match st.plant {
            Plant::Spherical => {
                let s = Spherical::from_array(smp.x);
                let c =
                    law::spherical_to_cartesian(&s, &Target::ORIGIN).map_err(|e| law_msg(&e))?;
                (s, [c.x, c.y, c.z, c.psi, c.theta])
            }
            Plant::Cartesian => (
                nh3d_loop::track(&mut tracker, &smp.x).map_err(|e| law_msg(&e))?,
                smp.x,
            ),
        };
        let u = match smp.u {
            Some(u) => u,
            None => ctl.input(&s, &g).map_err(|e| e.to_string())?,
        };
        rows.push(row_with_cart(smp.t, &s, cart, u, &g)?);
    }
    *paths = ctl.counts;
    Ok(match run.outcome {
        Ok(End::Horizon) => Outcome::End,
        Ok(End::Stopped { t }) => Outcome::Converged(t),
        Ok(End::Barrier { t }) => Outcome::Failed(format!(
            "cos(zeta) fell below {COS_ZETA_STOP:e} at t = {t:.6} (barrier reached)"
        )),
        Ok(End::Budget { t, field_evals }) => Outcome::Failed(format!(
            "stopped at t = {t:e}: the budget of {} field evaluations is exhausted \
             ({field_evals} made); raise --max-evals{}",
            policy.max_field_evals.unwrap_or(0),
            continuous_hint(&variant, timing)
        )),
        Ok(End::Aborted { t }) => Outcome::Failed(format!("stopped at t = {t:e}")),
        Err(e) => {
            let hint = if matches!(e, SimError::TooManySteps { .. }) {
                continuous_hint(&variant, timing)
            } else {
                ""
            };
            Outcome::Failed(format!("{}{hint}", ctl_msg(&e)))
        }
    })
}

/// Why a bounded variant in continuous time runs long, and what to do.
fn continuous_hint(variant: &Variant, timing: Timing) -> &'static str {
    if matches!(variant, Variant::Nominal) || timing != Timing::Continuous {
        ""
    } else {
        " (the filtered loop inherits the nominal law's gains near the singular \
         set and slides on a thin boundary layer in continuous time; run it as \
         flown, sampled: --rate 1000)"
    }
}

/// Per-trajectory summary numbers.
#[derive(Clone, Copy, Debug)]
pub struct Summary {
    /// V at the last row.
    pub final_v: f64,
    /// Distance `|p| = sqrt(x^2 + y^2 + z^2)` of the last row from the target.
    pub final_pos: f64,
    /// First output time with V <= 1e-6.
    pub t_1e6: Option<f64>,
    /// Peak |v|, |q|, |r|.
    pub peak: [f64; 3],
    /// Whether V(t) <= V(0) exp(-2ct) (1 + 1e-6) at every row.
    pub under_bound: bool,
    /// Largest V(t) / (V(0) exp(-2ct)) over the rows with t > 0.
    pub worst_ratio: f64,
}

/// Summarises a trajectory.
pub fn summarize(tr: &Trajectory, c: f64) -> Summary {
    let v0 = tr.rows.first().map_or(f64::NAN, |r| r.lyapunov);
    let mut peak = [0.0f64; 3];
    let mut worst = 0.0f64;
    let mut t_1e6 = None;
    for r in &tr.rows {
        for (p, u) in peak.iter_mut().zip(r.applied) {
            *p = p.max(u.abs());
        }
        let bound = v0 * (-2.0 * c * r.t).exp();
        if bound > 0.0 && r.t > 0.0 {
            worst = worst.max(r.lyapunov / bound);
        }
        if t_1e6.is_none() && r.lyapunov <= 1e-6 {
            t_1e6 = Some(r.t);
        }
    }
    Summary {
        final_v: tr.rows.last().map_or(f64::NAN, |r| r.lyapunov),
        final_pos: tr.rows.last().map_or(f64::NAN, |r| {
            let [x, y, z, ..] = r.cart;
            (x * x + y * y + z * z).sqrt()
        }),
        t_1e6,
        peak,
        under_bound: worst <= 1.0 + 1e-6,
        worst_ratio: worst,
    }
}

/// The trajectory CSV header.
pub const TRAJ_HEADER: &str = "t,x,y,z,psi,theta,rho,delta,gamma,zeta,v,q,r,V";

fn traj_csv(tr: &Trajectory) -> String {
    let mut s = String::with_capacity(tr.rows.len() * 320);
    s.push_str(TRAJ_HEADER);
    s.push('\n');
    for r in &tr.rows {
        let vals = std::iter::once(r.t)
            .chain(r.cart)
            .chain(r.sph[..4].iter().copied())
            .chain(r.applied)
            .chain(std::iter::once(r.lyapunov));
        let mut first = true;
        for x in vals {
            if !first {
                s.push(',');
            }
            first = false;
            let _ = write!(s, "{x:.16e}");
        }
        s.push('\n');
    }
    s
}

/// Runs `nh3d simulate`.
pub fn run(a: &SimulateArgs) -> Result<ExitCode, CliError> {
    let usage = CliError::Usage;
    let gains = parse_gains(&a.gains).map_err(usage)?;
    let variant = a.variant.build().map_err(usage)?;
    // The bounded variants fly sampled; on the Cartesian plant they run
    // as select evaluates them under sensing (its replays).
    if !matches!(variant, Variant::Nominal) && a.plant == Plant::Cartesian && a.rate.is_none() {
        return Err(usage(format!(
            "--variant {}: --plant cartesian needs --rate (the sampled loop) for the bounded variants",
            variant.name()
        )));
    }
    if !(a.t_end.is_finite() && a.t_end > 0.0) {
        return Err(usage(format!("--t-end {} must be finite and > 0", a.t_end)));
    }
    if !(a.dt_out.is_finite() && a.dt_out > 0.0 && a.dt_out <= a.t_end) {
        return Err(usage(format!(
            "--dt-out {} must be finite, > 0 and <= --t-end",
            a.dt_out
        )));
    }
    if let Some(rate) = a.rate {
        if !(rate.is_finite() && rate > 0.0 && 1.0 / rate <= a.t_end) {
            return Err(usage(format!(
                "--rate {} must be finite, > 0 and at least 1 / --t-end",
                nh3d_report::exact(rate)
            )));
        }
        // The control instants form a grid like the output's: refuse one that
        // cannot be built here, not in every run.
        Grid::new(0.0, a.t_end, 1.0 / rate).map_err(|e| {
            usage(format!(
                "--rate {} with --t-end {}: {e}",
                nh3d_report::exact(rate),
                nh3d_report::exact(a.t_end)
            ))
        })?;
    }
    Grid::new(0.0, a.t_end, a.dt_out).map_err(|e| usage(format!("--t-end/--dt-out: {e}")))?;
    if a.seed.is_some() && a.sensing.noise.is_none() {
        return Err(usage(
            "--seed seeds the measurement noise: it is not used without --noise".to_owned(),
        ));
    }
    let sampling = a
        .sensing
        .build(a.rate, a.seed.unwrap_or(DEFAULT_NOISE_SEED), a.t_end)
        .map_err(usage)?;
    if a.max_evals == 0 {
        return Err(usage("--max-evals must be at least 1".to_owned()));
    }
    let policy = policy(a.max_evals);
    // The output grid is checked against the row budget before any work
    // (nh3d_loop::MAX_OUTPUT_ROWS), not allocated and aborted on.
    policy
        .output_rows(a.t_end, a.dt_out)
        .map_err(|e| usage(format!("--t-end {} / --dt-out {}: {e}", a.t_end, a.dt_out)))?;
    let ics = if a.ics.is_empty() {
        paper_ics()
    } else {
        a.ics
            .iter()
            .map(|t| parse_ic(t))
            .collect::<Result<Vec<_>, _>>()
            .map_err(usage)?
    };
    for ic in &ics {
        law::law(&ic.sph, &gains)
            .and_then(|_| law::lyapunov(&ic.sph, &gains))
            .and_then(|_| law::spherical_to_cartesian(&ic.sph, &Target::ORIGIN))
            .map_err(|e| usage(format!("--ic {}: {}", ic.label, law_msg(&e))))?;
    }
    // Every file of the run is staged and moved into place together
    // (nh3d_report::OutputSet): no new traj_1.csv next to a stale figure.
    let mut set = OutputSet::new(&a.out).map_err(|e| CliError::Failure(e.to_string()))?;

    let setup = Setup {
        gains,
        t_end: a.t_end,
        dt_out: a.dt_out,
        plant: a.plant,
        sampling,
        variant,
    };
    let trajs: Vec<Trajectory> = ics
        .iter()
        .enumerate()
        .map(|(i, ic)| {
            // Progress in simulated time, drawn only when stderr is a
            // terminal (indicatif's default target).
            let bar = ProgressBar::new(PROGRESS_STEPS);
            if let Ok(style) = ProgressStyle::with_template(&format!(
                "simulate IC {}/{} {{bar:40}} {{msg}}  {{elapsed_precise}}",
                i + 1,
                ics.len()
            )) {
                bar.set_style(style);
            }
            let t_end = a.t_end;
            let show = |t: f64| {
                bar.set_position((t / t_end * PROGRESS_STEPS as f64) as u64);
                bar.set_message(format!("t = {t:.4} / {t_end}"));
            };
            let tr = simulate_one_with(ic, &setup, &policy, Some(&show));
            bar.finish_and_clear();
            tr
        })
        .collect();
    let c = gains.decay_rate();

    let failure = |e: nh3d_report::OutputError| CliError::Failure(e.to_string());
    for (i, tr) in trajs.iter().enumerate() {
        set.write(&format!("traj_{}.csv", i + 1), traj_csv(tr).as_bytes())
            .map_err(failure)?;
    }
    let sensing_line = sensing_text(sampling.as_ref());
    crate::plot::render_all(&mut set, &trajs, c, &sensing_line).map_err(CliError::Failure)?;

    let mut failed = false;
    let mut report = String::new();
    let _ = writeln!(
        report,
        "nh3d simulate: variant {}, plant {}, {}, gains ({}, {}, {}, {}, {}), c = {c}, t_end = {}",
        describe(&variant),
        match a.plant {
            Plant::Spherical => "spherical",
            Plant::Cartesian => "cartesian",
        },
        sensing_line,
        gains.k1,
        gains.k2,
        gains.k3,
        gains.k4,
        gains.k5,
        a.t_end
    );
    for (i, tr) in trajs.iter().enumerate() {
        let s = summarize(tr, c);
        if let Outcome::Failed(m) = &tr.outcome {
            // A failed run: the reason and where it stopped; no bound verdict
            // and no summary of a trajectory that does not exist.
            failed = true;
            let kept = match (tr.rows.first(), tr.rows.last()) {
                (Some(_), Some(last)) => format!(
                    "{} rows kept up to t = {:.6} (V there {:.3e})",
                    tr.rows.len(),
                    last.t,
                    last.lyapunov
                ),
                _ => "no rows computed".to_owned(),
            };
            let _ = writeln!(
                report,
                "IC {} [{}]: FAILED: {m}; {kept}",
                i + 1,
                tr.ic.label
            );
            continue;
        }
        let end = match &tr.outcome {
            Outcome::Converged(t) => format!("V < {V_STOP:e} at t = {t:.4}"),
            _ => format!("reached t = {}", a.t_end),
        };
        let _ = writeln!(
            report,
            "IC {} [{}]: {end}; final V = {:.3e}, |p| = {:.3e}; V <= 1e-6 at t = {}; peak |v| = {:.4}, |q| = {:.4}, |r| = {:.4}; \
             V <= V(0) exp(-2ct): {} (max V/bound over t > 0: {:.4})",
            i + 1,
            tr.ic.label,
            s.final_v,
            s.final_pos,
            s.t_1e6.map_or("never".to_string(), |t| format!("{t:.2}")),
            s.peak[0],
            s.peak[1],
            s.peak[2],
            if s.under_bound { "yes" } else { "NO" },
            s.worst_ratio
        );
        if !matches!(variant, Variant::Nominal) {
            let b = variant
                .bounds()
                .copied()
                .unwrap_or(nh3d_certify::Bounds::DEFAULT);
            // No rows (a run that failed at once): no maximum, not -inf.
            let excess = tr
                .rows
                .iter()
                .map(|r| b.excess(r.input(), r.sph[4].cos()))
                .reduce(f64::max)
                .map_or_else(|| "none (no rows)".to_owned(), nh3d_report::num);
            let increases = tr
                .rows
                .windows(2)
                .filter(|w| w[1].lyapunov > w[0].lyapunov * (1.0 + nh3d_certify::V_MONO_TOL))
                .count();
            let _ = writeln!(
                report,
                "  bounded: max input excess over the box at the rows {excess} (<= 0: inside); \
                 V increased at {increases} output rows; paths: passthrough {}, QP {}, fallback {}, clipped {}",
                tr.paths.passthrough, tr.paths.qp, tr.paths.fallback, tr.paths.clipped
            );
        }
    }
    if sampling.is_some_and(|s| !s.is_exact()) {
        let _ = writeln!(
            report,
            "(V, the errors and the inputs above are of the true state: the controller saw the \
             measurement; the final |p| is the distance of the true position from the target)"
        );
    }
    // The summary is also a file of the run: it names the sensing, which
    // the CSV columns (the true state and the applied input) do not.
    set.write("summary.txt", report.as_bytes())
        .map_err(failure)?;
    let written = set.commit().map_err(failure)?;
    let _ = writeln!(
        report,
        "wrote {} files in {}:",
        written.len(),
        display_dir(&a.out)
    );
    for p in &written {
        let _ = writeln!(report, "  {}", p.display());
    }
    // A closed stdout (e.g. piped into `head`) is not an error of the run.
    let _ = std::io::Write::write_all(&mut std::io::stdout(), report.as_bytes());
    Ok(if failed {
        ExitCode::from(1)
    } else {
        ExitCode::SUCCESS
    })
}

/// How the controller sees the plant, for the summary and the figures.
fn sensing_text(sampling: Option<&Sensing>) -> String {
    match sampling {
        None => "continuous time, exact state feedback".to_owned(),
        Some(s) if s.is_exact() => format!("ZOH at {} Hz, exact state feedback", s.rate),
        Some(s) => format!("ZOH at {}", s.describe()),
    }
}

fn display_dir(p: &Path) -> String {
    p.canonicalize()
        .unwrap_or_else(|_| p.to_path_buf())
        .display()
        .to_string()
}

fn describe(v: &Variant) -> String {
    // Prose numbers (nh3d_report::num): 1e-300, not 300 digits.
    use nh3d_report::{num, num_opt as or_dash};
    let i = v.info();
    match v {
        Variant::Nominal => "nominal".to_owned(),
        _ => format!(
            "{} (v in [{}, {}], |q| <= {}, |r| <= {}{}{}{}{})",
            i.name,
            or_dash(i.v_min),
            or_dash(i.v_max),
            or_dash(i.q_max),
            or_dash(i.r_max),
            i.r_tilde_max
                .map_or(String::new(), |rt| format!(", |r~| <= {}", num(rt))),
            i.range_rate
                .map_or(String::new(), |l| format!(", |v| <= {} rho", num(l))),
            i.alpha.map_or(String::new(), |a| format!(
                ", alpha {}, kappa {}",
                num(a),
                or_dash(i.kappa)
            )),
            match (v, i.hard_beta) {
                (Variant::Saturated { .. }, Some(b)) => {
                    format!(", hard row -kappa min(d*, {} V)", num(b))
                }
                (Variant::Saturated { .. }, None) => ", hard row -kappa d*".to_owned(),
                _ => String::new(),
            }
        ),
    }
}
