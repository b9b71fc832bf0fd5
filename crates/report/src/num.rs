//! The one number formatter for prose (report text, tables, summary lines
//! on stdout). Machine-readable outputs (CSV, JSON, replay commands) do not
//! use it: they keep full precision (Rust's `{}` for `f64` is the shortest
//! form that reads back to the same value).

/// `x` to `digits` significant digits (at least 1) for a person to read:
/// plain decimals for `1e-3 <= |x| < 1e5` (`0.00123`, `12.3`, `30`),
/// otherwise a short exponent (`3.2e-5`, `1e8`, `-1.23e10`); trailing
/// zeros dropped, never a negative zero (`-0.0` prints `0`). Non-finite
/// values print as an em dash (NaN: nothing to show), `inf` or `-inf`.
#[must_use]
pub fn sig(x: f64, digits: usize) -> String {
    let digits = digits.max(1);
    if x.is_nan() {
        return "\u{2014}".to_owned();
    }
    if x.is_infinite() {
        return if x > 0.0 { "inf" } else { "-inf" }.to_owned();
    }
    if x == 0.0 {
        return "0".to_owned();
    }
    // The exponent after rounding to `digits` (9.996 at 3 digits is 1.00e1).
    let e_form = format!("{:.*e}", digits - 1, x);
    let (mantissa, exp) = e_form.split_once('e').unwrap_or((e_form.as_str(), "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if (-3..5).contains(&exp) {
        let digits = i32::try_from(digits).unwrap_or(17);
        match usize::try_from(digits - 1 - exp) {
            Ok(decimals) => trim_zeros(&format!("{x:.decimals$}")),
            // More integer digits than significant ones (12345 at 3 digits):
            // the rounded mantissa scaled back, printed without decimals.
            Err(_) => {
                let m: f64 = mantissa.parse().unwrap_or(x);
                format!("{:.0}", m * 10f64.powi(exp))
            }
        }
    } else {
        format!("{}e{exp}", trim_zeros(mantissa))
    }
}

/// [`sig`] with 3 significant digits: the default for prose.
#[must_use]
pub fn num(x: f64) -> String {
    sig(x, 3)
}

/// [`num`] for an optional value; `None` prints as an em dash.
#[must_use]
pub fn num_opt(x: Option<f64>) -> String {
    x.map_or_else(|| "\u{2014}".to_owned(), num)
}

/// A tick label of a logarithmic axis: powers of ten as `1e8`, `1e-5`
/// (`0.01` to `100` plainly), other ticks with two significant digits
/// (`2e8`). Rounds away the float noise of the axis' tick values
/// (`999999999999.9` is `1e12`).
#[must_use]
pub fn log_tick(x: f64) -> String {
    if !(x.is_finite() && x > 0.0) {
        return sig(x, 2);
    }
    let e_form = format!("{x:.1e}");
    let (mantissa, exp) = e_form.split_once('e').unwrap_or((e_form.as_str(), "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if (-2..=2).contains(&exp) {
        sig(x, 2)
    } else {
        format!("{}e{exp}", trim_zeros(mantissa))
    }
}

/// A value on a linear axis (or in a figure's legend) whose scale is
/// `span`: [`num`], but the float noise of a zero (`-2.22e-16` on an axis
/// of span 2, `cos(pi/2)`) prints as `0`.
#[must_use]
pub fn linear_tick(x: f64, span: f64) -> String {
    if x.abs() <= 1e-9 * span.abs() {
        "0".to_owned()
    } else {
        num(x)
    }
}

/// `x` exactly, for commands and machine-readable text: the shorter of
/// Rust's `{}` and `{:e}` forms, both of which read back to the same `f64`
/// (`1e-9`, not `0.000000001`; `0.6`, not `6e-1`).
#[must_use]
pub fn exact(x: f64) -> String {
    let (plain, sci) = (format!("{x}"), format!("{x:e}"));
    if sci.len() < plain.len() {
        sci
    } else {
        plain
    }
}

fn trim_zeros(s: &str) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_owned()
    } else {
        s.to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_range_uses_significant_digits() {
        assert_eq!(num(12.345), "12.3");
        assert_eq!(num(0.001_234_5), "0.00123");
        assert_eq!(num(30.0), "30");
        assert_eq!(num(12_345.0), "12300");
        assert_eq!(num(1.0), "1");
        assert_eq!(num(-2.5), "-2.5");
        assert_eq!(sig(1.234_567, 5), "1.2346");
    }

    #[test]
    fn exponents_are_short() {
        assert_eq!(num(3.2e-5), "3.2e-5");
        assert_eq!(num(3.2e89), "3.2e89");
        assert_eq!(num(1e8), "1e8");
        assert_eq!(num(123_456.0), "1.23e5");
        assert_eq!(num(-7.8e44), "-7.8e44");
        assert_eq!(num(1e-300), "1e-300");
        assert_eq!(num(1e308), "1e308");
        assert_eq!(num(f64::MIN_POSITIVE / 1e10), "2.23e-318");
        assert!(!num(3.2e-5).contains("3.2000"));
    }

    #[test]
    fn rounding_carries_into_the_exponent() {
        assert_eq!(num(9.9996), "10");
        assert_eq!(num(99_999.0), "1e5");
        assert_eq!(num(0.000_999_9), "0.001");
    }

    #[test]
    fn no_negative_zero_and_non_finite_values_are_named() {
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(0.0), "0");
        assert_eq!(num(f64::NAN), "\u{2014}");
        assert_eq!(num(f64::NEG_INFINITY), "-inf");
        assert_eq!(num(f64::INFINITY), "inf");
        assert_eq!(num_opt(None), "\u{2014}");
        assert_eq!(num_opt(Some(0.5)), "0.5");
        // A tiny negative value keeps its sign and digits (not "-0.000").
        assert_eq!(num(-1e-20), "-1e-20");
    }

    #[test]
    fn log_ticks_are_powers_of_ten() {
        assert_eq!(log_tick(1e8), "1e8");
        assert_eq!(log_tick(100_000_000.0), "1e8");
        assert_eq!(log_tick(999_999_999_999.9), "1e12");
        assert_eq!(log_tick(9_999_999_999e-5), "1e5");
        assert_eq!(log_tick(1e-5), "1e-5");
        assert_eq!(log_tick(0.1), "0.1");
        assert_eq!(log_tick(1.0), "1");
        assert_eq!(log_tick(100.0), "100");
        assert_eq!(log_tick(1000.0), "1e3");
        assert_eq!(log_tick(2e8), "2e8");
    }

    #[test]
    fn exact_is_short_and_reads_back() {
        for x in [1e-9, 0.6, 100_000.0, 1e300, 0.1 + 0.2, -2.5e-7, 60.0] {
            let s = exact(x);
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{s}");
        }
        assert_eq!(exact(1e-9), "1e-9");
        assert_eq!(exact(0.6), "0.6");
        assert_eq!(exact(60.0), "60");
        assert_eq!(exact(1e20), "1e20");
    }

    #[test]
    fn linear_ticks_snap_float_noise_to_zero() {
        assert_eq!(linear_tick(-2.22e-16, 2.0), "0");
        assert_eq!(linear_tick(-4.33e-17, 1.0), "0");
        assert_eq!(linear_tick(-0.2, 2.0), "-0.2");
        assert_eq!(linear_tick(3e-12, 1e-10), "3e-12");
    }
}
