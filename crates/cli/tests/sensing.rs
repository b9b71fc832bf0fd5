//! `--rate`, `--noise`, `--delay`, `--seed` of `nh3d simulate` and
//! `nh3d certify` (issue 19 item 1): the sensed loop runs for every
//! variant, its output states the sensing and reports the true state, and
//! every bad value is a usage error (exit 2, nothing written) naming the
//! option.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_nh3d");

fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("sensing-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run(args: &[&str], out: &Path) -> Output {
    Command::new(BIN)
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The rows of a trajectory CSV (header checked).
fn rows(path: &Path) -> Vec<Vec<f64>> {
    let s = std::fs::read_to_string(path).unwrap();
    let mut lines = s.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,x,y,z,psi,theta,rho,delta,gamma,zeta,v,q,r,V"
    );
    lines
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect()
}

const IC: &str = "sph:1,0.5,-0.3,0.2,0.1";

fn simulate(name: &str, variant: &str, extra: &[&str]) -> (PathBuf, Output) {
    let dir = tmp(name);
    let mut a = vec![
        "simulate",
        "--ic",
        IC,
        "--variant",
        variant,
        "--t-end",
        "2",
        "--rate",
        "100",
    ];
    a.extend(extra);
    let out = run(&a, &dir);
    (dir, out)
}

/// A noisy, delayed run of each variant: it completes, its summary (stdout
/// and summary.txt) and figures state the sensing, the bounded variants'
/// inputs stay in the box at every row, and the rows are of the true
/// state (V of each row's own state, the CSV's); the same seed reproduces
/// the bytes, another seed or no noise does not.
#[test]
fn every_variant_runs_sensed_and_states_it() {
    let noise = ["--noise", "pos=0.01,ang=0.01", "--delay", "1"];
    for variant in ["nominal", "saturated", "clipped"] {
        let (dir, out) = simulate(&format!("{variant}-noisy"), variant, &noise);
        let so = text(&out.stdout);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{variant}: {so}{}",
            text(&out.stderr)
        );
        for said in [
            text(&std::fs::read(dir.join("summary.txt")).unwrap()),
            so.clone(),
        ] {
            assert!(
                said.contains(
                    "ZOH at 100 Hz, Gaussian noise 0.01 m (position) / 0.01 rad (attitude), \
                     seed 1, delay 1 period (10 ms)"
                ),
                "{variant}: {said}"
            );
            assert!(said.contains("are of the true state"), "{said}");
        }
        let svg = text(&std::fs::read(dir.join("inputs.svg")).unwrap());
        assert!(
            svg.contains("Gaussian noise 0.01 m"),
            "{variant}: the figure does not say"
        );
        let tr = rows(&dir.join("traj_1.csv"));
        let gains = nh3d_generated::Gains::PAPER;
        for r in &tr {
            let s = nh3d_generated::Spherical::from_array([r[6], r[7], r[8], r[9], r[5]]);
            let v = nh3d_generated::lyapunov(&s, &gains).unwrap();
            assert!(
                (v - r[13]).abs() <= 1e-12 * v.max(1e-300),
                "V is not of the row's state"
            );
            if variant != "nominal" {
                // The default box v in [0, 1], |q| <= 1, |r| <= 1.
                assert!(r[10] >= -1e-9 && r[10] <= 1.0 + 1e-9, "v = {}", r[10]);
                assert!(r[11].abs() <= 1.0 + 1e-9 && r[12].abs() <= 1.0 + 1e-9);
            }
        }
        let (_, again) = simulate(&format!("{variant}-again"), variant, &noise);
        assert_eq!(again.status.code(), Some(0));
        let again_rows = rows(&tmp_path(&format!("{variant}-again")).join("traj_1.csv"));
        assert_eq!(again_rows, tr, "{variant}: the same seed, other rows");
        let mut seeded = noise.to_vec();
        seeded.extend(["--seed", "2"]);
        let (d2, o2) = simulate(&format!("{variant}-seed2"), variant, &seeded);
        assert_eq!(o2.status.code(), Some(0), "{}", text(&o2.stderr));
        assert_ne!(
            rows(&d2.join("traj_1.csv")),
            tr,
            "{variant}: --seed is unused"
        );
        let (d3, o3) = simulate(&format!("{variant}-exact"), variant, &[]);
        assert_eq!(o3.status.code(), Some(0), "{}", text(&o3.stderr));
        assert_ne!(
            rows(&d3.join("traj_1.csv")),
            tr,
            "{variant}: the noise does not act"
        );
        assert!(text(&o3.stdout).contains("ZOH at 100 Hz, exact state feedback"));
    }
}

fn tmp_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("sensing-{name}"))
}

fn usage_error(args: &[&str], expect: &str) {
    let dir = tmp("refused");
    let out = run(args, &dir);
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(stderr.contains(expect), "{args:?}: {stderr}");
    assert!(
        !dir.exists(),
        "{args:?}: nothing is written on a usage error"
    );
}

