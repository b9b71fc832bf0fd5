//! `[[candidate]] terminal`: parsing (`"auto"` and a table), each refusal
//! (typed, naming the key), the candidate evaluated wrapped in
//! `nh3d_certify::Terminal` (it declares, and under noise its tail ball is
//! smaller than the plain candidate's from the same seeded start), and the
//! report naming it and stating what it keeps and gives up.

use nh3d_select::{
    evaluate, parse, render_markdown, select, EvalSettings, PartId, SelectError, Start,
    TerminalSpec,
};

/// Limits v in [0, 1], |q|, |r| <= 1; one start 1.5 to 2 m away; V <= 1e-3
/// by `settle` s (horizon 1.5 settle); the ultimate bound over the last
/// 10 s; a plain saturated candidate and one with `terminal = {terminal}`;
/// `tail` before the candidates (a [sim] or [sensing] table).
fn config(settle: f64, tail: &str, terminal: &str) -> String {
    format!(
        "[limits]\nv_min = 0.0\nv_max = 1.0\nq_max = 1.0\nr_max = 1.0\n\n\
         [region]\nsamples = 1\nseed = 3\n\n[[region.spherical]]\nrho = [1.5, 2.0]\ntan_zeta = [-1.0, 1.0]\n\n\
         [requirements]\neps = 1e-3\nsettle_time = {settle:?}\nultimate_radius = 0.1\nultimate_window = 10.0\n\n\
         {tail}\n\
         [[candidate]]\nkind = \"saturated\"\n\n\
         [[candidate]]\nkind = \"saturated\"\nterminal = {terminal}\n"
    )
}

const NOISY_1CM: &str = "[sensing]\nrate = 100.0\nnoise = { pos = 0.01, ang = 0.01 }\nseed = 9\n";
const TABLE: &str = "{ enter = 0.03, leave = 0.06, confirm = 10 }";

fn line_starting(text: &str, prefix: &str) -> usize {
    text.lines().position(|l| l.starts_with(prefix)).unwrap() + 1
}

#[test]
fn auto_and_a_table_parse_into_the_region_and_name_the_candidate() {
    let text = config(20.0, NOISY_1CM, "\"auto\"");
    let cfg = parse(&text).unwrap();
    assert_eq!(cfg.candidate[0].terminal, None);
    assert_eq!(cfg.candidate[1].terminal, Some(TerminalSpec::Auto));
    let c = cfg.candidates(&text).unwrap();
    assert_eq!(c[0].terminal, None);
    assert_eq!(
        (c[0].name.as_str(), c[0].label()),
        ("saturated", "saturated".into())
    );
    // "auto" = TerminalRegion::for_noise(noise.pos = 0.01).
    let r = c[1].terminal.expect("a terminal region");
    assert_eq!(r, nh3d_certify::TerminalRegion::for_noise(0.01).unwrap());
    assert_eq!(c[1].name, "saturated-terminal");
    assert_eq!(c[1].label(), "saturated + terminal");
    assert!(
        c[1].describe()
            .contains("terminal region: declare after 10 samples"),
        "{}",
        c[1].describe()
    );
    assert!(!c[0].describe().contains("terminal"));
    // A table, on exact sensing (a sampled loop at the default rate).
    let text = config(20.0, "", TABLE);
    let c = parse(&text).unwrap().candidates(&text).unwrap();
    let r = c[1].terminal.unwrap();
    assert_eq!((r.enter(), r.leave(), r.confirm()), (0.03, 0.06, 10));
    // Any kind may have one.
    let text = config(20.0, NOISY_1CM, "\"auto\"").replace(
        "kind = \"saturated\"\nterminal",
        "kind = \"clipped\"\nterminal",
    );
    let c = parse(&text).unwrap().candidates(&text).unwrap();
    assert_eq!(
        (c[1].name.as_str(), c[1].label()),
        ("clipped-terminal", "clipped + terminal".into())
    );
}

