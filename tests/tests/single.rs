//! The single-precision law (`nh3d_generated::single`): no `Ok` answer
//! anywhere in the test sets exceeds `ERROR_BOUND`, a region set too wide is
//! caught, the reference it is measured against is trusted by measurement,
//! and outside the region the answer is the typed error.

use nh3d_conformance::single::{
    checked, checked_in, dense_sweep, error, floor, reference, tally, test_sets, to_f32, SweepKind,
    REFERENCE_MARGIN,
};
use nh3d_conformance::{golden, GainVec, State};
use nh3d_generated::single::{self, F32Region, ERROR_BOUND, REGION};

#[test]
fn no_f32_answer_in_the_test_sets_exceeds_the_bound() {
    let mut total_ok = 0;
    for (name, points) in test_sets() {
        let t = tally(&points, checked);
        println!(
            "{name}: {} points, {} inside (Ok), {} outside the f32 region, {} other errors; worst error {:.3e} at {:?}",
            points.len(),
            t.ok,
            t.outside_region,
            t.other_errors,
            t.worst,
            t.worst_at
        );
        assert!(
            t.worst <= ERROR_BOUND,
            "{name}: f32 error {:.3e} > {ERROR_BOUND:e} at {:?}",
            t.worst,
            t.worst_at
        );
        // The test must not pass by refusing: each set has answers inside.
        assert!(
            t.ok * 10 >= points.len(),
            "{name}: only {} of {} inside",
            t.ok,
            points.len()
        );
        total_ok += t.ok;
    }
    assert!(total_ok > 500_000, "{total_ok} answers measured");
}

/// Companion: the same harness with the region widened to `|tan zeta| <=
/// 1e4` (the other bounds unchanged) finds answers beyond the bound, so the
/// bound test is not vacuous and `REGION.zeta_max` is not set by luck.
#[test]
fn a_region_set_too_wide_is_caught() {
    let wide = F32Region {
        zeta_max: 1e4f32.atan(),
        ..REGION
    };
    let sweep: Vec<(State, GainVec)> = dense_sweep(600_000, 0x5eed_5f32)
        .into_iter()
        .filter(|(k, _, _)| *k == SweepKind::TowardBarrier)
        .map(|(_, s, g)| (s, g))
        .collect();
    let t = tally(&sweep, |s, g| checked_in(&wide, s, g));
    println!(
        "|tan zeta| <= 1e4: worst {:.3e} at {:?}",
        t.worst, t.worst_at
    );
    assert!(t.worst > ERROR_BOUND, "worst {:.3e}", t.worst);
    // And `checked_in` with the shipped region answers exactly where the
    // checked law does, with the same numbers (it skips only the checks
    // before the region's, which refuse states outside D).
    let mut answered = 0;
    for &(s, g) in sweep.iter().take(20_000) {
        let (s, g) = to_f32(s, g);
        match (checked(s, g), checked_in(&REGION, s, g)) {
            (Ok(a), Ok(b)) => {
                assert_eq!(a, b);
                answered += 1;
            }
            (Err(_), Err(_)) => {}
            (a, b) => panic!("checked {a:?} vs checked_in {b:?} at {s:?}"),
        }
    }
    assert!(answered > 5_000, "{answered}");
}