#[test]
fn bad_sensing_values_are_usage_errors_naming_the_option() {
    let sim = |extra: &[&'static str]| {
        let mut a = vec!["simulate", "--ic", IC, "--t-end", "2"];
        a.extend(extra);
        a
    };
    for (args, expect) in [
        (
            sim(&["--noise", "pos=0.01"]),
            "--noise need a sampled loop: give --rate",
        ),
        (sim(&["--delay", "2"]), "--delay need a sampled loop"),
        (
            sim(&["--rate", "100", "--noise", "pos=-0.1"]),
            "--noise pos: the noise level pos must be finite and >= 0, got -0.1",
        ),
        (sim(&["--rate", "100", "--noise", "ang=inf"]), "--noise ang"),
        (
            sim(&["--rate", "100", "--noise", "pos"]),
            "--noise: \"pos\" is not KEY=VALUE",
        ),
        (
            sim(&["--rate", "100", "--noise", "p=1"]),
            "--noise: unknown key `p`",
        ),
        (
            sim(&["--rate", "100", "--noise", "pos=1,pos=2"]),
            "--noise: key `pos` given twice",
        ),
        (
            sim(&["--rate", "100", "--noise", "pos=x"]),
            "--noise: key `pos`: \"x\" is not a number",
        ),
        (
            sim(&["--rate", "0", "--noise", "pos=0.1"]),
            "--rate 0 must be finite, > 0",
        ),
        (sim(&["--rate=-5"]), "--rate -5 must be finite, > 0"),
        // 200 periods at 100 Hz are the whole 2 s horizon.
        (
            sim(&["--rate", "100", "--delay", "200"]),
            "--delay: a delay of 200 periods",
        ),
        (
            sim(&["--rate", "100", "--seed", "3"]),
            "--seed seeds the measurement noise",
        ),
    ] {
        usage_error(&args, expect);
    }
    // Companion: the limits themselves are accepted (199 periods, zero noise).
    let dir = tmp("accepted");
    let ok = run(
        &sim(&[
            "--rate",
            "100",
            "--delay",
            "199",
            "--noise",
            "pos=0,ang=0",
            "--seed",
            "3",
        ]),
        &dir,
    );
    assert_eq!(ok.status.code(), Some(0), "{}", text(&ok.stderr));

    let cert = |extra: &[&'static str]| {
        let mut a = vec!["certify", "--samples", "4", "--t-end", "2", "--quiet"];
        a.extend(extra);
        a
    };
    for (args, expect) in [
        (
            cert(&["--noise", "pos=0.01"]),
            "--noise need a sampled loop: give --rate",
        ),
        (cert(&["--rate", "100", "--noise", "ang=-1"]), "--noise ang"),
        (
            cert(&["--rate", "100", "--noise", "pos=0.1;ang=0.1"]),
            "--noise: key `pos`",
        ),
        (cert(&["--rate", "100", "--delay", "500"]), "--delay"),
        (cert(&["--rate", "0"]), "--rate"),
        (
            cert(&["--rate", "1e7"]),
            "--rate: invalid certify config: `sensing.rate`",
        ),
        (
            cert(&[
                "--variant",
                "clipped",
                "--rate",
                "100",
                "--control-rate",
                "50",
            ]),
            "--rate and --control-rate: give one",
        ),
    ] {
        usage_error(&args, expect);
    }
}

const DETERMINISTIC: [&str; 5] = [
    "summary.json",
    "report.html",
    "bound_ratio_hist.svg",
    "settle_vs_tanzeta.svg",
    "v_envelopes.svg",
];

fn certify(args: &[&str], out: &Path) {
    let mut a = vec![
        "certify",
        "--samples",
        "16",
        "--t-end",
        "2",
        "--max-steps",
        "20000",
        "--quiet",
        "--rate",
        "100",
        "--noise",
        "pos=0.001,ang=0.001",
    ];
    a.extend(args);
    let o = run(&a, out);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}{}",
        text(&o.stdout),
        text(&o.stderr)
    );
}

/// The noisy certification states its sensing (summary.json, report.html);
/// two shards merge into the single run's files byte for byte; shards of
/// another sensing do not merge (exit 2).
#[test]
fn noisy_certify_states_its_sensing_and_its_shards_merge() {
    let single = tmp("cert-single");
    certify(&[], &single);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(single.join("summary.json")).unwrap())
            .unwrap();
    let s = &summary["config"]["sensing"];
    assert_eq!(
        (s["rate"].as_f64(), s["noise_pos"].as_f64()),
        (Some(100.0), Some(0.001)),
        "{s}"
    );
    let html = std::fs::read_to_string(single.join("report.html")).unwrap();
    assert!(html.contains("id=\"sensing\""), "no sensing section");
    assert!(
        html.contains("a check of Theorem 1"),
        "the report does not say what it is not"
    );
    assert!(
        html.contains("--rate 100 --noise pos=1e-3,ang=1e-3"),
        "no reproduce command"
    );
    let shards = tmp("cert-shards");
    for k in ["1/2", "2/2"] {
        certify(&["--shard", k], &shards);
    }
    let merged = tmp("cert-merged");
    let o = Command::new(BIN)
        .args(["certify", "merge"])
        .arg(&shards)
        .arg("--out")
        .arg(&merged)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    for f in DETERMINISTIC {
        let (a, b) = (
            std::fs::read(single.join(f)).unwrap(),
            std::fs::read(merged.join(f)).unwrap(),
        );
        assert!(a == b, "{f}: the merge differs from the single run");
    }
    // Companion: a shard of another noise level is a configuration mismatch.
    std::fs::remove_file(shards.join("shard-2-of-2.cbor")).unwrap();
    let o = run(
        &[
            "certify",
            "--samples",
            "16",
            "--t-end",
            "2",
            "--max-steps",
            "20000",
            "--quiet",
            "--rate",
            "100",
            "--noise",
            "pos=0.002,ang=0.001",
            "--shard",
            "2/2",
        ],
        &shards,
    );
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let bad = tmp("cert-merged-bad");
    let o = Command::new(BIN)
        .args(["certify", "merge"])
        .arg(&shards)
        .arg("--out")
        .arg(&bad)
        .output()
        .unwrap();
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("config.sensing"), "{stderr}");
    assert!(!bad.exists());
}
