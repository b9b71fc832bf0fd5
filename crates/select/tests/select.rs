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

/// A configuration with the limits v in [0, 1], |q|, |r| <= 1, V <= 1e-6 by
/// 60 s, one saturated and one clipped candidate, and `sim` as given.
fn bounded_config(sim: &str) -> String {
    format!(
        "[limits]\nv_min = 0.0\nv_max = 1.0\nq_max = 1.0\nr_max = 1.0\n\n\
         [region]\nsamples = 1\nseed = 1\n\n[[region.shell]]\ntan_zeta = [100.0]\nrho = [4.944, 4.944]\n\n\
         [requirements]\neps = 1e-6\nsettle_time = 60.0\n\n{sim}\n\
         [[candidate]]\nkind = \"saturated\"\n\n[[candidate]]\nkind = \"clipped\"\n"
    )
}

/// The near-singular start `tan zeta0 = 100` (zeta0 = 1.5608).
// delta0 = 2.3026 is a drawn angle, not ln 10.
#[allow(clippy::approx_constant)]
fn near_singular() -> nh3d_select::Start {
    nh3d_select::Start {
        index: 0,
        part: nh3d_select::PartId {
            kind: "spherical",
            index: 0,
        },
        ic: [4.944, 2.3026, 0.1433, 1.5608, -1.4936],
    }
}

#[test]
fn near_singular_start_converges_sampled_with_the_saturated_candidate() {
    let text = bounded_config("");
    let cfg = parse(&text).unwrap();
    assert_eq!(
        cfg.sim.control_rate,
        nh3d_select::ControlRate::Hz(nh3d_certify::DEFAULT_CONTROL_RATE)
    );
    let cands = cfg.candidates(&text).unwrap();
    let sat = cands.iter().find(|c| c.kind() == "saturated").unwrap();
    let s = nh3d_select::EvalSettings::of(&cfg);
    assert_eq!(s.control_rate, Some(nh3d_certify::DEFAULT_CONTROL_RATE));
    let t0 = std::time::Instant::now();
    let tr = nh3d_select::evaluate(sat, &cfg.limits, &near_singular(), &s);
    let wall = t0.elapsed().as_secs_f64();
    assert!(tr.failure.is_none(), "{:?}", tr.failure);
    assert!(tr.failed.is_empty(), "{:?} {tr:?}", tr.failed);
    let settle = tr.settle.expect("V <= 1e-6 reached");
    assert!(settle > 1.0 && settle < 60.0, "settle {settle}");
    assert!(tr.t_final >= settle && tr.t_final - settle < 2e-3, "{tr:?}");
    // Inputs within the limits at every step end with the held input, and
    // the held r~ within r_max.
    assert_eq!(tr.bound_violations, 0);
    assert!(tr.max_excess <= 1e-9, "{}", tr.max_excess);
    assert!(tr.v_range[0] >= -1e-9 && tr.v_range[1] <= 1.0 + 1e-9);
    assert!(tr.peak_q <= 1.0 + 1e-9 && tr.peak_r_tilde <= 1.0 + 1e-9);
    assert!(tr.max_v_increase <= 1e-6, "{}", tr.max_v_increase);
    assert!(tr.field_evals > 0);
    eprintln!(
        "near-singular saturated: V <= 1e-6 at {settle:.3} s, {} field evals, max dV/V {:.2e}, {wall:.2} s wall",
        tr.field_evals, tr.max_v_increase
    );
}

