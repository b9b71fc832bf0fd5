"""Lowering: sympy expressions -> IR expressions (the closed operation set of
docs/ir-schema.md), their evaluation back into sympy (`from_ir`, used by P8),
operation counts, and one IR function per specification with CSE."""

from __future__ import annotations

from collections import Counter

import sympy as sp

from . import atoms, ir_passes
from .ir_specs import FunctionSpec

UNARY = {sp.sin: "sin", sp.cos: "cos", sp.tan: "tan", sp.atan: "atan"}


class IrError(ValueError):
    pass


def _num(r: sp.Rational):
    return ["num", str(r.p) if r.q == 1 else f"{r.p}/{r.q}"]


def _pow(base, ex: sp.Rational, names):
    b = to_ir(base, names)
    if ex.is_Integer:
        n = int(ex)
        if n == 1:
            return b
        if n >= 2:
            return ["powi", b, n]
        den = b if n == -1 else ["powi", b, -n]
        return ["div", _num(sp.Integer(1)), den]
    if ex.q == 2:
        n = int(ex.p)
        root = ["sqrt", b]
        mag = abs(n)
        pos = root if mag == 1 else ["mul", ["powi", b, mag // 2] if mag // 2 >= 2 else b, root]
        return pos if n > 0 else ["div", _num(sp.Integer(1)), pos]
    raise IrError(f"power {ex} is not an integer or half-integer")


def to_ir(e: sp.Expr, names: dict):
    """A sympy expression -> IR expression (JSON-able)."""
    if e in names:
        return names[e]
    if e.is_Rational:
        return _num(e)
    if e.is_Add:
        terms = []
        for t in sorted(e.args, key=sp.default_sort_key):
            c, rest = t.as_coeff_Mul()
            if c.is_negative:
                terms.append(["neg", to_ir(-t, names)])
            else:
                terms.append(to_ir(t, names))
        return ["add", *terms]
    if e.is_Mul:
        c, rest = e.as_coeff_Mul()
        if c.is_negative:
            return ["neg", to_ir(-e, names)]
        numer, denom = [], []
        if c != 1:
            numer.append(_num(c))
        for f in sorted(sp.Mul.make_args(rest), key=sp.default_sort_key):
            if f.is_Pow and f.args[1].is_Rational and f.args[1].is_negative:
                denom.append(sp.Pow(f.args[0], -f.args[1]))
            else:
                numer.append(f)
        num_ir = [x if isinstance(x, list) and x[:1] == ["num"] else to_ir(x, names) for x in numer]
        den_ir = [to_ir(x, names) for x in denom]
        top = _num(sp.Integer(1)) if not num_ir else (num_ir[0] if len(num_ir) == 1 else ["mul", *num_ir])
        if not den_ir:
            return top
        bot = den_ir[0] if len(den_ir) == 1 else ["mul", *den_ir]
        return ["div", top, bot]
    if e.is_Pow:
        return _pow(e.args[0], e.args[1], names)
    if e.func in UNARY:
        return [UNARY[e.func], to_ir(e.args[0], names)]
    if isinstance(e, sp.atan2):
        return ["atan2", to_ir(e.args[0], names), to_ir(e.args[1], names)]
    if isinstance(e, atoms.sinc):
        return ["sinc", to_ir(e.args[0], names)]
    if isinstance(e, atoms.dsinc):
        return ["dsinc", to_ir(e.args[0], names)]
    if e.is_Symbol:
        raise IrError(f"unbound symbol {e}")
    raise IrError(f"operation {e.func} is not in the IR's primitive set")


def from_ir(x, env: dict):
    """IR expression -> sympy (for P8 and the tests)."""
    if isinstance(x, str):
        if x not in env:
            raise IrError(f"unbound name {x}")
        return env[x]
    op, *args = x
    if op == "num":
        return sp.Rational(args[0])
    if op == "powi":
        return from_ir(args[0], env) ** int(args[1])
    return _apply(op, [from_ir(y, env) for y in args], args)


def _apply(op: str, a: list, raw=None):
    """The sympy value of `op` applied to operand values `a` (not num, powi)."""
    if op == "add":
        return sp.Add(*a)
    if op == "mul":
        return sp.Mul(*a)
    if op == "neg":
        return -a[0]
    if op == "div":
        return a[0] / a[1]
    if op == "sqrt":
        return sp.sqrt(a[0])
    if op == "atan2":
        return sp.atan2(a[0], a[1])
    if op == "sinc":
        return atoms.sinc(a[0])
    if op == "dsinc":
        return atoms.dsinc(a[0])
    if op == "sinc_of":
        # sinc(x) given s = sin(x): valid only if s really is sin(x).
        if a[1] != sp.sin(a[0]):
            x, y = (raw[0], raw[1]) if raw else (a[0], a[1])
            raise IrError(f"sinc_of({x}, {y}): {y} is not sin({x})")
        return atoms.sinc(a[0])
    inv = {v: k for k, v in UNARY.items()}
    if op in inv:
        return inv[op](a[0])
    raise IrError(f"unknown IR operation {op}")


def count_ops(x, counts: Counter):
    if isinstance(x, str):
        return
    op, *args = x
    if op == "num":
        return
    if op in ("add", "mul"):
        counts[op] += len(args) - 1
    else:
        counts[op] += 1
    for y in args if op != "powi" else args[:1]:
        count_ops(y, counts)


def build_function(spec: FunctionSpec) -> dict:
    exprs = [e for _, e in spec.outputs]
    if spec.tan_as_quotient:
        exprs = [e.replace(sp.tan, lambda x: sp.sin(x) / sp.cos(x)) for e in exprs]
    temps = sp.numbered_symbols("t")
    replacements, reduced = sp.cse(exprs, symbols=temps)
    names = {sym: name for name, sym in spec.inputs}
    body = []
    for sym, e in replacements:
        body.append([str(sym), to_ir(e, names)])
        names[sym] = str(sym)
    results = [[n, to_ir(e, names)] for (n, _), e in zip(spec.outputs, reduced, strict=True)]
    body, results = _reuse_sines(body, results)
    body, results = ir_passes.optimize(body, results)
    return _meta(spec, body, results)


def _reuse_sines(body, results):
    """["sinc", x] -> ["sinc_of", x, s] where a binding s = ["sin", x] exists:
    sinc(x) = sin(x)/x then costs a division, not a second sin call. A sin
    binding needed earlier than CSE placed it is moved up (it depends on x
    only, which is bound before its first use)."""
    sin_binding = {e[1]: (name, e) for name, e in body if e[0] == "sin" and isinstance(e[1], str)}
    emitted: set[str] = set()
    out = []

    def walk(e):
        if isinstance(e, str) or e[0] == "num":
            return e
        if e[0] == "sinc" and isinstance(e[1], str) and e[1] in sin_binding:
            name, sin_e = sin_binding[e[1]]
            if name not in emitted:
                out.append([name, sin_e])
                emitted.add(name)
            return ["sinc_of", e[1], name]
        if e[0] == "powi":
            return ["powi", walk(e[1]), e[2]]
        return [e[0], *[walk(a) for a in e[1:]]]

    for name, e in body:
        if name in emitted:
            continue
        new_e = walk(e)
        out.append([name, new_e])
        emitted.add(name)
    return out, [[n, walk(e)] for n, e in results]


def _meta(spec: FunctionSpec, body: list, results: list) -> dict:
    counts: Counter = Counter()
    for _, e in body + results:
        count_ops(e, counts)
    return {
        "name": spec.name,
        "summary": spec.summary,
        "doc": spec.doc,
        "equations": spec.equations,
        "inputs": [n for n, _ in spec.inputs],
        "outputs": [n for n, _ in spec.outputs],
        "body": body,
        "results": results,
        "op_counts": dict(sorted(counts.items())),
    }
