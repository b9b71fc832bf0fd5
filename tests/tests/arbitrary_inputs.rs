//! No input panics or yields a non-finite output (both implementations).

use nh3d_conformance::*;
use proptest::prelude::*;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<u64>().prop_map(f64::from_bits),
        prop::sample::select(vec![
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            1e300,
            f64::MIN_POSITIVE,
            f64::MAX,
            f64::NAN,
            f64::INFINITY,
            -f64::INFINITY,
            core::f64::consts::FRAC_PI_2,
            -core::f64::consts::FRAC_PI_2
        ]),
        -30.0f64..30.0,
    ]
}

fn check<I: LawImpl>(s: State, g: GainVec, c: [f64; 5], t: [f64; 5]) {
    if let Ok(u) = I::law(s, g) {
        assert!(
            u.iter().all(|x| x.is_finite()),
            "{}: law {u:?} at {s:?} {g:?}",
            I::NAME
        );
    }
    if let Ok(v) = I::lyapunov(s, g) {
        assert!(v.is_finite());
    }
    if let Ok(w) = I::decay(s, g) {
        assert!(w.is_finite());
    }
    if let Ok(f) = I::closed_loop_field(s, g) {
        assert!(f.iter().all(|x| x.is_finite()));
    }
    if let Ok(sph) = I::cart_to_sph(c, t) {
        assert!(sph.iter().all(|x| x.is_finite()));
    }
    if let Ok(cart) = I::sph_to_cart(s, t) {
        assert!(cart.iter().all(|x| x.is_finite()));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 100_000, failure_persistence: None, .. ProptestConfig::default() })]
    #[test]
    fn arbitrary_bit_patterns_never_panic_or_give_non_finite_output(
        s in prop::array::uniform5(any_f64()),
        g in prop::array::uniform5(any_f64()),
        c in prop::array::uniform5(any_f64()),
        t in prop::array::uniform5(any_f64()),
    ) {
        check::<Generated>(s, g, c, t);
        check::<Reference>(s, g, c, t);
    }
}