#[test]
fn continuous_time_fails_and_clipped_fails_checks_the_saturated_candidate_passes() {
    // The old evaluation, still available: the continuous-time filtered
    // loop cannot be integrated from the near-singular start within the
    // step budget (the integration requirement fails).
    let text = bounded_config("[sim]\ncontrol_rate = \"continuous\"\n");
    let cfg = parse(&text).unwrap();
    assert_eq!(cfg.sim.control_rate, nh3d_select::ControlRate::Continuous);
    let cands = cfg.candidates(&text).unwrap();
    let s = nh3d_select::EvalSettings::of(&cfg);
    assert_eq!(s.control_rate, None);
    let sat = cands.iter().find(|c| c.kind() == "saturated").unwrap();
    let tr = nh3d_select::evaluate(sat, &cfg.limits, &near_singular(), &s);
    assert!(
        tr.failed.contains(&nh3d_select::Requirement::Integration),
        "{tr:?}"
    );
    assert!(tr.settle.is_none());
    assert!(tr.t_final < 1.0, "{tr:?}");

    // Sampled at 1 kHz with a singular-margin requirement of 1e-3 rad: from
    // this start of park_auv.toml (#59) the clipped baseline comes within
    // 2.5e-4 rad of |zeta| = pi/2 and fails (nor does it reach
    // V <= 1e-6 by 60 s), the saturated filter keeps
    // its distance and passes.
    let text = bounded_config("[sim]\ncontrol_rate = 1000\n").replace(
        "settle_time = 60.0\n",
        "settle_time = 60.0\nmin_singular_margin = 1e-3\n",
    );
    let cfg = parse(&text).unwrap();
    let cands = cfg.candidates(&text).unwrap();
    let s = nh3d_select::EvalSettings::of(&cfg);
    let start = nh3d_select::Start {
        ic: [
            1.3289813871413854,
            -0.4645450143120713,
            0.007371283180197974,
            1.5607966601082315,
            -1.1415580803729637,
        ],
        ..near_singular()
    };
    let by_kind = |k: &str| cands.iter().find(|c| c.kind() == k).unwrap();
    let clip = nh3d_select::evaluate(by_kind("clipped"), &cfg.limits, &start, &s);
    assert!(clip.failure.is_none(), "{clip:?}");
    assert!(
        clip.failed
            .contains(&nh3d_select::Requirement::SingularMargin),
        "{clip:?}"
    );
    assert_eq!(clip.bound_violations, 0, "{clip:?}");
    assert!(clip.singular_margin < 1e-3, "{clip:?}");
    let sat = nh3d_select::evaluate(by_kind("saturated"), &cfg.limits, &start, &s);
    assert!(sat.failed.is_empty(), "{sat:?}");
    assert!(sat.singular_margin >= 1e-3, "{sat:?}");
    // And on the tan zeta0 = 100 start V increases between step ends along
    // the clipped loop, never along the saturated one.
    let clip = nh3d_select::evaluate(by_kind("clipped"), &cfg.limits, &near_singular(), &s);
    let sat = nh3d_select::evaluate(by_kind("saturated"), &cfg.limits, &near_singular(), &s);
    assert!(clip.max_v_increase > 1e-3, "{clip:?}");
    assert!(sat.max_v_increase < 0.0, "{sat:?}");
}

#[test]
fn invalid_control_rate_is_rejected_naming_the_key() {
    for (value, typed) in [
        ("0.0", true),
        ("-5.0", true),
        ("nan", true),
        ("inf", true),
        ("2e6", true),
        ("\"fast\"", false),
        ("true", false),
    ] {
        let text = bounded_config(&format!("[sim]\ncontrol_rate = {value}\n"));
        let line = text
            .lines()
            .position(|l| l.starts_with("control_rate"))
            .unwrap()
            + 1;
        match parse(&text) {
            Err(SelectError::Invalid {
                line: Some(l),
                key,
                message,
            }) if typed => {
                assert_eq!(key, "sim.control_rate", "{value}: {message}");
                assert_eq!(l, line, "{value}");
            }
            Err(e @ SelectError::Config { line: Some(l), .. }) if !typed => {
                assert_eq!(l, line, "{value}: {e}");
                assert!(e.to_string().contains("sim.control_rate"), "{value}: {e}");
                assert!(e.to_string().contains("continuous"), "{value}: {e}");
            }
            other => panic!("control_rate = {value}: expected a typed error, got {other:?}"),
        }
    }
    // Too many control periods over the horizon (memory guard).
    let text = bounded_config("[sim]\ncontrol_rate = 1e6\n");
    match parse(&text) {
        Err(SelectError::Invalid { key, message, .. }) => {
            assert_eq!(key, "sim.control_rate");
            assert!(message.contains("control periods"), "{message}");
        }
        other => panic!("expected an invalid-value error, got {other:?}"),
    }
    // Valid forms.
    for value in ["1000", "250.0", "\"continuous\""] {
        let text = bounded_config(&format!("[sim]\ncontrol_rate = {value}\n"));
        parse(&text).unwrap_or_else(|e| panic!("{value}: {e}"));
    }
}

/// The line of the `n`-th (0-based) line of `text` that starts with `prefix`.
fn nth_line(text: &str, prefix: &str, n: usize) -> usize {
    text.lines()
        .enumerate()
        .filter(|(_, l)| l.starts_with(prefix))
        .nth(n)
        .map(|(i, _)| i + 1)
        .unwrap()
}

/// Issue 15 item 4: a bad value in the second of several tables of the same
/// kind is reported at its own line (the parser's span), not at the first
/// occurrence of the key.
#[test]
fn invalid_value_line_is_the_bad_ones_not_the_first_occurrence() {
    let good = std::fs::read_to_string(example("park_auv.toml")).unwrap();
    // The second candidate's gains.
    let bad = good.replace(
        "gains = [0.15, 0.5, 0.25, 0.25, 0.15]",
        "gains = [0.15, 0.5, 0.25, 0.25, -1.0]",
    );
    match parse(&bad) {
        Err(SelectError::Invalid {
            line: Some(l), key, ..
        }) => {
            assert_eq!(key, "candidate[1].gains");
            assert_eq!(l, nth_line(&bad, "gains", 1), "second candidate's line");
        }
        other => panic!("expected an invalid-value error, got {other:?}"),
    }
    // A second spherical block with a bad tan_zeta range.
    let extra = "\n[[region.spherical]]\nrho = [1.0, 2.0]\ntan_zeta = [3.0, 1.0]\n";
    let bad = good.replacen(
        "[[region.cartesian]]",
        &format!("{extra}\n[[region.cartesian]]"),
        1,
    );
    match parse(&bad) {
        Err(SelectError::Invalid {
            line: Some(l), key, ..
        }) => {
            assert_eq!(key, "region.spherical[1].tan_zeta");
            assert_eq!(l, nth_line(&bad, "tan_zeta", 1), "second block's line");
        }
        other => panic!("expected an invalid-value error, got {other:?}"),
    }
}

