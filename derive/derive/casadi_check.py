"""Independent CasADi check of Theorem 1 (the strict barrier CLF identity).

Everything here is transcribed by hand from the paper
(`paper/spherical-3d-nonholonomic.tex`, sections 2-4); no sympy expression is
imported, so this is a second, independent derivation path:

* state  x = (rho, delta, gamma, zeta, theta)           (Theta, sec. 2)
* gains  k = (k1, k2, k3, k4, k5), symbolic SX too       (Theorem 1)
* dynamics f(x, u)                                        eq. spheric_3d_sys
* e1, e2, eta, N, B, C, sigma1, sigma2                    eqs. e1_def, e2_def,
                                                          eta_def, N_def, B_def,
                                                          (C, unlabelled),
                                                          sigma1_def, sigma2_def
* V                                                       eq. V_def
* u = (v, q, r_tilde)                                     eqs. v_ctrl,
                                                          pitch_ctrl, yaw_ctrl
  (r = r_tilde cos(theta), eq. omega_actual, is the physical yaw rate; the
  spherical model is written in r_tilde so it never appears here)
* W = -dV/dt as claimed                                   eq. Vdo

dV/dt is obtained by algorithmic differentiation: jtimes(V, x, f(x, u(x))).
The residual dV/dt + W must vanish identically on D for every positive gain.

sigma1/sigma2 (removable singularity at a = 0)
-----------------------------------------------
The printed forms (sin(a-b)+sin b)/a and (cos b - cos(a-b))/a lose all
accuracy as a -> 0 (absolute error ~ u/|a|, i.e. ~1e-4 at a = 1e-12), and
sigma2(e2, theta) enters q *without* an e2 factor (term k1 k2 delta^2
sigma2 B), so the raw form would make the check fail on points that are
perfectly valid. We therefore evaluate the exact product-to-sum rewrite

    sin(a-b) + sin b   =  2 sin(a/2) cos(a/2 - b)
    cos b - cos(a-b)   = -2 sin(a/2) sin(b - a/2)
    => sigma1(a,b) =  sinc(a/2) cos(a/2 - b),
       sigma2(a,b) = -sinc(a/2) sin(b - a/2),   sinc(x) = sin(x)/x,

with sinc(x) = 1 - x^2/6 + x^4/120 - x^6/5040 for |x| < 1e-4 (truncation error
<= x^8/9! < 3e-38, far below one ulp) and sin(x)/x otherwise (a few ulp).
The identity is exact, and `raw_sigma_agreement` checks it numerically
against the printed forms where those are well conditioned (|a| >= 0.1).

Tolerance
---------
dV/dt is a sum of products whose individual terms are huge compared with
the result near the barrier: at |zeta| = pi/2 - 1e-6, tan(zeta) ~ 1e6, terms
like tan(zeta) B / cos^2(zeta) * e2 are ~1e24 |e2| while W ~ 1e12, and the
identity is exactly their cancellation. A relative residual against |dV/dt|+W
is therefore not a fair float64 criterion (it reaches 1.0 near the barrier
for the true law; reported as `worst_naive_relative_residual`). We measure

    rel = |dV/dt + W| / scale,     scale = S + K + tiny,

* S = sum_j sum_i |w_j| |d w_j / d x_i| A_i + W, with V = 1/2 sum_j w_j^2,
  w = (rho, delta, tan zeta, e1, e2), and A_i the sum of absolute values of
  the printed terms of f_i (v, q, r_tilde expanded into their printed terms,
  brackets expanded in absolute value): the size of what float64 adds up;
* K = sum_e |d(dV/dt + W) / d eps_e| at eps = 0, where each marked
  intermediate z_e (every sin/cos/tan/atan/sqrt result, N, eta, B, e1, e2,
  the atan terms, the sigma values and the arguments of their sin/cos) is
  replaced by z_e (1 + eps_e): the first-order effect of one rounding of each
  (Linnainmaa-style running error analysis by AD). K is what S misses: near
  theta = -pi/2 with e2 ~ 1e-9, cos(theta) ~ 1e-8 must agree with
  1/B + e2 sigma2(e2, theta) while e2 = theta + atan(eta) carries an absolute
  rounding ~1e-16 from atan(eta) ~ pi/2; there K/S reaches ~1e9.

To first order the float64 error is <= u (K + m S) with u = 2^-53 = 1.1e-16
and m the number of roundings on the longest path of unmarked arithmetic
(<= ~100), so rel <= ~1e-14 a priori. We set

    TOLERANCE = 1e-13

(~10x the a-priori bound). Measured worst at n = 10,000: ~1.6e-16 (see
`run`). A wrong law (one sign flip in any printed term of q or r_tilde, tan^3
in C, sigma2's sign) gives rel >= ~4e-2 at generic points, so the check stays
sensitive; the tests assert each such mutation fails. Near the barrier the
scale is dominated by the leading terms (median scale / W ~ 4e15, up to
1e20): there float64 cannot resolve even a residual of size W (at only ~8%
of those points is TOLERANCE * scale < W; `run` reports the count per kind).
So near the barrier `near_barrier_mp_check` evaluates the same CasADi graph
of dV/dt and W in MP_DPS = 40 digits and gates |dV/dt + W| / W itself.

Two more gates use this transcription (`obligations.cross_check_results`
turns all three into certificate rows C1..C3): `compare_laws` compares
CasADi's law with sympy's (this is what catches a change to one of the two
transcriptions that keeps dV/dt = -W, which the residual cannot see).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import SimpleNamespace

import casadi as ca
import numpy as np

TOLERANCE = 1e-13
TINY = 1e-300
SINC_TAYLOR_THRESHOLD = 1e-4
DEFAULT_SEED = 20240613
LAW_NAME = "nh3d_casadi_law"

STATE_NAMES = ("rho", "delta", "gamma", "zeta", "theta")
GAIN_NAMES = ("k1", "k2", "k3", "k4", "k5")

# Names that `build(law_overrides=...)` accepts. Each override is a callable
# that receives the namespace `c` of already-built sub-expressions and returns
# the SX replacing that sub-expression; "sigma1"/"sigma2" instead receive
# (a, b) and return sigma(a, b).
OVERRIDABLE = ("sigma1", "sigma2", "N", "eta", "B", "C", "v", "q", "r_tilde")


def sinc(x: ca.SX) -> ca.SX:
    """sin(x)/x with its removable singularity at 0 filled stably."""
    x2 = x * x
    taylor = 1 - x2 / 6 * (1 - x2 / 20 * (1 - x2 / 42))
    # casadi's SX if_else selects with if_else_zero, so the untaken branch's
    # 0/0 at x == 0 does not propagate NaN (checked in the tests).
    return ca.if_else(ca.fabs(x) < SINC_TAYLOR_THRESHOLD, taylor, ca.sin(x) / x)


def _no_rounding(name, expr):
    return expr


def sigma1_stable(a, b, rnd=_no_rounding, tag="s1"):
    """sigma1(a,b) = (sin(a-b)+sin b)/a = sinc(a/2) cos(a/2 - b)   (sigma1_def)."""
    return rnd(tag, sinc(a / 2) * ca.cos(rnd(tag + "_arg", a / 2 - b)))


def sigma2_stable(a, b, rnd=_no_rounding, tag="s2"):
    """sigma2(a,b) = (cos b - cos(a-b))/a = -sinc(a/2) sin(b - a/2)   (sigma2_def)."""
    return rnd(tag, -sinc(a / 2) * ca.sin(rnd(tag + "_arg", b - a / 2)))


def sigma1_raw(a, b):
    """sigma1 exactly as printed (0/0 at a = 0)."""
    return (ca.sin(a - b) + ca.sin(b)) / a


def sigma2_raw(a, b):
    """sigma2 exactly as printed (0/0 at a = 0)."""
    return (ca.cos(b) - ca.cos(a - b)) / a


def _pick(overrides, name, default_fn):
    if name in overrides:
        return overrides[name]
    return default_fn


def _law(
    x: ca.SX, k: ca.SX, overrides: Mapping[str, Callable], rnd: Callable = _no_rounding
) -> SimpleNamespace:
    """Build every sub-expression of the paper's law; return them in a namespace.

    rnd(name, expr) marks a rounded intermediate (identity for the law itself;
    the check uses it to attach a relative perturbation (1 + eps_name) whose
    first-order effect on the residual enters the error scale).
    """
    unknown = set(overrides) - set(OVERRIDABLE)
    if unknown:
        raise ValueError(f"unknown law override(s): {sorted(unknown)}; allowed: {OVERRIDABLE}")
    c = SimpleNamespace()
    c.rho, c.delta, c.gamma, c.zeta, c.theta = (x[i] for i in range(5))
    c.k1, c.k2, c.k3, c.k4, c.k5 = (k[i] for i in range(5))
    rho, delta, gamma, zeta, theta = c.rho, c.delta, c.gamma, c.zeta, c.theta
    k1, k2, k3, k4, k5 = c.k1, c.k2, c.k3, c.k4, c.k5
    c.sz, c.cz, c.tz = rnd("sz", ca.sin(zeta)), rnd("cz", ca.cos(zeta)), rnd("tz", ca.tan(zeta))
    c.sg, c.cg = rnd("sg", ca.sin(gamma)), rnd("cg", ca.cos(gamma))
    c.st, c.ct = rnd("st", ca.sin(theta)), rnd("ct", ca.cos(theta))
    c.s2z = rnd("s2z", ca.sin(2 * zeta))
    sz, cz, tz, sg, cg, st, ct = c.sz, c.cz, c.tz, c.sg, c.cg, c.st, c.ct

    # N_def, eta_def, B_def, C (unlabelled, Theorem 1)
    c.N = rnd("N", _pick(overrides, "N", lambda c: ca.sqrt(1 + k2**2 * delta**2 * cz**2))(c))
    c.eta = rnd("eta", _pick(overrides, "eta", lambda c: (k3 * sz + tz) / c.N)(c))
    c.B = rnd("B", _pick(overrides, "B", lambda c: ca.sqrt(1 + c.eta**2))(c))
    c.C = _pick(
        overrides,
        "C",
        lambda c: 1 + k3 * cz + tz**2 + k2**2 * delta**2 * (2 + k3 * cz - cz**2),
    )(c)
    N, B, C = c.N, c.B, c.C

    # e1_def, e2_def
    c.e1 = rnd("e1", gamma + rnd("atan1", ca.atan(rnd("k2dcz", k2 * delta * cz))))
    c.e2 = rnd("e2", theta + rnd("atan2", ca.atan(c.eta)))
    e1, e2 = c.e1, c.e2

    # sigma1_def, sigma2_def (stable form, see module doc)
    if "sigma1" in overrides:
        s1 = lambda a, b, tag: overrides["sigma1"](a, b)  # noqa: E731
    else:
        s1 = lambda a, b, tag: sigma1_stable(a, b, rnd, tag)  # noqa: E731
    if "sigma2" in overrides:
        s2 = lambda a, b, tag: overrides["sigma2"](a, b)  # noqa: E731
    else:
        s2 = lambda a, b, tag: sigma2_stable(a, b, rnd, tag)  # noqa: E731
    c.s1g, c.s2g = s1(e1, gamma, "s1g"), s2(e1, gamma, "s2g")
    c.s1t, c.s2t = s1(e2, theta, "s1t"), s2(e2, theta, "s2t")
    s1g, s2g, s1t, s2t = c.s1g, c.s2g, c.s1t, c.s2t

    # v_ctrl
    c.v = _pick(overrides, "v", lambda c: k1 * rho * N * B)(c)
    c.v_abs = ca.fabs(c.v)

    # pitch_ctrl, one entry per printed term (the bracket split in two)
    c.q_terms = [
        -k5 * e2,
        k1 * k2 * delta**2 * s2t * B,
        k1 / (N**2 * B) * (k2**2 * delta * ct * cz * sg * (k3 * sz + tz)),
        -k1 / (N**2 * B) * ((ct * sz * cg + st * cz) * C),
        -k1 * rho**2 * B * (sz * s1t * N - cz * s2t),
        -k1 * tz * B / cz**2 * (sz * s2t + cz * s1t * N),
    ]
    fa = ca.fabs
    c.q_abs = (
        fa(k5 * e2)
        + fa(k1 * k2 * delta**2 * s2t * B)
        + fa(k1 / (N**2 * B) * k2**2 * delta * ct * cz * sg) * (fa(k3 * sz) + fa(tz))
        + fa(k1 / (N**2 * B)) * (fa(ct * sz * cg) + fa(st * cz)) * C
        + fa(k1 * rho**2 * B) * (fa(sz * s1t * N) + fa(cz * s2t))
        + fa(k1 * tz * B / cz**2) * (fa(sz * s2t) + fa(cz * s1t * N))
    )
    c.q = _pick(overrides, "q", lambda c: _sum(c.q_terms))(c)

    # yaw_ctrl, one entry per printed term
    bracket_e2 = 1 + e2 * s2t * B
    c.r_terms = [
        k4 * e1,
        k1 * N * B / cz * ct * sg,
        k1 * k2 * B / N * ct * sg,
        -k1 * k2 * B / N * delta * (ct * sz**2 * cg + st * c.s2z / 2),
        -k1 * rho**2 * cz * N * (s2g + e2 * s2g * s2t * B),
        k1 * delta * s1g * N / cz * bracket_e2,
        k1 * tz * N / cz**2 * sz * (s2g + e2 * s2g * s2t * B),
    ]
    c.r_abs = (
        fa(k4 * e1)
        + fa(k1 * N * B / cz * ct * sg)
        + fa(k1 * k2 * B / N * ct * sg)
        + fa(k1 * k2 * B / N * delta) * (fa(ct * sz**2 * cg) + fa(st * c.s2z / 2))
        + fa(k1 * rho**2 * cz * N) * (fa(s2g) + fa(e2 * s2g * s2t * B))
        + fa(k1 * delta * s1g * N / cz) * (1 + fa(e2 * s2t * B))
        + fa(k1 * tz * N / cz**2 * sz) * (fa(s2g) + fa(e2 * s2g * s2t * B))
    )
    c.r_tilde = _pick(overrides, "r_tilde", lambda c: _sum(c.r_terms))(c)
    return c


def _sum(terms):
    out = terms[0]
    for t in terms[1:]:
        out = out + t
    return out


def _dynamics(c: SimpleNamespace, v, q, r_tilde):
    """eq. spheric_3d_sys, and the absolute-value term sums A_i for the scale."""
    rho, sz, cz, sg, cg, st, ct = c.rho, c.sz, c.cz, c.sg, c.cg, c.st, c.ct
    fa = ca.fabs
    lateral = v * ct / (rho * cz) * sg
    f = ca.vertcat(
        v * (st * sz - ct * cz * cg),
        lateral,
        lateral - r_tilde,
        v / rho * (ct * sz * cg + st * cz),
        q,
    )
    a = ca.vertcat(
        c.v_abs * (fa(st * sz) + fa(ct * cz * cg)),
        fa(lateral),
        fa(lateral) + c.r_abs,
        c.v_abs / rho * (fa(ct * sz * cg) + fa(st * cz)),
        c.q_abs,
    )
    return f, a


def law_function(
    law_overrides: Mapping[str, Callable] | None = None, name: str = LAW_NAME
) -> ca.Function:
    """The law as a CasADi Function (state[5], gains[5]) -> (v, q, r_tilde), with cse.

    This exact Function is what `casadi_c` turns into C.
    """
    x = ca.SX.sym("state", 5)
    k = ca.SX.sym("gains", 5)
    c = _law(x, k, dict(law_overrides or {}))
    return ca.Function(
        name,
        [x, k],
        [c.v, c.q, c.r_tilde],
        ["state", "gains"],
        ["v", "q", "r_tilde"],
        {"cse": True},
    )


def _residual_parts(c: SimpleNamespace, x: ca.SX):
    """dV/dt by AD along the closed loop, W of eq. Vdo, and the term-sum scale S."""
    f, a = _dynamics(c, c.v, c.q, c.r_tilde)
    # V_def: V = 1/2 sum w_j^2
    w = ca.vertcat(c.rho, c.delta, c.tz, c.e1, c.e2)
    V = 0.5 * ca.dot(w, w)
    dVdt = ca.jtimes(V, x, f)  # algorithmic differentiation: (dV/dx) f
    k1, k2, k3, k4, k5 = c.k1, c.k2, c.k3, c.k4, c.k5
    # Vdo: dV/dt = -W
    W = (
        k1 * c.rho**2 * (1 / c.cz + k3 * c.sz**2)
        + k1 * k2 * c.delta**2
        + k1 * k3 * c.tz**2
        + k4 * c.e1**2
        + k5 * c.e2**2
    )
    J = ca.jacobian(w, x)
    term_scale = ca.mtimes(ca.fabs(w).T, ca.mtimes(ca.fabs(J), a)) + W
    return V, dVdt, W, term_scale


def build(law_overrides: Mapping[str, Callable] | None = None) -> SimpleNamespace:
    """Build the CasADi Functions.

    Returns a namespace with
      law(state[5], gains[5]) -> (v, q, r_tilde)
      residual(state[5], gains[5]) -> dV/dt + W
      check(state[5], gains[5]) -> (residual, dVdt, W, scale, term_scale, cond_scale)
    law_overrides: optional {name: callable} to inject a (deliberately wrong)
    sub-expression, see OVERRIDABLE; the dynamics, V and W are never
    overridable -- they are the specification the law is checked against.

    scale = term_scale + cond_scale, where term_scale is S of the module doc
    and cond_scale = sum_j |d residual / d eps_j| at eps = 0 is the
    first-order sensitivity of the residual to a relative rounding eps_j of
    each marked intermediate (sin/cos/tan/atan/sqrt results, e1, e2, the
    arguments of the sigmas, ...). This captures the ill-conditioning the term
    sums miss: e.g. near theta = -pi/2 with e2 ~ 1e-9, cos(theta) ~ 1e-8 must
    agree with 1/B + e2 sigma2(e2, theta) while e2 = theta + atan(eta) carries
    an absolute rounding ~1e-16 from atan(eta) ~ pi/2.
    """
    overrides = dict(law_overrides or {})
    x = ca.SX.sym("state", 5)
    k = ca.SX.sym("gains", 5)
    c = _law(x, k, overrides)
    V, dVdt, W, term_scale = _residual_parts(c, x)
    residual = dVdt + W

    eps: list[ca.SX] = []

    def rnd(name, expr):
        e = ca.SX.sym("eps_" + name)
        eps.append(e)
        return expr * (1 + e)

    cp = _law(x, k, overrides, rnd)
    _, dVdt_p, W_p, _ = _residual_parts(cp, x)
    p = ca.vertcat(*eps)
    sens = ca.substitute(ca.jacobian(dVdt_p + W_p, p), p, ca.DM.zeros(p.shape))
    cond_scale = ca.sum2(ca.fabs(sens))
    scale = term_scale + cond_scale + TINY

    out = SimpleNamespace()
    out.perturbed_intermediates = [str(e)[4:] for e in eps]
    out.law = law_function(law_overrides)
    out.residual = ca.Function("nh3d_residual", [x, k], [residual], ["state", "gains"], ["residual"])
    out.check = ca.Function(
        "nh3d_check",
        [x, k],
        [residual, dVdt, W, scale, term_scale, cond_scale],
        ["state", "gains"],
        ["residual", "dVdt", "W", "scale", "term_scale", "cond_scale"],
    )
    out.V = ca.Function("nh3d_V", [x, k], [V], ["state", "gains"], ["V"])
    # The unperturbed dV/dt (AD) and W alone, for the higher-precision check.
    out.decay_parts = ca.Function(
        "nh3d_decay_parts", [x, k], [dVdt, W], ["state", "gains"], ["dVdt", "W"], {"cse": True}
    )
    return out


def sample_points(n: int, seed: int = DEFAULT_SEED) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seeded points of D and gains: returns (states (n,5), gains (n,5), kind (n,)).

    kind: 0 generic; 1 |zeta| within [1e-9, 1e-6] of pi/2; 2 e1 and/or e2
    tiny (|e| in {0} u [1e-12, 1e-3]); 3 both: near the barrier with tiny e.
    """
    rng = np.random.default_rng(seed)
    gains = 10.0 ** rng.uniform(-1.0, 1.0, size=(n, 5))  # log-uniform [0.1, 10]
    kind = rng.choice(4, size=n, p=[0.4, 0.2, 0.25, 0.15])
    # rho in (0, 10]: mostly uniform, a quarter log-uniform down to 1e-6
    rho = np.where(
        rng.random(n) < 0.75,
        10.0 - rng.uniform(0.0, 10.0, n) * (1 - 1e-12),
        10.0 ** rng.uniform(-6.0, 1.0, n),
    )
    delta = rng.uniform(-10.0, 10.0, n)
    gamma = rng.uniform(-2 * np.pi, 2 * np.pi, n)
    theta = rng.uniform(-2 * np.pi, 2 * np.pi, n)
    zeta = rng.uniform(-1.0, 1.0, n) * (np.pi / 2) * (1 - 1e-9)
    near = (kind == 1) | (kind == 3)
    gap = 10.0 ** rng.uniform(-9.0, -6.0, n)
    sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
    zeta = np.where(near, sign * (np.pi / 2 - gap), zeta)

    tiny = (kind == 2) | (kind == 3)
    which = rng.choice(3, size=n)  # 0: e1 only, 1: e2 only, 2: both

    def tiny_e():
        mag = 10.0 ** rng.uniform(-12.0, -3.0, n)
        mag = np.where(rng.random(n) < 0.05, 0.0, mag)
        return mag * np.where(rng.random(n) < 0.5, -1.0, 1.0)

    e1, e2 = tiny_e(), tiny_e()
    k2, k3 = gains[:, 1], gains[:, 2]
    cz = np.cos(zeta)
    eta = (k3 * np.sin(zeta) + np.tan(zeta)) / np.sqrt(1 + k2**2 * delta**2 * cz**2)
    gamma = np.where(tiny & (which != 1), -np.arctan(k2 * delta * cz) + e1, gamma)
    theta = np.where(tiny & (which != 0), -np.arctan(eta) + e2, theta)
    states = np.column_stack([rho, delta, gamma, zeta, theta])
    return states, gains, kind


