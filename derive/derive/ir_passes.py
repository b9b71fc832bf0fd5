"""Code-generation passes on a lowered IR function (after CSE, before the
operation counts): rewrites a compiler would not make on its own, because
they change the rounding (LLVM keeps `a / b` a division without fast-math).
Each pass keeps the function's value exactly (P8 re-proves every output from
the IR text) and changes the floating-point result by a few ulp at most
(derive/tests/test_ir_passes.py evaluates every IR function before and after
at random points of D).

* `shared_trig`: tan(y) of a variable whose sine and cosine the function
  computes anyway becomes sin(y)/cos(y), and both are bindings, so the
  renderer computes them with one sin_cos call (crates/xtask render.rs): one
  library call instead of three.
* `reuse_reciprocals`: where the function binds r = 1/x, every other division
  by x, by a power x^n, by sqrt(x) or by a product of these becomes a
  multiplication by r (r^n, sqrt(x) r): a division costs about 13 cycles of
  latency on x86-64, a multiplication 3 to 4."""

from __future__ import annotations

import json

ONE = ["num", "1"]


def optimize(body: list, results: list) -> tuple[list, list]:
    """All passes, in order; then unused bindings are dropped and the rest
    ordered so that each is bound after its operands."""
    body, results = shared_trig(body, results)
    body, results = reuse_reciprocals(body, results)
    return _schedule(body, results)


def _key(e) -> str:
    return json.dumps(e, separators=(",", ":"))


def _walk(e, f):
    """Rebuild `e` bottom-up with `f` applied to every compound node."""
    if isinstance(e, str) or e[0] == "num":
        return e
    if e[0] == "powi":
        return f(["powi", _walk(e[1], f), e[2]])
    return f([e[0], *[_walk(a, f) for a in e[1:]]])


def _nodes(e):
    if isinstance(e, str) or e[0] == "num":
        return
    yield e
    for a in [e[1]] if e[0] == "powi" else e[1:]:
        yield from _nodes(a)


def _mul(*factors):
    """A product, flattened, the factor 1 dropped."""
    out = []
    for x in factors:
        if x == ONE:
            continue
        out += x[1:] if isinstance(x, list) and x[0] == "mul" else [x]
    if not out:
        return ONE
    return out[0] if len(out) == 1 else ["mul", *out]


def _power(base, n: int):
    """base^n for n >= 1 (one home, so that a test can break it)."""
    return base if n == 1 else ["powi", base, n]


# ------------------------------------------------------------- shared_trig


def _quotient(s: str, c: str):
    """tan = sin / cos (one home, so that a test can break it)."""
    return ["div", s, c]


def shared_trig(body: list, results: list) -> tuple[list, list]:
    """For each variable y with tan(y) and both sin(y), cos(y) in the
    function: sin(y) and cos(y) become bindings (if they are not already;
    then every inline occurrence uses them) and tan(y) becomes
    div(sin(y), cos(y)). Nothing changes for a variable whose sine or cosine
    the function does not compute: there the tangent is one call, the
    quotient two."""
    seen: dict[str, set] = {}
    for _, e in body + results:
        for n in _nodes(e):
            if n[0] in ("sin", "cos", "tan") and isinstance(n[1], str):
                seen.setdefault(n[1], set()).add(n[0])
    targets = sorted(y for y, ops in seen.items() if ops == {"sin", "cos", "tan"})
    if not targets:
        return body, results
    bound = {_key(e): name for name, e in body}
    used = {name for name, _ in body}
    new_bindings = []
    names: dict[tuple[str, str], str] = {}
    for y in targets:
        for op in ("sin", "cos"):
            k = _key([op, y])
            if k in bound:
                names[(op, y)] = bound[k]
            else:
                name = _fresh(used, f"{op}_{y}")
                new_bindings.append([name, [op, y]])
                names[(op, y)] = name

    def rewrite(n):
        if n[0] in ("sin", "cos") and isinstance(n[1], str) and (n[0], n[1]) in names:
            return names[(n[0], n[1])]
        if n[0] == "tan" and isinstance(n[1], str) and ("sin", n[1]) in names:
            return _quotient(names[("sin", n[1])], names[("cos", n[1])])
        return n

    out = list(new_bindings)
    for name, e in body:
        if (e[0] in ("sin", "cos")) and isinstance(e[1], str) and names.get((e[0], e[1])) == name:
            out.append([name, e])  # the binding itself stays
        else:
            out.append([name, _walk(e, rewrite)])
    return out, [[n, _walk(e, rewrite)] for n, e in results]


