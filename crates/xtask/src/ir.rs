//! The nh3d IR (`generated/ir.json`, format in `docs/ir-schema.md`): parsing and
//! validation.
//!
//! Parsing is strict: an unknown operation, a wrong arity, a reference to a name
//! that is not an input or an earlier binding, a binding that is never used, or a
//! result list that does not match `outputs` is an error naming the function and
//! the binding. The renderer only ever sees a validated [`Ir`].

use std::collections::{BTreeMap, BTreeSet};

use serde_json::Value;

use crate::Error;

/// The schema string this renderer understands.
pub const SCHEMA: &str = "nh3d-ir/1";

/// A whole IR file.
#[derive(Clone, Debug, PartialEq)]
pub struct Ir {
    /// `schema`, always [`SCHEMA`].
    pub schema: String,
    /// `generator`, the command that wrote the file.
    pub generator: String,
    /// `sources_sha256`, the hash of the derive/ sources.
    pub sources_sha256: String,
    /// `toolchain`: the versions of Python and of the packages that produced
    /// the file (`{"python": "3.11.7", "sympy": "1.14.0", ...}`); empty if the
    /// file has none (hand-written test IRs).
    pub toolchain: BTreeMap<String, String>,
    /// The functions, in file order.
    pub functions: Vec<Function>,
}

/// One straight-line function.
#[derive(Clone, Debug, PartialEq)]
pub struct Function {
    /// Function name (a Rust identifier).
    pub name: String,
    /// One-line summary.
    pub summary: String,
    /// Longer documentation, one string per line.
    pub doc: Vec<String>,
    /// Paper equation labels.
    pub equations: Vec<String>,
    /// Input names, in signature order.
    pub inputs: Vec<String>,
    /// Output names, in result order.
    pub outputs: Vec<String>,
    /// Bindings `name = expr`, in evaluation order.
    pub body: Vec<(String, Expr)>,
    /// `output = expr`, in `outputs` order.
    pub results: Vec<(String, Expr)>,
    /// Operation counts as reported by the derivation.
    pub op_counts: BTreeMap<String, u64>,
}

/// A unary libm function or stable primitive.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Func1 {
    /// `libm::sqrt`
    Sqrt,
    /// `libm::sin`
    Sin,
    /// `libm::cos`
    Cos,
    /// `libm::tan`
    Tan,
    /// `libm::atan`
    Atan,
    /// `primitives::sinc`: `sin(x)/x`, `1` at `0`.
    Sinc,
    /// `primitives::dsinc`: the derivative of `sinc`, `0` at `0`.
    Dsinc,
}

impl Func1 {
    /// The IR operation name.
    pub fn op(self) -> &'static str {
        match self {
            Func1::Sqrt => "sqrt",
            Func1::Sin => "sin",
            Func1::Cos => "cos",
            Func1::Tan => "tan",
            Func1::Atan => "atan",
            Func1::Sinc => "sinc",
            Func1::Dsinc => "dsinc",
        }
    }

    fn from_op(op: &str) -> Option<Func1> {
        Some(match op {
            "sqrt" => Func1::Sqrt,
            "sin" => Func1::Sin,
            "cos" => Func1::Cos,
            "tan" => Func1::Tan,
            "atan" => Func1::Atan,
            "sinc" => Func1::Sinc,
            "dsinc" => Func1::Dsinc,
            _ => return None,
        })
    }
}

/// An IR expression.
#[derive(Clone, Debug, PartialEq)]
pub enum Expr {
    /// Reference to an input or an earlier binding.
    Var(String),
    /// Exact rational `p/q` with `q > 0` (kept as written in the IR).
    Num {
        /// Numerator (signed).
        p: i128,
        /// Denominator (> 0).
        q: i128,
    },
    /// n-ary sum, n >= 2, evaluated left to right.
    Add(Vec<Expr>),
    /// n-ary product, n >= 2, evaluated left to right.
    Mul(Vec<Expr>),
    /// Negation.
    Neg(Box<Expr>),
    /// Quotient.
    Div(Box<Expr>, Box<Expr>),
    /// Integer power `>= 2` by repeated multiplication.
    Powi(Box<Expr>, u32),
    /// Unary function.
    Call1(Func1, Box<Expr>),
    /// `atan2(y, x)`.
    Atan2(Box<Expr>, Box<Expr>),
    /// `sinc_of(x, s)`: `sinc(x)` given `s = sin(x)` (an earlier binding), so
    /// that the sine is not computed twice.
    SincOf(Box<Expr>, Box<Expr>),
}

