//! The coordinate maps of Table tab:spherical_coords (general target): round
//! trips, the table's formulas, and consistency of eq:spheric_3d_sys with
//! eq:cart_3d_sys through the map.

mod common;

use approx::{abs_diff_eq, assert_abs_diff_eq};
use core::f64::consts::{PI, TAU};

use common::Rng;
use nh3d_law::{
    cartesian_to_spherical, open_loop_field, spherical_to_cartesian, Cartesian, LawError,
    Spherical, Target, Tracker,
};

/// A random level target (`theta* = 0`: the maps refuse any other, finding F1).
fn random_target(rng: &mut Rng) -> Target {
    Target {
        x: rng.range(-50.0, 50.0),
        y: rng.range(-50.0, 50.0),
        z: rng.range(-50.0, 50.0),
        psi: rng.range(-10.0, 10.0),
        theta: 0.0,
    }
}

fn random_pose(rng: &mut Rng) -> Cartesian {
    Cartesian {
        x: rng.range(-60.0, 60.0),
        y: rng.range(-60.0, 60.0),
        z: rng.range(-60.0, 60.0),
        psi: rng.range(-20.0, 20.0),
        theta: rng.range(-4.0, 4.0),
    }
}

/// Difference of two angles modulo 2 pi, in [-pi, pi].
fn angle_diff(a: f64, b: f64) -> f64 {
    let d = a - b;
    d - TAU * (d / TAU).round()
}

#[test]
fn table_formulas_with_target_at_origin() {
    let mut rng = Rng::new(11);
    for _ in 0..1000 {
        let c = random_pose(&mut rng);
        let s = cartesian_to_spherical(&c, &Target::ORIGIN).unwrap();
        let rho = (c.x * c.x + c.y * c.y + c.z * c.z).sqrt();
        assert_abs_diff_eq!(s.rho, rho, epsilon = 1e-14 * rho);
        assert_eq!(s.delta, (-c.y).atan2(-c.x));
        assert_eq!(s.gamma, (-c.y).atan2(-c.x) - c.psi);
        assert_abs_diff_eq!(s.zeta, (c.z / rho).asin(), epsilon = 1e-12);
        assert_eq!(s.theta, c.theta);
        // inverse with target at the origin
        let back = spherical_to_cartesian(&s, &Target::ORIGIN).unwrap();
        let (sz, cz) = s.zeta.sin_cos();
        assert_eq!(back.x, -s.rho * cz * s.delta.cos());
        assert_eq!(back.y, -s.rho * cz * s.delta.sin());
        assert_eq!(back.z, s.rho * sz);
        assert_eq!(back.psi, s.delta - s.gamma);
    }
}

#[test]
fn cartesian_spherical_cartesian_round_trip_general_target() {
    let mut rng = Rng::new(12);
    let mut worst: f64 = 0.0;
    for _ in 0..5000 {
        let t = random_target(&mut rng);
        let c = random_pose(&mut rng);
        let s = cartesian_to_spherical(&c, &t).unwrap();
        // caption formulas
        assert_eq!(s.delta, (t.y - c.y).atan2(t.x - c.x) - t.psi);
        assert_eq!(s.gamma, s.delta - c.psi + t.psi);
        assert_eq!(s.theta, c.theta - t.theta);
        let back = spherical_to_cartesian(&s, &t).unwrap();
        let scale = 1.0 + s.rho + t.x.abs() + t.y.abs() + t.z.abs();
        for (a, b) in [(back.x, c.x), (back.y, c.y), (back.z, c.z)] {
            worst = worst.max((a - b).abs() / scale);
            assert!(
                abs_diff_eq!(a, b, epsilon = 1e-14 * scale),
                "{c:?} {t:?} -> {back:?}"
            );
        }
        // psi and theta come back as the same real numbers (no 2 pi shift)
        assert_abs_diff_eq!(
            back.psi,
            c.psi,
            epsilon = 1e-13 * (1.0 + c.psi.abs() + t.psi.abs())
        );
        assert_abs_diff_eq!(
            back.theta,
            c.theta,
            epsilon = 1e-15 * (1.0 + c.theta.abs() + t.theta.abs())
        );
    }
    println!("cartesian round trip: worst position error / scale {worst:e}");
}