def raw_sigma_agreement(n: int = 2000, seed: int = DEFAULT_SEED) -> float:
    """Max |stable - printed| of sigma1, sigma2 over |a| in [0.1, 10], |b| <= 10."""
    a_s, b_s = ca.SX.sym("a"), ca.SX.sym("b")
    f = ca.Function(
        "sig",
        [a_s, b_s],
        [ca.vertcat(sigma1_stable(a_s, b_s) - sigma1_raw(a_s, b_s),
                    sigma2_stable(a_s, b_s) - sigma2_raw(a_s, b_s))],
    )
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.1, 10.0, n) * np.where(rng.random(n) < 0.5, -1.0, 1.0)
    b = rng.uniform(-10.0, 10.0, n)
    d = np.asarray(f.map(n)(a[None, :], b[None, :]))
    return float(np.max(np.abs(d)))


def evaluate(fns: SimpleNamespace, states: np.ndarray, gains: np.ndarray) -> dict:
    """Vectorised evaluation (Function.map) of the check and the law."""
    n = states.shape[0]
    res, dvdt, W, scale, tscale, cscale = (
        np.asarray(o).ravel() for o in fns.check.map(n)(states.T, gains.T)
    )
    v, q, r = (np.asarray(o).ravel() for o in fns.law.map(n)(states.T, gains.T))
    V = np.asarray(fns.V.map(n)(states.T, gains.T)).ravel()
    return {
        "residual": res,
        "dVdt": dvdt,
        "W": W,
        "scale": scale,
        "term_scale": tscale,
        "cond_scale": cscale,
        "law": np.column_stack([v, q, r]),
        "V": V,
    }


