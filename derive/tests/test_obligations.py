"""Every proof obligation passes on the paper's formulas and fails, naming the
equation, on a deliberately wrong input."""

from __future__ import annotations

import json

import pytest
import sympy as sp

from derive import atoms, fast_forms, ir, ir_lower
from derive import model as m
from derive import obligations as o


def failed_checks(res):
    return [c["what"] for c in res.checks if c["status"] != "proved"]


def test_atoms_prove_a_true_identity_and_reject_a_false_one():
    assert atoms.identity(sp.sin(m.gamma) ** 2 + sp.cos(m.gamma) ** 2, 1)[0]
    assert not atoms.identity(sp.sin(m.gamma) ** 2, 1)[0]


def test_p1_passes_and_a_wrong_zeta_dot_fails_it():
    assert o.p1_dynamics().ok

    def wrong_field():
        f = list(m.spherical_field_printed())
        f[3] = -f[3]
        return tuple(f)

    res = o.p1_dynamics(wrong_field)
    assert not res.ok
    assert any("zeta'" in w for w in failed_checks(res))


def test_p1_records_the_pitched_target_finding():
    res = o.p1_dynamics()
    (finding,) = res.findings
    ce = finding["counterexample"]
    assert abs(ce["rho_dot_derived"] - ce["rho_dot_printed"]) > 0.1


def test_p2_passes_and_a_wrong_sigma2_fails_cos_gamma_exp():
    assert o.p2_sigma_expansions().ok
    res = o.p2_sigma_expansions(sigma2_fn=lambda a, b: -m.sigma2(a, b))
    assert "eq:cos_gamma_exp" in failed_checks(res)
    assert "eq:sin_gamma_exp" not in failed_checks(res)


def test_p3_passes_and_a_wrong_exponent_in_c_fails_e2_dot():
    assert o.p3_backstepped().ok
    res = o.p3_backstepped(m.printed(c_tan_exponent=3))
    assert failed_checks(res) == ["eq:backstepped_sys2 e2'"]


def test_p4_passes_and_p5_bounds_the_w_it_proved():
    p4 = o.p4_main_identity()
    assert p4.ok
    assert o.p5_bound(p4.proved["W"], p4.proved["V"]).ok


@pytest.mark.parametrize("term", [0, 3])
def test_p4_fails_with_a_sign_flipped_in_one_term_of_q(term):
    res = o.p4_main_identity(m.printed(q_sign_flip=term))
    assert not res.ok
    (check,) = res.checks
    assert check["counterexample"] is not None  # a concrete point where dV/dt != -W


def test_p4_fails_with_a_wrong_sigma2():
    res = o.p4_main_identity(m.printed(sigma2_fn=lambda a, b: -m.sigma2(a, b)))
    assert not res.ok


def test_p5_passes_and_a_too_strong_bound_fails():
    assert o.p5_bound().ok
    assert not o.p5_bound(lower=sp.Rational(3, 2)).ok


def test_p6_passes_and_a_wrong_sinc_argument_fails():
    assert o.p6_rewrites().ok
    res = o.p6_rewrites(fast_forms.fast_law(sinc_half=False))
    failed = failed_checks(res)
    assert any("eq:yaw_ctrl" in w for w in failed)
    assert not any("eq:v_ctrl" in w for w in failed)


def test_p7_passes_and_a_surge_without_rho_fails():
    assert o.p7_no_inverse_rho().ok
    P = m.printed()
    wrong = [f.subs({m.v: m.k1 * P.N * P.B, m.q: P.q, m.r_tilde: P.r_tilde})
             for f in m.spherical_field_printed()]
    res = o.p7_no_inverse_rho(wrong)
    assert set(failed_checks(res)) >= {"delta' denominator free of rho", "zeta' denominator free of rho"}


@pytest.fixture(scope="module")
def ir_text():
    return ir.dumps(ir.build_ir("test"))


def test_p8_passes_on_the_emitted_ir(ir_text):
    assert o.p8_ir_matches(ir_text).ok


def test_p8_fails_when_a_constant_in_the_ir_is_changed(ir_text):
    doc = json.loads(ir_text)
    law = next(f for f in doc["functions"] if f["name"] == "law")
    text = json.dumps(law["results"])
    # Replace the first binding's expression by a wrong one.
    name, expr = law["body"][0]
    law["body"][0] = [name, ["add", expr, ["num", "1/1000000"]]]
    assert json.dumps(law["results"]) == text
    res = o.p8_ir_matches(json.dumps(doc))
    assert not res.ok
    assert any(w.startswith("law.") for w in failed_checks(res))


def test_p8_fails_when_a_function_is_missing(ir_text):
    doc = json.loads(ir_text)
    doc["functions"] = [f for f in doc["functions"] if f["name"] != "decay"]
    res = o.p8_ir_matches(json.dumps(doc))
    assert "decay: missing from the IR" in failed_checks(res)


