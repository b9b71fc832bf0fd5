//! Offline licence check of the pinned dependency graph, an equivalent of
//! `cargo deny check licenses`: `cargo metadata --format-version 1 --locked`
//! lists every package of `Cargo.lock` (no network once the crates are
//! fetched), and each package's SPDX `license` expression, parsed by the
//! `spdx` crate (cargo-deny's own parser) in its crates.io-compatible lax mode
//! (`A/B` read as `A OR B`, deprecated identifiers such as `GPL-3.0` known),
//! must be satisfiable by [`ALLOWED`] licences and [`ALLOWED_EXCEPTIONS`]
//! after `WITH`. `X+` ("or any later version") is accepted iff `X` is.
//!
//! A package that declares only `license-file` (a licence text, no SPDX
//! expression) cannot be checked by machine and fails with the file named, as
//! does a package with neither field. Workspace members must declare an
//! expression too (they inherit `MIT OR Apache-2.0`, whose texts ship as
//! `LICENSE-MIT` and `LICENSE-APACHE`).
//!
//! Advisory checks (`cargo deny check advisories`, `cargo audit`) need the
//! RustSec advisory database, which cannot be fetched in this offline
//! environment, so they are not part of this check.

use std::fmt;
use std::path::Path;
use std::process::Command;

use crate::Error;

/// Licences accepted (SPDX identifiers; each is checked to be one in the tests).
pub const ALLOWED: &[&str] = &[
    "MIT",
    "Apache-2.0",
    "BSD-2-Clause",
    "BSD-3-Clause",
    "ISC",
    "Zlib",
    "Unicode-3.0",
    "Unicode-DFS-2016",
    "MPL-2.0",
    "BSL-1.0",
    "CC0-1.0",
    "Unlicense",
    "OFL-1.1",
];

/// Licence exceptions accepted after `WITH`.
pub const ALLOWED_EXCEPTIONS: &[&str] = &["LLVM-exception"];

/// Whether one licence requirement (`id`, `id+`, `id WITH exception`) is
/// accepted.
fn requirement_allowed(req: &spdx::LicenseReq) -> bool {
    let licence = match &req.license {
        // `or_later` needs no extra test: a later version of an accepted
        // licence is acceptable only through the base identifier itself.
        spdx::LicenseItem::Spdx { id, .. } => ALLOWED.contains(&id.name),
        // `LicenseRef-...` names a text outside the SPDX list: review by hand.
        spdx::LicenseItem::Other(_) => false,
    };
    let addition = match &req.addition {
        None => true,
        Some(spdx::AdditionItem::Spdx(e)) => ALLOWED_EXCEPTIONS.contains(&e.name),
        Some(spdx::AdditionItem::Other(_)) => false,
    };
    licence && addition
}

/// Whether the SPDX expression `s` is acceptable.
///
/// # Errors
/// The parse error of a malformed expression (or of an identifier that is
/// not on the SPDX list).
pub fn expression_allowed(s: &str) -> Result<bool, String> {
    let expr = spdx::Expression::parse_mode(s, spdx::ParseMode::LAX).map_err(|e| e.to_string())?;
    Ok(expr.evaluate(requirement_allowed))
}

/// A package that failed the check.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Offender {
    /// `name version`.
    pub package: String,
    /// Its `license` field (`None` if missing).
    pub license: Option<String>,
    /// Why it failed.
    pub reason: String,
}

impl fmt::Display for Offender {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.license {
            Some(l) => write!(f, "{}: `{l}` ({})", self.package, self.reason),
            None => write!(f, "{}: no license field ({})", self.package, self.reason),
        }
    }
}

/// Checks the packages of a `cargo metadata --format-version 1` document;
/// returns `(packages checked, offenders)`.
///
/// # Errors
/// When the document does not have the expected shape.
pub fn check_metadata(json: &str) -> Result<(usize, Vec<Offender>), Error> {
    let v: serde_json::Value = serde_json::from_str(json)
        .map_err(|e| Error::msg(format!("cargo metadata output is not JSON: {e}")))?;
    let members: Vec<&str> = v["workspace_members"]
        .as_array()
        .ok_or_else(|| Error::msg("cargo metadata: no workspace_members"))?
        .iter()
        .filter_map(serde_json::Value::as_str)
        .collect();
    let packages = v["packages"]
        .as_array()
        .ok_or_else(|| Error::msg("cargo metadata: no packages"))?;
    let mut offenders = Vec::new();
    for p in packages {
        let name = format!(
            "{} {}",
            p["name"].as_str().unwrap_or("?"),
            p["version"].as_str().unwrap_or("?")
        );
        let member = p["id"].as_str().is_some_and(|id| members.contains(&id));
        match (p["license"].as_str(), p["license_file"].as_str()) {
            (None, Some(file)) => offenders.push(Offender {
                package: name,
                license: None,
                reason: format!(
                    "licence given only as a file (`license-file = \"{file}\"`): \
                     not machine-checkable, review it by hand"
                ),
            }),
            (None, None) => offenders.push(Offender {
                package: name,
                license: None,
                reason: if member {
                    "a workspace member must declare `license` (inherit the workspace's)".into()
                } else {
                    "a dependency must declare an SPDX licence".into()
                },
            }),
            (Some(l), _) => match expression_allowed(l) {
                Ok(true) => {}
                Ok(false) => offenders.push(Offender {
                    package: name,
                    license: Some(l.into()),
                    reason: "not satisfiable with the allowed licences".into(),
                }),
                Err(e) => offenders.push(Offender {
                    package: name,
                    license: Some(l.into()),
                    reason: format!("malformed SPDX expression: {e}"),
                }),
            },
        }
    }
    Ok((packages.len(), offenders))
}

