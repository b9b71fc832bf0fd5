//! IR expression -> Rust expression text.
//!
//! The printer is the project's own (not sympy's `rust_code`, which drops
//! parentheses in products of sums). It prints the *same floating-point
//! evaluation* as the IR: n-ary `add`/`mul` are left folds, so a nested sum or
//! product keeps its parentheses (`a * (b * c)`), and only rewrites that are
//! exact in IEEE 754 arithmetic are applied:
//!
//! * `a + (-b)` is printed `a - b` (also for `-2 * b`, `-b / c`, negative
//!   constants): `a + (-b) == a - b` exactly, and negation commutes exactly
//!   with `*` and `/`;
//! * a leading factor `1` is dropped and a leading factor `-1` becomes a
//!   negation (`1 * x == x`, `-1 * x == -x` exactly).
//!
//! Parentheses are minimal under Rust precedence (unary `-` > `*` `/` > `+`
//! `-`, binary operators left associative), except that a negation is never
//! printed directly after another minus sign (`-(-x)`, `a - (-b)`).

use crate::ir::Expr;
use crate::Error;

/// Precedence level of a printed expression.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Level {
    /// `a + b`, `a - b`
    Sum,
    /// `a * b`, `a / b`
    Prod,
    /// `-a` (also a negative literal)
    Unary,
    /// variables, calls, non-negative literals, parenthesised expressions
    Atom,
}

/// Print an f64 literal for the exact rational `p/q` (`q > 0`): the nearest
/// f64, shortest round-trip form, always with a decimal point or an exponent.
/// Errors if `p` or `q` is not exactly representable as an f64 (then `p / q`
/// in f64 would not be correctly rounded).
pub fn rational_literal(p: i128, q: i128) -> Result<String, Error> {
    if q <= 0 {
        return Err(Error::msg(format!(
            "rational {p}/{q}: denominator must be positive"
        )));
    }
    let exact = |n: i128| n.unsigned_abs() <= (1u128 << 100) && (n as f64) as i128 == n;
    if !exact(p) || !exact(q) {
        return Err(Error::msg(format!(
            "rational {p}/{q}: numerator or denominator is not exactly representable as f64, \
             so p as f64 / q as f64 would not be the correctly rounded value"
        )));
    }
    let v = p as f64 / q as f64;
    if !v.is_finite() {
        return Err(Error::msg(format!("rational {p}/{q} overflows f64")));
    }
    let mag = format!("{:?}", v.abs());
    debug_assert!(mag.contains('.') || mag.contains('e'));
    Ok(if p < 0 { format!("-{mag}") } else { mag })
}

/// Print an f32 literal for the exact rational `p/q` (`q > 0`): the nearest
/// f32, shortest round-trip form. Errors if `p` or `q` is not exactly
/// representable as an f32 (then `p / q` in f32 would not be correctly
/// rounded). Printing the f64 literal into f32 code instead would round twice
/// (p/q -> f64 -> f32), which is not always the nearest f32.
pub fn rational_literal_f32(p: i128, q: i128) -> Result<String, Error> {
    if q <= 0 {
        return Err(Error::msg(format!(
            "rational {p}/{q}: denominator must be positive"
        )));
    }
    let exact = |n: i128| n.unsigned_abs() <= (1u128 << 100) && (n as f32) as i128 == n;
    if !exact(p) || !exact(q) {
        return Err(Error::msg(format!(
            "rational {p}/{q}: numerator or denominator is not exactly representable as f32, \
             so p as f32 / q as f32 would not be the correctly rounded value"
        )));
    }
    let v = p as f32 / q as f32;
    if !v.is_finite() {
        return Err(Error::msg(format!("rational {p}/{q} overflows f32")));
    }
    let mag = format!("{:?}", v.abs());
    Ok(if p < 0 { format!("-{mag}") } else { mag })
}

/// The floating-point type the printed code computes in (it decides how
/// literals are printed; everything else is the same text).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Float {
    /// `f64`, the generated crate's main API.
    F64,
    /// `f32`, the single-precision module `nh3d_generated::single`.
    F32,
}

impl Float {
    /// The Rust type name.
    pub fn rust_type(self) -> &'static str {
        match self {
            Float::F64 => "f64",
            Float::F32 => "f32",
        }
    }
}

