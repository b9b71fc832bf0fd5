//! Stiff trajectories: nh3d's stiff methods (`Method::Auto` with a
//! finite-difference Jacobian; `Auto`, `Rodas4`, `Radau5` and `AutoRadau5`
//! with the generated analytic Jacobian, `nh3d_certify::NominalField`) and
//! CasADi's CVODES (BDF, Jacobian by AD), side by side in one run.
//!
//! `cargo run --release -p nh3d-bench --bin stiff_bench [ROUNDS] [RUST_REPEATS] [PY_REPEATS]`
//! (defaults 5, 11, 11).
//!
//! The starts are those of `examples/near_singular.rs` with tan zeta0 = 100
//! and 1000: (1, 0.7, -0.4, atan(tan zeta0), 0.3), the paper's gains, t in
//! [0, 30] s, rtol 1e-9, atol 1e-12, output only at t = 30. Each round times
//! `RUST_REPEATS` runs of each nh3d variant per start (median), then runs
//! `crates/bench/python/traj_reference.py stiff --repeats PY_REPEATS` as a
//! subprocess for CVODES. The table quotes medians over the rounds and the
//! counters of one run (they are deterministic), the part of them spent
//! before `Auto`'s switch, and each final state's distance from a reference
//! (Radau5 at rtol 1e-13, atol 1e-16, checked against Rodas4 at rtol 1e-12)
//! and from CVODES's. The last lines are `nh3d time / CVODES time` for the
//! worse of the two starts (smaller is faster), one per variant, and
//! `stiff_vs_cvodes` for the method the runner uses for the nominal law
//! (`nh3d_loop::Policy::method`; the goal of issue 13: <= 0.2).
//!
//! Needs the workspace venv (`.venv/bin/python` with sympy, casadi) and the
//! `derive` package; without them it says so and exits with status 2.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

use nh3d_certify::NominalField;
use nh3d_generated::{
    closed_loop_field, closed_loop_jacobian, lyapunov, Gains, LawError, Spherical,
};
use nh3d_sim::{
    fallible, solve, Grid, Integrator, Method, Options, SimError, Solution, Stats, VectorField,
};

const TANS: [f64; 2] = [100.0, 1000.0];
const T_END: f64 = 30.0;
const RTOL: f64 = 1e-9;
const ATOL: f64 = 1e-12;

fn start(tan_zeta0: f64) -> [f64; 5] {
    [1.0, 0.7, -0.4, tan_zeta0.atan(), 0.3]
}

fn options(method: Method, rtol: f64, atol: f64) -> Options {
    Options {
        method,
        max_steps: 1_000_000,
        ..Options::with_tolerances(rtol, atol)
    }
}

fn run<F: VectorField<5, Error = LawError>>(
    field: F,
    tan_zeta0: f64,
    o: &Options,
) -> Result<Solution<5>, SimError<LawError>> {
    let grid = Grid::new(0.0, T_END, T_END).map_err(SimError::Invalid)?;
    solve(field, start(tan_zeta0), grid, o, &mut [])
}

/// The nominal closed loop without a Jacobian: RODAS differences it.
fn fd_field() -> impl VectorField<5, Error = LawError> {
    fallible(|_t, y: &[f64; 5]| closed_loop_field(&Spherical::from_array(*y), &Gains::PAPER))
}

/// One integrator configuration of the table.
#[derive(Clone, Copy, PartialEq, Eq)]
struct Variant {
    method: Method,
    analytic: bool,
}

/// The configurations measured, in table order.
const VARIANTS: [Variant; 5] = [
    Variant {
        method: Method::Auto,
        analytic: false,
    },
    Variant {
        method: Method::Auto,
        analytic: true,
    },
    Variant {
        method: Method::Rodas4,
        analytic: true,
    },
    Variant {
        method: Method::Radau5,
        analytic: true,
    },
    Variant {
        method: Method::AutoRadau5,
        analytic: true,
    },
];

impl Variant {
    fn name(self) -> String {
        let jac = if self.analytic { "analytic" } else { "FD" };
        format!("nh3d {:?}, {jac} Jacobian", self.method)
    }
}

