//! Offline licence check of the pinned dependency graph, an equivalent of
//! `cargo deny check licenses`: `cargo metadata --format-version 1 --locked`
//! lists every package of `Cargo.lock` (no network once the crates are
//! fetched), and each package's SPDX `license` expression must be satisfied
//! by [`ALLOWED`]: `A OR B` passes if either side does, `A AND B` if both,
//! `A WITH E` if `A` is allowed and `E` is in [`ALLOWED_EXCEPTIONS`];
//! parentheses group, and the legacy `A/B` spelling is read as `A OR B` (as
//! cargo-deny does). A package without a `license` field fails, except the
//! workspace's own members.
//!
//! Advisory checks (`cargo deny check advisories`, `cargo audit`) need the
//! RustSec advisory database, which cannot be fetched in this offline
//! environment, so they are not part of this check.

use std::fmt;
use std::path::Path;
use std::process::Command;

use crate::Error;

/// Licences accepted (SPDX identifiers).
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

#[derive(Clone, Debug, PartialEq, Eq)]
enum Tok {
    Id(String),
    And,
    Or,
    With,
    Open,
    Close,
}

fn lex(s: &str) -> Result<Vec<Tok>, String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let flush = |cur: &mut String, out: &mut Vec<Tok>| {
        if !cur.is_empty() {
            out.push(match cur.as_str() {
                "AND" => Tok::And,
                "OR" => Tok::Or,
                "WITH" => Tok::With,
                _ => Tok::Id(cur.clone()),
            });
            cur.clear();
        }
    };
    for ch in s.chars() {
        match ch {
            '(' | ')' | '/' => {
                flush(&mut cur, &mut out);
                out.push(match ch {
                    '(' => Tok::Open,
                    ')' => Tok::Close,
                    _ => Tok::Or,
                });
            }
            c if c.is_whitespace() => flush(&mut cur, &mut out),
            c if c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '+' | ':') => cur.push(c),
            c => return Err(format!("unexpected character `{c}`")),
        }
    }
    flush(&mut cur, &mut out);
    Ok(out)
}

/// A parsed SPDX licence expression.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Expr {
    /// A licence identifier (a trailing `+` kept).
    Licence(String),
    /// `licence WITH exception`.
    With(Box<Expr>, String),
    /// Conjunction.
    And(Box<Expr>, Box<Expr>),
    /// Disjunction.
    Or(Box<Expr>, Box<Expr>),
}

struct Parser {
    toks: Vec<Tok>,
    pos: usize,
}

impl Parser {
    fn peek(&self) -> Option<&Tok> {
        self.toks.get(self.pos)
    }
    fn next(&mut self) -> Option<Tok> {
        let t = self.toks.get(self.pos).cloned();
        self.pos += 1;
        t
    }
    fn or(&mut self) -> Result<Expr, String> {
        let mut e = self.and()?;
        while self.peek() == Some(&Tok::Or) {
            self.pos += 1;
            e = Expr::Or(Box::new(e), Box::new(self.and()?));
        }
        Ok(e)
    }
    fn and(&mut self) -> Result<Expr, String> {
        let mut e = self.with()?;
        while self.peek() == Some(&Tok::And) {
            self.pos += 1;
            e = Expr::And(Box::new(e), Box::new(self.with()?));
        }
        Ok(e)
    }
    fn with(&mut self) -> Result<Expr, String> {
        let e = self.atom()?;
        if self.peek() == Some(&Tok::With) {
            self.pos += 1;
            return match self.next() {
                Some(Tok::Id(x)) => Ok(Expr::With(Box::new(e), x)),
                t => Err(format!("expected an exception after WITH, found {t:?}")),
            };
        }
        Ok(e)
    }
    fn atom(&mut self) -> Result<Expr, String> {
        match self.next() {
            Some(Tok::Id(x)) => Ok(Expr::Licence(x)),
            Some(Tok::Open) => {
                let e = self.or()?;
                match self.next() {
                    Some(Tok::Close) => Ok(e),
                    t => Err(format!("expected `)`, found {t:?}")),
                }
            }
            t => Err(format!("expected a licence or `(`, found {t:?}")),
        }
    }
}

/// Parses an SPDX expression.
///
/// # Errors
/// A message describing the syntax error.
pub fn parse(s: &str) -> Result<Expr, String> {
    let mut p = Parser {
        toks: lex(s)?,
        pos: 0,
    };
    let e = p.or()?;
    if p.pos != p.toks.len() {
        return Err(format!("trailing input after position {}", p.pos));
    }
    Ok(e)
}

impl Expr {
    /// Whether the expression is satisfiable with [`ALLOWED`] licences and
    /// [`ALLOWED_EXCEPTIONS`].
    pub fn allowed(&self) -> bool {
        match self {
            // `X+` ("X or any later version"): accepted iff X is.
            Expr::Licence(id) => ALLOWED.contains(&id.strip_suffix('+').unwrap_or(id)),
            Expr::With(e, x) => e.allowed() && ALLOWED_EXCEPTIONS.contains(&x.as_str()),
            Expr::And(a, b) => a.allowed() && b.allowed(),
            Expr::Or(a, b) => a.allowed() || b.allowed(),
        }
    }
}

/// Whether the SPDX expression `s` is acceptable.
///
/// # Errors
/// The parse error of a malformed expression.
pub fn expression_allowed(s: &str) -> Result<bool, String> {
    parse(s).map(|e| e.allowed())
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
        match p["license"].as_str() {
            None if member => {}
            None => offenders.push(Offender {
                package: name,
                license: None,
                reason: "a dependency must declare an SPDX licence".into(),
            }),
            Some(l) => match expression_allowed(l) {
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

/// Runs `cargo metadata --format-version 1 --locked` in `root` and checks
/// every package of the lock file.
///
/// # Errors
/// When cargo fails or any package fails the check (listing them all).
pub fn check(root: &Path) -> Result<(), Error> {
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
    let (n, offenders) = check_metadata(&String::from_utf8_lossy(&out.stdout))?;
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
            "Apache-2.0 WITH Some-other-exception",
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
        ] {
            assert!(expression_allowed(malformed).is_err(), "{malformed}");
        }
        assert_eq!(
            parse("A OR B AND C").unwrap(),
            Expr::Or(
                Box::new(Expr::Licence("A".into())),
                Box::new(Expr::And(
                    Box::new(Expr::Licence("B".into())),
                    Box::new(Expr::Licence("C".into()))
                ))
            )
        );
    }

    #[test]
    fn metadata_offenders() {
        let json = r#"{"workspace_members":["m 0.1.0"],"packages":[
            {"id":"m 0.1.0","name":"m","version":"0.1.0","license":null},
            {"id":"a 1.0.0","name":"a","version":"1.0.0","license":"MIT OR Apache-2.0"},
            {"id":"g 2.0.0","name":"g","version":"2.0.0","license":"GPL-3.0"},
            {"id":"n 3.0.0","name":"n","version":"3.0.0","license":null}]}"#;
        let (n, off) = check_metadata(json).unwrap();
        assert_eq!(n, 4);
        let names: Vec<&str> = off.iter().map(|o| o.package.as_str()).collect();
        assert_eq!(names, ["g 2.0.0", "n 3.0.0"]);
    }
}
