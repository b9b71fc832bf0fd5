//! The study at reduced size runs every variant, gives finite metrics, the
//! bounded variants keep every applied input in the box (while the nominal
//! law, checked the same way, leaves it), and the noiseless 500 Hz sampled
//! loop is close to the continuous-time result.

use nh3d_robustness::{report, run_all, Config, Group, Kind, Outcome};

#[test]
fn reduced_study_runs_all_variants_and_the_bounded_ones_stay_in_the_box() {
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
    // Every variant at every sampled condition, the terminal region at the
    // noise level.
    for group in [Group::Zoh, Group::Noise, Group::Delay] {
        for kind in Kind::VARIANTS {
            assert!(
                runs.iter()
                    .any(|r| r.spec.group == group && r.spec.kind == kind),
                "{group:?} {kind:?}"
            );
        }
    }
    let noisy = |k: Kind| {
        runs.iter()
            .find(|r| r.spec.group == Group::Noise && r.spec.kind == k)
            .unwrap_or_else(|| panic!("noise run of {k:?}"))
    };
    // The same seeded noise stream for every variant.
    assert_eq!(
        noisy(Kind::Nominal).spec.seed,
        noisy(Kind::Saturated).spec.seed
    );
    // The bounded variants: every control instant inside the box.
    for r in runs.iter().filter(|r| r.spec.kind != Kind::Nominal) {
        let m = &r.metrics;
        assert_eq!(r.outcome, Outcome::Completed, "{:?}", r.spec);
        assert!(m.instants > 1000, "{:?}: {} instants", r.spec, m.instants);
        assert_eq!(
            m.outside_box, 0,
            "{:?}: max excess {}",
            r.spec, m.max_excess
        );
        assert!(m.peak_q <= 1.0 + 1e-9 && m.peak_r <= 1.0 + 1e-9);
    }
    // Companion: the same check on the nominal law under 1 cm noise counts
    // the instants where its rates leave the box.
    let nominal = noisy(Kind::Nominal);
    assert!(
        nominal.metrics.outside_box > 0 && nominal.metrics.max_excess > 1.0,
        "{:?}",
        nominal.metrics
    );
    // The terminal region declares arrival and then holds still.
    let term = noisy(Kind::SaturatedTerminal);
    assert!(term.declared_at.is_some(), "{:?}", term.metrics);
    assert!(term.metrics.tail.terminal_held > 0);

    let cont = runs
        .iter()
        .find(|r| r.spec.group == Group::Continuous)
        .expect("continuous run");
    let zoh = runs
        .iter()
        .find(|r| {
            r.spec.group == Group::Zoh
                && r.spec.kind == Kind::Nominal
                && r.spec.rate_hz == Some(500.0)
        })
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
    assert!(findings.iter().any(|f| f.starts_with("Goal, ")));
    for f in [
        "runs.csv",
        "summary.csv",
        "report.html",
        "zoh_lyapunov.png",
        "zoh_lyapunov.svg",
        "noise_ball.svg",
        "near_target_inputs.svg",
    ] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    // Every CSV row has the header's number of fields (labels with commas
    // are quoted).
    let fields = |line: &str| {
        let mut quoted = false;
        1 + line
            .chars()
            .filter(|&c| {
                if c == '"' {
                    quoted = !quoted;
                }
                c == ',' && !quoted
            })
            .count()
    };
    for name in ["runs.csv", "summary.csv"] {
        let text = std::fs::read_to_string(dir.join(name)).unwrap();
        let mut lines = text.lines();
        let n = fields(lines.next().unwrap());
        for l in lines {
            assert_eq!(fields(l), n, "{name}: {l}");
        }
    }
    // Companion: an unquoted label would add a field.
    assert_eq!(fields("a,\"b, c\",d"), 3);
    assert_eq!(fields("a,b, c,d"), 4);
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(html.contains("src=\"zoh_lyapunov.svg\"") && html.contains("Findings"));
    // Every image and link of the page exists, every figure has a caption.
    assert_eq!(
        nh3d_report::page_problems(&html, &dir),
        Vec::<String>::new()
    );
    let at = |x: &str| html.find(x).unwrap_or_else(|| panic!("{x} missing"));
    assert!(at("class=\"verdict") < at("id=\"key-figures\""));
    assert!(at("id=\"goal\"") < at("id=\"findings\""));
    assert!(at("id=\"findings\"") < at("id=\"details\""));
    let _ = std::fs::remove_dir_all(&dir);
}
