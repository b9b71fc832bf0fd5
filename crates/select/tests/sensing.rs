//! `[sensing]` and the ultimate-bound requirement: parsing and each
//! refusal (typed, naming the key), noise acting on the evaluation and
//! reproducible for a seed, and the ultimate bound failing a tail that
//! leaves the ball and passing one that stays.

use std::path::{Path, PathBuf};

use nh3d_select::{
    evaluate, nearest_rank, parse, select, ultimate_met, EvalSettings, PartId, Requirement,
    SelectError, Start, UltimateBound,
};

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/select")
        .join(name)
}

/// Limits v in [0, 1], |q|, |r| <= 1; `samples` starts 2 to 6 m away,
/// V <= 1e-3 by `settle` s (horizon 1.5 settle); one saturated, one
/// clipped and one nominal candidate; `req` appended to [requirements] and
/// `tail` after it (a [sim] or [sensing] table).
fn config(samples: usize, settle: f64, req: &str, tail: &str) -> String {
    format!(
        "[limits]\nv_min = 0.0\nv_max = 1.0\nq_max = 1.0\nr_max = 1.0\n\n\
         [region]\nsamples = {samples}\nseed = 3\n\n[[region.spherical]]\nrho = [2.0, 6.0]\ntan_zeta = [-1.0, 1.0]\n\n\
         [requirements]\neps = 1e-3\nsettle_time = {settle:?}\n{req}\n\n{tail}\n\
         [[candidate]]\nkind = \"saturated\"\n\n[[candidate]]\nkind = \"clipped\"\n\n\
         [[candidate]]\nkind = \"nominal\"\n"
    )
}

const NOISY: &str = "[sensing]\nrate = 100.0\nnoise = { pos = 0.01, ang = 0.01 }\nseed = 9\n";

fn line_starting(text: &str, prefix: &str) -> usize {
    text.lines().position(|l| l.starts_with(prefix)).unwrap() + 1
}

