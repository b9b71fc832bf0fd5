"""closed_loop_jacobian (the generated analytic Jacobian of the closed-loop
field): proved by P8 like every IR function, and checked numerically here.

* Against central finite differences of closed_loop_field's IR on random
  states of D (float64, both evaluated as the Rust does: IR bindings in
  order, the same primitives).
* Against 50-digit values on the near-singular shells tan zeta = 10, 100,
  1000: the reference is mpmath's numerical derivative (at 50 digits) of the
  *source* sympy field, independent of the symbolic differentiation.

Each check has a companion: a Jacobian with one entry perturbed, or
transposed, fails it."""

from __future__ import annotations

import json
import math
import random

import mpmath
import pytest
import sympy as sp

from derive import atoms, ir, ir_specs, obligations

PAPER_GAINS = (0.6, 0.5, 0.25, 1.0, 0.5)
SHELLS = (10.0, 100.0, 1000.0)
# FD: central differences with a relative step of 1e-6 are accurate to ~1e-9
# of the field's scale; 1e-6 leaves room for the curvature term.
FD_TOL = 1e-6
# float64 IR Jacobian vs 50 digits, relative to the largest entry of its row.
MP_TOL = 1e-12


@pytest.fixture(scope="module")
def specs():
    return {s.name: s for s in ir_specs.function_specs()}


@pytest.fixture(scope="module")
def fns(specs):
    doc = json.loads(ir.dumps(ir.build_ir("test", [specs["closed_loop_field"], specs["closed_loop_jacobian"]])))
    return {f["name"]: f for f in doc["functions"]}


# --- the Rust primitives, in Python float64 (templates/primitives_core.rs) ----


def f_sinc_of(x: float, s: float) -> float:
    if abs(x) < 1.0 / 8192.0:
        x2 = x * x
        return 1.0 - x2 / 6.0 * (1.0 - x2 / 20.0)
    return s / x


def f_dsinc(x: float) -> float:
    if abs(x) < 0.5:
        x2 = x * x
        p = -1.0 / 93_405_312_000.0
        for c in (1.0 / 518_918_400.0, -1.0 / 3_991_680.0, 1.0 / 45_360.0, -1.0 / 840.0, 1.0 / 30.0, -1.0 / 3.0):
            p = p * x2 + c
        return p * x
    return (x * math.cos(x) - math.sin(x)) / (x * x)


def _num(text: str) -> float:
    p, _, q = text.partition("/")
    return float(int(p)) / float(int(q or "1"))


def eval_ir(e, env: dict) -> float:
    """One IR expression in float64, left folds as in the printed Rust."""
    if isinstance(e, str):
        return env[e]
    op, *a = e
    if op == "num":
        return _num(a[0])
    if op == "powi":
        b, acc = eval_ir(a[0], env), None
        acc = b
        for _ in range(int(a[1]) - 1):
            acc *= b
        return acc
    v = [eval_ir(x, env) for x in a]
    if op == "add":
        acc = v[0]
        for x in v[1:]:
            acc += x
        return acc
    if op == "mul":
        acc = v[0]
        for x in v[1:]:
            acc *= x
        return acc
    if op == "neg":
        return -v[0]
    if op == "div":
        return v[0] / v[1]
    if op == "sinc":
        return f_sinc_of(v[0], math.sin(v[0]))
    if op == "sinc_of":
        return f_sinc_of(v[0], v[1])
    if op == "dsinc":
        return f_dsinc(v[0])
    if op == "atan2":
        return math.atan2(v[0], v[1])
    return getattr(math, op)(v[0])


def eval_fn(fn: dict, state, gains=PAPER_GAINS) -> list[float]:
    env = dict(zip(fn["inputs"], list(state) + list(gains), strict=True))
    for name, e in fn["body"]:
        env[name] = eval_ir(e, env)
    return [eval_ir(e, env) for _, e in fn["results"]]


def jac_matrix(fn: dict, state, gains=PAPER_GAINS) -> list[list[float]]:
    flat = eval_fn(fn, state, gains)
    return [flat[5 * i : 5 * i + 5] for i in range(5)]


def random_states(n: int, seed: int = 20261217):
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        state = (
            rng.uniform(0.05, 5.0),
            rng.uniform(-math.pi, math.pi),
            rng.uniform(-math.pi, math.pi),
            rng.uniform(-1.4, 1.4),
            rng.uniform(-math.pi, math.pi),
        )
        gains = tuple(rng.uniform(0.2, 3.0) for _ in range(5))
        out.append((state, gains))
    return out


def fd_mismatch(jac, field_fn, points) -> float:
    """Largest |J_ij - central FD_ij| / max(1, max_j |FD_ij|) over the points."""
    worst = 0.0
    for state, gains in points:
        J = jac(state, gains)
        for j in range(5):
            h = 1e-6 * max(1.0, abs(state[j]))
            up, dn = list(state), list(state)
            up[j] += h
            dn[j] -= h
            fu, fd = field_fn(up, gains), field_fn(dn, gains)
            col = [(a - b) / (up[j] - dn[j]) for a, b in zip(fu, fd, strict=True)]
            for i in range(5):
                scale = max(1.0, max(abs(x) for x in J[i]))
                worst = max(worst, abs(J[i][j] - col[i]) / scale)
    return worst


def test_jacobian_is_in_the_ir_with_dsinc_and_no_unevaluated_derivative(fns):
    fn = fns["closed_loop_jacobian"]
    assert fn["inputs"] == ir_specs.STATE_NAMES + ir_specs.GAIN_NAMES
    assert fn["outputs"] == [f"d_{a}_dot_d_{b}" for a in ir_specs.STATE_NAMES for b in ir_specs.STATE_NAMES]
    assert fn["op_counts"].get("dsinc", 0) >= 1
    assert any("autonomous" in line for line in fn["doc"])


