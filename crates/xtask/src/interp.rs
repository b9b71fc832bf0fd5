//! A small f64 interpreter for the IR, with the same evaluation order and the
//! same primitives as the printed Rust (n-ary `add`/`mul` are left folds,
//! `powi` is repeated multiplication, `sinc` is the generated crate's own
//! code, included from `templates/primitives_core.rs`). Used by tests, and
//! handy for checking an IR by hand (`cargo xtask eval`).

use std::collections::BTreeMap;

use crate::ir::{Expr, Func1, Function};
use crate::primitives;
use crate::Error;

/// Evaluate an expression in an environment of already-bound names.
pub fn eval_expr(e: &Expr, env: &BTreeMap<&str, f64>) -> Result<f64, Error> {
    Ok(match e {
        Expr::Var(v) => *env
            .get(v.as_str())
            .ok_or_else(|| Error::msg(format!("unbound variable `{v}`")))?,
        Expr::Num { p, q } => *p as f64 / *q as f64,
        Expr::Add(xs) => fold(xs, env, |a, b| a + b)?,
        Expr::Mul(xs) => fold(xs, env, |a, b| a * b)?,
        Expr::Neg(x) => -eval_expr(x, env)?,
        Expr::Div(a, b) => eval_expr(a, env)? / eval_expr(b, env)?,
        Expr::Powi(x, n) => primitives::powi(eval_expr(x, env)?, *n),
        Expr::Call1(f, x) => {
            let x = eval_expr(x, env)?;
            match f {
                Func1::Sqrt => libm::sqrt(x),
                Func1::Sin => libm::sin(x),
                Func1::Cos => libm::cos(x),
                Func1::Tan => libm::tan(x),
                Func1::Atan => libm::atan(x),
                Func1::Sinc => primitives::sinc(x),
                Func1::Dsinc => primitives::dsinc(x),
            }
        }
        Expr::Atan2(y, x) => libm::atan2(eval_expr(y, env)?, eval_expr(x, env)?),
        Expr::SincOf(x, s) => primitives::sinc_of(eval_expr(x, env)?, eval_expr(s, env)?),
    })
}

fn fold(xs: &[Expr], env: &BTreeMap<&str, f64>, op: fn(f64, f64) -> f64) -> Result<f64, Error> {
    let (first, rest) = xs
        .split_first()
        .ok_or_else(|| Error::msg("empty n-ary operation"))?;
    rest.iter().try_fold(eval_expr(first, env)?, |acc, x| {
        Ok(op(acc, eval_expr(x, env)?))
    })
}

