//! Integration tests of the certification: a small clean run, determinism,
//! a check that can fail, the report files, typed config errors.

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use nh3d_certify::{
    run, stratum_counts, write_report, Config, FailureReason, Stratum, FIGURE_FILES,
};

fn small(samples: usize) -> Config {
    Config {
        samples,
        seed: 7,
        // The near-singular shells need up to ~1e6 steps with the nominal
        // law; a small budget keeps the test fast and exercises the
        // failure path (counted, reasoned, never a panic).
        max_steps: 20_000,
        ..Config::default()
    }
}

fn is_shell(st: Stratum) -> bool {
    matches!(
        st,
        Stratum::Shell10 | Stratum::Shell100 | Stratum::Shell1000
    )
}

#[test]
fn small_run_has_no_violations_and_converges() {
    let calls = AtomicUsize::new(0);
    let last = AtomicUsize::new(0);
    let s = run(&small(200), &|k| {
        calls.fetch_add(1, Ordering::Relaxed);
        last.fetch_max(k, Ordering::Relaxed);
    })
    .unwrap()
    .summary;
    assert_eq!(calls.load(Ordering::Relaxed), 200);
    assert_eq!(last.load(Ordering::Relaxed), 200);
    assert_eq!(s.samples, 200);
    assert_eq!(s.records.len(), 200);
    assert_eq!(s.bound_violations, Some(0), "{:#?}", s.violations);
    assert_eq!(s.barrier_violations, 0, "{:#?}", s.violations);
    assert!(s.max_bound_ratio.unwrap() <= 1.0 + s.config.bound_tol);
    let k = s.k_estimate.unwrap();
    assert!(k >= 1.0 && k.is_finite());
    let ges = s.checks.iter().find(|c| c.name == "ges-bound").unwrap();
    assert!(ges.applies && ges.violations == Some(0), "{ges:?}");
    for r in &s.records {
        // Either certified, or the integration budget ran out: nothing else.
        if let Some(f) = &r.failure {
            assert_eq!(f.reason, FailureReason::TooManySteps, "{r:#?}");
            // ... and only where the nominal law is known to be fast: near the
            // singular set or far away (rho^2 terms of the law).
            assert!(
                is_shell(r.stratum) || r.ic[0] > 100.0 || r.tan_zeta0 > 10.0,
                "{r:#?}"
            );
        } else {
            assert!(r.converged, "{r:#?}");
        }
        if !is_shell(r.stratum) && r.ic[0] <= 100.0 && r.tan_zeta0 <= 10.0 {
            assert!(r.failure.is_none() && r.converged, "{r:#?}");
        }
    }
    assert!(s.failures <= 50, "{} failures", s.failures);
    // Every stratum is represented with its fixed fraction.
    let counts = stratum_counts(200);
    assert_eq!(counts.iter().sum::<usize>(), 200);
    for (st, n) in s.strata.iter().zip(counts) {
        assert_eq!(st.count, n);
    }
    // The tolerance study confirms the integration error is far below bound_tol.
    assert!(s.tolerance_study.max_abs_diff < 1e-3 * s.config.bound_tol);
}

/// Issue 15, item 7: the summary holds no timing, so the same seed gives
/// the same bytes of summary.json; another seed gives other starts.
#[test]
fn same_seed_same_summary() {
    let cfg = small(60);
    let json =
        |cfg: &Config| serde_json::to_vec_pretty(&run(cfg, &|_| {}).unwrap().summary).unwrap();
    let a = json(&cfg);
    assert_eq!(a, json(&cfg));
    assert_ne!(a, json(&Config { seed: 8, ..cfg }));
}

#[test]
fn doubled_rate_is_caught() {
    let cfg = Config {
        rate_scale: 2.0,
        ..small(40)
    };
    let s = run(&cfg, &|_| {}).unwrap().summary;
    assert!(s.bound_violations.unwrap() > 0);
    assert!(s.max_bound_ratio.unwrap() > 1.0 + cfg.bound_tol);
    let v = s
        .violations
        .iter()
        .find(|v| v.kind == nh3d_certify::ViolationKind::Bound)
        .unwrap();
    assert!(v.value > 1.0 + cfg.bound_tol && v.t > 0.0);
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nh3d-certify-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn report_files_verdict_and_obligations() {
    let s = run(&small(40), &|_| {}).unwrap().summary;
    let cert = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../docs/certificate.json"
    ))
    .unwrap();
    let dir = temp_dir("report").join("nested");
    let files = write_report(&s, Some(&cert), &dir).unwrap();
    assert_eq!(files.len(), 2 + FIGURE_FILES.len());
    for f in &files {
        assert!(f.exists(), "{}", f.display());
        assert!(std::fs::metadata(f).unwrap().len() > 100);
    }
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("0 bound violations"), "verdict missing");
    assert!(html.contains("over 40 samples"));
    assert!(html.contains("class=\"obligations\""));
    for id in ["P1", "P4", "P5", "P8", "F1"] {
        assert!(html.contains(&format!("<td>{id}</td>")), "{id} missing");
    }
    assert!(html.contains("nh3d simulate --ic sph:"));
    for f in FIGURE_FILES {
        assert!(html.contains(&format!("src=\"{f}\"")));
        let svg = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("<text"), "{f}");
    }
    let back: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(back["samples"], 40);
    // No temporary file is left behind.
    for e in std::fs::read_dir(&dir).unwrap() {
        let name = e.unwrap().file_name().into_string().unwrap();
        assert!(!name.starts_with('.'), "{name}");
    }
    // A broken certificate is a typed error and writes nothing.
    let dir2 = temp_dir("broken");
    let err = write_report(&s, Some("{not json"), &dir2).unwrap_err();
    assert_eq!(err.kind(), "certificate");
    assert!(!dir2.join("report.html").exists());
    let _ = std::fs::remove_dir_all(temp_dir("report"));
}

