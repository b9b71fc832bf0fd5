//! The derivation's Python side: the venv (`cargo xtask setup`), its lock
//! (`cargo xtask lock`), `python -m derive emit` and `python -m derive prove`.
//!
//! The pins have one source, `derive/pyproject.toml` (exact `==` versions of
//! the direct dependencies); `derive/requirements.lock` is compiled from it
//! with every transitive package and the sha256 of every distribution file
//! (`uv pip compile --universal --generate-hashes`). Setup installs the lock
//! into a fresh venv with `pip --require-hashes --no-deps`, so what is
//! installed is byte for byte what was locked, and nothing else: the IR and
//! the certificate are compared byte for byte with the committed ones, so
//! this environment must be reproducible.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus};

use crate::render::sha256_hex;
use crate::Error;

/// The venv directory, relative to the root.
pub const VENV: &str = ".venv";
/// The one source of pins, relative to the root.
pub const PYPROJECT: &str = "derive/pyproject.toml";
/// The hashed lock compiled from [`PYPROJECT`], relative to the root.
pub const LOCK: &str = "derive/requirements.lock";
/// Where the pins are, as named in messages.
pub const REQUIREMENTS: &str = LOCK;
/// Stamp file: sha256 of the lock and the interpreter the venv was built from.
pub const STAMP: &str = ".venv/.nh3d-setup.sha256";
/// The Python (major, minor) the committed outputs were derived with.
pub const PYTHON_VERSION: (u32, u32) = (3, 11);
/// The `uv` that `cargo xtask lock` compiles the lock with (from PyPI).
pub const UV_VERSION: &str = "0.13.8";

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

/// Parses `python --version` output (`Python 3.11.7`) and checks it is
/// [`PYTHON_VERSION`]; returns the full version.
///
/// # Errors
/// A message naming the interpreter, what it is, and what is needed.
pub fn check_python_version(interpreter: &str, output: &str) -> Result<String, String> {
    let version = output.trim().strip_prefix("Python ").ok_or_else(|| {
        format!("`{interpreter} --version` printed {output:?}, not `Python X.Y.Z`")
    })?;
    let mut parts = version.split('.').map(str::parse::<u32>);
    let (Some(Ok(major)), Some(Ok(minor))) = (parts.next(), parts.next()) else {
        return Err(format!(
            "`{interpreter} --version` printed {output:?}, not `Python X.Y.Z`"
        ));
    };
    let (want_major, want_minor) = PYTHON_VERSION;
    if (major, minor) == PYTHON_VERSION {
        Ok(version.to_owned())
    } else {
        Err(format!(
            "the derivation needs Python {want_major}.{want_minor} (its outputs are compared byte \
             for byte with the committed ones, derived with {want_major}.{want_minor}), but \
             `{interpreter}` is Python {version}. Install python{want_major}.{want_minor} \
             (Debian/Ubuntu: `apt-get install python{want_major}.{want_minor} \
             python{want_major}.{want_minor}-venv`) or point NH3D_PYTHON at one."
        ))
    }
}

/// The interpreter setup builds the venv with: `$NH3D_PYTHON`, else
/// `python3.11` if it is on PATH, else `python3`.
fn interpreter() -> OsString {
    if let Some(p) = std::env::var_os("NH3D_PYTHON") {
        return p;
    }
    let (major, minor) = PYTHON_VERSION;
    let named = format!("python{major}.{minor}");
    if Command::new(&named)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
    {
        return named.into();
    }
    "python3".into()
}

/// The exact pins `name -> version` of a pyproject's `dependencies` and
/// optional dependencies (names lower-cased).
///
/// # Errors
/// When the file does not parse or a dependency is not pinned with `==`.
pub fn pyproject_pins(pyproject: &str) -> Result<Vec<(String, String)>, String> {
    let doc: toml::Table = toml::from_str(pyproject).map_err(|e| format!("{PYPROJECT}: {e}"))?;
    let project = doc
        .get("project")
        .and_then(toml::Value::as_table)
        .ok_or_else(|| format!("{PYPROJECT}: no [project] table"))?;
    fn strings(v: &toml::Value) -> Vec<&str> {
        v.as_array()
            .map(|a| a.iter().filter_map(toml::Value::as_str).collect())
            .unwrap_or_default()
    }
    let mut specs: Vec<&str> = Vec::new();
    if let Some(d) = project.get("dependencies") {
        specs.extend(strings(d));
    }
    if let Some(opt) = project
        .get("optional-dependencies")
        .and_then(toml::Value::as_table)
    {
        for v in opt.values() {
            specs.extend(strings(v));
        }
    }
    specs
        .into_iter()
        .map(|spec| {
            spec.split_once("==")
                .map(|(n, v)| (n.trim().to_lowercase(), v.trim().to_owned()))
                .ok_or_else(|| format!("{PYPROJECT}: `{spec}` is not an exact `name==version` pin"))
        })
        .collect()
}

