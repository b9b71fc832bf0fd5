//! The hard row `a.u <= -kappa min(d*, beta V)` (finding 2, option
//! `FilterConfig::with_hard_beta`): strictly negative, feasible, never
//! asks more than the issue's `-kappa d*`, and lets the nominal law through
//! near the origin where the issue's form forces bang-bang inputs.

mod common;

use common::*;
use nh3d_generated::{Gains, Spherical};
use nh3d_saturate::*;

#[test]
fn validation() {
    let c = FilterConfig::DEFAULT;
    assert_eq!(c.hard_beta(), None);
    assert_eq!(c.with_hard_beta(Some(0.0)), Err(ConfigError::HardBeta(0.0)));
    assert!(c.with_hard_beta(Some(f64::NAN)).is_err());
    assert!(c.with_hard_beta(Some(-1.0)).is_err());
    assert_eq!(c.with_hard_beta(Some(0.5)).unwrap().hard_beta(), Some(0.5));
    assert_eq!(c.with_hard_beta(None).unwrap(), c);
    let b = c.with_hard_beta(Some(2.0)).unwrap();
    assert_eq!(b.hard_level(3.0, 1.0), 2.0);
    assert_eq!(b.hard_level(1.0, 1.0), 1.0);
    assert_eq!(c.hard_level(3.0, 1.0), 3.0);
}

#[test]
fn strict_decrease_and_bounds_with_beta() {
    let cfg = FilterConfig::DEFAULT.with_hard_beta(Some(0.5)).unwrap();
    let mut f = SafetyFilter::new(Bounds::DEFAULT, cfg).unwrap();
    let mut r = rng(11);
    for _ in 0..3_000 {
        let s = random_state(&mut r);
        let Ok(out) = f.filter(&s, &Gains::PAPER) else {
            continue;
        };
        let (lo, hi) = Bounds::DEFAULT.input_box(s.theta);
        assert!((0..3).all(|i| out.u[i] >= lo[i] && out.u[i] <= hi[i]));
        let level = out.d_star.min(0.5 * out.lyapunov);
        assert!(level > 0.0 && level <= out.d_star);
        assert!(out.a_dot_u < 0.0, "{out:?}");
        assert!(
            out.a_dot_u <= -0.5 * (1.0 - HARD_REL_TOL) * level,
            "{out:?}"
        );
    }
}

#[test]
fn beta_lets_the_nominal_law_through_near_the_origin() {
    // Small errors: the nominal inputs are inside the box, W ~ quadratic
    // >= 2c V >= kappa beta V (c = 0.15 for the paper gains, kappa beta = 0.25),
    // but W << kappa d* (linear): the issue's row refuses the nominal law.
    let s = Spherical {
        rho: 1e-2,
        delta: 1e-2,
        gamma: -1e-2,
        zeta: 1e-2,
        theta: 1e-2,
    };
    let n = nh3d_generated::law(&s, &Gains::PAPER).unwrap();
    let mut issue = SafetyFilter::new(Bounds::DEFAULT, FilterConfig::DEFAULT).unwrap();
    let cfg = FilterConfig::DEFAULT.with_hard_beta(Some(0.5)).unwrap();
    let mut beta = SafetyFilter::new(Bounds::DEFAULT, cfg).unwrap();
    let a = issue.filter(&s, &Gains::PAPER).unwrap();
    let b = beta.filter(&s, &Gains::PAPER).unwrap();
    assert_ne!(a.path, FilterPath::Passthrough);
    assert_eq!(b.path, FilterPath::Passthrough);
    assert_eq!(b.u, [n.v, n.q, n.r_tilde]);
    // The issue's form takes at least kappa of the maximal decrease.
    assert!(a.a_dot_u <= -0.5 * (1.0 - HARD_REL_TOL) * a.d_star);
    assert!(b.a_dot_u <= -0.25 * b.lyapunov);
}