impl Expr {
    /// Visit every variable reference, in order.
    pub fn for_each_var<'a>(&'a self, f: &mut impl FnMut(&'a str)) {
        match self {
            Expr::Var(v) => f(v),
            Expr::Num { .. } => {}
            Expr::Add(xs) | Expr::Mul(xs) => xs.iter().for_each(|x| x.for_each_var(f)),
            Expr::Neg(x) | Expr::Powi(x, _) | Expr::Call1(_, x) => x.for_each_var(f),
            Expr::Div(a, b) | Expr::Atan2(a, b) | Expr::SincOf(a, b) => {
                a.for_each_var(f);
                b.for_each_var(f);
            }
        }
    }
}

/// Parse a rational literal such as `"3"`, `"-1/2"`.
pub fn parse_rational(s: &str) -> Result<(i128, i128), Error> {
    let bad = || {
        Error::msg(format!(
            "invalid rational constant {s:?} (expected \"p\" or \"p/q\")"
        ))
    };
    let (p, q) = match s.split_once('/') {
        Some((p, q)) => (p, q),
        None => (s, "1"),
    };
    let p: i128 = p.trim().parse().map_err(|_| bad())?;
    let q: i128 = q.trim().parse().map_err(|_| bad())?;
    if q == 0 {
        return Err(Error::msg(format!(
            "rational constant {s:?} has a zero denominator"
        )));
    }
    if q < 0 {
        let p = p.checked_neg().ok_or_else(bad)?;
        let q = q.checked_neg().ok_or_else(bad)?;
        return Ok((p, q));
    }
    Ok((p, q))
}

/// Parse one expression from JSON.
pub fn parse_expr(v: &Value) -> Result<Expr, Error> {
    match v {
        Value::String(s) => Ok(Expr::Var(s.clone())),
        Value::Array(items) => {
            let (op, args) = items
                .split_first()
                .ok_or_else(|| Error::msg("empty expression array"))?;
            let op = op
                .as_str()
                .ok_or_else(|| Error::msg(format!("operation must be a string, got {op}")))?;
            let arity = |n: usize| -> Result<(), Error> {
                if args.len() == n {
                    Ok(())
                } else {
                    Err(Error::msg(format!(
                        "operation `{op}` takes {n} argument(s), got {}",
                        args.len()
                    )))
                }
            };
            let sub =
                |i: usize| -> Result<Box<Expr>, Error> { Ok(Box::new(parse_expr(&args[i])?)) };
            match op {
                "num" => {
                    arity(1)?;
                    let s = args[0].as_str().ok_or_else(|| {
                        Error::msg(format!(
                            "`num` takes a string such as \"-1/2\", got {}",
                            args[0]
                        ))
                    })?;
                    let (p, q) = parse_rational(s)?;
                    Ok(Expr::Num { p, q })
                }
                "add" | "mul" => {
                    if args.len() < 2 {
                        return Err(Error::msg(format!(
                            "operation `{op}` takes at least 2 arguments, got {}",
                            args.len()
                        )));
                    }
                    let xs = args.iter().map(parse_expr).collect::<Result<Vec<_>, _>>()?;
                    Ok(if op == "add" {
                        Expr::Add(xs)
                    } else {
                        Expr::Mul(xs)
                    })
                }
                "neg" => {
                    arity(1)?;
                    Ok(Expr::Neg(sub(0)?))
                }
                "div" => {
                    arity(2)?;
                    Ok(Expr::Div(sub(0)?, sub(1)?))
                }
                "atan2" => {
                    arity(2)?;
                    Ok(Expr::Atan2(sub(0)?, sub(1)?))
                }
                "sinc_of" => {
                    arity(2)?;
                    Ok(Expr::SincOf(sub(0)?, sub(1)?))
                }
                "powi" => {
                    arity(2)?;
                    let n = match &args[1] {
                        Value::Number(n) => n.as_u64(),
                        _ => None,
                    }
                    .filter(|&n| (2..=u64::from(u32::MAX)).contains(&n))
                    .ok_or_else(|| {
                        Error::msg(format!(
                            "`powi` exponent must be an integer >= 2, got {}",
                            args[1]
                        ))
                    })?;
                    Ok(Expr::Powi(sub(0)?, n as u32))
                }
                other => match Func1::from_op(other) {
                    Some(f) => {
                        arity(1)?;
                        Ok(Expr::Call1(f, sub(0)?))
                    }
                    None => Err(Error::msg(format!("unknown operation `{other}`"))),
                },
            }
        }
        other => Err(Error::msg(format!(
            "an expression must be a string (variable) or an array [op, args...], got {other}"
        ))),
    }
}

