//! End-to-end tests of the `nh3d` binary.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_nh3d");

fn run(args: &[&str], stdin: &[u8]) -> Output {
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn nh3d");
    // The binary may exit (usage error) before reading its input.
    let _ = child.stdin.take().unwrap().write_all(stdin);
    child.wait_with_output().unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Parses a CSV produced by the binary: header and rows of fields.
fn csv(s: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = s.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

const ROWS: &str = "rho,delta,gamma,zeta,theta\n\
    1,0.5,-0.3,0.2,0.1\n\
    0.1,3.5,-7,-1.2,2.5\n\
    0,0,0,0,0\n\
    2.5,-1e-3,1e-9,0.7853981633974483,-1.5707963267948966\n";

#[test]
fn eval_round_trip_and_implementations_agree() {
    let gen = run(&["eval"], ROWS.as_bytes());
    let reference = run(&["eval", "--impl", "reference"], ROWS.as_bytes());
    assert_eq!(gen.status.code(), Some(0), "{}", text(&gen.stderr));
    assert_eq!(
        reference.status.code(),
        Some(0),
        "{}",
        text(&reference.stderr)
    );
    let (h, g_rows) = csv(&text(&gen.stdout));
    let (h2, r_rows) = csv(&text(&reference.stdout));
    assert_eq!(
        h.join(","),
        "rho,delta,gamma,zeta,theta,v,q,r_tilde,r,V,e1,e2,status"
    );
    assert_eq!(h, h2);
    assert_eq!(g_rows.len(), 4);
    let gains = nh3d_generated::Gains::PAPER;
    for ((g, r), line) in g_rows.iter().zip(&r_rows).zip(ROWS.lines().skip(1)) {
        assert_eq!(g[12], "ok");
        assert_eq!(r[12], "ok");
        let input: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        let echoed: Vec<f64> = g[..5].iter().map(|x| x.parse().unwrap()).collect();
        // The printed inputs round-trip exactly.
        assert_eq!(input, echoed);
        let s = nh3d_generated::Spherical::from_array(input.clone().try_into().unwrap());
        let u = nh3d_generated::law(&s, &gains).unwrap();
        let v = nh3d_generated::lyapunov(&s, &gains).unwrap();
        let e = nh3d_generated::errors(&s, &gains).unwrap();
        let expect = [u.v, u.q, u.r_tilde, u.r, v, e.e1, e.e2];
        for k in 0..7 {
            let gv: f64 = g[5 + k].parse().unwrap();
            let rv: f64 = r[5 + k].parse().unwrap();
            // Bit-exact round trip of the generated law's outputs.
            assert_eq!(gv.to_bits(), expect[k].to_bits(), "column {k}");
            assert!(
                (gv - rv).abs() <= 1e-12 * (1.0 + gv.abs()),
                "generated {gv} vs reference {rv} in column {k}"
            );
        }
    }
}

#[test]
fn eval_cartesian_frame_with_target() {
    let out = run(
        &["eval", "--frame", "cartesian", "--target", "-1,0,0.5,0,0"],
        b"x,y,z,psi,theta\n1,1,1,0.3,0.1\n-1,0,2,0,0\n",
    );
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let (h, rows) = csv(&text(&out.stdout));
    assert_eq!(h[..5].join(","), "x,y,z,psi,theta");
    assert_eq!(rows[0][12], "ok");
    assert_eq!(rows[1][12], "singular-axis");
    assert!(rows[1][5..12].iter().all(String::is_empty));
}

/// Finding F1: a pitched target is refused before any row is evaluated, with
/// exit 2 and a message naming `--target`, for both implementations.
#[test]
fn eval_refuses_a_pitched_target() {
    for imp in ["generated", "reference"] {
        let out = run(
            &[
                "eval",
                "--frame",
                "cartesian",
                "--impl",
                imp,
                "--target",
                "-1,0,0.5,0,0.2",
            ],
            b"x,y,z,psi,theta\n1,1,1,0.3,0.1\n",
        );
        assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
        let err = text(&out.stderr);
        assert!(err.contains("--target -1,0,0.5,0,0.2"), "{err}");
        assert!(err.contains("theta* = 0.2") && err.contains("F1"), "{err}");
        assert!(out.stdout.is_empty(), "{}", text(&out.stdout));
    }
}

/// `nh3d simulate` always steers to the level origin (Target::ORIGIN): there
/// is no way to give it a target, pitched or not, and trying is a usage error
/// naming `--target`.
#[test]
fn simulate_takes_no_target() {
    let out = run(&["simulate", "--target", "0,0,0,0,0.2"], b"");
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert!(
        text(&out.stderr).contains("--target"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn eval_bad_rows_give_status_and_exit_1() {
    let input = b"rho,delta,gamma,zeta,theta\n1,0,0,0,0\n1,0,x,0,0\n1,2\n1,0,0,2,0\n\xff\xfe\x00,1,1,1,1\n1,inf,0,0,0\n";
    let out = run(&["eval"], input);
    assert_eq!(out.status.code(), Some(1));
    let (_, rows) = csv(&text(&out.stdout));
    let status: Vec<&str> = rows.iter().map(|r| r[r.len() - 1].as_str()).collect();
    assert_eq!(
        status,
        [
            "ok",
            "parse-error",
            "parse-error",
            "outside-domain",
            "parse-error",
            "non-finite"
        ]
    );
    for r in &rows {
        assert_eq!(r.len(), 13);
    }
    assert!(rows[1][5..12].iter().all(String::is_empty));
    let err = text(&out.stderr);
    assert!(err.contains("row 2") && err.contains("column 3"), "{err}");
    assert!(
        err.contains("row 3") && err.contains("expected 5 fields"),
        "{err}"
    );
    assert!(err.contains("row 5") && err.contains("UTF-8"), "{err}");
}

#[test]
fn eval_usage_errors_exit_2() {
    let out = run(&["eval"], b"rho,delta,gamma\n1,2,3\n");
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("bad header"));
    let out = run(&["eval", "--frame", "cartesian"], ROWS.as_bytes());
    assert_eq!(out.status.code(), Some(2));
    let out = run(&["eval", "--gains", "1,1,1,1,-1"], ROWS.as_bytes());
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains("k5"));
    let out = run(&["eval", "--gains", "1,1,1"], ROWS.as_bytes());
    assert_eq!(out.status.code(), Some(2));
    let out = run(&["eval"], b"");
    assert_eq!(out.status.code(), Some(2));
    let out = run(&["eval"], b"\xff\xff\n");
    assert_eq!(out.status.code(), Some(2));
}

struct Traj {
    t: Vec<f64>,
    cols: Vec<Vec<f64>>,
}

fn read_traj(path: &Path) -> Traj {
    let s = std::fs::read_to_string(path).unwrap();
    let (h, rows) = csv(&s);
    assert_eq!(
        h.join(","),
        "t,x,y,z,psi,theta,rho,delta,gamma,zeta,v,q,r,V"
    );
    let cols: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| r.iter().map(|x| x.parse::<f64>().unwrap()).collect())
        .collect();
    Traj {
        t: cols.iter().map(|r| r[0]).collect(),
        cols,
    }
}

const FIGS: [&str; 5] = [
    "paths_3d",
    "inputs",
    "spherical_states",
    "cartesian_states",
    "lyapunov",
];

#[test]
fn simulate_default_reproduces_the_paper() {
    let dir = tmp("default");
    let out = run(&["simulate", "--out", dir.to_str().unwrap()], b"");
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert_eq!(
        stdout.matches("V <= V(0) exp(-2ct): yes").count(),
        3,
        "{stdout}"
    );
    // c = min{k1, k1 k2, k1 k3, k4, k5} for the paper's gains.
    let c: f64 = 0.6f64.min(0.3).min(0.15).min(1.0).min(0.5);
    for i in 1..=3 {
        let tr = read_traj(&dir.join(format!("traj_{i}.csv")));
        assert!(tr.t.len() > 100);
        let v0 = tr.cols[0][13];
        let v_end = tr.cols.last().unwrap()[13];
        assert!(v_end < 1e-6 * v0, "IC {i}: final V {v_end} vs V(0) {v0}");
        for (t, r) in tr.t.iter().zip(&tr.cols) {
            let bound = v0 * (-2.0 * c * t).exp() * (1.0 + 1e-6);
            assert!(r[13] <= bound, "IC {i}: V({t}) = {} above {bound}", r[13]);
            // zeta stays away from the barrier.
            assert!(r[9].abs() < 1.4, "IC {i}: zeta({t}) = {}", r[9]);
        }
    }
    for f in FIGS {
        for ext in ["png", "svg"] {
            let p = dir.join(format!("{f}.{ext}"));
            let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
            assert!(len > 1000, "{} missing or empty", p.display());
        }
    }
    // No temporary files left behind.
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.starts_with('.'), "leftover {name}");
    }
}