#[test]
fn invalid_configs_are_typed_errors() {
    let cases: [(Config, &str); 8] = [
        (
            Config {
                control_rate: Some(0.0),
                ..Config::default()
            },
            "control_rate",
        ),
        (
            Config {
                control_rate: Some(f64::NAN),
                ..Config::default()
            },
            "control_rate",
        ),
        (
            Config {
                samples: 0,
                ..Config::default()
            },
            "samples",
        ),
        (
            Config {
                gains: [0.6, 0.0, 0.25, 1.0, 0.5],
                ..Config::default()
            },
            "gains.k2",
        ),
        (
            Config {
                gains: [0.6, 0.5, 0.25, -1.0, 0.5],
                ..Config::default()
            },
            "gains.k4",
        ),
        (
            Config {
                rtol: 0.0,
                ..Config::default()
            },
            "rtol",
        ),
        (
            Config {
                rtol: -1e-9,
                ..Config::default()
            },
            "rtol",
        ),
        (
            Config {
                t_end: f64::NAN,
                ..Config::default()
            },
            "t_end",
        ),
    ];
    for (cfg, field) in cases {
        match run(&cfg, &|_| {}) {
            Err(nh3d_certify::CertifyError::InvalidConfig { field: f, .. }) => assert_eq!(f, field),
            other => panic!("expected InvalidConfig({field}), got {other:?}"),
        }
    }
    assert!(Config::default().validate().is_ok());
}

#[test]
fn bounded_horizon_grows_with_range_and_sampled_data_caps_r_tilde() {
    use nh3d_certify::{bounded_horizon, Bounds, Variant, HORIZON_PER_RANGE};
    let sat = Variant::saturated(Bounds::DEFAULT, None).unwrap();
    let ic = [100.0, -3.0, 0.0, 0.0, 0.0];
    assert_eq!(bounded_horizon(60.0, &Variant::Nominal, &ic), 60.0);
    assert_eq!(
        bounded_horizon(60.0, &sat, &ic),
        60.0 + (HORIZON_PER_RANGE + 3.0) * 100.0
    );
    // Held r~ must satisfy |r~ cos theta| <= r_max at every pitch: |r~| <= r_max.
    let held = sat.for_sampled_data(1000.0);
    assert_eq!(held.bounds().unwrap().r_tilde_max(), Some(1.0));
    let Variant::Saturated { config, .. } = held else {
        panic!("saturated expected");
    };
    assert_eq!(config.hold(), Some(1e-3));
    let b = Bounds::new(0.0, 1.0, 1.0, 2.0, Some(1.5)).unwrap();
    let clipped = Variant::Clipped { bounds: b }.for_sampled_data(100.0);
    assert_eq!(clipped.bounds().unwrap().r_tilde_max(), Some(1.5));
    assert_eq!(Variant::Nominal.for_sampled_data(1000.0), Variant::Nominal);
}

/// Issue 13 item 2: the integration counters per stratum are the sums of the
/// trajectories' counters (nh3d_sim::Stats kept by the runner, failed runs
/// included), go into summary.json, and show where the cost is: the stiff
/// method (Jacobians, LU factorisations) only where the stiffness switch fired.
#[test]
fn integration_counters_per_stratum() {
    let s = run(&small(140), &|_| {}).unwrap().summary;
    let mut total = 0;
    for st in &s.strata {
        let rs: Vec<_> = s
            .records
            .iter()
            .filter(|r| r.stratum == st.stratum)
            .collect();
        assert_eq!(
            st.cost.field_evals,
            rs.iter().map(|r| r.field_evals).sum::<u64>()
        );
        assert_eq!(
            st.cost.jacobian_evals,
            rs.iter().map(|r| r.jacobian_evals).sum::<u64>()
        );
        assert_eq!(
            st.cost.lu_decompositions,
            rs.iter().map(|r| r.lu_decompositions).sum::<u64>()
        );
        assert_eq!(
            st.cost.accepted_steps,
            rs.iter().map(|r| r.accepted_steps).sum::<u64>()
        );
        assert_eq!(
            st.cost.rejected_steps,
            rs.iter().map(|r| r.rejected_steps).sum::<u64>()
        );
        total += st.cost.field_evals;
        // Every Jacobian is followed by LU factorisations of its iteration matrices.
        assert!(
            st.cost.lu_decompositions >= st.cost.jacobian_evals,
            "{:?}",
            st.cost
        );
    }
    assert_eq!(total, s.total_field_evals);
    let shell = s
        .strata
        .iter()
        .find(|st| st.stratum == Stratum::Shell1000)
        .unwrap();
    assert!(shell.cost.jacobian_evals > 0, "{:?}", shell.cost);
    // A failed trajectory reports its real counters, not a lower bound.
    for r in s.records.iter().filter(|r| r.failure.is_some()) {
        assert!(
            r.accepted_steps + r.rejected_steps > 0 && r.field_evals > 0,
            "{r:#?}"
        );
    }
    let json = serde_json::to_value(&s).unwrap();
    let cost = &json["strata"][0]["cost"];
    for key in [
        "field_evals",
        "jacobian_evals",
        "lu_decompositions",
        "accepted_steps",
        "rejected_steps",
    ] {
        assert!(cost[key].is_u64(), "{key}: {cost}");
    }
    let lines = s.cost_lines();
    assert_eq!(lines.lines().count(), 1 + s.strata.len(), "{lines}");
    assert!(
        lines.contains(&format!(
            "shell-tan-1000   n {:>5}: {} / {}",
            shell.count, shell.cost.field_evals, shell.cost.jacobian_evals
        )),
        "{lines}"
    );
}
