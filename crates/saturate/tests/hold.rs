//! The sampled-data hold check (`FilterConfig::with_hold`): at a state of a
//! 1 kHz loop that chattered without it (a far shell-1000 start, pitch near
//! vertical; `V` rose by 4e-6 relative over the next hold), the unchecked
//! answer makes `V` rise over the hold, and the checked one does not.

// The state as the CSV writer printed it (17 significant digits, round-trip exact).
#![allow(clippy::excessive_precision)]

use nh3d_generated::{lyapunov, open_loop_field, Gains, Spherical};
use nh3d_saturate::{Bounds, FilterConfig, SafetyFilter};

/// `t = 224.566 s` of `nh3d simulate --variant saturated --rate 1000 --ic
/// sph:242.73306095954183,0.0020210447355237804,1.1766353484715584,-1.5697963271282298,-3.0011717672155336`
/// before the hold check existed.
const STATE: [f64; 5] = [
    1.8891753818486208e1,
    -5.4348138987919870e-1,
    -6.2280647966163416e0,
    -1.5644198884321605e0,
    -4.7185456098911542e0,
];
const PERIOD: f64 = 1e-3;

/// `V` after holding `u` for one period (RK4, 1000 substeps: the reference).
fn v_after_hold(u: [f64; 3], g: &Gains) -> f64 {
    let f = |x: &[f64; 5]| open_loop_field(&Spherical::from_array(*x), u).expect("in D");
    let n = 1000;
    let h = PERIOD / f64::from(n);
    let mut x = STATE;
    for _ in 0..n {
        let k1 = f(&x);
        let y = |k: &[f64; 5], c: f64| std::array::from_fn(|i| x[i] + c * h * k[i]);
        let k2 = f(&y(&k1, 0.5));
        let k3 = f(&y(&k2, 0.5));
        let k4 = f(&y(&k3, 1.0));
        for i in 0..5 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
    lyapunov(&Spherical::from_array(x), g).expect("in D")
}

fn filter(hold: Option<f64>) -> SafetyFilter {
    // nh3d-certify's saturated variant as sampled: hard level min(d*, 0.5 V),
    // range-rate cap 10, |r~| <= r_max.
    let cfg = FilterConfig::DEFAULT
        .with_hard_beta(Some(0.5))
        .and_then(|c| c.with_range_rate(Some(10.0)))
        .and_then(|c| c.with_hold(hold))
        .expect("config");
    let b = Bounds::new(0.0, 1.0, 1.0, 1.0, Some(1.0)).expect("bounds");
    SafetyFilter::new(b, cfg).expect("filter")
}

#[test]
fn hold_check_stops_v_rising_over_the_hold() {
    let g = Gains::PAPER;
    let s = Spherical::from_array(STATE);
    let v0 = lyapunov(&s, &g).unwrap();

    // Companion: without the check, V rises over the hold.
    let plain = filter(None).filter(&s, &g).unwrap();
    assert_eq!(plain.hold_scale, 1.0);
    let v_plain = v_after_hold(plain.u, &g);
    println!(
        "without hold check: u = {:?}, V rel. change {:.3e}",
        plain.u,
        v_plain / v0 - 1.0
    );
    assert!(v_plain > v0, "V should rise without the check");

    // With it, the input is scaled down and V does not rise.
    let checked = filter(Some(PERIOD)).filter(&s, &g).unwrap();
    let v_checked = v_after_hold(checked.u, &g);
    println!(
        "with hold check: scale {}, u = {:?}, V rel. change {:.3e}",
        checked.hold_scale,
        checked.u,
        v_checked / v0 - 1.0
    );
    assert!(checked.hold_scale < 1.0 && checked.hold_scale > 0.0);
    assert!(v_checked <= v0);
    // Still the filter's direction, within the box.
    for i in 0..3 {
        assert_eq!(checked.u[i], plain.u[i] * checked.hold_scale);
    }
}

#[test]
fn hold_check_rejects_bad_periods() {
    for p in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
        assert!(FilterConfig::DEFAULT.with_hold(Some(p)).is_err(), "{p}");
    }
}
