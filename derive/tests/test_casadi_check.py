"""Tests of the independent CasADi check (derive.casadi_check) and its C output (derive.casadi_c)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from derive import casadi_c, casadi_check
from derive.casadi_check import TOLERANCE, run, sample_points, sigma2_stable

N_TEST = 2000
DERIVE_DIR = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------
# Test double: a quick numpy transcription of the law (eqs. v_ctrl,
# pitch_ctrl, yaw_ctrl), used ONLY to exercise `law_reference`. The real
# reference is the lead's sympy-lambdified law.
# ---------------------------------------------------------------------------
def numpy_law_test_double(state: np.ndarray, gains: np.ndarray) -> np.ndarray:
    rho, delta, gamma, zeta, theta = state
    k1, k2, k3, k4, k5 = gains
    sz, cz, tz = np.sin(zeta), np.cos(zeta), np.tan(zeta)
    sg, cg, st, ct = np.sin(gamma), np.cos(gamma), np.sin(theta), np.cos(theta)
    N = np.sqrt(1 + k2**2 * delta**2 * cz**2)
    eta = (k3 * sz + tz) / N
    B = np.sqrt(1 + eta**2)
    C = 1 + k3 * cz + tz**2 + k2**2 * delta**2 * (2 + k3 * cz - cz**2)
    e1 = gamma + np.arctan(k2 * delta * cz)
    e2 = theta + np.arctan(eta)

    def sinc(x):  # np.sinc(t) = sin(pi t)/(pi t)
        return np.sinc(x / np.pi)

    def s1(a, b):
        return sinc(a / 2) * np.cos(a / 2 - b)

    def s2(a, b):
        return -sinc(a / 2) * np.sin(b - a / 2)

    s1g, s2g, s1t, s2t = s1(e1, gamma), s2(e1, gamma), s1(e2, theta), s2(e2, theta)
    v = k1 * rho * N * B
    q = (
        -k5 * e2
        + k1 * k2 * delta**2 * s2t * B
        + k1 / (N**2 * B)
        * (k2**2 * delta * ct * cz * sg * (k3 * sz + tz) - (ct * sz * cg + st * cz) * C)
        - k1 * rho**2 * B * (sz * s1t * N - cz * s2t)
        - k1 * tz * B / cz**2 * (sz * s2t + cz * s1t * N)
    )
    r = (
        k4 * e1
        + k1 * N * B / cz * ct * sg
        + k1 * k2 * B / N * (ct * sg - delta * (ct * sz**2 * cg + st * np.sin(2 * zeta) / 2))
        - k1 * rho**2 * cz * N * (s2g + e2 * s2g * s2t * B)
        + k1 * delta * s1g * N / cz * (1 + e2 * s2t * B)
        + k1 * tz * N / cz**2 * sz * (s2g + e2 * s2g * s2t * B)
    )
    V = 0.5 * (rho**2 + delta**2 + tz**2 + e1**2 + e2**2)
    W = k1 * rho**2 * (1 / cz + k3 * sz**2) + k1 * k2 * delta**2 + k1 * k3 * tz**2 + k4 * e1**2 + k5 * e2**2
    return np.array([v, q, r, V, W])


def _sum(terms):
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


# ---------------------------------------------------------------------------
# The check itself
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def true_run():
    return run(n=N_TEST, law_reference=numpy_law_test_double)


def test_true_law_passes(true_run):
    r = true_run
    assert r["points"] == N_TEST
    assert r["all_finite"]
    assert r["tolerance"] == TOLERANCE
    assert r["worst_relative_residual"] <= TOLERANCE, r
    assert r["passed"]
    # every class of point was actually sampled
    assert all(v["points"] > 100 for v in r["per_kind"].values()), r["per_kind"]


def test_sampler_reaches_the_edges():
    states, gains, kind = sample_points(N_TEST)
    zeta = states[:, 3]
    assert np.all(np.abs(zeta) < np.pi / 2)
    assert np.any(np.pi / 2 - np.abs(zeta) <= 1e-8)
    assert np.all(states[:, 0] > 0) and np.all(states[:, 0] <= 10)
    assert np.all((gains >= 0.1) & (gains <= 10))
    k2, k3 = gains[:, 1], gains[:, 2]
    cz = np.cos(zeta)
    delta = states[:, 1]
    e1 = states[:, 2] + np.arctan(k2 * delta * cz)
    eta = (k3 * np.sin(zeta) + np.tan(zeta)) / np.sqrt(1 + k2**2 * delta**2 * cz**2)
    e2 = states[:, 4] + np.arctan(eta)
    tiny = kind >= 2
    assert np.any(tiny & (np.abs(e1) < 1e-11))
    assert np.any(tiny & (np.abs(e2) < 1e-11))


def test_law_reference_comparison(true_run):
    # CasADi vs the numpy test double: same formulas, float64 only (law, V, W)
    assert true_run["law_max_rel_diff"] is not None
    assert true_run["law_max_rel_diff"] <= 1e-9, true_run["law_max_rel_diff"]


def test_law_reference_detects_a_wrong_reference():
    def wrong(state, gains):
        u = numpy_law_test_double(state, gains)
        u[2] += 1e-3 * (1 + abs(u[2]))
        return u

    r = run(n=200, law_reference=wrong)
    assert r["law_max_rel_diff"] > 1e-4


@pytest.mark.parametrize("term", range(6))
def test_q_with_one_sign_flipped_fails(term):
    bad = {"q": lambda c: _sum(c.q_terms) - 2 * c.q_terms[term]}
    r = run(n=N_TEST, law_overrides=bad)
    assert not r["passed"]
    assert r["worst_relative_residual"] > 1e3 * TOLERANCE


@pytest.mark.parametrize("term", range(7))
def test_r_tilde_with_one_sign_flipped_fails(term):
    bad = {"r_tilde": lambda c: _sum(c.r_terms) - 2 * c.r_terms[term]}
    r = run(n=N_TEST, law_overrides=bad)
    assert not r["passed"]
    assert r["worst_relative_residual"] > 1e3 * TOLERANCE


def test_wrong_exponent_in_C_fails():
    bad = {
        "C": lambda c: 1
        + c.k3 * c.cz
        + c.tz**3
        + c.k2**2 * c.delta**2 * (2 + c.k3 * c.cz - c.cz**2)
    }
    r = run(n=N_TEST, law_overrides=bad)
    assert not r["passed"]
    assert r["worst_relative_residual"] > 1e3 * TOLERANCE


def test_sigma2_sign_flipped_fails():
    r = run(n=N_TEST, law_overrides={"sigma2": lambda a, b: -sigma2_stable(a, b)})
    assert not r["passed"]
    assert r["worst_relative_residual"] > 1e3 * TOLERANCE


def test_unknown_override_is_rejected():
    with pytest.raises(ValueError):
        casadi_check.build({"W": lambda c: 0})


# ---------------------------------------------------------------------------
# The stable sigma / sinc rewrite
# ---------------------------------------------------------------------------
def test_stable_sigma_equals_printed_sigma_where_well_conditioned():
    assert casadi_check.raw_sigma_agreement() <= 1e-13


def test_printed_sigma_is_unusable_at_tiny_e():
    # justification of the rewrite: the printed 0/0 form breaks the check
    r = run(
        n=N_TEST,
        law_overrides={"sigma1": casadi_check.sigma1_raw, "sigma2": casadi_check.sigma2_raw},
    )
    assert not r["passed"]
    assert r["per_kind"]["generic"]["worst_relative_residual"] <= TOLERANCE


def test_sinc_is_finite_and_accurate_across_the_branch_switch():
    x = ca.SX.sym("x")
    f = ca.Function("sinc", [x], [casadi_check.sinc(x)])
    assert float(f(0.0)) == 1.0
    xs = np.array([0.0, 1e-300, 1e-12, 9.999e-5, 1e-4, 1.0001e-4, 1e-3, 0.5, 3.0])
    xs = np.concatenate([xs, -xs])
    got = np.asarray(f.map(xs.size)(xs[None, :])).ravel()
    assert np.all(np.isfinite(got))
    import mpmath

    mpmath.mp.dps = 40
    for xi, gi in zip(xs, got, strict=True):
        ref = float(mpmath.sinc(mpmath.mpf(xi)))
        assert abs(gi - ref) <= 2e-16 * abs(ref), (xi, gi, ref)


# ---------------------------------------------------------------------------
# Generated C
# ---------------------------------------------------------------------------
def _gcc() -> str:
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.fail("gcc not found on PATH: the generated C cannot be compiled (not skipping)")
    return gcc


def test_generated_c_is_deterministic():
    a = casadi_c.generate_text()
    b = casadi_c.generate_text()
    assert set(a) == set(casadi_c.FILES)
    assert a == b
    # and in a fresh interpreter
    code = (
        "import json,sys; from derive.casadi_c import generate_text; "
        "sys.stdout.write(json.dumps(generate_text(), sort_keys=True))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        check=True,
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(DERIVE_DIR), "PATH": "/usr/bin:/bin"},
    ).stdout
    import json

    assert json.loads(out) == a


def test_generated_c_on_disk_is_current():
    for name, text in casadi_c.generate_text().items():
        path = casadi_c.DEFAULT_OUT_DIR / name
        assert path.exists(), f"{path} missing, run casadi_c.emit()"
        assert path.read_text() == text, f"{path} is not up to date, regenerate with casadi_c.emit()"


def test_generated_c_compiles(tmp_path):
    gcc = _gcc()
    paths = casadi_c.emit(tmp_path)
    c_file = next(p for p in paths if p.suffix == ".c")
    subprocess.run(
        [gcc, "-O2", "-Wall", "-Werror", "-c", str(c_file), "-o", str(tmp_path / "law.o")],
        check=True,
    )
    assert (tmp_path / "law.o").stat().st_size > 0


HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include "nh3d_casadi_law.h"
int main(int argc, char** argv) {
  double state[5], gains[5], v, q, r;
  if (argc != 11) return 2;
  for (int i = 0; i < 5; ++i) state[i] = strtod(argv[1 + i], NULL);
  for (int i = 0; i < 5; ++i) gains[i] = strtod(argv[6 + i], NULL);
  const double* arg[2] = {state, gains};
  double* res[3] = {&v, &q, &r};
  if (nh3d_casadi_law(arg, res, NULL, NULL, 0) != 0) return 3;
  printf("%.17g %.17g %.17g\n", v, q, r);
  return 0;
}
"""


