//! The study at reduced size runs, gives finite metrics, and the noiseless
//! 500 Hz sampled loop is close to the continuous-time result.

use nh3d_robustness::{report, run_all, Config, Group, Outcome};

#[test]
fn reduced_study_runs_and_500hz_matches_continuous() {
    let cfg = Config::reduced();
    let runs = run_all(&cfg);
    assert_eq!(runs.len(), cfg.specs().len());
    for r in &runs {
        let m = &r.metrics;
        assert!(m.t_last > 0.0, "{:?}", r.spec);
        for (name, x) in [
            ("final_p", m.final_p),
            ("final_v", m.final_v),
            ("peak_v", m.peak_v),
            ("peak_q", m.peak_q),
            ("peak_r", m.peak_r),
            ("tail_p_max", m.tail_p_max),
        ] {
            assert!(x.is_finite(), "{name} = {x} in {:?}", r.spec);
        }
        assert!(!r.trace.is_empty());
    }
    let cont = runs
        .iter()
        .find(|r| r.spec.group == Group::Continuous)
        .expect("continuous run");
    let zoh = runs
        .iter()
        .find(|r| r.spec.group == Group::Zoh && r.spec.rate_hz == Some(500.0))
        .expect("500 Hz run");
    assert_eq!(cont.outcome, Outcome::Completed);
    assert_eq!(zoh.outcome, Outcome::Completed);
    assert!(
        zoh.metrics.final_p < 1e-3,
        "final |p| = {}",
        zoh.metrics.final_p
    );
    assert!(cont.metrics.final_p < 1e-3);
    // Same arrival time to within a few sample periods.
    let (a, b) = (zoh.metrics.t_reach.unwrap(), cont.metrics.t_reach.unwrap());
    assert!((a - b).abs() < 0.05, "arrival {a} vs {b}");

    let dir = std::env::temp_dir().join(format!("nh3d-study-test-{}", std::process::id()));
    let findings = report::write_all(&dir, &cfg, &runs).expect("report");
    assert!(!findings.is_empty());
    for f in [
        "runs.csv",
        "summary.csv",
        "report.html",
        "zoh_lyapunov.png",
        "zoh_lyapunov.svg",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("src=\"zoh_lyapunov.svg\"") && html.contains("Findings"));
    // Every image and link of the page exists, every figure has a caption.
    assert_eq!(
        nh3d_report::page_problems(&html, &dir),
        Vec::<String>::new()
    );
    let at = |x: &str| html.find(x).unwrap_or_else(|| panic!("{x} missing"));
    assert!(at("class=\"verdict") < at("id=\"key-figures\""));
    assert!(at("id=\"findings\"") < at("id=\"details\""));
    let _ = std::fs::remove_dir_all(&dir);
}