/// Checks that the lock is the one compiled from the pyproject: every pin of
/// the pyproject is in the lock at the same version, and every locked package
/// carries at least one `--hash`.
///
/// # Errors
/// A message naming the package, and the command that recompiles the lock.
pub fn check_lock(pyproject: &str, lock: &str) -> Result<(), String> {
    let locked = pinned_versions(lock);
    for (name, version) in pyproject_pins(pyproject)? {
        match locked.iter().find(|(n, _)| *n == name) {
            Some((_, v)) if *v == version => {}
            Some((_, v)) => {
                return Err(format!(
                    "{PYPROJECT} pins {name}=={version} but {LOCK} has {name}=={v}: run `cargo xtask lock`"
                ))
            }
            None => return Err(format!("{PYPROJECT} pins {name}=={version}, absent from {LOCK}: run `cargo xtask lock`")),
        }
    }
    // Each entry `name==version ... \` is followed by its `--hash=sha256:` lines.
    let mut current: Option<&str> = None;
    let mut hashed = true;
    for line in lock.lines() {
        let t = line.trim();
        if t.starts_with("--hash=sha256:") {
            hashed = true;
        } else if !t.is_empty() && !t.starts_with('#') {
            if let (Some(prev), false) = (current, hashed) {
                return Err(format!("{LOCK}: `{prev}` has no --hash"));
            }
            current = Some(t.trim_end_matches('\\').trim());
            hashed = false;
        }
    }
    match (current, hashed) {
        (Some(prev), false) => Err(format!("{LOCK}: `{prev}` has no --hash")),
        _ => Ok(()),
    }
}

/// Create `.venv/` from the hashed lock unless the venv exists and its stamp
/// matches the lock and the interpreter. Returns the venv's python.
///
/// # Errors
/// A wrong interpreter version, a lock that does not match the pyproject, a
/// failing pip.
pub fn setup(root: &Path) -> Result<PathBuf, Error> {
    setup_with(root, &interpreter())
}

/// [`setup`] with the interpreter given (tests pass a fake one).
///
/// # Errors
/// As [`setup`].
pub fn setup_with(root: &Path, python3: &std::ffi::OsStr) -> Result<PathBuf, Error> {
    let read = |rel: &str| {
        std::fs::read_to_string(root.join(rel))
            .map_err(|e| Error::msg(format!("reading {rel}: {e}")))
    };
    let (pyproject, lock) = (read(PYPROJECT)?, read(LOCK)?);
    check_lock(&pyproject, &lock).map_err(|e| Error::msg(format!("setup: {e}")))?;
    let shown = python3.to_string_lossy().into_owned();
    let probe = Command::new(python3)
        .arg("--version")
        .output()
        .map_err(|e| {
            Error::msg(format!(
            "setup: `{shown}` not found ({e}). The derivation needs Python {}.{} with the venv \
             module (Debian/Ubuntu: `apt-get install python3 python3-venv`), or NH3D_PYTHON set.",
            PYTHON_VERSION.0, PYTHON_VERSION.1
        ))
        })?;
    if !probe.status.success() {
        return Err(Error::msg(format!(
            "setup: `{shown} --version` failed ({})",
            probe.status
        )));
    }
    // Python prints its version on stdout (on stderr before 3.4).
    let printed = String::from_utf8_lossy(if probe.stdout.is_empty() {
        &probe.stderr
    } else {
        &probe.stdout
    })
    .into_owned();
    let version =
        check_python_version(&shown, &printed).map_err(|e| Error::msg(format!("setup: {e}")))?;
    let want = sha256_hex(format!("{lock}\npython {version}\n").as_bytes());
    let python = venv_python(root);
    let stamp = root.join(STAMP);
    if python.exists() && std::fs::read_to_string(&stamp).is_ok_and(|s| s.trim() == want) {
        eprintln!(
            "setup: {VENV} is up to date ({LOCK}, Python {version}; stamp {})",
            &want[..12]
        );
        return Ok(python);
    }
    // A fresh venv every time the lock or the interpreter changes: installing
    // over an old one would leave packages the lock no longer has.
    let venv = root.join(VENV);
    if venv.exists() {
        eprintln!("setup: removing the stale {VENV}");
        std::fs::remove_dir_all(&venv)
            .map_err(|e| Error::msg(format!("setup: removing {}: {e}", venv.display())))?;
    }
    eprintln!("setup: creating {VENV} with `{shown} -m venv` (Python {version})");
    run_ok(
        Command::new(python3)
            .args(["-m", "venv", VENV])
            .current_dir(root),
        &format!("setup: `{shown} -m venv {VENV}`"),
    )?;
    eprintln!("setup: installing {LOCK} into {VENV} (hashes required)");
    run_ok(
        Command::new(&python)
            .args([
                "-m",
                "pip",
                "install",
                "--disable-pip-version-check",
                "--require-hashes",
                "--no-deps",
                "-r",
                LOCK,
            ])
            .current_dir(root),
        &format!("setup: `pip install --require-hashes --no-deps -r {LOCK}`"),
    )?;
    std::fs::write(&stamp, format!("{want}\n"))
        .map_err(|e| Error::msg(format!("writing {}: {e}", stamp.display())))?;
    Ok(python)
}

