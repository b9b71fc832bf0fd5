"""The IR: proved expressions -> CSE -> straight-line functions (docs/ir-schema.md),
and proof obligation P8 (the IR, parsed back from its JSON text, equals the
expressions it was made from)."""

from __future__ import annotations

import json
import random
from collections import Counter
from dataclasses import dataclass

import mpmath
import sympy as sp

from . import atoms
from . import fast_forms
from . import model as m
from .obligations import Result

SCHEMA = "nh3d-ir/1"
STATE_NAMES = ["rho", "delta", "gamma", "zeta", "theta"]
GAIN_NAMES = ["k1", "k2", "k3", "k4", "k5"]
TARGET_NAMES = ["xs", "ys", "zs", "psis", "thetas"]
UNARY = {sp.sin: "sin", sp.cos: "cos", sp.tan: "tan", sp.atan: "atan"}


@dataclass
class FunctionSpec:
    """One IR function before CSE: named inputs (sympy symbols), outputs and docs."""

    name: str
    summary: str
    doc: list[str]
    equations: list[str]
    inputs: list[tuple[str, sp.Symbol]]
    outputs: list[tuple[str, sp.Expr]]
    # A fused function: the IR of these functions (same inputs), merged by
    # `fuse_functions`; `outputs` are theirs in order, possibly renamed.
    fuse: tuple[str, ...] = ()
    # Fused functions only: also replace subexpressions of the later parts by
    # earlier, provably equal ones (`proved_merges`); the first part's outputs
    # stay bit-identical, the later parts' outputs change in the last bits.
    merge: bool = False
    # Emit tan(x) as sin(x)/cos(x) (the outputs stay the proved tan forms; P8
    # proves the emitted ones equal to them by the atom reduction). For the
    # parts of the fused functions: their sin(zeta), cos(zeta) are computed
    # anyway, a tangent call is not.
    tan_as_quotient: bool = False


def derivative(e: sp.Expr, s: sp.Symbol) -> sp.Expr:
    """de/ds, with the derivative of the IR primitive sinc written as the IR
    primitive dsinc (sympy leaves the derivative of an undefined function
    unevaluated: Derivative(sinc(x), x), or Subs(...) of one at a compound
    argument)."""
    d = sp.diff(e, s)

    def is_sinc_derivative(x) -> bool:
        return (
            isinstance(x, sp.Derivative)
            and isinstance(x.expr, atoms.sinc)
            and len(x.variable_count) == 1
            and x.variable_count[0][1] == 1
        )

    # Inner nodes first: Derivative(sinc(xi), xi) -> dsinc(xi), then the
    # Subs(dsinc(xi), xi, arg) around it -> dsinc(arg).
    d = d.replace(is_sinc_derivative, lambda x: atoms.dsinc(x.expr.args[0]))
    d = d.replace(lambda x: isinstance(x, sp.Subs), lambda x: x.doit())
    if d.has(sp.Derivative) or d.has(sp.Subs):
        raise IrError(f"d/d{s}: an unevaluated derivative is left: {d.atoms(sp.Derivative)}")
    return d


def closed_loop_jacobian_exprs(closed: list[sp.Expr]) -> list[tuple[str, sp.Expr]]:
    """The Jacobian of the closed-loop field, row-major: output
    d_<x>_dot_d_<y> is d(x_dot)/dy (gains symbolic). The field is autonomous
    (no t in it), so df/dt = 0 and this is all an implicit integrator needs."""
    return [
        (f"d_{n}_dot_d_{c}", derivative(f, s))
        for n, f in zip(STATE_NAMES, closed)
        for c, s in zip(STATE_NAMES, m.STATE)
    ]


def _state_inputs():
    return list(zip(STATE_NAMES, m.STATE)) + list(zip(GAIN_NAMES, m.GAINS))