def test_c_harness_matches_casadi_function(tmp_path):
    gcc = _gcc()
    casadi_c.emit(tmp_path)
    (tmp_path / "main.c").write_text(HARNESS)
    exe = tmp_path / "harness"
    subprocess.run(
        [gcc, "-O2", "-Wall", "-Werror", "-I", str(tmp_path), str(tmp_path / "main.c"),
         str(tmp_path / "nh3d_casadi_law.c"), "-lm", "-o", str(exe)],
        check=True,
    )
    law = casadi_check.law_function()
    states, gains, kind = sample_points(200)
    # one generic point (the brief), plus one of each edge class
    picks = [int(np.flatnonzero(kind == k)[0]) for k in range(4)]
    for i in picks:
        args = [repr(float(t)) for t in np.concatenate([states[i], gains[i]])]
        out = subprocess.run([str(exe), *args], check=True, capture_output=True, text=True)
        got = np.array([float(t) for t in out.stdout.split()])
        want = np.array([float(o) for o in law(states[i], gains[i])])
        assert got.shape == (3,)
        rel = np.abs(got - want) / np.maximum(np.abs(want), 1e-300)
        assert np.all(rel <= 1e-12), (kind[i], got, want, rel)


# ---------------------------------------------------------------------------
# The law gate (C1): an identity-preserving change to one transcription
# ---------------------------------------------------------------------------
def _skew(s):
    # dV/dt gets e2 * dq - e1 * dr~ (theta' = q, gamma' = ... - r~, dV/dtheta = e2,
    # dV/dgamma = e1): with dq = s e1, dr~ = s e2 the two cancel, dV/dt = -W still.
    return {
        "q": lambda c: _sum(c.q_terms) + s * c.e1,
        "r_tilde": lambda c: _sum(c.r_terms) + s * c.e2,
    }


