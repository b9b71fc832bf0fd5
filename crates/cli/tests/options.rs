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

/// Issue 15 item 8: simulate judges an initial state by the law's own domain
/// (the one eval and the C ABI use), and names its barrier stop margin apart:
/// cos(zeta) = 1e-9 used to be "outside |zeta| < pi/2".
#[test]
fn simulate_uses_the_laws_domain_and_names_its_stop_margin() {
    let ic = |cos_zeta: f64| format!("sph:1,0.1,0.2,{},0.1", cos_zeta.acos());
    usage_error(
        &["simulate", "--ic", &ic(0.5e-9)],
        "is in the domain D, but cos(zeta)",
    );
    usage_error(&["simulate", "--ic", &ic(1e-13)], "outside the domain D");
    usage_error(&["simulate", "--ic", "sph:1e60,0,0,0.3,0"], "exceeds 1e50");
    // eval accepts the first state: the same domain.
    let out = Command::new(BIN)
        .arg("eval")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .and_then(|mut child| {
            use std::io::Write;
            let mut stdin = child.stdin.take().unwrap();
            writeln!(
                stdin,
                "rho,delta,gamma,zeta,theta\n1,0.1,0.2,{},0.1",
                0.5e-9f64.acos()
            )?;
            drop(stdin);
            child.wait_with_output()
        })
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&out.stdout).contains(",ok"));
}

/// Issue 15 item 9: a control rate whose grid cannot be built is a usage
/// error up front (exit 2), not a failure of every run (exit 1).
#[test]
fn an_impossible_control_rate_is_a_usage_error() {
    usage_error(&["simulate", "--rate", "1e9"], "--rate 1e9 with --t-end");
}

/// Issue 15 item 9: tiny and huge option values are echoed in exponent form,
/// not as 300-digit decimals.
#[test]
fn extreme_values_are_echoed_in_exponent_form() {
    let out_dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("options-extreme");
    let out = Command::new(BIN)
        .args([
            "simulate",
            "--variant",
            "saturated",
            "--ic",
            "sph:1,0.3,0.2,0.1,0.1",
            "--t-end",
            "0.01",
            "--bounds",
            "v=0:1,q=1e-300,r=1",
            "--alpha",
            "1e308",
            "--out",
        ])
        .arg(&out_dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("|q| <= 1e-300"), "{stdout}");
    assert!(stdout.contains("alpha 1e308"), "{stdout}");
    assert!(!stdout.contains("0000000000"), "{stdout}");
}