def function_specs() -> list[FunctionSpec]:
    """The functions of docs/ir-schema.md, built from the proved expressions."""
    P = m.printed()
    F = fast_forms.fast_law()
    fld = m.spherical_field_printed()
    grad = [sp.diff(P.V, s) for s in m.STATE]
    # a(Theta): dV/dt = a . (v, q, r~) along eq:spheric_3d_sys (affine in the inputs, no drift).
    a_v = sp.Add(*[g * f.subs({m.v: 1, m.q: 0, m.r_tilde: 0}) for g, f in zip(grad, fld)])
    a_q = sp.Add(*[g * f.subs({m.v: 0, m.q: 1, m.r_tilde: 0}) for g, f in zip(grad, fld)])
    a_r = sp.Add(*[g * f.subs({m.v: 0, m.q: 0, m.r_tilde: 1}) for g, f in zip(grad, fld)])
    closed = [f.subs({m.v: F.v, m.q: F.q, m.r_tilde: F.r_tilde}) for f in fld]
    dot_names = [f"{n}_dot" for n in STATE_NAMES]
    cart_in = list(zip(["x", "y", "z", "psi", "theta"], m.CART)) + list(zip(TARGET_NAMES, m.TARGET))
    dx, dy, dz = m.x - m.xs, m.y - m.ys, m.z - m.zs
    h = sp.sqrt(dx**2 + dy**2)
    delta_c = sp.atan2(m.ys - m.y, m.xs - m.x) - m.psis
    inv = m.inverse_map()
    law_out = [("v", F.v), ("q", F.q), ("r_tilde", F.r_tilde), ("r", F.r)]
    row_out = [("a_v", a_v), ("a_q", a_q), ("a_r_tilde", a_r)]
    # In the fused functions V is named V_lyap: `V` and `v` would both become the
    # Rust field `v` in law_and_filter_terms (docs/ir-schema.md).
    filter_out = [("V_lyap", P.V)] + row_out
    # cos(theta) bounds the yaw input of a filter (|r~ cos theta| <= r_max,
    # eq:omega_actual); input_row computes it already, so the fused functions
    # return it at no cost.
    pitch_out = [("cos_theta", sp.cos(m.theta))]
    return [
        FunctionSpec(
            "law",
            "The feedback law of Theorem 1: surge v, pitch rate q, yaw rates r~ and r.",
            [
                "Trig-eliminated, numerically stable form (sigma1/sigma2 through sinc of e/2;",
                "sin/cos of gamma and theta from the half angles e1/2, e2/2), proved equal to",
                "the printed law in P6. Exact at e1 = 0 and e2 = 0.",
            ],
            ["eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl", "eq:omega_actual"],
            _state_inputs(),
            law_out,
        ),
        FunctionSpec(
            "errors",
            "Backstepping errors e1, e2.",
            [],
            ["eq:e1_def", "eq:e2_def", "eq:eta_def", "eq:N_def"],
            _state_inputs(),
            [("e1", P.e1), ("e2", P.e2)],
        ),
        FunctionSpec(
            "lyapunov",
            "The strict barrier control Lyapunov function V.",
            [],
            ["eq:V_def"],
            _state_inputs(),
            [("V", P.V)],
            tan_as_quotient=True,
        ),
        FunctionSpec(
            "lyapunov_gradient",
            "Gradient of V with respect to the spherical state.",
            [],
            ["eq:V_def"],
            _state_inputs(),
            [(f"dV_d{n}", g) for n, g in zip(STATE_NAMES, grad)],
        ),
        FunctionSpec(
            "input_row",
            "Input row a(Theta): dV/dt = a_v v + a_q q + a_r_tilde r~ along the open loop.",
            ["a_v contains 1/rho (only a_v * v is smooth at rho = 0)."],
            ["eq:spheric_3d_sys", "eq:V_def"],
            _state_inputs(),
            row_out,
            tan_as_quotient=True,
        ),
        FunctionSpec(
            "pitch_cosine",
            "cos(theta): the physical yaw rate is r = r~ cos(theta).",
            [
                "A part of the fused functions below (a filter bounds |r~ cos theta|); on its own",
                "it is the library cosine.",
            ],
            ["eq:omega_actual"],
            _state_inputs(),
            pitch_out,
        ),
        FunctionSpec(
            "filter_terms",
            "V and the input row a(Theta) together, for a CLF safety filter.",
            [
                "V_lyap is V, a_v, a_q, a_r_tilde are the input row: the IR of lyapunov and",
                "input_row merged, identical subexpressions computed once (V_lyap is bit-identical",
                "to lyapunov's), and input_row's two arctangents, its square root and the",
                "subexpressions around them replaced by lyapunov's forms of the same values, each",
                "replacement proved exactly (`merges` in ir.json, re-proved in P8), so the input row",
                "differs from input_row's in the last bits (tests/tests/fused.rs bounds it).",
                "a_v contains 1/rho (only a_v * v is smooth at rho = 0). cos_theta is input_row's",
                "cos(theta), returned for the filter's bound on |r~ cos theta| (pitch_cosine).",
            ],
            ["eq:V_def", "eq:spheric_3d_sys"],
            _state_inputs(),
            filter_out + pitch_out,
            fuse=("lyapunov", "input_row", "pitch_cosine"),
            merge=True,
        ),
        FunctionSpec(
            "law_and_filter_terms",
            "The law, V and the input row a(Theta) together, for a CLF safety filter.",
            [
                "v, q, r_tilde, r are the law's trig-eliminated stable forms, bit-identical to law's",
                "(proved in P6); V_lyap, a_v, a_q, a_r_tilde are V and the input row: the IR of law,",
                "lyapunov and input_row merged, identical subexpressions computed once, and the",
                "arctangents atan(k2 delta cos zeta) and atan(eta), the square root N and the",
                "subexpressions around them that lyapunov and input_row write in other algebraic",
                "forms replaced by the law's bindings, each replacement proved exactly (`merges` in",
                "ir.json, re-proved in P8): 2 atan calls instead of 5. So V_lyap and the input row",
                "differ from lyapunov's and input_row's in the last bits (tests/tests/fused.rs).",
                "a_v contains 1/rho (only a_v * v is smooth at rho = 0). cos_theta is input_row's",
                "cos(theta), returned for the filter's bound on |r~ cos theta| (pitch_cosine).",
            ],
            ["eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl", "eq:omega_actual", "eq:V_def", "eq:spheric_3d_sys"],
            _state_inputs(),
            law_out + filter_out + pitch_out,
            fuse=("law", "lyapunov", "input_row", "pitch_cosine"),
            merge=True,
        ),
        FunctionSpec(
            "decay",
            "W(Theta), with dV/dt = -W along the closed loop.",
            [],
            ["eq:Vdo"],
            _state_inputs(),
            [("W", P.W)],
        ),
        FunctionSpec(
            "open_loop_field",
            "Spherical open-loop vector field f(Theta, u).",
            ["Contains 1/rho: defined for rho > 0 only."],
            ["eq:spheric_3d_sys"],
            list(zip(STATE_NAMES, m.STATE)) + [("v", m.v), ("q", m.q), ("r_tilde", m.r_tilde)],
            list(zip(dot_names, fld)),
        ),
        FunctionSpec(
            "closed_loop_field",
            "Closed-loop spherical vector field with v/rho cancelled (smooth at rho = 0).",
            ["Proved free of 1/rho in P7."],
            ["eq:spheric_3d_sys", "eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl"],
            _state_inputs(),
            list(zip(dot_names, closed)),
        ),
        FunctionSpec(
            "closed_loop_jacobian",
            "Jacobian of closed_loop_field with respect to the state, row-major (25 entries).",
            [
                "d_<x>_dot_d_<y> = d(x_dot)/dy, differentiated symbolically from closed_loop_field's",
                "expressions (gains symbolic) and CSE'd. The field is autonomous: df/dt = 0, so an",
                "implicit (Rosenbrock) integrator needs nothing else. The derivative of sinc is the",
                "primitive dsinc, exact at 0 (no 0/0). Smooth at rho = 0, like the field.",
            ],
            ["eq:spheric_3d_sys", "eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl"],
            _state_inputs(),
            closed_loop_jacobian_exprs(closed),
        ),
        FunctionSpec(
            "cartesian_to_spherical",
            "Cartesian state to spherical coordinates relative to a general target.",
            [
                "zeta is computed as atan2(z - z*, horizontal range), equal to",
                "asin((z - z*)/rho) off the z-axis through the target (P6).",
                "Angles come out in [-pi, pi] (before any unwrapping by a tracker).",
            ],
            ["tab:spherical_coords"],
            cart_in,
            [
                ("rho", sp.sqrt(dx**2 + dy**2 + dz**2)),
                ("delta", delta_c),
                ("gamma", delta_c - m.psi + m.psis),
                ("zeta", sp.atan2(dz, h)),
                ("theta_rel", m.theta_c - m.thetas),
            ],
        ),
        FunctionSpec(
            "spherical_to_cartesian",
            "Spherical coordinates relative to a target back to the Cartesian state.",
            [],
            ["tab:spherical_coords"],
            list(zip(STATE_NAMES, m.STATE)) + list(zip(TARGET_NAMES, m.TARGET)),
            list(zip(["x", "y", "z", "psi", "theta_abs"], inv)),
        ),
    ]


