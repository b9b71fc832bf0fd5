//! `cargo xtask test`: the project's single test command. The steps are the
//! [`STEPS`] table; add a step there (a name and a function) and it is run,
//! reported and summarised like the others.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use crate::codegen::{self, CodegenOptions};
use crate::{python, Error};

/// Context shared by the steps.
#[derive(Clone, Debug)]
pub struct TestCtx {
    /// Workspace root.
    pub root: PathBuf,
    /// `cargo test --release` instead of a debug build.
    pub release: bool,
}

/// One step of `cargo xtask test`.
pub struct Step {
    /// Header and summary name.
    pub name: &'static str,
    /// The step.
    pub run: fn(&TestCtx) -> Result<(), Error>,
}

/// Every step, in order. This is the one list: README and CI call
/// `cargo xtask test` and nothing else.
pub const STEPS: &[Step] = &[
    Step {
        name: "setup (.venv from the hashed lock derive/requirements.lock)",
        run: step_setup,
    },
    Step {
        name: "pytest derive/tests",
        run: step_pytest,
    },
    Step {
        name: "ruff check derive (lint rules in derive/pyproject.toml, with a canary)",
        run: step_ruff,
    },
    Step {
        name: "cargo xtask codegen --check",
        run: step_codegen_check,
    },
    Step {
        name:
            "standalone generated crate: a copy of generated/ builds offline outside the workspace",
        run: step_standalone_generated,
    },
    Step {
        name: "generated crate on the toolchain of its declared rust-version (Debian's cargo-web)",
        run: step_generated_on_declared_toolchain,
    },
    Step {
        name: "cargo test --workspace",
        run: step_cargo_test,
    },
    Step {
        name: "no_std build: cargo build -p nh3d-generated -p nh3d-onboard --no-default-features",
        run: step_no_std,
    },
    Step {
        name: "cargo clippy --workspace --all-targets -- -D warnings",
        run: step_clippy,
    },
    Step {
        name: "cargo fmt --all --check",
        run: step_fmt,
    },
    Step {
        name: "cargo doc --workspace --no-deps, rustdoc warnings denied",
        run: step_doc,
    },
    Step {
        name:
            "no-panic proof: probe binaries, profile nopanic (fat LTO): generated, reference, on-board filter, C ABI",
        run: step_no_panic,
    },
    Step {
        name: "licence check (cargo metadata, offline)",
        run: step_licenses,
    },
    Step {
        name: "rust-version check (every member >= its locked dependencies)",
        run: step_msrv,
    },
];

fn step_setup(ctx: &TestCtx) -> Result<(), Error> {
    python::setup(&ctx.root).map(|_| ())
}

fn step_pytest(ctx: &TestCtx) -> Result<(), Error> {
    python::pytest(&ctx.root)
}

fn step_ruff(ctx: &TestCtx) -> Result<(), Error> {
    python::ruff(&ctx.root)
}

fn step_codegen_check(ctx: &TestCtx) -> Result<(), Error> {
    codegen::codegen(
        &ctx.root,
        CodegenOptions {
            check: true,
            skip_derive: false,
        },
    )
}

fn step_cargo_test(ctx: &TestCtx) -> Result<(), Error> {
    let mut args = vec!["test", "--workspace"];
    if ctx.release {
        args.push("--release");
    }
    cargo(&ctx.root, &args)
}

fn step_no_std(ctx: &TestCtx) -> Result<(), Error> {
    cargo(
        &ctx.root,
        &[
            "build",
            "-p",
            "nh3d-generated",
            "-p",
            "nh3d-onboard",
            "--no-default-features",
        ],
    )
}

/// Run `cargo <args>` from `root` (the cargo that runs xtask, if known).
pub fn cargo(root: &Path, args: &[&str]) -> Result<(), Error> {
    cargo_with_env(root, args, &[])
}

