//! The fused functions `filter_terms` and `law_and_filter_terms` against the
//! separate `law`, `lyapunov` and `input_row` they fuse.
//!
//! The derivation builds a fused function by merging the IR of its parts:
//! identical subexpressions become one binding, and subexpressions of the
//! later parts that are equal to an earlier one only in value (the same
//! arctangent in another algebraic form) are replaced by it when the equality
//! is proved exactly (the `merges` of the fused functions in
//! `generated/ir.json`, re-proved in P8). So:
//!
//! * the law's outputs `v, q, r_tilde, r` of `law_and_filter_terms` (the
//!   first part, never rewritten) are the same floating-point operations as
//!   `law` and are compared bit for bit (`f64::to_bits`); so is `V` of
//!   `filter_terms` (there `lyapunov` is the first part);
//! * `V` of `law_and_filter_terms` and the input rows of both are the same
//!   mathematics (P8) evaluated through the law's bindings (the law's
//!   `atan(eta)`, `atan(k2 delta cos zeta)`, square roots and products), so
//!   they differ from `lyapunov` / `input_row` in the last bits: they are held
//!   to a measured tolerance, below.

use nh3d_conformance::*;
use nh3d_generated as g;

/// `[v, q, r_tilde, r]`, `V`, `[a_v, a_q, a_r_tilde]`.
type Terms = ([f64; 4], f64, [f64; 3]);

/// Bound on the difference of a rewritten fused output from the separate
/// function's: for `V` the relative difference, for the input row the
/// normwise difference relative to the size of its terms (see `row_scale`),
/// both divided by max(1, tan^2 zeta), the conditioning the conformance suite
/// uses for the law near the barrier.
///
/// Measured (`fused_outputs_match_the_separate_functions`: the 500,000 seeded
/// states of `sample` with seed 0x5eed_0f05, release build, x86-64 Linux):
/// worst 4.1e-16 for V and 2.0e-15 for the input row of
/// `law_and_filter_terms`, 9.0e-16 for the input row of `filter_terms` (its V
/// is bit-identical). Over 4,000,000 states of seed 0x5eed_0f06 the worst
/// were 5.5e-16 and 2.5e-15. The bound is set a little above that.
const FUSED_TOL: f64 = 4e-15;

/// The size of the terms of the input row: `a_i = sum_j dV/dTheta_j f_j(Theta,
/// e_i)` (eq:spheric_3d_sys with a unit input), so `sum_j |dV/dTheta_j|
/// |f_j(Theta, e_i)|` is the scale any f64 evaluation of `a_i` is accurate to
/// (its condition). At small rho the 1/rho terms of `a_v` can cancel to a
/// value many orders smaller (a_v = -34 from terms of 1e5 at rho = 5e-6), and
/// there two evaluations of the same a_v differ relative to a_v by far more
/// than eps (3e-11 at that state, where the separate `input_row` itself is
/// 6e-12 off the 50-digit value): the plain relative difference is reported,
/// not bounded. Returns the largest scale over the three entries.
fn row_scale(s: &g::Spherical, k: &g::Gains) -> f64 {
    let grad = g::lyapunov_gradient(s, k).expect("gradient where input_row is finite");
    (0..3)
        .map(|i| {
            let mut u = [0.0; 3];
            u[i] = 1.0;
            let f = g::open_loop_field(s, u).expect("field where input_row is finite");
            grad.iter().zip(f).map(|(d, x)| (d * x).abs()).sum::<f64>()
        })
        .fold(0.0, f64::max)
}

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

/// `filter_terms` in the same shape (law outputs zero).
fn fused_filter(s: &g::Spherical, k: &g::Gains) -> Result<Terms, g::LawError> {
    let t = g::filter_terms(s, k)?;
    Ok(([0.0; 4], t.lyapunov, t.input_row))
}

/// The comparison the tests below make: `None` if the law outputs (when
/// `law` is set) are not bit-identical, else the conditioned differences of
/// `V` and of the input row (`FUSED_TOL`); `scale` is `row_scale` at the state.
fn compare(got: &Terms, want: &Terms, zeta: f64, scale: f64, law: bool) -> Option<(f64, f64)> {
    if law && got.0.map(f64::to_bits) != want.0.map(f64::to_bits) {
        return None;
    }
    let cond = zeta.tan().powi(2).max(1.0);
    let da = got
        .2
        .iter()
        .zip(want.2)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    Some((normwise_rel(&[got.1], &[want.1]) / cond, da / scale / cond))
}

type At = Option<(Kind, State, GainVec)>;

