//! Edge behaviour: rho = 0, the origin, the domain boundary, and every error kind.

use approx::{abs_diff_eq, assert_abs_diff_eq};
use core::f64::consts::FRAC_PI_2;
use nh3d_law::{
    cartesian_to_spherical, closed_loop_field, decay, errors, law, lyapunov, open_loop_field,
    spherical_to_cartesian, Cartesian, Gains, LawError, Spherical, Target, AXIS_TOL, COS_ZETA_MIN,
};

const G: Gains = Gains::PAPER;

fn st(rho: f64, delta: f64, gamma: f64, zeta: f64, theta: f64) -> Spherical {
    Spherical {
        rho,
        delta,
        gamma,
        zeta,
        theta,
    }
}

#[test]
fn paper_gains_and_constructor() {
    assert_eq!(Gains::PAPER, Gains::new(0.6, 0.5, 0.25, 1.0, 0.5).unwrap());
    assert_eq!(
        Gains::new(1.0, 1.0, 0.0, 1.0, 1.0),
        Err(LawError::InvalidGain {
            name: "k3",
            value: 0.0
        })
    );
    assert_eq!(
        Gains::new(-1.0, 1.0, 1.0, 1.0, 1.0),
        Err(LawError::InvalidGain {
            name: "k1",
            value: -1.0
        })
    );
    assert!(matches!(
        Gains::new(1.0, 1.0, 1.0, 1.0, f64::NAN),
        Err(LawError::InvalidGain { name: "k5", .. })
    ));
    assert!(matches!(
        Gains::new(1.0, f64::INFINITY, 1.0, 1.0, 1.0),
        Err(LawError::InvalidGain { name: "k2", .. })
    ));
}

#[test]
fn origin_is_an_equilibrium_with_zero_inputs() {
    let s = st(0.0, 0.0, 0.0, 0.0, 0.0);
    let u = law(&s, &G).unwrap();
    assert_eq!((u.v, u.q, u.r_tilde, u.r), (0.0, 0.0, 0.0, 0.0));
    assert_eq!(closed_loop_field(&s, &G).unwrap(), [0.0; 5]);
    assert_eq!(lyapunov(&s, &G).unwrap(), 0.0);
    assert_eq!(decay(&s, &G).unwrap(), 0.0);
}

/// At rho = 0 the law is the formula's value: v = 0, the rho^2 terms of q and
/// r~ vanish, the rest is generally non-zero, and the law is continuous there.
#[test]
fn law_at_zero_range() {
    for &(d, ga, z, th) in &[
        (0.5, -0.3, 0.2, 0.1),
        (-3.0, 2.0, -1.0, 4.0),
        (0.0, 0.7, 0.0, 0.4),
    ] {
        let s0 = st(0.0, d, ga, z, th);
        let u0 = law(&s0, &G).unwrap();
        assert_eq!(u0.v, 0.0);
        assert!(u0.q != 0.0 && u0.r_tilde != 0.0, "{u0:?}");
        assert_eq!(u0.r, u0.r_tilde * th.cos());
        // the rho-dependence of q and r~ is exactly the rho^2 terms:
        // (q(rho) - q(0)) / rho^2 is independent of rho
        let quad = |rho: f64| {
            let u = law(&st(rho, d, ga, z, th), &G).unwrap();
            (
                (u.q - u0.q) / (rho * rho),
                (u.r_tilde - u0.r_tilde) / (rho * rho),
                u.v / rho,
            )
        };
        let (a1, b1, c1) = quad(1e-2);
        let (a2, b2, c2) = quad(1.0);
        assert!(
            abs_diff_eq!(a1, a2, epsilon = 1e-9 * (1.0 + a2.abs())),
            "{a1} {a2}"
        );
        assert!(
            abs_diff_eq!(b1, b2, epsilon = 1e-9 * (1.0 + b2.abs())),
            "{b1} {b2}"
        );
        // and v is linear in rho: v / rho = k1 N B
        assert_abs_diff_eq!(c1, c2, epsilon = 1e-14 * c2);
        // continuity
        let u = law(&st(1e-9, d, ga, z, th), &G).unwrap();
        assert_abs_diff_eq!(u.q, u0.q, epsilon = 1e-15 * (1.0 + u0.q.abs()) + 1e-16);
        assert_abs_diff_eq!(
            u.r_tilde,
            u0.r_tilde,
            epsilon = 1e-15 * (1.0 + u0.r_tilde.abs()) + 1e-16
        );

        // the closed-loop field is finite there and keeps rho = 0
        let f = closed_loop_field(&s0, &G).unwrap();
        assert_eq!(f[0], 0.0);
        assert!(f.iter().all(|v| v.is_finite()));
        // the open-loop field contains v / rho and is not defined there
        assert_eq!(
            open_loop_field(&s0, [0.0, u0.q, u0.r_tilde]),
            Err(LawError::NonFiniteOutput {
                output: "delta_dot"
            })
        );
    }
}

