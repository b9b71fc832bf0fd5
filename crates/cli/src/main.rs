//! `nh3d`: command line of the nh3d project.
//!
//! * `nh3d eval` evaluates the feedback law of Theorem 1 on CSV rows read
//!   from standard input.
//! * `nh3d simulate` reproduces the paper's simulation section (three
//!   initial conditions, the paper's gains), writing one CSV per trajectory
//!   and the figures as PNG and SVG.
//!
//! * `nh3d certify` runs the Monte Carlo certification of Theorem 1 and
//!   writes `report.html`, `summary.json` (the same bytes for the same
//!   seed), `timing.json` and the SVG figures; `--shard K/N` runs one of N
//!   parts into a partial result, `nh3d certify merge` combines them.
//! * `nh3d report` = `simulate` into `DIR/simulate` + `certify` into
//!   `DIR/certify`, the report showing the paper figures.
//! * `nh3d select --config FILE.toml` ranks the candidate variants under
//!   given actuator limits and recommends one.
//!
//! Exit codes: 0 success, 1 a row or a trajectory failed, 2 a usage error
//! (bad option, bad header), 3 an I/O error on standard input or output
//! (`nh3d eval`: closed or failing stdout; a reader that stops early, as
//! `| head` does, ends the run quietly with 0).

mod args;
mod bounded;
mod certify;
mod eval;
mod plot;
mod select;
mod simulate;
mod traj;

use std::io::Write;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Proved feedback law for a 3D nonholonomic vehicle: evaluation and simulation.
#[derive(Parser, Debug)]
#[command(
    name = "nh3d",
    version,
    about,
    after_help = "Exit codes: 0 success; 1 a row, trajectory or check failed; \
                  2 usage error (bad option, header or config); \
                  3 I/O error on standard input or output."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Evaluate the law on CSV rows from stdin (header
    /// `rho,delta,gamma,zeta,theta`, or `x,y,z,psi,theta` with
    /// `--frame cartesian`); writes the rows plus
    /// `v,q,r_tilde,r,V,e1,e2,status` to stdout.
    Eval(eval::EvalArgs),
    /// Simulate the closed loop (default: the paper's three initial
    /// conditions and gains) and write trajectories and figures.
    Simulate(simulate::SimulateArgs),
    /// Monte Carlo certification of Theorem 1 (default 10 000 samples):
    /// writes DIR/report.html, DIR/summary.json and the figures
    /// (`--shard K/N` and `nh3d certify merge` split it over machines).
    Certify(certify::CertifyArgs),
    /// `simulate` into DIR/simulate and `certify` into DIR/certify; the
    /// certification report shows the simulation figures.
    Report(certify::ReportArgs),
    /// Choose a variant (nominal gains, bounded CLF-QP, clipped) under the
    /// actuator limits, region and requirements of a TOML config; writes a
    /// ranked table, ranking.json and a Pareto plot. Exit 2 if none qualifies.
    Select(nh3d_select::SelectArgs),
}

/// A usage error (exit code 2) or a run-time failure (exit code 1).
#[derive(Debug)]
pub enum CliError {
    /// Bad arguments or input format: exit code 2.
    Usage(String),
    /// Something failed while running: exit code 1.
    Failure(String),
    /// Reading standard input or writing standard output failed: exit code 3.
    Io(String),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    nh3d_report::register_fonts();
    let result = match cli.command {
        Command::Eval(a) => eval::run(&a),
        Command::Simulate(a) => simulate::run(&a),
        Command::Certify(a) => certify::run_certify(&a),
        Command::Report(a) => certify::run_report(&a),
        Command::Select(a) => select::run_select(&a),
    };
    match result {
        Ok(code) => code,
        Err(CliError::Usage(msg)) => {
            let _ = writeln!(std::io::stderr(), "nh3d: error: {msg}");
            ExitCode::from(2)
        }
        Err(CliError::Failure(msg)) => {
            let _ = writeln!(std::io::stderr(), "nh3d: error: {msg}");
            ExitCode::from(1)
        }
        Err(CliError::Io(msg)) => {
            let _ = writeln!(std::io::stderr(), "nh3d: error: {msg}");
            ExitCode::from(3)
        }
    }
}
