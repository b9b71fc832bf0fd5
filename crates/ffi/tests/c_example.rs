//! Compile `examples/c/nh3d_example.c` with the system C compiler (`$CC`,
//! default `cc`) against the committed header and the static library cargo
//! built for this test, run it, and check every line it prints against the
//! Rust law (`nh3d_generated`), to 1e-15 relative (in practice bit-identical).

use std::path::{Path, PathBuf};
use std::process::Command;

use nh3d_ffi::status_of;
use nh3d_generated as law;

const REL_TOL: f64 = 1e-15;

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .nth(2)
        .expect("crates/ffi is two levels below the workspace root")
        .to_path_buf()
}

/// `libnh3d_ffi.a`: cargo builds every crate-type of the library (staticlib
/// included) before linking the integration tests against its rlib, into the
/// same `deps/` directory as this test executable, and uplifts it one level up.
fn static_lib() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let deps = exe.parent().expect("deps dir");
    let candidates = [
        deps.join("libnh3d_ffi.a"),
        deps.parent()
            .map_or_else(PathBuf::new, |d| d.join("libnh3d_ffi.a")),
    ];
    for c in &candidates {
        if c.is_file() {
            return c.clone();
        }
    }
    panic!(
        "libnh3d_ffi.a not found next to the test executable (looked at {candidates:?}); \
         build it with `cargo build -p nh3d-ffi`"
    );
}