/// Issue 15 item 4: arrays longer than their fixed size are refused (they
/// used to be truncated, their extra elements never type-checked), with the
/// line of the array.
#[test]
fn over_long_arrays_are_refused() {
    let good = std::fs::read_to_string(example("park_auv.toml")).unwrap();
    for (from, to) in [
        (
            "gains = [0.6, 0.5, 0.25, 1.0, 0.5]",
            "gains = [1, 1, 1, 1, 1, 1]",
        ),
        ("tan_zeta = [-2.75, 2.75]", "tan_zeta = [-2.75, 2.75, 7.0]"),
    ] {
        assert!(good.contains(from), "{from}");
        let bad = good.replace(from, to);
        let want = bad.lines().position(|l| l == to).unwrap() + 1;
        match parse(&bad) {
            Err(SelectError::Config {
                line: Some(l),
                message,
            }) => {
                assert_eq!(l, want, "{to}: {message}");
                assert!(message.contains("exactly"), "{to}: {message}");
            }
            other => panic!("{to}: expected a config error, got {other:?}"),
        }
    }
    // The region's rho with trailing garbage, as in the issue.
    let bad = good.replacen(
        "rho = [",
        "rho = [100.0, 200.0, -7.0, nan, \"x\"]\nold_rho = [",
        1,
    );
    assert!(
        matches!(parse(&bad), Err(SelectError::Config { .. })),
        "{bad}"
    );
    // The exact size still parses.
    assert!(parse(&good).is_ok());
}

/// Issue 15 item 4: the candidate count is bounded with a clear error (the
/// duplicate-name check used to be quadratic: 300k candidates ran past 120 s).
#[test]
fn candidate_count_is_bounded() {
    let good = std::fs::read_to_string(example("park_auv.toml")).unwrap();
    let mut many = good.clone();
    for i in 0..nh3d_select::MAX_CANDIDATES {
        many.push_str(&format!(
            "\n[[candidate]]\nname = \"n{i}\"\nkind = \"nominal\"\n"
        ));
    }
    match parse(&many) {
        Err(e @ SelectError::Invalid { .. }) => {
            let m = e.to_string();
            assert!(m.contains("at most 1000"), "{m}");
        }
        other => panic!("expected the candidate bound, got {other:?}"),
    }
    // Duplicate names are still caught, naming the candidate.
    let dup = format!("{good}\n[[candidate]]\nname = \"clipped\"\nkind = \"clipped\"\n");
    match parse(&dup) {
        Err(SelectError::Invalid { key, message, .. }) => {
            assert_eq!(key, "candidate[5].name", "{message}");
            assert!(message.contains("duplicate"), "{message}");
        }
        other => panic!("expected a duplicate-name error, got {other:?}"),
    }
}

/// `solver` of a saturated candidate: exact by default, any of the three
/// names, an unknown name rejected naming the key; not for other kinds.
#[test]
fn candidate_solver_key() {
    use nh3d_certify::Variant;
    let good = std::fs::read_to_string(example("impossible.toml")).unwrap();
    let solver_of = |text: &str| {
        let cfg = parse(text).unwrap();
        let cands = cfg.candidates(text).unwrap();
        cands
            .iter()
            .find_map(|c| match c.variant {
                Variant::Saturated { config, .. } => Some(config.solver()),
                _ => None,
            })
            .unwrap()
    };
    assert_eq!(solver_of(&good), nh3d_saturate::Solver::Exact);
    let with = |name: &str| {
        good.replacen(
            "kind = \"saturated\"",
            &format!("kind = \"saturated\"\nsolver = \"{name}\""),
            1,
        )
    };
    assert_eq!(
        solver_of(&with("clarabel")),
        nh3d_saturate::Solver::Clarabel
    );
    assert_eq!(
        solver_of(&with("cross-check")),
        nh3d_saturate::Solver::CrossCheck
    );
    let bad = with("ipopt");
    match parse(&bad).and_then(|c| c.candidates(&bad).map(|_| c)) {
        Err(SelectError::Invalid { key, .. }) => assert!(key.ends_with(".solver"), "{key}"),
        other => panic!("expected an invalid solver, got {other:?}"),
    }
    let bad = good.replace(
        "kind = \"nominal\"",
        "kind = \"nominal\"\nsolver = \"exact\"",
    );
    assert!(parse(&bad).and_then(|c| c.candidates(&bad)).is_err());
}
