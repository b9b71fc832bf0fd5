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

/// `name==version` pins of `derive/requirements.txt` (names lower-cased).
pub fn pinned_versions(requirements: &str) -> Vec<(String, String)> {
    requirements
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter_map(|l| l.split_once("=="))
        .map(|(name, version)| (name.trim().to_lowercase(), version.trim().to_owned()))
        .collect()
}

fn ir_toolchain(ir_text: &str) -> Option<serde_json::Map<String, serde_json::Value>> {
    let v: serde_json::Value = serde_json::from_str(ir_text).ok()?;
    v.get("toolchain")?.as_object().cloned()
}

/// Why the outputs of this venv may differ from the committed ones, if they
/// can: the versions recorded in the freshly derived IR (`derived_ir`) that
/// differ from the pins in `requirements`, and a Python version different
/// from the one recorded in the committed IR (`committed_ir`; Python itself is
/// not pinned). `None` when everything matches.
pub fn toolchain_mismatch(
    requirements: &str,
    derived_ir: &str,
    committed_ir: Option<&str>,
) -> Option<String> {
    let derived = ir_toolchain(derived_ir)?;
    let pins = pinned_versions(requirements);
    let mut lines = Vec::new();
    for (name, value) in &derived {
        let Some(have) = value.as_str() else { continue };
        if name == "python" {
            let committed = committed_ir
                .and_then(ir_toolchain)
                .and_then(|t| t.get("python").and_then(|p| p.as_str().map(str::to_owned)));
            if let Some(was) = committed {
                if was != have {
                    lines.push(format!(
                        "  Python {have} in {VENV}, the committed outputs were derived with Python {was}"
                    ));
                }
            }
            continue;
        }
        match pins.iter().find(|(n, _)| n == name) {
            Some((_, pinned)) if pinned != have => lines.push(format!(
                "  {name} {have} in {VENV}, {REQUIREMENTS} pins {name}=={pinned}"
            )),
            Some(_) => {}
            None => lines.push(format!(
                "  {name} {have} in {VENV} is not pinned in {REQUIREMENTS}"
            )),
        }
    }
    if lines.is_empty() {
        None
    } else {
        Some(format!(
            "the venv's versions differ from the pins, so the derived files can differ for that \
             reason alone:\n{}\nRecreate the venv (`rm -rf {VENV} && cargo xtask setup`) and rerun.",
            lines.join("\n")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REQ: &str =
        "# comment\nsympy==1.14.0\nmpmath==1.3.0  # held\ncasadi==3.8.2\nnumpy==2.4.6\n";

    fn ir(python: &str, sympy: &str) -> String {
        format!(
            r#"{{"toolchain": {{"python": "{python}", "sympy": "{sympy}", "casadi": "3.8.2", "mpmath": "1.3.0", "numpy": "2.4.6"}}}}"#
        )
    }

    #[test]
    fn pins_are_parsed() {
        let pins = pinned_versions(REQ);
        assert_eq!(pins[0], ("sympy".to_owned(), "1.14.0".to_owned()));
        assert_eq!(pins[1], ("mpmath".to_owned(), "1.3.0".to_owned()));
        assert_eq!(pins.len(), 4);
    }

    #[test]
    fn matching_versions_give_no_note() {
        let committed = ir("3.11.7", "1.14.0");
        assert_eq!(
            toolchain_mismatch(REQ, &ir("3.11.7", "1.14.0"), Some(&committed)),
            None
        );
    }

    #[test]
    fn a_package_other_than_its_pin_is_named() {
        let note = toolchain_mismatch(REQ, &ir("3.11.7", "1.13.3"), None).unwrap();
        assert!(
            note.contains("sympy 1.13.3 in .venv, derive/requirements.txt pins sympy==1.14.0"),
            "{note}"
        );
    }

    #[test]
    fn another_python_than_the_committed_one_is_named() {
        let committed = ir("3.11.7", "1.14.0");
        let note = toolchain_mismatch(REQ, &ir("3.12.1", "1.14.0"), Some(&committed)).unwrap();
        assert!(note.contains("Python 3.12.1 in .venv"), "{note}");
        assert!(note.contains("Python 3.11.7"), "{note}");
    }
}
