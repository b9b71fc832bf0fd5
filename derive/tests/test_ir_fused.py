"""The fused IR functions (filter_terms, law_and_filter_terms): proved like the
others (P8). Built from the IR of their parts: structurally identical
subexpressions are shared, so the first part's outputs are the same trees of
floating-point operations as in its own function (hence bit-identical in
Rust); subexpressions of the later parts equal to an earlier one only in
value are replaced by it when the equality is proved exactly (the merges,
re-proved in P8)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections import Counter

import pytest
import sympy as sp

from derive import ir, ir_fuse, ir_lower, ir_specs, obligations
from derive import model as m

# name -> (parts, outputs, number of outputs of the first part, which stay bit-identical)
FUSED = {
    "filter_terms": (["lyapunov", "input_row", "pitch_cosine"], ["V_lyap", "a_v", "a_q", "a_r_tilde", "cos_theta"], 1),
    "law_and_filter_terms": (
        ["law", "lyapunov", "input_row", "pitch_cosine"],
        ["v", "q", "r_tilde", "r", "V_lyap", "a_v", "a_q", "a_r_tilde", "cos_theta"],
        4,
    ),
}

# The op counts docs/ir-schema.md states for the library calls of the fused
# functions (before the merges: 4 and 5 atan, 2 and 4 sqrt).
CALLS = {
    "filter_terms": {"atan": 2, "cos": 3, "sin": 3, "sqrt": 1},
    "law_and_filter_terms": {"atan": 2, "cos": 5, "sin": 5, "sqrt": 2},
}
CALLS_UNMERGED = {
    "filter_terms": {"atan": 4, "cos": 3, "sin": 3, "sqrt": 2},
    "law_and_filter_terms": {"atan": 5, "cos": 5, "sin": 5, "sqrt": 3},
}
# All operations (op_counts summed): structural sharing only, with the merges.
TOTALS = {"filter_terms": (110, 99), "law_and_filter_terms": (264, 245)}


@pytest.fixture(scope="module")
def ir_text():
    return ir.dumps(ir.build_ir("test"))


@pytest.fixture(scope="module")
def by_name(ir_text):
    return {f["name"]: f for f in json.loads(ir_text)["functions"]}


@pytest.fixture(scope="module")
def unmerged():
    """The fused functions with structural sharing only (no merges)."""
    specs = [dataclasses.replace(s, merge=False) for s in ir_specs.function_specs()]
    return {f["name"]: f for f in ir.build_ir("test", specs)["functions"]}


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
    env = dict(zip(fn["inputs"], args, strict=True))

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


def calls(fn: dict) -> dict:
    return {op: n for op, n in fn["op_counts"].items() if op in ir_fuse.MERGE_CALLS}


def test_the_fused_functions_are_in_the_ir_and_proved(ir_text, by_name):
    res = obligations.p8_ir_matches(ir_text)
    assert res.ok
    for name, (_, outputs, _) in FUSED.items():
        assert by_name[name]["outputs"] == outputs
        assert by_name[name]["inputs"] == by_name["law"]["inputs"]
        proved = [c["what"] for c in res.checks if c["what"].startswith(name + ".")]
        assert len(proved) == len(outputs)
        # Every merge is listed in the IR and re-proved by P8, one check each.
        merges = [c for c in res.checks if c["what"].startswith(name + ": ")]
        assert len(merges) == len(by_name[name]["merges"]) > 0
        assert all(c["status"] == "proved" for c in merges)


@pytest.mark.parametrize("name", sorted(FUSED))
def test_the_op_counts_of_the_fused_functions(by_name, unmerged, name):
    assert calls(unmerged[name]) == CALLS_UNMERGED[name]
    assert calls(by_name[name]) == CALLS[name]
    # Mathematically two arctangents are needed, and the fused functions make two.
    assert by_name[name]["op_counts"]["atan"] == 2
    total = lambda f: sum(f["op_counts"].values())  # noqa: E731
    assert (total(unmerged[name]), total(by_name[name])) == TOTALS[name]
    # The counts are the ones of the emitted body (count_ops).
    counts = Counter()
    for _, e in by_name[name]["body"] + by_name[name]["results"]:
        ir_lower.count_ops(e, counts)
    assert dict(sorted(counts.items())) == by_name[name]["op_counts"]


@pytest.mark.parametrize("name", sorted(FUSED))
def test_the_merges_replace_the_arctangents_by_the_first_parts(by_name, name):
    fn = by_name[name]
    body = dict(fn["body"])
    atan_merges = [mg for mg in fn["merges"] if mg["replaced"][0] == "atan"]
    # Each later part's atan(k2 delta cos zeta) and atan(eta), computed by a binding
    # that is an atan call, proved equal by its argument.
    assert len(atan_merges) == (2 if name == "filter_terms" else 3)
    for mg in atan_merges:
        assert mg["proof"] == "equal arguments" and body[mg["by"]][0] == "atan"
        assert mg["part"] != FUSED[name][0][0]
    assert {mg["proof"] for mg in fn["merges"]} == {"equal arguments", "equal values"}


@pytest.mark.parametrize("name", sorted(FUSED))
def test_fused_outputs_are_the_parts_operation_trees(by_name, unmerged, name):
    parts, _, first = FUSED[name]
    want = [s for p in parts for s in tree_signatures(by_name[p])]
    # Structural sharing alone keeps every output's tree.
    assert tree_signatures(unmerged[name]) == want
    # With the merges, the first part's outputs keep theirs; the later parts'
    # are rewritten (P8 proves them), except pitch_cosine's cos(theta), a
    # library call no merge touches (shared with input_row's).
    got = tree_signatures(by_name[name])
    assert got[:first] == want[:first]
    assert all(g != w for g, w in zip(got[first:-1], want[first:-1], strict=True))
    assert parts[-1] == "pitch_cosine" and got[-1] == want[-1]


@pytest.mark.parametrize("name", sorted(FUSED))
def test_fused_outputs_evaluate_bit_identically_or_within_rounding(by_name, unmerged, name):
    parts, _, first = FUSED[name]
    for state in ([1.3, 0.4, -0.7, 0.3, 0.2], [2e-3, -12.0, 9.0, -1.5, 4.0], [50.0, 0.0, 0.0, 1.2, 0.0]):
        args = state + [0.6, 0.5, 0.25, 1.0, 0.5]
        want = [x for p in parts for x in eval_ir(by_name[p], args)]
        assert [x.hex() for x in eval_ir(unmerged[name], args)] == [x.hex() for x in want]
        got = eval_ir(by_name[name], args)
        assert [x.hex() for x in got[:first]] == [x.hex() for x in want[:first]]
        for g, w in zip(got[first:], want[first:], strict=True):
            assert abs(g - w) <= 1e-13 * max(1.0, abs(w)), (name, state, g, w)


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
    before = tree_signatures(f)
    i = f["outputs"].index("V_lyap")
    op, a, b, *rest = f["results"][i][1]
    assert op == "add" and rest
    f["results"][i][1] = ["add", ["add", a, b], *rest]
    assert obligations.p8_ir_matches(json.dumps(doc)).ok
    by = {g["name"]: g for g in doc["functions"]}
    got = tree_signatures(f)
    assert got[0] != tree_signatures(by["lyapunov"])[0] and got[1:] == before[1:]


def test_p8_fails_on_a_wrong_fused_output(ir_text):
    doc = json.loads(ir_text)
    f = next(f for f in doc["functions"] if f["name"] == "law_and_filter_terms")
    i = f["outputs"].index("a_q")
    f["results"][i][1] = ["add", f["results"][i][1], ["num", "1/1000000"]]
    res = obligations.p8_ir_matches(json.dumps(doc))
    assert not res.ok
    assert [c["what"] for c in res.checks if c["status"] != "proved"] == ["law_and_filter_terms.a_q (atom reduction)"]


def test_the_merge_check_refuses_unequal_arguments():
    # Companion of the merges: the exact checker must refuse every candidate
    # that is not an identity (these are the merged arguments, slightly wrong).
    sz, cz = sp.sin(m.zeta), sp.cos(m.zeta)
    N = sp.sqrt(1 + m.k2**2 * m.delta**2 * cz**2)
    eta = (m.k3 * sz + sz / cz) / N
    eta_row = (sp.tan(m.zeta) + m.k3 * sz) / N
    assert ir_fuse.prove_merge("atan", eta, "atan", eta_row) == (True, "equal arguments")
    assert ir_fuse.prove_merge("sqrt", 1 + m.k2**2 * m.delta**2 * cz**2, "sqrt", N**2) == (True, "equal arguments")
    wrong = [
        ("atan", eta, "atan", (sp.tan(m.zeta) + m.k3 * cz) / N),  # cos for sin
        ("atan", eta, "atan", (sp.tan(m.zeta) - m.k3 * sz) / N),  # a sign
        ("atan", eta, "atan", (sp.tan(m.zeta) + m.k3 * sz) / N**2),  # N^2 for N
        ("atan", m.k2 * m.delta * cz, "atan", m.k2 * m.delta * sz),
        ("sqrt", 1 + m.k2**2 * m.delta**2 * cz**2, "sqrt", 1 + m.k2**2 * m.delta**2 * sz**2),
        ("sin", m.zeta, "sin", -m.zeta),
        ("tan", m.zeta, "tan", m.zeta + sp.pi),  # equal values, but not an argument the checker knows
    ]
    for op_a, a, op_b, b in wrong:
        ok, how = ir_fuse.prove_merge(op_a, a, op_b, b)
        assert not ok and how == "equal arguments", (a, b)
    # Different calls are refused even with the same argument and value: sin(zeta) is
    # never replaced by the algebraic value of something else, nor cos by sin.
    assert ir_fuse.prove_merge("sin", m.zeta, "cos", m.zeta)[0] is False
    assert ir_fuse.prove_merge("mul", sp.tan(m.zeta), "tan", m.zeta)[0] is False
    # Algebraic values: proved or refused the same way.
    assert ir_fuse.prove_merge("div", 1 / N**2, "div", 1 / (1 + m.k2**2 * m.delta**2 * cz**2)) == (True, "equal values")
    assert ir_fuse.prove_merge("div", 1 / N**2, "div", 1 / (1 + m.k2**2 * m.delta * cz**2))[0] is False


def test_the_proof_not_the_numeric_screen_decides_a_merge():
    # Companion: two arctangents whose arguments agree at every point of the
    # numeric screen (they differ by a polynomial in rho vanishing there) are
    # candidates, and the exact check must refuse them; the same arctangent in
    # another form is merged.
    rhos = [sp.Rational(float(p["rho"])) for p in ir_fuse._fingerprint_points(dict(ir_specs._state_inputs()))]
    bump = sp.Mul(*[m.rho - r for r in rhos])
    w = m.k2 * m.delta * sp.cos(m.zeta)

    def fused(other):
        specs = [
            ir_specs.FunctionSpec("a", "", [], [], ir_specs._state_inputs(), [("x", sp.atan(w))]),
            ir_specs.FunctionSpec("b", "", [], [], ir_specs._state_inputs(), [("y", sp.atan(other))]),
        ]
        fuse = ir_specs.FunctionSpec(
            "ab", "", [], [], ir_specs._state_inputs(), [("x", sp.atan(w)), ("y", sp.atan(other))],
            fuse=("a", "b"), merge=True,
        )
        parts = [ir_lower.build_function(s) for s in specs]
        return ir_fuse.fuse_functions(fuse, parts)

    same = fused(w * (sp.sin(m.zeta) ** 2 + sp.cos(m.zeta) ** 2))
    assert same["op_counts"]["atan"] == 1 and [mg["proof"] for mg in same["merges"]] == ["equal arguments"]
    near = fused(w + bump)
    assert near["op_counts"]["atan"] == 2 and near["merges"] == []


def test_p8_fails_on_a_tampered_merge(ir_text):
    # Companion of the merge checks in P8: a merge record that names the wrong
    # binding (the input row's atan(eta) "computed as" atan(k2 delta cos zeta)),
    # or a replaced expression that is not the one computed, fails.
    doc = json.loads(ir_text)
    f = next(f for f in doc["functions"] if f["name"] == "law_and_filter_terms")
    body = dict(f["body"])
    atans = sorted({mg["by"] for mg in f["merges"] if mg["replaced"][0] == "atan"})
    assert len(atans) == 2
    k = next(i for i, mg in enumerate(f["merges"]) if mg["replaced"][0] == "atan" and mg["by"] == atans[1])
    f["merges"][k]["by"] = atans[0]
    assert body[atans[0]][0] == "atan"
    res = obligations.p8_ir_matches(json.dumps(doc))
    failed = [c["what"] for c in res.checks if c["status"] != "proved"]
    assert not res.ok and len(failed) == 1 and failed[0].startswith("law_and_filter_terms: ")
    doc = json.loads(ir_text)
    f = next(f for f in doc["functions"] if f["name"] == "filter_terms")
    k = next(i for i, mg in enumerate(f["merges"]) if mg["replaced"][0] == "sqrt")
    f["merges"][k]["replaced"] = ["sqrt", ["add", f["merges"][k]["replaced"][1], ["num", "1"]]]
    res = obligations.p8_ir_matches(json.dumps(doc))
    assert not res.ok and len([c for c in res.checks if c["status"] != "proved"]) == 1


def test_fusion_rejects_parts_with_other_inputs():
    specs = {s.name: s for s in ir_specs.function_specs()}
    parts = [ir_lower.build_function(specs["lyapunov"]), ir_lower.build_function(specs["open_loop_field"])]
    with pytest.raises(ir_lower.IrError):
        ir_fuse.fuse_functions(specs["filter_terms"], parts)


def test_a_constant_residual_is_a_failed_identity_not_a_crash():
    # The wrong a_q above differs from the source by a constant; the atom
    # reduction must report that as unproved (it used to raise GeneratorsNeeded).
    from derive import atoms

    assert not atoms.identity(m.theta + sp.Rational(1, 10**6), m.theta)[0]
    assert atoms.identity(m.theta, m.theta)[0]


def test_no_part_of_the_fused_functions_calls_the_tangent(by_name):
    # lyapunov and input_row are emitted with tan(zeta) as sin(zeta)/cos(zeta)
    # (FunctionSpec.tan_as_quotient; P8 proves the emitted outputs equal to the
    # proved tan forms), so neither fused function calls tan.
    for name, (parts, _, _) in FUSED.items():
        for f in [name, *parts]:
            assert "tan" not in by_name[f]["op_counts"], f