def test_p8_proves_the_jacobian_and_fails_on_a_changed_binding(specs, fns):
    spec = specs["closed_loop_jacobian"]
    text = json.dumps({"functions": [fns["closed_loop_jacobian"]]})
    assert obligations.p8_ir_matches(text, [spec]).ok
    doc = json.loads(text)
    body = doc["functions"][0]["body"]
    i = next(k for k, (_, e) in enumerate(body) if e[0] == "dsinc")
    name, e = body[i]
    body[i] = [name, ["sinc", e[1]]]  # the wrong primitive
    assert not obligations.p8_ir_matches(json.dumps(doc), [spec]).ok


def test_jacobian_matches_finite_differences_on_random_states(fns):
    pts = random_states(200)
    jac = lambda s, g: jac_matrix(fns["closed_loop_jacobian"], s, g)  # noqa: E731
    field = lambda s, g: eval_fn(fns["closed_loop_field"], s, g)  # noqa: E731
    worst = fd_mismatch(jac, field, pts)
    print(f"closed_loop_jacobian vs central FD, 200 random states: worst {worst:.2e}")
    assert worst < FD_TOL


@pytest.mark.parametrize("wrong", ["perturbed", "transposed"])
def test_a_wrong_jacobian_fails_the_finite_difference_check(fns, wrong):
    pts = random_states(20)

    def jac(s, g):
        J = jac_matrix(fns["closed_loop_jacobian"], s, g)
        if wrong == "transposed":
            return [list(r) for r in zip(*J, strict=True)]
        J[2][3] *= 1.001
        return J

    field = lambda s, g: eval_fn(fns["closed_loop_field"], s, g)  # noqa: E731
    assert fd_mismatch(jac, field, pts) > FD_TOL


def test_dsinc_is_the_derivative_of_sinc_and_exact_at_zero():
    # The atom map of dsinc (used by P8's atom reduction) is d/du (sin u / u).
    u = atoms.u1
    got = atoms._atomize(atoms.dsinc(u)).subs({atoms.s1: sp.sin(u), atoms.c1: sp.cos(u)})
    assert sp.simplify(got - sp.diff(sp.sin(u) / u, u)) == 0
    assert sp.simplify(got - sp.diff(sp.sin(u) / u**2, u)) != 0  # the check can fail
    with mpmath.workdps(50):
        for v in [1e-9, 1e-3, 0.1, 0.4999, 0.5, 0.7, 2.0, -3.0]:
            ref = mpmath.diff(lambda t: mpmath.sin(t) / t, mpmath.mpf(v))
            assert abs(f_dsinc(v) - float(ref)) <= 4e-16 * max(abs(float(ref)), 1e-300) + 1e-300
    assert f_dsinc(0.0) == 0.0


# --- 50 digits on the near-singular shells ------------------------------------


def shell_states():
    rng = random.Random(1000)
    out = []
    for tan_z in SHELLS:
        for sign in (1.0, -1.0):
            out.append((1.0, 0.7, -0.4, sign * math.atan(tan_z), 0.3))
            for _ in range(3):
                out.append(
                    (
                        rng.uniform(0.1, 3.0),
                        rng.uniform(-math.pi, math.pi),
                        rng.uniform(-math.pi, math.pi),
                        sign * math.atan(tan_z),
                        rng.uniform(-math.pi, math.pi),
                    )
                )
    return out


@pytest.fixture(scope="module")
def mp_reference(specs):
    """state -> the 5x5 Jacobian at 50 digits: mpmath.diff of the source field."""
    spec = specs["closed_loop_field"]
    syms = [s for _, s in spec.inputs]
    mp_sinc = lambda x: mpmath.mpf(1) if x == 0 else mpmath.sin(x) / x  # noqa: E731
    field = sp.lambdify(syms, [e for _, e in spec.outputs], modules=[{"sinc": mp_sinc}, "mpmath"])
    refs = {}
    with mpmath.workdps(50):
        g = [mpmath.mpf(k) for k in PAPER_GAINS]
        for state in shell_states():
            x0 = [mpmath.mpf(v) for v in state]
            J = [[None] * 5 for _ in range(5)]
            for j in range(5):
                for i in range(5):
                    def comp(t, i=i, j=j, x0=x0):
                        x = list(x0)
                        x[j] += t
                        return field(*x, *g)[i]

                    J[i][j] = mpmath.diff(comp, 0)
            refs[state] = J
    return refs


def mp_mismatch(jac, refs) -> float:
    worst = 0.0
    for state, R in refs.items():
        J = jac(state)
        for i in range(5):
            scale = max(1.0, max(abs(float(x)) for x in R[i]))
            for j in range(5):
                worst = max(worst, abs(J[i][j] - float(R[i][j])) / scale)
    return worst


def test_jacobian_matches_50_digit_values_on_the_near_singular_shells(fns, mp_reference):
    jac = lambda s: jac_matrix(fns["closed_loop_jacobian"], s)  # noqa: E731
    worst = mp_mismatch(jac, mp_reference)
    print(f"closed_loop_jacobian (float64) vs 50 digits on the shells: worst {worst:.2e}")
    assert worst < MP_TOL


@pytest.mark.parametrize("wrong", ["perturbed", "transposed"])
def test_a_wrong_jacobian_fails_the_50_digit_check(fns, mp_reference, wrong):
    def jac(s):
        J = jac_matrix(fns["closed_loop_jacobian"], s)
        if wrong == "transposed":
            return [list(r) for r in zip(*J, strict=True)]
        J[3][3] *= 1 + 1e-9
        return J

    assert mp_mismatch(jac, mp_reference) > MP_TOL