fn run_variant(v: Variant, tan_zeta0: f64) -> Result<Solution<5>, SimError<LawError>> {
    let o = options(v.method, RTOL, ATOL);
    if v.analytic {
        run(NominalField::new(Gains::PAPER), tan_zeta0, &o)
    } else {
        run(fd_field(), tan_zeta0, &o)
    }
}

/// With a switching method: the counters at the switch (the explicit
/// phase's cost), stepping the same run by hand.
fn stats_at_switch(v: Variant, tan_zeta0: f64) -> Result<Option<Stats>, SimError<LawError>> {
    let mut field = NominalField::new(Gains::PAPER);
    let o = options(v.method, RTOL, ATOL);
    let mut it = Integrator::new(0.0, start(tan_zeta0), &o)?;
    it.start(&mut field, T_END)?;
    let explicit = it.active_method();
    while it.t() < T_END {
        it.step(&mut field, T_END)?;
        if it.active_method() != explicit {
            return Ok(Some(it.stats()));
        }
    }
    Ok(None)
}

/// End times at which the global error is measured (each by its own run,
/// so that every one is a step end, not a dense-output point).
const CHECK_TIMES: [f64; 6] = [1e-4, 1e-2, 0.3, 3.0, 10.0, T_END];

fn run_to(
    v: Variant,
    tan_zeta0: f64,
    t_end: f64,
    rtol: f64,
    atol: f64,
) -> Result<[f64; 5], SimError<LawError>> {
    let grid = Grid::new(0.0, t_end, t_end).map_err(SimError::Invalid)?;
    let o = options(v.method, rtol, atol);
    let sol = if v.analytic {
        solve(
            NominalField::new(Gains::PAPER),
            start(tan_zeta0),
            grid,
            &o,
            &mut [],
        )?
    } else {
        solve(fd_field(), start(tan_zeta0), grid, &o, &mut [])?
    };
    Ok(sol.last().1)
}

/// Reference states at [`CHECK_TIMES`]: Radau5 at rtol 1e-13, atol 1e-16,
/// and the largest distance from Rodas4 at rtol 1e-12, atol 1e-15 (its
/// check; both with the analytic Jacobian).
fn reference(tan_zeta0: f64) -> Result<(Vec<[f64; 5]>, f64), SimError<LawError>> {
    let radau = Variant {
        method: Method::Radau5,
        analytic: true,
    };
    let rodas = Variant {
        method: Method::Rodas4,
        analytic: true,
    };
    let mut refs = Vec::new();
    let mut check = 0.0f64;
    for t in CHECK_TIMES {
        let a = run_to(radau, tan_zeta0, t, 1e-13, 1e-16)?;
        let b = run_to(rodas, tan_zeta0, t, 1e-12, 1e-15)?;
        let d = scaled_diff(&b, &a);
        check = check.max(d);
        refs.push(a);
    }
    Ok((refs, check))
}

/// The largest global error at [`CHECK_TIMES`] in units of the tolerance,
/// `max |y_i - ref_i| / (ATOL + RTOL |ref_i|)`.
fn scaled_global_error(
    v: Variant,
    tan_zeta0: f64,
    refs: &[[f64; 5]],
) -> Result<f64, SimError<LawError>> {
    let mut worst = 0.0f64;
    for (t, r) in CHECK_TIMES.iter().zip(refs) {
        let y = run_to(v, tan_zeta0, *t, RTOL, ATOL)?;
        worst = worst.max(scaled_diff(&y, r));
    }
    Ok(worst)
}

/// `max_i |y_i - r_i| / (ATOL + RTOL |r_i|)`: a distance in units of the
/// bench's tolerance.
fn scaled_diff(y: &[f64; 5], r: &[f64; 5]) -> f64 {
    (0..5)
        .map(|i| (y[i] - r[i]).abs() / (ATOL + RTOL * r[i].abs()))
        .fold(0.0, f64::max)
}

