//! Options that a command would silently ignore or misread are usage errors
//! (exit 2, nothing written): issue 15 item 9.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_nh3d");

fn usage_error(args: &[&str], expect: &str) {
    let out_dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("options-out");
    let _ = std::fs::remove_dir_all(&out_dir);
    let out = Command::new(BIN)
        .args(args)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(stderr.contains(expect), "{args:?}: {stderr}");
    assert!(!stderr.contains(" { "), "a Rust debug dump: {stderr}");
    assert!(
        !out_dir.exists(),
        "{args:?}: nothing is written on a usage error"
    );
}

#[test]
fn options_the_variant_does_not_use_are_refused() {
    for cmd in ["simulate", "certify"] {
        usage_error(
            &[cmd, "--bounds", "q=2"],
            "--bounds not used by --variant nominal",
        );
        usage_error(
            &[cmd, "--variant", "clipped", "--alpha", "0.3"],
            "--alpha not used by --variant clipped",
        );
    }
}

#[test]
fn empty_bounds_and_zero_gains_read_as_prose() {
    usage_error(
        &["simulate", "--variant", "saturated", "--bounds", ""],
        "--bounds is empty",
    );
    usage_error(&["simulate", "--gains", "0,1,1,1,1"], "k1 = 0");
}
