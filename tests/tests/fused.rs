//! The fused functions `filter_terms` and `law_and_filter_terms` against the
//! separate `law`, `lyapunov` and `input_row` they fuse.
//!
//! The derivation builds a fused function by merging the IR of its parts
//! (identical subexpressions become one binding, nothing is regrouped), so
//! every fused output is the same sequence of floating-point operations as the
//! separate function's and must be bit-identical to it: the comparison below is
//! exact (`f64::to_bits`), not a tolerance. P8 separately proves each fused
//! output equal to its source expression.

use nh3d_conformance::*;
use nh3d_generated as g;

/// `[v, q, r_tilde, r]`, `V`, `[a_v, a_q, a_r_tilde]`.
type Terms = ([f64; 4], f64, [f64; 3]);

fn separate(s: &g::Spherical, k: &g::Gains) -> Result<Terms, g::LawError> {
    let u = g::law(s, k)?;
    let v = g::lyapunov(s, k)?;
    let a = g::input_row(s, k)?;
    Ok(([u.v, u.q, u.r_tilde, u.r], v, a))
}

fn fused(s: &g::Spherical, k: &g::Gains) -> Result<Terms, g::LawError> {
    let t = g::law_and_filter_terms(s, k)?;
    let u = t.inputs;
    Ok(([u.v, u.q, u.r_tilde, u.r], t.lyapunov, t.input_row))
}

fn bits(t: &Terms) -> [u64; 8] {
    let (u, v, a) = t;
    [u[0], u[1], u[2], u[3], *v, a[0], a[1], a[2]].map(f64::to_bits)
}

/// Largest relative difference over the 8 outputs (0 when bit-identical), for
/// the report.
fn max_rel(a: &Terms, b: &Terms) -> f64 {
    let flat = |t: &Terms| [t.0[0], t.0[1], t.0[2], t.0[3], t.1, t.2[0], t.2[1], t.2[2]];
    flat(a)
        .iter()
        .zip(flat(b))
        .map(|(x, y)| {
            if x.to_bits() == y.to_bits() {
                0.0
            } else {
                (x - y).abs() / y.abs().max(f64::MIN_POSITIVE)
            }
        })
        .fold(0.0, f64::max)
}

#[test]
fn fused_functions_are_bit_identical_to_the_separate_ones() {
    let n = 500_000;
    let (mut compared, mut refused, mut identical) = (0usize, 0usize, 0usize);
    let mut worst = (0.0f64, None);
    for (kind, s, k) in sample(n, 0x5eed_0f05) {
        let st = g::Spherical::from_array(s);
        let gains = g::Gains::new(k[0], k[1], k[2], k[3], k[4]).unwrap();
        let (sep, fus) = (separate(&st, &gains), fused(&st, &gains));
        // filter_terms against lyapunov + input_row, and against the fused
        // function's own filter terms.
        let ft = g::filter_terms(&st, &gains);
        let sep_ft = g::lyapunov(&st, &gains).and_then(|v| Ok((v, g::input_row(&st, &gains)?)));
        match (&ft, &sep_ft) {
            (Ok(t), Ok((v, a))) => {
                assert_eq!(t.lyapunov.to_bits(), v.to_bits(), "V at {s:?} {k:?}");
                assert_eq!(
                    t.input_row.map(f64::to_bits),
                    a.map(f64::to_bits),
                    "a at {s:?} {k:?}"
                );
            }
            (Err(x), Err(y)) => assert_eq!(x, y, "filter_terms: different errors at {s:?}"),
            (a, b) => panic!("filter_terms {a:?} vs separate {b:?} at {s:?} {k:?}"),
        }
        match (sep, fus) {
            (Ok(a), Ok(b)) => {
                compared += 1;
                if bits(&a) == bits(&b) {
                    identical += 1;
                }
                let d = max_rel(&b, &a);
                if d > worst.0 {
                    worst = (d, Some((kind, s, k)));
                }
            }
            (Err(x), Err(y)) => {
                refused += 1;
                assert_eq!(x, y, "different errors at {s:?}");
            }
            (a, b) => panic!("separate {a:?} vs fused {b:?} at {s:?} {k:?}"),
        }
    }
    println!(
        "law_and_filter_terms vs law + lyapunov + input_row: {compared} of {n} states compared \
         ({refused} refused by both, mostly rho = 0), {identical} bit-identical in all 8 outputs; \
         worst relative difference {:.3e} at {:?}",
        worst.0, worst.1
    );
    assert!(compared > n * 9 / 10);
    assert_eq!(
        identical, compared,
        "worst {:.3e} at {:?}",
        worst.0, worst.1
    );
}

#[test]
fn fused_functions_refuse_what_the_separate_ones_refuse() {
    let k = g::Gains::PAPER;
    // rho = 0: the law is fine there but a_v = 1/rho is not.
    let at_target = g::Spherical::from_array([0.0, 0.5, 0.2, 0.3, 0.1]);
    assert!(g::law(&at_target, &k).is_ok());
    let e = g::law_and_filter_terms(&at_target, &k).unwrap_err();
    assert_eq!(e, g::LawError::NonFiniteOutput { output: "a_v" });
    assert_eq!(g::filter_terms(&at_target, &k).unwrap_err(), e);
    assert_eq!(g::input_row(&at_target, &k).unwrap_err(), e);
    for bad in [
        [f64::NAN, 0.5, 0.2, 0.3, 0.1],
        [1.0, 0.5, f64::INFINITY, 0.3, 0.1],
        [-1.0, 0.5, 0.2, 0.3, 0.1],
        [1.0, 0.5, 0.2, core::f64::consts::FRAC_PI_2, 0.1],
        [1e200, 1e200, 0.2, 0.3, 0.1],
    ] {
        let s = g::Spherical::from_array(bad);
        assert_eq!(fused(&s, &k), separate(&s, &k), "{bad:?}");
        assert!(fused(&s, &k).is_err(), "{bad:?}");
        let want = g::lyapunov(&s, &k)
            .and_then(|_| g::input_row(&s, &k))
            .unwrap_err();
        assert_eq!(g::filter_terms(&s, &k).unwrap_err(), want, "{bad:?}");
    }
    let bad_gain = g::Gains { k3: 0.0, ..k };
    let s = g::Spherical::from_array([1.0, 0.5, 0.2, 0.3, 0.1]);
    let want = g::LawError::InvalidGain {
        name: "k3",
        value: 0.0,
    };
    assert_eq!(g::law_and_filter_terms(&s, &bad_gain).unwrap_err(), want);
    assert_eq!(g::filter_terms(&s, &bad_gain).unwrap_err(), want);
}

#[test]
fn the_fused_comparison_detects_a_one_ulp_difference() {
    // Companion of the bit-identity test: one output off by one ulp, in each
    // of the 8 positions, must fail the comparison it uses.
    let s = g::Spherical::from_array([1.3, 0.4, -0.7, 0.3, 0.2]);
    let k = g::Gains::PAPER;
    let a = separate(&s, &k).unwrap();
    let b = fused(&s, &k).unwrap();
    assert_eq!(bits(&a), bits(&b));
    let next_up = |x: f64| f64::from_bits(x.to_bits() + 1);
    for i in 0..8 {
        let mut w = b;
        match i {
            0..4 => w.0[i] = next_up(w.0[i]),
            4 => w.1 = next_up(w.1),
            _ => w.2[i - 5] = next_up(w.2[i - 5]),
        }
        assert_ne!(bits(&a), bits(&w), "output {i}");
        assert!(max_rel(&w, &a) > 0.0, "output {i}");
    }
}
