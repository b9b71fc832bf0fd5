//! One home for nh3d's output (issue 16, item 1): every command's files go
//! through this crate.
//!
//! - [`write_atomic`]: one file, written to a uniquely named temporary file
//!   in the target directory (`tempfile`), synced, then renamed over the
//!   target. Two threads (or processes) writing the same file never share a
//!   temporary name; a reader sees the old file or the new one, never half.
//! - [`OutputSet`]: all files of one command, staged in a temporary
//!   directory inside the destination and moved into place only when every
//!   one of them was written, so the outputs of one run appear together or
//!   not at all (no new `traj_1.csv` next to a stale `lyapunov.svg`).
//! - [`page`]: the one HTML page skeleton and stylesheet (tera templates in
//!   `templates/`, autoescape on); [`html_escape`]: the one escaper for the
//!   bodies the reports build.
//! - [`register_fonts`], [`FONT`], [`color`]: the embedded DejaVu fonts and
//!   the palette of every figure; [`log_tick`]: the tick labels of every
//!   logarithmic axis (`1e8`, not `100000000.0`); [`thin_for_pixels`]: dense
//!   polylines without the saw-tooth of plotters' integer pixel grid.
//! - [`num`] / [`sig`]: the one number formatter for prose (significant
//!   digits, short exponents, no negative zero); CSV, JSON and replay
//!   commands keep full precision instead.
//! - [`Report`]: the one report layout (verdict, key figures, evidence
//!   index, then details; table of contents; captioned figures).
//! - [`page_problems`]: the check that a written page's images, links and
//!   captions are all there.

#![forbid(unsafe_code)]

use std::fmt;
use std::fs;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use plotters::style::{FontStyle, RGBColor};

mod check;
mod layout;
mod num;
mod polyline;

pub use check::page_problems;
pub use layout::{Figure, Report, Section};
pub use num::{exact, linear_tick, log_tick, num, num_opt, sig};
pub use polyline::{thin_for_pixels, MIN_SEGMENT_PX};

/// What went wrong writing output.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OutputError {
    /// An I/O operation on `path` failed.
    Io {
        /// The file or directory.
        path: PathBuf,
        /// What was being done and the system's message.
        message: String,
    },
    /// Something that is not a regular file (a directory, say) stands where
    /// an output file goes; nothing of the set was written.
    Blocked {
        /// The blocked output path.
        path: PathBuf,
    },
    /// An output name that is not a plain file name (empty, `..`, a path).
    BadName {
        /// The name given.
        name: String,
    },
    /// The page template could not be rendered.
    Template(String),
}

impl fmt::Display for OutputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OutputError::Io { path, message } => write!(f, "{}: {message}", path.display()),
            OutputError::Blocked { path } => write!(
                f,
                "cannot write {}: something other than a file is in the way \
                 (nothing of this command's output was written)",
                path.display()
            ),
            OutputError::BadName { name } => {
                write!(f, "output name {name:?} is not a plain file name")
            }
            OutputError::Template(m) => write!(f, "page template: {m}"),
        }
    }
}

impl std::error::Error for OutputError {}

fn io<'a>(path: &'a Path, what: &str) -> impl Fn(std::io::Error) -> OutputError + 'a {
    let what = what.to_owned();
    move |e| OutputError::Io {
        path: path.to_path_buf(),
        message: format!("cannot {what}: {e}"),
    }
}