/// [`cargo`] with extra environment variables for that call.
pub fn cargo_with_env(root: &Path, args: &[&str], env: &[(&str, &str)]) -> Result<(), Error> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let shown: String = env.iter().map(|(k, v)| format!("{k}='{v}' ")).collect();
    eprintln!("$ {shown}cargo {}", args.join(" "));
    let status = Command::new(&cargo)
        .args(args)
        .envs(env.iter().copied())
        .current_dir(root)
        .status()
        .map_err(|e| Error::msg(format!("could not run cargo: {e}")))?;
    if status.success() {
        Ok(())
    } else {
        Err(Error::msg(format!(
            "`cargo {}` failed ({status})",
            args.join(" ")
        )))
    }
}

/// The steps whose name contains one of `filters` (all of them when
/// `filters` is empty), in table order.
///
/// # Errors
/// A filter that matches no step, with the list of step names.
pub fn select_steps<'a>(steps: &'a [Step], filters: &[String]) -> Result<Vec<&'a Step>, Error> {
    if filters.is_empty() {
        return Ok(steps.iter().collect());
    }
    if let Some(f) = filters
        .iter()
        .find(|f| !steps.iter().any(|s| s.name.contains(f.as_str())))
    {
        let names: Vec<&str> = steps.iter().map(|s| s.name).collect();
        return Err(Error::msg(format!(
            "--step `{f}` matches no step; the steps are:\n  {}",
            names.join("\n  ")
        )));
    }
    Ok(steps
        .iter()
        .filter(|s| filters.iter().any(|f| s.name.contains(f.as_str())))
        .collect())
}

/// Run the steps; stop at the first failure unless `keep_going`. Prints a
/// header per step and a final summary line; `Err` if any step failed.
pub fn run(ctx: &TestCtx, steps: &[&Step], keep_going: bool) -> Result<(), Error> {
    let total = steps.len();
    let mut passed = Vec::new();
    let mut failed = Vec::new();
    let start = Instant::now();
    for (i, step) in steps.iter().enumerate() {
        eprintln!("\n==== [{}/{total}] {} ====", i + 1, step.name);
        let t = Instant::now();
        match (step.run)(ctx) {
            Ok(()) => {
                eprintln!(
                    "---- ok: {} ({:.1} s)",
                    step.name,
                    t.elapsed().as_secs_f64()
                );
                passed.push(step.name);
            }
            Err(e) => {
                eprintln!(
                    "---- FAILED: {} ({:.1} s)\n{e}",
                    step.name,
                    t.elapsed().as_secs_f64()
                );
                failed.push(step.name);
                if !keep_going {
                    break;
                }
            }
        }
    }
    let skipped = total - passed.len() - failed.len();
    let secs = start.elapsed().as_secs_f64();
    if failed.is_empty() {
        eprintln!("\nxtask test: all {total} steps passed ({secs:.1} s)");
        Ok(())
    } else {
        let summary = format!(
            "xtask test: {} passed, {} failed, {skipped} skipped of {total} ({secs:.1} s); failed: {}",
            passed.len(),
            failed.len(),
            failed.join("; ")
        );
        eprintln!("\n{summary}");
        Err(Error::msg(summary))
    }
}

fn step_no_panic(ctx: &TestCtx) -> Result<(), Error> {
    // no-panic turns any panic path left in a checked function into a link
    // error, so building (linking) the probe is the proof; running it is a
    // smoke test.
    cargo(
        &ctx.root,
        &[
            "run",
            "--profile",
            "nopanic",
            "-p",
            "nh3d-conformance",
            "--features",
            "no-panic",
            "--bin",
            "nopanic_probe",
        ],
    )?;
    // The on-board bounded filter (exact QP solver, hold check): same proof.
    cargo(
        &ctx.root,
        &[
            "run",
            "--profile",
            "nopanic",
            "-p",
            "nh3d-onboard",
            "--features",
            "no-panic",
            "--example",
            "nopanic_probe",
        ],
    )?;
    // The C ABI: same proof for every extern "C" function.
    cargo(
        &ctx.root,
        &[
            "run",
            "--profile",
            "nopanic",
            "-p",
            "nh3d-ffi",
            "--features",
            "no-panic",
            "--example",
            "nopanic_probe",
        ],
    )?;
    no_panic_canary(&ctx.root)
}