/// Issue 15, item 5: with one output blocked (a directory where
/// `traj_2.csv` goes), the run fails and leaves every file as it was: no
/// new `traj_1.csv` beside a stale `lyapunov.svg`.
#[test]
fn simulate_with_a_blocked_output_changes_no_file() {
    let dir = tmp("blocked-output");
    let d = dir.to_str().unwrap();
    let first = run(&["simulate", "--t-end", "1", "--out", d], b"");
    assert_eq!(first.status.code(), Some(0), "{}", text(&first.stderr));
    let traj_2 = dir.join("traj_2.csv");
    std::fs::remove_file(&traj_2).unwrap();
    std::fs::create_dir(&traj_2).unwrap();
    let before_traj_1 = std::fs::read(dir.join("traj_1.csv")).unwrap();
    let before_fig = std::fs::read(dir.join("lyapunov.svg")).unwrap();
    // A different horizon: every file would change.
    let second = run(&["simulate", "--t-end", "2", "--out", d], b"");
    assert_eq!(second.status.code(), Some(1), "{}", text(&second.stdout));
    assert!(
        text(&second.stderr).contains("traj_2.csv"),
        "{}",
        text(&second.stderr)
    );
    assert_eq!(
        std::fs::read(dir.join("traj_1.csv")).unwrap(),
        before_traj_1,
        "traj_1.csv was replaced although the run failed"
    );
    assert_eq!(
        std::fs::read(dir.join("lyapunov.svg")).unwrap(),
        before_fig,
        "lyapunov.svg was replaced although the run failed"
    );
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.starts_with('.'), "leftover {name}");
    }
}

