//! `cargo xtask codegen [--check] [--skip-derive]` and `ensure_file_contents`
//! (after rust-analyzer's `xtask/src/codegen.rs`).

use std::path::Path;

use crate::render::{self, GeneratedFile, IR_PATH};
use crate::{python, Error};

/// What [`ensure_file_contents`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// The file already had these contents.
    Unchanged,
    /// The file was (re)written.
    Updated,
    /// Check mode: the file differs (or is missing) and was not touched.
    Stale,
}

/// The message for a stale file.
pub fn stale_message(rel: &str) -> String {
    format!("{rel} is not up to date, run `cargo xtask codegen`")
}

/// Make `root/rel` contain exactly `contents`. In check mode never write:
/// report [`Outcome::Stale`] if it differs. Otherwise write atomically (temp
/// file in the same directory, then rename) and only if it changed.
pub fn ensure_file_contents(
    root: &Path,
    rel: &str,
    contents: &str,
    check: bool,
) -> Result<Outcome, Error> {
    let path = root.join(rel);
    if let Ok(old) = std::fs::read(&path) {
        if old == contents.as_bytes() {
            return Ok(Outcome::Unchanged);
        }
    }
    if check {
        return Ok(Outcome::Stale);
    }
    let dir = path
        .parent()
        .ok_or_else(|| Error::msg(format!("{rel}: no parent directory")))?;
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::msg(format!("creating {}: {e}", dir.display())))?;
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| Error::msg(format!("{rel}: bad file name")))?;
    let tmp = dir.join(format!(".{name}.xtask-tmp-{}", std::process::id()));
    std::fs::write(&tmp, contents)
        .map_err(|e| Error::msg(format!("writing {}: {e}", tmp.display())))?;
    std::fs::rename(&tmp, &path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::msg(format!(
            "renaming {} -> {}: {e}",
            tmp.display(),
            path.display()
        ))
    })?;
    Ok(Outcome::Updated)
}

/// Options of `cargo xtask codegen`.
#[derive(Clone, Copy, Debug, Default)]
pub struct CodegenOptions {
    /// Compare only; fail listing every stale file.
    pub check: bool,
    /// Do not run the derivation; render from the committed `generated/ir.json`.
    pub skip_derive: bool,
}

/// The derivation outputs tracked in the repository: (path in the derive
/// output dir, path in the workspace).
pub const DERIVED_FILES: &[(&str, &str)] = &[
    ("ir.json", IR_PATH),
    ("certificate.md", "docs/certificate.md"),
    ("certificate.json", "docs/certificate.json"),
    // CasADi-generated C of the same law, for the benchmark only.
    (
        "casadi/nh3d_casadi_law.c",
        "crates/bench/casadi/nh3d_casadi_law.c",
    ),
    (
        "casadi/nh3d_casadi_law.h",
        "crates/bench/casadi/nh3d_casadi_law.h",
    ),
];

/// Directory whose `.rs` files are owned entirely by the renderer.
const GENERATED_SRC: &str = "generated/src";