/// The companion of the no-panic proof: a binary with a reachable panic under
/// `#[no_panic]` must fail to link, with no-panic's diagnostic.
fn no_panic_canary(root: &Path) -> Result<(), Error> {
    let args = [
        "build",
        "--profile",
        "nopanic",
        "-p",
        "nh3d-conformance",
        "--features",
        "no-panic-canary",
        "--bin",
        "nopanic_canary",
    ];
    eprintln!("$ cargo {} (must fail)", args.join(" "));
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let out = Command::new(&cargo)
        .args(args)
        .current_dir(root)
        .output()
        .map_err(|e| Error::msg(format!("could not run cargo: {e}")))?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !out.status.success() && stderr.contains("detected panic in function `fourth`") {
        eprintln!("no-panic canary: link failed as it must (panic detected in `fourth`)");
        Ok(())
    } else {
        Err(Error::msg(format!(
            "the no-panic canary did not fail as expected (status {}); the proof may be vacuous:\n{stderr}",
            out.status
        )))
    }
}

fn step_clippy(ctx: &TestCtx) -> Result<(), Error> {
    cargo(
        &ctx.root,
        &[
            "clippy",
            "--workspace",
            "--all-targets",
            "--",
            "-D",
            "warnings",
        ],
    )
}

fn step_fmt(ctx: &TestCtx) -> Result<(), Error> {
    cargo(&ctx.root, &["fmt", "--all", "--check"])?;
    // The generated crate's hand-written Rust lives in `.rs` files under
    // templates/ that no crate root reaches, so `cargo fmt` skips them.
    for file in crate::render::RUST_TEMPLATE_SOURCES {
        let path = ctx.root.join("crates/xtask/templates").join(file);
        let text = std::fs::read_to_string(&path)?;
        if crate::render::rustfmt(&text, &ctx.root, file)? != text {
            return Err(Error::msg(format!(
                "{} is not rustfmt-formatted: run `rustfmt --edition 2021 < {0}` and keep its output",
                path.display()
            )));
        }
    }
    Ok(())
}

/// The API docs build without a warning (broken intra-doc links, bad code
/// blocks): `RUSTDOCFLAGS=-D warnings` for this one cargo call.
fn step_doc(ctx: &TestCtx) -> Result<(), Error> {
    cargo_with_env(
        &ctx.root,
        &["doc", "--workspace", "--no-deps"],
        &[("RUSTDOCFLAGS", "-D warnings")],
    )
}

/// Offline equivalent of `cargo deny check licenses` on the pinned lock file
/// ([`crate::licenses`]). Advisory checks (`cargo deny check advisories`,
/// `cargo audit`) need the RustSec advisory database, which cannot be
/// fetched in this offline environment, so they are not run.
fn step_licenses(ctx: &TestCtx) -> Result<(), Error> {
    crate::licenses::check(&ctx.root)
}

/// Every member's `rust-version` is at least that of every locked dependency
/// it pulls in ([`crate::msrv`]).
fn step_msrv(ctx: &TestCtx) -> Result<(), Error> {
    crate::msrv::check(&ctx.root)
}

/// Users take `generated/` out of this workspace: a copy in a temporary
/// directory (no workspace above it) must build offline, from the crates
/// cargo has already fetched, with and without the `std` feature.
fn step_standalone_generated(ctx: &TestCtx) -> Result<(), Error> {
    let tmp = crate::TempDir::new("nh3d-standalone")?;
    let dest = tmp.path().join("nh3d-generated");
    copy_dir(&ctx.root.join("generated"), &dest)?;
    let target = tmp.path().join("target");
    let target = target.to_string_lossy();
    cargo(&dest, &["build", "--offline", "--target-dir", &target])?;
    cargo(
        &dest,
        &[
            "build",
            "--offline",
            "--no-default-features",
            "--target-dir",
            &target,
        ],
    )
}