#[test]
fn errors_match_definitions() {
    // eq:e1_def, eq:e2_def, eq:eta_def directly
    let (k2, k3) = (G.k2, G.k3);
    let s = st(1.0, 0.8, -0.2, 0.6, 0.3);
    let e = errors(&s, &G).unwrap();
    let n = (1.0 + k2 * k2 * s.delta * s.delta * s.zeta.cos().powi(2)).sqrt();
    let eta = (k3 * s.zeta.sin() + s.zeta.tan()) / n;
    assert_abs_diff_eq!(
        e.e1,
        s.gamma + (k2 * s.delta * s.zeta.cos()).atan(),
        epsilon = 1e-15
    );
    assert_abs_diff_eq!(e.e2, s.theta + eta.atan(), epsilon = 1e-15);
    // eq:V_def
    let v = lyapunov(&s, &G).unwrap();
    let v_ref = 0.5 * (1.0 + 0.64 + s.zeta.tan().powi(2) + e.e1 * e.e1 + e.e2 * e.e2);
    assert_abs_diff_eq!(v, v_ref, epsilon = 1e-15);
}

#[test]
fn domain_boundary() {
    // just inside: cos(zeta) ~ 1e-10 > COS_ZETA_MIN
    let z = FRAC_PI_2 - 1e-10;
    assert!(law(&st(1.0, 0.1, 0.1, z, 0.1), &G).is_ok());
    assert!(law(&st(1.0, 0.1, 0.1, -z, 0.1), &G).is_ok());
    // cos(zeta) <= COS_ZETA_MIN although |zeta| < pi/2
    let z = FRAC_PI_2 - 1e-13;
    assert!(z.cos() <= COS_ZETA_MIN && z < FRAC_PI_2);
    assert_eq!(
        law(&st(1.0, 0.1, 0.1, z, 0.1), &G),
        Err(LawError::OutsideDomain { zeta: z })
    );
    for z in [FRAC_PI_2, -FRAC_PI_2, 2.0, -3.5, 100.0] {
        let e = law(&st(1.0, 0.1, 0.1, z, 0.1), &G).unwrap_err();
        assert_eq!(e, LawError::OutsideDomain { zeta: z });
        assert_eq!(e.kind(), "outside-domain");
    }
}

