//! Certification under sensing (issue 19 item 1): the sensing is part of
//! the configuration (summary.json states it, shards of different sensing
//! do not merge), each sample draws its own reproducible noise, so a
//! sharded noisy run merges into the single noisy run byte for byte.

use nh3d_certify::{
    merge, run, run_shard, Certification, CertifyError, Config, MergeError, Partial, SensingConfig,
    Shard, Variant,
};

/// Short horizon, few samples: a noisy nominal loop at 100 Hz.
fn noisy(samples: usize, noise_pos: f64) -> Config {
    Config {
        samples,
        seed: 5,
        t_end: 2.0,
        max_steps: 20_000,
        control_rate: Some(100.0),
        sensing: Some(SensingConfig {
            rate: 100.0,
            noise_pos,
            noise_ang: 1e-3,
            delay: 1,
        }),
        ..Config::default()
    }
}

fn shards(cfg: &Config, count: usize) -> Vec<Partial> {
    (1..=count)
        .map(|k| {
            run_shard(
                cfg,
                &Variant::Nominal,
                Shard::new(k, count).unwrap(),
                &|_| {},
            )
            .unwrap()
        })
        .collect()
}

fn summary_json(c: &Certification) -> String {
    serde_json::to_string_pretty(&c.summary).unwrap()
}

fn check<'s>(c: &'s Certification, name: &str) -> &'s nh3d_certify::CheckOutcome {
    c.summary.checks.iter().find(|k| k.name == name).unwrap()
}

#[test]
fn the_sensing_is_in_summary_json_and_the_theorems_checks_are_not_claimed() {
    let cfg = noisy(14, 1e-3);
    let cert = run(&cfg, &|_| {}).unwrap();
    let json: serde_json::Value = serde_json::from_str(&summary_json(&cert)).unwrap();
    let sensing = &json["config"]["sensing"];
    assert_eq!(sensing["rate"], 100.0, "{sensing}");
    assert_eq!(sensing["noise_pos"], 1e-3, "{sensing}");
    assert_eq!(sensing["noise_ang"], 1e-3, "{sensing}");
    assert_eq!(sensing["delay"], 1, "{sensing}");
    // The theorem's bound is not checked on a sampled, noisy loop; V rising
    // is measured (the count stays in the summary), not a violation.
    assert!(!check(&cert, "ges-bound").applies);
    assert_eq!(cert.summary.bound_violations, None);
    let mono = check(&cert, "v-non-increasing");
    assert!(!mono.applies && mono.violations.is_none(), "{mono:?}");
    assert!(mono.statement.starts_with("measured, not a check"));
    assert!(check(&cert, "barrier").applies);
    assert!(nh3d_certify::verdict(&cert.summary).contains("sensed loop (100 Hz"));
    // Companion: exact feedback writes no sensing key (its bytes are those
    // of before the sensing existed) and keeps the theorem's checks.
    let exact = run(
        &Config {
            sensing: None,
            ..cfg
        },
        &|_| {},
    )
    .unwrap();
    let json: serde_json::Value = serde_json::from_str(&summary_json(&exact)).unwrap();
    assert!(
        json["config"].get("sensing").is_none(),
        "{}",
        json["config"]
    );
    assert!(check(&exact, "ges-bound").applies);
    assert!(check(&exact, "v-non-increasing").applies);
}

#[test]
fn two_noisy_shards_merge_into_the_single_noisy_run() {
    let cfg = noisy(14, 1e-3);
    let single = run(&cfg, &|_| {}).unwrap();
    let merged = merge(shards(&cfg, 2)).unwrap();
    assert_eq!(summary_json(&merged), summary_json(&single));
    // Companion: the noise acts (the exact-feedback sampled loop differs
    // from the noisy one), and another noise level gives other records.
    let exact_sampled = Config {
        sensing: Some(SensingConfig {
            noise_pos: 0.0,
            noise_ang: 0.0,
            delay: 0,
            ..cfg.sensing.unwrap()
        }),
        ..cfg
    };
    let exact = run(&exact_sampled, &|_| {}).unwrap();
    assert_ne!(exact.summary.records, single.summary.records);
    let louder = run(&noisy(14, 2e-3), &|_| {}).unwrap();
    assert_ne!(louder.summary.records, single.summary.records);
}

#[test]
fn each_sample_has_its_own_noise_stream_from_the_runs_seed() {
    let s = noisy(1, 1e-3).sensing.unwrap();
    let seeds: Vec<u64> = (0..4).map(|i| s.for_sample(5, i).seed).collect();
    for (i, a) in seeds.iter().enumerate() {
        for b in &seeds[i + 1..] {
            assert_ne!(a, b, "two samples share a noise stream");
        }
    }
    assert_eq!(s.for_sample(5, 2).seed, seeds[2], "not reproducible");
    assert_ne!(
        s.for_sample(6, 2).seed,
        seeds[2],
        "the run's seed is unused"
    );
}

#[test]
fn shards_of_different_sensing_do_not_merge() {
    let a = run_shard(
        &noisy(14, 1e-3),
        &Variant::Nominal,
        Shard::new(1, 2).unwrap(),
        &|_| {},
    )
    .unwrap();
    let b = run_shard(
        &noisy(14, 2e-3),
        &Variant::Nominal,
        Shard::new(2, 2).unwrap(),
        &|_| {},
    )
    .unwrap();
    match merge(vec![a.clone(), b]) {
        Err(MergeError::Mismatch { what, .. }) => assert_eq!(what, "config.sensing"),
        other => panic!("expected a mismatch, got {other:?}"),
    }
    let exact = Config {
        sensing: None,
        ..noisy(14, 1e-3)
    };
    let c = run_shard(
        &exact,
        &Variant::Nominal,
        Shard::new(2, 2).unwrap(),
        &|_| {},
    )
    .unwrap();
    let err = merge(vec![a, c]).unwrap_err();
    assert!(
        matches!(&err, MergeError::Mismatch { what, .. } if what == "config.sensing"),
        "{err:?}"
    );
}

#[test]
fn bad_sensing_is_an_invalid_config_naming_the_field() {
    let with = |f: &dyn Fn(&mut SensingConfig)| {
        let mut cfg = noisy(4, 1e-3);
        if let Some(s) = cfg.sensing.as_mut() {
            f(s);
        }
        cfg.validate()
    };
    assert_eq!(with(&|_| {}), Ok(()));
    for (field, f) in [
        (
            "sensing.noise_pos",
            &(|s: &mut SensingConfig| s.noise_pos = -0.1) as &dyn Fn(&mut _),
        ),
        ("sensing.noise_ang", &|s: &mut SensingConfig| {
            s.noise_ang = f64::NAN
        }),
        ("sensing.rate", &|s: &mut SensingConfig| s.rate = 0.0),
        ("sensing.rate", &|s: &mut SensingConfig| s.rate = 1e7),
        // 200 periods at 100 Hz are the whole 2 s horizon.
        ("sensing.delay", &|s: &mut SensingConfig| s.delay = 200),
    ] {
        match with(f) {
            Err(CertifyError::InvalidConfig { field: got, .. }) => assert_eq!(got, field),
            other => panic!("{field}: expected InvalidConfig, got {other:?}"),
        }
    }
    // The run refuses it before any work.
    let mut cfg = noisy(4, 1e-3);
    cfg.sensing.as_mut().unwrap().delay = 500;
    assert!(run(&cfg, &|_| {}).is_err());
}
