// Math calls. The transcendental functions go to the `libm` crate in every
// build (with or without the `std` feature): on x86-64 Linux it measured
// faster than std's f64 methods, which call the platform libm (glibc 2.36:
// sin, cos, atan about 0.78 of the time, and `libm::sincos` one call where
// std's `sin_cos` is two; `cargo run --release -p nh3d-bench --bin
// law_bench`, "math micro-benchmark"), and std and no_std builds then give
// bit-identical results. `sqrt` is the correctly rounded hardware
// instruction either way. libm is faithfully rounded; the conformance suite
// checks the law against 50-digit reference values.

macro_rules! math1 {
    ($(#[$doc:meta] $name:ident),* $(,)?) => {$(
        #[$doc]
        #[inline(always)]
        #[must_use]
        pub fn $name(x: f64) -> f64 {
            libm::$name(x)
        }
    )*};
}

math1!(
    /// `sin(x)`.
    sin,
    /// `cos(x)`.
    cos,
    /// `tan(x)`.
    tan,
    /// `atan(x)`.
    atan,
);

macro_rules! math1_std {
    ($(#[$doc:meta] $name:ident),* $(,)?) => {$(
        #[$doc]
        #[inline(always)]
        #[must_use]
        pub fn $name(x: f64) -> f64 {
            #[cfg(feature = "std")]
            {
                x.$name()
            }
            #[cfg(not(feature = "std"))]
            {
                libm::$name(x)
            }
        }
    )*};
}

math1_std!(
    /// `sqrt(x)` (correctly rounded on every target).
    sqrt,
);

/// `atan2(y, x)`.
#[inline(always)]
#[must_use]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// `(sin(x), cos(x))` in one call (`libm::sincos`: one argument reduction).
#[inline(always)]
#[must_use]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// `sin(x) / x`, with its removable singularity filled in: `sinc(0) == 1`.
///
/// For `|x| < 2^-13` it evaluates the Taylor polynomial
/// `1 - x^2/6 + x^4/120`, whose truncation error `x^6/5040` is below
/// `1e-26` relative there; elsewhere `sin(x) / x` (`sin` is faithfully
/// rounded, so the quotient is within about 1.5 ulp). Non-finite `x` gives
/// NaN, like `sin`.
#[inline]
#[must_use]
pub fn sinc(x: f64) -> f64 {
    sinc_of(x, sin(x))
}

/// [`sinc`]`(x)` when `s = sin(x)` is already known (the IR's `sinc_of`):
/// saves the second sine.
#[inline]
#[must_use]
pub fn sinc_of(x: f64, s: f64) -> f64 {
    if (if x < 0.0 { -x } else { x }) < SINC_SERIES_BELOW {
        let x2 = x * x;
        1.0 - x2 / 6.0 * (1.0 - x2 / 20.0)
    } else {
        s / x
    }
}

/// Below this `|x|`, [`sinc`] uses its Taylor polynomial (`2^-13`).
pub const SINC_SERIES_BELOW: f64 = 1.0 / 8192.0;

/// The derivative of [`sinc`]: `(x cos(x) - sin(x)) / x^2`, with `dsinc(0) == 0`
/// (the closed-loop Jacobian's IR op `dsinc`).
///
/// The quotient cancels near 0 (numerator about `-x^3/3`), so for
/// `|x| < 1/2` it evaluates the Taylor series
/// `sum_{n>=1} (-1)^n 2n x^(2n-1) / (2n+1)!` to `x^13`, whose truncation
/// error (the `x^15` term) is below `2e-17` relative there; elsewhere the
/// quotient, where the cancellation costs at most a factor of 12 (at
/// `|x| = 1/2`). Non-finite `x` gives NaN.
#[inline]
#[must_use]
pub fn dsinc(x: f64) -> f64 {
    if (if x < 0.0 { -x } else { x }) < DSINC_SERIES_BELOW {
        let x2 = x * x;
        // Horner form of -x/3 + x^3/30 - x^5/840 + x^7/45360 - x^9/3991680
        // + x^11/518918400 - x^13/93405312000.
        let p = -1.0 / 93_405_312_000.0;
        let p = p * x2 + 1.0 / 518_918_400.0;
        let p = p * x2 - 1.0 / 3_991_680.0;
        let p = p * x2 + 1.0 / 45_360.0;
        let p = p * x2 - 1.0 / 840.0;
        let p = p * x2 + 1.0 / 30.0;
        let p = p * x2 - 1.0 / 3.0;
        p * x
    } else {
        let (s, c) = sin_cos(x);
        (x * c - s) / (x * x)
    }
}

/// Below this `|x|`, [`dsinc`] uses its Taylor series (`1/2`).
pub const DSINC_SERIES_BELOW: f64 = 0.5;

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
