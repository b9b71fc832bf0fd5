"""The code-generation passes (derive/derive/ir_passes.py): every IR function
after the passes computes what it computed before them, to rounding, at
random points of D (Python floats, the Rust printer's operation order); the
law needs fewer divisions and no function computes a tangent beside its sine
and cosine. Companions: a deliberately broken rewrite is caught by the same
comparison."""

from __future__ import annotations

import math
import random

import pytest

from derive import ir, ir_passes, ir_specs

# Normwise relative difference allowed between a function before and after
# the passes (a few ulp of rounding; a wrong rewrite differs by O(1)).
TOL = 1e-13


def _identity(body, results):
    return body, results


@pytest.fixture(scope="module")
def passed():
    return {f["name"]: f for f in ir.build_ir("test")["functions"]}


@pytest.fixture(scope="module")
def unpassed():
    mp = pytest.MonkeyPatch()
    mp.setattr(ir_passes, "optimize", _identity)
    try:
        return {f["name"]: f for f in ir.build_ir("test")["functions"]}
    finally:
        mp.undo()


def eval_ir(fn: dict, args: list[float]) -> list[float]:
    """Python float evaluation in the Rust printer's order (left folds)."""
    env = dict(zip(fn["inputs"], args, strict=True))

    def fold(xs, f):
        r = xs[0]
        for x in xs[1:]:
            r = f(r, x)
        return r

    def ev(e):
        if isinstance(e, str):
            return env[e]
        op, *a = e
        if op == "num":
            p, _, q = a[0].partition("/")
            return int(p) / int(q or 1)
        if op == "powi":
            return fold([ev(a[0])] * a[1], lambda x, y: x * y)
        xs = [ev(x) for x in a]
        if op == "add":
            return fold(xs, lambda x, y: x + y)
        if op == "mul":
            return fold(xs, lambda x, y: x * y)
        if op == "sinc_of":
            return 1.0 if xs[0] == 0 else xs[1] / xs[0]
        if op == "sinc":
            return 1.0 if xs[0] == 0 else math.sin(xs[0]) / xs[0]
        if op == "dsinc":
            x = xs[0]
            return 0.0 if x == 0 else (x * math.cos(x) - math.sin(x)) / (x * x)
        return {
            "neg": lambda x: -x,
            "div": lambda x, y: x / y,
            "sqrt": math.sqrt,
            "sin": math.sin,
            "cos": math.cos,
            "tan": math.tan,
            "atan": math.atan,
            "atan2": math.atan2,
        }[op](*xs)

    for name, e in fn["body"]:
        env[name] = ev(e)
    return [ev(e) for _, e in fn["results"]]


def random_point(names: list[str], rng: random.Random) -> list[float]:
    """A point of D (rho > 0, |zeta| < 1.3, gains in [0.2, 3]) for the state
    functions; any finite point for the others."""
    out = []
    for n in names:
        if n == "rho" or n.startswith("k"):
            out.append(rng.uniform(0.2, 3.0))
        elif n == "zeta":
            out.append(rng.uniform(-1.3, 1.3))
        else:
            out.append(rng.uniform(-3.0, 3.0))
    return out


def worst_difference(a: dict, b: dict, points: int = 300, seed: int = 13) -> float:
    """max over random points of |a - b| / max(1, |b|), outputs normwise."""
    rng = random.Random(seed)
    worst = 0.0
    for _ in range(points):
        x = random_point(a["inputs"], rng)
        ya, yb = eval_ir(a, x), eval_ir(b, x)
        scale = max(1.0, max(abs(y) for y in yb))
        worst = max(worst, max(abs(p - q) for p, q in zip(ya, yb, strict=True)) / scale)
    return worst


def test_every_function_computes_what_it_did_before_the_passes(passed, unpassed):
    assert passed.keys() == unpassed.keys()
    changed = []
    for name in passed:
        w = worst_difference(passed[name], unpassed[name])
        assert w <= TOL, f"{name}: {w:.3e}"
        if passed[name]["body"] != unpassed[name]["body"] or passed[name]["results"] != unpassed[name]["results"]:
            changed.append(name)
    # The passes do apply (to the law above all).
    assert {"law", "errors", "closed_loop_field", "closed_loop_jacobian"} <= set(changed)


def test_the_law_needs_half_the_divisions(passed, unpassed):
    law, before = passed["law"]["op_counts"], unpassed["law"]["op_counts"]
    assert before["div"] == 6 and law["div"] == 3
    # Library calls are unchanged (sin_cos is fused by the renderer).
    for op in ("sin", "cos", "atan", "sqrt", "sinc_of"):
        assert law[op] == before[op]
    assert passed["closed_loop_jacobian"]["op_counts"]["div"] < unpassed["closed_loop_jacobian"]["op_counts"]["div"]


def test_no_tangent_beside_its_sine_and_cosine(passed, unpassed):
    assert unpassed["errors"]["op_counts"].get("tan") == 1
    for name, f in passed.items():
        assert "tan" not in f["op_counts"], name
    # errors' sin(zeta) and cos(zeta) are both bindings (one sin_cos call).
    bound = {tuple(e) for _, e in passed["errors"]["body"] if isinstance(e, list)}
    assert ("sin", "zeta") in bound and ("cos", "zeta") in bound


def test_each_binding_comes_after_its_operands(passed):
    for f in passed.values():
        known = set(f["inputs"])
        for name, e in f["body"]:
            s: set = set()
            ir_passes._names_in(e, s)
            assert s <= known, (f["name"], name, s - known)
            known.add(name)


def built(name: str) -> dict:
    """One (unfused) IR function, built with the passes as they are now."""
    specs = [s for s in ir_specs.function_specs() if s.name == name]
    return ir.build_ir("test", specs)["functions"][0]


def test_a_wrong_power_of_a_reciprocal_is_caught(unpassed, monkeypatch):
    monkeypatch.setattr(ir_passes, "_power", lambda base, n: ["powi", base, n + 1])
    assert worst_difference(built("law"), unpassed["law"]) > 1e-3


def test_a_wrong_tangent_quotient_is_caught(unpassed, monkeypatch):
    monkeypatch.setattr(ir_passes, "_quotient", lambda s, c: ["div", c, s])
    assert worst_difference(built("errors"), unpassed["errors"]) > 1e-3


def test_a_reciprocal_reused_for_the_wrong_denominator_is_caught(passed, unpassed):
    # The pass's output for the law with one reciprocal swapped: 1/cos(zeta)
    # used where 1/N^2 belongs.
    law = passed["law"]
    body = [[n, ["div", ir_passes.ONE, "t0"]] if e == ["div", ir_passes.ONE, "t5"] else [n, e] for n, e in law["body"]]
    assert body != law["body"]
    assert worst_difference({**law, "body": body}, unpassed["law"]) > 1e-3


def test_schedule_refuses_a_cycle():
    with pytest.raises(ValueError, match="cycle"):
        ir_passes._schedule([["a", ["neg", "b"]], ["b", ["neg", "a"]]], [["out", "a"]])