#[test]
fn every_error_kind() {
    let ok = st(1.0, 0.5, 0.2, 0.3, 0.1);
    let mut kinds = Vec::new();
    let mut push = |e: LawError| {
        assert!(!e.to_string().is_empty());
        kinds.push(e.kind());
        e
    };

    // non-finite input, named
    for (i, name) in ["rho", "delta", "gamma", "zeta", "theta"]
        .iter()
        .enumerate()
    {
        let mut a = ok.to_array();
        a[i] = f64::NAN;
        let e = push(law(&Spherical::from_array(a), &G).unwrap_err());
        assert_eq!(e, LawError::NonFinite { field: name });
        a[i] = f64::NEG_INFINITY;
        assert_eq!(
            lyapunov(&Spherical::from_array(a), &G),
            Err(LawError::NonFinite { field: name })
        );
    }
    assert_eq!(
        open_loop_field(&ok, [1.0, f64::NAN, 0.0]),
        Err(LawError::NonFinite { field: "q" })
    );
    let c = Cartesian {
        x: 1.0,
        y: 2.0,
        z: 3.0,
        psi: 0.0,
        theta: f64::INFINITY,
    };
    assert_eq!(
        cartesian_to_spherical(&c, &Target::ORIGIN),
        Err(LawError::NonFinite { field: "theta" })
    );
    let t = Target {
        psi: f64::NAN,
        ..Target::ORIGIN
    };
    assert_eq!(
        spherical_to_cartesian(&ok, &t),
        Err(LawError::NonFinite {
            field: "target.psi"
        })
    );

    // invalid gain passed directly (fields are public)
    let bad = Gains { k4: -2.0, ..G };
    let e = push(law(&ok, &bad).unwrap_err());
    assert_eq!(
        e,
        LawError::InvalidGain {
            name: "k4",
            value: -2.0
        }
    );
    assert_eq!(closed_loop_field(&ok, &bad).unwrap_err(), e);
    assert_eq!(decay(&ok, &bad).unwrap_err(), e);
    assert_eq!(errors(&ok, &bad).unwrap_err(), e);

    // negative range
    let e = push(law(&st(-1e-300, 0.0, 0.0, 0.0, 0.0), &G).unwrap_err());
    assert_eq!(e, LawError::NegativeRange { rho: -1e-300 });
    assert_eq!(
        spherical_to_cartesian(&st(-1.0, 0.0, 0.0, 0.0, 0.0), &Target::ORIGIN),
        Err(LawError::NegativeRange { rho: -1.0 })
    );
    // -0.0 is a valid range
    assert!(law(&st(-0.0, 0.1, 0.0, 0.0, 0.0), &G).is_ok());

    // outside domain
    push(law(&st(1.0, 0.0, 0.0, 1.6, 0.0), &G).unwrap_err());

    // singular axis: exactly above the target, and numerically on it
    let t = Target {
        x: 1.0,
        y: -2.0,
        z: 0.5,
        psi: 0.3,
        theta: 0.0,
    };
    let above = Cartesian {
        x: 1.0,
        y: -2.0,
        z: 3.0,
        psi: 0.0,
        theta: 0.0,
    };
    let e = push(cartesian_to_spherical(&above, &t).unwrap_err());
    assert_eq!(
        e,
        LawError::OnSingularAxis {
            horizontal_range: 0.0
        }
    );
    let near = Cartesian {
        x: 1.0 + 1e-13,
        ..above
    };
    assert!(matches!(
        cartesian_to_spherical(&near, &t),
        Err(LawError::OnSingularAxis { .. })
    ));
    // just off the axis is fine
    let off = Cartesian {
        x: 1.0 + 100.0 * AXIS_TOL * 2.5,
        ..above
    };
    assert!(cartesian_to_spherical(&off, &t).is_ok());

    // beyond STATE_MAX, where outputs could overflow: refused up front, named
    let huge = st(1.0, 1e160, 0.0, 0.3, 0.0);
    let e = push(law(&huge, &G).unwrap_err());
    assert_eq!(
        e,
        LawError::OutOfRange {
            field: "delta",
            value: 1e160
        }
    );
    assert_eq!(
        lyapunov(&st(1e200, 0.0, 0.0, 0.0, 0.0), &G),
        Err(LawError::OutOfRange {
            field: "rho",
            value: 1e200
        })
    );
    assert_eq!(
        decay(&st(1.0, 1e200, 0.0, 0.0, 0.0), &G),
        Err(LawError::OutOfRange {
            field: "delta",
            value: 1e200
        })
    );
    let far = Cartesian {
        x: 1.5e308,
        y: 0.0,
        z: 0.0,
        psi: 0.0,
        theta: 0.0,
    };
    let t = Target {
        x: -1.5e308,
        ..Target::ORIGIN
    };
    // non-finite output (overflow of the range itself), named
    assert_eq!(
        push(cartesian_to_spherical(&far, &t).unwrap_err()),
        LawError::NonFiniteOutput { output: "rho" }
    );

    kinds.sort();
    kinds.dedup();
    assert_eq!(
        kinds,
        [
            "invalid-gain",
            "negative-range",
            "non-finite",
            "non-finite-output",
            "out-of-range",
            "outside-domain",
            "singular-axis"
        ]
    );
}

#[test]
fn validation_order_is_documented_order() {
    // non-finite state beats invalid gains beats negative range beats domain
    let bad = Gains { k1: 0.0, ..G };
    assert_eq!(
        law(&st(-1.0, f64::NAN, 0.0, 9.0, 0.0), &bad),
        Err(LawError::NonFinite { field: "delta" })
    );
    assert_eq!(
        law(&st(-1.0, 0.0, 0.0, 9.0, 0.0), &bad),
        Err(LawError::InvalidGain {
            name: "k1",
            value: 0.0
        })
    );
    assert_eq!(
        law(&st(-1.0, 0.0, 0.0, 9.0, 0.0), &G),
        Err(LawError::NegativeRange { rho: -1.0 })
    );
}
