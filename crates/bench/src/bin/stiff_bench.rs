//! Stiff trajectories: nh3d `Method::Auto` with a finite-difference Jacobian,
//! with the generated analytic Jacobian (`nh3d_certify::NominalField`), and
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
//! counters of one run (they are deterministic). The last lines are
//! `nh3d time / CVODES time` for the worse of the two starts (smaller is
//! faster): `stiff_vs_cvodes` with the analytic Jacobian (the goal of
//! issue 13: <= 0.2), `stiff_fd_vs_cvodes` with finite differences.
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
use nh3d_sim::{fallible, solve, Grid, Method, Options, SimError, Solution, VectorField};

const TANS: [f64; 2] = [100.0, 1000.0];
const T_END: f64 = 30.0;
const RTOL: f64 = 1e-9;
const ATOL: f64 = 1e-12;

fn start(tan_zeta0: f64) -> [f64; 5] {
    [1.0, 0.7, -0.4, tan_zeta0.atan(), 0.3]
}

fn options() -> Options {
    Options {
        method: Method::Auto,
        max_steps: 1_000_000,
        ..Options::with_tolerances(RTOL, ATOL)
    }
}

fn run<F: VectorField<5, Error = LawError>>(
    field: F,
    tan_zeta0: f64,
) -> Result<Solution<5>, SimError<LawError>> {
    let grid = Grid::new(0.0, T_END, T_END).map_err(SimError::Invalid)?;
    solve(field, start(tan_zeta0), grid, &options(), &mut [])
}

/// The nominal closed loop without a Jacobian: RODAS differences it.
fn fd_field() -> impl VectorField<5, Error = LawError> {
    fallible(|_t, y: &[f64; 5]| closed_loop_field(&Spherical::from_array(*y), &Gains::PAPER))
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Variant {
    FiniteDifference,
    Analytic,
}

fn run_variant(v: Variant, tan_zeta0: f64) -> Result<Solution<5>, SimError<LawError>> {
    match v {
        Variant::FiniteDifference => run(fd_field(), tan_zeta0),
        Variant::Analytic => run(NominalField::new(Gains::PAPER), tan_zeta0),
    }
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
}

fn number_after(text: &str, key: &str) -> Option<f64> {
    let k = text.find(&format!("\"{key}\":"))?;
    let rest = text[k + key.len() + 3..].trim_start();
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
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
    let variants = [Variant::FiniteDifference, Variant::Analytic];
    // One run of each for the counters (deterministic) and a warm-up.
    let mut sols = Vec::new();
    for tan in TANS {
        for v in variants {
            match run_variant(v, tan) {
                Ok(s) => sols.push(s),
                Err(e) => {
                    eprintln!("stiff_bench: tan zeta0 {tan}: {e}");
                    return ExitCode::FAILURE;
                }
            }
        }
    }
    println!(
        "near-singular starts (1, 0.7, -0.4, atan T, 0.3), paper gains, t = 0..{T_END} s, rtol {RTOL:e}, atol {ATOL:e}; \
         {rounds} interleaved rounds (nh3d x{rust_repeats} per variant and start, then CVODES x{py_repeats})"
    );
    let mut ms = vec![Vec::new(); 4];
    let mut cv = vec![Vec::new(); 2];
    let mut cv_last = Vec::new();
    for r in 0..rounds {
        let mut line = format!("  round {r}:");
        for (i, tan) in TANS.iter().enumerate() {
            for (j, v) in variants.iter().enumerate() {
                match time_ms(*v, *tan, rust_repeats) {
                    Ok(t) => {
                        ms[2 * i + j].push(t);
                        let name = if *v == Variant::Analytic { "an" } else { "fd" };
                        line += &format!(" T={tan} {name} {t:.3} ms");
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
                    line += &format!(" T={} cvodes {:.3} ms", TANS[i], x.ms);
                }
                cv_last = c;
            }
            Err(e) => {
                eprintln!("stiff_bench: {e}");
                return ExitCode::from(2);
            }
        }
        println!("{line}");
    }
    println!();
    println!(
        "{:<8} {:<30} {:>10} {:>9} {:>9} {:>7} {:>8} {:>8} {:>12}",
        "tan z0",
        "integrator",
        "ms (med)",
        "f evals",
        "Jacobians",
        "LUs",
        "steps",
        "rejected",
        "V(30)/V(0)"
    );
    let (mut worst, mut worst_fd) = (0.0f64, 0.0f64);
    for (i, tan) in TANS.iter().enumerate() {
        for (j, name) in ["nh3d Auto, FD Jacobian", "nh3d Auto, analytic Jacobian"]
            .iter()
            .enumerate()
        {
            let s = &sols[2 * i + j];
            let st = s.stats;
            let jac = if j == 1 {
                format!("{}a", st.analytic_jacobian_evals)
            } else {
                format!("{}fd", st.jacobian_evals - st.analytic_jacobian_evals)
            };
            println!(
                "{:<8} {:<30} {:>10.3} {:>9} {:>9} {:>7} {:>8} {:>8} {:>12.3e}",
                tan,
                name,
                nh3d_bench::median(&ms[2 * i + j]),
                st.field_evals,
                jac,
                st.lu_decompositions,
                st.accepted_steps,
                st.rejected_steps,
                v_ratio(s, *tan)
            );
        }
        let c = cv_last[i];
        let cm = nh3d_bench::median(&cv[i]);
        println!(
            "{:<8} {:<30} {:>10.3} {:>9} {:>9} {:>7} {:>8} {:>8} {:>12.3e}",
            tan,
            "CasADi CVODES (BDF, AD Jac.)",
            cm,
            c.nfev,
            format!("{}ad", c.njev),
            c.nlu,
            c.steps,
            "-",
            c.v_ratio
        );
        let (_, y_fd) = sols[2 * i].last();
        let (_, y_an) = sols[2 * i + 1].last();
        let d = y_fd
            .iter()
            .zip(&y_an)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        println!(
            "{:<8} switch to RODAS at t = {:?} (FD) / {:?} (analytic); max |y_FD(30) - y_analytic(30)| = {d:.3e}",
            tan, sols[2 * i].stats.stiff_switch_t, sols[2 * i + 1].stats.stiff_switch_t
        );
        worst = worst.max(nh3d_bench::median(&ms[2 * i + 1]) / cm);
        worst_fd = worst_fd.max(nh3d_bench::median(&ms[2 * i]) / cm);
    }
    let (f_ns, j_ns) = per_call_ns(&sols[3]);
    println!();
    // Per call, in a loop (the wall times above also carry the LU, the
    // solves and the step control, and on a loaded machine preemption).
    println!(
        "per call: closed_loop_field {f_ns:.1} ns, closed_loop_jacobian {j_ns:.1} ns \
         (a finite-difference Jacobian is N + 1 = 6 field calls, {:.1} ns)",
        6.0 * f_ns
    );
    println!();
    println!("stiff_fd_vs_cvodes: {worst_fd:.4}");
    println!("stiff_vs_cvodes: {worst:.4}");
    ExitCode::SUCCESS
}
