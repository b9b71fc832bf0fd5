//! One definition of where the law may overflow (issue 15 item 8): both
//! implementations refuse `|rho|, |delta|, |gamma|, |theta| > STATE_MAX` and
//! gains outside `[GAIN_MIN, GAIN_MAX]` with the same typed error, and inside
//! those limits every output of both is finite, so the two never disagree on
//! a status. Before the limits, 142 of 200,000 random states with values
//! around 1e154 got a status from one implementation and a number from the
//! other.

use nh3d_conformance::{Generated, LawImpl, Reference, State};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Every checked function of the suite, as (name, all outputs or the status).
fn outputs<L: LawImpl>(
    s: State,
    g: [f64; 5],
) -> Vec<(&'static str, Result<Vec<f64>, &'static str>)> {
    vec![
        ("law", L::law(s, g).map(|o| o.to_vec())),
        ("errors", L::errors(s, g).map(|o| o.to_vec())),
        ("lyapunov", L::lyapunov(s, g).map(|o| vec![o])),
        ("decay", L::decay(s, g).map(|o| vec![o])),
        (
            "closed_loop_field",
            L::closed_loop_field(s, g).map(|o| o.to_vec()),
        ),
    ]
}

/// Both implementations on one input: the same statuses, and every `Ok`
/// finite. Returns the number of `Ok` results.
fn check_agree(s: State, g: [f64; 5]) -> usize {
    let gen = outputs::<Generated>(s, g);
    let reference = outputs::<Reference>(s, g);
    let mut ok = 0;
    for ((name, a), (_, b)) in gen.iter().zip(&reference) {
        assert_eq!(
            a.as_ref().err(),
            b.as_ref().err(),
            "{name}: status differs at {s:?}, gains {g:?}"
        );
        if let Ok(v) = a {
            assert!(
                v.iter().all(|x| x.is_finite()),
                "{name}: generated {v:?} at {s:?}, {g:?}"
            );
            ok += 1;
        }
    }
    ok
}

/// The states at the edges of the limits: every combination of the extreme
/// magnitudes and signs, with zeta at 0 and next to the barrier.
fn corner_states() -> Vec<State> {
    let m = nh3d_generated::STATE_MAX;
    let near_barrier = (nh3d_generated::COS_ZETA_MIN * 1.5).acos();
    let mut out = Vec::new();
    for rho in [0.0, 1e-300, 1.0, m] {
        for delta in [-m, 0.0, 1e-12, m] {
            for gamma in [-m, 0.0, m] {
                for zeta in [0.0, near_barrier, -near_barrier] {
                    for theta in [-m, 1e-300, m] {
                        out.push([rho, delta, gamma, zeta, theta]);
                    }
                }
            }
        }
    }
    out
}

fn corner_gains() -> Vec<[f64; 5]> {
    let (lo, hi) = (nh3d_generated::GAIN_MIN, nh3d_generated::GAIN_MAX);
    (0..32u32)
        .map(|bits| std::array::from_fn(|i| if bits >> i & 1 == 1 { hi } else { lo }))
        .collect()
}

#[test]
fn the_limits_are_one_definition() {
    assert_eq!(nh3d_generated::STATE_MAX, nh3d_law::STATE_MAX);
    assert_eq!(nh3d_generated::GAIN_MIN, nh3d_law::GAIN_MIN);
    assert_eq!(nh3d_generated::GAIN_MAX, nh3d_law::GAIN_MAX);
}

#[test]
fn range_limits_keep_every_output_finite() {
    // The corners: all 2^5 gain extremes on every extreme state.
    let mut ok = 0;
    for s in corner_states() {
        for g in corner_gains() {
            ok += check_agree(s, g);
        }
    }
    assert!(ok > 10_000, "{ok} Ok results at the corners");
    // Random states and gains with log-uniform magnitudes up to the limits,
    // zeta uniform or with cos(zeta) log-uniform down to COS_ZETA_MIN.
    let mut r = ChaCha8Rng::seed_from_u64(15_008);
    let lmax = nh3d_generated::STATE_MAX.log10();
    let lgain = nh3d_generated::GAIN_MAX.log10();
    let mut ok = 0;
    for _ in 0..100_000 {
        let mag = |r: &mut ChaCha8Rng| {
            let x = 10f64.powf(r.random_range(-20.0..=lmax));
            if r.random_range(0..2) == 0 {
                -x
            } else {
                x
            }
        };
        let zeta = if r.random_range(0..3) == 0 {
            let c = 10f64.powf(r.random_range(-11.99..0.0));
            if r.random_range(0..2) == 0 {
                c.acos()
            } else {
                -c.acos()
            }
        } else {
            r.random_range(-1.5..1.5)
        };
        let s = [
            mag(&mut r).abs(),
            mag(&mut r),
            mag(&mut r),
            zeta,
            mag(&mut r),
        ];
        let g = std::array::from_fn(|_| 10f64.powf(r.random_range(-lgain..=lgain)));
        ok += check_agree(s, g);
    }
    assert!(ok > 400_000, "{ok} Ok results of 500,000");
}

/// The companion: just outside the limits both refuse with the same typed
/// error (the state first, then the gains), and without the limits the
/// implementations would disagree: at values near 1e154 they overflow at
/// different places.
#[test]
fn outside_the_limits_both_refuse_alike() {
    let m = nh3d_generated::STATE_MAX;
    let beyond = m * (1.0 + 1e-15);
    let inside: State = [1.0, 0.3, -0.2, 0.4, 0.1];
    for field in [0, 1, 2, 4] {
        for sign in [1.0, -1.0] {
            if field == 0 && sign < 0.0 {
                continue; // a negative rho is NegativeRange
            }
            let mut s = inside;
            s[field] = sign * beyond;
            for (name, res) in outputs::<Generated>(s, [1.0; 5]) {
                assert_eq!(res.err(), Some("out-of-range"), "{name} at {s:?}");
            }
            check_agree(s, [1.0; 5]);
        }
    }
    for g in [
        [nh3d_generated::GAIN_MAX * 1.01, 1.0, 1.0, 1.0, 1.0],
        [1.0, 1.0, 1.0, 1.0, nh3d_generated::GAIN_MIN * 0.99],
    ] {
        assert_eq!(Generated::law(inside, g).err(), Some("invalid-gain"));
        check_agree(inside, g);
    }
    // What the limits prevent: a state within f64 but beyond them overflows
    // somewhere, and not in the same output for both implementations.
    let far: State = [3.158_349_640_655_413_7e154, 0.4539, -1.0977, 0.4228, 2.2924];
    let g = [9.3e-3, 2.44e-3, 0.28, 6.6, 0.37];
    assert_eq!(Generated::law(far, g).err(), Some("out-of-range"));
    assert_eq!(Reference::law(far, g).err(), Some("out-of-range"));
}