#[test]
fn sensing_examples_parse_with_their_sensing_and_bound() {
    for (name, pos, radius) in [
        ("park_auv_noise_1cm.toml", 0.01, 0.1),
        ("park_auv_noise_1mm.toml", 0.001, 0.01),
    ] {
        let text = std::fs::read_to_string(example(name)).unwrap();
        let cfg = parse(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        let sn = cfg.sensing.expect("a [sensing] table");
        assert_eq!(sn.rate, 100.0, "{name}");
        assert_eq!((sn.noise.pos, sn.noise.ang), (pos, pos), "{name}");
        assert_eq!(sn.delay, 0);
        assert_eq!(
            cfg.requirements.ultimate(),
            Some(UltimateBound {
                radius,
                window: 10.0
            })
        );
        // The same region and candidates as the example it varies.
        let base = parse(&std::fs::read_to_string(example("park_auv.toml")).unwrap()).unwrap();
        assert_eq!(cfg.region, base.region, "{name}");
        // ... and one more: the first saturated one with a terminal region
        // sized for the noise.
        let n = base.candidate.len();
        assert_eq!(cfg.candidate[..n], base.candidate[..], "{name}");
        assert_eq!(cfg.candidate.len(), n + 1, "{name}");
        let extra = &cfg.candidate[n];
        assert_eq!(extra.terminal, Some(nh3d_select::TerminalSpec::Auto));
        assert_eq!(
            (extra.kind, extra.alpha),
            (nh3d_select::Kind::Saturated, Some(0.1))
        );
        assert!(base.sensing.is_none());
    }
}

#[test]
fn a_stream_per_start_reproducible_and_keyed_by_the_seed() {
    let cfg = parse(&config(2, 20.0, "", NOISY)).unwrap();
    let sn = cfg.sensing.unwrap();
    let s0 = sn.for_start(0);
    assert_eq!(s0, sn.for_start(0), "reproducible");
    assert_ne!(s0.seed, sn.for_start(1).seed, "one stream per start");
    assert_eq!((s0.rate, s0.noise.pos, s0.delay), (100.0, 0.01, 0));
    // Another seed, other streams; never the seed itself.
    let other = parse(&config(
        2,
        20.0,
        "",
        &NOISY.replace("seed = 9", "seed = 10"),
    ))
    .unwrap();
    assert_ne!(other.sensing.unwrap().for_start(0).seed, s0.seed);
    assert_ne!(s0.seed, 9);
    assert!(sn.describe().contains("100 Hz"), "{}", sn.describe());
    assert!(sn.describe().contains("one noise stream per start"));
}

#[test]
fn sensing_refusals_name_the_key_and_its_line() {
    let ok = config(1, 20.0, "", NOISY);
    parse(&ok).unwrap();
    // Horizon 30 s at 100 Hz: 3000 periods.
    for (from, to, key, prefix) in [
        ("rate = 100.0", "rate = 0.0", "sensing.rate", "rate"),
        ("rate = 100.0", "rate = -5.0", "sensing.rate", "rate"),
        ("rate = 100.0", "rate = nan", "sensing.rate", "rate"),
        ("rate = 100.0", "rate = 2e6", "sensing.rate", "rate"),
        // More control periods than a trajectory may hold (1e7).
        ("rate = 100.0", "rate = 9e5", "sensing.rate", "rate"),
        ("pos = 0.01", "pos = -0.01", "sensing.noise.pos", "noise"),
        ("ang = 0.01", "ang = inf", "sensing.noise.ang", "noise"),
        (
            "seed = 9",
            "seed = 9\ndelay = 3000",
            "sensing.delay",
            "delay",
        ),
        (
            "seed = 9",
            "seed = 9\ndelay = 5000",
            "sensing.delay",
            "delay",
        ),
    ] {
        let text = ok.replace(from, to);
        assert_ne!(text, ok);
        match parse(&text) {
            Err(SelectError::Invalid {
                line: Some(l),
                key: k,
                message,
            }) => {
                assert_eq!(k, key, "{to}: {message}");
                assert_eq!(l, line_starting(&text, prefix), "{to}: {message}");
            }
            other => panic!("{to}: expected an invalid-value error, got {other:?}"),
        }
    }
    // The longest delay shorter than the horizon is accepted.
    parse(&ok.replace("seed = 9", "seed = 9\ndelay = 2999")).unwrap();
    // Schema errors: unknown keys (in the table and in `noise`), a negative
    // delay, a missing rate.
    for (from, to, word) in [
        ("seed = 9", "seed = 9\nlatency = 2", "latency"),
        ("ang = 0.01 }", "ang = 0.01, vel = 0.1 }", "vel"),
        ("seed = 9", "seed = 9\ndelay = -1", "-1"),
        ("rate = 100.0\n", "", "rate"),
    ] {
        let text = ok.replace(from, to);
        match parse(&text) {
            Err(e @ SelectError::Config { line: Some(_), .. }) => {
                assert!(e.to_string().contains(word), "{to}: {e}");
            }
            other => panic!("{to}: expected a config error, got {other:?}"),
        }
    }
    // A second rate in [sim] that disagrees is refused; an equal one is not.
    let text = config(
        1,
        20.0,
        "",
        &format!("[sim]\ncontrol_rate = 1000.0\n\n{NOISY}"),
    );
    match parse(&text) {
        Err(SelectError::Invalid { key, line, message }) => {
            assert_eq!(key, "sim.control_rate", "{message}");
            assert_eq!(line, Some(line_starting(&text, "control_rate")));
            assert!(message.contains("sensing.rate"), "{message}");
        }
        other => panic!("expected a conflict, got {other:?}"),
    }
    let text = config(
        1,
        20.0,
        "",
        &format!("[sim]\ncontrol_rate = \"continuous\"\n\n{NOISY}"),
    );
    assert!(
        matches!(parse(&text), Err(SelectError::Invalid { key, .. }) if key == "sim.control_rate")
    );
    parse(&config(
        1,
        20.0,
        "",
        &format!("[sim]\ncontrol_rate = 100\n\n{NOISY}"),
    ))
    .unwrap();
    // Noise-free sensing (the delay alone) is a valid table.
    parse(&config(1, 20.0, "", "[sensing]\nrate = 50.0\ndelay = 2\n")).unwrap();
}

#[test]
fn ultimate_bound_refusals_name_the_key() {
    let ok = config(1, 20.0, "ultimate_radius = 0.1\nultimate_window = 10.0", "");
    let cfg = parse(&ok).unwrap();
    assert_eq!(
        cfg.requirements.ultimate(),
        Some(UltimateBound {
            radius: 0.1,
            window: 10.0
        })
    );
    for (req, key) in [
        ("ultimate_radius = 0.1", "requirements.ultimate_radius"),
        ("ultimate_window = 10.0", "requirements.ultimate_window"),
        (
            "ultimate_radius = 0.0\nultimate_window = 10.0",
            "requirements.ultimate_radius",
        ),
        (
            "ultimate_radius = -1.0\nultimate_window = 10.0",
            "requirements.ultimate_radius",
        ),
        (
            "ultimate_radius = nan\nultimate_window = 10.0",
            "requirements.ultimate_radius",
        ),
        (
            "ultimate_radius = 0.1\nultimate_window = 0.0",
            "requirements.ultimate_window",
        ),
        // Longer than the horizon (30 s).
        (
            "ultimate_radius = 0.1\nultimate_window = 30.5",
            "requirements.ultimate_window",
        ),
    ] {
        let text = config(1, 20.0, req, "");
        match parse(&text) {
            Err(SelectError::Invalid {
                key: k,
                line: Some(l),
                message,
            }) => {
                assert_eq!(k, key, "{req}: {message}");
                let prefix = key.trim_start_matches("requirements.");
                assert_eq!(l, line_starting(&text, prefix), "{req}");
            }
            other => panic!("{req}: expected an invalid-value error, got {other:?}"),
        }
    }
    // The whole horizon is a valid window.
    parse(&config(
        1,
        20.0,
        "ultimate_radius = 0.1\nultimate_window = 30.0",
        "",
    ))
    .unwrap();
}

fn start(ic: [f64; 5]) -> Start {
    Start {
        index: 0,
        part: PartId {
            kind: "spherical",
            index: 0,
        },
        ic,
    }
}

const IC: [f64; 5] = [4.0, 0.7, -0.4, 0.3, 0.2];

#[test]
fn ultimate_bound_fails_a_tail_outside_the_ball_and_passes_one_inside() {
    let req = "ultimate_radius = 0.05\nultimate_window = 2.0";
    // Horizon 3 s from at least 2 m away at v <= 1 m/s: the tail (the last
    // 2 s) cannot be inside 5 cm.
    let short = config(1, 2.0, req, "");
    // Horizon 90 s: the saturated loop (exact feedback, 1 kHz) converges.
    let long = config(1, 60.0, req, "");
    for (text, inside) in [(short, false), (long, true)] {
        let cfg = parse(&text).unwrap();
        let cands = cfg.candidates(&text).unwrap();
        let sat = cands.iter().find(|c| c.kind() == "saturated").unwrap();
        let s = EvalSettings::of(&cfg);
        assert!(s.to_horizon());
        // The region's one start (2 to 6 m away), as `select` draws it.
        let drawn = nh3d_select::draw(&cfg.region).unwrap()[0];
        assert!(drawn.ic[0] >= 2.0);
        let tr = evaluate(sat, &cfg.limits, &drawn, &s);
        assert!(tr.failure.is_none(), "{tr:?}");
        let tail = tr.tail_max_p.expect("the run reached the horizon");
        assert!((tr.t_final - cfg.t_end()).abs() < 1e-6, "{tr:?}");
        if inside {
            assert!(tail <= 0.05, "{tail}");
            assert!(!tr.failed.contains(&Requirement::UltimateBound), "{tr:?}");
            // It went on past V <= eps (recorded, not a stop).
            assert!(tr.settle.is_some_and(|t| t < cfg.t_end() - 2.0), "{tr:?}");
            assert!(tr.final_p <= tail);
        } else {
            assert!(tail > 1.0, "{tail}");
            assert!(tr.failed.contains(&Requirement::UltimateBound), "{tr:?}");
        }
        // The per-candidate figures follow the per-start ones.
        let rk = select(&cfg, &cands, &|_, _| {}).unwrap();
        let r = rk
            .candidates
            .iter()
            .find(|c| c.kind == "saturated")
            .unwrap();
        assert_eq!(r.ultimate_passed, Some(usize::from(inside)));
        assert_eq!(r.tail_p95, Some(tail));
        assert_eq!(r.tail_median, Some(tail));
        let why = r
            .failures
            .iter()
            .find(|f| f.requirement == Requirement::UltimateBound);
        assert_eq!(why.is_some(), !inside, "{:?}", r.failures);
        assert!(rk.recommendation.text.contains("Ultimate bound"));
        // The verdict line states the winner's figures and the sensing.
        let lead = rk.recommendation.text.lines().next().unwrap();
        if inside {
            assert!(rk.recommendation.winner.is_some(), "{lead}");
            assert!(lead.contains("Ultimate bound met on 1/1 starts"), "{lead}");
        } else {
            assert!(rk.recommendation.winner.is_none(), "{lead}");
        }
        assert!(
            lead.contains("Assumed sensing: exact state feedback"),
            "{lead}"
        );
        assert!(rk
            .recommendation
            .text
            .contains("exact state feedback (no [sensing] table)"));
    }
}

#[test]
fn ultimate_met_and_the_95_percent_ball() {
    let u = UltimateBound {
        radius: 0.1,
        window: 5.0,
    };
    assert!(ultimate_met(Some(0.1), &u));
    assert!(!ultimate_met(Some(0.1000001), &u));
    // A run that did not reach the horizon has no tail: it fails.
    assert!(!ultimate_met(None, &u));
    // Nearest rank: 20 values, the 19th smallest holds on 95%.
    let v: Vec<f64> = (1..=20).rev().map(f64::from).collect();
    assert_eq!(nearest_rank(&v, 0.95), Some(19.0));
    assert_eq!(nearest_rank(&v, 1.0), Some(20.0));
    // 64 starts: the 61st smallest; three unbounded starts still leave a ball,
    // four do not.
    let mut w: Vec<f64> = (1..=64).map(f64::from).collect();
    assert_eq!(nearest_rank(&w, 0.95), Some(61.0));
    for x in w.iter_mut().skip(61) {
        *x = f64::INFINITY;
    }
    assert_eq!(nearest_rank(&w, 0.95), Some(61.0));
    w[60] = f64::INFINITY;
    assert_eq!(nearest_rank(&w, 0.95), Some(f64::INFINITY));
    assert_eq!(nearest_rank(&[], 0.95), None);
}

#[test]
fn noise_acts_on_every_candidate_and_a_seed_reproduces_the_report() {
    let req = "ultimate_radius = 0.2\nultimate_window = 5.0";
    let exact = config(3, 20.0, req, "[sensing]\nrate = 100.0\n");
    let noisy = config(3, 20.0, req, NOISY);
    let run = |text: &str| {
        let cfg = parse(text).unwrap();
        let cands = cfg.candidates(text).unwrap();
        select(&cfg, &cands, &|_, _| {}).unwrap()
    };
    let a = run(&noisy);
    let b = run(&noisy);
    assert_eq!(a, b, "the same seed gives the same report");
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
    let e = run(&exact);
    let other = run(&noisy.replace("seed = 9", "seed = 11"));
    assert_eq!(a.sensing.unwrap().noise.pos, 0.01);
    assert!(a
        .recommendation
        .text
        .contains("Assumed sensing: 100 Hz, Gaussian noise 0.01 m"));
    for kind in ["saturated", "clipped", "nominal"] {
        let by = |rk: &nh3d_select::Ranking| {
            rk.candidates
                .iter()
                .find(|c| c.kind == kind)
                .unwrap()
                .clone()
        };
        let (n, x, o) = (by(&a), by(&e), by(&other));
        // Noise acts: the inputs differ from exact sensing and with the seed.
        assert_ne!((n.peak_q, n.peak_r), (x.peak_q, x.peak_r), "{kind}");
        assert_ne!((n.peak_q, n.peak_r), (o.peak_q, o.peak_r), "{kind}");
        assert!(n.ultimate_passed.is_some(), "{kind}");
    }
    // The nominal law ran sampled at the sensing rate too: its exact-sensing
    // run differs from the continuous-time evaluation without [sensing].
    let continuous = run(&config(3, 20.0, req, ""));
    let nominal = |rk: &nh3d_select::Ranking| {
        rk.candidates
            .iter()
            .find(|c| c.kind == "nominal")
            .unwrap()
            .clone()
    };
    assert_ne!(nominal(&e).field_evals, nominal(&continuous).field_evals);
    assert!(e.recommendation.text.contains("no noise"));
    // Every candidate saw the same noise from the same start.
    let cfg = parse(&noisy).unwrap();
    let cands = cfg.candidates(&noisy).unwrap();
    let s = EvalSettings::of(&cfg);
    let seeds: Vec<Option<u64>> = cands
        .iter()
        .map(|c| evaluate(c, &cfg.limits, &start(IC), &s).sensing_seed)
        .collect();
    assert!(
        seeds.iter().all(|x| *x == seeds[0] && x.is_some()),
        "{seeds:?}"
    );
}

#[test]
fn a_noisy_replay_names_the_sensing_of_its_start() {
    // 1 m/s from 4 m: no settling by 2 s, so each candidate has a failure
    // with a replay.
    let text = config(2, 2.0, "", NOISY);
    let cfg = parse(&text).unwrap();
    let rk = select(&cfg, &cfg.candidates(&text).unwrap(), &|_, _| {}).unwrap();
    for c in &rk.candidates {
        let f = &c.failures[0];
        let seed = cfg.sensing.unwrap().for_start(f.worst.index).seed;
        assert!(
            f.worst.replay.contains(&format!(
                "--plant cartesian --rate 100 --noise pos=0.01,ang=0.01 --seed {seed}"
            )),
            "{}",
            f.worst.replay
        );
    }
}