#[test]
fn spherical_cartesian_spherical_round_trip_general_target() {
    let mut rng = Rng::new(13);
    for _ in 0..5000 {
        let t = random_target(&mut rng);
        let s = Spherical {
            rho: rng.range(1e-3, 100.0),
            delta: rng.range(-10.0, 10.0),
            gamma: rng.range(-10.0, 10.0),
            zeta: rng.range(-1.5, 1.5),
            theta: rng.range(-5.0, 5.0),
        };
        let c = spherical_to_cartesian(&s, &t).unwrap();
        let s2 = cartesian_to_spherical(&c, &t).unwrap();
        let tol = 1e-11 * (1.0 + t.x.abs() + t.y.abs() + t.z.abs()) / s.rho.min(1.0);
        assert!(
            abs_diff_eq!(s2.rho, s.rho, epsilon = tol * s.rho.max(1.0)),
            "{s:?} {s2:?}"
        );
        assert!(abs_diff_eq!(s2.zeta, s.zeta, epsilon = tol), "{s:?} {s2:?}");
        // delta comes back modulo 2 pi, and gamma with the same shift
        let k = ((s.delta - s2.delta) / TAU).round();
        assert!(
            angle_diff(s2.delta, s.delta).abs() <= tol / s.zeta.cos(),
            "{s:?} {s2:?}"
        );
        assert!(
            abs_diff_eq!(
                s2.gamma + k * TAU,
                s.gamma,
                epsilon = tol / s.zeta.cos() + 1e-13 * (1.0 + s.gamma.abs())
            ),
            "{s:?} {s2:?}"
        );
        assert_abs_diff_eq!(
            s2.theta,
            s.theta,
            epsilon = 1e-14 * (1.0 + s.theta.abs() + t.theta.abs())
        );
    }
}

#[test]
fn at_the_target_convention_and_round_trip() {
    let t = Target {
        x: 1.0,
        y: 2.0,
        z: -3.0,
        psi: 0.4,
        theta: 0.0,
    };
    let c = Cartesian {
        x: 1.0,
        y: 2.0,
        z: -3.0,
        psi: 2.5,
        theta: -0.2,
    };
    let s = cartesian_to_spherical(&c, &t).unwrap();
    assert_eq!(
        s,
        Spherical {
            rho: 0.0,
            delta: 0.0,
            gamma: -(2.5 - 0.4),
            zeta: 0.0,
            theta: -0.2
        }
    );
    let back = spherical_to_cartesian(&s, &t).unwrap();
    assert_eq!((back.x, back.y, back.z), (1.0, 2.0, -3.0));
    assert_abs_diff_eq!(back.psi, c.psi, epsilon = 1e-15);
    assert_abs_diff_eq!(back.theta, c.theta, epsilon = 1e-15);
}

#[test]
fn zeta_accurate_near_the_pole() {
    // atan2(z, h) keeps the small horizontal range that asin(z/rho) loses
    let c = Cartesian {
        x: 1e-9,
        y: 0.0,
        z: 1.0,
        psi: 0.0,
        theta: 0.0,
    };
    let s = cartesian_to_spherical(&c, &Target::ORIGIN).unwrap();
    // limited only by the representation of zeta near pi/2 (ulp 2.2e-16)
    assert_abs_diff_eq!(PI / 2.0 - s.zeta, 1e-9, epsilon = 1e-15);
    assert_abs_diff_eq!(s.zeta.cos(), 1e-9, epsilon = 1e-15);
    // the printed asin form rounds z/rho to 1 and loses the 1e-9 entirely
    let rho = c.x.hypot(c.z);
    assert_eq!((c.z / rho).asin(), PI / 2.0);
}

/// 5-point directional derivative of the map along the Cartesian field
/// eq:cart_3d_sys with psi_dot = r / cos(theta) = r~ (eq:omega_actual).
fn mapped_velocity(c: &Cartesian, t: &Target, u: [f64; 3]) -> [f64; 5] {
    mapped_velocity_with(c, t, u, |c, t| cartesian_to_spherical(c, t).unwrap())
}

/// [`mapped_velocity`] through the map `map`.
fn mapped_velocity_with(
    c: &Cartesian,
    t: &Target,
    u: [f64; 3],
    map: impl Fn(&Cartesian, &Target) -> Spherical,
) -> [f64; 5] {
    let [v, q, r_tilde] = u;
    let cd = [
        v * c.psi.cos() * c.theta.cos(), // eq:x_dot
        v * c.psi.sin() * c.theta.cos(), // eq:y_dot
        v * c.theta.sin(),               // z_dot
        r_tilde,                         // eq:theta_dot with r = r~ cos theta
        q,                               // theta_dot
    ];
    let h = 1e-4;
    let s0 = map(c, t).to_array();
    let at = |k: f64| {
        let p = Cartesian {
            x: c.x + k * h * cd[0],
            y: c.y + k * h * cd[1],
            z: c.z + k * h * cd[2],
            psi: c.psi + k * h * cd[3],
            theta: c.theta + k * h * cd[4],
        };
        let mut s = map(&p, t).to_array();
        for i in [1, 2] {
            s[i] = s0[i] + angle_diff(s[i], s0[i]); // no atan2 branch jumps
        }
        s
    };
    let (m2, m1, p1, p2) = (at(-2.0), at(-1.0), at(1.0), at(2.0));
    let mut d = [0.0; 5];
    for i in 0..5 {
        d[i] = (m2[i] - 8.0 * m1[i] + 8.0 * p1[i] - p2[i]) / (12.0 * h);
    }
    d
}

