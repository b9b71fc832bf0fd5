//! The `rust-version` check: every workspace member declares a
//! `rust-version`, and it is at least the `rust-version` of every package it
//! pulls in from `Cargo.lock` (normal, build and dev dependencies,
//! transitively; dev dependencies count because `cargo test` is how the
//! members are used here). A declared version below a locked dependency's is
//! a promise cargo cannot keep: the build fails on that toolchain.
//!
//! Input is `cargo metadata --format-version 1 --locked` (offline once the
//! crates are fetched), read with `serde_json`; `rust-version` values are
//! `MAJOR.MINOR[.PATCH]` (cargo rejects anything else), compared as numbers.

use std::collections::{BTreeMap, BTreeSet};
use std::fmt;
use std::path::Path;

use crate::Error;

/// A `rust-version`: `MAJOR.MINOR.PATCH`, a missing patch read as 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct RustVersion(pub u64, pub u64, pub u64);

impl RustVersion {
    /// Parses `1.89` or `1.89.0`.
    ///
    /// # Errors
    /// A message naming the malformed text.
    pub fn parse(s: &str) -> Result<RustVersion, String> {
        let parts: Vec<&str> = s.split('.').collect();
        if !(2..=3).contains(&parts.len()) {
            return Err(format!("rust-version `{s}` is not MAJOR.MINOR[.PATCH]"));
        }
        let num = |p: &str| {
            p.parse::<u64>()
                .map_err(|_| format!("rust-version `{s}`: `{p}` is not a number"))
        };
        Ok(RustVersion(
            num(parts[0])?,
            num(parts[1])?,
            parts.get(2).map_or(Ok(0), |p| num(p))?,
        ))
    }
}

impl fmt::Display for RustVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}.{}", self.0, self.1, self.2)
    }
}

/// A workspace member whose `rust-version` is missing or too low.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shortfall {
    /// The member's name.
    pub member: String,
    /// Its declared `rust-version` (`None`: not declared).
    pub declared: Option<RustVersion>,
    /// The highest `rust-version` among the packages it depends on.
    pub needed: RustVersion,
    /// The dependency that needs it (`name version`).
    pub because_of: String,
}

impl fmt::Display for Shortfall {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.declared {
            Some(d) => write!(
                f,
                "{} declares rust-version {d}, but {} needs {}",
                self.member, self.because_of, self.needed
            ),
            None => write!(
                f,
                "{} declares no rust-version ({} needs {}); inherit the workspace's",
                self.member, self.because_of, self.needed
            ),
        }
    }
}