/// `cargo xtask lock`: recompile [`LOCK`] from [`PYPROJECT`] with `uv`
/// ([`UV_VERSION`], installed from PyPI into a temporary venv), keeping the
/// versions the lock already has where the pins allow (uv reads its existing
/// output as preferences). Needs the network; the result is committed.
///
/// # Errors
/// When the interpreter is wrong or uv fails.
pub fn lock(root: &Path) -> Result<(), Error> {
    let python3 = interpreter();
    let shown = python3.to_string_lossy().into_owned();
    let tool = crate::TempDir::new("nh3d-uv")?;
    run_ok(
        Command::new(&python3)
            .arg("-m")
            .arg("venv")
            .arg(tool.path()),
        &format!("lock: `{shown} -m venv`"),
    )?;
    run_ok(
        Command::new(tool.path().join("bin/python")).args([
            "-m",
            "pip",
            "install",
            "--disable-pip-version-check",
            "--quiet",
            &format!("uv=={UV_VERSION}"),
        ]),
        "lock: installing uv",
    )?;
    let (major, minor) = PYTHON_VERSION;
    run_ok(
        Command::new(tool.path().join("bin/uv"))
            .args([
                "pip",
                "compile",
                "pyproject.toml",
                "--extra",
                "test",
                "--universal",
            ])
            .args([
                "--generate-hashes",
                "--python-version",
                &format!("{major}.{minor}"),
            ])
            .args(["--custom-compile-command", "cargo xtask lock"])
            .args(["-o", "requirements.lock"])
            .current_dir(root.join("derive")),
        "lock: `uv pip compile`",
    )?;
    let pyproject = std::fs::read_to_string(root.join(PYPROJECT))?;
    let lock = std::fs::read_to_string(root.join(LOCK))?;
    check_lock(&pyproject, &lock).map_err(Error::msg)?;
    eprintln!("lock: wrote {LOCK}");
    Ok(())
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

/// `ruff check` of the Python code (derive/, with the rules of
/// `[tool.ruff]` in derive/pyproject.toml), after a canary: a file with an
/// unused import and a `zip` without `strict=` must be refused by the same
/// ruff and rules, or the step checks nothing.
///
/// # Errors
/// A finding, or a canary that passed.
pub fn ruff(root: &Path) -> Result<(), Error> {
    let ruff = root.join(VENV).join("bin").join("ruff");
    let canary_dir = crate::TempDir::new("nh3d-ruff-canary")?;
    let canary = canary_dir.path().join("canary.py");
    std::fs::write(
        &canary,
        "import os\n\n\ndef pairs(a, b):\n    return list(zip(a, b))\n",
    )?;
    let config = root.join(PYPROJECT);
    let status = run(
        Command::new(&ruff)
            .arg("check")
            .arg("--config")
            .arg(&config)
            .arg("--quiet")
            .arg(&canary),
        "ruff (canary)",
    )?;
    match status.code() {
        // 1: findings reported, as they must be.
        Some(1) => {}
        Some(0) => {
            return Err(Error::msg(
                "ruff passed a canary with an unused import and zip() without strict=: \
                 the lint step would check nothing (see [tool.ruff] in derive/pyproject.toml)",
            ))
        }
        _ => return Err(Error::msg(format!("ruff failed on its canary ({status})"))),
    }
    run_ok(
        Command::new(&ruff)
            .args(["check", "derive"])
            .current_dir(root),
        "ruff check derive",
    )
}

/// `name==version` pins of a requirements file or of the hashed lock (names
/// lower-cased; environment markers after `;`, line continuations and
/// `--hash` lines ignored).
pub fn pinned_versions(requirements: &str) -> Vec<(String, String)> {
    requirements
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .map(|l| {
            l.trim_end_matches('\\')
                .split(';')
                .next()
                .unwrap_or("")
                .trim()
        })
        .filter(|l| !l.starts_with("--"))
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
            note.contains("sympy 1.13.3 in .venv, derive/requirements.lock pins sympy==1.14.0"),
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

    #[test]
    fn interpreter_version_is_checked() {
        assert_eq!(
            check_python_version("python3", "Python 3.11.7\n"),
            Ok("3.11.7".into())
        );
        let e = check_python_version("python3", "Python 3.12.1").unwrap_err();
        assert!(
            e.contains("needs Python 3.11") && e.contains("Python 3.12.1"),
            "{e}"
        );
        assert!(check_python_version("python3", "Python 3.10.13").is_err());
        assert!(check_python_version("x", "garbage").is_err());
    }

    const PYPROJECT_TEXT: &str = "[project]\nname = \"x\"\ndependencies = [\"sympy==1.14.0\", \"numpy==2.4.6\"]\n[project.optional-dependencies]\ntest = [\"pytest==9.2.0\"]\n";
    const LOCK_TEXT: &str = "# header\nnumpy==2.4.6 \\\n    --hash=sha256:aa \\\n    --hash=sha256:bb\n    # via x\npytest==9.2.0 \\\n    --hash=sha256:cc\ncolorama==0.4.6 ; sys_platform == 'win32' \\\n    --hash=sha256:dd\nsympy==1.14.0 \\\n    --hash=sha256:ee\n";

    #[test]
    fn the_committed_lock_matches_the_pyproject() {
        let root = crate::project_root();
        let py = std::fs::read_to_string(root.join(PYPROJECT)).unwrap();
        let lock = std::fs::read_to_string(root.join(LOCK)).unwrap();
        assert_eq!(check_lock(&py, &lock), Ok(()));
        assert!(pyproject_pins(&py)
            .unwrap()
            .iter()
            .any(|(n, _)| n == "sympy"));
    }

    /// The companion: a lock that drifted from the pins, or lost a hash, or a
    /// pin that is not exact, is refused naming the package.
    #[test]
    fn a_lock_that_does_not_match_is_refused() {
        assert_eq!(check_lock(PYPROJECT_TEXT, LOCK_TEXT), Ok(()));
        assert_eq!(
            pinned_versions(LOCK_TEXT)[2],
            ("colorama".to_owned(), "0.4.6".to_owned())
        );
        let drifted = LOCK_TEXT.replace("sympy==1.14.0", "sympy==1.13.0");
        let e = check_lock(PYPROJECT_TEXT, &drifted).unwrap_err();
        assert!(
            e.contains("sympy==1.14.0") && e.contains("sympy==1.13.0"),
            "{e}"
        );
        let unhashed = LOCK_TEXT.replace(
            "pytest==9.2.0 \\\n    --hash=sha256:cc\n",
            "pytest==9.2.0\n",
        );
        let e = check_lock(PYPROJECT_TEXT, &unhashed).unwrap_err();
        assert!(
            e.contains("pytest==9.2.0") && e.contains("no --hash"),
            "{e}"
        );
        let loose = PYPROJECT_TEXT.replace("numpy==2.4.6", "numpy>=2");
        assert!(check_lock(&loose, LOCK_TEXT)
            .unwrap_err()
            .contains("not an exact"));
    }

    /// Setup refuses an interpreter of another version with a clear message,
    /// before it creates or removes anything.
    #[test]
    fn setup_refuses_a_wrong_interpreter() {
        let dir = crate::TempDir::new("xtask-setup").unwrap();
        std::fs::create_dir_all(dir.path().join("derive")).unwrap();
        std::fs::write(dir.path().join(PYPROJECT), PYPROJECT_TEXT).unwrap();
        std::fs::write(dir.path().join(LOCK), LOCK_TEXT).unwrap();
        let fake = dir.path().join("python3.12");
        std::fs::write(&fake, "#!/bin/sh\necho 'Python 3.12.1'\n").unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&fake, std::fs::Permissions::from_mode(0o755)).unwrap();
        let e = setup_with(dir.path(), fake.as_os_str())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("needs Python 3.11") && e.contains("3.12.1"),
            "{e}"
        );
        assert!(!dir.path().join(VENV).exists(), "nothing may be created");
    }
}
