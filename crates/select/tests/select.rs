//! The tests: impossible limits (exit 2 with reasons), malformed
//! configs (error naming the line / key), deterministic ranking, and both
//! example configs parse.

use std::path::{Path, PathBuf};

use nh3d_select::{exit_code, parse, run, select, SelectArgs, SelectError};

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/select")
        .join(name)
}

fn out_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nh3d-select-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn both_examples_parse() {
    for name in ["park_auv.toml", "impossible.toml"] {
        let text = std::fs::read_to_string(example(name)).unwrap();
        let cfg = parse(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let c = cfg.candidates(&text).unwrap();
        assert!(!c.is_empty());
    }
    let text = std::fs::read_to_string(example("park_auv.toml")).unwrap();
    let cfg = parse(&text).unwrap();
    let names: Vec<String> = cfg
        .candidates(&text)
        .unwrap()
        .into_iter()
        .map(|c| c.name)
        .collect();
    assert_eq!(
        names,
        [
            "nominal-paper",
            "nominal-slow",
            "saturated-a0.1",
            "saturated-a0.3",
            "clipped"
        ]
    );
    assert!(cfg.region.shell.iter().any(|s| s.tan_zeta.contains(&100.0)));
}

#[test]
fn impossible_limits_exit_2_with_reasons() {
    let out = out_dir("impossible");
    let args = SelectArgs {
        config: example("impossible.toml"),
        search_gains: false,
        out: out.clone(),
        quiet: true,
    };
    let o = run(&args, &|_, _| {}).unwrap();
    assert_eq!(exit_code(&o), 2);
    assert!(o.ranking.recommendation.winner.is_none());
    assert!(
        o.terminal.contains("No candidate qualifies"),
        "{}",
        o.terminal
    );
    for c in &o.ranking.candidates {
        assert!(!c.qualifies);
        assert!(!c.failures.is_empty(), "{} has no reason", c.name);
        for f in &c.failures {
            assert!(f.worst.replay.starts_with("nh3d simulate --ic sph:"));
        }
        assert!(o.terminal.contains(&format!("- {} (", c.name)));
    }
    for f in ["table.md", "ranking.json", "pareto.svg"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let svg = std::fs::read_to_string(out.join("pareto.svg")).unwrap();
    assert!(svg.contains("<svg"));
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn malformed_config_names_the_line() {
    let good = std::fs::read_to_string(example("impossible.toml")).unwrap();
    // An unknown key: error names it and its line.
    let bad = good.replace("v_max = 0.01", "v_max = 0.01\nv_mxa = 2.0");
    let line = bad.lines().position(|l| l.starts_with("v_mxa")).unwrap() + 1;
    match parse(&bad) {
        Err(SelectError::Config {
            line: Some(l),
            message,
        }) => {
            assert_eq!(l, line, "{message}");
            assert!(message.contains("v_mxa"), "{message}");
        }
        other => panic!("expected a config error, got {other:?}"),
    }
    // A syntax error.
    let bad = good.replace("seed = 1", "seed = = 1");
    let line = bad.lines().position(|l| l.starts_with("seed")).unwrap() + 1;
    match parse(&bad) {
        Err(e @ SelectError::Config { line: Some(l), .. }) => {
            assert_eq!(l, line);
            assert!(e.to_string().contains(&format!("line {line}")), "{e}");
        }
        other => panic!("expected a config error, got {other:?}"),
    }
    // A wrong type.
    let bad = good.replace("samples = 8", "samples = \"eight\"");
    assert!(matches!(
        parse(&bad),
        Err(SelectError::Config { line: Some(_), .. })
    ));
    // A value out of range: the key and its line.
    let bad = good.replace("eps = 1e-6", "eps = -1.0");
    match parse(&bad) {
        Err(SelectError::Invalid {
            line: Some(l), key, ..
        }) => {
            assert_eq!(key, "requirements.eps");
            assert_eq!(
                l,
                bad.lines().position(|l| l.starts_with("eps")).unwrap() + 1
            );
        }
        other => panic!("expected an invalid-value error, got {other:?}"),
    }
    // A saturated-only key on a nominal candidate.
    let bad = good.replace("kind = \"nominal\"", "kind = \"nominal\"\nalpha = 0.2");
    assert!(matches!(parse(&bad), Err(SelectError::Invalid { .. })));
}

#[test]
fn ranking_is_deterministic_for_a_seed() {
    let text = std::fs::read_to_string(example("park_auv.toml")).unwrap();
    // A small version of the example: 10 starts, shorter horizon.
    let text = text
        .replace("samples = 64", "samples = 10")
        .replace("settle_time = 120.0", "settle_time = 40.0");
    let cfg = parse(&text).unwrap();
    let cands = cfg.candidates(&text).unwrap();
    let a = select(&cfg, &cands, &|_, _| {}).unwrap();
    let b = select(&cfg, &cands, &|_, _| {}).unwrap();
    assert_eq!(a, b);
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
    let order: Vec<&str> = a.candidates.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(order.len(), 5);
    // Another seed gives another scenario set.
    let text2 = text.replace("seed = 20240613", "seed = 5");
    let cfg2 = parse(&text2).unwrap();
    let c = select(&cfg2, &cands, &|_, _| {}).unwrap();
    assert_ne!(a.candidates, c.candidates);
}