/// `cargo metadata --format-version 1 --locked` of the workspace at `root`
/// (offline once the crates are fetched): the document both lock-file checks
/// read, this one and [`crate::msrv`].
///
/// # Errors
/// When cargo cannot run or fails.
pub fn locked_metadata(root: &Path) -> Result<String, Error> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    eprintln!("$ cargo metadata --format-version 1 --locked");
    let out = Command::new(&cargo)
        .args(["metadata", "--format-version", "1", "--locked"])
        .current_dir(root)
        .output()
        .map_err(|e| Error::msg(format!("could not run cargo metadata: {e}")))?;
    if !out.status.success() {
        return Err(Error::msg(format!(
            "`cargo metadata --locked` failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        )));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Checks every package of the lock file ([`locked_metadata`]).
///
/// # Errors
/// When cargo fails or any package fails the check (listing them all).
pub fn check(root: &Path) -> Result<(), Error> {
    let (n, offenders) = check_metadata(&locked_metadata(root)?)?;
    if offenders.is_empty() {
        eprintln!("licence check: {n} packages, all licences allowed");
        Ok(())
    } else {
        let list: Vec<String> = offenders.iter().map(ToString::to_string).collect();
        Err(Error::msg(format!(
            "licence check: {} of {n} packages fail:\n  {}",
            offenders.len(),
            list.join("\n  ")
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expressions() {
        for ok in [
            "MIT",
            "MIT OR Apache-2.0",
            "MIT/Apache-2.0",
            "Apache-2.0 WITH LLVM-exception",
            "(MIT OR Apache-2.0) AND Unicode-3.0",
            "Apache-2.0 OR GPL-3.0",
            "Apache-2.0 WITH LLVM-exception OR Apache-2.0 OR MIT",
            "Unlicense OR MIT",
            "Zlib OR Apache-2.0 OR MIT",
        ] {
            assert_eq!(expression_allowed(ok), Ok(true), "{ok}");
        }
        for bad in [
            "GPL-3.0",
            "GPL-3.0-or-later",
            "MIT AND GPL-3.0",
            "(MIT OR Apache-2.0) AND LGPL-2.1",
            "GPL-2.0 WITH Classpath-exception-2.0",
            "Apache-2.0 WITH Classpath-exception-2.0",
        ] {
            assert_eq!(expression_allowed(bad), Ok(false), "{bad}");
        }
        for malformed in [
            "",
            "MIT OR",
            "(MIT",
            "MIT Apache-2.0",
            "MIT WITH",
            "MIT, Apache-2.0",
            // Not on the SPDX exception list: refused, not silently ignored.
            "Apache-2.0 WITH Some-other-exception",
        ] {
            assert!(expression_allowed(malformed).is_err(), "{malformed}");
        }
        // Precedence: AND binds tighter than OR.
        assert_eq!(
            expression_allowed("GPL-3.0 OR MIT AND Apache-2.0"),
            Ok(true)
        );
        assert_eq!(
            expression_allowed("MIT OR Apache-2.0 AND GPL-3.0"),
            Ok(true)
        );
        assert_eq!(
            expression_allowed("(MIT OR Apache-2.0) AND GPL-3.0"),
            Ok(false)
        );
        // `X+` follows `X`; an unknown identifier or a LicenseRef is not accepted.
        assert_eq!(expression_allowed("MPL-2.0+"), Ok(true));
        assert_eq!(expression_allowed("LGPL-2.1+"), Ok(false));
        assert_eq!(expression_allowed("LicenseRef-Proprietary"), Ok(false));
        assert!(expression_allowed("Not-A-Licence-1.0").is_err());
    }

    /// A typo in the allowlist would silently never match: every entry must
    /// be an identifier on the SPDX list.
    #[test]
    fn allowlist_is_spdx() {
        for id in ALLOWED {
            assert!(
                spdx::license_id(id).is_some(),
                "{id} is not an SPDX licence id"
            );
        }
        for id in ALLOWED_EXCEPTIONS {
            assert!(
                spdx::exception_id(id).is_some(),
                "{id} is not an SPDX exception id"
            );
        }
        assert!(spdx::license_id("MIT-but-typo").is_none());
    }

    #[test]
    fn metadata_offenders() {
        let json = r#"{"workspace_members":["m 0.1.0","u 0.1.0"],"packages":[
            {"id":"m 0.1.0","name":"m","version":"0.1.0","license":"MIT OR Apache-2.0"},
            {"id":"u 0.1.0","name":"u","version":"0.1.0","license":null},
            {"id":"a 1.0.0","name":"a","version":"1.0.0","license":"MIT OR Apache-2.0"},
            {"id":"g 2.0.0","name":"g","version":"2.0.0","license":"GPL-3.0"},
            {"id":"f 4.0.0","name":"f","version":"4.0.0","license":null,
             "license_file":"LICENSE.txt"},
            {"id":"b 5.0.0","name":"b","version":"5.0.0","license":"MIT",
             "license_file":"LICENSE"},
            {"id":"n 3.0.0","name":"n","version":"3.0.0","license":null}]}"#;
        let (n, off) = check_metadata(json).unwrap();
        assert_eq!(n, 7);
        let names: Vec<&str> = off.iter().map(|o| o.package.as_str()).collect();
        assert_eq!(names, ["u 0.1.0", "g 2.0.0", "f 4.0.0", "n 3.0.0"]);
        assert!(off[2].reason.contains("LICENSE.txt"), "{}", off[2].reason);
    }
}