#[derive(Default)]
struct Worst {
    v: (f64, At),
    a: (f64, At),
    /// Plain normwise relative difference of the input row (reported only).
    a_plain: (f64, At),
    v_bit_identical: usize,
    a_bit_identical: usize,
}

impl Worst {
    fn add(
        &mut self,
        got: &Terms,
        want: &Terms,
        scale: f64,
        at: (Kind, State, GainVec),
        law: bool,
    ) {
        let (dv, da) = compare(got, want, at.1[3], scale, law)
            .unwrap_or_else(|| panic!("law outputs not bit-identical at {at:?}"));
        if got.1.to_bits() == want.1.to_bits() {
            self.v_bit_identical += 1;
        }
        if got.2.map(f64::to_bits) == want.2.map(f64::to_bits) {
            self.a_bit_identical += 1;
        }
        let plain = normwise_rel(&got.2, &want.2);
        for (w, d) in [
            (&mut self.v, dv),
            (&mut self.a, da),
            (&mut self.a_plain, plain),
        ] {
            if d > w.0 || d.is_nan() {
                *w = (d, Some(at));
            }
        }
    }
}

#[test]
fn fused_outputs_match_the_separate_functions() {
    let n = 500_000;
    let (mut compared, mut refused) = (0usize, 0usize);
    let (mut terms, mut filter) = (Worst::default(), Worst::default());
    for (kind, s, k) in sample(n, 0x5eed_0f05) {
        let st = g::Spherical::from_array(s);
        let gains = g::Gains::new(k[0], k[1], k[2], k[3], k[4]).unwrap();
        let sep = separate(&st, &gains);
        // filter_terms against lyapunov + input_row (its V is lyapunov's, bit
        // for bit: lyapunov is its first part).
        let sep_ft =
            g::lyapunov(&st, &gains).and_then(|v| Ok(([0.0; 4], v, g::input_row(&st, &gains)?)));
        match (fused_filter(&st, &gains), &sep_ft) {
            (Ok(t), Ok(want)) => {
                assert_eq!(t.1.to_bits(), want.1.to_bits(), "V at {s:?} {k:?}");
                filter.add(&t, want, row_scale(&st, &gains), (kind, s, k), false);
            }
            (Err(x), Err(y)) => assert_eq!(&x, y, "filter_terms: different errors at {s:?}"),
            (a, b) => panic!("filter_terms {a:?} vs separate {b:?} at {s:?} {k:?}"),
        }
        match (fused(&st, &gains), sep) {
            (Ok(t), Ok(want)) => {
                compared += 1;
                terms.add(&t, &want, row_scale(&st, &gains), (kind, s, k), true);
            }
            (Err(x), Err(y)) => {
                refused += 1;
                assert_eq!(x, y, "different errors at {s:?}");
            }
            (a, b) => panic!("separate {b:?} vs fused {a:?} at {s:?} {k:?}"),
        }
    }
    println!(
        "law_and_filter_terms vs law + lyapunov + input_row: {compared} of {n} states compared \
         ({refused} refused by both, mostly rho = 0); v, q, r_tilde, r bit-identical in all"
    );
    for (name, w) in [("law_and_filter_terms", &terms), ("filter_terms", &filter)] {
        println!(
            "  {name}: V bit-identical in {}, a in {}; worst difference / max(1, tan^2 zeta): \
             V (relative) {:.3e} at {:?}, a (relative to row_scale) {:.3e} at {:?}; \
             a, plain normwise relative (not bounded): {:.3e} at {:?}",
            w.v_bit_identical,
            w.a_bit_identical,
            w.v.0,
            w.v.1,
            w.a.0,
            w.a.1,
            w.a_plain.0,
            w.a_plain.1
        );
    }
    assert!(compared > n * 9 / 10);
    for w in [&terms, &filter] {
        assert!(w.v.0 <= FUSED_TOL, "V: {:.3e} at {:?}", w.v.0, w.v.1);
        assert!(w.a.0 <= FUSED_TOL, "a: {:.3e} at {:?}", w.a.0, w.a.1);
    }
}

