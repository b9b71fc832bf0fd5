//! Atomic file output: write to a temporary file in the same directory, then rename.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// A temporary path next to `dest` that keeps `dest`'s extension (the
/// bitmap backend picks the image format from the extension).
pub fn temp_path(dest: &Path) -> PathBuf {
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    dest.with_file_name(format!(".tmp-{}-{name}", std::process::id()))
}

/// Writes `bytes` to `dest` atomically (temp file + rename).
pub fn write_atomic(dest: &Path, bytes: &[u8]) -> Result<(), String> {
    let tmp = temp_path(dest);
    let res = (|| -> std::io::Result<()> {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        Ok(())
    })();
    finish(&tmp, dest, res.map_err(|e| e.to_string()))
}

/// Renames `tmp` to `dest` if `res` is `Ok`, otherwise removes `tmp`.
pub fn finish(tmp: &Path, dest: &Path, res: Result<(), String>) -> Result<(), String> {
    match res {
        Ok(()) => fs::rename(tmp, dest).map_err(|e| {
            let _ = fs::remove_file(tmp);
            format!("cannot rename {} to {}: {e}", tmp.display(), dest.display())
        }),
        Err(e) => {
            let _ = fs::remove_file(tmp);
            Err(format!("cannot write {}: {e}", dest.display()))
        }
    }
}

/// Creates `dir` (and parents) and checks that a file can be created in it.
pub fn prepare_dir(dir: &Path) -> Result<(), String> {
    fs::create_dir_all(dir)
        .map_err(|e| format!("cannot create output directory {}: {e}", dir.display()))?;
    let probe = dir.join(format!(".tmp-{}-probe", std::process::id()));
    fs::File::create(&probe)
        .and_then(|mut f| f.write_all(b"probe"))
        .map_err(|e| format!("output directory {} is not writable: {e}", dir.display()))?;
    fs::remove_file(&probe).map_err(|e| format!("cannot clean up {}: {e}", probe.display()))?;
    Ok(())
}