# --- sympy -> IR expressions ---------------------------------------------------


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
    results = [[n, to_ir(e, names)] for (n, _), e in zip(spec.outputs, reduced)]
    body, results = _reuse_sines(body, results)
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


def fuse_functions(spec: FunctionSpec, parts: list[dict]) -> dict:
    """Merge already-built IR functions (same inputs) into one by global value
    numbering: every subexpression of every part becomes a node keyed by its
    operation and its operands' nodes, so structurally identical
    subexpressions, in any part, are one node and are computed once.

    Nothing is regrouped: each output is the same tree of floating-point
    operations as in its part (n-ary add/mul keep their operand order), so
    the printed code computes it bit for bit as the part's function does
    (with `spec.merge`, the first part's outputs only; see below). A
    node is a binding if it was one in some part or if it is now used in more
    than one place; the rest stays inline. Bindings are renamed t0, t1, ...
    in the order they are first needed. The outputs are the parts' outputs in
    order, renamed to `spec.outputs`.

    With `spec.merge`, subexpressions of the later parts that are equal to an
    earlier subexpression in value but not in structure (the same arctangent
    written in two algebraic forms) are then replaced by the earlier one when
    the equality is proved exactly (`proved_merges`); the result carries the
    list of merges under "merges" (docs/ir-schema.md), re-proved by P8."""
    input_names = [n for n, _ in spec.inputs]
    for f in parts:
        if f["inputs"] != input_names:
            raise IrError(f"{spec.name}: {f['name']} has inputs {f['inputs']}, not {input_names}")
    dag = _Dag()
    bound: set[int] = set()
    roots: list[int] = []  # part bindings then outputs, in part order
    outputs: list[int] = []
    part_outputs: list[list[int]] = []
    part_envs: list[dict[str, int]] = []
    for f in parts:
        env: dict[str, int] = {}
        for name, e in f["body"]:
            if name in input_names:
                raise IrError(f"{spec.name}: binding {name} of {f['name']} shadows an input")
            env[name] = dag.intern(e, env)
            bound.add(env[name])
            roots.append(env[name])
        part_outputs.append([dag.intern(e, env) for _, e in f["results"]])
        outputs += part_outputs[-1]
        part_envs.append(env)
    out_names = [n for n, _ in spec.outputs]
    if len(outputs) != len(out_names):
        raise IrError(f"{spec.name}: the parts have {len(outputs)} outputs, the spec {len(out_names)}")

    merges: list[Merge] = []
    if spec.merge:
        merges = proved_merges(dag, part_outputs, dict(spec.inputs))
        new_id = dag.substitute({mg.replaced: mg.kept for mg in merges})
        bound = {new_id[i] for i in bound}
        roots = [new_id[i] for i in roots]
        outputs = [new_id[i] for i in outputs]
    nodes = dag.nodes
    children = dag.children

    # Uses over the DAG reachable from the outputs (each node's operands counted once per node).
    reachable: set[int] = set()
    uses: Counter = Counter()
    stack = list(outputs)
    for o in outputs:
        uses[o] += 1
    while stack:
        i = stack.pop()
        if i in reachable:
            continue
        reachable.add(i)
        for c in children(nodes[i]):
            uses[c] += 1
            stack.append(c)
    trivial = lambda i: nodes[i][0] in ("var", "num")  # noqa: E731
    # The node that replaces another is a binding (the merge list names it).
    kept = {new_id[mg.kept] for mg in merges} if merges else set()
    binding = {i for i in reachable if not trivial(i) and (i in bound or uses[i] > 1 or i in kept)}
    # sin(y) and cos(y) of one variable, both needed, are bindings: the
    # renderer computes a bound pair with one sin_cos call (crates/xtask render.rs).
    trig_of_var = {
        (nodes[i][0], nodes[i][1]): i
        for i in reachable
        if nodes[i][0] in ("sin", "cos") and nodes[nodes[i][1]][0] == "var"
    }
    for (op, y), i in trig_of_var.items():
        if op == "sin" and ("cos", y) in trig_of_var:
            binding |= {i, trig_of_var[("cos", y)]}

    names: dict[int, str] = {}
    body: list = []

    def expr(i: int, top: bool = False):
        k = nodes[i]
        if not top and i in binding:
            return names[i]
        if k[0] == "var":
            return k[1]
        if k[0] == "num":
            return ["num", k[1]]
        if k[0] == "powi":
            return ["powi", expr(k[1]), k[2]]
        return [k[0], *[expr(c) for c in k[1:]]]

    def emit(i: int):
        # Post-order: a binding's operands are bound before it (iteratively,
        # the DAG can be deep).
        todo = [(i, False)]
        while todo:
            j, ready = todo.pop()
            if j in names:
                continue
            if ready:
                if j in binding:
                    names[j] = f"t{len(body)}"
                    body.append([names[j], expr(j, top=True)])
                continue
            todo.append((j, True))
            for c in reversed(children(nodes[j])):
                if c not in names:
                    todo.append((c, False))

    for i in roots + outputs:
        if i in reachable:
            emit(i)
    results = [[n, expr(o)] for n, o in zip(out_names, outputs)]
    fn = _meta(spec, body, results)
    if spec.merge:
        # A call merge whose kept call ended up unused (its only uses were
        # replaced by other merges) changes nothing and is not listed.
        fn["merges"] = [
            mg.record(dag, parts, part_envs, names[new_id[mg.kept]])
            for mg in merges
            if new_id[mg.kept] in reachable
        ]
    return fn


