"""Fusion: several IR functions with the same inputs merged into one by
global value numbering, each merge of structurally different expressions
proved (and recorded for P8 to re-prove)."""

from __future__ import annotations

import random
from collections import Counter
from dataclasses import dataclass

import mpmath
import sympy as sp

from . import atoms
from .ir_lower import IrError, _apply, _meta
from .ir_specs import FunctionSpec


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
    results = [[n, expr(o)] for n, o in zip(out_names, outputs, strict=True)]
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
