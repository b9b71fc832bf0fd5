//! The coordinate tracker keeps delta, gamma, theta continuous.

use approx::{abs_diff_eq, assert_abs_diff_eq};
use core::f64::consts::{PI, TAU};

use nh3d_law::{cartesian_to_spherical, Cartesian, LawError, Spherical, Target, Tracker};

fn assert_continuous(prev: &Spherical, s: &Spherical, max_step: f64) {
    for (a, b, name) in [
        (prev.delta, s.delta, "delta"),
        (prev.gamma, s.gamma, "gamma"),
        (prev.theta, s.theta, "theta"),
    ] {
        assert!(
            abs_diff_eq!(a, b, epsilon = max_step),
            "{name} jumped from {a} to {b}"
        );
    }
}

/// The tracked state equals the raw map modulo 2 pi.
fn assert_same_modulo_2pi(s: &Spherical, raw: &Spherical) {
    for (a, b) in [
        (s.delta, raw.delta),
        (s.gamma, raw.gamma),
        (s.theta, raw.theta),
    ] {
        let d = a - b;
        assert!(
            abs_diff_eq!(d, TAU * (d / TAU).round(), epsilon = 1e-9),
            "{a} vs {b}"
        );
    }
    assert_eq!((s.rho, s.zeta), (raw.rho, raw.zeta));
}

#[test]
fn circling_the_target_three_times() {
    let target = Target {
        x: 2.0,
        y: -1.0,
        z: 0.5,
        psi: 0.7,
        theta: 0.0,
    };
    let mut tracker = Tracker::new(target);
    let (radius, dt) = (3.0, 0.02);
    let steps = (3.0 * TAU / dt).ceil() as usize;
    let mut first = None;
    let mut prev: Option<Spherical> = None;
    for k in 0..=steps {
        let t = k as f64 * dt;
        // counter-clockwise circle, heading tangential, pitch oscillating
        let c = Cartesian {
            x: target.x + radius * t.cos(),
            y: target.y + radius * t.sin(),
            z: target.z + 1.0 + 0.2 * t.sin(),
            psi: t + PI / 2.0,
            theta: 0.3 * (2.0 * t).sin(),
        };
        let s = tracker.update(&c).unwrap();
        assert_same_modulo_2pi(&s, &cartesian_to_spherical(&c, &target).unwrap());
        match prev {
            None => {
                // first sample wrapped to [-pi, pi]
                for a in [s.delta, s.gamma, s.theta] {
                    assert!(a.abs() <= PI);
                }
                first = Some(s);
            }
            Some(p) => assert_continuous(&p, &s, 2.0 * dt),
        }
        prev = Some(s);
    }
    let (first, last) = (first.unwrap(), prev.unwrap());
    let turned = last.delta - first.delta;
    assert!(
        abs_diff_eq!(turned, steps as f64 * dt, epsilon = 1e-9),
        "delta changed by {turned}"
    );
    assert!(turned > 3.0 * TAU - 1e-9 && last.delta.abs() > 3.0 * PI);
    // heading turns with the bearing: gamma stays put
    assert_abs_diff_eq!(last.gamma, first.gamma, epsilon = 1e-9);
    assert_eq!(tracker.last(), Some(&last));
}