/// Checks a `cargo metadata --format-version 1` document; returns the
/// members checked and the shortfalls.
///
/// # Errors
/// When the document does not have the expected shape or a `rust-version`
/// is malformed.
pub fn check_metadata(json: &str) -> Result<(usize, Vec<Shortfall>), Error> {
    let v: serde_json::Value = serde_json::from_str(json)
        .map_err(|e| Error::msg(format!("cargo metadata output is not JSON: {e}")))?;
    let shape = |what: &str| Error::msg(format!("cargo metadata: no {what}"));
    let members: BTreeSet<&str> = v["workspace_members"]
        .as_array()
        .ok_or_else(|| shape("workspace_members"))?
        .iter()
        .filter_map(serde_json::Value::as_str)
        .collect();
    // id -> (name version, rust-version)
    let mut packages: BTreeMap<&str, (String, Option<RustVersion>)> = BTreeMap::new();
    for p in v["packages"].as_array().ok_or_else(|| shape("packages"))? {
        let id = p["id"].as_str().ok_or_else(|| shape("package id"))?;
        let name = format!(
            "{} {}",
            p["name"].as_str().unwrap_or("?"),
            p["version"].as_str().unwrap_or("?")
        );
        let rv = match p["rust_version"].as_str() {
            Some(s) => Some(RustVersion::parse(s).map_err(|e| Error::msg(format!("{name}: {e}")))?),
            None => None,
        };
        packages.insert(id, (name, rv));
    }
    // id -> direct dependency ids (all kinds)
    let mut edges: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for node in v["resolve"]["nodes"]
        .as_array()
        .ok_or_else(|| shape("resolve.nodes"))?
    {
        let id = node["id"].as_str().ok_or_else(|| shape("node id"))?;
        let deps = node["deps"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|d| d["pkg"].as_str())
            .collect();
        edges.insert(id, deps);
    }
    let mut shortfalls = Vec::new();
    for &member in &members {
        let (name, declared) = packages
            .get(member)
            .cloned()
            .ok_or_else(|| Error::msg(format!("cargo metadata: member {member} not listed")))?;
        // Highest rust-version over the non-member packages reachable from it.
        let mut seen = BTreeSet::new();
        let mut stack = vec![member];
        let mut needed: Option<(RustVersion, String)> = None;
        while let Some(id) = stack.pop() {
            for &dep in edges.get(id).map(Vec::as_slice).unwrap_or_default() {
                if !seen.insert(dep) {
                    continue;
                }
                stack.push(dep);
                if members.contains(dep) {
                    continue; // a member is checked on its own
                }
                if let Some((dep_name, Some(rv))) = packages.get(dep) {
                    if needed.as_ref().is_none_or(|(n, _)| rv > n) {
                        needed = Some((*rv, dep_name.clone()));
                    }
                }
            }
        }
        let Some((needed, because_of)) = needed else {
            if declared.is_none() {
                shortfalls.push(Shortfall {
                    member: name,
                    declared,
                    needed: RustVersion(0, 0, 0),
                    because_of: "(nothing)".into(),
                });
            }
            continue;
        };
        if declared.is_none_or(|d| d < needed) {
            shortfalls.push(Shortfall {
                member: name,
                declared,
                needed,
                because_of,
            });
        }
    }
    Ok((members.len(), shortfalls))
}

/// Checks every member against the lock file
/// ([`crate::licenses::locked_metadata`]).
///
/// # Errors
/// When cargo fails or any member's `rust-version` is missing or too low.
pub fn check(root: &Path) -> Result<(), Error> {
    let (n, shortfalls) = check_metadata(&crate::licenses::locked_metadata(root)?)?;
    if shortfalls.is_empty() {
        eprintln!(
            "rust-version check: {n} members, each at least what its locked dependencies need"
        );
        Ok(())
    } else {
        let list: Vec<String> = shortfalls.iter().map(ToString::to_string).collect();
        Err(Error::msg(format!(
            "rust-version check: {} of {n} members fall short:\n  {}",
            shortfalls.len(),
            list.join("\n  ")
        )))
    }
}

// ---------------------------------------------------------------------------
// The generated crate built on the toolchain its `rust-version` names.
//
// Comparing `rust-version` fields (above) only shows that no dependency needs
// more; it cannot show that the crate's own code compiles on the declared
// release (neither does clippy's `incompatible_msrv`: it misses trait impls).
// That takes a build with that release. rustup cannot fetch a second
// toolchain here, but Debian ships one beside the rustup one: `rustc-web` /
// `cargo-web` (`/usr/bin/rustc`, `/usr/bin/cargo`, Rust 1.85 in bookworm), so
// the declared version is the one that toolchain can check.

/// Where Debian's second toolchain installs its binaries.
const DECLARED_TOOLCHAIN_DIR: &str = "/usr/bin";

/// Debian packages that provide [`DECLARED_TOOLCHAIN_DIR`]'s cargo and rustc,
/// pinned: bookworm-security moves `rustc-web` on (to 1.96 in 2026), while
/// bookworm main keeps 1.85, the release the generated crate declares.
const DECLARED_TOOLCHAIN_PACKAGES: &[&str] = &[
    "cargo-web=1.85.0+dfsg3-1~deb12u3",
    "rustc-web=1.85.0+dfsg3-1~deb12u3",
    "libstd-rust-web-dev=1.85.0+dfsg3-1~deb12u3",
    "libstd-rust-web-1.85=1.85.0+dfsg3-1~deb12u3",
];