/// Print an IR expression as a Rust expression. Variables are printed through
/// `ident` (IR name -> Rust identifier).
pub fn print_expr(
    e: &Expr,
    ident: &dyn Fn(&str) -> Result<String, Error>,
) -> Result<String, Error> {
    print_expr_as(e, ident, Float::F64)
}

/// [`print_expr`] for code computing in `float`.
pub fn print_expr_as(
    e: &Expr,
    ident: &dyn Fn(&str) -> Result<String, Error>,
    float: Float,
) -> Result<String, Error> {
    Ok(Printer { ident, float }.print(e)?.0)
}

struct Printer<'a> {
    ident: &'a dyn Fn(&str) -> Result<String, Error>,
    float: Float,
}

/// If `e` is "negative at the front" (`-x`, a negative constant, a product or
/// quotient whose leading factor is), return the expression with that sign
/// removed, so that `a + e` can be printed `a - abs`.
fn split_negative(e: &Expr) -> Option<Expr> {
    match e {
        Expr::Neg(x) => Some((**x).clone()),
        Expr::Num { p, q } if *p < 0 => Some(Expr::Num { p: -p, q: *q }),
        Expr::Mul(xs) => {
            let (first, rest) = xs.split_first()?;
            let abs = split_negative(first)?;
            let mut v = vec![abs];
            v.extend(rest.iter().cloned());
            Some(Expr::Mul(v))
        }
        Expr::Div(a, b) => Some(Expr::Div(Box::new(split_negative(a)?), b.clone())),
        _ => None,
    }
}

fn is_num(e: &Expr, value: i128) -> bool {
    matches!(e, Expr::Num { p, q } if *p == value * *q)
}

impl Printer<'_> {
    fn wrap(&self, e: &Expr, min: Level) -> Result<String, Error> {
        let (s, level) = self.print(e)?;
        Ok(if level < min { format!("({s})") } else { s })
    }

    fn call(&self, f: &str, args: &[&Expr]) -> Result<(String, Level), Error> {
        let args = args
            .iter()
            .map(|a| Ok(self.print(a)?.0))
            .collect::<Result<Vec<_>, Error>>()?;
        Ok((format!("{f}({})", args.join(", ")), Level::Atom))
    }

    fn print(&self, e: &Expr) -> Result<(String, Level), Error> {
        match e {
            Expr::Var(v) => Ok(((self.ident)(v)?, Level::Atom)),
            Expr::Num { p, q } => {
                let s = match self.float {
                    Float::F64 => rational_literal(*p, *q)?,
                    Float::F32 => rational_literal_f32(*p, *q)?,
                };
                let level = if *p < 0 { Level::Unary } else { Level::Atom };
                Ok((s, level))
            }
            Expr::Add(xs) => {
                let (first, rest) = xs.split_first().ok_or_else(|| Error::msg("empty `add`"))?;
                let mut s = self.wrap(first, Level::Sum)?;
                for x in rest {
                    match split_negative(x) {
                        Some(abs) => {
                            s.push_str(" - ");
                            s.push_str(&self.right_operand(&abs, Level::Prod)?);
                        }
                        None => {
                            s.push_str(" + ");
                            s.push_str(&self.right_operand(x, Level::Prod)?);
                        }
                    }
                }
                Ok((s, Level::Sum))
            }
            Expr::Mul(xs) => {
                match xs.split_first() {
                    // 1 * x == x and -1 * x == -x exactly.
                    Some((first, rest)) if !rest.is_empty() && is_num(first, 1) => {
                        return self.print(&product(rest));
                    }
                    Some((first, rest)) if !rest.is_empty() && is_num(first, -1) => {
                        return self.print(&Expr::Neg(Box::new(product(rest))));
                    }
                    _ => {}
                }
                let (first, rest) = xs.split_first().ok_or_else(|| Error::msg("empty `mul`"))?;
                let mut s = self.wrap(first, Level::Prod)?;
                for x in rest {
                    s.push_str(" * ");
                    s.push_str(&self.wrap(x, Level::Unary)?);
                }
                Ok((s, Level::Prod))
            }
            Expr::Div(a, b) => {
                let s = format!(
                    "{} / {}",
                    self.wrap(a, Level::Prod)?,
                    self.wrap(b, Level::Unary)?
                );
                Ok((s, Level::Prod))
            }
            Expr::Neg(x) => Ok((format!("-{}", self.wrap(x, Level::Atom)?), Level::Unary)),
            Expr::Powi(x, n) => {
                let (base, _) = self.print(x)?;
                Ok((format!("primitives::powi({base}, {n})"), Level::Atom))
            }
            Expr::Call1(f, x) => {
                // Every math call goes through `primitives`, which routes it to
                // std (feature `std`, the platform libm) or to the `libm` crate.
                let path = format!("primitives::{}", f.op());
                self.call(&path, &[x])
            }
            Expr::Atan2(y, x) => self.call("primitives::atan2", &[y, x]),
            Expr::SincOf(x, s) => self.call("primitives::sinc_of", &[x, s]),
        }
    }

    /// Right operand of `+`/`-`: at least `min`, and never a bare negation
    /// (no `a - -b`).
    fn right_operand(&self, e: &Expr, min: Level) -> Result<String, Error> {
        let (s, level) = self.print(e)?;
        Ok(if level < min || level == Level::Unary {
            format!("({s})")
        } else {
            s
        })
    }
}