#[test]
fn terminal_refusals_name_the_key() {
    let invalid = |text: &str, key: &str, word: &str| match parse(text) {
        Err(SelectError::Invalid {
            line: Some(l),
            key: k,
            message,
        }) => {
            assert_eq!(k, key, "{message}");
            assert_eq!(l, line_starting(text, "terminal"), "{message}");
            assert!(message.contains(word), "{message}");
        }
        other => panic!("{key}: expected an invalid-value error, got {other:?}"),
    };
    // "auto" without [sensing], or with no position noise: nothing to size it by.
    invalid(
        &config(20.0, "", "\"auto\""),
        "candidate[1].terminal",
        "no [sensing] table",
    );
    let zero = NOISY_1CM.replace("pos = 0.01", "pos = 0.0");
    invalid(
        &config(20.0, &zero, "\"auto\""),
        "candidate[1].terminal",
        "noise.pos = 0",
    );
    // Companion: the same "auto" with the noise is accepted.
    parse(&config(20.0, NOISY_1CM, "\"auto\"")).unwrap();
    // Bad tables: each key named.
    for (table, key, word) in [
        (
            "{ enter = 0.0, leave = 0.06, confirm = 10 }",
            "candidate[1].terminal.enter",
            "entry radius",
        ),
        (
            "{ enter = nan, leave = 0.06, confirm = 10 }",
            "candidate[1].terminal.enter",
            "entry radius",
        ),
        (
            "{ enter = 0.03, leave = 0.03, confirm = 10 }",
            "candidate[1].terminal.leave",
            "hysteresis",
        ),
        (
            "{ enter = 0.03, leave = 0.06, confirm = 0 }",
            "candidate[1].terminal.confirm",
            "at least one",
        ),
    ] {
        invalid(&config(20.0, "", table), key, word);
    }
    parse(&config(20.0, "", TABLE)).unwrap();
    // Continuous time: the rule acts once per control instant.
    invalid(
        &config(20.0, "[sim]\ncontrol_rate = \"continuous\"\n", TABLE),
        "candidate[1].terminal",
        "sampled loop",
    );
    parse(&config(20.0, "[sim]\ncontrol_rate = 500\n", TABLE)).unwrap();
    // Schema errors: another word, an unknown key, a missing key, a negative count.
    for (value, word) in [
        ("\"on\"", "\"auto\""),
        (
            "{ enter = 0.03, leave = 0.06, confirm = 10, hold = 1 }",
            "hold",
        ),
        ("{ enter = 0.03, leave = 0.06 }", "confirm"),
        ("{ enter = 0.03, leave = 0.06, confirm = -1 }", "-1"),
        ("true", "\"auto\""),
    ] {
        let text = config(20.0, NOISY_1CM, value);
        match parse(&text) {
            Err(SelectError::Config {
                line: Some(l),
                message,
            }) => {
                assert!(message.contains(word), "{value}: {message}");
                assert_eq!(l, line_starting(&text, "terminal"), "{value}: {message}");
            }
            other => panic!("{value}: expected a schema error, got {other:?}"),
        }
    }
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

/// Under 1 cm / 10 mrad noise at 100 Hz, from one seeded start: the
/// terminal candidate declares the target reached, keeps its inputs in the
/// box and ends within a smaller ball than the plain saturated candidate
/// (whose tracker unwinds on the noise near the target and drives off).
#[test]
fn under_noise_the_terminal_candidate_declares_and_stays_in_a_smaller_ball() {
    let text = config(40.0, NOISY_1CM, "\"auto\"");
    let cfg = parse(&text).unwrap();
    let c = cfg.candidates(&text).unwrap();
    let s = EvalSettings::of(&cfg);
    let st = start([1.5, 0.7, -0.4, 0.3, 0.2]);
    let plain = evaluate(&c[0], &cfg.limits, &st, &s);
    let held = evaluate(&c[1], &cfg.limits, &st, &s);
    // The same noise stream for both.
    assert_eq!(plain.sensing_seed, held.sensing_seed);
    assert!(
        plain.failure.is_none() && held.failure.is_none(),
        "{plain:?} {held:?}"
    );
    assert_eq!(plain.terminal, None);
    let rec = held.terminal.expect("the terminal rule ran");
    assert!(rec.declarations >= 1, "{rec:?}");
    assert!(
        rec.first_declared_t
            .is_some_and(|t| t > 0.0 && t < cfg.t_end()),
        "{rec:?}"
    );
    assert_eq!(held.bound_violations, 0, "{held:?}");
    let (tp, th) = (plain.tail_max_p.unwrap(), held.tail_max_p.unwrap());
    eprintln!("tail ball: plain {tp} m, terminal {th} m; {rec:?}");
    // Held: about the entry ball (3 sigma = 3 cm) plus the noise.
    assert!(th < 0.1, "{th}");
    assert!(th < tp, "terminal {th} m, plain {tp} m");
}

/// On exact sensing a table-given region declares too (the measured range
/// is the true one) and the ranking names the candidate and says what the
/// region keeps and gives up; without one the report says nothing of it.
#[test]
fn the_report_names_the_terminal_candidate_and_states_its_guarantees() {
    let text = config(20.0, "", "{ enter = 0.2, leave = 0.4, confirm = 5 }");
    let cfg = parse(&text).unwrap();
    let c = cfg.candidates(&text).unwrap();
    let rk = select(&cfg, &c, &|_, _| {}).unwrap();
    let r = rk
        .candidates
        .iter()
        .find(|r| r.name == "saturated-terminal")
        .unwrap();
    assert_eq!(r.terminal_declared, Some(1), "{r:?}");
    assert!(r.terminal.is_some());
    let t = &rk.recommendation.text;
    assert!(
        t.contains("Terminal region (saturated-terminal: declare after 5 samples"),
        "{t}"
    );
    assert!(t.contains("keeps the inputs in the box"), "{t}");
    assert!(
        t.contains("gives up asymptotic convergence to the exact target"),
        "{t}"
    );
    assert!(t.contains("terminal region declared on 1/1 starts"), "{t}");
    let md = render_markdown(&rk, None);
    assert!(md.contains("| saturated + terminal |"), "{md}");
    // Held at the 0.2 m entry ball on exact sensing: the true pose is
    // frozen there (tail within the ball, not at the target), V stays above
    // eps, so the settle requirement fails where the plain candidate,
    // converging, meets it: what the region gives up.
    let tail = r.tail_worst.unwrap();
    assert!(tail < 0.2 && tail > 0.15, "{tail}");
    let plain = rk
        .candidates
        .iter()
        .find(|r| r.name == "saturated")
        .unwrap();
    assert!(
        plain.failures.is_empty() && plain.tail_worst.unwrap() < 1e-3,
        "{plain:?}"
    );
    let settle = r
        .failures
        .iter()
        .find(|f| f.requirement == nh3d_select::Requirement::SettleTime)
        .expect("the held candidate does not reach V <= eps");
    // Its replay says the region is not replayed.
    assert!(
        settle.worst.replay.contains("# note: the terminal region"),
        "{}",
        settle.worst.replay
    );
    // Companion: without a terminal candidate, no such line.
    let text = config(20.0, "", TABLE).replace(
        "\nterminal = { enter = 0.03, leave = 0.06, confirm = 10 }",
        "",
    );
    let cfg = parse(&text).unwrap();
    let rk = select(&cfg, &cfg.candidates(&text).unwrap(), &|_, _| {}).unwrap();
    assert!(!rk.recommendation.text.contains("Terminal region"));
    assert!(!render_markdown(&rk, None).contains("+ terminal"));
}