fn get<'a>(
    obj: &'a serde_json::Map<String, Value>,
    key: &str,
    ctx: &str,
) -> Result<&'a Value, Error> {
    obj.get(key)
        .ok_or_else(|| Error::msg(format!("{ctx}: missing key `{key}`")))
}

fn get_str(obj: &serde_json::Map<String, Value>, key: &str, ctx: &str) -> Result<String, Error> {
    get(obj, key, ctx)?
        .as_str()
        .map(str::to_owned)
        .ok_or_else(|| Error::msg(format!("{ctx}: `{key}` must be a string")))
}

fn get_strs(
    obj: &serde_json::Map<String, Value>,
    key: &str,
    ctx: &str,
) -> Result<Vec<String>, Error> {
    let arr = get(obj, key, ctx)?
        .as_array()
        .ok_or_else(|| Error::msg(format!("{ctx}: `{key}` must be an array of strings")))?;
    arr.iter()
        .map(|v| {
            v.as_str()
                .map(str::to_owned)
                .ok_or_else(|| Error::msg(format!("{ctx}: `{key}` must be an array of strings")))
        })
        .collect()
}

fn get_bindings(
    obj: &serde_json::Map<String, Value>,
    key: &str,
    ctx: &str,
) -> Result<Vec<(String, Expr)>, Error> {
    let arr = get(obj, key, ctx)?
        .as_array()
        .ok_or_else(|| Error::msg(format!("{ctx}: `{key}` must be an array of [name, expr]")))?;
    arr.iter()
        .enumerate()
        .map(|(i, item)| {
            let pair = item.as_array().filter(|a| a.len() == 2).ok_or_else(|| {
                Error::msg(format!("{ctx}: `{key}`[{i}] must be a pair [name, expr]"))
            })?;
            let name = pair[0]
                .as_str()
                .ok_or_else(|| Error::msg(format!("{ctx}: `{key}`[{i}]: name must be a string")))?;
            let expr = parse_expr(&pair[1])
                .map_err(|e| Error::msg(format!("{ctx}, {key} `{name}`: {e}")))?;
            Ok((name.to_owned(), expr))
        })
        .collect()
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern",
    "false", "fn", "for", "gen", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut",
    "pub", "ref", "return", "self", "Self", "static", "struct", "super", "trait", "true", "type",
    "unsafe", "use", "where", "while", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "try", "typeof", "unsized", "virtual", "yield", "union",
];

/// The Rust identifier used for an IR name: the name in ASCII lower case (so
/// that `V` and `dV_drho` become snake-case fields), checked to be a valid,
/// non-keyword identifier.
pub fn rust_ident(name: &str) -> Result<String, Error> {
    let id = name.to_ascii_lowercase();
    let mut chars = id.chars();
    let ok = match chars.next() {
        Some(c) if c == '_' || c.is_ascii_lowercase() => {
            chars.all(|c| c == '_' || c.is_ascii_lowercase() || c.is_ascii_digit())
        }
        _ => false,
    };
    if !ok || id == "_" || RUST_KEYWORDS.contains(&id.as_str()) {
        return Err(Error::msg(format!(
            "`{name}` cannot be used as a Rust identifier"
        )));
    }
    Ok(id)
}

