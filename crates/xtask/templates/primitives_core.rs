/// `sin(x) / x`, with its removable singularity filled in: `sinc(0) == 1`.
///
/// For `|x| < 2^-13` it evaluates the Taylor polynomial
/// `1 - x^2/6 + x^4/120`, whose truncation error `x^6/5040` is below
/// `1e-26` relative there; elsewhere `libm::sin(x) / x` (libm's `sin` is
/// faithfully rounded, so the quotient is within about 1.5 ulp). Non-finite
/// `x` gives NaN, like `sin`.
#[inline]
#[must_use]
pub fn sinc(x: f64) -> f64 {
    if libm::fabs(x) < SINC_SERIES_BELOW {
        let x2 = x * x;
        1.0 - x2 / 6.0 * (1.0 - x2 / 20.0)
    } else {
        libm::sin(x) / x
    }
}

/// Below this `|x|`, [`sinc`] uses its Taylor polynomial (`2^-13`).
pub const SINC_SERIES_BELOW: f64 = 1.0 / 8192.0;

/// `x^n` by repeated multiplication, left to right: `((x * x) * x) ...`,
/// exactly the IR's `powi`. `n` is at least 2 in the IR; `powi(x, 0) == 1`
/// and `powi(x, 1) == x`.
#[inline]
#[must_use]
pub fn powi(x: f64, n: u32) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let mut acc = x;
    let mut i = 1;
    while i < n {
        acc *= x;
        i += 1;
    }
    acc
}
