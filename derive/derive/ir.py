"""The IR: proved expressions -> CSE -> straight-line functions (docs/ir-schema.md),
and proof obligation P8 (the IR, parsed back from its JSON text, equals the
expressions it was made from)."""

from __future__ import annotations

import json
from collections import Counter
from dataclasses import dataclass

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
        ),
        FunctionSpec(
            "filter_terms",
            "V and the input row a(Theta) together, for a CLF safety filter.",
            [
                "V_lyap is V (as lyapunov), a_v, a_q, a_r_tilde are the input row (as input_row):",
                "the IR of lyapunov and input_row merged, identical subexpressions computed once,",
                "so every output is bit-identical to the separate function's.",
                "a_v contains 1/rho (only a_v * v is smooth at rho = 0).",
            ],
            ["eq:V_def", "eq:spheric_3d_sys"],
            _state_inputs(),
            filter_out,
            fuse=("lyapunov", "input_row"),
        ),
        FunctionSpec(
            "law_and_filter_terms",
            "The law, V and the input row a(Theta) together, for a CLF safety filter.",
            [
                "v, q, r_tilde, r are the law's trig-eliminated stable forms (as law, proved in P6);",
                "V_lyap, a_v, a_q, a_r_tilde are V and the input row (as filter_terms): the IR of",
                "law, lyapunov and input_row merged, identical subexpressions computed once, so",
                "every output is bit-identical to the separate function's.",
                "a_v contains 1/rho (only a_v * v is smooth at rho = 0).",
            ],
            ["eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl", "eq:omega_actual", "eq:V_def", "eq:spheric_3d_sys"],
            _state_inputs(),
            law_out + filter_out,
            fuse=("law", "lyapunov", "input_row"),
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
    a = [from_ir(y, env) for y in args] if op not in ("powi",) else None
    if op == "add":
        return sp.Add(*a)
    if op == "mul":
        return sp.Mul(*a)
    if op == "neg":
        return -a[0]
    if op == "div":
        return a[0] / a[1]
    if op == "powi":
        return from_ir(args[0], env) ** int(args[1])
    if op == "sqrt":
        return sp.sqrt(a[0])
    if op == "atan2":
        return sp.atan2(a[0], a[1])
    if op == "sinc":
        return atoms.sinc(a[0])
    if op == "sinc_of":
        # sinc(x) given s = sin(x): valid only if s really is sin(x).
        if a[1] != sp.sin(a[0]):
            raise IrError(f"sinc_of({args[0]}, {args[1]}): {args[1]} is not sin({args[0]})")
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
    the printed code computes it bit for bit as the part's function does. A
    node is a binding if it was one in some part or if it is now used in more
    than one place; the rest stays inline. Bindings are renamed t0, t1, ...
    in the order they are first needed. The outputs are the parts' outputs in
    order, renamed to `spec.outputs`."""
    input_names = [n for n, _ in spec.inputs]
    for f in parts:
        if f["inputs"] != input_names:
            raise IrError(f"{spec.name}: {f['name']} has inputs {f['inputs']}, not {input_names}")
    nodes: list[tuple] = []  # node id -> key
    ids: dict[tuple, int] = {}

    def node(key: tuple) -> int:
        if key not in ids:
            ids[key] = len(nodes)
            nodes.append(key)
        return ids[key]

    def intern(e, env) -> int:
        if isinstance(e, str):
            return env[e] if e in env else node(("var", e))
        op, *args = e
        if op == "num":
            return node(("num", args[0]))
        if op == "powi":
            return node(("powi", intern(args[0], env), args[1]))
        return node((op, *[intern(a, env) for a in args]))

    bound: set[int] = set()
    roots: list[int] = []  # part bindings then outputs, in part order
    outputs: list[int] = []
    for f in parts:
        env: dict[str, int] = {}
        for name, e in f["body"]:
            if name in input_names:
                raise IrError(f"{spec.name}: binding {name} of {f['name']} shadows an input")
            env[name] = intern(e, env)
            bound.add(env[name])
            roots.append(env[name])
        for _, e in f["results"]:
            outputs.append(intern(e, env))
    out_names = [n for n, _ in spec.outputs]
    if len(outputs) != len(out_names):
        raise IrError(f"{spec.name}: the parts have {len(outputs)} outputs, the spec {len(out_names)}")

    def children(k: tuple) -> list[int]:
        if k[0] in ("var", "num"):
            return []
        if k[0] == "powi":
            return [k[1]]
        return list(k[1:])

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
    binding = {i for i in reachable if not trivial(i) and (i in bound or uses[i] > 1)}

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
    return _meta(spec, body, results)


def build_ir(sources_sha256: str, specs: list[FunctionSpec] | None = None) -> dict:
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
    return {
        "schema": SCHEMA,
        "generator": "python -m derive emit",
        "sources_sha256": sources_sha256,
        "functions": [built[s.name] for s in specs],
    }


def dumps(ir: dict) -> str:
    """Deterministic, diff-friendly JSON: one binding per line."""
    c = lambda v: json.dumps(v, separators=(", ", ": "), ensure_ascii=True)  # noqa: E731
    out = ["{"]
    out.append(f'  "schema": {c(ir["schema"])},')
    out.append(f'  "generator": {c(ir["generator"])},')
    out.append(f'  "sources_sha256": {c(ir["sources_sha256"])},')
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
        out.append(f'      "op_counts": {c(f["op_counts"])}')
        out.append("    }" + ("," if i + 1 < len(ir["functions"]) else ""))
    out.append("  ]")
    out.append("}")
    return "\n".join(out) + "\n"


# --- P8 --------------------------------------------------------------------------


def rebuild(fn: dict, inputs: dict) -> dict:
    """Evaluate an IR function symbolically: output name -> sympy expression."""
    env = dict(inputs)
    for name, e in fn["body"]:
        if name in env:
            raise IrError(f"{fn['name']}: name {name} bound twice")
        env[name] = from_ir(e, env)
    return {name: from_ir(e, env) for name, e in fn["results"]}


def p8_ir_matches(ir_text: str, specs: list[FunctionSpec] | None = None) -> Result:
    specs = specs if specs is not None else function_specs()
    res = Result(
        "P8",
        "The IR, parsed back from its JSON text, equals the proved expressions",
        ["(all of the above)"],
        "each IR function is parsed from the emitted JSON text and rebuilt by substituting its "
        "bindings; the rebuilt outputs must equal the source expressions exactly (sympy structural "
        "equality after canonicalisation, else the exact atom reduction); any difference fails",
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