/// The reference is the `f64` law at the `f32` inputs. Inside the region its
/// own error against the 50-digit vectors (same error measure) is at least
/// `REFERENCE_MARGIN` below the f32 bound, so it cannot hide an f32 error of
/// the size the bound is about.
#[test]
fn the_f64_reference_is_far_more_accurate_than_the_bound_inside_the_region() {
    let mut inside = 0;
    let mut worst = 0.0f64;
    for row in golden() {
        let (s32, g32) = to_f32(row.state, row.gains);
        let s = single::Spherical::from_array(s32);
        let g = single::Gains::new(g32[0], g32[1], g32[2], g32[3], g32[4]).expect("gains");
        if REGION.check(&s, &g).is_err() {
            continue;
        }
        inside += 1;
        let [k1, k2, k3, k4, k5] = row.gains;
        let [rho, delta, gamma, zeta, theta] = row.state;
        let o = nh3d_generated::raw::law(rho, delta, gamma, zeta, theta, k1, k2, k3, k4, k5);
        let truth = [row.inputs[0], row.inputs[1], row.inputs[2]];
        worst = worst.max(error([o.v, o.q, o.r_tilde], truth, floor(s32, g32)));
    }
    println!("f64 law vs 50-digit vectors, {inside} golden rows inside the f32 region: worst {worst:.3e}");
    assert!(inside > 1000, "{inside}");
    assert!(worst <= ERROR_BOUND / REFERENCE_MARGIN, "{worst:.3e}");
}

/// Outside each inequality of the region the answer is
/// `OutsideF32Region` naming it; bad inputs give the f64 law's errors.
#[test]
fn outside_the_region_the_answer_is_the_typed_error() {
    let inside = single::Spherical {
        rho: 2.0,
        delta: 0.3,
        gamma: -0.2,
        zeta: 0.4,
        theta: 0.1,
    };
    let g = single::Gains::PAPER;
    assert!(single::law(&inside, &g).is_ok());
    let cases = [
        (
            "zeta",
            single::Spherical {
                zeta: 1.566,
                ..inside
            },
            g,
        ),
        (
            "zeta",
            single::Spherical {
                zeta: -1.566,
                ..inside
            },
            g,
        ),
        ("rho", single::Spherical { rho: 2e4, ..inside }, g),
        (
            "delta",
            single::Spherical {
                delta: -101.0,
                ..inside
            },
            g,
        ),
        (
            "gamma",
            single::Spherical {
                gamma: 51.0,
                ..inside
            },
            g,
        ),
        (
            "theta",
            single::Spherical {
                theta: -51.0,
                ..inside
            },
            g,
        ),
        ("k3", inside, single::Gains { k3: 2e3, ..g }),
        ("k5", inside, single::Gains { k5: 1e-4, ..g }),
    ];
    for (quantity, s, g) in cases {
        match single::law(&s, &g) {
            Err(nh3d_generated::LawError::OutsideF32Region { quantity: q, .. }) => {
                assert_eq!(q, quantity, "{s:?} {g:?}");
            }
            other => panic!("{quantity}: {other:?}"),
        }
    }
    let kind = |s: single::Spherical, g: single::Gains| single::law(&s, &g).unwrap_err().kind();
    assert_eq!(
        kind(
            single::Spherical {
                zeta: 1.6,
                ..inside
            },
            g
        ),
        "outside-domain"
    );
    assert_eq!(
        kind(
            single::Spherical {
                rho: -1.0,
                ..inside
            },
            g
        ),
        "negative-range"
    );
    assert_eq!(
        kind(
            single::Spherical {
                theta: f32::NAN,
                ..inside
            },
            g
        ),
        "non-finite"
    );
    assert_eq!(kind(inside, single::Gains { k1: 0.0, ..g }), "invalid-gain");
    let e = single::law(
        &single::Spherical {
            zeta: 1.566,
            ..inside
        },
        &g,
    )
    .unwrap_err();
    assert_eq!(e.kind(), "outside-f32-region");
    assert!(e.to_string().contains("f32"), "{e}");
}

/// The f32 law agrees with the f64 law on the paper's own example state.
#[test]
fn the_f32_law_is_the_f64_law_rounded() {
    let s = [2.0f32, 0.3, -0.2, 0.4, 0.1];
    let g = [0.6f32, 0.5, 0.25, 1.0, 0.5];
    let u = checked(s, g).expect("inside");
    let r = reference(s, g);
    assert!(error(u, r, floor(s, g)) < 1e-5, "{u:?} vs {r:?}");
}