#[test]
fn spherical_dynamics_match_cartesian_dynamics_for_level_targets() {
    let mut rng = Rng::new(14);
    let mut worst: f64 = 0.0;
    for _ in 0..2000 {
        let t = random_target(&mut rng);
        let c = random_pose(&mut rng);
        let u = [
            rng.range(-3.0, 3.0),
            rng.range(-2.0, 2.0),
            rng.range(-2.0, 2.0),
        ];
        let s = cartesian_to_spherical(&c, &t).unwrap();
        if s.rho < 1.0 || s.zeta.cos() < 0.05 {
            continue;
        }
        let fd = mapped_velocity(&c, &t, u);
        let f = open_loop_field(&s, u).unwrap();
        for i in 0..5 {
            let d = (fd[i] - f[i]).abs() / (1.0 + f[i].abs());
            worst = worst.max(d);
            assert!(d < 1e-8, "component {i}: {fd:?} vs {f:?} at {c:?} {t:?}");
        }
    }
    println!("eq:spheric_3d_sys vs mapped eq:cart_3d_sys: worst relative difference {worst:e}");
}

/// The caption's map for any target pitch (what `cartesian_to_spherical`
/// computed before it refused pitched targets): the level map with the
/// relative pitch `theta - theta*`.
fn caption_map(c: &Cartesian, t: &Target) -> Spherical {
    let level = Target { theta: 0.0, ..*t };
    Spherical {
        theta: c.theta - t.theta,
        ..cartesian_to_spherical(c, &level).unwrap()
    }
}

/// Finding F1 on the table caption: with theta* != 0 the relative pitch
/// theta - theta* does not obey eq:spheric_3d_sys (which contains the
/// absolute pitch), so Theorem 1's guarantees need theta* = 0. This test
/// pins the counterexample (with the caption's map computed by hand).
#[test]
fn pitched_target_breaks_the_spherical_model() {
    let t = Target {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        psi: 0.0,
        theta: 0.5,
    };
    let c = Cartesian {
        x: -3.0,
        y: 1.0,
        z: 0.5,
        psi: 0.2,
        theta: 0.3,
    };
    let u = [1.0, 0.0, 0.0];
    let s = caption_map(&c, &t);
    let fd = mapped_velocity_with(&c, &t, u, caption_map);
    let f = open_loop_field(&s, u).unwrap();
    // rho_dot and zeta_dot differ at first order (sin/cos of 0.3 vs of -0.2)
    assert!((fd[0] - f[0]).abs() > 0.05, "{fd:?} vs {f:?}");
    assert!((fd[3] - f[3]).abs() > 0.1, "{fd:?} vs {f:?}");
    // the same pose with a level target is consistent
    let t0 = Target { theta: 0.0, ..t };
    let s0 = cartesian_to_spherical(&c, &t0).unwrap();
    let fd0 = mapped_velocity(&c, &t0, u);
    let f0 = open_loop_field(&s0, u).unwrap();
    for i in 0..5 {
        assert!(
            abs_diff_eq!(fd0[i], f0[i], epsilon = 1e-9),
            "{fd0:?} vs {f0:?}"
        );
    }
}

/// No numbers outside the theorem: both maps refuse a pitched target with the
/// typed error naming its pitch (finding F1); `-0.0` is a level target.
#[test]
fn pitched_targets_are_rejected_by_both_maps() {
    let c = Cartesian {
        x: -3.0,
        y: 1.0,
        z: 0.5,
        psi: 0.2,
        theta: 0.3,
    };
    let s = cartesian_to_spherical(&c, &Target::ORIGIN).unwrap();
    for pitch in [0.5, -1e-300, 1e-9, -3.0] {
        let t = Target {
            theta: pitch,
            ..Target::ORIGIN
        };
        let e = cartesian_to_spherical(&c, &t).unwrap_err();
        assert_eq!(e, LawError::PitchedTarget { theta: pitch });
        assert_eq!(e.kind(), "pitched-target");
        assert!(e.to_string().contains("F1"), "{e}");
        assert_eq!(
            spherical_to_cartesian(&s, &t).unwrap_err(),
            LawError::PitchedTarget { theta: pitch }
        );
        assert_eq!(
            Tracker::new(t).update(&c).unwrap_err(),
            LawError::PitchedTarget { theta: pitch }
        );
    }
    let negative_zero = Target {
        theta: -0.0,
        ..Target::ORIGIN
    };
    assert_eq!(cartesian_to_spherical(&c, &negative_zero).unwrap(), s);
    // a non-finite pitch is reported as such, not as a pitched target
    let nan = Target {
        theta: f64::NAN,
        ..Target::ORIGIN
    };
    assert_eq!(
        cartesian_to_spherical(&c, &nan).unwrap_err(),
        LawError::NonFinite {
            field: "target.theta"
        }
    );
}
