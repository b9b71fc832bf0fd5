//! `cargo xtask screenshots`: the report pages rendered to PNG with
//! headless Chromium, so a person can look at what a reviewer sees without a
//! desktop (issue 20). Not part of `cargo xtask test`: CI needs no browser.
//!
//! Chromium is Debian's `chromium` package (`/usr/bin/chromium`); when it is
//! missing and `apt-get` is there (as root), it is installed, otherwise the
//! command stops with a message saying how to install it. Each page is shot
//! at 1300 x 1500 px (the first screen) with a new, empty profile directory
//! and the flags that keep Chromium off the network (docs: the machine notes
//! of this workplace, `--disable-background-networking` and friends).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use crate::{Error, TempDir};

/// The pages, by screenshot name and path under the output root.
pub const PAGES: [(&str, &str); 4] = [
    ("certify", "certify/report.html"),
    ("bounded", "bounded/report.html"),
    ("select", "select/report.html"),
    ("robustness", "robustness/report.html"),
];

/// The window: the first screen a reviewer sees.
pub const WINDOW: (u32, u32) = (1300, 1500);

/// Where Debian's package puts the browser.
pub const CHROMIUM: &str = "/usr/bin/chromium";

/// Chromium's flags (besides the window, profile and output).
pub const FLAGS: [&str; 9] = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--hide-scrollbars",
];

/// How long one screenshot may take.
const SHOT_TIMEOUT: Duration = Duration::from_secs(90);

/// Options of `cargo xtask screenshots`.
#[derive(Debug, Clone)]
pub struct Options {
    /// Root of the command outputs (`out`: `out/certify/report.html`, ...).
    pub pages: PathBuf,
    /// Where the PNGs go.
    pub out: PathBuf,
    /// Write the pages first (quick runs of the commands).
    pub generate: bool,
}

/// `/usr/bin/chromium`, installed with `apt-get` when missing (if possible).
///
/// # Errors
/// A message saying how to install Chromium when it cannot be installed here.
pub fn ensure_chromium() -> Result<PathBuf, Error> {
    let exe = PathBuf::from(CHROMIUM);
    if exe.is_file() {
        return Ok(exe);
    }
    let how = "install Debian's chromium package (as root: apt-get update && apt-get install -y chromium), then rerun cargo xtask screenshots";
    if !Path::new("/usr/bin/apt-get").is_file() {
        return Err(Error::msg(format!(
            "{CHROMIUM} is missing and there is no apt-get to install it: {how}"
        )));
    }
    eprintln!("screenshots: {CHROMIUM} is missing; installing Debian's chromium package");
    for args in [
        &["update", "-qq"][..],
        &["install", "-y", "-qq", "chromium"][..],
    ] {
        let st = Command::new("apt-get")
            .args(args)
            .env("DEBIAN_FRONTEND", "noninteractive")
            .status()
            .map_err(|e| Error::msg(format!("cannot run apt-get: {e}; {how}")))?;
        if !st.success() {
            return Err(Error::msg(format!(
                "apt-get {} failed ({st}); {how}",
                args.join(" ")
            )));
        }
    }
    if exe.is_file() {
        Ok(exe)
    } else {
        Err(Error::msg(format!(
            "apt-get installed chromium but {CHROMIUM} is still missing; {how}"
        )))
    }
}

/// The Chromium command line that shoots `page` into `png`, with a fresh
/// profile directory `profile`.
#[must_use]
pub fn chromium_args(page: &Path, png: &Path, profile: &Path) -> Vec<String> {
    let mut v: Vec<String> = FLAGS.iter().map(|s| (*s).to_owned()).collect();
    v.push(format!("--user-data-dir={}", profile.display()));
    v.push(format!("--window-size={},{}", WINDOW.0, WINDOW.1));
    v.push(format!("--screenshot={}", png.display()));
    v.push(format!("file://{}", page.display()));
    v
}