impl Function {
    /// Parse and validate one function object.
    pub fn from_json(v: &Value) -> Result<Function, Error> {
        let obj = v
            .as_object()
            .ok_or_else(|| Error::msg("every entry of `functions` must be an object"))?;
        let name = get_str(obj, "name", "function")?;
        let ctx = format!("function `{name}`");
        let op_counts = match get(obj, "op_counts", &ctx)? {
            Value::Object(m) => m
                .iter()
                .map(|(k, v)| {
                    v.as_u64()
                        .map(|n| (k.clone(), n))
                        .ok_or_else(|| Error::msg(format!("{ctx}: op_counts[{k}] must be a count")))
                })
                .collect::<Result<BTreeMap<_, _>, _>>()?,
            _ => return Err(Error::msg(format!("{ctx}: `op_counts` must be an object"))),
        };
        let f = Function {
            summary: get_str(obj, "summary", &ctx)?,
            doc: get_strs(obj, "doc", &ctx)?,
            equations: get_strs(obj, "equations", &ctx)?,
            inputs: get_strs(obj, "inputs", &ctx)?,
            outputs: get_strs(obj, "outputs", &ctx)?,
            body: get_bindings(obj, "body", &ctx)?,
            results: get_bindings(obj, "results", &ctx)?,
            op_counts,
            name,
        };
        f.validate()?;
        Ok(f)
    }

    /// Check scoping and naming rules (see the module docs).
    pub fn validate(&self) -> Result<(), Error> {
        let ctx = format!("function `{}`", self.name);
        rust_ident(&self.name).map_err(|e| Error::msg(format!("{ctx}: {e}")))?;
        if self.name != self.name.to_ascii_lowercase() {
            return Err(Error::msg(format!(
                "{ctx}: function names must be snake case"
            )));
        }
        for line in self.doc.iter().chain([&self.summary]) {
            if line.contains('\n') || line.contains('\r') {
                return Err(Error::msg(format!(
                    "{ctx}: doc strings must be single lines"
                )));
            }
        }
        // Rust names of the locals (inputs and bindings) must be distinct.
        let mut locals: BTreeMap<String, String> = BTreeMap::new();
        let mut declare = |name: &str, what: &str| -> Result<(), Error> {
            let id = rust_ident(name).map_err(|e| Error::msg(format!("{ctx}: {what}: {e}")))?;
            if let Some(prev) = locals.insert(id.clone(), name.to_owned()) {
                return Err(Error::msg(format!(
                    "{ctx}: {what} `{name}` clashes with `{prev}` (both become `{id}`)"
                )));
            }
            Ok(())
        };
        for i in &self.inputs {
            declare(i, "input")?;
        }
        let later: BTreeSet<&str> = self.body.iter().map(|(n, _)| n.as_str()).collect();
        let mut bound: BTreeSet<&str> = self.inputs.iter().map(String::as_str).collect();
        let mut used: BTreeSet<String> = BTreeSet::new();
        let check_expr = |e: &Expr,
                          bound: &BTreeSet<&str>,
                          used: &mut BTreeSet<String>,
                          what: &str|
         -> Result<(), Error> {
            let mut err = None;
            e.for_each_var(&mut |v| {
                if err.is_some() {
                    return;
                }
                if bound.contains(v) {
                    used.insert(v.to_owned());
                } else if later.contains(v) {
                    err = Some(Error::msg(format!(
                        "{ctx}, {what}: binding `{v}` is used before it is defined"
                    )));
                } else {
                    err = Some(Error::msg(format!("{ctx}, {what}: unbound variable `{v}`")));
                }
            });
            err.map_or(Ok(()), Err)
        };
        for (name, expr) in &self.body {
            check_expr(expr, &bound, &mut used, &format!("binding `{name}`"))?;
            if bound.contains(name.as_str()) {
                return Err(Error::msg(format!(
                    "{ctx}: `{name}` is bound more than once"
                )));
            }
            declare(name, "binding")?;
            bound.insert(name);
        }
        if self.results.len() != self.outputs.len()
            || self
                .results
                .iter()
                .zip(&self.outputs)
                .any(|((r, _), o)| r != o)
        {
            let got: Vec<&str> = self.results.iter().map(|(r, _)| r.as_str()).collect();
            return Err(Error::msg(format!(
                "{ctx}: results {got:?} do not match outputs {:?} (same names, same order)",
                self.outputs
            )));
        }
        let mut fields: BTreeMap<String, &str> = BTreeMap::new();
        for (name, expr) in &self.results {
            check_expr(expr, &bound, &mut used, &format!("result `{name}`"))?;
            let id = rust_ident(name).map_err(|e| Error::msg(format!("{ctx}: output: {e}")))?;
            if let Some(prev) = fields.insert(id.clone(), name) {
                return Err(Error::msg(format!(
                    "{ctx}: output `{name}` clashes with `{prev}` (both become field `{id}`)"
                )));
            }
        }
        for (name, _) in &self.body {
            if !used.contains(name.as_str()) {
                return Err(Error::msg(format!(
                    "{ctx}: binding `{name}` is never used (dead code in the IR)"
                )));
            }
        }
        if self.outputs.is_empty() {
            return Err(Error::msg(format!("{ctx}: no outputs")));
        }
        Ok(())
    }

