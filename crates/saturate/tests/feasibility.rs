//! d*(Theta) > 0 for Theta != 0 in D under valid bounds (the hard decrease is
//! always feasible), including exactly constructed e1 = e2 = 0 states and the
//! near-singular shells tan(zeta) in {10, 100, 1000}; and the counterexample
//! that makes `v_min > 0` invalid.

mod common;

use common::*;
use nh3d_generated::{Gains, Spherical};
use nh3d_saturate::{d_star, Bounds, BoundsError};
use rand::RngExt;
use std::f64::consts::PI;

#[test]
fn d_star_positive_on_random_states() {
    let mut r = rng(7);
    let mut min_ds = f64::INFINITY;
    for k in 0..100_000 {
        let s = random_state(&mut r);
        let g = if k % 2 == 0 {
            Gains::PAPER
        } else {
            random_gains(&mut r)
        };
        let Ok(a) = nh3d_generated::input_row(&s, &g) else {
            continue;
        };
        let ds = d_star(a, &Bounds::DEFAULT, s.theta);
        assert!(ds > 0.0, "d* = {ds} at {s:?}");
        min_ds = min_ds.min(ds);
    }
    println!("feasibility: min d* over 100000 random states = {min_ds:.3e}");
}

/// gamma = -atan(k2 delta cos zeta), theta = -atan(eta): e1 = e2 = 0.
fn e_zero_state(rho: f64, delta: f64, zeta: f64, g: &Gains) -> Spherical {
    let n = (1.0 + (g.k2 * delta * zeta.cos()).powi(2)).sqrt();
    let eta = (g.k3 * zeta.sin() + zeta.tan()) / n;
    Spherical {
        rho,
        delta,
        gamma: -(g.k2 * delta * zeta.cos()).atan(),
        zeta,
        theta: -eta.atan(),
    }
}

#[test]
fn d_star_positive_where_e1_e2_vanish() {
    let mut r = rng(11);
    let mut min_ds = f64::INFINITY;
    let mut worst_rel = 0.0f64;
    for k in 0..20_000 {
        let g = if k % 2 == 0 {
            Gains::PAPER
        } else {
            random_gains(&mut r)
        };
        let rho = 10f64.powf(r.random_range(-3.0..=2.0));
        let delta = if k % 5 == 0 {
            0.0
        } else {
            r.random_range(-PI..=PI)
        };
        let zeta = match k % 4 {
            0 => [10.0f64, 100.0, 1000.0][k % 3].atan() * if k % 8 == 0 { -1.0 } else { 1.0 },
            1 => 0.0,
            _ => r.random_range(-1.5..=1.5),
        };
        let s = e_zero_state(rho, delta, zeta, &g);
        let e = nh3d_generated::errors(&s, &g).unwrap();
        assert!(e.e1.abs() < 1e-12 && e.e2.abs() < 1e-12);
        let a = nh3d_generated::input_row(&s, &g).unwrap();
        // a_v < 0 there: a_v = -W / v_nom (the proved identity a.u_nom = -W
        // with the q and r~ terms vanishing).
        let w = nh3d_generated::decay(&s, &g).unwrap();
        let vn = nh3d_generated::law(&s, &g).unwrap().v;
        assert!(a[0] < 0.0, "a_v = {} at {s:?}", a[0]);
        let rel = (a[0] * vn + w).abs() / w;
        worst_rel = worst_rel.max(rel);
        let ds = d_star(a, &Bounds::DEFAULT, s.theta);
        assert!(ds > 0.0);
        assert!(ds >= -a[0] * Bounds::DEFAULT.v_max() * (1.0 - 1e-12));
        min_ds = min_ds.min(ds);
    }
    println!(
        "feasibility: e1 = e2 = 0: min d* = {min_ds:.3e}; max |a_v v_nom + W|/W = {worst_rel:.3e}"
    );
    assert!(worst_rel < 1e-9);
}

#[test]
fn positive_minimum_speed_is_rejected_and_would_be_infeasible() {
    assert!(matches!(
        Bounds::new(0.5, 1.0, 1.0, 1.0, None),
        Err(BoundsError::PositiveMinSpeed { .. })
    ));
    // Search a state where, with v in [0.5, 1], no admissible input decreases V.
    let mut r = rng(3);
    let mut found = None;
    for _ in 0..100_000 {
        let s = random_state(&mut r);
        let Ok(a) = nh3d_generated::input_row(&s, &Gains::PAPER) else {
            continue;
        };
        let rb = Bounds::DEFAULT.r_tilde_bound(s.theta);
        let ds = (-a[0] * 0.5).max(-a[0] * 1.0) + a[1].abs() + a[2].abs() * rb;
        if ds < 0.0 {
            found = Some((s, ds));
            break;
        }
    }
    let (s, ds) = found.expect("a counterexample exists");
    println!("counterexample to v_min > 0: d* = {ds:.3e} at {s:?}");
}