fn compile_example() -> PathBuf {
    let root = workspace_root();
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("nh3d_example");
    let cc = std::env::var_os("CC").unwrap_or_else(|| "cc".into());
    let mut cmd = Command::new(&cc);
    cmd.args([
        "-std=c99",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
        "-O2",
    ])
    .arg("-I")
    .arg(root.join("crates/ffi/include"))
    .arg(root.join("examples/c/nh3d_example.c"))
    .arg(static_lib())
    .args(["-lm", "-lpthread", "-ldl"])
    .arg("-o")
    .arg(&out);
    let o = cmd
        .output()
        .unwrap_or_else(|e| panic!("could not run the C compiler {cc:?}: {e}"));
    assert!(
        o.status.success(),
        "{cmd:?} failed:\n{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

fn num(s: &str) -> f64 {
    s.parse()
        .unwrap_or_else(|e| panic!("not a number: {s:?}: {e}"))
}

fn close(got: f64, want: f64) -> bool {
    got == want || (got - want).abs() <= REL_TOL * want.abs()
}

fn assert_values(line: &str, got: &[&str], want: &[f64]) {
    assert_eq!(got.len(), want.len(), "{line}: wrong number of outputs");
    for (g, w) in got.iter().zip(want) {
        let g = num(g);
        assert!(close(g, *w), "{line}: C gives {g:e}, Rust {w:e}");
    }
}

/// Check `status name values...` against a Rust result.
fn check_result(line: &str, rest: &[&str], want: Result<Vec<f64>, law::LawError>) {
    let status: i32 = rest[0].parse().expect("status");
    let name = rest[1];
    match want {
        Ok(values) => {
            assert_eq!(status, 0, "{line}: Rust says ok");
            assert_eq!(name, "ok", "{line}");
            assert_values(line, &rest[2..], &values);
        }
        Err(e) => {
            assert_eq!(status, status_of(&e), "{line}: Rust says {e}");
            assert_eq!(name, e.kind(), "{line}");
            assert_eq!(rest.len(), 2, "{line}: outputs printed on error");
        }
    }
}

fn state(t: &[&str]) -> law::Spherical {
    law::Spherical {
        rho: num(t[0]),
        delta: num(t[1]),
        gamma: num(t[2]),
        zeta: num(t[3]),
        theta: num(t[4]),
    }
}

#[test]
fn c_example_matches_the_rust_law() {
    let exe = compile_example();
    let o = Command::new(&exe).output().expect("run the C example");
    let stdout = String::from_utf8(o.stdout).expect("utf-8");
    assert!(
        o.status.success(),
        "the C example failed ({}):\n{stdout}{}",
        o.status,
        String::from_utf8_lossy(&o.stderr)
    );
    let g = law::Gains::PAPER;
    let mut seen = std::collections::BTreeMap::<String, usize>::new();
    let mut law_ok = 0;
    let mut outside_domain = 0;
    let mut law_f32_ok = 0;
    let mut outside_f32_region = 0;
    for line in stdout.lines() {
        let t: Vec<&str> = line.split(' ').collect();
        let key = match t[0] {
            "null" | "untouched" => format!("{} {}", t[0], t[1]),
            k => k.to_owned(),
        };
        *seen.entry(key).or_default() += 1;
        match t[0] {
            "version" => assert_eq!(t[1], env!("CARGO_PKG_VERSION")),
            "law" => {
                let s = state(&t[1..6]);
                let want = law::law(&s, &g).map(|u| vec![u.v, u.q, u.r_tilde, u.r]);
                law_ok += usize::from(want.is_ok());
                if let Err(law::LawError::OutsideDomain { zeta }) = want {
                    assert_eq!(zeta, 2.0);
                    outside_domain += 1;
                }
                check_result(line, &t[6..], want);
            }
            "law_f32" => {
                // `%.9g` round-trips an f32 exactly.
                let f = |x: &str| -> f32 { x.parse().expect("f32") };
                let s = law::single::Spherical::from_array([
                    f(t[1]),
                    f(t[2]),
                    f(t[3]),
                    f(t[4]),
                    f(t[5]),
                ]);
                let want = law::single::law(&s, &law::single::Gains::PAPER)
                    .map(|u| [u.v, u.q, u.r_tilde, u.r].map(f64::from).to_vec());
                law_f32_ok += usize::from(want.is_ok());
                if let Err(law::LawError::OutsideF32Region { quantity, .. }) = want {
                    assert_eq!(quantity, "zeta", "{line}");
                    outside_f32_region += 1;
                }
                // The C values are f32 printed with `%.9g`: read them back as
                // f32 (exactly) before comparing with the Rust f32 results.
                let widened: Vec<String> = t[6..]
                    .iter()
                    .enumerate()
                    .map(|(i, x)| {
                        if i < 2 {
                            (*x).to_owned()
                        } else {
                            format!("{:e}", f64::from(f(x)))
                        }
                    })
                    .collect();
                let widened: Vec<&str> = widened.iter().map(String::as_str).collect();
                check_result(line, &widened, want);
            }
            "lyapunov" => {
                let s = state(&t[1..6]);
                check_result(line, &t[6..], law::lyapunov(&s, &g).map(|v| vec![v]));
            }
            "decay" => {
                let s = state(&t[1..6]);
                check_result(line, &t[6..], law::decay(&s, &g).map(|w| vec![w]));
            }
            "c2s" => {
                let c = law::Cartesian {
                    x: num(t[1]),
                    y: num(t[2]),
                    z: num(t[3]),
                    psi: num(t[4]),
                    theta: num(t[5]),
                };
                let want = law::cartesian_to_spherical(&c, &law::Target::ORIGIN)
                    .map(|s| s.to_array().to_vec());
                check_result(line, &t[6..], want);
            }
            "null" => {
                assert_eq!(t[2..], ["7", "null-pointer"], "{line}");
            }
            "untouched" => assert_eq!(t[2], "1", "{line}: output written on error"),
            "bad_gain" => assert_eq!(t[1..], ["2", "invalid-gain"], "{line}"),
            "pitched_target" => assert_eq!(t[1..], ["8", "pitched-target"], "{line}"),
            "bounded" => check_bounded_loop(line, &t[1..]),
            "bounded_bad_bounds" => assert_eq!(t[1..], ["20", "invalid-bounds"], "{line}"),
            "bounded_bad_config" => {
                assert_eq!(t[1..], ["21", "invalid-filter-config"], "{line}");
            }
            "bounded_nan_state" => assert_eq!(t[1..], ["1", "non-finite"], "{line}"),
            "bounded_null" => assert_eq!(t[1..], ["7", "null-pointer"], "{line}"),
            "bounded_untouched" => assert_eq!(t[1], "1", "{line}: output written on error"),
            other => panic!("unexpected output line kind {other:?}: {line}"),
        }
    }
    assert!(law_ok >= 5, "expected >= 5 successful law lines:\n{stdout}");
    assert_eq!(outside_domain, 1, "the zeta = 2 case:\n{stdout}");
    assert!(
        law_f32_ok >= 5,
        "expected >= 5 successful f32 law lines:\n{stdout}"
    );
    assert_eq!(outside_f32_region, 1, "the tan zeta = 900 case:\n{stdout}");
    for key in [
        "version",
        "law_f32",
        "c2s",
        "null law_out",
        "untouched law",
        "bad_gain",
        "pitched_target",
        "bounded",
        "bounded_bad_bounds",
        "bounded_bad_config",
        "bounded_nan_state",
        "bounded_null",
        "bounded_untouched",
    ] {
        assert!(seen.contains_key(key), "no `{key}` line:\n{stdout}");
    }
}

/// The C example's bounded closed loop (`bounded ok samples peak_v peak_q
/// peak_r V0 V_final qp_steps hold_scaled kkt_solves`): every sample
/// succeeded, the peaks are inside the box (`v` in [0, 1], `|q| <= 1`,
/// `|r| <= 1`), `V` fell from its start by orders of magnitude, and the
/// same loop run in Rust (nh3d-onboard directly) gives the same final `V`.
fn check_bounded_loop(line: &str, t: &[&str]) {
    assert_eq!(t[0], "1", "{line}: a sample failed");
    let samples: usize = t[1].parse().expect("samples");
    let [peak_v, peak_q, peak_r, v0, v_end] = [2, 3, 4, 5, 6].map(|i| num(t[i]));
    assert!(
        peak_v <= 1.0 && peak_q <= 1.0 && peak_r <= 1.0 + 1e-12,
        "{line}"
    );
    assert!(
        peak_v > 0.0 && peak_q > 0.0,
        "{line}: the loop did not move"
    );
    assert!(v0 > 50.0, "{line}: tan zeta0 = 10 gives V0 > 50");
    assert!(v_end < 1e-3 * v0, "{line}: V did not fall");
    let rust_v_end = rust_bounded_loop(samples);
    assert!(
        (v_end - rust_v_end).abs() <= 1e-9 * v0,
        "{line}: Rust loop ends at V = {rust_v_end:e}"
    );
}

fn rust_bounded_loop(samples: usize) -> f64 {
    use nh3d_onboard::{ActiveSet, Bounds, ExactFilter, FilterConfig};
    let b = Bounds::new(0.0, 1.0, 1.0, 1.0, Some(1.0)).unwrap();
    let c = FilterConfig::new(0.1, 0.5, [1.0; 3], 100.0)
        .and_then(|c| c.with_hard_beta(Some(0.5)))
        .and_then(|c| c.with_range_rate(Some(10.0)))
        .and_then(|c| c.with_hold(Some(1e-3)))
        .unwrap();
    let f = ExactFilter::new(b, c);
    let start = law::Cartesian {
        x: 0.1,
        y: 0.0,
        z: 1.0,
        psi: 0.0,
        theta: 0.0,
    };
    let mut s = law::cartesian_to_spherical(&start, &law::Target::ORIGIN).unwrap();
    let mut warm = ActiveSet::EMPTY;
    let mut v_last = f64::NAN;
    let h = 1e-3 / 4.0;
    for _ in 0..samples {
        let o = f.filter(&s, &law::Gains::PAPER, &mut warm).unwrap();
        v_last = o.lyapunov;
        for _ in 0..4 {
            let field =
                |x: [f64; 5]| law::open_loop_field(&law::Spherical::from_array(x), o.u).unwrap();
            let x = s.to_array();
            let k1 = field(x);
            let k2 = field(std::array::from_fn(|i| x[i] + 0.5 * h * k1[i]));
            let k3 = field(std::array::from_fn(|i| x[i] + 0.5 * h * k2[i]));
            let k4 = field(std::array::from_fn(|i| x[i] + h * k3[i]));
            s = law::Spherical::from_array(std::array::from_fn(|i| {
                x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            }));
        }
    }
    v_last
}
