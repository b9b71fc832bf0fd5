//! `Bounds::excess` and `Bounds::relative_excess`: the one
//! input-excess measure (issue 16, item 2).

use nh3d_saturate::Bounds;

#[test]
fn inside_the_box_is_the_negative_margin() {
    let b = Bounds::new(0.0, 2.0, 1.0, 0.5, None).unwrap();
    // Tightest face: v = 1.9 is 0.1 below v_max.
    let e = b.excess([1.9, 0.0, 0.0], 1.0);
    assert!((e + 0.1).abs() < 1e-12, "{e}");
    // Relative: 0.1 of the span 2, against |q| = 0.5 of 1 (0.5 margin).
    let r = b.relative_excess([1.9, 0.5, 0.0], 1.0);
    assert!((r + 0.05).abs() < 1e-12, "{r}");
}

#[test]
fn each_face_is_measured() {
    let b = Bounds::new(-1.0, 1.0, 1.0, 0.5, Some(2.0)).unwrap();
    let cases = [
        ([-1.5, 0.0, 0.0], 0.0, 0.5),
        ([1.25, 0.0, 0.0], 0.0, 0.25),
        ([0.0, -1.5, 0.0], 0.0, 0.5),
        // |r~ cos theta| = 1 * 1 against r_max = 0.5.
        ([0.0, 0.0, 1.0], 0.0, 0.5),
        // cos theta = 0.1: r~ = 3 is 0.3 physical (inside) but |r~| > 2.
        ([0.0, 0.0, 3.0], 0.1f64.acos(), 1.0),
    ];
    for (u, theta, want) in cases {
        let e = b.excess(u, theta.cos());
        assert!(
            approx::abs_diff_eq!(e, want, epsilon = 1e-12),
            "{u:?}: {e} != {want}"
        );
    }
    // Relative: v = 1.25 over v_max by 0.25 of the span 2.
    let r = b.relative_excess([1.25, 0.0, 0.0], 1.0);
    assert!(approx::abs_diff_eq!(r, 0.125, epsilon = 1e-12), "{r}");
}

#[test]
fn non_finite_input_is_nan_not_inside() {
    let b = Bounds::DEFAULT;
    for u in [[f64::NAN, 0.0, 0.0], [0.0, f64::INFINITY, 0.0]] {
        assert!(b.excess(u, 1.0).is_nan());
        assert!(b.relative_excess(u, 1.0).is_nan());
    }
    assert!(b.excess([0.5, 0.0, 0.0], f64::NAN).is_nan());
}
