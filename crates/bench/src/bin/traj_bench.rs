//! Per-trajectory cost of the closed loop: nh3d-sim + generated field vs scipy
//! `solve_ivp` (DOP853) and CasADi CVODES, measured in one run.
//!
//! `cargo run --release -p nh3d-bench --bin traj_bench [ROUNDS] [RUST_REPEATS] [PY_REPEATS]`
//! (defaults 5, 200, 15).
//!
//! The trajectory: Theta_1(0) = (1, -pi/2, -3pi/4, pi/4, pi/4), the paper's
//! gains (0.6, 0.5, 0.25, 1, 0.5), t in [0, 60] s, rtol 1e-9, atol 1e-12,
//! output only at t = 60. Every round times `RUST_REPEATS` Rust trajectories
//! (median), then runs `crates/bench/python/traj_reference.py bench
//! --repeats PY_REPEATS` as a subprocess, which times scipy and CVODES
//! interleaved and reports their medians. The table quotes medians over the
//! rounds; the last two lines are `Rust time / other time` (smaller is
//! faster), from those medians.
//!
//! The Python side needs the workspace venv (`.venv/bin/python` with sympy,
//! scipy, casadi) and the `derive` package; if either is missing the binary
//! says so and exits with status 2.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::Instant;

use nh3d_generated::{closed_loop_field, lyapunov, Gains, LawError, Spherical};
use nh3d_sim::{fallible, solve, Grid, Method, Options, Solution};

const THETA1: [f64; 5] = [
    1.0,
    -std::f64::consts::FRAC_PI_2,
    -3.0 * std::f64::consts::FRAC_PI_4,
    std::f64::consts::FRAC_PI_4,
    std::f64::consts::FRAC_PI_4,
];
const T_END: f64 = 60.0;
const RTOL: f64 = 1e-9;
const ATOL: f64 = 1e-12;

fn median(xs: &[f64]) -> f64 {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn trajectory() -> Solution<5> {
    let gains = Gains::PAPER;
    let field = fallible(move |_t, y: &[f64; 5]| -> Result<[f64; 5], LawError> {
        closed_loop_field(&Spherical::from_array(*y), &gains)
    });
    let grid = Grid::new(0.0, T_END, T_END).expect("valid grid");
    solve(
        field,
        black_box(THETA1),
        grid,
        &Options {
            method: Method::Dop853,
            ..Options::with_tolerances(RTOL, ATOL)
        },
        &mut [],
    )
    .expect("the closed loop from Theta_1(0) integrates")
}

/// Median ms per trajectory over `repeats` runs.
fn time_rust(repeats: usize) -> f64 {
    let mut ms = Vec::with_capacity(repeats);
    for _ in 0..repeats {
        let t = Instant::now();
        black_box(trajectory());
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    median(&ms)
}

/// States along the trajectory every 0.1 s (for timing the field alone).
fn trajectory_states() -> Vec<[f64; 5]> {
    let gains = Gains::PAPER;
    let field = fallible(move |_t, y: &[f64; 5]| -> Result<[f64; 5], LawError> {
        closed_loop_field(&Spherical::from_array(*y), &gains)
    });
    let grid = Grid::new(0.0, T_END, 0.1).expect("valid grid");
    let sol = solve(
        field,
        THETA1,
        grid,
        &Options {
            method: Method::Dop853,
            ..Options::with_tolerances(RTOL, ATOL)
        },
        &mut [],
    )
    .expect("the closed loop from Theta_1(0) integrates");
    sol.samples.iter().map(|s| s.1).collect()
}

/// ns per `closed_loop_field` evaluation over `states` (one pass, 20 sweeps).
#[inline(never)]
fn time_field(states: &[[f64; 5]]) -> f64 {
    let gains = Gains::PAPER;
    let t = Instant::now();
    let mut acc = 0.0;
    for _ in 0..20 {
        for s in states {
            let f = closed_loop_field(&Spherical::from_array(*black_box(s)), &gains);
            acc += f.map_or(f64::NAN, |f| f[0]);
        }
    }
    black_box(acc);
    t.elapsed().as_nanos() as f64 / (20 * states.len()) as f64
}

/// Minimal extraction of `"key": number` inside the object `"section": {...}`
/// of the script's JSON (flat, known layout; no JSON dependency needed).
fn json_number(text: &str, section: &str, key: &str) -> Option<f64> {
    let start = text.find(&format!("\"{section}\": {{"))?;
    let body = &text[start..];
    let body = &body[..body.find('}')?];
    let k = body.find(&format!("\"{key}\":"))?;
    let rest = body[k + key.len() + 3..].trim_start();
    let end = rest
        .find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c)))
        .unwrap_or(rest.len());
    rest[..end].parse().ok()
}

struct PyRound {
    scipy_ms: f64,
    scipy_nfev: f64,
    scipy_v: f64,
    cvodes_ms: f64,
    cvodes_nfev: f64,
    cvodes_v: f64,
    raw: String,
}

