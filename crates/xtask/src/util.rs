//! Error type and a self-deleting temporary directory.

use std::fmt;
use std::path::{Path, PathBuf};

/// An xtask error: a message for the user (with its cause chain folded in).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error(String);

impl Error {
    /// An error with this message.
    pub fn msg(m: impl Into<String>) -> Error {
        Error(m.into())
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Error {}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Error {
        Error(format!("I/O error: {e}"))
    }
}

impl From<tera::Error> for Error {
    fn from(e: tera::Error) -> Error {
        let mut s = e.to_string();
        let mut src = std::error::Error::source(&e);
        while let Some(cause) = src {
            s.push_str(": ");
            s.push_str(&cause.to_string());
            src = cause.source();
        }
        Error(s)
    }
}

/// A fresh directory under the system temp dir (`tempfile`), removed on drop
/// unless kept.
#[derive(Debug)]
pub struct TempDir(tempfile::TempDir);

impl TempDir {
    /// Create `<tmp>/<prefix>-<random>`.
    pub fn new(prefix: &str) -> Result<TempDir, Error> {
        tempfile::Builder::new()
            .prefix(&format!("{prefix}-"))
            .tempdir()
            .map(TempDir)
            .map_err(|e| Error::msg(format!("creating a temp dir `{prefix}-*`: {e}")))
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        self.0.path()
    }

    /// Do not delete the directory on drop; return its path.
    pub fn keep(self) -> PathBuf {
        self.0.keep()
    }
}