/// Evaluate a function: `inputs` in signature order, outputs in `outputs` order.
pub fn eval_function(f: &Function, inputs: &[f64]) -> Result<Vec<f64>, Error> {
    if inputs.len() != f.inputs.len() {
        return Err(Error::msg(format!(
            "`{}` takes {} inputs, got {}",
            f.name,
            f.inputs.len(),
            inputs.len()
        )));
    }
    let mut env: BTreeMap<&str, f64> = f
        .inputs
        .iter()
        .map(String::as_str)
        .zip(inputs.iter().copied())
        .collect();
    for (name, e) in &f.body {
        let v = eval_expr(e, &env)?;
        env.insert(name, v);
    }
    f.results.iter().map(|(_, e)| eval_expr(e, &env)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn interpreter_evaluates_like_the_printed_code() {
        let f = Function::from_json(&json!({
            "name": "f", "summary": "s", "doc": [], "equations": [],
            "inputs": ["a", "b"], "outputs": ["u", "w"],
            "body": [
                ["x0", ["add", "a", ["neg", "b"], ["num", "1/2"]]],
                ["x1", ["mul", ["num", "-1"], "x0", ["powi", "b", 3]]],
                ["x2", ["div", ["sinc", "a"], ["sqrt", ["add", "b", ["num", "4"]]]]]
            ],
            "results": [
                ["u", ["atan2", "x1", "x2"]],
                ["w", ["add", ["cos", "a"], ["tan", "b"], ["atan", "x0"], ["sin", "x2"]]]
            ],
            "op_counts": {}
        }))
        .unwrap();
        let (a, b) = (0.7_f64, -1.3_f64);
        let out = eval_function(&f, &[a, b]).unwrap();
        // The same computation written by hand in the printed form.
        let x0 = a - b + 0.5;
        let x1 = -(x0 * (b * b * b));
        let x2 = (libm::sin(a) / a) / libm::sqrt(b + 4.0);
        assert_eq!(out[0], libm::atan2(x1, x2));
        assert_eq!(
            out[1],
            libm::cos(a) + libm::tan(b) + libm::atan(x0) + libm::sin(x2)
        );
        // sinc at 0 is exactly 1, not NaN
        let g = Function::from_json(&json!({
            "name": "g", "summary": "s", "doc": [], "equations": [],
            "inputs": ["a"], "outputs": ["u"], "body": [],
            "results": [["u", ["sinc", "a"]]], "op_counts": {}
        }))
        .unwrap();
        assert_eq!(eval_function(&g, &[0.0]).unwrap(), vec![1.0]);
        assert!(eval_function(&g, &[0.0, 1.0]).is_err());
    }

    #[test]
    fn dsinc_accuracy() {
        // Against the series sum_{n>=1} (-1)^n 2n x^(2n-1) / (2n+1)! summed
        // to 20 terms (converges fast for |x| <= 4), term by term.
        let series = |x: f64| {
            let mut term = x; // x^(2n-1)
            let mut fact = 6.0; // (2n+1)! for n = 1
            let mut sum = 0.0;
            for n in 1..=20 {
                let nn = f64::from(n);
                let sign = if n % 2 == 1 { -1.0 } else { 1.0 };
                sum += sign * 2.0 * nn * term / fact;
                term *= x * x;
                fact *= (2.0 * nn + 2.0) * (2.0 * nn + 3.0);
            }
            sum
        };
        let mut x = 1e-300;
        while x < 4.0 {
            for s in [x, -x] {
                let got = primitives::dsinc(s);
                let want = series(s);
                // 1e-14 relative: the quotient branch (|x| >= 1/2) cancels by
                // up to a factor of 12 at |x| = 1/2.
                assert!(
                    (got - want).abs() <= 1e-14 * want.abs(),
                    "x = {s}: {got} vs {want}"
                );
            }
            x *= 1.37;
        }
        assert_eq!(primitives::dsinc(0.0), 0.0);
        assert!(primitives::dsinc(f64::INFINITY).is_nan());
        assert!(primitives::dsinc(f64::NAN).is_nan());
        // dsinc is the derivative: a central difference of sinc agrees.
        for x in [0.3, 0.5, 1.7, -2.2] {
            let h = 1e-6;
            let fd = (primitives::sinc(x + h) - primitives::sinc(x - h)) / (2.0 * h);
            assert!((primitives::dsinc(x) - fd).abs() < 1e-8, "x = {x}");
            // and the companion: it is not sinc itself
            assert!((primitives::sinc(x) - fd).abs() > 1e-3, "x = {x}");
        }
    }

    #[test]
    fn sinc_accuracy() {
        // Against an independent evaluation: for |x| >= 2^-13 the Taylor series
        // to x^12 in f64 is accurate to < 1 ulp up to |x| = 0.5.
        let series = |x: f64| {
            let x2 = x * x;
            let mut term = 1.0;
            let mut sum = 1.0;
            for k in 1..=8 {
                term *= -x2 / f64::from((2 * k) * (2 * k + 1));
                sum += term;
            }
            sum
        };
        let mut x = 1e-300;
        while x < 0.5 {
            for s in [x, -x] {
                let got = primitives::sinc(s);
                let want = series(s);
                assert!(
                    (got - want).abs() <= 4.0 * f64::EPSILON * want.abs(),
                    "x = {s}: {got} vs {want}"
                );
            }
            x *= 1.37;
        }
        assert_eq!(primitives::sinc(0.0), 1.0);
        assert_eq!(primitives::sinc(-0.0), 1.0);
        assert!(primitives::sinc(f64::INFINITY).is_nan());
        assert!(primitives::sinc(f64::NAN).is_nan());
        assert!(primitives::sinc(core::f64::consts::PI).abs() < 1e-16);
        assert_eq!(primitives::powi(1.5, 3), 1.5 * 1.5 * 1.5);
        assert_eq!(primitives::powi(-2.0, 2), 4.0);
        assert_eq!(primitives::powi(3.0, 0), 1.0);
    }

    /// The f32 `sinc_of` against the f64 one: within 2 f32 ulp from 1e-30 to
    /// 0.5 (series branch and quotient branch), exact at 0.
    #[test]
    fn f32_sinc_and_powi() {
        use crate::primitives_f32 as p32;
        let mut x = 1e-30f32;
        while x < 0.5 {
            for s in [x, -x] {
                let got = p32::sinc_of(s, p32::sin(s));
                let want = primitives::sinc(f64::from(s));
                assert!(
                    (f64::from(got) - want).abs() <= 2.0 * f64::from(f32::EPSILON) * want.abs(),
                    "x = {s}: {got} vs {want}"
                );
            }
            x *= 1.37;
        }
        assert_eq!(p32::sinc_of(0.0, 0.0), 1.0);
        assert_eq!(p32::powi(1.5, 3), 1.5 * 1.5 * 1.5);
        assert_eq!(p32::powi(3.0, 0), 1.0);
        let (s, c) = p32::sin_cos(0.5);
        assert!(
            (s - p32::sin(0.5)).abs() <= f32::EPSILON && (c - p32::cos(0.5)).abs() <= f32::EPSILON
        );
    }
}