fn shoot(chromium: &Path, page: &Path, png: &Path) -> Result<(), Error> {
    let profile = TempDir::new("nh3d-chromium-profile")?;
    let mut child = Command::new(chromium)
        .args(chromium_args(page, png, profile.path()))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| Error::msg(format!("cannot start {}: {e}", chromium.display())))?;
    let t0 = Instant::now();
    loop {
        if let Some(st) = child.try_wait()? {
            if st.success() && png.is_file() {
                return Ok(());
            }
            return Err(Error::msg(format!(
                "chromium failed on {} ({st})",
                page.display()
            )));
        }
        if t0.elapsed() > SHOT_TIMEOUT {
            // Our own child, by its handle.
            let _ = child.kill();
            let _ = child.wait();
            return Err(Error::msg(format!(
                "chromium took more than {} s on {}",
                SHOT_TIMEOUT.as_secs(),
                page.display()
            )));
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Writes the pages with quick runs of the commands (debug build):
/// `nh3d report --samples 200`, `nh3d select` on the park example, the
/// robustness study with `--quick`.
fn generate(root: &Path, pages: &Path) -> Result<(), Error> {
    let p = |s: &str| pages.join(s).display().to_string();
    let runs: [(&str, Vec<String>); 3] = [
        (
            "nh3d",
            vec![
                "report".into(),
                "--samples".into(),
                "200".into(),
                "--quiet".into(),
                "--out".into(),
                pages.display().to_string(),
            ],
        ),
        (
            "nh3d",
            vec![
                "select".into(),
                "--config".into(),
                root.join("examples/select/park_auv.toml")
                    .display()
                    .to_string(),
                "--quiet".into(),
                "--out".into(),
                p("select"),
            ],
        ),
        (
            "nh3d-robustness",
            vec!["--quick".into(), "--out".into(), p("robustness")],
        ),
    ];
    for (bin, args) in runs {
        let pkg = if bin == "nh3d" {
            "nh3d-cli"
        } else {
            "nh3d-robustness"
        };
        eprintln!("screenshots: {bin} {}", args.join(" "));
        let st = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
            .current_dir(root)
            .args(["run", "-q", "-p", pkg, "--bin", bin, "--"])
            .args(&args)
            .status()?;
        // select exits 2 when no candidate qualifies: still a page.
        if !matches!(st.code(), Some(0..=2)) {
            return Err(Error::msg(format!(
                "{bin} {} failed ({st})",
                args.join(" ")
            )));
        }
    }
    Ok(())
}

/// `cargo xtask screenshots`: one PNG per page that exists; returns the
/// PNGs written.
///
/// # Errors
/// No page at all, Chromium missing and not installable, a shot failing.
pub fn run(root: &Path, opts: &Options) -> Result<Vec<PathBuf>, Error> {
    let pages = if opts.pages.is_absolute() {
        opts.pages.clone()
    } else {
        root.join(&opts.pages)
    };
    let out = if opts.out.is_absolute() {
        opts.out.clone()
    } else {
        root.join(&opts.out)
    };
    if opts.generate {
        generate(root, &pages)?;
    }
    let found: Vec<(&str, PathBuf)> = PAGES
        .iter()
        .map(|(name, rel)| (*name, pages.join(rel)))
        .filter(|(name, p)| {
            let ok = p.is_file();
            if !ok {
                eprintln!(
                    "screenshots: no {name} page at {} (write it first, or pass --generate)",
                    p.display()
                );
            }
            ok
        })
        .collect();
    if found.is_empty() {
        return Err(Error::msg(format!(
            "no report page under {}: run the commands first (nh3d report, nh3d select, nh3d-robustness) or pass --generate",
            pages.display()
        )));
    }
    let chromium = ensure_chromium()?;
    std::fs::create_dir_all(&out)?;
    let mut written = Vec::new();
    for (name, page) in found {
        let page = page.canonicalize()?;
        let png = out.join(format!("{name}.png"));
        shoot(&chromium, &page, &png)?;
        println!("{}", png.display());
        written.push(png);
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_command_line_has_the_offline_flags_a_fresh_profile_and_the_window() {
        let a = chromium_args(
            Path::new("/o/certify/report.html"),
            Path::new("/s/certify.png"),
            Path::new("/tmp/prof"),
        );
        for f in [
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--user-data-dir=/tmp/prof",
            "--window-size=1300,1500",
            "--screenshot=/s/certify.png",
            "file:///o/certify/report.html",
        ] {
            assert!(a.iter().any(|x| x == f), "{f} missing in {a:?}");
        }
    }

    #[test]
    fn no_page_is_a_clear_error_before_any_browser_is_needed() {
        let d = TempDir::new("nh3d-shots-test").unwrap();
        let e = run(
            d.path(),
            &Options {
                pages: d.path().join("out"),
                out: d.path().join("shots"),
                generate: false,
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("no report page"), "{e}");
    }
}