/// A cargo/rustc pair of one release, not the rustup default.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Toolchain {
    /// The `cargo` binary.
    pub cargo: std::path::PathBuf,
    /// The `rustc` binary that cargo is told to use (`RUSTC`).
    pub rustc: std::path::PathBuf,
    /// The `rustdoc` of the same release (`RUSTDOC`, for doc tests).
    pub rustdoc: std::path::PathBuf,
    /// Its release, from `rustc --version`.
    pub version: RustVersion,
}

/// Reads the release out of `rustc --version` output
/// (`rustc 1.85.0 (4d91de4e4 2025-02-17) (built from a source tarball)`).
///
/// # Errors
/// A message quoting the text when it does not start with `rustc X.Y.Z`.
pub fn parse_rustc_version(text: &str) -> Result<RustVersion, String> {
    let mut words = text.split_whitespace();
    match (words.next(), words.next()) {
        (Some("rustc"), Some(v)) => {
            // Pre-release suffixes (`1.86.0-nightly`) are not a release.
            RustVersion::parse(v).map_err(|e| format!("`rustc --version` said `{text}`: {e}"))
        }
        _ => Err(format!(
            "`rustc --version` said `{}`, not `rustc X.Y.Z ...`",
            text.trim()
        )),
    }
}

/// The declared `rust-version` can be checked with this toolchain only if
/// they are the same release (major and minor: patch releases do not change
/// the language or `std`'s API). A newer toolchain proves nothing about the
/// declared one; an older one cannot build a crate that asks for more.
///
/// # Errors
/// A message naming both versions.
pub fn toolchain_matches(declared: RustVersion, toolchain: RustVersion) -> Result<(), String> {
    if (declared.0, declared.1) == (toolchain.0, toolchain.1) {
        Ok(())
    } else {
        Err(format!(
            "the generated crate declares rust-version {}.{}, but the toolchain that can check it \
             is {}.{}: set GENERATED_RUST_VERSION (crates/xtask/src/render.rs) to the release \
             that is built here, or provide that release (NH3D_DECLARED_TOOLCHAIN=<dir with cargo and rustc>)",
            declared.0, declared.1, toolchain.0, toolchain.1
        ))
    }
}

fn rustc_version_of(rustc: &Path) -> Result<RustVersion, Error> {
    let out = std::process::Command::new(rustc)
        .arg("--version")
        .output()
        .map_err(|e| Error::msg(format!("could not run {}: {e}", rustc.display())))?;
    if !out.status.success() {
        return Err(Error::msg(format!(
            "{} --version failed ({})",
            rustc.display(),
            out.status
        )));
    }
    parse_rustc_version(&String::from_utf8_lossy(&out.stdout)).map_err(Error::msg)
}

/// Finds the second toolchain: `NH3D_DECLARED_TOOLCHAIN` (a directory with
/// `cargo`, `rustc` and `rustdoc`) or Debian's in `/usr/bin`; when Debian's
/// is missing or of another release than `declared` and apt-get can run as
/// root, installs the pinned `cargo-web`/`rustc-web` packages (README's test
/// command does all set-up).
///
/// # Errors
/// A message saying what is missing and how to provide it.
pub fn find_declared_toolchain(declared: RustVersion) -> Result<Toolchain, Error> {
    let from_env = std::env::var_os("NH3D_DECLARED_TOOLCHAIN");
    let dir = from_env.clone().map_or_else(
        || Path::new(DECLARED_TOOLCHAIN_DIR).to_path_buf(),
        Into::into,
    );
    let cargo = dir.join("cargo");
    let rustc = dir.join("rustc");
    let rustdoc = dir.join("rustdoc");
    let present = cargo.is_file() && rustc.is_file() && rustdoc.is_file();
    if from_env.is_some() && !present {
        return Err(Error::msg(format!(
            "NH3D_DECLARED_TOOLCHAIN={} has no cargo, rustc and rustdoc",
            dir.display()
        )));
    }
    // Debian's toolchain missing, or of another release (a security update
    // moves rustc-web on): install the pinned one.
    let found = if present {
        rustc_version_of(&rustc).ok()
    } else {
        None
    };
    let version = match found {
        Some(v) if from_env.is_some() || toolchain_matches(declared, v).is_ok() => v,
        _ if from_env.is_some() => rustc_version_of(&rustc)?,
        _ => {
            install_debian_toolchain()?;
            rustc_version_of(&rustc)?
        }
    };
    Ok(Toolchain {
        cargo,
        rustc,
        rustdoc,
        version,
    })
}