/// The directory `dest` lives in (`.` for a bare file name).
fn parent_of(dest: &Path) -> &Path {
    match dest.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Writes `bytes` to `dest` atomically: a uniquely named temporary file in
/// `dest`'s directory (so the rename stays on one file system), synced, then
/// renamed over `dest`. On error the temporary file is removed and `dest` is
/// untouched.
///
/// # Errors
/// [`OutputError::Blocked`] if a directory stands at `dest`;
/// [`OutputError::Io`] naming the file otherwise.
pub fn write_atomic(dest: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    if dest.is_dir() {
        return Err(OutputError::Blocked {
            path: dest.to_path_buf(),
        });
    }
    let mut tmp = tempfile::Builder::new()
        .prefix(".nh3d-tmp-")
        .tempfile_in(parent_of(dest))
        .map_err(io(dest, "create a temporary file for"))?;
    tmp.write_all(bytes).map_err(io(dest, "write"))?;
    tmp.as_file().sync_all().map_err(io(dest, "sync"))?;
    tmp.persist(dest)
        .map_err(|e| io(dest, "rename the temporary file onto")(e.error))?;
    Ok(())
}

/// Creates `dir` (and its parents) and checks that files can be created in it.
///
/// # Errors
/// [`OutputError::Io`] naming the directory.
pub fn prepare_dir(dir: &Path) -> Result<(), OutputError> {
    fs::create_dir_all(dir).map_err(io(dir, "create the output directory"))?;
    tempfile::Builder::new()
        .prefix(".nh3d-probe-")
        .tempfile_in(dir)
        .map_err(io(dir, "create files in the output directory"))?;
    Ok(())
}

fn check_name(name: &str) -> Result<(), OutputError> {
    let mut parts = Path::new(name).components();
    match (parts.next(), parts.next()) {
        (Some(std::path::Component::Normal(_)), None) => Ok(()),
        _ => Err(OutputError::BadName {
            name: name.to_owned(),
        }),
    }
}

/// The files of one command, written together or not at all.
///
/// Files are staged in a temporary directory inside the destination
/// directory (same file system); [`OutputSet::commit`] first checks that
/// nothing but regular files stands where they go, moves the previous
/// versions aside, renames the new files into place, and on any failure
/// puts the previous versions back. Dropping an uncommitted set removes the
/// staging directory and leaves the destination as it was.
#[derive(Debug)]
pub struct OutputSet {
    dest: PathBuf,
    staging: tempfile::TempDir,
    names: Vec<String>,
}

impl OutputSet {
    /// Starts a set for the directory `dest` (created if missing).
    ///
    /// # Errors
    /// [`OutputError::Io`] if `dest` cannot be created or written in.
    pub fn new(dest: &Path) -> Result<OutputSet, OutputError> {
        fs::create_dir_all(dest).map_err(io(dest, "create the output directory"))?;
        let staging = tempfile::Builder::new()
            .prefix(".nh3d-staging-")
            .tempdir_in(dest)
            .map_err(io(dest, "create a staging directory in"))?;
        Ok(OutputSet {
            dest: dest.to_path_buf(),
            staging,
            names: Vec::new(),
        })
    }

    /// The destination directory.
    #[must_use]
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Where `name` will be once the set is committed.
    #[must_use]
    pub fn final_path(&self, name: &str) -> PathBuf {
        self.dest.join(name)
    }

    /// A staging path for `name`, for writers that need a path of their
    /// own (plotters' bitmap backend picks the format from the extension,
    /// which the staged path keeps). The file is part of the set from now on.
    ///
    /// # Errors
    /// [`OutputError::BadName`] for a name that is not a plain file name.
    pub fn staged_path(&mut self, name: &str) -> Result<PathBuf, OutputError> {
        check_name(name)?;
        if !self.names.iter().any(|n| n == name) {
            self.names.push(name.to_owned());
        }
        Ok(self.staging.path().join(name))
    }

    /// Stages `bytes` as `name`; returns the path it will have.
    ///
    /// # Errors
    /// [`OutputError::BadName`], [`OutputError::Io`].
    pub fn write(&mut self, name: &str, bytes: &[u8]) -> Result<PathBuf, OutputError> {
        let p = self.staged_path(name)?;
        let mut f = fs::File::create(&p).map_err(io(&p, "create"))?;
        f.write_all(bytes).map_err(io(&p, "write"))?;
        f.sync_all().map_err(io(&p, "sync"))?;
        Ok(self.final_path(name))
    }

    /// Moves every staged file into the destination; returns their final
    /// paths in staging order. All or nothing: if any file cannot be placed,
    /// the ones already placed are removed and the previous versions restored.
    ///
    /// # Errors
    /// [`OutputError::Blocked`] if a non-file stands where an output goes
    /// (checked before anything moves); [`OutputError::Io`] for a staged
    /// file that was never written or a rename that failed.
    pub fn commit(self) -> Result<Vec<PathBuf>, OutputError> {
        for name in &self.names {
            let fin = self.final_path(name);
            if let Ok(m) = fs::symlink_metadata(&fin) {
                if !m.is_file() {
                    return Err(OutputError::Blocked { path: fin });
                }
            }
            let staged = self.staging.path().join(name);
            if !staged.is_file() {
                return Err(OutputError::Io {
                    path: fin,
                    message: "was staged but never written".to_owned(),
                });
            }
        }
        let old_dir = self.staging.path().join(".previous");
        fs::create_dir(&old_dir).map_err(io(&old_dir, "create"))?;
        // Previous versions moved aside, then the new files moved in; `undo`
        // reverses whatever of both had happened.
        let mut moved_aside: Vec<&str> = Vec::new();
        let mut placed: Vec<&str> = Vec::new();
        let undo = |aside: &[&str], placed: &[&str]| {
            for n in placed {
                let _ = fs::remove_file(self.dest.join(n));
            }
            for n in aside {
                let _ = fs::rename(old_dir.join(n), self.dest.join(n));
            }
        };
        for name in &self.names {
            let fin = self.final_path(name);
            if fin.exists() {
                if let Err(e) = fs::rename(&fin, old_dir.join(name)) {
                    undo(&moved_aside, &placed);
                    return Err(io(&fin, "move the previous version aside")(e));
                }
                moved_aside.push(name);
            }
        }
        for name in &self.names {
            let fin = self.final_path(name);
            if let Err(e) = fs::rename(self.staging.path().join(name), &fin) {
                undo(&moved_aside, &placed);
                return Err(io(&fin, "move into place")(e));
            }
            placed.push(name);
        }
        Ok(self.names.iter().map(|n| self.dest.join(n)).collect())
    }
}

/// `s` escaped for HTML text and attribute values: `&`, `<`, `>`, `"`, `'`.
#[must_use]
pub fn html_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

const PAGE_TEMPLATE: &str = include_str!("../templates/page.html");
/// The stylesheet of every HTML report (`templates/style.css`).
pub const STYLESHEET: &str = include_str!("../templates/style.css");

/// The one HTML page: `title` (in `<title>`) and `heading` (the `<h1>`) are
/// escaped by the template (autoescape on); `body` is inserted as it is:
/// the caller builds it with [`html_escape`].
///
/// # Errors
/// [`OutputError::Template`] (only if the shipped template were broken).
pub fn page(title: &str, heading: &str, body: &str) -> Result<String, OutputError> {
    let mut tera = tera::Tera::default();
    tera.autoescape_on(vec![".html"]);
    tera.add_raw_template("page.html", PAGE_TEMPLATE)
        .map_err(|e| OutputError::Template(e.to_string()))?;
    let mut ctx = tera::Context::new();
    ctx.insert("title", title);
    ctx.insert("heading", heading);
    ctx.insert("stylesheet", STYLESHEET);
    ctx.insert("body", body);
    tera.render("page.html", &ctx)
        .map_err(|e| OutputError::Template(e.to_string()))
}

/// Font family of every figure's text (registered by [`register_fonts`]).
pub const FONT: &str = "sans-serif";

/// The line palette of every figure (matplotlib's first six).
pub const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// The `i`-th palette colour (cycling).
#[must_use]
pub fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Registers the embedded DejaVu fonts (crate `dejavu`) for plotters'
/// `ab_glyph` text backend under the family names the figures use
/// (`sans-serif`, plus `serif` and `monospace`). With `ab_glyph` enabled
/// (feature unification makes it so for every figure in the workspace),
/// drawing text in a family that was never registered fails with
/// `FontUnavailable` even on the SVG backend, which measures text. Idempotent.
pub fn register_fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let fonts: [(&str, FontStyle, &'static [u8]); 6] = [
            ("sans-serif", FontStyle::Normal, dejavu::sans::regular()),
            ("sans-serif", FontStyle::Bold, dejavu::sans::bold()),
            ("sans-serif", FontStyle::Oblique, dejavu::sans::oblique()),
            ("sans-serif", FontStyle::Italic, dejavu::sans::oblique()),
            ("serif", FontStyle::Normal, dejavu::serif::regular()),
            ("monospace", FontStyle::Normal, dejavu::sans_mono::regular()),
        ];
        for (name, style, bytes) in fonts {
            // The embedded fonts are valid TrueType files; if registration
            // failed anyway, drawing reports the font error.
            let _ = plotters::style::register_font(name, style, bytes);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    fn listing(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn escaper_escapes_all_five() {
        assert_eq!(
            html_escape(r#"a&b<c>d"e'f"#),
            "a&amp;b&lt;c&gt;d&quot;e&#39;f"
        );
        assert_eq!(html_escape("plain / text"), "plain / text");
    }

    #[test]
    fn page_escapes_title_not_body() {
        let p = page("a<b", "x & y", "<p>kept</p>").unwrap();
        assert!(p.contains("<title>a&lt;b</title>"), "{p}");
        assert!(p.contains("<h1>x &amp; y</h1>"), "{p}");
        assert!(p.contains("<p>kept</p>"), "{p}");
        assert!(p.contains(STYLESHEET), "{p}");
        assert!(p.starts_with("<!DOCTYPE html>"));
    }

    #[test]
    fn write_atomic_replaces_and_leaves_no_temporaries() {
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("a.txt");
        write_atomic(&f, b"one").unwrap();
        write_atomic(&f, b"two").unwrap();
        assert_eq!(fs::read(&f).unwrap(), b"two");
        assert_eq!(listing(d.path()), ["a.txt"]);
    }

    #[test]
    fn write_atomic_from_many_threads_never_collides() {
        // With temporary names from the PID only, two threads writing the
        // same file shared one temporary file: interleaved or lost writes.
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("shared.txt");
        let bodies: Vec<Vec<u8>> = (0..8u8).map(|k| vec![b'a' + k; 100_000]).collect();
        std::thread::scope(|s| {
            for b in &bodies {
                let f = &f;
                s.spawn(move || {
                    for _ in 0..5 {
                        write_atomic(f, b).unwrap();
                    }
                });
            }
        });
        let got = fs::read(&f).unwrap();
        assert!(bodies.contains(&got), "the file is a mix of writes");
        assert_eq!(listing(d.path()), ["shared.txt"]);
    }

    #[test]
    fn write_atomic_onto_a_directory_is_blocked() {
        let d = tempfile::tempdir().unwrap();
        let f = d.path().join("x.csv");
        fs::create_dir(&f).unwrap();
        assert!(matches!(
            write_atomic(&f, b"1"),
            Err(OutputError::Blocked { .. })
        ));
    }

    #[test]
    fn output_set_commits_all_files() {
        let d = tempfile::tempdir().unwrap();
        fs::write(d.path().join("b.txt"), b"old").unwrap();
        let mut set = OutputSet::new(d.path()).unwrap();
        set.write("a.txt", b"A").unwrap();
        set.write("b.txt", b"B").unwrap();
        let staged = set.staged_path("c.txt").unwrap();
        fs::write(staged, b"C").unwrap();
        // Nothing is visible before the commit.
        assert_eq!(fs::read(d.path().join("b.txt")).unwrap(), b"old");
        assert!(!d.path().join("a.txt").exists());
        let paths = set.commit().unwrap();
        assert_eq!(paths.len(), 3);
        assert_eq!(fs::read(d.path().join("a.txt")).unwrap(), b"A");
        assert_eq!(fs::read(d.path().join("b.txt")).unwrap(), b"B");
        assert_eq!(fs::read(d.path().join("c.txt")).unwrap(), b"C");
        assert_eq!(listing(d.path()), ["a.txt", "b.txt", "c.txt"]);
    }

    #[test]
    fn output_set_with_a_blocked_file_changes_nothing() {
        let d = tempfile::tempdir().unwrap();
        fs::write(d.path().join("a.txt"), b"stale").unwrap();
        fs::create_dir(d.path().join("b.txt")).unwrap();
        let mut set = OutputSet::new(d.path()).unwrap();
        set.write("a.txt", b"new").unwrap();
        set.write("b.txt", b"new").unwrap();
        set.write("c.txt", b"new").unwrap();
        let e = set.commit().unwrap_err();
        assert!(matches!(e, OutputError::Blocked { ref path } if path.ends_with("b.txt")));
        assert_eq!(fs::read(d.path().join("a.txt")).unwrap(), b"stale");
        assert!(!d.path().join("c.txt").exists());
        assert_eq!(listing(d.path()), ["a.txt", "b.txt"]);
    }

    #[test]
    fn dropped_set_leaves_the_destination_alone() {
        let d = tempfile::tempdir().unwrap();
        {
            let mut set = OutputSet::new(d.path()).unwrap();
            set.write("a.txt", b"A").unwrap();
        }
        assert!(listing(d.path()).is_empty());
    }

    #[test]
    fn output_names_must_be_plain() {
        let d = tempfile::tempdir().unwrap();
        let mut set = OutputSet::new(d.path()).unwrap();
        for bad in ["", "..", "a/b", "/abs"] {
            assert!(
                matches!(set.write(bad, b"x"), Err(OutputError::BadName { .. })),
                "{bad:?}"
            );
        }
    }
}
