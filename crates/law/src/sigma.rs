//! The auxiliary functions sigma_1, sigma_2 of Theorem 1 in a form that is
//! accurate at and near `a = 0`.
//!
//! The paper defines (eq:sigma1_def, eq:sigma2_def)
//!
//! ```text
//! sigma1(a, b) = (sin(a - b) + sin b) / a
//! sigma2(a, b) = d sigma1 / d b = (cos b - cos(a - b)) / a
//! ```
//!
//! which lose all accuracy as `a -> 0` (cancellation, then `0/0`). By the
//! sum-to-product identities
//!
//! ```text
//! sin X + sin Y = 2 sin((X+Y)/2) cos((X-Y)/2)     with X = a - b, Y = b
//! cos Y - cos X = -2 sin((X+Y)/2) sin((Y-X)/2)
//! ```
//!
//! they are, exactly and for every `a != 0`,
//!
//! ```text
//! sigma1(a, b) =  sinc(a/2) cos(a/2 - b)
//! sigma2(a, b) = -sinc(a/2) sin(b - a/2)
//! ```
//!
//! with `sinc(x) = sin(x)/x`. These forms have no cancellation, are smooth
//! through `a = 0` and give the continuous extensions the paper states:
//! `sigma1(0, b) = cos b`, `sigma2(0, b) = -sin b`.

/// `sin(x)/x`, with the value `1` at `x = 0`.
///
/// For `|x| < 1e-4` a Taylor polynomial is used (truncation error below
/// `x^6/5040 < 2e-28`, far under one ulp); elsewhere `sin(x)/x`, which is
/// accurate to a few ulp because `sin` is and nothing cancels.
pub fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        let x2 = x * x;
        1.0 - x2 / 6.0 * (1.0 - x2 / 20.0)
    } else {
        x.sin() / x
    }
}

/// sigma_1(a, b) of eq:sigma1_def, evaluated as `sinc(a/2) cos(a/2 - b)`
/// (equal by sum-to-product, see the module docs).
pub fn sigma1(a: f64, b: f64) -> f64 {
    sinc(a / 2.0) * (a / 2.0 - b).cos()
}

/// sigma_2(a, b) of eq:sigma2_def, evaluated as `-sinc(a/2) sin(b - a/2)`
/// (equal by sum-to-product, see the module docs).
pub fn sigma2(a: f64, b: f64) -> f64 {
    -sinc(a / 2.0) * (b - a / 2.0).sin()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's printed forms, only meaningful away from `a = 0`.
    fn sigma1_paper(a: f64, b: f64) -> f64 {
        ((a - b).sin() + b.sin()) / a
    }
    fn sigma2_paper(a: f64, b: f64) -> f64 {
        (b.cos() - (a - b).cos()) / a
    }

    /// A third, independent form for small `a`: expand sin(a-b), cos(a-b)
    /// and use the series of sin(a)/a and (1 - cos a)/a to order a^7.
    fn series(a: f64) -> (f64, f64) {
        let a2 = a * a;
        let s = 1.0 - a2 / 6.0 + a2 * a2 / 120.0 - a2 * a2 * a2 / 5040.0; // sin(a)/a
        let c = a / 2.0 - a * a2 / 24.0 + a * a2 * a2 / 720.0 - a * a2 * a2 * a2 / 40320.0; // (1-cos a)/a
        (s, c)
    }

    const BS: [f64; 9] = [
        -7.0,
        -3.0,
        -core::f64::consts::FRAC_PI_2,
        -0.4,
        0.0,
        0.3,
        1.0,
        2.5,
        6.0,
    ];

    #[test]
    fn sinc_basics() {
        assert_eq!(sinc(0.0), 1.0);
        assert_eq!(sinc(-0.0), 1.0);
        assert_eq!(sinc(1e-300), 1.0);
        assert_eq!(sinc(f64::MIN_POSITIVE / 4.0), 1.0);
        for &x in &[1e-4_f64, 1.0001e-4, 9.999e-5, 0.5, 3.0, -20.0] {
            let exact = x.sin() / x;
            assert!(
                approx::abs_diff_eq!(sinc(x), exact, epsilon = 2.0 * f64::EPSILON),
                "x = {x}"
            );
        }
        // both branches agree at the switch point
        let x = 1e-4_f64;
        assert!((sinc(x * (1.0 - 1e-15)) - x.sin() / x).abs() <= 2.0 * f64::EPSILON);
    }

    #[test]
    fn sigma_equals_paper_away_from_zero() {
        let mut worst: f64 = 0.0;
        for &b in &BS {
            for i in 1..=200 {
                let a = -10.0 + 20.0 * (i as f64) / 201.0;
                if a.abs() < 0.05 {
                    continue;
                }
                // the printed forms have rounding error ~ eps/|a|
                let tol = 8.0 * f64::EPSILON * (1.0 + 1.0 / a.abs()) * (1.0 + b.abs());
                let d1 = (sigma1(a, b) - sigma1_paper(a, b)).abs();
                let d2 = (sigma2(a, b) - sigma2_paper(a, b)).abs();
                worst = worst.max(d1).max(d2);
                assert!(d1 <= tol, "sigma1 a={a} b={b}: {d1}");
                assert!(d2 <= tol, "sigma2 a={a} b={b}: {d2}");
            }
        }
        assert!(worst < 1e-14);
    }

    #[test]
    fn sigma_limits_at_zero_are_exact() {
        for &b in &BS {
            for a in [0.0, -0.0] {
                assert_eq!(sigma1(a, b), b.cos(), "sigma1(0,{b})");
                assert_eq!(sigma2(a, b), -b.sin(), "sigma2(0,{b})");
            }
        }
    }

    #[test]
    fn sigma_accurate_for_tiny_a() {
        for &b in &BS {
            for &a in &[1e-300, 1e-16, -1e-16, 1e-12, 1e-8, -1e-5, 1e-4, 3e-4, 1e-3] {
                let (s, c) = series(a);
                let r1 = s * b.cos() + c * b.sin();
                let r2 = c * b.cos() - s * b.sin();
                let d1 = (sigma1(a, b) - r1).abs();
                let d2 = (sigma2(a, b) - r2).abs();
                assert!(d1 <= 3.0 * f64::EPSILON, "sigma1 a={a} b={b}: {d1:e}");
                assert!(d2 <= 3.0 * f64::EPSILON, "sigma2 a={a} b={b}: {d2:e}");
            }
        }
    }

    #[test]
    fn sigma2_is_derivative_of_sigma1_in_b() {
        // eq:sigma2_def: sigma2 = d sigma1 / d b
        let h = 1e-5;
        for &a in &[0.0, 1e-10, 0.7, -2.0] {
            for &b in &BS {
                let fd = (sigma1(a, b + h) - sigma1(a, b - h)) / (2.0 * h);
                assert!(
                    approx::abs_diff_eq!(fd, sigma2(a, b), epsilon = 1e-9),
                    "a={a} b={b}"
                );
            }
        }
    }
}