/// Run codegen against the workspace at `root`.
pub fn codegen(root: &Path, opts: CodegenOptions) -> Result<(), Error> {
    let mut files: Vec<(String, String)> = Vec::new();
    let mut toolchain_note = None;
    let ir_text = if opts.skip_derive {
        let p = root.join(IR_PATH);
        std::fs::read_to_string(&p).map_err(|e| {
            Error::msg(format!(
                "reading {}: {e}\n(--skip-derive renders from the committed IR; run `cargo xtask codegen` to derive it)",
                p.display()
            ))
        })?
    } else {
        let out = crate::TempDir::new("nh3d-derive")?;
        python::derive_emit(root, out.path())?;
        let mut ir_text = None;
        for (name, rel) in DERIVED_FILES {
            let p = out.path().join(name);
            let text = std::fs::read_to_string(&p).map_err(|e| {
                Error::msg(format!(
                    "the derivation did not write {name} ({}): {e}",
                    p.display()
                ))
            })?;
            if *rel == IR_PATH {
                ir_text = Some(text.clone());
            }
            files.push(((*rel).to_owned(), text));
        }
        let ir_text = ir_text.ok_or_else(|| Error::msg("no ir.json"))?;
        let requirements = std::fs::read_to_string(root.join(python::REQUIREMENTS))?;
        let committed = std::fs::read_to_string(root.join(IR_PATH)).ok();
        toolchain_note = python::toolchain_mismatch(&requirements, &ir_text, committed.as_deref());
        if let Some(note) = &toolchain_note {
            eprintln!("codegen: warning: {note}");
        }
        ir_text
    };
    let rendered: Vec<GeneratedFile> = render::render(&ir_text, root)?;
    files.extend(
        rendered
            .iter()
            .map(|f| (f.path.to_owned(), f.contents.clone())),
    );
    // The C header of crates/ffi (cbindgen), when the workspace has that crate.
    if let Some(header) = crate::cheader::render_header(root)? {
        files.push((crate::cheader::HEADER_PATH.to_owned(), header));
    }

    // Semver: an API change must come with a version bump, in both modes.
    if let Some((_, listing)) = files.iter().find(|(r, _)| r == render::API_PATH) {
        check_api_version(root, listing)?;
    }

    let mut stale = Vec::new();
    for (rel, contents) in &files {
        match ensure_file_contents(root, rel, contents, opts.check)? {
            Outcome::Unchanged => {}
            Outcome::Updated => eprintln!("codegen: updated {rel}"),
            Outcome::Stale => stale.push(stale_message(rel)),
        }
    }
    // Files under generated/src that the renderer no longer produces.
    for rel in rust_files_under(root, GENERATED_SRC)? {
        if files.iter().any(|(r, _)| *r == rel) {
            continue;
        }
        if opts.check {
            stale.push(format!(
                "{rel} is not produced by the renderer, run `cargo xtask codegen` (it deletes it)"
            ));
        } else {
            std::fs::remove_file(root.join(&rel))?;
            eprintln!("codegen: removed {rel}");
        }
    }
    if stale.is_empty() {
        if opts.check {
            eprintln!("codegen --check: {} files up to date", files.len());
        }
        Ok(())
    } else {
        if let Some(note) = toolchain_note {
            stale.insert(0, format!("codegen --check: {note}"));
        }
        Err(Error::msg(stale.join("\n")))
    }
}

/// Compares the new public-API listing with the committed one
/// ([`crate::api::check_version`]); no committed listing is the first one.
fn check_api_version(root: &Path, new_listing: &str) -> Result<(), Error> {
    let Ok(committed) = std::fs::read_to_string(root.join(render::API_PATH)) else {
        return Ok(());
    };
    let bad = |what: &str, e: String| Error::msg(format!("{}: {what}: {e}", render::API_PATH));
    let (old_v, old_api) =
        crate::api::parse_listing(&committed).map_err(|e| bad("committed listing", e))?;
    let (new_v, new_api) =
        crate::api::parse_listing(new_listing).map_err(|e| bad("new listing", e))?;
    crate::api::check_version((old_v, &old_api), (new_v, &new_api)).map_err(Error::msg)
}

fn rust_files_under(root: &Path, rel: &str) -> Result<Vec<String>, Error> {
    let mut out = Vec::new();
    let mut stack = vec![rel.to_owned()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(root.join(&dir)) else {
            continue;
        };
        for entry in entries {
            let entry = entry?;
            let name = entry.file_name().to_string_lossy().into_owned();
            let child = format!("{dir}/{name}");
            if entry.file_type()?.is_dir() {
                stack.push(child);
            } else if name.ends_with(".rs") {
                out.push(child);
            }
        }
    }
    out.sort();
    Ok(out)
}
