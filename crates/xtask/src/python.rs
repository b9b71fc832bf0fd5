//! The derivation's Python side: the venv (`cargo xtask setup`), `python -m
//! derive emit` and `python -m derive prove`.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus};

use crate::render::sha256_hex;
use crate::Error;

/// The venv directory, relative to the root.
pub const VENV: &str = ".venv";
/// Requirements file, relative to the root.
pub const REQUIREMENTS: &str = "derive/requirements.txt";
/// Stamp file holding the sha256 of the requirements the venv was built from.
pub const STAMP: &str = ".venv/.nh3d-requirements.sha256";

/// The venv's python.
pub fn venv_python(root: &Path) -> PathBuf {
    root.join(VENV).join("bin").join("python")
}

fn run(cmd: &mut Command, what: &str) -> Result<ExitStatus, Error> {
    cmd.status().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::msg(format!(
                "{what}: `{}` not found: {e}",
                cmd.get_program().to_string_lossy()
            ))
        } else {
            Error::msg(format!(
                "{what}: could not run `{}`: {e}",
                cmd.get_program().to_string_lossy()
            ))
        }
    })
}

fn run_ok(cmd: &mut Command, what: &str) -> Result<(), Error> {
    let status = run(cmd, what)?;
    if status.success() {
        Ok(())
    } else {
        Err(Error::msg(format!("{what} failed ({status})")))
    }
}

/// Create `.venv/` and install `derive/requirements.txt` unless the venv
/// exists and its stamp matches the requirements' sha256. Returns the
/// venv's python.
pub fn setup(root: &Path) -> Result<PathBuf, Error> {
    let req_path = root.join(REQUIREMENTS);
    let req = std::fs::read(&req_path)
        .map_err(|e| Error::msg(format!("reading {}: {e}", req_path.display())))?;
    let want = sha256_hex(&req);
    let python = venv_python(root);
    let stamp = root.join(STAMP);
    if python.exists() && std::fs::read_to_string(&stamp).is_ok_and(|s| s.trim() == want) {
        eprintln!(
            "setup: {VENV} is up to date ({REQUIREMENTS} sha256 {})",
            &want[..12]
        );
        return Ok(python);
    }
    if !python.exists() {
        let probe = Command::new("python3").arg("--version").output();
        match probe {
            Ok(o) if o.status.success() => {}
            Ok(o) => {
                return Err(Error::msg(format!(
                    "setup: `python3 --version` failed ({}); a working Python >= 3.11 is needed for the derivation",
                    o.status
                )))
            }
            Err(e) => {
                return Err(Error::msg(format!(
                    "setup: python3 not found on PATH ({e}).\n\
                     The derivation needs Python >= 3.11 with the venv module \
                     (Debian/Ubuntu: `apt-get install python3 python3-venv`)."
                )))
            }
        }
        eprintln!("setup: creating {VENV} with python3 -m venv");
        run_ok(
            Command::new("python3")
                .args(["-m", "venv", VENV])
                .current_dir(root),
            "setup: `python3 -m venv .venv`",
        )?;
    }
    eprintln!("setup: installing {REQUIREMENTS} into {VENV}");
    run_ok(
        Command::new(&python)
            .args([
                "-m",
                "pip",
                "install",
                "--disable-pip-version-check",
                "-r",
                REQUIREMENTS,
            ])
            .current_dir(root),
        "setup: `pip install -r derive/requirements.txt`",
    )?;
    std::fs::write(&stamp, format!("{want}\n"))
        .map_err(|e| Error::msg(format!("writing {}: {e}", stamp.display())))?;
    Ok(python)
}

/// `python -m derive <args>` with `PYTHONPATH=<root>/derive`, run from the root.
pub fn derive_command(root: &Path, args: &[&str]) -> Command {
    let mut cmd = Command::new(venv_python(root));
    cmd.args(["-m", "derive"])
        .args(args)
        .env("PYTHONPATH", root.join("derive"))
        .current_dir(root);
    cmd
}

/// Run setup, then `python -m derive emit --out DIR`.
pub fn derive_emit(root: &Path, out: &Path) -> Result<(), Error> {
    setup(root)?;
    let out_s = out.to_string_lossy().into_owned();
    eprintln!("derive: python -m derive emit --out {out_s}");
    // The derivation's report goes to stderr so that stdout stays for the
    // caller (`cargo xtask derive` prints only the output directory there).
    let mut cmd = derive_command(root, &["emit", "--out", &out_s]);
    cmd.stdout(std::process::Stdio::from(std::io::stderr()));
    run_ok(&mut cmd, "`python -m derive emit`")
}

/// Run setup, then `python -m derive prove` with inherited output; returns its
/// exit code.
pub fn prove(root: &Path) -> Result<i32, Error> {
    setup(root)?;
    let status = run(
        &mut derive_command(root, &["prove"]),
        "`python -m derive prove`",
    )?;
    Ok(status.code().unwrap_or(1))
}

/// `python -m pytest derive/tests` (PYTHONPATH=derive, from the root). Exit
/// code 5 ("no tests collected") is a failure.
pub fn pytest(root: &Path) -> Result<(), Error> {
    let status = run(
        Command::new(venv_python(root))
            .args(["-m", "pytest", "derive/tests"])
            .env("PYTHONPATH", root.join("derive"))
            .current_dir(root),
        "pytest",
    )?;
    match status.code() {
        Some(0) => Ok(()),
        Some(5) => Err(Error::msg(
            "pytest collected no tests in derive/tests (exit code 5)",
        )),
        _ => Err(Error::msg(format!("pytest failed ({status})"))),
    }
}