class _Dag:
    """Hash-consed expression nodes: ("var", name), ("num", "p/q"),
    ("powi", child, n), (op, child, ...); children always have smaller ids."""

    def __init__(self):
        self.nodes: list[tuple] = []
        self.ids: dict[tuple, int] = {}

    def node(self, key: tuple) -> int:
        if key not in self.ids:
            self.ids[key] = len(self.nodes)
            self.nodes.append(key)
        return self.ids[key]

    def intern(self, e, env) -> int:
        if isinstance(e, str):
            return env[e] if e in env else self.node(("var", e))
        op, *args = e
        if op == "num":
            return self.node(("num", args[0]))
        if op == "powi":
            return self.node(("powi", self.intern(args[0], env), args[1]))
        return self.node((op, *[self.intern(a, env) for a in args]))

    @staticmethod
    def children(k: tuple) -> list[int]:
        if k[0] in ("var", "num"):
            return []
        if k[0] == "powi":
            return [k[1]]
        return list(k[1:])

    def substitute(self, rep: dict[int, int]) -> dict[int, int]:
        """Re-intern every node with `rep` (old id -> earlier old id) applied
        below it; returns old id -> new id. Replacing a node can make two
        parents structurally identical, and they become one node."""
        new_id: dict[int, int] = {}
        for i, k in enumerate(list(self.nodes)):
            if i in rep:
                new_id[i] = new_id[rep[i]]
            elif k[0] in ("var", "num"):
                new_id[i] = self.node(k)
            elif k[0] == "powi":
                new_id[i] = self.node(("powi", new_id[k[1]], k[2]))
            else:
                new_id[i] = self.node((k[0], *[new_id[c] for c in k[1:]]))
        return new_id

    def sympy(self, inputs: dict) -> list:
        """The sympy value of every node (sinc_of checked as in `from_ir`)."""
        out: list = []
        for k in self.nodes:
            op = k[0]
            if op == "var":
                out.append(inputs[k[1]])
            elif op == "num":
                out.append(sp.Rational(k[1]))
            elif op == "powi":
                out.append(out[k[1]] ** int(k[2]))
            else:
                out.append(_apply(op, [out[c] for c in k[1:]]))
        return out

    def numeric(self, point: dict) -> list:
        """Every node's value at `point` (mpmath, at the working precision)."""
        out: list = []
        for k in self.nodes:
            op = k[0]
            if op == "var":
                out.append(point[k[1]])
            elif op == "num":
                out.append(mpmath.mpf(sp.Rational(k[1]).p) / sp.Rational(k[1]).q)
            elif op == "powi":
                out.append(out[k[1]] ** int(k[2]))
            else:
                a = [out[c] for c in k[1:]]
                if op == "add":
                    out.append(mpmath.fsum(a))
                elif op == "mul":
                    out.append(mpmath.fprod(a))
                elif op == "neg":
                    out.append(-a[0])
                elif op == "div":
                    out.append(a[0] / a[1])
                elif op == "sinc_of":
                    out.append(a[1] / a[0] if a[0] != 0 else mpmath.mpf(1))
                elif op == "atan2":
                    out.append(mpmath.atan2(a[0], a[1]))
                elif op == "sinc":
                    out.append(mpmath.sin(a[0]) / a[0] if a[0] != 0 else mpmath.mpf(1))
                else:
                    out.append(getattr(mpmath, op)(a[0]))
        return out