    /// Inputs that no binding or result refers to, in signature order.
    pub fn unused_inputs(&self) -> Vec<&str> {
        let mut used = BTreeSet::new();
        for (_, e) in self.body.iter().chain(&self.results) {
            e.for_each_var(&mut |v| {
                used.insert(v.to_owned());
            });
        }
        self.inputs
            .iter()
            .filter(|i| !used.contains(i.as_str()))
            .map(String::as_str)
            .collect()
    }
}

impl Ir {
    /// Parse and validate IR text.
    pub fn parse(text: &str) -> Result<Ir, Error> {
        let v: Value = serde_json::from_str(text)
            .map_err(|e| Error::msg(format!("IR is not valid JSON: {e}")))?;
        let obj = v
            .as_object()
            .ok_or_else(|| Error::msg("IR: top level must be an object"))?;
        let schema = get_str(obj, "schema", "IR")?;
        if schema != SCHEMA {
            return Err(Error::msg(format!(
                "IR: schema is {schema:?}, this renderer understands {SCHEMA:?}"
            )));
        }
        let functions = get(obj, "functions", "IR")?
            .as_array()
            .ok_or_else(|| Error::msg("IR: `functions` must be an array"))?
            .iter()
            .map(Function::from_json)
            .collect::<Result<Vec<_>, _>>()?;
        let mut names = BTreeSet::new();
        for f in &functions {
            if !names.insert(f.name.as_str()) {
                return Err(Error::msg(format!(
                    "IR: function `{}` is defined twice",
                    f.name
                )));
            }
        }
        let toolchain = match obj.get("toolchain") {
            None => BTreeMap::new(),
            Some(v) => v
                .as_object()
                .ok_or_else(|| Error::msg("IR: `toolchain` must be an object"))?
                .iter()
                .map(|(k, v)| {
                    v.as_str()
                        .map(|s| (k.clone(), s.to_owned()))
                        .ok_or_else(|| {
                            Error::msg(format!("IR: `toolchain.{k}` must be a version string"))
                        })
                })
                .collect::<Result<_, _>>()?,
        };
        Ok(Ir {
            schema,
            generator: get_str(obj, "generator", "IR")?,
            sources_sha256: get_str(obj, "sources_sha256", "IR")?,
            toolchain,
            functions,
        })
    }

    /// Look a function up by name.
    pub fn function(&self, name: &str) -> Option<&Function> {
        self.functions.iter().find(|f| f.name == name)
    }
}