fn run_python(root: &Path, python: &Path, repeats: usize) -> Result<PyRound, String> {
    let out = Command::new(python)
        .current_dir(root)
        .env("PYTHONPATH", root.join("derive"))
        .args([
            "crates/bench/python/traj_reference.py",
            "bench",
            "--repeats",
            &repeats.to_string(),
        ])
        .output()
        .map_err(|e| format!("could not run {}: {e}", python.display()))?;
    if !out.status.success() {
        return Err(format!(
            "traj_reference.py failed ({}):\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let raw = String::from_utf8_lossy(&out.stdout).into_owned();
    let get = |s: &str, k: &str| {
        json_number(&raw, s, k).ok_or_else(|| format!("no {s}.{k} in the script output:\n{raw}"))
    };
    Ok(PyRound {
        scipy_ms: get("scipy", "median_ms")?,
        scipy_nfev: get("scipy", "nfev")?,
        scipy_v: get("scipy", "final_V")?,
        cvodes_ms: get("cvodes", "median_ms")?,
        cvodes_nfev: get("cvodes", "nfev")?,
        cvodes_v: get("cvodes", "final_V")?,
        raw,
    })
}

fn parse_arg(i: usize, default: usize) -> usize {
    match std::env::args().nth(i) {
        None => default,
        Some(s) => match s.parse::<usize>() {
            Ok(n) => n.max(1),
            Err(_) => {
                eprintln!("traj_bench: argument {i} must be a positive integer, got {s:?}");
                std::process::exit(2);
            }
        },
    }
}

fn main() -> ExitCode {
    let rounds = parse_arg(1, 5);
    let rust_repeats = parse_arg(2, 200);
    let py_repeats = parse_arg(3, 15);
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let root = root.canonicalize().unwrap_or(root);
    let python = root.join(".venv/bin/python");
    let script = root.join("crates/bench/python/traj_reference.py");
    if !python.is_file() {
        eprintln!(
            "traj_bench: no Python venv at {} (needs sympy, scipy, casadi; `cargo xtask setup` makes it from derive/requirements.lock); \
             cannot measure scipy/CVODES",
            python.display()
        );
        return ExitCode::from(2);
    }
    if !script.is_file() || !root.join("derive/derive").is_dir() {
        eprintln!(
            "traj_bench: missing {} or the derive package under {}",
            script.display(),
            root.join("derive").display()
        );
        return ExitCode::from(2);
    }

    let sol = trajectory();
    let (t_fin, y_fin) = sol.last();
    let v_fin = lyapunov(&Spherical::from_array(y_fin), &Gains::PAPER).unwrap_or(f64::NAN);
    let rust_nfev = sol.stats.field_evals;
    time_rust(rust_repeats / 4 + 1); // warm-up

    println!(
        "closed loop from Theta_1(0), t = 0..{T_END} s, rtol {RTOL:e}, atol {ATOL:e}; \
         {rounds} interleaved rounds (Rust x{rust_repeats}, then scipy/CVODES x{py_repeats} each)"
    );
    let states = trajectory_states();
    let (mut rust, mut scipy, mut cvodes) = (Vec::new(), Vec::new(), Vec::new());
    let mut field_ns = Vec::new();
    let mut last = None;
    for r in 0..rounds {
        let rust_ms = time_rust(rust_repeats);
        let fns = time_field(&states);
        let py = match run_python(&root, &python, py_repeats) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("traj_bench: {e}");
                return ExitCode::from(2);
            }
        };
        println!(
            "  round {r}: rust {rust_ms:.4} ms (field alone {fns:.1} ns/eval)  scipy {:.3} ms  cvodes {:.3} ms",
            py.scipy_ms, py.cvodes_ms
        );
        field_ns.push(fns);
        rust.push(rust_ms);
        scipy.push(py.scipy_ms);
        cvodes.push(py.cvodes_ms);
        last = Some(py);
    }
    let py = last.expect("rounds >= 1");
    let (rm, sm, cm) = (median(&rust), median(&scipy), median(&cvodes));
    println!();
    println!(
        "{:<34} {:>12} {:>10} {:>14}",
        "integrator (median of rounds)", "ms/traj", "field evals", "final V"
    );
    println!(
        "{:<34} {:>12.4} {:>10} {:>14.4e}",
        "nh3d-sim DOP853 + generated", rm, rust_nfev, v_fin
    );
    println!(
        "{:<34} {:>12.4} {:>10} {:>14.4e}",
        "scipy solve_ivp DOP853 (math)", sm, py.scipy_nfev, py.scipy_v
    );
    println!(
        "{:<34} {:>12.4} {:>10} {:>14.4e}",
        "CasADi CVODES (SX)", cm, py.cvodes_nfev, py.cvodes_v
    );
    println!();
    println!(
        "rust: t_end {t_fin}, accepted {} rejected {} steps; final state {y_fin:?}",
        sol.stats.accepted_steps, sol.stats.rejected_steps
    );
    let fm = median(&field_ns);
    println!(
        "rust cost split: {rust_nfev} field evals x {fm:.1} ns (closed_loop_field alone, median) = {:.4} ms \
         of {rm:.4} ms; integrator overhead {:.1} ns per field eval",
        rust_nfev as f64 * fm * 1e-6,
        (rm * 1e6 - rust_nfev as f64 * fm) / rust_nfev as f64
    );
    println!(
        "certify estimate: 10,000 trajectories x {rm:.4} ms / 2 cores = {:.2} s (goal <= 5 s)",
        10_000.0 * rm / 1e3 / 2.0
    );
    println!("python report of the last round:\n{}", py.raw.trim_end());
    println!("trajectory_vs_scipy: {:.4}", rm / sm);
    println!("trajectory_vs_cvodes: {:.4}", rm / cm);
    ExitCode::SUCCESS
}