def test_ir_is_deterministic_and_uses_only_primitive_ops(ir_text):
    assert ir.dumps(ir.build_ir("test")) == ir_text
    allowed = {"num", "add", "mul", "neg", "div", "powi", "sqrt", "sin", "cos", "tan", "atan", "atan2", "sinc", "dsinc",
               "sinc_of"}
    seen = set()

    def walk(x):
        if isinstance(x, list):
            seen.add(x[0])
            for y in x[1:]:
                walk(y)

    for f in json.loads(ir_text)["functions"]:
        for _, e in f["body"] + f["results"]:
            walk(e)
    assert seen <= allowed


def test_ir_rejects_an_operation_outside_the_primitive_set():
    with pytest.raises(ir_lower.IrError):
        ir_lower.to_ir(sp.asin(m.zeta), {m.zeta: "zeta"})


def test_p8_fails_when_sinc_of_is_given_the_wrong_sine(ir_text):
    doc = json.loads(ir_text)
    law = next(f for f in doc["functions"] if f["name"] == "law")
    text = json.dumps(law)
    assert '"sinc_of"' in text  # the law reuses its sin(e/2) for sinc(e/2)
    cos_binding = next(name for name, e in law["body"] if e[0] == "cos")
    text = text.replace('"sinc_of", ', '"sinc_of", ', 1)

    def swap(e):
        if isinstance(e, list):
            if e[0] == "sinc_of":
                return ["sinc_of", e[1], cos_binding]
            return [swap(x) if isinstance(x, list) else x for x in e]
        return e

    law["body"] = [[n, swap(e)] for n, e in law["body"]]
    law["results"] = [[n, swap(e)] for n, e in law["results"]]
    res = o.p8_ir_matches(json.dumps(doc))
    assert not res.ok


# --- P5 machine-checked to the end -------------------------------------------------


def test_p5_certifies_every_coefficient_of_w_minus_2cv():
    res = o.p5_bound()
    assert res.ok
    squares = [c for c in res.checks if c["what"].startswith("coefficient of")]
    assert len(squares) == 5 and all(c["status"] == "proved" for c in squares)


def test_p5_fails_when_a_coefficient_minus_c_can_be_negative():
    P = m.printed()
    W = P.W - m.k4 * P.e1**2 + (m.k4 - m.k5) * P.e1**2  # k4 - k5 is not >= c
    res = o.p5_bound(W=W)
    assert not res.ok
    assert [c["what"].split(":")[0] for c in res.checks if c["status"] != "proved"] == [
        "coefficient of e1^2 in W - 2cV"
    ]


def test_p5_fails_with_a_wrong_list_for_c():
    cands = (m.k1, m.k1 * m.k2, m.k1 * m.k3, 2 * m.k4, m.k5)
    res = o.p5_bound(c_candidates=cands)
    assert [c["what"].split(":")[0] for c in res.checks if c["status"] != "proved"] == [
        "coefficient of e1^2 in W - 2cV"
    ]


def test_p5_fails_when_w_has_a_cross_term():
    P = m.printed()
    res = o.p5_bound(W=P.W + m.k1 * m.rho * m.delta)
    assert not res.ok
    assert any("not a square" in w for w in failed_checks(res))


def test_p5_fails_when_w_is_not_a_function_of_the_squares():
    P = m.printed()
    res = o.p5_bound(W=P.W + sp.sin(m.gamma) ** 2)
    assert not res.ok


def test_nonnegative_certificate_rejects_odd_sine_and_negative_coefficients():
    assert o.nonnegative_certificate(m.k1 * sp.sin(m.zeta) ** 2) is not None
    assert o.nonnegative_certificate(m.k1 * sp.sin(m.zeta)) is None
    assert o.nonnegative_certificate(m.k1 - m.k2) is None
    assert o.nonnegative_certificate(1 / sp.cos(m.zeta) - 1) is not None


# --- F1 is recorded as what it is ------------------------------------------------


def test_f1_records_a_refutation_and_a_proof_not_a_proof_of_the_printed_form():
    res = o.p1_dynamics()
    f1_rows = [c for c in res.checks if c.get("finding") == "F1"]
    assert [c["status"] for c in f1_rows] == ["refuted", "proved"]
    (finding,) = res.findings
    assert finding["status"].startswith("printed form refuted; corrected dynamics proved")
    assert "not claimed for theta* != 0" in finding["status"]


def test_a_refuted_row_without_a_finding_fails_the_obligation():
    res = o.Result("X", "t", [], "m", "failed", checks=[{"what": "w", "status": "refuted"}])
    assert not o._finish(res).ok