fn install_debian_toolchain() -> Result<(), Error> {
    let how = format!(
        "install Debian's second Rust toolchain with `apt-get install {}` (as root), \
         or point NH3D_DECLARED_TOOLCHAIN at a directory with the declared release's cargo and rustc",
        DECLARED_TOOLCHAIN_PACKAGES.join(" ")
    );
    let is_root = std::process::Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
    if !is_root || !Path::new("/usr/bin/apt-get").is_file() {
        return Err(Error::msg(format!(
            "no toolchain for the generated crate's rust-version in {DECLARED_TOOLCHAIN_DIR}: {how}"
        )));
    }
    eprintln!(
        "installing {} (Debian) for the rust-version build check",
        DECLARED_TOOLCHAIN_PACKAGES.join(" ")
    );
    let apt = |args: &[&str]| -> Result<(), Error> {
        eprintln!("$ apt-get {}", args.join(" "));
        let status = std::process::Command::new("/usr/bin/apt-get")
            .args(args)
            .env("DEBIAN_FRONTEND", "noninteractive")
            .stdout(std::process::Stdio::null())
            .status()
            .map_err(|e| Error::msg(format!("could not run apt-get: {e}")))?;
        if status.success() {
            Ok(())
        } else {
            Err(Error::msg(format!(
                "`apt-get {}` failed ({status}): {how}",
                args.join(" ")
            )))
        }
    };
    // A fresh machine may have no package lists yet. `--allow-downgrades`:
    // a newer rustc-web from a security update gives way to the pinned one.
    let mut install = vec![
        "install",
        "-y",
        "--no-install-recommends",
        "--allow-downgrades",
    ];
    install.extend_from_slice(DECLARED_TOOLCHAIN_PACKAGES);
    if apt(&install).is_err() {
        apt(&["update"])?;
        apt(&install)?;
    }
    Ok(())
}

