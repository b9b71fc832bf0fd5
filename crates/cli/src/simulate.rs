//! `nh3d simulate`: closed-loop trajectories of the shipped (generated) law.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, ValueEnum};
use nh3d_generated as law;
use nh3d_generated::{Cartesian, Gains, LawError, Spherical, Target};
// The angle helpers of nh3d_law::Tracker (one copy).
use nh3d_law::{unwrap_near, wrap};
use nh3d_sim::{simulate_zoh, solve, Event, Grid, Options, SimError};

use nh3d_certify::{ControlError, Controller, PathCounts, Variant};
use nh3d_report::OutputSet;

use crate::args::{parse_gains, parse_tuple, VariantOpts, PAPER_GAINS};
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
            out,
        }
    }
}

/// Stop when V falls below this (success).
pub const V_STOP: f64 = 1e-12;
/// Stop when cos(zeta) falls below this (failure: the barrier was reached).
pub const COS_ZETA_STOP: f64 = 1e-9;
/// Relative tolerance of the adaptive integrator.
pub const RTOL: f64 = 1e-9;

pub use crate::traj::{Ic, Outcome, Row, Trajectory};

fn law_msg(e: &LawError) -> String {
    format!("{} ({e:?})", e.kind())
}

fn sim_msg(e: &SimError<LawError>) -> String {
    match e {
        SimError::Field { t, source } => format!("law failed at t = {t:e}: {}", law_msg(source)),
        other => other.to_string(),
    }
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
    if sph.zeta.abs() >= FRAC_PI_2 || sph.zeta.cos() <= COS_ZETA_STOP {
        return Err(bad(format!(
            "zeta = {} is outside the domain |zeta| < pi/2 (the vehicle is on the z-axis \
             through the target)",
            sph.zeta
        )));
    }
    if sph.rho < 0.0 {
        return Err(bad(format!("rho = {} is negative", sph.rho)));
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

/// `c = min{k1, k1 k2, k1 k3, k4, k5}` of eq. Vdot_bound
/// (`nh3d_certify::rate_c`, the one copy): V(t) <= V(0) exp(-2 c t).
pub fn decay_rate(g: &Gains) -> f64 {
    nh3d_certify::rate_c(&[g.k1, g.k2, g.k3, g.k4, g.k5])
}

/// Keeps `delta` continuous along a stream of Cartesian states (target at
/// the origin); `gamma = delta - psi` and `theta` come from the continuous
/// Cartesian states.
#[derive(Clone, Copy, Debug)]
struct Unwrapper {
    delta: f64,
    zeta: f64,
}

impl Unwrapper {
    fn new(s: &Spherical) -> Self {
        Unwrapper {
            delta: s.delta,
            zeta: s.zeta,
        }
    }

    fn sph(&mut self, y: &[f64; 5]) -> Result<Spherical, LawError> {
        let c = Cartesian {
            x: y[0],
            y: y[1],
            z: y[2],
            psi: y[3],
            theta: y[4],
        };
        let raw = law::cartesian_to_spherical(&c, &Target::ORIGIN)?;
        let (delta, zeta) = if raw.rho == 0.0 {
            (self.delta, self.zeta)
        } else {
            (unwrap_near(raw.delta, self.delta), raw.zeta)
        };
        self.delta = delta;
        self.zeta = zeta;
        Ok(Spherical {
            rho: raw.rho,
            delta,
            gamma: delta - y[3],
            zeta,
            theta: y[4],
        })
    }
}

fn row_from(t: f64, s: &Spherical, u: Option<[f64; 3]>, g: &Gains) -> Result<Row, String> {
    let c = law::spherical_to_cartesian(s, &Target::ORIGIN).map_err(|e| law_msg(&e))?;
    row_with_cart(t, s, [c.x, c.y, c.z, c.psi, c.theta], u, g)
}

fn row_with_cart(
    t: f64,
    s: &Spherical,
    cart: [f64; 5],
    u: Option<[f64; 3]>,
    g: &Gains,
) -> Result<Row, String> {
    let u = match u {
        Some([v, q, r_tilde]) => [v, q, r_tilde * s.theta.cos()],
        None => {
            let i = law::law(s, g).map_err(|e| law_msg(&e))?;
            [i.v, i.q, i.r]
        }
    };
    let v = law::lyapunov(s, g).map_err(|e| law_msg(&e))?;
    Ok(Row {
        t,
        cart,
        sph: s.to_array(),
        u,
        v,
    })
}

fn v_or_nan(s: &Spherical, g: &Gains) -> f64 {
    law::lyapunov(s, g).unwrap_or(f64::NAN)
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
    /// Sampled-data rate.
    pub rate: Option<f64>,
    /// Controller variant.
    pub variant: Variant,
}

fn outcome_of<const N: usize>(terminal: Option<&nh3d_sim::EventHit<N>>, v_event: usize) -> Outcome {
    match terminal {
        None => Outcome::End,
        Some(h) if h.index == v_event => Outcome::Converged(h.t),
        Some(h) => Outcome::Failed(format!(
            "cos(zeta) fell below {COS_ZETA_STOP:e} at t = {:.6} (barrier reached)",
            h.t
        )),
    }
}

/// Simulates one initial condition.
pub fn simulate_one(ic: &Ic, st: &Setup) -> Trajectory {
    let mut rows = Vec::new();
    let mut paths = PathCounts::default();
    let res = if matches!(st.variant, Variant::Nominal) {
        run_one(ic, st, &mut rows)
    } else {
        run_variant_one(ic, st, &mut rows, &mut paths)
    };
    let outcome = match res {
        Ok(o) => o,
        Err(msg) => Outcome::Failed(msg),
    };
    Trajectory {
        ic: ic.clone(),
        rows,
        outcome,
        paths,
    }
}

/// The integrator takes at least one step per control period: a sampled run
/// gets its budget on top of two per period (as in nh3d-certify).
fn zoh_options(opts: &Options, t_end: f64, rate: f64) -> Options {
    let periods = (t_end * rate).ceil().max(0.0) as u64;
    Options {
        max_steps: opts.max_steps.saturating_add(periods.saturating_mul(2)),
        ..*opts
    }
}

fn ctl_msg(e: &SimError<ControlError>) -> String {
    match e {
        SimError::Field { t, source } => format!("controller failed at t = {t:e}: {source}"),
        other => other.to_string(),
    }
}

/// A saturated or clipped variant on the spherical plant: the open-loop
/// field with the variant's input, recomputed at every field evaluation
/// (continuous time), or held at `--rate` (ZOH). Rows record the applied input.
fn run_variant_one(
    ic: &Ic,
    st: &Setup,
    rows: &mut Vec<Row>,
    paths: &mut PathCounts,
) -> Result<Outcome, String> {
    let g = st.gains;
    let opts = Options {
        rtol: RTOL,
        ..Options::default()
    };
    // A sampled-data run holds r~ and checks the hold: `Variant::for_sampled_data`.
    let variant = match st.rate {
        Some(rate) => st.variant.for_sampled_data(rate),
        None => st.variant,
    };
    let ctl = core::cell::RefCell::new(Controller::new(&variant).map_err(|e| e.to_string())?);
    let s0 = ic.sph;
    let mut events = [
        Event::terminal(|_t, y: &[f64; 5]| v_or_nan(&Spherical::from_array(*y), &g) - V_STOP),
        Event::terminal(|_t, y: &[f64; 5]| y[3].cos() - COS_ZETA_STOP),
    ];
    let outcome = match st.rate {
        None => {
            let grid = Grid::new(0.0, st.t_end, st.dt_out).map_err(|e| e.to_string())?;
            let field =
                |_t: f64, y: &[f64; 5]| ctl.borrow_mut().field(&Spherical::from_array(*y), &g);
            let res = solve(field, s0.to_array(), grid, &opts, &mut events);
            let sol = res.as_ref().map_err(|e| {
                let hint = if matches!(e, SimError::TooManySteps { .. }) {
                    " (the filtered loop inherits the nominal law's gains near the singular \
                     set and slides on a thin boundary layer in continuous time; run it as \
                     flown, sampled: --rate 1000)"
                } else {
                    ""
                };
                format!("{}{hint}", ctl_msg(e))
            })?;
            for (t, y) in &sol.samples {
                let s = Spherical::from_array(*y);
                let u = ctl.borrow_mut().input(&s, &g).map_err(|e| e.to_string())?;
                rows.push(row_from(*t, &s, Some(u), &g)?);
            }
            outcome_of(sol.terminal.as_ref(), 0)
        }
        Some(rate) => {
            let period = 1.0 / rate;
            let grid = Grid::new(0.0, st.t_end, period).map_err(|e| e.to_string())?;
            let every = ((st.dt_out / period).round() as usize).max(1);
            let opts = zoh_options(&opts, st.t_end, rate);
            let plant_fn = |_t: f64, y: &[f64; 5], u: &[f64; 3]| {
                law::open_loop_field(&Spherical::from_array(*y), *u).unwrap_or([f64::NAN; 5])
            };
            let controller =
                |_t: f64, y: &[f64; 5]| ctl.borrow_mut().input(&Spherical::from_array(*y), &g);
            let res = simulate_zoh(
                plant_fn,
                controller,
                s0.to_array(),
                grid,
                &opts,
                &mut events,
            );
            let sol = res.as_ref().map_err(ctl_msg)?;
            let n = sol.samples.len();
            for (k, smp) in sol.samples.iter().enumerate() {
                if k % every != 0 && k + 1 != n {
                    continue;
                }
                rows.push(row_from(
                    smp.t,
                    &Spherical::from_array(smp.x),
                    Some(smp.u),
                    &g,
                )?);
            }
            outcome_of(sol.terminal.as_ref(), 0)
        }
    };
    *paths = ctl.borrow().counts;
    Ok(outcome)
}

fn run_one(ic: &Ic, st: &Setup, rows: &mut Vec<Row>) -> Result<Outcome, String> {
    let g = st.gains;
    let opts = Options {
        rtol: RTOL,
        ..Options::default()
    };
    let s0 = ic.sph;
    let c0 = law::spherical_to_cartesian(&s0, &Target::ORIGIN).map_err(|e| law_msg(&e))?;
    let c0 = [c0.x, c0.y, c0.z, c0.psi, c0.theta];
    match (st.plant, st.rate) {
        (Plant::Spherical, None) => {
            let grid = Grid::new(0.0, st.t_end, st.dt_out).map_err(|e| e.to_string())?;
            let field =
                |_t: f64, y: &[f64; 5]| law::closed_loop_field(&Spherical::from_array(*y), &g);
            let mut events = [
                Event::terminal(|_t, y: &[f64; 5]| {
                    v_or_nan(&Spherical::from_array(*y), &g) - V_STOP
                }),
                Event::terminal(|_t, y: &[f64; 5]| y[3].cos() - COS_ZETA_STOP),
            ];
            let res = solve(field, s0.to_array(), grid, &opts, &mut events);
            let sol = res.as_ref().map_err(sim_msg)?;
            for (t, y) in &sol.samples {
                rows.push(row_from(*t, &Spherical::from_array(*y), None, &g)?);
            }
            Ok(outcome_of(sol.terminal.as_ref(), 0))
        }
        (Plant::Cartesian, None) => {
            let grid = Grid::new(0.0, st.t_end, st.dt_out).map_err(|e| e.to_string())?;
            let mut unwrap_field = Unwrapper::new(&s0);
            let field = |_t: f64, y: &[f64; 5]| -> Result<[f64; 5], LawError> {
                let s = unwrap_field.sph(y)?;
                let u = law::law(&s, &g)?;
                Ok(nh3d_law::cartesian_field(y, &[u.v, u.q, u.r_tilde]))
            };
            let mut unwrap_event = Unwrapper::new(&s0);
            let mut events = [
                Event::terminal(move |_t, y: &[f64; 5]| match unwrap_event.sph(y) {
                    Ok(s) => v_or_nan(&s, &g) - V_STOP,
                    Err(_) => f64::NAN,
                }),
                Event::terminal(|_t, y: &[f64; 5]| {
                    let rho = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt();
                    if rho == 0.0 {
                        1.0
                    } else {
                        y[0].hypot(y[1]) / rho - COS_ZETA_STOP
                    }
                }),
            ];
            let res = solve(field, c0, grid, &opts, &mut events);
            let sol = res.as_ref().map_err(sim_msg)?;
            let mut unwrap_out = Unwrapper::new(&s0);
            for (t, y) in &sol.samples {
                let s = unwrap_out.sph(y).map_err(|e| law_msg(&e))?;
                rows.push(row_with_cart(*t, &s, *y, None, &g)?);
            }
            Ok(outcome_of(sol.terminal.as_ref(), 0))
        }
        (plant, Some(rate)) => {
            let period = 1.0 / rate;
            let grid = Grid::new(0.0, st.t_end, period).map_err(|e| e.to_string())?;
            let every = ((st.dt_out / period).round() as usize).max(1);
            let opts = zoh_options(&opts, st.t_end, rate);
            let mut unwrap_ctl = Unwrapper::new(&s0);
            let mut unwrap_event = Unwrapper::new(&s0);
            let mut events = [
                Event::terminal(move |_t, y: &[f64; 5]| {
                    let s = match plant {
                        Plant::Spherical => Ok(Spherical::from_array(*y)),
                        Plant::Cartesian => unwrap_event.sph(y),
                    };
                    s.map_or(f64::NAN, |s| v_or_nan(&s, &g) - V_STOP)
                }),
                Event::terminal(move |_t, y: &[f64; 5]| match plant {
                    Plant::Spherical => y[3].cos() - COS_ZETA_STOP,
                    Plant::Cartesian => {
                        let rho = (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt();
                        if rho == 0.0 {
                            1.0
                        } else {
                            y[0].hypot(y[1]) / rho - COS_ZETA_STOP
                        }
                    }
                }),
            ];
            let plant_fn = move |_t: f64, y: &[f64; 5], u: &[f64; 3]| match plant {
                Plant::Spherical => {
                    law::open_loop_field(&Spherical::from_array(*y), *u).unwrap_or([f64::NAN; 5])
                }
                Plant::Cartesian => nh3d_law::cartesian_field(y, u),
            };
            let controller = |_t: f64, y: &[f64; 5]| -> Result<[f64; 3], LawError> {
                let s = match plant {
                    Plant::Spherical => Spherical::from_array(*y),
                    Plant::Cartesian => unwrap_ctl.sph(y)?,
                };
                let u = law::law(&s, &g)?;
                Ok([u.v, u.q, u.r_tilde])
            };
            let x0 = match plant {
                Plant::Spherical => s0.to_array(),
                Plant::Cartesian => c0,
            };
            let res = simulate_zoh(plant_fn, controller, x0, grid, &opts, &mut events);
            let sol = res.as_ref().map_err(sim_msg)?;
            let mut unwrap_out = Unwrapper::new(&s0);
            let n = sol.samples.len();
            for (k, smp) in sol.samples.iter().enumerate() {
                let (s, cart) = match plant {
                    Plant::Spherical => (Spherical::from_array(smp.x), None),
                    Plant::Cartesian => (
                        unwrap_out.sph(&smp.x).map_err(|e| law_msg(&e))?,
                        Some(smp.x),
                    ),
                };
                if k % every != 0 && k + 1 != n {
                    continue;
                }
                let row = match cart {
                    None => row_from(smp.t, &s, Some(smp.u), &g)?,
                    Some(c) => row_with_cart(smp.t, &s, c, Some(smp.u), &g)?,
                };
                rows.push(row);
            }
            Ok(outcome_of(sol.terminal.as_ref(), 0))
        }
    }
}

/// Per-trajectory summary numbers.
#[derive(Clone, Copy, Debug)]
pub struct Summary {
    /// V at the last row.
    pub final_v: f64,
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
    let v0 = tr.rows.first().map_or(f64::NAN, |r| r.v);
    let mut peak = [0.0f64; 3];
    let mut worst = 0.0f64;
    let mut t_1e6 = None;
    for r in &tr.rows {
        for (p, u) in peak.iter_mut().zip(r.u) {
            *p = p.max(u.abs());
        }
        let bound = v0 * (-2.0 * c * r.t).exp();
        if bound > 0.0 && r.t > 0.0 {
            worst = worst.max(r.v / bound);
        }
        if t_1e6.is_none() && r.v <= 1e-6 {
            t_1e6 = Some(r.t);
        }
    }
    Summary {
        final_v: tr.rows.last().map_or(f64::NAN, |r| r.v),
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
            .chain(r.u)
            .chain(std::iter::once(r.v));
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
    if !matches!(variant, Variant::Nominal) && a.plant == Plant::Cartesian {
        return Err(usage(format!(
            "--variant {}: only --plant spherical is supported for the bounded variants",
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
                "--rate {rate} must be finite, > 0 and at least 1 / --t-end"
            )));
        }
    }
    Grid::new(0.0, a.t_end, a.dt_out).map_err(|e| usage(format!("--t-end/--dt-out: {e}")))?;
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
        rate: a.rate,
        variant,
    };
    let trajs: Vec<Trajectory> = ics.iter().map(|ic| simulate_one(ic, &setup)).collect();
    let c = decay_rate(&gains);

    let failure = |e: nh3d_report::OutputError| CliError::Failure(e.to_string());
    for (i, tr) in trajs.iter().enumerate() {
        set.write(&format!("traj_{}.csv", i + 1), traj_csv(tr).as_bytes())
            .map_err(failure)?;
    }
    crate::plot::render_all(&mut set, &trajs, c).map_err(CliError::Failure)?;
    let written = set.commit().map_err(failure)?;

    let mut failed = false;
    let mut report = String::new();
    let _ = writeln!(
        report,
        "nh3d simulate: variant {}, plant {}, {}gains ({}, {}, {}, {}, {}), c = {c}, t_end = {}",
        describe(&variant),
        match a.plant {
            Plant::Spherical => "spherical",
            Plant::Cartesian => "cartesian",
        },
        a.rate.map_or(String::new(), |r| format!("ZOH at {r} Hz, ")),
        gains.k1,
        gains.k2,
        gains.k3,
        gains.k4,
        gains.k5,
        a.t_end
    );
    for (i, tr) in trajs.iter().enumerate() {
        let s = summarize(tr, c);
        let end = match &tr.outcome {
            Outcome::End => format!("reached t = {}", a.t_end),
            Outcome::Converged(t) => format!("V < {V_STOP:e} at t = {t:.4}"),
            Outcome::Failed(m) => {
                failed = true;
                format!("FAILED: {m}")
            }
        };
        let _ = writeln!(
            report,
            "IC {} [{}]: {end}; final V = {:.3e}; V <= 1e-6 at t = {}; peak |v| = {:.4}, |q| = {:.4}, |r| = {:.4}; \
             V <= V(0) exp(-2ct): {} (max V/bound over t > 0: {:.4})",
            i + 1,
            tr.ic.label,
            s.final_v,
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
            let excess = tr
                .rows
                .iter()
                .map(|r| b.excess(r.input(), r.sph[4].cos()))
                .fold(f64::NEG_INFINITY, f64::max);
            let increases = tr
                .rows
                .windows(2)
                .filter(|w| w[1].v > w[0].v * (1.0 + nh3d_certify::V_MONO_TOL))
                .count();
            let _ = writeln!(
                report,
                "  bounded: max input excess over the box at the rows {excess:.3e} (<= 0: inside); \
                 V increased at {increases} output rows; paths: passthrough {}, QP {}, fallback {}, clipped {}",
                tr.paths.passthrough, tr.paths.qp, tr.paths.fallback, tr.paths.clipped
            );
        }
    }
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

fn display_dir(p: &Path) -> String {
    p.canonicalize()
        .unwrap_or_else(|_| p.to_path_buf())
        .display()
        .to_string()
}

fn describe(v: &Variant) -> String {
    let i = v.info();
    match v {
        Variant::Nominal => "nominal".to_owned(),
        _ => format!(
            "{} (v in [{}, {}], |q| <= {}, |r| <= {}{}{}{}{})",
            i.name,
            i.v_min.unwrap_or(f64::NAN),
            i.v_max.unwrap_or(f64::NAN),
            i.q_max.unwrap_or(f64::NAN),
            i.r_max.unwrap_or(f64::NAN),
            i.r_tilde_max
                .map_or(String::new(), |rt| format!(", |r~| <= {rt}")),
            i.range_rate
                .map_or(String::new(), |l| format!(", |v| <= {l} rho")),
            i.alpha.map_or(String::new(), |a| format!(
                ", alpha {a}, kappa {}",
                i.kappa.unwrap_or(f64::NAN)
            )),
            match (v, i.hard_beta) {
                (Variant::Saturated { .. }, Some(b)) => format!(", hard row -kappa min(d*, {b} V)"),
                (Variant::Saturated { .. }, None) => ", hard row -kappa d*".to_owned(),
                _ => String::new(),
            }
        ),
    }
}
