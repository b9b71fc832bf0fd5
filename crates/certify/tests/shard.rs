//! Sharded certification (issue 13, item 5): the merge of the shards is
//! the single run, and shards that do not make one run are typed errors.

use std::path::PathBuf;

use nh3d_certify::{
    merge, read_partials, run, run_shard, run_variant, Bounds, Config, MergeError, Partial, Shard,
    Variant,
};

fn small(samples: usize) -> Config {
    Config {
        samples,
        seed: 5,
        t_end: 5.0,
        max_steps: 20_000,
        ..Config::default()
    }
}

fn shards(cfg: &Config, variant: &Variant, count: usize) -> Vec<Partial> {
    (1..=count)
        .map(|k| run_shard(cfg, variant, Shard::new(k, count).unwrap(), &|_| {}).unwrap())
        .collect()
}

fn summary_json(c: &nh3d_certify::Certification) -> Vec<u8> {
    serde_json::to_vec_pretty(&c.summary).unwrap()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("nh3d-shard-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// The merge of 3 shards, each written to disk and read back, is the single
/// run to the byte; a partial result with one value changed is not.
#[test]
fn merge_of_shards_through_files_is_the_single_run() {
    let cfg = small(70);
    let single = run(&cfg, &|_| {}).unwrap();
    let dir = temp_dir("files");
    for p in shards(&cfg, &Variant::Nominal, 3) {
        let path = p.write(&dir).unwrap();
        assert_eq!(
            path,
            dir.join(format!("shard-{}-of-3.cbor", p.shard.index()))
        );
    }
    let parts = read_partials(std::slice::from_ref(&dir)).unwrap();
    assert_eq!(parts.len(), 3);
    // The records hold -inf (no box: max input excess) and survive the file.
    assert!(parts[0].records[0].max_input_excess == f64::NEG_INFINITY);
    let mut tampered = parts.clone();
    let merged = merge(parts).unwrap();
    assert_eq!(summary_json(&merged), summary_json(&single));
    assert_eq!(merged.summary, single.summary);
    assert_eq!(merged.timing.shards.len(), 3);
    assert_eq!(merged.summary.tolerance_study.cases.len(), 10);
    // Companion: a changed value in one shard shows in the merged summary.
    tampered[1].records[0].final_ratio *= 2.0;
    assert_ne!(
        summary_json(&merge(tampered).unwrap()),
        summary_json(&single)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A bounded variant (sampled-data, saturated) merges to its single run too.
#[test]
fn merge_of_bounded_variant_shards_is_the_single_run() {
    // 100 Hz and 8 samples: the far starts of a bounded variant run for
    // up to ~10^4 s (`bounded_horizon`), which is costly at 1 kHz.
    let cfg = Config {
        rtol: 1e-6,
        control_rate: Some(100.0),
        ..small(8)
    };
    let sat = Variant::saturated(Bounds::DEFAULT, None).unwrap();
    let single = run_variant(&cfg, &sat, &|_| {}).unwrap();
    let merged = merge(shards(&cfg, &sat, 2)).unwrap();
    assert_eq!(summary_json(&merged), summary_json(&single));
}

#[test]
fn overlapping_shards_are_refused() {
    let cfg = small(8);
    let mut parts = shards(&cfg, &Variant::Nominal, 2);
    parts.push(parts[1].clone());
    match merge(parts) {
        Err(MergeError::Overlap { shard, .. }) => assert_eq!(shard, Shard::new(2, 2).unwrap()),
        other => panic!("expected an overlap, got {other:?}"),
    }
}

#[test]
fn missing_shards_are_refused() {
    let cfg = small(8);
    let mut parts = shards(&cfg, &Variant::Nominal, 4);
    parts.remove(2);
    parts.remove(0);
    let err = merge(parts).unwrap_err();
    assert_eq!(
        err,
        MergeError::Missing {
            count: 4,
            missing: vec![1, 3]
        }
    );
    assert!(err.to_string().contains("1/4, 3/4"), "{err}");
}

#[test]
fn shards_of_different_configurations_are_refused() {
    let a = run_shard(
        &small(8),
        &Variant::Nominal,
        Shard::new(1, 2).unwrap(),
        &|_| {},
    )
    .unwrap();
    let b = run_shard(
        &Config {
            seed: 6,
            ..small(8)
        },
        &Variant::Nominal,
        Shard::new(2, 2).unwrap(),
        &|_| {},
    )
    .unwrap();
    match merge(vec![a.clone(), b]) {
        Err(MergeError::Mismatch {
            what,
            first_value,
            second_value,
            ..
        }) => assert_eq!(
            (what.as_str(), &*first_value, &*second_value),
            ("config.seed", "5", "6")
        ),
        other => panic!("expected a mismatch, got {other:?}"),
    }
    // Another variant, or another shard count, is a mismatch too.
    let clipped = Variant::Clipped {
        bounds: Bounds::DEFAULT,
    };
    let c = run_shard(&small(8), &clipped, Shard::new(2, 2).unwrap(), &|_| {}).unwrap();
    let err = merge(vec![a.clone(), c]).unwrap_err();
    assert!(
        matches!(&err, MergeError::Mismatch { what, .. } if what == "variant.name"),
        "{err:?}"
    );
    let d = run_shard(
        &small(8),
        &Variant::Nominal,
        Shard::new(2, 3).unwrap(),
        &|_| {},
    )
    .unwrap();
    let err = merge(vec![a, d]).unwrap_err();
    assert!(
        matches!(&err, MergeError::Mismatch { what, .. } if what == "the shard count"),
        "{err:?}"
    );
}

#[test]
fn altered_or_foreign_partials_are_refused() {
    let cfg = small(8);
    let mut parts = shards(&cfg, &Variant::Nominal, 2);
    parts[0].records.pop();
    assert_eq!(merge(parts).unwrap_err().kind(), "inconsistent");
    let dir = temp_dir("foreign");
    std::fs::create_dir_all(&dir).unwrap();
    let junk = dir.join("shard-1-of-1.cbor");
    std::fs::write(&junk, b"{\"not\": \"cbor\"}").unwrap();
    assert_eq!(read_partials(&[junk]).unwrap_err().kind(), "not-a-partial");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    assert_eq!(read_partials(&[empty]).unwrap_err().kind(), "no-partial");
    assert_eq!(read_partials(&[]).unwrap_err(), MergeError::NoInput);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn more_shards_than_samples_is_a_config_error() {
    let err = run_shard(
        &small(3),
        &Variant::Nominal,
        Shard::new(1, 4).unwrap(),
        &|_| {},
    )
    .unwrap_err();
    assert!(
        matches!(
            err,
            nh3d_certify::CertifyError::InvalidConfig { field: "shard", .. }
        ),
        "{err:?}"
    );
}