#[test]
fn fused_lyapunov_matches_the_golden_vectors() {
    // The 50-digit V of tests/data/golden_law.csv (the golden data has no
    // input-row columns): the rewritten V of law_and_filter_terms, and the V
    // of filter_terms, are held to the conformance suite's 1e-13.
    let rows = golden();
    assert!(rows.len() >= 2000);
    let (mut w_terms, mut w_filter, mut w_sep) = (0.0f64, 0.0f64, 0.0f64);
    for row in &rows {
        let st = g::Spherical::from_array(row.state);
        let [k1, k2, k3, k4, k5] = row.gains;
        let gains = g::Gains::new(k1, k2, k3, k4, k5).unwrap();
        let want = [row.v_lyap];
        if let Ok(t) = fused(&st, &gains) {
            w_terms = w_terms.max(normwise_rel(&[t.1], &want));
        } else {
            // rho = 0: a_v is not finite, V is still checked through lyapunov.
            assert_eq!(row.state[0], 0.0, "{:?}", row.state);
        }
        if let Ok(t) = fused_filter(&st, &gains) {
            w_filter = w_filter.max(normwise_rel(&[t.1], &want));
        }
        w_sep = w_sep.max(normwise_rel(&[g::lyapunov(&st, &gains).unwrap()], &want));
    }
    println!(
        "V vs 50-digit reference ({} states): law_and_filter_terms {w_terms:.3e}, \
         filter_terms {w_filter:.3e}, lyapunov {w_sep:.3e}",
        rows.len()
    );
    assert!(w_terms <= 1e-13 && w_filter <= 1e-13 && w_sep <= 1e-13);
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
fn the_fused_comparison_detects_a_wrong_value() {
    // Companion of the tests above: a law output off by one ulp fails the
    // bit-identity; V, or one input-row entry, off by 1e-14 relative to its
    // scale (a few tens of ulp, far inside the golden tolerance 1e-13) fails
    // FUSED_TOL; and so does filter_terms' input row.
    let s = g::Spherical::from_array([1.3, 0.4, -0.7, 0.3, 0.2]);
    let zeta = s.zeta;
    let k = g::Gains::PAPER;
    let want = separate(&s, &k).unwrap();
    let got = fused(&s, &k).unwrap();
    let scale = row_scale(&s, &k);
    let (dv, da) = compare(&got, &want, zeta, scale, true).unwrap();
    assert!(dv <= FUSED_TOL && da <= FUSED_TOL);
    let next_up = |x: f64| f64::from_bits(x.to_bits() + 1);
    for i in 0..4 {
        let mut w = got;
        w.0[i] = next_up(w.0[i]);
        assert_eq!(
            compare(&w, &want, zeta, scale, true),
            None,
            "law output {i}"
        );
    }
    let mut w = got;
    w.1 *= 1.0 + 1e-14;
    assert!(
        compare(&w, &want, zeta, scale, true).unwrap().0 > FUSED_TOL,
        "V"
    );
    let filter = fused_filter(&s, &k).unwrap();
    for i in 0..3 {
        let mut w = got;
        w.2[i] += 1e-14 * scale;
        assert!(
            compare(&w, &want, zeta, scale, true).unwrap().1 > FUSED_TOL,
            "a[{i}]"
        );
        let mut w = filter;
        w.2[i] -= 1e-14 * scale;
        assert!(
            compare(&w, &want, zeta, scale, false).unwrap().1 > FUSED_TOL,
            "filter a[{i}]"
        );
    }
    // The measure is relative to the terms, not to a itself, so it must not
    // be so loose that a wrong sign of a small entry passes: a_r_tilde = -e1.
    let mut w = got;
    w.2[2] = -w.2[2];
    assert!(compare(&w, &want, zeta, scale, true).unwrap().1 > FUSED_TOL);
}

/// The fused functions' `cos_theta` is the library cosine the generated crate
/// calls (`primitives::cos`, the `libm` crate's), bit for bit (the safety
/// filter bounds `|r~ cos theta|` with it instead of computing it again); the
/// same check refuses the cosine of a pitch one ulp off.
#[test]
fn fused_cos_theta_is_the_library_cosine() {
    let mut checked = 0;
    for (_, s, k) in sample(20_000, 0x5eed_0c05) {
        let st = g::Spherical::from_array(s);
        let gains = g::Gains::new(k[0], k[1], k[2], k[3], k[4]).unwrap();
        let want = g::primitives::cos(st.theta).to_bits();
        if let Ok(t) = g::filter_terms(&st, &gains) {
            assert_eq!(t.cos_theta.to_bits(), want, "filter_terms at {s:?}");
            checked += 1;
        }
        if let Ok(t) = g::law_and_filter_terms(&st, &gains) {
            assert_eq!(t.cos_theta.to_bits(), want, "law_and_filter_terms at {s:?}");
            let off = g::primitives::cos(f64::from_bits(st.theta.to_bits() + 1)).to_bits();
            // Companion: a pitch one ulp off changes the cosine at most states.
            checked += usize::from(off != t.cos_theta.to_bits());
        }
    }
    assert!(checked > 20_000, "{checked}");
}