def _fresh(used: set, stem: str) -> str:
    name, i = stem, 1
    while name in used:
        name, i = f"{stem}_{i}", i + 1
    used.add(name)
    return name


# -------------------------------------------------------- reuse_reciprocals


def reuse_reciprocals(body: list, results: list) -> tuple[list, list]:
    """Where a binding r = div(1, x) exists, `div(a, d)` with 1/d expressible
    through such bindings becomes `mul(a, 1/d)`, for d (through the bindings
    it names) one of: x itself; x^n (1/d = r^n); sqrt(x) (1/d = sqrt(x) r);
    a product of such factors. A reciprocal binding whose own denominator is
    sqrt(x) with 1/x bound becomes sqrt(x) * (1/x) (so 1/N and 1/N^2 cost
    one division, and sqrt and the division run side by side)."""
    value = {name: e for name, e in body}
    recip = {}
    for name, e in body:
        if e[0] == "div" and e[1] == ONE and _key(e[2]) not in recip:
            recip[_key(e[2])] = name

    def inverse(d, own: str | None, depth: int = 0):
        """An expression for 1/d without a division, or None."""
        k = _key(d)
        if k in recip and recip[k] != own:
            return recip[k]
        if depth > 8:
            return None
        # `written` is d as the code names it (a binding's name is reused).
        written = d
        if isinstance(d, str):
            if d not in value:
                return None
            d = value[d]
            if _key(d) in recip and recip[_key(d)] != own:
                return recip[_key(d)]
        if d[0] == "powi":
            r = inverse(d[1], own, depth + 1)
            return None if r is None else _power(r, d[2])
        if d[0] == "sqrt":
            # 1/sqrt(x) = sqrt(x) * (1/x)
            r = recip.get(_key(d[1]))
            if r is None and isinstance(d[1], str) and d[1] in value:
                r = recip.get(_key(value[d[1]]))
            if r is None or r == own:
                return None
            return _mul(written, r)
        if d[0] == "mul":
            parts = [inverse(f, own, depth + 1) for f in d[1:]]
            return None if any(p is None for p in parts) else _mul(*parts)
        return None

    def rewriter(own: str | None):
        def rewrite(n):
            if n[0] != "div":
                return n
            r = inverse(n[2], own)
            return n if r is None else _mul(n[1], r)

        return rewrite

    out = [[name, _walk(e, rewriter(name))] for name, e in body]
    return out, [[n, _walk(e, rewriter(None))] for n, e in results]


# ------------------------------------------------------------------ schedule


def _names_in(e, out: set):
    if isinstance(e, str):
        out.add(e)
        return
    if e[0] == "num":
        return
    for a in [e[1]] if e[0] == "powi" else e[1:]:
        _names_in(a, out)


def _schedule(body: list, results: list) -> tuple[list, list]:
    """Drop bindings no result needs; order the rest so that each comes after
    the bindings it names (stable: otherwise in the given order)."""
    value = {name: e for name, e in body}
    deps = {}
    for name, e in body:
        s: set = set()
        _names_in(e, s)
        deps[name] = [d for d in s if d in value]
    needed: set = set()
    stack = []
    for _, e in results:
        s: set = set()
        _names_in(e, s)
        stack += [d for d in s if d in value]
    while stack:
        n = stack.pop()
        if n not in needed:
            needed.add(n)
            stack += deps[n]
    order: list = []
    state: dict[str, int] = {}  # 1: in progress, 2: placed
    for name, _ in body:
        if name not in needed or state.get(name) == 2:
            continue
        todo = [(name, False)]
        while todo:
            n, ready = todo.pop()
            if ready:
                state[n] = 2
                order.append(n)
                continue
            if state.get(n) == 2:
                continue
            if state.get(n) == 1:
                raise ValueError(f"IR pass made a cycle through binding {n}")
            state[n] = 1
            todo.append((n, True))
            for d in sorted((d for d in deps[n] if state.get(d) != 2), key=lambda d: -_index(body, d)):
                todo.append((d, False))
    return [[n, value[n]] for n in order], results


def _index(body: list, name: str) -> int:
    for i, (n, _) in enumerate(body):
        if n == name:
            return i
    return -1