# Merges. A library call is replaced only by the same call of an argument
# proved equal; an algebraic node (add, mul, neg, div, powi) by a node of
# proved equal value that needs no library call the replaced one did not
# need (so sin(theta) cos(gamma) is not replaced by the law's half-angle form
# of it: that would swap two correctly rounded libm values for a longer
# computation, accurate only to an absolute eps).
MERGE_CALLS = ("atan", "sqrt", "sin", "cos", "tan")
MERGE_ALGEBRAIC = ("add", "mul", "neg", "div", "powi")
_FINGERPRINT_DPS = 50
_FINGERPRINT_POINTS = 3


@dataclass
class Merge:
    """Node `replaced` (of part `part`) is replaced by the earlier node `kept`."""

    replaced: int
    kept: int
    part: int
    proof: str  # "equal arguments" (a call) | "equal values" (algebraic)

    def record(self, dag: _Dag, parts: list[dict], envs: list[dict], kept_name: str) -> dict:
        """The JSON record (docs/ir-schema.md): the replaced subexpression as
        written in its part (over that part's bindings), the fused binding
        that replaces it, and what was proved."""
        env = envs[self.part]
        by_node = {}
        for name, i in env.items():
            by_node.setdefault(i, name)

        def write(i: int, top: bool = False):
            k = dag.nodes[i]
            if not top and i in by_node:
                return by_node[i]
            if k[0] == "var":
                return k[1]
            if k[0] == "num":
                return ["num", k[1]]
            if k[0] == "powi":
                return ["powi", write(k[1]), k[2]]
            return [k[0], *[write(c) for c in k[1:]]]

        return {
            "part": parts[self.part]["name"],
            "binding": by_node.get(self.replaced),
            "replaced": write(self.replaced, top=True),
            "by": kept_name,
            "proof": self.proof,
        }


