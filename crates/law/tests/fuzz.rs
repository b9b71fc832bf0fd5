//! No panic and never a non-finite `Ok` value, for arbitrary f64 inputs
//! (raw bit patterns mixed with edge values and ordinary ranges).

use core::f64::consts::FRAC_PI_2;

use nh3d_law::{
    cartesian_to_spherical, closed_loop_field, decay, errors, law, lyapunov, open_loop_field,
    spherical_to_cartesian, Cartesian, Gains, LawError, Spherical, Target, Tracker,
};
use proptest::prelude::*;

const CASES: u32 = 10_000;

/// Any f64: raw bit patterns (NaNs, infinities, subnormals, huge), edge
/// values, and ordinary magnitudes so that many cases pass validation.
fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => any::<u64>().prop_map(f64::from_bits),
        2 => prop::sample::select(vec![
            0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-16, 1e160, -1e160, 1e300, f64::MAX, f64::MIN,
            f64::MIN_POSITIVE, FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2 - 1e-10, FRAC_PI_2 - 1e-13,
            1.5, -1.5, 1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY,
        ]),
        5 => -10.0..10.0f64,
        1 => -1e6..1e6f64,
    ]
}

/// Arbitrary states, and (a third of the time) states inside the domain
/// with extreme-but-valid magnitudes, so the evaluation paths are exercised.
fn any_state() -> impl Strategy<Value = Spherical> {
    prop_oneof![
        2 => proptest::array::uniform5(any_f64()).prop_map(Spherical::from_array),
        1 => (
            prop_oneof![Just(0.0), 0.0..1e3f64, 0.0..f64::MAX],
            any_f64(),
            any_f64(),
            -FRAC_PI_2..FRAC_PI_2,
            any_f64(),
        )
            .prop_map(|(rho, delta, gamma, zeta, theta)| Spherical { rho, delta, gamma, zeta, theta }),
    ]
}

fn any_gains() -> impl Strategy<Value = Gains> {
    prop_oneof![
        1 => Just(Gains::PAPER),
        1 => proptest::array::uniform5(any_f64())
            .prop_map(|[k1, k2, k3, k4, k5]| Gains { k1, k2, k3, k4, k5 }),
        2 => proptest::array::uniform5(1e-6..1e3f64)
            .prop_map(|[k1, k2, k3, k4, k5]| Gains { k1, k2, k3, k4, k5 }),
    ]
}

fn any_pose() -> impl Strategy<Value = [f64; 5]> {
    proptest::array::uniform5(any_f64())
}

const KINDS: [&str; 8] = [
    "non-finite",
    "invalid-gain",
    "negative-range",
    "outside-domain",
    "singular-axis",
    "pitched-target",
    "out-of-range",
    "non-finite-output",
];

fn check<T>(r: Result<T, LawError>, values: impl Fn(&T) -> Vec<f64>) -> Result<(), TestCaseError> {
    match r {
        Ok(v) => {
            for x in values(&v) {
                prop_assert!(x.is_finite(), "non-finite Ok value {x}");
            }
        }
        Err(e) => {
            prop_assert!(KINDS.contains(&e.kind()));
            prop_assert!(!e.to_string().is_empty());
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn law_functions_never_panic_or_return_non_finite(
        s in any_state(),
        g in any_gains(),
        u in proptest::array::uniform3(any_f64()),
    ) {
        check(law(&s, &g), |u| vec![u.v, u.q, u.r_tilde, u.r])?;
        check(errors(&s, &g), |e| vec![e.e1, e.e2])?;
        check(lyapunov(&s, &g), |v| vec![*v])?;
        check(decay(&s, &g), |w| vec![*w])?;
        check(closed_loop_field(&s, &g), |f| f.to_vec())?;
        check(open_loop_field(&s, u), |f| f.to_vec())?;
        // a valid state and valid gains never give a validation error later
        if errors(&s, &g).is_ok() {
            for r in [law(&s, &g).map(|_| ()), lyapunov(&s, &g).map(|_| ()), closed_loop_field(&s, &g).map(|_| ())] {
                if let Err(e) = r {
                    prop_assert_eq!(e.kind(), "non-finite-output");
                }
            }
        }
    }

    #[test]
    fn valid_ordinary_states_always_evaluate(
        rho in 0.0..1e3f64,
        delta in -1e3..1e3f64,
        gamma in -1e3..1e3f64,
        zeta in -1.5..1.5f64,
        theta in -1e3..1e3f64,
        g in proptest::array::uniform5(1e-3..1e3f64),
    ) {
        let s = Spherical { rho, delta, gamma, zeta, theta };
        let g = Gains::new(g[0], g[1], g[2], g[3], g[4]).unwrap();
        prop_assert!(law(&s, &g).is_ok());
        prop_assert!(closed_loop_field(&s, &g).is_ok());
        prop_assert!(lyapunov(&s, &g).is_ok() && decay(&s, &g).is_ok());
    }

    #[test]
    fn coordinate_maps_never_panic_or_return_non_finite(
        c in any_pose(),
        t in any_pose(),
        s in any_state(),
    ) {
        let c = Cartesian { x: c[0], y: c[1], z: c[2], psi: c[3], theta: c[4] };
        // Both the drawn (almost always pitched, hence refused) target and
        // its level version, which the maps accept (finding F1).
        let pitched = Target { x: t[0], y: t[1], z: t[2], psi: t[3], theta: t[4] };
        for t in [pitched, Target { theta: 0.0, ..pitched }] {
            check(cartesian_to_spherical(&c, &t), |s| s.to_array().to_vec())?;
            check(spherical_to_cartesian(&s, &t), |c| vec![c.x, c.y, c.z, c.psi, c.theta])?;
            let mut tracker = Tracker::new(t);
            check(tracker.update(&c), |s| s.to_array().to_vec())?;
            let moved = Cartesian { x: c.x + 0.1, psi: c.psi + 0.1, ..c };
            check(tracker.update(&moved), |s| s.to_array().to_vec())?;
        }
    }
}