LAW_TOLERANCE = 1e-9
"""Gate on max_points ||u_sympy - u_casadi||_inf / ||u_casadi||_inf, and on the
relative difference of V and of W (see `compare_laws`; V and W are sums of
non-negative terms, so each side's error is a few ulp).

Both sides are float64 evaluations of the same function of the same float64
inputs, by different formulas (CasADi: the printed terms with the sinc form of
sigma; sympy: the trig-eliminated half-angle form the shipped code runs, P6).
Each carries a forward error of a few hundred ulp of the largest term it adds
(the term sums are up to ~1e3 times the result near the barrier), i.e. up to
~1e-13 of the result: measured worst 3.3e-13 at n = 10,000 (a near-barrier
point). 1e-9 leaves a factor ~3000 for other platforms' libm, while any
transcription difference that is not an identity of the printed law shows
as a relative change of one output, ~1 for the mistakes P1..P8 cannot see
(a skew coupling q += s e1, r~ += s e2 with s = 1e-3 gives ~1e-3).
"""

MP_DPS = 40
"""Working digits of the near-barrier check (`near_barrier_mp_check`)."""

MP_TOLERANCE = 1e-9
"""Gate on |dV/dt + W| / W, evaluated in MP_DPS digits at the near-barrier points.

Rounding analysis: the check evaluates CasADi's own SX graph of dV/dt (AD) and
W, instruction by instruction (`casadi_mp`), in mpmath with u_mp = 10^-MP_DPS.
To first order its error is <= u_mp (K + m S) (module doc, with m <= the
number of instructions, 257) plus the truncation of the sinc Taylor branch
(relative <= x^8/9! < 3e-38 for |x| < 1e-4, a relative perturbation of a
marked intermediate, so also covered by the scale). Hence

    |dV/dt + W| / W  <=  (m 10^-40 + 3e-38) scale / W,

and `near_barrier_mp_check` computes this a-priori bound at every covered
point and fails if it exceeds MP_TOLERANCE / 1000 (max scale/W measured
1.3e20, giving ~7e-18). Measured worst |dV/dt + W| / W: ~5e-22. A claim
dV/dt = +W gives 2; a law whose dV/dt differs from -W by a fraction f of W gives f.
"""