def _fingerprint_points(inputs: dict) -> list[dict]:
    """Seeded points of D (rho > 0, |zeta| < pi/2, positive gains) at which
    every node is evaluated: nodes whose values agree at all of them are the
    candidates for a merge (only a proof makes one)."""
    rng = random.Random(20261213)
    pts = []
    for _ in range(_FINGERPRINT_POINTS):
        p = {}
        for name in inputs:
            if name == "rho" or name.startswith("k"):
                p[name] = mpmath.mpf(rng.uniform(0.2, 3.0))
            elif name == "zeta":
                p[name] = mpmath.mpf(rng.uniform(-1.4, 1.4))
            else:
                p[name] = mpmath.mpf(rng.uniform(-3.0, 3.0))
        pts.append(p)
    return pts


def prove_merge(op_kept: str, kept, op_replaced: str, replaced) -> tuple[bool, str]:
    """Exact check that a node with operation `op_replaced` may be replaced by
    one with `op_kept`. For two library calls `kept` and `replaced` are their
    arguments (sympy): the calls must be the same function and the arguments
    proved equal. Otherwise they are the two nodes' values, which must be
    proved equal. The proof is the atom reduction of `atoms.identity` (zero
    remainder, for all positive gains); anything it cannot prove is refused.
    Returns (proved, "equal arguments" | "equal values" | the reason)."""
    if op_kept in MERGE_CALLS or op_replaced in MERGE_CALLS:
        if op_kept != op_replaced:
            return False, "a library call and another operation"
        how = "equal arguments"
    else:
        how = "equal values"
    if kept == replaced or sp.expand(kept - replaced) == 0:
        return True, how
    try:
        return atoms.identity(kept, replaced)[0], how
    except atoms.AtomizeError:
        return False, how


def proved_merges(dag: _Dag, part_outputs: list[list[int]], inputs: dict) -> list[Merge]:
    """Replacements for the nodes of the parts after the first.

    The first part's nodes are never replaced (its outputs stay bit-identical
    to its own function); a node is only ever replaced by an earlier one (the
    first part's come first, so its forms are preferred). Candidates are
    nodes with the same value at seeded points (50 digits); a candidate is
    taken only if `prove_merge` proves it, exactly. First every library call
    of the later parts is matched with an earlier call; then, walking down
    from the later parts' outputs, every algebraic node is matched with an
    earlier node whose library calls (after the first step) are among its
    own. The result lists every call merge and the algebraic merges that are
    used (an algebraic node whose parent is replaced too is not)."""
    nodes = dag.nodes
    protected = _reach(dag, part_outputs[0])
    with mpmath.workdps(_FINGERPRINT_DPS):
        vals = [dag.numeric(p) for p in _fingerprint_points(inputs)]
        tol = mpmath.mpf(10) ** (10 - _FINGERPRINT_DPS)

    def same_value(a: int, b: int) -> bool:
        """Whether nodes a and b agree at every point to 40 of the 50 digits."""
        with mpmath.workdps(_FINGERPRINT_DPS):
            return all(abs(v[a] - v[b]) <= tol * max(1, abs(v[a]), abs(v[b])) for v in vals)

    syms = dag.sympy(inputs)

    def part_of(b: int) -> int:
        return next(j for j in range(1, len(part_outputs)) if b in later[j])

    later = {j: _reach(dag, outs) for j, outs in enumerate(part_outputs) if j > 0}
    todo = sorted(set().union(*later.values()) - protected)
    rep: dict[int, Merge] = {}
    # 1. Library calls: the same function of a proved-equal argument.
    for b in todo:
        op = nodes[b][0]
        if op not in MERGE_CALLS:
            continue
        for a in range(b):
            if nodes[a][0] == op and a not in rep and same_value(a, b):
                if prove_merge(op, syms[nodes[a][1]], op, syms[nodes[b][1]]) == (True, "equal arguments"):
                    rep[b] = Merge(b, a, part_of(b), "equal arguments")
                    break

    calls_memo: dict[int, frozenset] = {}

    def calls(i: int) -> frozenset:
        """The library calls node i needs (a replaced call: its replacement's)."""
        if i not in calls_memo:
            k = nodes[i]
            if i in rep:
                calls_memo[i] = calls(rep[i].kept)
            else:
                own = frozenset([i]) if k[0] in MERGE_CALLS else frozenset()
                calls_memo[i] = own.union(*[calls(c) for c in dag.children(k)])
        return calls_memo[i]

    # 2. Algebraic nodes, from the outputs down.
    seen: set[int] = set()
    for j in sorted(later):
        stack = list(reversed(part_outputs[j]))
        while stack:
            b = stack.pop()
            if b in seen or b in protected or b in rep:
                continue
            seen.add(b)
            op = nodes[b][0]
            if op in MERGE_ALGEBRAIC:
                need = calls(b)
                for a in range(b):
                    if nodes[a][0] in ("var", "num") or a in rep or not same_value(a, b):
                        continue
                    if not calls(a) <= need:
                        continue
                    if prove_merge(nodes[a][0], syms[a], op, syms[b]) == (True, "equal values"):
                        rep[b] = Merge(b, a, j, "equal values")
                        break
                if b in rep:
                    continue
            if op != "sinc_of":
                stack.extend(reversed(dag.children(nodes[b])))
    # 3. The list: every call merge (each is a library call the parts no
    # longer make in their own form), and the algebraic merges that are used
    # (reached from the outputs without passing through another replaced
    # node; a replaced node's operands are not needed there any more).
    used = [mg for mg in rep.values() if mg.proof == "equal arguments"]
    seen = set()
    stack = [o for outs in part_outputs for o in outs]
    while stack:
        i = stack.pop()
        if i in seen:
            continue
        seen.add(i)
        if i in rep:
            if rep[i].proof == "equal values":
                used.append(rep[i])
            stack.append(rep[i].kept)
            continue
        stack.extend(dag.children(nodes[i]))
    return sorted(used, key=lambda mg: (mg.proof, mg.replaced))