/// The signature contract of `docs/ir-schema.md`: name, inputs, outputs. The
/// safe wrapper (lib.rs template) is written against exactly these.
pub const CONTRACT: &[(&str, &[&str], &[&str])] = &[
    ("law", STATE_GAINS, &["v", "q", "r_tilde", "r"]),
    ("errors", STATE_GAINS, &["e1", "e2"]),
    ("lyapunov", STATE_GAINS, &["V"]),
    (
        "lyapunov_gradient",
        STATE_GAINS,
        &["dV_drho", "dV_ddelta", "dV_dgamma", "dV_dzeta", "dV_dtheta"],
    ),
    ("input_row", STATE_GAINS, &["a_v", "a_q", "a_r_tilde"]),
    ("pitch_cosine", STATE_GAINS, &["cos_theta"]),
    ("filter_terms", STATE_GAINS, FILTER_TERMS),
    (
        "law_and_filter_terms",
        STATE_GAINS,
        &[
            "v",
            "q",
            "r_tilde",
            "r",
            "V_lyap",
            "a_v",
            "a_q",
            "a_r_tilde",
            "cos_theta",
        ],
    ),
    ("decay", STATE_GAINS, &["W"]),
    (
        "open_loop_field",
        &[
            "rho", "delta", "gamma", "zeta", "theta", "v", "q", "r_tilde",
        ],
        FIELD,
    ),
    ("closed_loop_field", STATE_GAINS, FIELD),
    ("closed_loop_jacobian", STATE_GAINS, JACOBIAN),
    (
        "cartesian_to_spherical",
        &[
            "x", "y", "z", "psi", "theta", "xs", "ys", "zs", "psis", "thetas",
        ],
        &["rho", "delta", "gamma", "zeta", "theta_rel"],
    ),
    (
        "spherical_to_cartesian",
        &[
            "rho", "delta", "gamma", "zeta", "theta", "xs", "ys", "zs", "psis", "thetas",
        ],
        &["x", "y", "z", "psi", "theta_abs"],
    ),
];

const STATE_GAINS: &[&str] = &[
    "rho", "delta", "gamma", "zeta", "theta", "k1", "k2", "k3", "k4", "k5",
];
/// `V` is `V_lyap` here: `V` and the law's `v` would both be the field `v`.
const FILTER_TERMS: &[&str] = &["V_lyap", "a_v", "a_q", "a_r_tilde", "cos_theta"];
const FIELD: &[&str] = &["rho_dot", "delta_dot", "gamma_dot", "zeta_dot", "theta_dot"];
/// `d_<x>_dot_d_<y>` = d(x_dot)/dy of `closed_loop_field`, row-major.
const JACOBIAN: &[&str] = &[
    "d_rho_dot_d_rho",
    "d_rho_dot_d_delta",
    "d_rho_dot_d_gamma",
    "d_rho_dot_d_zeta",
    "d_rho_dot_d_theta",
    "d_delta_dot_d_rho",
    "d_delta_dot_d_delta",
    "d_delta_dot_d_gamma",
    "d_delta_dot_d_zeta",
    "d_delta_dot_d_theta",
    "d_gamma_dot_d_rho",
    "d_gamma_dot_d_delta",
    "d_gamma_dot_d_gamma",
    "d_gamma_dot_d_zeta",
    "d_gamma_dot_d_theta",
    "d_zeta_dot_d_rho",
    "d_zeta_dot_d_delta",
    "d_zeta_dot_d_gamma",
    "d_zeta_dot_d_zeta",
    "d_zeta_dot_d_theta",
    "d_theta_dot_d_rho",
    "d_theta_dot_d_delta",
    "d_theta_dot_d_gamma",
    "d_theta_dot_d_zeta",
    "d_theta_dot_d_theta",
];

/// Check that the IR provides every contract function with exactly the
/// contract signature (extra functions are allowed and rendered into `raw`).
pub fn check_contract(ir: &Ir) -> Result<(), Error> {
    let mut problems = Vec::new();
    for (name, inputs, outputs) in CONTRACT {
        match ir.function(name) {
            None => problems.push(format!("missing function `{name}`")),
            Some(f) => {
                if f.inputs != *inputs {
                    problems.push(format!(
                        "`{name}` inputs are {:?}, the contract says {inputs:?}",
                        f.inputs
                    ));
                }
                if f.outputs != *outputs {
                    problems.push(format!(
                        "`{name}` outputs are {:?}, the contract says {outputs:?}",
                        f.outputs
                    ));
                }
            }
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(Error::msg(format!(
            "IR does not match the function contract of docs/ir-schema.md:\n  {}",
            problems.join("\n  ")
        )))
    }
}