/// The product of `xs` (a single factor is itself).
fn product(xs: &[Expr]) -> Expr {
    match xs {
        [x] => x.clone(),
        _ => Expr::Mul(xs.to_vec()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::{parse_expr, Function};
    use serde_json::json;

    fn p(v: serde_json::Value) -> String {
        let e = parse_expr(&v).expect("parse");
        print_expr(&e, &|s: &str| Ok(s.to_owned())).expect("print")
    }

    #[test]
    fn precedence() {
        assert_eq!(p(json!(["add", "a", "b", "c"])), "a + b + c");
        assert_eq!(p(json!(["add", "a", ["add", "b", "c"]])), "a + (b + c)");
        assert_eq!(p(json!(["add", ["add", "a", "b"], "c"])), "a + b + c");
        assert_eq!(p(json!(["mul", ["add", "a", "b"], "c"])), "(a + b) * c");
        assert_eq!(p(json!(["mul", "c", ["add", "a", "b"]])), "c * (a + b)");
        assert_eq!(p(json!(["mul", "a", ["mul", "b", "c"]])), "a * (b * c)");
        assert_eq!(p(json!(["mul", ["mul", "a", "b"], "c"])), "a * b * c");
        assert_eq!(p(json!(["div", "a", ["mul", "b", "c"]])), "a / (b * c)");
        assert_eq!(p(json!(["div", ["div", "a", "b"], "c"])), "a / b / c");
        assert_eq!(p(json!(["div", "a", ["div", "b", "c"]])), "a / (b / c)");
        assert_eq!(p(json!(["div", ["mul", "a", "b"], "c"])), "a * b / c");
        assert_eq!(p(json!(["mul", ["div", "a", "b"], "c"])), "a / b * c");
        assert_eq!(p(json!(["mul", "c", ["div", "a", "b"]])), "c * (a / b)");
        assert_eq!(
            p(json!(["div", ["add", "a", "b"], ["add", "c", "d"]])),
            "(a + b) / (c + d)"
        );
        assert_eq!(
            p(json!(["add", ["mul", "a", "b"], ["div", "c", "d"]])),
            "a * b + c / d"
        );
        assert_eq!(
            p(json!(["sqrt", ["add", "a", "b"]])),
            "primitives::sqrt(a + b)"
        );
        assert_eq!(
            p(json!(["powi", ["add", "a", "b"], 3])),
            "primitives::powi(a + b, 3)"
        );
        assert_eq!(
            p(json!(["mul", "a", ["powi", "b", 2]])),
            "a * primitives::powi(b, 2)"
        );
    }

    #[test]
    fn subtraction_and_negation() {
        assert_eq!(p(json!(["add", "a", ["neg", "b"]])), "a - b");
        assert_eq!(p(json!(["add", ["neg", "a"], "b"])), "-a + b");
        assert_eq!(
            p(json!(["add", "a", ["neg", ["add", "b", "c"]]])),
            "a - (b + c)"
        );
        assert_eq!(
            p(json!(["add", "a", ["neg", ["mul", "b", "c"]]])),
            "a - b * c"
        );
        assert_eq!(
            p(json!(["add", "a", ["mul", ["num", "-2"], "b"]])),
            "a - 2.0 * b"
        );
        assert_eq!(p(json!(["add", "a", ["num", "-1/2"]])), "a - 0.5");
        assert_eq!(
            p(json!(["add", "a", ["div", ["neg", "b"], "c"]])),
            "a - b / c"
        );
        assert_eq!(p(json!(["neg", ["add", "a", "b"]])), "-(a + b)");
        assert_eq!(p(json!(["neg", ["mul", "a", "b"]])), "-(a * b)");
        assert_eq!(p(json!(["neg", "a"])), "-a");
        assert_eq!(p(json!(["neg", ["sin", "a"]])), "-primitives::sin(a)");
        assert_eq!(p(json!(["mul", ["neg", "a"], "b"])), "-a * b");
        assert_eq!(p(json!(["mul", "a", ["neg", "b"]])), "a * -b");
        assert_eq!(p(json!(["mul", ["num", "-1"], "a", "b"])), "-(a * b)");
        assert_eq!(p(json!(["mul", ["num", "-1"], "a"])), "-a");
        assert_eq!(p(json!(["mul", ["num", "1"], "a"])), "a");
        assert_eq!(p(json!(["add", "c", ["mul", ["num", "-1"], "a"]])), "c - a");
    }

    #[test]
    fn nested_negation_never_prints_double_minus() {
        assert_eq!(p(json!(["neg", ["neg", "a"]])), "-(-a)");
        assert_eq!(p(json!(["neg", ["num", "-3"]])), "-(-3.0)");
        assert_eq!(p(json!(["add", "a", ["neg", ["neg", "b"]]])), "a - (-b)");
        assert_eq!(p(json!(["add", "a", ["neg", ["num", "-2"]]])), "a - (-2.0)");
        let nested = p(json!(["neg", ["neg", ["neg", "a"]]]));
        assert_eq!(nested, "-(-(-a))");
        assert!(!nested.contains("--"));
    }

    #[test]
    fn literals() {
        assert_eq!(rational_literal(1, 2).unwrap(), "0.5");
        assert_eq!(rational_literal(3, 1).unwrap(), "3.0");
        assert_eq!(rational_literal(0, 1).unwrap(), "0.0");
        assert_eq!(rational_literal(-1, 3).unwrap(), "-0.3333333333333333");
        assert_eq!(rational_literal(1, 10_000_000).unwrap(), "1e-7");
        assert_eq!(
            rational_literal(1 << 70, 1).unwrap(),
            "1.1805916207174113e21"
        );
        // correctly rounded: parses back to p as f64 / q as f64
        for (num, den) in [
            (1, 3),
            (2, 3),
            (-7, 9),
            (22, 7),
            (1, 1 << 40),
            (123_456_789, 1000),
        ] {
            let s = rational_literal(num, den).unwrap();
            assert!(s.contains('.') || s.contains('e'), "{s}");
            let back: f64 = s.parse().unwrap();
            assert_eq!(back, num as f64 / den as f64);
        }
        // not exactly representable -> error
        assert!(rational_literal((1 << 53) + 1, 1).is_err());
        assert!(rational_literal(1, (1 << 60) + 1).is_err());
        assert!(rational_literal(1, 0).is_err());
        assert!(crate::ir::parse_rational("1/0").is_err());
        assert!(crate::ir::parse_rational("x").is_err());
        assert_eq!(crate::ir::parse_rational("3/-4").unwrap(), (-3, 4));
    }

    /// f32 literals: the nearest f32 of p/q, shortest form; the f64 literal
    /// printed into f32 code would round twice. Refused when p or q is not
    /// an exact f32.
    #[test]
    fn f32_literals() {
        assert_eq!(rational_literal_f32(1, 2).unwrap(), "0.5");
        assert_eq!(rational_literal_f32(-3, 1).unwrap(), "-3.0");
        assert_eq!(rational_literal_f32(1, 3).unwrap(), "0.33333334");
        assert_eq!(
            rational_literal_f32(1, 3).unwrap().parse::<f32>().unwrap(),
            1.0 / 3.0
        );
        assert!(rational_literal_f32((1 << 24) + 1, 1).is_err());
        assert!(rational_literal_f32(1, 0).is_err());
        let e = parse_expr(&json!(["add", "a", ["num", "1/3"]])).expect("parse");
        let ident = |s: &str| Ok(s.to_owned());
        assert_eq!(
            print_expr_as(&e, &ident, Float::F32).unwrap(),
            "a + 0.33333334"
        );
        assert_eq!(print_expr(&e, &ident).unwrap(), "a + 0.3333333333333333");
    }

    #[test]
    fn negative_constants() {
        assert_eq!(p(json!(["num", "-1/2"])), "-0.5");
        assert_eq!(p(json!(["mul", ["num", "-1/2"], "a"])), "-0.5 * a");
        assert_eq!(p(json!(["mul", "a", ["num", "-1/2"]])), "a * -0.5");
        assert_eq!(p(json!(["div", "a", ["num", "-4"]])), "a / -4.0");
        assert_eq!(
            p(json!(["powi", ["num", "-2"], 2])),
            "primitives::powi(-2.0, 2)"
        );
        assert_eq!(p(json!(["add", ["num", "-1"], "a"])), "-1.0 + a");
    }

    #[test]
    fn calls() {
        assert_eq!(
            p(json!(["atan2", "y", ["neg", "x"]])),
            "primitives::atan2(y, -x)"
        );
        assert_eq!(
            p(json!(["sinc", ["mul", "a", "b"]])),
            "primitives::sinc(a * b)"
        );
        for f in ["sin", "cos", "tan", "atan", "sqrt"] {
            assert_eq!(p(json!([f, "t"])), format!("primitives::{f}(t)"));
        }
    }

    #[test]
    fn rejects_bad_expressions() {
        let err = |v: serde_json::Value| parse_expr(&v).unwrap_err().to_string();
        assert!(err(json!(["exp", "a"])).contains("unknown operation `exp`"));
        assert!(err(json!(["sincos", "a"])).contains("unknown operation"));
        assert_eq!(p(json!(["sinc_of", "x", "s"])), "primitives::sinc_of(x, s)");
        assert!(err(json!(["sinc_of", "x"])).contains("takes 2 argument"));
        assert!(err(json!(["add", "a"])).contains("at least 2"));
        assert!(err(json!(["div", "a"])).contains("takes 2"));
        assert!(err(json!(["powi", "a", 1])).contains("integer >= 2"));
        assert!(err(json!(["powi", "a", 2.5])).contains("integer >= 2"));
        assert!(err(json!(["num", 3])).contains("string"));
        assert!(err(json!(3)).contains("must be a string"));
        assert!(err(json!([])).contains("empty"));
    }

    fn func(body: serde_json::Value, results: serde_json::Value) -> Result<Function, Error> {
        Function::from_json(&json!({
            "name": "f", "summary": "s", "doc": [], "equations": [],
            "inputs": ["a", "b"], "outputs": ["out"],
            "body": body, "results": results, "op_counts": {}
        }))
    }

    #[test]
    fn scoping_errors() {
        let ok = func(json!([["x0", ["add", "a", "b"]]]), json!([["out", "x0"]]));
        assert!(ok.is_ok(), "{ok:?}");
        let e = func(json!([["x0", ["add", "a", "zz"]]]), json!([["out", "x0"]])).unwrap_err();
        assert!(e.to_string().contains("unbound variable `zz`"), "{e}");
        let e = func(
            json!([["x0", ["add", "a", "x1"]], ["x1", ["neg", "b"]]]),
            json!([["out", "x0"]]),
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .contains("binding `x1` is used before it is defined"),
            "{e}"
        );
        let e = func(
            json!([["x0", ["neg", "a"]], ["x0", ["neg", "b"]]]),
            json!([["out", "x0"]]),
        )
        .unwrap_err();
        assert!(e.to_string().contains("bound more than once"), "{e}");
        let e = func(json!([["a", ["neg", "b"]]]), json!([["out", "a"]])).unwrap_err();
        assert!(e.to_string().contains("bound more than once"), "{e}");
        let e = func(json!([["x0", ["neg", "a"]]]), json!([["out", "b"]])).unwrap_err();
        assert!(e.to_string().contains("never used"), "{e}");
        let e = func(json!([]), json!([["other", "a"]])).unwrap_err();
        assert!(e.to_string().contains("do not match outputs"), "{e}");
        let e = func(json!([["x0", ["bogus", "a"]]]), json!([["out", "x0"]])).unwrap_err();
        assert!(
            e.to_string()
                .contains("function `f`, body `x0`: unknown operation `bogus`"),
            "{e}"
        );
        let e = func(json!([["fn", ["neg", "a"]]]), json!([["out", "fn"]])).unwrap_err();
        assert!(
            e.to_string()
                .contains("cannot be used as a Rust identifier"),
            "{e}"
        );
    }
}