#[test]
fn heading_and_pitch_spinning_in_place() {
    let mut tracker = Tracker::new(Target::ORIGIN);
    let dt = 0.01;
    let (yaw_rate, pitch_rate) = (5.0, -3.0);
    let mut prev: Option<Spherical> = None;
    let mut first = None;
    let n = 1000; // 10 s: heading turns 50 rad (about 8 turns), pitch -30 rad
    for k in 0..=n {
        let t = k as f64 * dt;
        let c = Cartesian {
            x: 4.0,
            y: -2.0,
            z: 1.0,
            psi: yaw_rate * t,
            theta: pitch_rate * t,
        };
        let s = tracker.update(&c).unwrap();
        if let Some(p) = prev {
            assert_continuous(&p, &s, 6.0 * dt);
            assert!(
                abs_diff_eq!(s.delta, p.delta, epsilon = 1e-15),
                "position fixed, delta fixed"
            );
        } else {
            first = Some(s);
        }
        prev = Some(s);
    }
    let (first, last) = (first.unwrap(), prev.unwrap());
    // gamma = delta - psi: decreases by the heading change
    assert_abs_diff_eq!(
        last.gamma - first.gamma,
        -(yaw_rate * n as f64 * dt),
        epsilon = 1e-9
    );
    assert_abs_diff_eq!(
        last.theta - first.theta,
        pitch_rate * n as f64 * dt,
        epsilon = 1e-9
    );
}

#[test]
fn at_the_target_previous_angles_are_kept() {
    let target = Target {
        x: 1.0,
        y: 1.0,
        z: 1.0,
        psi: 0.2,
        theta: 0.0,
    };
    let mut tracker = Tracker::new(target);
    let s1 = tracker
        .update(&Cartesian {
            x: 0.0,
            y: 1.0,
            z: 1.5,
            psi: 0.1,
            theta: 0.05,
        })
        .unwrap();
    let at = Cartesian {
        x: 1.0,
        y: 1.0,
        z: 1.0,
        psi: 0.4,
        theta: 0.07,
    };
    let s2 = tracker.update(&at).unwrap();
    assert_eq!(s2.rho, 0.0);
    assert_eq!((s2.delta, s2.zeta), (s1.delta, s1.zeta));
    // heading and pitch are still defined at the target
    assert_abs_diff_eq!(s2.gamma, s1.delta - 0.4 + 0.2, epsilon = 1e-15);
    assert_abs_diff_eq!(s2.theta, 0.07, epsilon = 1e-15);
    // a first sample at the target gets the map's convention
    let mut fresh = Tracker::new(target);
    let s = fresh.update(&at).unwrap();
    assert_eq!((s.delta, s.zeta, s.rho), (0.0, 0.0, 0.0));
    assert_abs_diff_eq!(s.gamma, -0.2, epsilon = 1e-15);
}

#[test]
fn reset_and_errors() {
    let mut tracker = Tracker::new(Target::ORIGIN);
    // walk delta past pi
    for k in 0..=400 {
        let a = k as f64 * 0.02;
        tracker
            .update(&Cartesian {
                x: -a.cos(),
                y: -a.sin(),
                z: 0.0,
                psi: 0.0,
                theta: 0.0,
            })
            .unwrap();
    }
    let before = *tracker.last().unwrap();
    assert!(before.delta > 7.0);
    // an error leaves the state unchanged
    let e = tracker
        .update(&Cartesian {
            x: 0.0,
            y: 0.0,
            z: 2.0,
            psi: 0.0,
            theta: 0.0,
        })
        .unwrap_err();
    assert_eq!(e.kind(), "singular-axis");
    assert_eq!(
        tracker.update(&Cartesian {
            x: f64::NAN,
            ..Default::default()
        }),
        Err(LawError::NonFinite { field: "x" })
    );
    assert_eq!(tracker.last(), Some(&before));
    // after reset the next sample is wrapped again
    tracker.reset();
    assert_eq!(tracker.last(), None);
    let s = tracker
        .update(&Cartesian {
            x: -8.0f64.cos(),
            y: -8.0f64.sin(),
            z: 0.0,
            psi: 0.0,
            theta: 0.0,
        })
        .unwrap();
    assert!(s.delta.abs() <= PI);
    assert_abs_diff_eq!(s.delta, 8.0 - TAU, epsilon = 1e-12);
    // set_target resets too
    tracker.set_target(Target {
        x: 5.0,
        ..Target::ORIGIN
    });
    assert_eq!(tracker.last(), None);
    assert_eq!(tracker.target().x, 5.0);
}