def _reach(dag: _Dag, roots: list[int]) -> set[int]:
    out: set[int] = set()
    stack = list(roots)
    while stack:
        i = stack.pop()
        if i not in out:
            out.add(i)
            stack.extend(dag.children(dag.nodes[i]))
    return out


def build_ir(
    sources_sha256: str,
    specs: list[FunctionSpec] | None = None,
    toolchain: dict[str, str] | None = None,
) -> dict:
    """The IR document; `toolchain` (certificate.toolchain()) records the versions
    that produced it (optional only for tests that build an IR in-process)."""
    specs = specs if specs is not None else function_specs()
    built: dict[str, dict] = {}
    for s in specs:
        if s.fuse:
            missing = [n for n in s.fuse if n not in built]
            if missing:
                raise IrError(f"{s.name} fuses {missing}, which must come before it")
            built[s.name] = fuse_functions(s, [built[n] for n in s.fuse])
        else:
            built[s.name] = build_function(s)
    doc = {
        "schema": SCHEMA,
        "generator": "python -m derive emit",
        "sources_sha256": sources_sha256,
    }
    if toolchain is not None:
        doc["toolchain"] = dict(toolchain)
    doc["functions"] = [built[s.name] for s in specs]
    return doc


def dumps(ir: dict) -> str:
    """Deterministic, diff-friendly JSON: one binding per line."""
    c = lambda v: json.dumps(v, separators=(", ", ": "), ensure_ascii=True)  # noqa: E731
    out = ["{"]
    out.append(f'  "schema": {c(ir["schema"])},')
    out.append(f'  "generator": {c(ir["generator"])},')
    out.append(f'  "sources_sha256": {c(ir["sources_sha256"])},')
    if "toolchain" in ir:
        out.append(f'  "toolchain": {c(ir["toolchain"])},')
    out.append('  "functions": [')
    for i, f in enumerate(ir["functions"]):
        out.append("    {")
        for key in ("name", "summary", "doc", "equations", "inputs", "outputs"):
            out.append(f'      "{key}": {c(f[key])},')
        for key in ("body", "results"):
            out.append(f'      "{key}": [')
            rows = f[key]
            for j, row in enumerate(rows):
                out.append("        " + c(row) + ("," if j + 1 < len(rows) else ""))
            out.append("      ],")
        if "merges" in f:
            out.append('      "merges": [')
            rows = f["merges"]
            for j, row in enumerate(rows):
                out.append("        " + c(row) + ("," if j + 1 < len(rows) else ""))
            out.append("      ],")
        out.append(f'      "op_counts": {c(f["op_counts"])}')
        out.append("    }" + ("," if i + 1 < len(ir["functions"]) else ""))
    out.append("  ]")
    out.append("}")
    return "\n".join(out) + "\n"


# --- P8 --------------------------------------------------------------------------


def rebuild_env(fn: dict, inputs: dict) -> dict:
    """Evaluate an IR function's bindings symbolically: name -> sympy expression."""
    env = dict(inputs)
    for name, e in fn["body"]:
        if name in env:
            raise IrError(f"{fn['name']}: name {name} bound twice")
        env[name] = from_ir(e, env)
    return env