def test_identity_preserving_skew_keeps_the_residual_but_fails_the_law_gate():
    from derive.obligations import cross_check_results

    r = run(n=N_TEST, law_overrides=_skew(1e-3), law_reference=numpy_law_test_double,
            near_barrier_mp=True)
    assert r["passed"], "the skew keeps dV/dt = -W, so the residual check must pass"
    assert r["near_barrier_mp"]["passed"]
    law = r["law_comparison"]
    assert not law["passed"]
    assert law["max_rel_diff"] > 1e3 * casadi_check.LAW_TOLERANCE
    c1, c2, c3 = cross_check_results(r)
    assert (c1.ok, c2.ok, c3.ok) == (False, True, True)
    (check,) = c1.checks
    assert check["status"] == "failed"
    assert f"output {law['worst_output']} at (rho=" in check["what"]
    assert repr(law["worst_casadi"]) in check["what"] and repr(law["worst_reference"]) in check["what"]


def test_law_gate_passes_the_true_law(true_run):
    assert true_run["law_comparison"]["passed"]
    assert true_run["law_comparison"]["max_rel_diff"] <= casadi_check.LAW_TOLERANCE


# ---------------------------------------------------------------------------
# The near-barrier check in higher precision (C3)
# ---------------------------------------------------------------------------
def _decay_parts(dvdt_of):
    x = ca.SX.sym("state", 5)
    k = ca.SX.sym("gains", 5)
    c = casadi_check._law(x, k, {})
    _, dvdt, W, _ = casadi_check._residual_parts(c, x)
    return ca.Function("wrong_decay_parts", [x, k], [dvdt_of(dvdt, W), W])


