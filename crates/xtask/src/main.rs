//! `cargo xtask <command>`: see `cargo xtask --help`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use xtask::codegen::{self, CodegenOptions};
use xtask::test_cmd::{self, TestCtx};
use xtask::{project_root, python, Error, TempDir};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "nh3d project automation")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Create .venv/ from the hashed lock derive/requirements.lock (idempotent; a fresh venv when the lock or the interpreter changed).
    Setup,
    /// Recompile derive/requirements.lock from the pins in derive/pyproject.toml (needs the network).
    Lock,
    /// Run the derivation: writes ir.json, certificate.md, certificate.json to DIR.
    Derive {
        /// Output directory (default: a fresh temp dir, printed and kept).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Discharge the proof obligations (`python -m derive prove`).
    Prove,
    /// Derive the IR and certificate, and render the generated crate.
    Codegen {
        /// Do not write; fail listing every file that is not up to date.
        #[arg(long)]
        check: bool,
        /// Render from the committed generated/ir.json (no Python).
        #[arg(long)]
        skip_derive: bool,
    },
    /// Render each report page (certify, bounded, select, robustness) to PNG
    /// with headless Chromium, 1300x1500 px (installs Debian's chromium when
    /// missing). Not part of `test`.
    Screenshots {
        /// Root of the command outputs (out/certify/report.html, ...).
        #[arg(long, default_value = "out")]
        pages: PathBuf,
        /// Where the PNGs go.
        #[arg(long, default_value = "out/screenshots")]
        out: PathBuf,
        /// Write the pages first with quick runs (nh3d report --samples 200,
        /// nh3d select on examples/select/park_auv.toml, nh3d-robustness --quick).
        #[arg(long)]
        generate: bool,
    },
    /// The project's single test command (all steps, with a summary).
    Test {
        /// `cargo test --workspace --release` instead of a debug build.
        #[arg(long)]
        release: bool,
        /// Run the remaining steps after a failure.
        #[arg(long)]
        keep_going: bool,
        /// Run only the steps whose name contains this text (repeatable),
        /// e.g. `--step clippy --step fmt`.
        #[arg(long, value_name = "TEXT")]
        step: Vec<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let root = project_root();
    let result: Result<u8, Error> = match cli.command {
        Cmd::Setup => python::setup(&root).map(|_| 0),
        Cmd::Lock => python::lock(&root).map(|_| 0),
        Cmd::Derive { out } => (|| {
            let dir = match out {
                Some(d) => {
                    std::fs::create_dir_all(&d)?;
                    d
                }
                None => TempDir::new("nh3d-derive")?.keep(),
            };
            python::derive_emit(&root, &dir)?;
            println!("{}", dir.display());
            Ok(0)
        })(),
        Cmd::Prove => python::prove(&root).map(|code| u8::try_from(code).unwrap_or(1)),
        Cmd::Codegen { check, skip_derive } => {
            codegen::codegen(&root, CodegenOptions { check, skip_derive }).map(|()| 0)
        }
        Cmd::Screenshots {
            pages,
            out,
            generate,
        } => xtask::screenshots::run(
            &root,
            &xtask::screenshots::Options {
                pages,
                out,
                generate,
            },
        )
        .map(|_| 0),
        Cmd::Test {
            release,
            keep_going,
            step,
        } => (|| {
            let ctx = TestCtx { root, release };
            let steps = test_cmd::select_steps(test_cmd::STEPS, &step)?;
            test_cmd::run(&ctx, &steps, keep_going).map(|()| 0)
        })(),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
