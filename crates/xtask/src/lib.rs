//! nh3d project automation (`cargo xtask ...`), in the style of
//! rust-analyzer's xtask: plain Rust, no build scripts, every subcommand takes
//! the workspace root as a parameter so tests can point it at a temp copy.
//!
//! * [`python`]: the derivation venv (`setup`), `derive emit`, `derive prove`;
//! * [`ir`], [`printer`], [`render`]: the IR, the project's own Rust printer,
//!   and the tera templates that render the generated crate;
//! * [`codegen`]: `ensure_file_contents` and `cargo xtask codegen [--check]`;
//! * [`api`]: the public-API listing of the generated crate and its semver rule;
//! * [`cheader`]: the C header of `crates/ffi`, rendered by cbindgen;
//! * [`test_cmd`]: `cargo xtask test`, the project's single test command;
//! * [`licenses`], [`msrv`]: the licence and `rust-version` checks of the lock file;
//! * [`screenshots`]: `cargo xtask screenshots`, the report pages as PNG
//!   (headless Chromium; not part of `cargo xtask test`);
//! * [`interp`]: an f64 interpreter of the IR (same evaluation order as the
//!   printed code).

pub mod api;
pub mod cheader;
pub mod codegen;
pub mod interp;
pub mod ir;
pub mod licenses;
pub mod msrv;
pub mod printer;
pub mod python;
pub mod render;
pub mod screenshots;
pub mod test_cmd;
mod util;

pub use util::{Error, TempDir};

/// The generated crate's stable primitives, compiled from the very file the
/// renderer copies into `generated/src/primitives.rs`.
pub mod primitives {
    include!("../templates/primitives_core.rs");
}

/// The f32 primitives of `nh3d_generated::single`, compiled from the very
/// file the renderer copies into `generated/src/single/primitives.rs`.
pub mod primitives_f32 {
    include!("../templates/primitives_f32_core.rs");
}

/// The workspace root (two levels above this crate's manifest).
pub fn project_root() -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    dir.ancestors()
        .nth(2)
        .map(std::path::Path::to_path_buf)
        .unwrap_or_else(|| dir.to_path_buf())
}