SINC_TAYLOR_TRUNCATION = 3e-38


def _near_barrier(kind: np.ndarray) -> np.ndarray:
    return (kind == 1) | (kind == 3)


COMPARED = ("v", "q", "r_tilde", "V", "W")


def compare_laws(
    mine: np.ndarray,
    reference: np.ndarray,
    states: np.ndarray,
    gains: np.ndarray,
    tolerance: float = LAW_TOLERANCE,
) -> dict:
    """The gate between CasADi's (v, q, r_tilde, V, W) (`mine`, (n, 5)) and a
    reference transcription ((n, 5), e.g. sympy's): per point, the law normwise
    ||ref - law||_inf / ||law||_inf, and V, W each relative to themselves (sums
    of squares, so well conditioned); the worst over points and outputs, with
    the output, the point and both values where it is worst."""
    mine = np.asarray(mine, dtype=float)
    reference = np.asarray(reference, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        law_norm = np.max(np.abs(mine[:, :3]), axis=1)
        denom = np.column_stack([law_norm, law_norm, law_norm, np.abs(mine[:, 3]), np.abs(mine[:, 4])])
        diff = np.abs(reference - mine)
        rel = np.where(denom > 0, diff / np.where(denom > 0, denom, 1.0), diff)
    rel = np.where(np.isfinite(rel), rel, np.inf)
    jw, ow = np.unravel_index(int(np.argmax(rel)), rel.shape)
    worst = float(rel[jw, ow])
    return {
        "points": int(mine.shape[0]),
        "tolerance": float(tolerance),
        "max_rel_diff": worst,
        "per_output_max_rel_diff": {name: float(rel[:, i].max()) for i, name in enumerate(COMPARED)},
        "worst_output": COMPARED[ow],
        "worst_point": states[jw].tolist() + gains[jw].tolist(),
        "worst_casadi": float(mine[jw, ow]),
        "worst_reference": float(reference[jw, ow]),
        "passed": bool(worst <= tolerance),
    }


def near_barrier_mp_check(
    decay_parts: ca.Function,
    states: np.ndarray,
    gains: np.ndarray,
    scale_over_w: np.ndarray,
    dps: int = MP_DPS,
    tolerance: float = MP_TOLERANCE,
) -> dict:
    """|dV/dt + W| / W at the given points, with `decay_parts` (state, gains) ->
    (dV/dt, W) evaluated in `dps` digits by `casadi_mp`.

    `scale_over_w` is the float64 check's scale / W at the same points, for the
    a-priori error bound of the evaluation (MP_TOLERANCE's doc)."""
    import mpmath

    from .casadi_mp import compile_mp

    f = compile_mp(decay_parts)
    m_ops = decay_parts.n_instructions()
    n = states.shape[0]
    rel = np.empty(n)
    with mpmath.workdps(dps):
        for j in range(n):
            (dvdt,), (w,) = f([mpmath.mpf(float(t)) for t in states[j]],
                              [mpmath.mpf(float(t)) for t in gains[j]])
            r = abs(dvdt + w) / w if w > 0 else mpmath.inf
            rel[j] = float(r) if mpmath.isfinite(r) else np.inf
    bound = (m_ops * 10.0 ** (-dps) + SINC_TAYLOR_TRUNCATION) * np.asarray(scale_over_w)
    bound = np.where(np.isfinite(bound), bound, np.inf)
    jw = int(np.argmax(rel)) if n else 0
    worst = float(rel[jw]) if n else 0.0
    worst_bound = float(bound.max()) if n else 0.0
    bound_ok = worst_bound <= tolerance / 1000
    return {
        "points": int(n),
        "dps": int(dps),
        "tolerance": float(tolerance),
        "instructions": int(m_ops),
        "worst_rel_to_W": worst,
        "worst_point": (states[jw].tolist() + gains[jw].tolist()) if n else None,
        "a_priori_bound": worst_bound,
        "a_priori_bound_ok": bool(bound_ok),
        "passed": bool(n > 0 and bound_ok and worst <= tolerance),
    }


def run(
    n: int = 10_000,
    seed: int = DEFAULT_SEED,
    law_reference: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    law_overrides: Mapping[str, Callable] | None = None,
    tolerance: float = TOLERANCE,
    near_barrier_mp: bool = False,
    decay_parts: ca.Function | None = None,
) -> dict:
    """Check dV/dt + W == 0 at n seeded points of D; optionally gate a reference law
    and run the near-barrier check in higher precision.

    law_reference(states (5, n), gains (5, n)) -> (5, n) [v, q, r_tilde, V, W]
    is compared with CasADi's by `compare_laws` (vectorised: one call).
    near_barrier_mp: also run `near_barrier_mp_check` at every near-barrier
    point (kinds 1 and 3), with `decay_parts` (default: the law's own
    (dV/dt, W); the negative tests pass a wrong one).
    """
    fns = build(law_overrides)
    states, gains, kind = sample_points(n, seed)
    ev = evaluate(fns, states, gains)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.abs(ev["residual"]) / ev["scale"]
        naive = np.abs(ev["residual"]) / (np.abs(ev["dVdt"]) + ev["W"] + TINY)
        scale_over_w = ev["scale"] / ev["W"]
    finite = np.isfinite(rel) & np.all(np.isfinite(ev["law"]), axis=1)
    rel_key = np.where(np.isfinite(rel), rel, np.inf)
    i = int(np.argmax(rel_key))
    worst = float(rel_key[i])
    # Where a residual as large as W itself would exceed the tolerance: the
    # points at which the float64 check can tell dV/dt = -W from dV/dt = 0.
    resolves_w = tolerance * scale_over_w < 1.0

    law_cmp = None
    if law_reference is not None:
        ref = np.asarray(law_reference(states.T.copy(), gains.T.copy()), dtype=float)
        mine = np.column_stack([ev["law"], ev["V"], ev["W"]])
        law_cmp = compare_laws(mine, ref.reshape(5, n).T, states, gains)

    mp_out = None
    if near_barrier_mp:
        near = _near_barrier(kind)
        mp_out = near_barrier_mp_check(
            decay_parts if decay_parts is not None else fns.decay_parts,
            states[near],
            gains[near],
            scale_over_w[near],
        )

    per_kind = {}
    for kk, name in enumerate(("generic", "near_barrier", "tiny_e", "near_barrier_tiny_e")):
        m = kind == kk
        per_kind[name] = {
            "points": int(m.sum()),
            "worst_relative_residual": float(rel_key[m].max()) if m.any() else None,
            "worst_naive_relative_residual": float(np.nanmax(naive[m])) if m.any() else None,
            "max_cond_over_term_scale": float(np.max(ev["cond_scale"][m] / ev["term_scale"][m]))
            if m.any()
            else None,
            "points_resolving_W": int((resolves_w & m).sum()),
        }
    return {
        "points": int(n),
        "seed": int(seed),
        "worst_relative_residual": worst,
        "worst_point": states[i].tolist() + gains[i].tolist(),
        "worst_point_kind": int(kind[i]),
        "worst_naive_relative_residual": float(np.nanmax(np.where(np.isfinite(naive), naive, np.inf))),
        "tolerance": float(tolerance),
        "all_finite": bool(finite.all()),
        "passed": bool(finite.all() and worst <= tolerance),
        "points_resolving_W": int(resolves_w.sum()),
        "per_kind": per_kind,
        "law_comparison": law_cmp,
        "law_max_rel_diff": None if law_cmp is None else law_cmp["max_rel_diff"],
        "near_barrier_mp": mp_out,
        "sigma_stable_vs_printed_max_abs": raw_sigma_agreement(),
        "point_layout": list(STATE_NAMES) + list(GAIN_NAMES),
    }


if __name__ == "__main__":  # pragma: no cover - convenience
    import json

    print(json.dumps(run(), indent=2))