/// Runs `cargo <args>` of `toolchain` in `dir`, with rustup's variables
/// cleared so that nothing redirects it to the default toolchain.
///
/// # Errors
/// The command's failure, with its stderr.
pub fn cargo_on(toolchain: &Toolchain, dir: &Path, args: &[&str]) -> Result<(), Error> {
    eprintln!(
        "$ {} {} (rustc {})",
        toolchain.cargo.display(),
        args.join(" "),
        toolchain.version
    );
    let out = std::process::Command::new(&toolchain.cargo)
        .args(args)
        .current_dir(dir)
        .env("RUSTC", &toolchain.rustc)
        .env_remove("RUSTUP_TOOLCHAIN")
        .env("RUSTDOC", &toolchain.rustdoc)
        .env_remove("RUSTC_WRAPPER")
        .env_remove("CARGO")
        .output()
        .map_err(|e| Error::msg(format!("could not run {}: {e}", toolchain.cargo.display())))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(Error::msg(format!(
            "`cargo {}` on rustc {} failed ({}):\n{}",
            args.join(" "),
            toolchain.version,
            out.status,
            String::from_utf8_lossy(&out.stderr)
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn versions() {
        assert_eq!(RustVersion::parse("1.89"), Ok(RustVersion(1, 89, 0)));
        assert_eq!(RustVersion::parse("1.88.1"), Ok(RustVersion(1, 88, 1)));
        assert!(RustVersion::parse("1.89").unwrap() > RustVersion::parse("1.9").unwrap());
        for bad in ["", "1", "1.x", "1.2.3.4", "v1.2"] {
            assert!(RustVersion::parse(bad).is_err(), "{bad}");
        }
    }

    /// A workspace of two members: `app` (depends on `lib` and `dep`) and
    /// `lib` (depends on `leaf`); `dep` depends on `deep`.
    fn metadata(app: &str, lib: Option<&str>, deep: &str) -> String {
        let rv = |v: Option<&str>| v.map_or("null".to_string(), |v| format!("\"{v}\""));
        format!(
            r#"{{"workspace_members":["app","lib"],
            "packages":[
              {{"id":"app","name":"app","version":"0.1.0","rust_version":{app}}},
              {{"id":"lib","name":"lib","version":"0.1.0","rust_version":{lib}}},
              {{"id":"leaf","name":"leaf","version":"1.0.0","rust_version":"1.60"}},
              {{"id":"dep","name":"dep","version":"2.0.0","rust_version":"1.80"}},
              {{"id":"deep","name":"deep","version":"3.0.0","rust_version":{deep}}}],
            "resolve":{{"nodes":[
              {{"id":"app","deps":[{{"pkg":"lib"}},{{"pkg":"dep"}}]}},
              {{"id":"lib","deps":[{{"pkg":"leaf"}}]}},
              {{"id":"leaf","deps":[]}},
              {{"id":"dep","deps":[{{"pkg":"deep"}}]}},
              {{"id":"deep","deps":[]}}]}}}}"#,
            app = rv(Some(app)),
            lib = rv(lib),
            deep = rv(Some(deep)),
        )
    }

    #[test]
    fn true_versions_pass() {
        let (n, short) = check_metadata(&metadata("1.85", Some("1.60"), "1.85")).unwrap();
        assert_eq!(n, 2);
        assert!(short.is_empty(), "{short:?}");
    }

    /// The companion: a dependency that raises its requirement above the
    /// member's promise is caught, naming the dependency; so is a member
    /// without a rust-version.
    #[test]
    fn raised_dependency_requirement_fails() {
        let (_, short) = check_metadata(&metadata("1.85", Some("1.60"), "1.89")).unwrap();
        assert_eq!(short.len(), 1, "{short:?}");
        assert_eq!(short[0].member, "app 0.1.0");
        assert_eq!(short[0].needed, RustVersion(1, 89, 0));
        assert_eq!(short[0].because_of, "deep 3.0.0");
        let (_, short) = check_metadata(&metadata("1.85", None, "1.85")).unwrap();
        assert_eq!(short.len(), 1, "{short:?}");
        assert_eq!(short[0].member, "lib 0.1.0");
        assert!(short[0].to_string().contains("declares no rust-version"));
    }

    #[test]
    fn rustc_version_text() {
        assert_eq!(
            parse_rustc_version(
                "rustc 1.85.0 (4d91de4e4 2025-02-17) (built from a source tarball)\n"
            ),
            Ok(RustVersion(1, 85, 0))
        );
        assert!(parse_rustc_version("cargo 1.85.0").is_err());
        assert!(parse_rustc_version("").is_err());
    }

    /// The companion of the declared-toolchain build: a toolchain of another
    /// release (newer proves nothing, older cannot build) is refused.
    #[test]
    fn only_the_declared_release_checks_the_declaration() {
        let declared = RustVersion(1, 85, 0);
        assert!(toolchain_matches(declared, RustVersion(1, 85, 1)).is_ok());
        let newer = toolchain_matches(declared, RustVersion(1, 95, 0)).unwrap_err();
        assert!(newer.contains("1.85") && newer.contains("1.95"), "{newer}");
        assert!(toolchain_matches(declared, RustVersion(1, 84, 0)).is_err());
    }
}