fn max_abs_diff(a: &[f64; 5], b: &[f64; 5]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

fn time_ms(v: Variant, tan_zeta0: f64, repeats: usize) -> Result<f64, SimError<LawError>> {
    let mut ms = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let t0 = Instant::now();
        std::hint::black_box(run_variant(v, tan_zeta0)?);
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    Ok(nh3d_bench::median(&ms))
}

/// Median ns per call of `closed_loop_field` and of `closed_loop_jacobian`
/// over the states of a trajectory (the cost split of the table).
fn per_call_ns(sol: &Solution<5>) -> (f64, f64) {
    let states: Vec<Spherical> = sol
        .samples
        .iter()
        .map(|(_, y)| Spherical::from_array(*y))
        .chain((0..64).map(|k| {
            Spherical::from_array([1.0, 0.7, -0.4, (10.0 + 15.0 * f64::from(k)).atan(), 0.3])
        }))
        .collect();
    let g = Gains::PAPER;
    let time = |f: &dyn Fn(&Spherical) -> f64| {
        let mut ns = Vec::new();
        for _ in 0..15 {
            let t0 = Instant::now();
            let mut acc = 0.0;
            for _ in 0..200 {
                for s in &states {
                    acc += f(std::hint::black_box(s));
                }
            }
            std::hint::black_box(acc);
            ns.push(t0.elapsed().as_secs_f64() * 1e9 / (200 * states.len()) as f64);
        }
        nh3d_bench::median(&ns)
    };
    let field = time(&|s| closed_loop_field(s, &g).map_or(f64::NAN, |f| f[0]));
    let jac = time(&|s| closed_loop_jacobian(s, &g).map_or(f64::NAN, |j| j[2][3]));
    (field, jac)
}

/// CVODES's numbers for one start, from the script's JSON.
#[derive(Clone, Copy, Default)]
struct Cvodes {
    ms: f64,
    nfev: f64,
    njev: f64,
    nlu: f64,
    steps: f64,
    v_ratio: f64,
    xf: [f64; 5],
}

fn number_after(text: &str, key: &str) -> Option<f64> {
    let k = text.find(&format!("\"{key}\":"))?;
    let rest = text[k + key.len() + 3..].trim_start();
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
}

/// The `"xf": [..]` list of one start's JSON.
fn final_state(body: &str) -> Option<[f64; 5]> {
    let k = body.find("\"xf\": [")?;
    let rest = &body[k + 7..];
    let list = &rest[..rest.find(']')?];
    let v: Vec<f64> = list
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()?;
    v.try_into().ok()
}

fn run_python(root: &Path, python: &Path, repeats: usize) -> Result<Vec<Cvodes>, String> {
    let out = Command::new(python)
        .current_dir(root)
        .env("PYTHONPATH", root.join("derive"))
        .args([
            "crates/bench/python/traj_reference.py",
            "stiff",
            "--repeats",
            &repeats.to_string(),
        ])
        .output()
        .map_err(|e| format!("could not run {}: {e}", python.display()))?;
    if !out.status.success() {
        return Err(format!(
            "traj_reference.py stiff failed ({}):\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let raw = String::from_utf8_lossy(&out.stdout).into_owned();
    let mut res = Vec::new();
    for tan in TANS {
        let key = format!("{{\"tan_zeta0\": {tan:.1},");
        let at = raw
            .find(&key)
            .ok_or_else(|| format!("no start {tan} in the script output:\n{raw}"))?;
        let body = &raw[at..];
        let body = &body[..body.find('}').unwrap_or(body.len())];
        let get =
            |k: &str| number_after(body, k).ok_or_else(|| format!("no {k} for {tan} in:\n{raw}"));
        res.push(Cvodes {
            ms: get("median_ms")?,
            nfev: get("nfev")?,
            njev: get("njev")?,
            nlu: get("nlu")?,
            steps: get("steps")?,
            v_ratio: get("final_V_ratio")?,
            xf: final_state(body).ok_or_else(|| format!("no xf for {tan} in:\n{raw}"))?,
        });
    }
    Ok(res)
}

fn parse_arg(i: usize, default: usize) -> usize {
    match std::env::args().nth(i) {
        None => default,
        Some(s) => match s.parse::<usize>() {
            Ok(n) => n.max(1),
            Err(_) => {
                eprintln!("stiff_bench: argument {i} must be a positive integer, got {s:?}");
                std::process::exit(2);
            }
        },
    }
}

fn v_ratio(sol: &Solution<5>, tan_zeta0: f64) -> f64 {
    let g = Gains::PAPER;
    let (_, y) = sol.last();
    match (
        lyapunov(&Spherical::from_array(y), &g),
        lyapunov(&Spherical::from_array(start(tan_zeta0)), &g),
    ) {
        (Ok(v), Ok(v0)) => v / v0,
        _ => f64::NAN,
    }
}

fn main() -> ExitCode {
    let rounds = parse_arg(1, 5);
    let rust_repeats = parse_arg(2, 11);
    let py_repeats = parse_arg(3, 11);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let root = root.canonicalize().unwrap_or(root);
    let python = root.join(".venv/bin/python");
    if !python.is_file() || !root.join("derive/derive").is_dir() {
        eprintln!(
            "stiff_bench: no Python venv at {} or no derive package (`cargo xtask setup`); cannot measure CVODES",
            python.display()
        );
        return ExitCode::from(2);
    }
    let nv = VARIANTS.len();
    // One run of each for the counters (deterministic) and a warm-up.
    let mut sols = Vec::new();
    let mut switch_stats = Vec::new();
    let mut refs = Vec::new();
    let mut scaled = Vec::new();
    for tan in TANS {
        for v in VARIANTS {
            match (run_variant(v, tan), stats_at_switch(v, tan)) {
                (Ok(s), Ok(sw)) => {
                    sols.push(s);
                    switch_stats.push(sw);
                }
                (Err(e), _) | (_, Err(e)) => {
                    eprintln!("stiff_bench: tan zeta0 {tan}, {}: {e}", v.name());
                    return ExitCode::FAILURE;
                }
            }
        }
        match reference(tan) {
            Ok(r) => {
                for v in VARIANTS {
                    match scaled_global_error(v, tan, &r.0) {
                        Ok(e) => scaled.push(e),
                        Err(e) => {
                            eprintln!("stiff_bench: tan zeta0 {tan}, {}: {e}", v.name());
                            return ExitCode::FAILURE;
                        }
                    }
                }
                refs.push(r);
            }
            Err(e) => {
                eprintln!("stiff_bench: tan zeta0 {tan}, reference: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    println!(
        "near-singular starts (1, 0.7, -0.4, atan T, 0.3), paper gains, t = 0..{T_END} s, rtol {RTOL:e}, atol {ATOL:e}; \
         {rounds} interleaved rounds (nh3d x{rust_repeats} per variant and start, then CVODES x{py_repeats})"
    );
    let mut ms = vec![Vec::new(); nv * TANS.len()];
    let mut cv = vec![Vec::new(); TANS.len()];
    let mut cv_last = Vec::new();
    for r in 0..rounds {
        let mut line = format!("  round {r}:");
        for (i, tan) in TANS.iter().enumerate() {
            for (j, v) in VARIANTS.iter().enumerate() {
                match time_ms(*v, *tan, rust_repeats) {
                    Ok(t) => {
                        ms[nv * i + j].push(t);
                        line += &format!(" {t:.2}");
                    }
                    Err(e) => {
                        eprintln!("stiff_bench: {e}");
                        return ExitCode::FAILURE;
                    }
                }
            }
        }
        match run_python(&root, &python, py_repeats) {
            Ok(c) => {
                for (i, x) in c.iter().enumerate() {
                    cv[i].push(x.ms);
                    line += &format!(" | T={} cvodes {:.2}", TANS[i], x.ms);
                }
                cv_last = c;
            }
            Err(e) => {
                eprintln!("stiff_bench: {e}");
                return ExitCode::from(2);
            }
        }
        println!("{line} ms");
    }
    println!();
    println!(
        "{:<8} {:<36} {:>9} {:>8} {:>9} {:>6} {:>7} {:>6} {:>10} {:>10} {:>10} {:>8} {:>7}",
        "tan z0",
        "integrator",
        "ms (med)",
        "f evals",
        "Jacobians",
        "LUs",
        "steps",
        "rej.",
        "V(30)/V(0)",
        "|y - ref|",
        "|y - cvo|",
        "glob/tol",
        "vs cvo"
    );
    let mut worst = vec![0.0f64; nv];
    for (i, tan) in TANS.iter().enumerate() {
        let c = &cv_last[i];
        let cm = nh3d_bench::median(&cv[i]);
        let (ref_states, ref_check) = &refs[i];
        let y_ref = ref_states[CHECK_TIMES.len() - 1];
        for (j, v) in VARIANTS.iter().enumerate() {
            let s = &sols[nv * i + j];
            let st = s.stats;
            let jac = if v.analytic {
                format!("{}a", st.analytic_jacobian_evals)
            } else {
                format!("{}fd", st.jacobian_evals - st.analytic_jacobian_evals)
            };
            let m = nh3d_bench::median(&ms[nv * i + j]);
            let y = s.last().1;
            println!(
                "{:<8} {:<36} {:>9.3} {:>8} {:>9} {:>6} {:>7} {:>6} {:>10.3e} {:>10.2e} {:>10.2e} {:>8.2} {:>7.3}",
                tan,
                v.name(),
                m,
                st.field_evals,
                jac,
                st.lu_decompositions,
                st.accepted_steps,
                st.rejected_steps,
                v_ratio(s, *tan),
                max_abs_diff(&y, &y_ref),
                max_abs_diff(&y, &c.xf),
                scaled[nv * i + j],
                m / cm
            );
            worst[j] = worst[j].max(m / cm);
        }
        println!(
            "{:<8} {:<36} {:>9.3} {:>8} {:>9} {:>6} {:>7} {:>6} {:>10.3e} {:>10.2e} {:>10} {:>8} {:>7}",
            tan,
            "CasADi CVODES (BDF, AD Jacobian)",
            cm,
            c.nfev,
            format!("{}ad", c.njev),
            c.nlu,
            c.steps,
            "-",
            c.v_ratio,
            max_abs_diff(&c.xf, &y_ref),
            "-",
            "-",
            "1"
        );
        println!(
            "{tan:<8} reference: Radau5 rtol 1e-13 vs Rodas4 rtol 1e-12 differ by at most {ref_check:.3} (tol units) at t = {CHECK_TIMES:?}; \
             glob/tol: max over those t of |y - ref| / (atol + rtol |ref|)"
        );
        for (j, v) in VARIANTS.iter().enumerate() {
            if let (Some(sw), Some(t_sw)) = (
                switch_stats[nv * i + j],
                sols[nv * i + j].stats.stiff_switch_t,
            ) {
                let all = sols[nv * i + j].stats;
                println!(
                    "{tan:<8} {}: switch at t = {t_sw:.3e}; before it {} steps ({} rejected), {} field evals ({:.0}% of the run's)",
                    v.name(),
                    sw.accepted_steps,
                    sw.rejected_steps,
                    sw.field_evals,
                    100.0 * sw.field_evals as f64 / all.field_evals as f64
                );
            }
        }
    }
    let last = &sols[nv * (TANS.len() - 1) + 1];
    let (f_ns, j_ns) = per_call_ns(last);
    println!();
    // Per call, in a loop (the wall times above also carry the LU, the
    // solves and the step control, and on a loaded machine preemption).
    println!(
        "per call: closed_loop_field {f_ns:.1} ns, closed_loop_jacobian {j_ns:.1} ns \
         (a finite-difference Jacobian is N + 1 = 6 field calls, {:.1} ns)",
        6.0 * f_ns
    );
    println!();
    let policy = nh3d_loop::Policy::method(nh3d_loop::Timing::Continuous, true);
    let mut kept = None;
    for (j, v) in VARIANTS.iter().enumerate() {
        println!("{}: worse ratio to CVODES {:.4}", v.name(), worst[j]);
        if v.analytic && v.method == policy {
            kept = Some(worst[j]);
        }
    }
    match kept {
        Some(r) => {
            println!("stiff_vs_cvodes: {r:.4}   (nh3d_loop::Policy::method = {policy:?}, analytic Jacobian)");
            ExitCode::SUCCESS
        }
        None => {
            eprintln!("stiff_bench: the policy's method {policy:?} is not among the variants");
            ExitCode::FAILURE
        }
    }
}
