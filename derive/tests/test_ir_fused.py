"""The fused IR functions (filter_terms, law_and_filter_terms): proved like the
others (P8), and built so that each output is the same tree of floating-point
operations as in the function it comes from (hence bit-identical in Rust)."""

from __future__ import annotations

import hashlib
import json
import math

import pytest

from derive import ir

FUSED = {
    "filter_terms": (["lyapunov", "input_row"], ["V_lyap", "a_v", "a_q", "a_r_tilde"]),
    "law_and_filter_terms": (
        ["law", "lyapunov", "input_row"],
        ["v", "q", "r_tilde", "r", "V_lyap", "a_v", "a_q", "a_r_tilde"],
    ),
}


@pytest.fixture(scope="module")
def ir_text():
    return ir.dumps(ir.build_ir("test"))


@pytest.fixture(scope="module")
def by_name(ir_text):
    return {f["name"]: f for f in json.loads(ir_text)["functions"]}


def tree_signatures(fn: dict) -> list[str]:
    """A hash of each output's expression tree with every binding inlined: two
    outputs have the same signature iff they perform the same operations on
    the same operands in the same order (independent of binding names and of
    which subexpressions are bound)."""
    env: dict[str, str] = {}

    def sig(e) -> str:
        if isinstance(e, str):
            return env.get(e, "in:" + e)
        op, *args = e
        if op == "num":
            parts = ["num", args[0]]
        elif op == "powi":
            parts = ["powi", sig(args[0]), str(args[1])]
        else:
            parts = [op, *[sig(a) for a in args]]
        return hashlib.sha256("(".join(parts).encode() + b")").hexdigest()

    for name, e in fn["body"]:
        env[name] = sig(e)
    return [sig(e) for _, e in fn["results"]]


def eval_ir(fn: dict, args: list[float]) -> list[float]:
    """Python float evaluation with the Rust printer's order (left folds)."""
    env = dict(zip(fn["inputs"], args))

    def ev(e):
        if isinstance(e, str):
            return env[e]
        op, *a = e
        if op == "num":
            p, _, q = a[0].partition("/")
            return int(p) / int(q or 1)
        if op == "powi":
            b = ev(a[0])
            r = b
            for _ in range(a[1] - 1):
                r *= b
            return r
        xs = [ev(x) for x in a]
        if op == "add":
            r = xs[0]
            for x in xs[1:]:
                r += x
            return r
        if op == "mul":
            r = xs[0]
            for x in xs[1:]:
                r *= x
            return r
        if op == "sinc_of":
            return 1.0 if xs[0] == 0 else xs[1] / xs[0]
        return {
            "neg": lambda x: -x,
            "div": lambda x, y: x / y,
            "sqrt": math.sqrt,
            "sin": math.sin,
            "cos": math.cos,
            "tan": math.tan,
            "atan": math.atan,
        }[op](*xs)

    for name, e in fn["body"]:
        env[name] = ev(e)
    return [ev(e) for _, e in fn["results"]]


def test_the_fused_functions_are_in_the_ir_and_proved(ir_text, by_name):
    res = ir.p8_ir_matches(ir_text)
    assert res.ok
    for name, (_, outputs) in FUSED.items():
        assert by_name[name]["outputs"] == outputs
        assert by_name[name]["inputs"] == by_name["law"]["inputs"]
        proved = [c["what"] for c in res.checks if c["what"].startswith(name + ".")]
        assert len(proved) == len(outputs)


@pytest.mark.parametrize("name", sorted(FUSED))
def test_fused_outputs_are_the_parts_operation_trees(by_name, name):
    parts, _ = FUSED[name]
    want = [s for p in parts for s in tree_signatures(by_name[p])]
    assert tree_signatures(by_name[name]) == want


@pytest.mark.parametrize("name", sorted(FUSED))
def test_fused_outputs_evaluate_bit_identically(by_name, name):
    parts, _ = FUSED[name]
    for state in ([1.3, 0.4, -0.7, 0.3, 0.2], [2e-3, -12.0, 9.0, -1.5, 4.0], [50.0, 0.0, 0.0, 1.2, 0.0]):
        args = state + [0.6, 0.5, 0.25, 1.0, 0.5]
        want = [x for p in parts for x in eval_ir(by_name[p], args)]
        got = eval_ir(by_name[name], args)
        assert [x.hex() for x in got] == [x.hex() for x in want]


def test_fusion_shares_subexpressions(by_name):
    f = by_name["law_and_filter_terms"]
    separate = sum(sum(by_name[p]["op_counts"].values()) for p in FUSED[f["name"]][0])
    assert sum(f["op_counts"].values()) < separate
    # cos(zeta) is computed once, though law, lyapunov and input_row each need it.
    text = json.dumps(f["body"] + f["results"])
    assert text.count('["cos", "zeta"]') == 1


def test_a_regrouped_fused_output_is_caught_by_the_tree_check_not_by_p8(ir_text):
    # Companion: regrouping V = a + b + ... into (a + b) + ... is the same
    # mathematics (P8 still proves it) but not the same floating-point
    # operations; the tree check must see it.
    doc = json.loads(ir_text)
    f = next(f for f in doc["functions"] if f["name"] == "filter_terms")
    i = f["outputs"].index("V_lyap")
    op, a, b, *rest = f["results"][i][1]
    assert op == "add" and rest
    f["results"][i][1] = ["add", ["add", a, b], *rest]
    assert ir.p8_ir_matches(json.dumps(doc)).ok
    by = {g["name"]: g for g in doc["functions"]}
    want = [s for p in FUSED["filter_terms"][0] for s in tree_signatures(by[p])]
    got = tree_signatures(f)
    assert got != want and got[1:] == want[1:]


def test_p8_fails_on_a_wrong_fused_output(ir_text):
    doc = json.loads(ir_text)
    f = next(f for f in doc["functions"] if f["name"] == "law_and_filter_terms")
    i = f["outputs"].index("a_q")
    f["results"][i][1] = ["add", f["results"][i][1], ["num", "1/1000000"]]
    res = ir.p8_ir_matches(json.dumps(doc))
    assert not res.ok
    assert [c["what"] for c in res.checks if c["status"] != "proved"] == ["law_and_filter_terms.a_q (atom reduction)"]


def test_fusion_rejects_parts_with_other_inputs():
    specs = {s.name: s for s in ir.function_specs()}
    parts = [ir.build_function(specs["lyapunov"]), ir.build_function(specs["open_loop_field"])]
    with pytest.raises(ir.IrError):
        ir.fuse_functions(specs["filter_terms"], parts)


def test_a_constant_residual_is_a_failed_identity_not_a_crash():
    # The wrong a_q above differs from the source by a constant; the atom
    # reduction must report that as unproved (it used to raise GeneratorsNeeded).
    import sympy as sp

    from derive import atoms
    from derive import model as m

    assert not atoms.identity(m.theta + sp.Rational(1, 10**6), m.theta)[0]
    assert atoms.identity(m.theta, m.theta)[0]
