// Math calls in f32. With the `std` feature (the default) they go to std's
// f32 methods (the platform libm's `sinf`, ...); without it (the `no_std`
// build) to the `libm` crate's f32 functions. The accuracy of the law built on
// them is measured against the f64 law (docs/f32.md), not assumed.

macro_rules! math1_f32 {
    ($(#[$doc:meta] $name:ident => $libm:ident),* $(,)?) => {$(
        #[$doc]
        #[inline(always)]
        #[must_use]
        pub fn $name(x: f32) -> f32 {
            #[cfg(feature = "std")]
            {
                x.$name()
            }
            #[cfg(not(feature = "std"))]
            {
                libm::$libm(x)
            }
        }
    )*};
}

math1_f32!(
    /// `sin(x)`.
    sin => sinf,
    /// `cos(x)`.
    cos => cosf,
    /// `tan(x)`.
    tan => tanf,
    /// `atan(x)`.
    atan => atanf,
    /// `sqrt(x)` (correctly rounded on every target).
    sqrt => sqrtf,
);

/// `atan2(y, x)`.
#[inline(always)]
#[must_use]
pub fn atan2(y: f32, x: f32) -> f32 {
    #[cfg(feature = "std")]
    {
        y.atan2(x)
    }
    #[cfg(not(feature = "std"))]
    {
        libm::atan2f(y, x)
    }
}

/// `(sin(x), cos(x))` in one call.
#[inline(always)]
#[must_use]
pub fn sin_cos(x: f32) -> (f32, f32) {
    #[cfg(feature = "std")]
    {
        x.sin_cos()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sincosf(x)
    }
}

/// `sin(x) / x` with `sinc(0) == 1` (as [`crate::primitives::sinc`]).
#[inline]
#[must_use]
pub fn sinc(x: f32) -> f32 {
    sinc_of(x, sin(x))
}

/// `sin(x) / x` with `sinc(0) == 1`, given `s = sin(x)` (the IR's
/// `sinc_of`), as [`crate::primitives::sinc_of`]: below `|x| < 2^-13` the
/// Taylor polynomial `1 - x^2/6 + x^4/120` (truncation `x^6/5040`, below
/// `1e-26` relative there), elsewhere `s / x`.
#[inline]
#[must_use]
pub fn sinc_of(x: f32, s: f32) -> f32 {
    if (if x < 0.0 { -x } else { x }) < SINC_SERIES_BELOW {
        let x2 = x * x;
        1.0 - x2 / 6.0 * (1.0 - x2 / 20.0)
    } else {
        s / x
    }
}

/// Below this `|x|`, [`sinc_of`] uses its Taylor polynomial (`2^-13`).
pub const SINC_SERIES_BELOW: f32 = 1.0 / 8192.0;

/// `x^n` by repeated multiplication, left to right, exactly the IR's `powi`
/// (as [`crate::primitives::powi`]).
#[inline]
#[must_use]
pub fn powi(x: f32, n: u32) -> f32 {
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