/// An API one release newer than the generated crate's declared
/// `rust-version` (`f64::next_up`, stable since 1.86): the canary crate that
/// uses it must fail to build on the declared toolchain, or that toolchain
/// checks nothing.
const CANARY_API: (crate::msrv::RustVersion, &str) = (
    crate::msrv::RustVersion(1, 86, 0),
    "//! Canary of the rust-version build check.\n\
     /// Uses an API stabilised after the declared release.\n\
     pub fn next(x: f64) -> f64 {\n    x.next_up()\n}\n",
);

/// The generated crate declares `rust-version` =
/// [`GENERATED_RUST_VERSION`](crate::render::GENERATED_RUST_VERSION); this
/// builds and tests a standalone copy with exactly that release (Debian's
/// second toolchain, [`crate::msrv::find_declared_toolchain`]), after a
/// canary using [`CANARY_API`] has been refused by it.
fn step_generated_on_declared_toolchain(ctx: &TestCtx) -> Result<(), Error> {
    use crate::msrv::{self, RustVersion};
    let declared = RustVersion::parse(crate::render::GENERATED_RUST_VERSION).map_err(Error::msg)?;
    let toolchain = msrv::find_declared_toolchain(declared)?;
    msrv::toolchain_matches(declared, toolchain.version).map_err(Error::msg)?;
    let (canary_since, canary_code) = CANARY_API;
    if canary_since <= declared {
        return Err(Error::msg(format!(
            "the canary API (stable since {canary_since}) is not newer than the declared \
             rust-version {declared}: pick one from the release after it (CANARY_API in crates/xtask/src/test_cmd.rs)"
        )));
    }
    let tmp = crate::TempDir::new("nh3d-declared-toolchain")?;
    let target = tmp.path().join("target");
    let target = target.to_string_lossy().into_owned();

    let canary = tmp.path().join("canary");
    std::fs::create_dir_all(canary.join("src"))?;
    std::fs::write(
        canary.join("Cargo.toml"),
        format!(
            "[package]\nname = \"nh3d-rust-version-canary\"\nversion = \"0.0.0\"\n\
             edition = \"2021\"\nrust-version = \"{}\"\n\n[workspace]\n",
            crate::render::GENERATED_RUST_VERSION
        ),
    )?;
    std::fs::write(canary.join("src/lib.rs"), canary_code)?;
    match msrv::cargo_on(
        &toolchain,
        &canary,
        &["build", "--offline", "--target-dir", &target],
    ) {
        Ok(()) => {
            return Err(Error::msg(format!(
                "the canary crate (an API stable since {canary_since}) built on rustc {}: \
                 that toolchain does not check rust-version {declared}",
                toolchain.version
            )))
        }
        // E0658: use of an unstable (not yet stabilised) library feature.
        Err(e) if e.to_string().contains("E0658") => {}
        Err(e) => {
            return Err(Error::msg(format!(
                "the canary crate failed for another reason than the newer API, so the \
                 toolchain's verdict on the generated crate would not mean much: {e}"
            )))
        }
    }
    eprintln!(
        "canary refused by rustc {} (as it must be)",
        toolchain.version
    );

    let dest = tmp.path().join("nh3d-generated");
    copy_dir(&ctx.root.join("generated"), &dest)?;
    for args in [
        &["build", "--offline", "--target-dir", &target][..],
        &[
            "build",
            "--offline",
            "--no-default-features",
            "--target-dir",
            &target,
        ],
        &["test", "--offline", "--target-dir", &target],
    ] {
        msrv::cargo_on(&toolchain, &dest, args)?;
    }
    Ok(())
}

/// Recursive copy of a directory of plain files.
fn copy_dir(from: &Path, to: &Path) -> Result<(), Error> {
    std::fs::create_dir_all(to)?;
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let dest = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            copy_dir(&entry.path(), &dest)?;
        } else {
            std::fs::copy(entry.path(), &dest)?;
        }
    }
    Ok(())
}