def rebuild(fn: dict, inputs: dict) -> dict:
    """Evaluate an IR function symbolically: output name -> sympy expression."""
    env = rebuild_env(fn, inputs)
    return {name: from_ir(e, env) for name, e in fn["results"]}


def infix(e) -> str:
    """An IR expression as a one-line formula (for the certificate)."""
    if isinstance(e, str):
        return e
    op, *a = e
    if op == "num":
        return a[0] if "/" not in a[0] and not a[0].startswith("-") else f"({a[0]})"
    if op == "powi":
        return f"{infix(a[0])}^{a[1]}"
    if op in ("add", "mul"):
        return "(" + (" + " if op == "add" else "*").join(infix(x) for x in a) + ")"
    if op == "neg":
        return f"-{infix(a[0])}"
    if op == "div":
        return f"({infix(a[0])}/{infix(a[1])})"
    return f"{op}({', '.join(infix(x) for x in a)})"


def check_merges(fn: dict, by_name: dict, inputs: dict) -> list[dict]:
    """P8 detail of a fused function: re-prove each recorded merge from the IR
    text (the replaced subexpression rebuilt in its part, the binding that
    replaces it rebuilt in the fused function)."""
    checks = []
    try:
        fused_env = rebuild_env(fn, inputs)
    except (IrError, KeyError, TypeError, ValueError) as err:
        return [{"what": f"{fn['name']}: merges: {err}", "status": "failed"}]
    fused_body = dict(fn["body"])
    for mg in fn.get("merges", []):
        what = (
            f"{fn['name']}: {mg['part']}'s {infix(mg['replaced'])}"
            + (f" ({mg['binding']})" if mg.get("binding") else "")
            + f" computed as {mg['by']} = {infix(fused_body.get(mg['by'], '?'))}"
        )
        try:
            part_env = rebuild_env(by_name[mg["part"]], inputs)
            kept_ir, replaced_ir = fused_body[mg["by"]], mg["replaced"]
            if kept_ir[0] in MERGE_CALLS and replaced_ir[0] in MERGE_CALLS:
                kept, replaced = from_ir(kept_ir[1], fused_env), from_ir(replaced_ir[1], part_env)
            else:
                kept, replaced = fused_env[mg["by"]], from_ir(replaced_ir, part_env)
            ok, how = prove_merge(kept_ir[0], kept, replaced_ir[0], replaced)
            ok = ok and how == mg["proof"]
        except (IrError, KeyError, TypeError, ValueError) as err:
            ok, how = False, str(err)
        checks.append({"what": f"{what} ({how})", "status": "proved" if ok else "failed"})
    return checks


def p8_ir_matches(ir_text: str, specs: list[FunctionSpec] | None = None) -> Result:
    specs = specs if specs is not None else function_specs()
    res = Result(
        "P8",
        "The IR, parsed back from its JSON text, equals the proved expressions",
        ["(all of the above)"],
        "each IR function is parsed from the emitted JSON text and rebuilt by substituting its "
        "bindings; the rebuilt outputs must equal the source expressions exactly (sympy structural "
        "equality after canonicalisation, else the exact atom reduction); any difference fails. "
        "In a fused function every recorded merge (a subexpression of a later part, rebuilt in "
        "that part, computed instead by a binding of the fused function) is re-proved first: a "
        "library call must be the same call of an argument proved equal, an algebraic "
        "subexpression must have a value proved equal",
        "failed",
    )
    ir = json.loads(ir_text)
    by_name = {f["name"]: f for f in ir["functions"]}
    for spec in specs:
        fn = by_name.get(spec.name)
        if fn is None:
            res.checks.append({"what": f"{spec.name}: missing from the IR", "status": "failed"})
            continue
        inputs = {n: s for n, s in spec.inputs}
        if spec.fuse:
            res.checks += check_merges(fn, by_name, inputs)
        try:
            rebuilt = rebuild(fn, inputs)
        except (IrError, KeyError, TypeError, ValueError) as err:
            res.checks.append({"what": f"{spec.name}: {err}", "status": "failed"})
            continue
        for out_name, src in spec.outputs:
            got = rebuilt.get(out_name)
            ok = got is not None and (got == src or sp.expand(got - src) == 0)
            how = "structural"
            if not ok and got is not None:
                try:
                    ok = atoms.identity(got, src)[0]
                    how = "atom reduction"
                except atoms.AtomizeError:
                    ok = False
            res.checks.append(
                {"what": f"{spec.name}.{out_name} ({how})", "status": "proved" if ok else "failed"}
            )
    res.status = "proved" if res.checks and all(c["status"] == "proved" for c in res.checks) else "failed"
    return res
