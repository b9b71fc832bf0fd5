//! 1. Compiles the committed CasADi-generated C of the law
//!    (`casadi/nh3d_casadi_law.c`, produced by `derive/derive/casadi_c.py`;
//!    never edited by hand) at `-O3 -march=native`.

fn main() {
    let src = "casadi/nh3d_casadi_law.c";
    println!("cargo:rerun-if-changed={src}");
    println!("cargo:rerun-if-changed=casadi/nh3d_casadi_law.h");
    println!("cargo:rerun-if-changed=build.rs");
    cc::Build::new()
        .file(src)
        .include("casadi")
        .opt_level(3)
        .flag("-march=native")
        .warnings(false)
        .compile("nh3d_casadi_law");
    // The C calls sin/cos/tan/atan/sqrt from the platform libm.
    let target_os = std::env::var("CARGO_CFG_TARGET_OS").unwrap_or_default();
    if target_os != "windows" && target_os != "macos" {
        println!("cargo:rustc-link-lib=m");
    }
}