@pytest.fixture(scope="module")
def near_run():
    return run(n=N_TEST, near_barrier_mp=True)


def test_near_barrier_check_passes_the_true_law_at_every_near_barrier_point(near_run):
    mp = near_run["near_barrier_mp"]
    k = near_run["per_kind"]
    assert mp["points"] == k["near_barrier"]["points"] + k["near_barrier_tiny_e"]["points"]
    assert mp["passed"], mp
    assert mp["a_priori_bound_ok"]
    assert mp["worst_rel_to_W"] <= casadi_check.MP_TOLERANCE


def test_float64_check_cannot_resolve_W_at_most_near_barrier_points(near_run):
    # why C3 exists: there a residual as large as W is below the float64 tolerance
    k = near_run["per_kind"]["near_barrier"]
    assert k["points_resolving_W"] < 0.5 * k["points"], k
    assert near_run["per_kind"]["generic"]["points_resolving_W"] == near_run["per_kind"]["generic"]["points"]


def test_near_barrier_check_fails_if_dVdt_were_plus_W():
    r = run(n=N_TEST, near_barrier_mp=True, decay_parts=_decay_parts(lambda dvdt, W: W))
    mp = r["near_barrier_mp"]
    assert not mp["passed"]
    assert abs(mp["worst_rel_to_W"] - 2.0) < 1e-12
    from derive.obligations import cross_check_results

    c3 = cross_check_results({**r, "law_comparison": None})[2]
    assert not c3.ok
    assert "worst |dV/dt + W| / W = 2.000000e+00" in c3.checks[-1]["what"]


def test_near_barrier_check_sees_a_relative_change_far_below_float64_resolution():
    # dV/dt off by 1e-8 W: at the near-barrier points float64 would need
    # scale / W < 1e5 to see it (median there ~4e15)
    r = run(n=N_TEST, near_barrier_mp=True,
            decay_parts=_decay_parts(lambda dvdt, W: dvdt + 1e-8 * W))
    assert r["near_barrier_mp"]["worst_rel_to_W"] > casadi_check.MP_TOLERANCE
    assert not r["near_barrier_mp"]["passed"]


def test_mp_evaluation_reproduces_casadi_in_float64_precision():
    import mpmath

    from derive.casadi_mp import compile_mp

    fns = casadi_check.build()
    f = compile_mp(fns.decay_parts)
    states, gains, kind = sample_points(100)
    generic = kind == 0  # where float64 resolves dV/dt (not near the barrier)
    for s, g in zip(states[generic], gains[generic], strict=True):
        want = [float(o) for o in fns.decay_parts(s, g)]
        with mpmath.workdps(40):
            got = [float(o[0]) for o in f([mpmath.mpf(float(t)) for t in s],
                                           [mpmath.mpf(float(t)) for t in g])]
        assert abs(got[1] - want[1]) <= 1e-13 * abs(want[1])
        assert abs(got[0] - want[0]) <= 1e-9 * (abs(want[0]) + abs(want[1]))


def test_mp_compiler_rejects_an_operation_it_does_not_translate():
    from derive.casadi_mp import UnsupportedOp, compile_mp

    x = ca.SX.sym("x")
    with pytest.raises(UnsupportedOp):
        compile_mp(ca.Function("f", [x], [ca.erf(x)]))


def test_mp_compiler_keeps_if_else_zero_semantics():
    import mpmath

    from derive.casadi_mp import compile_mp

    x = ca.SX.sym("x")
    f = compile_mp(ca.Function("sinc", [x], [casadi_check.sinc(x)]))
    with mpmath.workdps(30):
        assert f([mpmath.mpf(0)])[0][0] == 1
        assert abs(f([mpmath.mpf("0.5")])[0][0] - mpmath.sinc(mpmath.mpf("0.5"))) < 1e-29


def test_law_gate_catches_v_and_w_scaled_together():
    # 2V and 2W keep dV/dt = -W (and P4, P5) true, but are not eq:V_def / eq:Vdo
    def scaled(states, gains):
        u = numpy_law_test_double(states, gains)
        u[3:] *= 2
        return u

    r = run(n=200, law_reference=scaled)
    law = r["law_comparison"]
    assert not law["passed"]
    assert law["worst_output"] in ("V", "W")
    assert law["per_output_max_rel_diff"]["q"] <= 1e-9