#[test]
fn simulate_bad_ic_writes_nothing() {
    for ic in [
        "cart:0,0,1,0,0",
        "sph:1,0,0,1.5707963267948966,0",
        "sph:1,nan,0,0,0",
        "sph:1,2,3",
        "cart:inf,0,0,0,0",
    ] {
        let dir = tmp("bad-ic");
        let out = run(
            &["simulate", "--ic", ic, "--out", dir.to_str().unwrap()],
            b"",
        );
        assert_ne!(out.status.code(), Some(0), "{ic}");
        assert!(
            text(&out.stderr).contains("--ic"),
            "{ic}: {}",
            text(&out.stderr)
        );
        let n = std::fs::read_dir(&dir).map(|d| d.count()).unwrap_or(0);
        assert_eq!(n, 0, "{ic}: output written");
    }
    let dir = tmp("bad-gains");
    let out = run(
        &[
            "simulate",
            "--gains",
            "1,1,0,1,1",
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(!dir.exists());
    // --out below a regular file cannot be created.
    let file = tmp("a-file");
    std::fs::write(&file, b"x").unwrap();
    let out = run(
        &["simulate", "--out", file.join("sub").to_str().unwrap()],
        b"",
    );
    assert_ne!(out.status.code(), Some(0));
    assert!(text(&out.stderr).contains("output directory"));
}

const THETA_1: &str =
    "sph:1,-1.5707963267948966,-2.356194490192345,0.7853981633974483,0.7853981633974483";

#[test]
fn cartesian_plant_agrees_with_spherical() {
    let mut last = Vec::new();
    for plant in ["spherical", "cartesian"] {
        let dir = tmp(&format!("plant-{plant}"));
        let out = run(
            &[
                "simulate",
                "--ic",
                THETA_1,
                "--t-end",
                "10",
                "--plant",
                plant,
                "--out",
                dir.to_str().unwrap(),
            ],
            b"",
        );
        assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
        let tr = read_traj(&dir.join("traj_1.csv"));
        assert_eq!(*tr.t.last().unwrap(), 10.0);
        last.push(tr.cols.last().unwrap().clone());
    }
    // Columns 1..=3 are x, y, z.
    for (k, (a, b)) in last[0].iter().zip(&last[1]).enumerate().take(4).skip(1) {
        assert!(
            approx::abs_diff_eq!(a, b, epsilon = 1e-6),
            "column {k}: {a} vs {b}"
        );
    }
}

#[test]
fn sampled_data_100hz_converges() {
    let dir = tmp("zoh");
    let out = run(
        &[
            "simulate",
            "--plant",
            "cartesian",
            "--rate",
            "100",
            "--ic",
            THETA_1,
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let tr = read_traj(&dir.join("traj_1.csv"));
    let v0 = tr.cols[0][13];
    let v_end = tr.cols.last().unwrap()[13];
    assert!(v_end < 1e-6 * v0, "final V {v_end} vs V(0) {v0}");
}

#[test]
fn certify_small_run_writes_the_report() {
    let dir = tmp("certify");
    let out = run(
        &[
            "certify",
            "--samples",
            "200",
            "--quiet",
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("0 bound violations, 0 barrier violations"),
        "{stdout}"
    );
    assert!(stdout.contains("report.html"), "{stdout}");
    // The nominal law: the GES bound applies, its numbers are headlined
    // (the companion of certify_saturated_marks_the_ges_bound_not_applicable).
    assert!(stdout.contains("K estimate"), "{stdout}");
    let sj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(sj["checks"][0]["name"], "ges-bound");
    assert_eq!(sj["checks"][0]["applies"], true);
    assert_eq!(sj["bound_violations"], 0);
    assert!(sj["k_estimate"].as_f64().unwrap() >= 1.0);
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("0 bound violations, 0 barrier violations"));
    assert!(html.contains("estimate of K in eq. ges_bound"));
    // The method section (the rescaled-time paragraph went with the rescaling).
    assert!(html.contains("<section id=\"method\"><h2>Method and checks</h2>"));
    assert!(html.contains("<h3>Integration</h3>"));
    assert!(
        html.contains("switching to the L-stable implicit Runge-Kutta method Radau IIA of order 5")
    );
    for f in [
        "summary.json",
        "bound_ratio_hist.svg",
        "settle_vs_tanzeta.svg",
        "v_envelopes.svg",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
}

/// The files of one certification run that must not depend on when or
/// where it ran (everything but timing.json).
const DETERMINISTIC_FILES: [&str; 5] = [
    "summary.json",
    "report.html",
    "bound_ratio_hist.svg",
    "settle_vs_tanzeta.svg",
    "v_envelopes.svg",
];

fn certify_files(name: &str, seed: &str) -> (PathBuf, Vec<Vec<u8>>) {
    let dir = tmp(name);
    let out = run(
        &[
            "certify",
            "--samples",
            "200",
            "--seed",
            seed,
            "--quiet",
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let files = DETERMINISTIC_FILES
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect();
    (dir, files)
}

/// Issue 15, item 7: two runs with the same seed write byte-identical
/// summary.json, report.html and figures; the timing goes to timing.json
/// alone. Another seed changes summary.json (so the comparison can fail).
#[test]
fn certify_same_seed_same_bytes_timing_apart() {
    let (dir_a, a) = certify_files("certify-seed-a", "11");
    let (dir_b, b) = certify_files("certify-seed-b", "11");
    for ((name, x), y) in DETERMINISTIC_FILES.iter().zip(&a).zip(&b) {
        assert!(x == y, "{name} differs between two runs with the same seed");
    }
    let summary = text(&a[0]);
    for key in ["wall_s", "samples_per_s", "tolerance_study_s", "threads"] {
        assert!(!summary.contains(key), "summary.json holds {key}");
    }
    for dir in [&dir_a, &dir_b] {
        let t: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("timing.json")).unwrap())
                .unwrap();
        assert!(t["wall_s"].as_f64().unwrap() > 0.0, "{t}");
    }
    let (_, c) = certify_files("certify-seed-c", "12");
    assert!(a[0] != c[0], "summary.json does not depend on the seed");
}

/// Issue 13, item 5: a 400-sample run equals the merge of its 4 shards,
/// byte for byte outside timing.json (a short horizon keeps it fast).
#[test]
fn certify_merge_of_four_shards_is_the_single_run() {
    let common = [
        "--samples",
        "400",
        "--t-end",
        "2",
        "--max-steps",
        "20000",
        "--quiet",
    ];
    let single = tmp("certify-single");
    let mut a = vec!["certify"];
    a.extend(common);
    a.extend(["--out", single.to_str().unwrap()]);
    let o = run(&a, b"");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let shards = tmp("certify-shards");
    for k in 1..=4 {
        let shard = format!("{k}/4");
        let mut a = vec!["certify", "--shard", &shard];
        a.extend(common);
        a.extend(["--out", shards.to_str().unwrap()]);
        let o = run(&a, b"");
        assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
        assert!(text(&o.stdout).contains(&format!("shard {k}/4: 100 of 400 samples")));
        assert!(shards.join(format!("shard-{k}-of-4.cbor")).is_file());
    }
    // A shard writes its partial result and nothing else.
    assert_eq!(std::fs::read_dir(&shards).unwrap().count(), 4);
    let merged = tmp("certify-merged");
    let o = run(
        &[
            "certify",
            "merge",
            shards.to_str().unwrap(),
            "--out",
            merged.to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("merged 4 shards"),
        "{}",
        text(&o.stdout)
    );
    for f in DETERMINISTIC_FILES {
        let (x, y) = (
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
        );
        assert!(x == y, "{f}: the merge differs from the single run");
    }
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(merged.join("timing.json")).unwrap())
            .unwrap();
    assert_eq!(t["shards"].as_array().unwrap().len(), 4, "{t}");
    // Three of the four shards: a usage error naming the missing one.
    std::fs::remove_file(shards.join("shard-3-of-4.cbor")).unwrap();
    let bad = tmp("certify-merged-bad");
    let o = run(
        &[
            "certify",
            "merge",
            shards.to_str().unwrap(),
            "--out",
            bad.to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o.stderr));
    assert!(
        text(&o.stderr).contains("missing: 3/4"),
        "{}",
        text(&o.stderr)
    );
    assert!(!bad.exists());
}

/// Bad `--shard` values are usage errors (exit 2) that write nothing.
#[test]
fn certify_bad_shard_exits_2() {
    for (shard, says) in [
        ("0/4", "1..=4"),
        ("5/4", "1..=4"),
        ("1/0", "at least 1"),
        ("garbage", "not a shard"),
        ("3/1000", "a shard would be empty"),
    ] {
        let dir = tmp("certify-bad-shard");
        let o = run(
            &[
                "certify",
                "--samples",
                "200",
                "--shard",
                shard,
                "--out",
                dir.to_str().unwrap(),
            ],
            b"",
        );
        assert_eq!(o.status.code(), Some(2), "{shard}: {}", text(&o.stderr));
        assert!(
            text(&o.stderr).contains(says),
            "{shard}: {}",
            text(&o.stderr)
        );
        assert!(!dir.exists(), "{shard} created {}", dir.display());
    }
}

#[test]
fn certify_bad_input_exits_2_and_writes_nothing() {
    for args in [
        &["--samples", "0"][..],
        &["--samples", "x"][..],
        &["--gains", "1,1,1,1,0"][..],
        &["--t-end", "-1"][..],
        &["--variant", "saturated", "--solver", "ipopt"][..],
    ] {
        let dir = tmp("certify-bad");
        let _ = std::fs::remove_dir_all(&dir);
        let mut a = vec!["certify"];
        a.extend_from_slice(args);
        a.extend_from_slice(&["--out", dir.to_str().unwrap()]);
        let out = run(&a, b"");
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: {}",
            text(&out.stderr)
        );
        assert!(text(&out.stderr).contains("error"), "{args:?}");
        assert!(!dir.exists(), "{args:?} created {}", dir.display());
    }
}

#[test]
fn report_links_the_paper_figures() {
    let dir = tmp("report");
    let out = run(
        &[
            "report",
            "--samples",
            "20",
            "--quiet",
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let html = std::fs::read_to_string(dir.join("certify/report.html")).unwrap();
    assert!(html.contains("Paper figures (nh3d simulate)"));
    let linked: Vec<&str> = html
        .match_indices("src=\"../simulate/")
        .map(|(i, _)| &html[i + 5..i + 5 + html[i + 5..].find('"').unwrap()])
        .collect();
    assert!(!linked.is_empty());
    for href in linked {
        assert!(dir.join("certify").join(href).is_file(), "{href} missing");
    }
}

#[test]
fn report_has_the_bounded_redesign_section() {
    let dir = tmp("report-bounded");
    let out = run(
        &[
            "report",
            "--samples",
            "20",
            "--quiet",
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let so = text(&out.stdout);
    assert!(so.contains("bounded redesign"), "{so}");
    for f in ["inputs", "lyapunov"] {
        for ext in ["svg", "png"] {
            let p = dir.join(format!("bounded/{f}.{ext}"));
            assert!(
                std::fs::metadata(&p).unwrap().len() > 1000,
                "{}",
                p.display()
            );
        }
    }
    let svg = std::fs::read_to_string(dir.join("bounded/inputs.svg")).unwrap();
    for v in ["nominal", "saturated", "clipped"] {
        assert!(svg.contains(v), "legend {v} missing");
    }
    let html = std::fs::read_to_string(dir.join("certify/report.html")).unwrap();
    assert!(html.contains("id=\"bounded-redesign\"><h2>Bounded redesign</h2>"));
    assert!(html.contains("Side-by-side certification"));
    assert!(html.contains("Findings"));
    for href in ["../bounded/inputs.svg", "../bounded/lyapunov.svg"] {
        assert!(html.contains(&format!("src=\"{href}\"")), "{href}");
        assert!(dir.join("certify").join(href).is_file(), "{href} missing");
    }
    // One table row per variant in the near-singular table and in the
    // side-by-side certification table.
    for v in ["nominal", "saturated", "clipped"] {
        assert_eq!(html.matches(&format!("<tr><td>{v}</td>")).count(), 2, "{v}");
    }
    let page = std::fs::read_to_string(dir.join("bounded/report.html")).unwrap();
    assert!(page.contains("src=\"inputs.svg\""));
}

// ------------------------------------------------------ bounded variants ---

#[test]
fn simulate_saturated_near_singular_stays_in_bounds_and_converges() {
    let out = tmp("sim-saturated");
    let o = run(
        &[
            "simulate",
            "--variant",
            "saturated",
            "--bounds",
            "v=0:1,q=1,r=1",
            "--ic",
            "cart:0.1,0,1,0,0",
            "--t-end",
            "60",
            "--out",
            out.to_str().unwrap(),
        ],
        b"",
    );
    assert!(o.status.success(), "{}", text(&o.stderr));
    let (h, rows) = csv(&std::fs::read_to_string(out.join("traj_1.csv")).unwrap());
    let col = |n: &str| h.iter().position(|x| x == n).unwrap();
    let (iv, iq, ir, iz, iv_) = (col("v"), col("q"), col("r"), col("zeta"), col("V"));
    let mut v_min = f64::INFINITY;
    for r in &rows {
        let f = |i: usize| r[i].parse::<f64>().unwrap();
        assert!(f(iv) >= -1e-9 && f(iv) <= 1.0 + 1e-9, "v = {}", f(iv));
        assert!(f(iq).abs() <= 1.0 + 1e-9, "q = {}", f(iq));
        assert!(f(ir).abs() <= 1.0 + 1e-9, "r = {}", f(ir));
        assert!(f(iz).abs() < std::f64::consts::FRAC_PI_2);
        v_min = v_min.min(f(iv_));
    }
    assert!(v_min <= 1e-6, "V reached only {v_min}");
    let so = text(&o.stdout);
    assert!(so.contains("variant saturated"), "{so}");
}

#[test]
fn certify_saturated_small_run_no_violations() {
    let out = tmp("cert-saturated");
    let o = run(
        &[
            "certify",
            "--variant",
            "saturated",
            "--samples",
            "12",
            "--max-steps",
            "20000",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        b"",
    );
    let so = text(&o.stdout);
    assert!(o.status.success(), "{so}\n{}", text(&o.stderr));
    assert!(
        so.contains("input violations 0 trajectories / 0 steps"),
        "{so}"
    );
    assert!(so.contains("V increases 0 trajectories"), "{so}");
    assert!(so.contains("0 barrier violations"), "{so}");
    assert!(
        so.contains("failures 0; converged (V <= 1e-6) 12/12"),
        "{so}"
    );
    // The bounded checks are in the report, not only on stdout.
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("id=\"bounded-checks\""), "no bounded section");
    assert!(
        html.contains("input violations 0 trajectories / 0 steps"),
        "bounded section lacks the input check"
    );
    // Stricter than the monitor's tolerance (1e-5): V never rose at all.
    let sj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let rise = sj["max_v_increase"].as_f64().unwrap();
    assert!(rise <= 0.0, "largest relative V step change {rise:e}");
    assert_eq!(sj["paths"]["hold_stopped"].as_u64(), Some(0));
    // The report states the QP solver (the exact on-board solver by default).
    assert!(so.contains("; QP solver exact"), "{so}");
    assert!(
        html.contains("QP solver exact"),
        "bounded section lacks the solver"
    );
    assert_eq!(sj["variant"]["solver"].as_str(), Some("exact"));
    // The summary describes the variant as flown at the default 1 kHz: the
    // held r~ bounded by r_max, the hold check over one period.
    assert_eq!(sj["variant"]["r_tilde_max"].as_f64(), Some(1.0));
    assert_eq!(sj["variant"]["hold_period"].as_f64(), Some(1e-3));
    let j: String = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(j.contains("\"name\": \"saturated\"") || j.contains("\"name\":\"saturated\""));
}

/// Issue 15, item 3: a bounded variant has no proved rate, so the
/// exponential bound and K are not headlined as checked (stdout, report,
/// summary.json): the checks that apply are, and the GES bound is marked
/// not applicable.
#[test]
fn certify_saturated_marks_the_ges_bound_not_applicable() {
    let out = tmp("cert-saturated-na");
    let o = run(
        &[
            "certify",
            "--variant",
            "saturated",
            "--samples",
            "20",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        b"",
    );
    let so = text(&o.stdout);
    assert!(o.status.success(), "{so}\n{}", text(&o.stderr));
    for claim in ["bound violations", "K estimate", "max bound ratio"] {
        assert!(!so.contains(claim), "stdout headlines {claim:?}: {so}");
    }
    assert!(
        so.contains("GES bound not applicable (bounded variant), 0 input violations, 0 V increases, 0 barrier violations"),
        "{so}"
    );
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    for claim in ["0 bound violations", "Estimate of K", "Max bound ratio"] {
        assert!(!html.contains(claim), "report.html headlines {claim:?}");
    }
    assert!(html.contains("GES bound not applicable (bounded variant)"));
    assert!(html.contains("<b>not applicable</b> to a bounded variant"));
    let sj: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "bound_violations",
        "max_bound_ratio",
        "k_estimate",
        "k_estimate_index",
    ] {
        assert!(sj[key].is_null(), "summary.json {key} = {}", sj[key]);
    }
    assert!(sj["worst_bound"].as_array().unwrap().is_empty());
    for st in sj["strata"].as_array().unwrap() {
        assert!(
            st["max_bound_ratio"].is_null() && st["max_k"].is_null(),
            "{st}"
        );
    }
    let checks = sj["checks"].as_array().unwrap();
    let check = |name: &str| checks.iter().find(|c| c["name"] == name).unwrap().clone();
    assert_eq!(check("ges-bound")["applies"], false);
    assert!(check("ges-bound")["statement"]
        .as_str()
        .unwrap()
        .starts_with("not applicable"));
    for name in ["input-box", "v-non-increasing", "barrier", "convergence"] {
        let c = check(name);
        assert_eq!(c["applies"], true, "{c}");
        assert_eq!(c["violations"], 0, "{c}");
    }
}

/// Without the range-rate cap the hold check has to act (it scales the held
/// input down), and V still never increases; with the cap it never acts on
/// these starts (`paths.hold_scaled` in summary.json).
#[test]
fn certify_saturated_hold_check_acts_without_range_rate() {
    let hold_scaled = |extra: &[&str], name: &str| {
        let out = tmp(name);
        let mut a = vec![
            "certify",
            "--variant",
            "saturated",
            "--samples",
            "12",
            "--max-steps",
            "20000",
            "--quiet",
        ];
        a.extend(extra);
        a.extend(["--out", out.to_str().unwrap()]);
        let o = run(&a, b"");
        let so = text(&o.stdout);
        assert!(o.status.success(), "{so}\n{}", text(&o.stderr));
        assert!(so.contains("V increases 0 trajectories"), "{so}");
        let j: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        j["paths"]["hold_scaled"].as_u64().unwrap()
    };
    assert!(hold_scaled(&["--range-rate", "none"], "cert-sat-no-cap") > 0);
    assert_eq!(hold_scaled(&[], "cert-sat-cap"), 0);
}

#[test]
fn bad_control_rate_and_range_rate_exit_2() {
    for args in [
        ["--control-rate", "0"],
        ["--control-rate", "fast"],
        ["--range-rate", "-1"],
    ] {
        let out = tmp("bad-rate");
        let mut a = vec!["certify", "--variant", "saturated"];
        a.extend(args);
        a.extend(["--out", out.to_str().unwrap()]);
        let o = run(&a, b"");
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(
            text(&o.stderr).contains(args[0]),
            "{args:?}: {}",
            text(&o.stderr)
        );
        assert!(!out.exists(), "nothing written on a usage error");
    }
}

#[test]
fn bad_bounds_exit_2_naming_the_key() {
    for (arg, key) in [
        ("v=0:1,q=0,r=1", "`q`"),
        ("v=0.5:1", "`v`"),
        ("r=abc", "`r`"),
        ("z=1", "`z`"),
    ] {
        for cmd in ["simulate", "certify"] {
            let out = tmp(&format!("bad-bounds-{cmd}"));
            let o = run(
                &[
                    cmd,
                    "--variant",
                    "saturated",
                    "--bounds",
                    arg,
                    "--out",
                    out.to_str().unwrap(),
                ],
                b"",
            );
            assert_eq!(o.status.code(), Some(2), "{cmd} {arg}");
            let e = text(&o.stderr);
            assert!(e.contains(key), "{cmd} {arg}: {e}");
            assert!(!out.exists(), "nothing written on a usage error");
        }
    }
}

#[test]
fn clipped_runs_and_reports() {
    let out = tmp("sim-clipped");
    let o = run(
        &[
            "simulate",
            "--variant",
            "clipped",
            "--ic",
            "cart:0.1,0,1,0,0",
            "--out",
            out.to_str().unwrap(),
        ],
        b"",
    );
    let so = text(&o.stdout);
    assert!(o.status.code().is_some(), "{}", text(&o.stderr));
    assert!(so.contains("variant clipped"), "{so}");
    assert!(so.contains("V increased at"), "{so}");
    let out = tmp("cert-clipped");
    let o = run(
        &[
            "certify",
            "--variant",
            "clipped",
            "--samples",
            "20",
            "--max-steps",
            "20000",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        b"",
    );
    let so = text(&o.stdout);
    // The clipped baseline is reported as measured: exit 0 or 1, never a usage error.
    assert!(
        matches!(o.status.code(), Some(0 | 1)),
        "{so}\n{}",
        text(&o.stderr)
    );
    assert!(so.contains("variant clipped"), "{so}");
    // Companion of the saturated runs' "V increases 0": the same monitor
    // catches the clipped baseline's increases.
    assert!(so.contains("V increases"), "{so}");
    assert!(!so.contains("V increases 0 trajectories"), "{so}");
    assert!(out.join("report.html").exists());
}

#[test]
fn select_impossible_config_exits_2_with_reasons() {
    let out = tmp("select-impossible");
    let cfg = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/select/impossible.toml"
    );
    let o = run(
        &[
            "select",
            "--config",
            cfg,
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}\n{}",
        text(&o.stdout),
        text(&o.stderr)
    );
    let so = text(&o.stdout);
    assert!(so.to_lowercase().contains("no candidate qualifies"), "{so}");
}

#[test]
fn select_bad_config_key_is_a_usage_error_naming_the_key() {
    let out = tmp("select-bad");
    std::fs::create_dir_all(&out).unwrap();
    let cfg = out.join("bad.toml");
    std::fs::write(
        &cfg,
        "[limits]\nv_min = 0.0\nv_max = 1.0\nq_max = 1.0\nr_max = 1.0\nbogus_key = 3\n",
    )
    .unwrap();
    let o = run(
        &[
            "select",
            "--config",
            cfg.to_str().unwrap(),
            "--quiet",
            "--out",
            out.join("o").to_str().unwrap(),
        ],
        b"",
    );
    assert_eq!(o.status.code(), Some(2));
    let se = text(&o.stderr);
    assert!(se.contains("bogus_key"), "{se}");
    assert!(!out.join("o").join("ranking.json").exists());
}

#[test]
fn select_invalid_control_rate_is_a_usage_error_naming_the_key() {
    let out = tmp("select-bad-rate");
    std::fs::create_dir_all(&out).unwrap();
    let good = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/select/impossible.toml"
    ))
    .unwrap();
    for value in ["0", "\"sometimes\""] {
        let cfg = out.join("bad-rate.toml");
        std::fs::write(
            &cfg,
            good.replace(
                "[requirements]",
                &format!("[sim]\ncontrol_rate = {value}\n\n[requirements]"),
            ),
        )
        .unwrap();
        let o = run(
            &[
                "select",
                "--config",
                cfg.to_str().unwrap(),
                "--quiet",
                "--out",
                out.join("o").to_str().unwrap(),
            ],
            b"",
        );
        assert_eq!(o.status.code(), Some(2), "{value}");
        let se = text(&o.stderr);
        assert!(se.contains("sim.control_rate"), "{value}: {se}");
        assert!(!out.join("o").join("ranking.json").exists());
    }
}

#[test]
fn eval_on_arbitrary_stdin_bytes_never_crashes() {
    // Whole-process fuzz of the CSV front end: random byte streams after a
    // valid header (and without one) end with exit code 0, 1 or 2 and a
    // message, never a crash (exit by signal) or a panic.
    use proptest::prelude::*;
    use proptest::test_runner::{Config, TestRunner};
    let mut runner = TestRunner::new(Config {
        cases: 200,
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(
            &(
                any::<bool>(),
                proptest::collection::vec(any::<u8>(), 0..400),
            ),
            |(header, body)| {
                let mut input = if header {
                    b"rho,delta,gamma,zeta,theta\n".to_vec()
                } else {
                    Vec::new()
                };
                input.extend_from_slice(&body);
                let o = run(&["eval"], &input);
                let code = o.status.code();
                prop_assert!(matches!(code, Some(0..=2)), "exit {code:?}");
                prop_assert!(!text(&o.stderr).contains("panicked"), "{}", text(&o.stderr));
                Ok(())
            },
        )
        .unwrap();
}

/// The last V of a trajectory file.
fn final_v(path: &Path) -> f64 {
    let tr = read_traj(path);
    *tr.cols.last().unwrap().last().unwrap()
}

/// Issue 13 item 3: a near-singular start (tan zeta0 ~ 900) that certify
/// converges from; simulate integrated it with plain DOPRI5 and stopped with
/// "too many steps" at t = 1.7e-5. With the one integration policy
/// (Method::AutoRadau5) it reaches V <= 1e-6 within t_end = 25.
#[test]
fn simulate_draws_the_near_singular_start_that_certify_passes() {
    let dir = tmp("sim-near-singular");
    let o = run(
        &[
            "simulate",
            "--ic",
            "sph:0.10170815275717701,-0.9794894540134695,2.723180380148138,-1.5697963271282298,2.220457243570726",
            "--t-end",
            "25",
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    let so = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{so}{}", text(&o.stderr));
    assert!(!so.contains("FAILED"), "{so}");
    let v = final_v(&dir.join("traj_1.csv"));
    assert!(v <= 1e-6, "final V = {v}");
}

/// Issue 13 item 3: a start at rho = 1e4 (DOPRI5 ran out of steps at
/// t = 0.117); it converges to the stop level V < 1e-12 at t = 39.8.
#[test]
fn simulate_draws_the_far_start() {
    let dir = tmp("sim-far");
    let o = run(
        &[
            "simulate",
            "--ic",
            "sph:1e4,0.3,0.2,0.1,0.1",
            "--t-end",
            "100",
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    let so = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{so}{}", text(&o.stderr));
    assert!(so.contains("V < 1e-12 at t = "), "{so}");
    assert!(final_v(&dir.join("traj_1.csv")) <= 1e-6);
}

/// A failed run keeps the rows it computed, says FAILED with the reason and
/// exits 1: no NaN summary and no "yes" verdict. (Issue 15 item 2's
/// reproducer with a small evaluation budget: the saturated filter in
/// continuous time solves a QP at every stage and creeps.)
#[test]
fn simulate_failure_keeps_its_rows_and_says_failed() {
    let dir = tmp("sim-budget");
    let o = run(
        &[
            "simulate",
            "--variant",
            "saturated",
            "--ic",
            "sph:1,0.3,0.2,0.1,0.1",
            "--t-end",
            "2",
            "--bounds",
            "v=0:1,q=0.01,r=1",
            "--max-evals",
            "20000",
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    let so = text(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{so}{}", text(&o.stderr));
    assert!(so.contains("FAILED"), "{so}");
    assert!(
        so.contains("the budget of 20000 field evaluations is exhausted"),
        "{so}"
    );
    assert!(!so.contains("NaN") && !so.contains(": yes"), "{so}");
    let tr = read_traj(&dir.join("traj_1.csv"));
    assert!(tr.t.len() > 1, "rows kept up to the failure");
    let t_last = *tr.t.last().unwrap();
    assert!(t_last > 0.0 && t_last < 2.0, "{t_last}");
    assert!(
        so.contains(&format!("{} rows kept up to t = ", tr.t.len())),
        "{so}"
    );
    // The budget is stated in --help.
    let help = text(&run(&["simulate", "--help"], b"").stdout);
    assert!(
        help.contains("--max-evals") && help.contains("2000000"),
        "{help}"
    );
}

/// Issue 15 item 1: a 1e7-row output grid is refused before any work with
/// a usage error naming the budget (it was allocated up front: 3.2 GB,
/// abort).
#[test]
fn simulate_refuses_an_output_grid_over_the_row_budget() {
    let dir = tmp("sim-rows");
    let o = run(
        &[
            "simulate",
            "--t-end",
            "1",
            "--dt-out",
            "1e-7",
            "--out",
            dir.to_str().unwrap(),
        ],
        b"",
    );
    let se = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{se}");
    assert!(
        se.contains("--dt-out") && se.contains("budget of 1000000"),
        "{se}"
    );
    assert!(!dir.exists(), "nothing written");
}

/// Every `replay` string anywhere in a select ranking.
fn replays(v: &serde_json::Value, out: &mut Vec<String>) {
    match v {
        serde_json::Value::Object(m) => {
            for (k, x) in m {
                match (k.as_str(), x) {
                    ("replay", serde_json::Value::String(s)) => out.push(s.clone()),
                    _ => replays(x, out),
                }
            }
        }
        serde_json::Value::Array(a) => a.iter().for_each(|x| replays(x, out)),
        _ => {}
    }
}

#[test]
fn select_replays_under_sensing_run_in_simulate() {
    // The 1 cm noise example, cut down: 2 starts, a 6 s horizon, a delay.
    let example = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/select/park_auv_noise_1cm.toml"
    ))
    .unwrap();
    let small = example
        .replace("samples = 64", "samples = 2")
        .replace("settle_time = 120.0", "settle_time = 4.0")
        .replace("ultimate_window = 10.0", "ultimate_window = 1.0")
        .replace("delay = 0", "delay = 2");
    assert_ne!(small, example);
    let dir = tmp("select-replays");
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("small.toml");
    std::fs::write(&cfg, small).unwrap();
    let out = dir.join("sel");
    let o = run(
        &[
            "select",
            "--config",
            cfg.to_str().unwrap(),
            "--quiet",
            "--out",
            out.to_str().unwrap(),
        ],
        b"",
    );
    assert!(
        matches!(o.status.code(), Some(0 | 2)),
        "{}",
        text(&o.stderr)
    );
    let ranking: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("ranking.json")).unwrap()).unwrap();
    let mut all = Vec::new();
    replays(&ranking, &mut all);
    all.sort();
    all.dedup();
    let bounded = all.iter().filter(|r| r.contains("--variant")).count();
    assert!(bounded >= 2 && all.len() > bounded, "{all:?}");
    for r in &all {
        // The command, without its trailing `# note`.
        let cmd = r.split("  # note").next().unwrap();
        assert!(cmd.contains("--plant cartesian --rate 100 --noise pos=0.01,ang=0.01 --seed "));
        assert!(cmd.contains("--delay 2"), "{cmd}");
        let mut args: Vec<&str> = cmd.split_whitespace().skip(1).collect();
        assert_eq!(args[0], "simulate");
        let rep = dir.join("replay");
        args.extend(["--out", rep.to_str().unwrap()]);
        let o = run(&args, b"");
        assert_eq!(o.status.code(), Some(0), "{cmd}\n{}", text(&o.stderr));
    }
    // Companion: the option name the replays used to carry is refused.
    let cmd = all[0]
        .split("  # note")
        .next()
        .unwrap()
        .replace("--seed", "--noise-seed");
    let args: Vec<&str> = cmd.split_whitespace().skip(1).collect();
    assert_eq!(run(&args, b"").status.code(), Some(2));
}

#[test]
fn a_bounded_variant_on_the_cartesian_plant_needs_a_rate() {
    let out = tmp("bounded-cartesian");
    let base = [
        "simulate",
        "--variant",
        "saturated",
        "--bounds",
        "v=0:1,q=1,r=1",
        "--plant",
        "cartesian",
        "--t-end",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    let o = run(&base, b"");
    assert_eq!(o.status.code(), Some(2));
    assert!(
        text(&o.stderr).contains("needs --rate"),
        "{}",
        text(&o.stderr)
    );
    let mut sampled = base.to_vec();
    sampled.extend(["--rate", "100"]);
    let o = run(&sampled, b"");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
}
