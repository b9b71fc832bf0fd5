"""Proof obligations P1..P8 (P8, at the end: the IR equals the expressions it was made from).

Each obligation is discharged exactly, for symbolic positive gains: an
identity is proved by `atoms.identity` (zero polynomial after reduction), an
inequality by an explicit algebraic certificate. Nothing here samples
numerically, except to turn a failed identity into a concrete counterexample
for the report.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass, field

import mpmath
import sympy as sp

from . import atoms, fast_forms
from . import model as m
from .ir_fuse import MERGE_CALLS, prove_merge
from .ir_lower import IrError, from_ir
from .ir_specs import FunctionSpec, function_specs


@dataclass
class Result:
    """Outcome of one proof obligation (one row of the certificate)."""

    id: str
    title: str
    equations: list[str]
    method: str
    status: str  # "proved" | "failed"
    checks: list[dict] = field(default_factory=list)
    findings: list[dict] = field(default_factory=list)
    # Expressions the obligation proved something about, for the obligations that
    # build on them (P5 takes V and W from P4); not written to the certificate.
    proved: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "proved"


def _check(name: str, lhs, rhs) -> dict:
    ok, residual = atoms.identity(lhs, rhs)
    entry = {"what": name, "status": "proved" if ok else "failed"}
    if not ok:
        entry["residual_terms"] = len(sp.Add.make_args(residual))
        entry["counterexample"] = counterexample(lhs - rhs)
    return entry


def counterexample(expr, seed: int = 7, tries: int = 20) -> dict | None:
    """A point of D (with random positive gains) where `expr` is clearly non-zero,
    evaluated at 40 digits; None if none was found in `tries` draws."""
    rng = random.Random(seed)
    expr = sp.sympify(expr).replace(atoms.sinc, lambda a: sp.sin(a) / a)
    syms = sorted(expr.free_symbols, key=sp.default_sort_key)
    f = sp.lambdify(syms, expr, "mpmath")
    with mpmath.workdps(40):
        for _ in range(tries):
            point = {}
            for s in syms:
                if s in m.GAINS:
                    point[s] = mpmath.mpf(rng.uniform(0.2, 3.0))
                elif s == m.zeta:
                    point[s] = mpmath.mpf(rng.uniform(-1.4, 1.4))
                elif s == m.rho:
                    point[s] = mpmath.mpf(rng.uniform(0.1, 3.0))
                else:
                    point[s] = mpmath.mpf(rng.uniform(-2.0, 2.0))
            try:
                val = f(*[point[s] for s in syms])
            except (ZeroDivisionError, ValueError, TypeError):
                continue
            if abs(val) > mpmath.mpf(10) ** -20:
                return {
                    "point": {str(k): float(v) for k, v in point.items()},
                    "value": mpmath.nstr(val, 12),
                }
    return None


def _finish(res: Result) -> Result:
    """proved iff every check is proved, or is a refutation recorded as a finding."""
    res.status = (
        "proved"
        if all(c["status"] == "proved" or (c["status"] == "refuted" and c.get("finding"))
               for c in res.checks)
        else "failed"
    )
    return res


# --- P1: the spherical dynamics, derived --------------------------------------


def _cartesian_atoms():
    dx, dy, dz = sp.symbols("dx dy dz", real=True)
    R, H = sp.symbols("R H", positive=True)
    sp_, cp_, st_, ct_, sts, cts = sp.symbols("s_psi c_psi s_th c_th s_ths c_ths", real=True)
    return dx, dy, dz, R, H, sp_, cp_, st_, ct_, sts, cts


def p1_dynamics(field_fn=m.spherical_field_printed) -> Result:
    """P1: differentiate tab:spherical_coords along eq:cart_3d_sys and compare
    with eq:spheric_3d_sys, for the target at the origin and a general one."""
    res = Result(
        "P1",
        "Spherical dynamics derived from the Cartesian model",
        ["eq:cart_3d_sys", "eq:omega_actual", "tab:spherical_coords", "eq:spheric_3d_sys"],
        "d/dt of the coordinate map along the Cartesian flow, both sides written in "
        "Cartesian atoms (dx, dy, dz, R = |p - p*|, H = horizontal range, sin/cos of psi, "
        "theta, theta*) and reduced modulo R^2 = dx^2+dy^2+dz^2, H^2 = dx^2+dy^2, "
        "sin^2+cos^2 = 1; zero remainder",
        "failed",
    )
    dx, dy, dz, R, H, s_psi, c_psi, s_th, c_th, s_ths, c_ths = _cartesian_atoms()
    cart_field = m.cartesian_field()
    smap = m.spherical_map()
    derived = [
        sp.Add(*[sp.diff(comp, cv) * fv for cv, fv in zip(m.CART, cart_field, strict=True)]) for comp in smap
    ]
    R2, H2 = dx**2 + dy**2 + dz**2, dx**2 + dy**2
    trig = {
        m.psi: (s_psi, c_psi),
        m.theta_c: (s_th, c_th),
        m.thetas: (s_ths, c_ths),
    }

    def to_atoms(e):
        e = sp.sympify(e)
        if e.is_Number:
            return e
        if e.is_Symbol:
            return {m.x: dx + m.xs, m.y: dy + m.ys, m.z: dz + m.zs}.get(e, e)
        if e.is_Add or e.is_Mul:
            return e.func(*[to_atoms(a) for a in e.args])
        if e.is_Pow:
            b, ex = to_atoms(e.args[0]), e.args[1]
            if ex.is_Integer:
                return b**ex
            if ex.is_Rational and ex.q == 2:
                for rad, root in ((R2, R), (H2, H), (H2 / R2, H / R)):
                    if sp.cancel(b - rad) == 0:
                        return root**ex.p
            raise atoms.AtomizeError(f"unknown radicand {b}")
        if isinstance(e, (sp.sin, sp.cos)):
            arg = e.args[0]
            if arg in trig:
                s, c = trig[arg]
                return s if e.func == sp.sin else c
        raise atoms.AtomizeError(f"cannot write {e} in Cartesian atoms")

    relations = [
        (R, R**2 - R2),
        (H, H**2 - H2),
        (s_psi, s_psi**2 + c_psi**2 - 1),
        (s_th, s_th**2 + c_th**2 - 1),
        (s_ths, s_ths**2 + c_ths**2 - 1),
    ]

    def is_zero(expr) -> bool:
        p = atoms.numerator(expr)
        for lead, rel in relations:
            if p == 0:
                return True
            if lead not in p.free_symbols:
                continue
            others = sorted((p.free_symbols | rel.free_symbols) - {lead}, key=sp.default_sort_key)
            p = sp.Poly(p, lead, *others).prem(sp.Poly(rel, lead, *others)).as_expr()
        return sp.expand(p) == 0

    # Spherical quantities in Cartesian atoms: phi = atan2(y*-y, x*-x) so that
    # cos(phi) = -dx/H, sin(phi) = -dy/H; gamma = phi - psi; zeta = asin(dz/R);
    # the spherical pitch is theta - theta*.
    c_phi, s_phi = -dx / H, -dy / H
    sph = {
        "rho": R,
        "sz": dz / R,
        "cz": H / R,
        "sg": s_phi * c_psi - c_phi * s_psi,
        "cg": c_phi * c_psi + s_phi * s_psi,
        "st": s_th * c_ths - c_th * s_ths,
        "ct": c_th * c_ths + s_th * s_ths,
    }

    def printed_in_atoms(expr, pitch_abs: bool):
        e = expr
        if pitch_abs:
            st_, ct_ = s_th, c_th
        else:
            st_, ct_ = sph["st"], sph["ct"]
        rep = {
            sp.sin(m.zeta): sph["sz"],
            sp.cos(m.zeta): sph["cz"],
            sp.sin(m.gamma): sph["sg"],
            sp.cos(m.gamma): sph["cg"],
            sp.sin(m.theta): st_,
            sp.cos(m.theta): ct_,
        }
        return e.xreplace(rep).xreplace({m.rho: R})

    names = ["rho", "delta", "gamma", "zeta", "theta"]
    derived_atoms = [to_atoms(d) for d in derived]
    printed_fld = field_fn()
    origin = {m.xs: 0, m.ys: 0, m.zs: 0, m.psis: 0, s_ths: 0, c_ths: 1}
    for label, subs in (("target at the origin", origin), ("general target, theta* = 0", {s_ths: 0, c_ths: 1})):
        for n, d, p in zip(names, derived_atoms, printed_fld, strict=True):
            ok = is_zero((d - printed_in_atoms(p, False)).subs(subs))
            res.checks.append({"what": f"{n}' ({label})", "status": "proved" if ok else "failed"})
    # General target with theta* != 0: the caption's theta - theta* does not
    # give eq:spheric_3d_sys. Record the finding: the printed form fails, the
    # corrected form (absolute pitch theta = (theta - theta*) + theta* inside
    # the trigonometric terms) holds.
    printed_fails = []
    corrected_holds = []
    for d, p in zip(derived_atoms, printed_fld, strict=True):
        printed_fails.append(not is_zero(d - printed_in_atoms(p, False)))
        corrected_holds.append(is_zero(d - printed_in_atoms(p, True)))
    fails_at = [n for n, f in zip(names, printed_fails, strict=True) if f]
    # Two rows, so that the certificate does not call a refuted statement proved.
    res.checks.append(
        {
            "what": "general target, theta* free: printed eq:spheric_3d_sys with the caption's "
            "theta - theta* is false for " + (", ".join(fails_at) or "none of the components"),
            # "refuted" is an outcome P1 establishes (a statement shown false), not a failure;
            # if the printed form held after all, the finding would be wrong: "failed".
            "status": "refuted" if fails_at else "failed",
            "finding": "F1",
        }
    )
    res.checks.append(
        {
            "what": "general target, theta* free: corrected form (absolute pitch "
            "(theta - theta*) + theta* in every sin/cos) holds for all five components",
            "status": "proved" if all(corrected_holds) else "failed",
            "finding": "F1",
        }
    )
    # A concrete counterexample for the printed general-target form.
    pt = {"dx": 1.0, "dy": 0.5, "dz": 0.7, "psi": 0.3, "theta": 0.4, "theta*": 0.6, "v": 1.0}
    vals = {dx: 1.0, dy: 0.5, dz: 0.7, s_psi: sp.sin(0.3), c_psi: sp.cos(0.3),
            s_th: sp.sin(0.4), c_th: sp.cos(0.4), s_ths: sp.sin(0.6), c_ths: sp.cos(0.6), m.v: 1.0}
    vals[R] = sp.sqrt(1.0 + 0.25 + 0.49)
    vals[H] = sp.sqrt(1.0 + 0.25)
    rho_printed = printed_in_atoms(printed_fld[0], False).subs(vals)
    rho_derived = derived_atoms[0].subs(vals)
    res.findings.append(
        {
            "id": "F1",
            "equation": "tab:spherical_coords (caption), eq:spheric_3d_sys",
            "status": "printed form refuted; corrected dynamics proved; the law is not claimed "
            "for theta* != 0 and such a target is rejected with a typed error (PitchedTarget in "
            "nh3d-law and nh3d-generated, NH3D_PITCHED_TARGET in the C ABI, exit 2 naming "
            "--target in the CLI)",
            "statement": "For a target with non-zero pitch theta*, the caption's spherical "
            "pitch theta - theta* does not satisfy eq:spheric_3d_sys: the derived dynamics "
            "contain sin and cos of the absolute pitch (theta - theta*) + theta*.",
            "counterexample": {
                "point": pt,
                "rho_dot_derived": float(rho_derived),
                "rho_dot_printed": float(rho_printed),
            },
            "corrected": "eq:spheric_3d_sys holds for any target position and heading "
            "(x*, y*, z*, psi*) with theta* = 0; for theta* != 0 replace theta by "
            "theta + theta* inside every sin/cos (proved above). Theorem 1's guarantees (and "
            "nh3d's certification) are claimed only for targets with theta* = 0 (the vehicle "
            "parks level), so the coordinate maps refuse any other target pitch.",
        }
    )
    return _finish(res)


# --- P2: sigma expansions ------------------------------------------------------


def p2_sigma_expansions(P: m.Printed | None = None, sigma1_fn=m.sigma1, sigma2_fn=m.sigma2) -> Result:
    P = P or m.printed()
    res = Result(
        "P2",
        "Sigma expansions of sin/cos gamma and sin/cos theta",
        ["eq:sigma1_def", "eq:sigma2_def", "eq:sin_gamma_exp", "eq:cos_gamma_exp",
         "eq:sin_psi_exp", "eq:cos_psi_exp"],
        "atom substitution (sin/cos of atan algebraic, gamma = e1 - atan(.), theta = e2 - atan(eta)), "
        "zero remainder modulo the algebraic relations",
        "failed",
    )
    pairs = m.sigma_expansions_printed(P, sigma1_fn, sigma2_fn)
    for label, (lhs, rhs) in pairs.items():
        res.checks.append(_check(label, lhs, rhs))
    return _finish(res)


# --- P3: backstepped dynamics ---------------------------------------------------


def p3_backstepped(P: m.Printed | None = None) -> Result:
    P = P or m.printed()
    res = Result(
        "P3",
        "Backstepped (rho, delta, zeta) dynamics and (e1, e2) error dynamics",
        ["eq:backstepped_sys1", "eq:backstepped_sys2", "eq:v_ctrl"],
        "eq:spheric_3d_sys with v = k1 rho N B substituted (q, r~ free); d/dt e1, e2 by the "
        "chain rule; compared with the printed right-hand sides by atom substitution, zero remainder",
        "failed",
    )
    f = [fi.subs(m.v, P.v) for fi in m.spherical_field_printed()]
    rho_d, delta_d, zeta_d, e1_d, e2_d = m.backstepped_printed(P)
    res.checks.append(_check("eq:backstepped_sys1 rho'", f[0], rho_d))
    res.checks.append(_check("eq:backstepped_sys1 delta'", f[1], delta_d))
    res.checks.append(_check("eq:backstepped_sys1 zeta'", f[3], zeta_d))
    res.checks.append(_check("eq:backstepped_sys2 e1'", m.time_derivative(P.e1, f), e1_d))
    res.checks.append(_check("eq:backstepped_sys2 e2'", m.time_derivative(P.e2, f), e2_d))
    return _finish(res)


# --- P4: the main identity -------------------------------------------------------


def closed_loop_field(P: m.Printed):
    return [
        fi.subs({m.v: P.v, m.q: P.q, m.r_tilde: P.r_tilde})
        for fi in m.spherical_field_printed()
    ]


def p4_main_identity(P: m.Printed | None = None) -> Result:
    P = P or m.printed()
    res = Result(
        "P4",
        "dV/dt along the closed loop equals eq:Vdo identically (Theorem 1)",
        ["eq:V_def", "eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl", "eq:Vdo"],
        "grad V . f(Theta, u(Theta)) + W(Theta) written in atoms and reduced to the zero polynomial",
        "failed",
    )
    Vdot = m.time_derivative(P.V, closed_loop_field(P))
    res.checks.append(_check("dV/dt = -W (eq:Vdo)", Vdot, -P.W))
    res.proved = {"V": P.V, "W": P.W, "e1": P.e1, "e2": P.e2}
    return _finish(res)


# --- P5: the decay bound ----------------------------------------------------------


def nonnegative_certificate(expr) -> str | None:
    """A certificate that `expr` >= 0 for all positive gains and |zeta| < pi/2, or None.

    With cos(zeta) = 1/(1+t), t >= 0, and sin(zeta)^2 = 1 - cos(zeta)^2 (only
    even powers of sin(zeta) are accepted), `expr` must become num/den with
    num and den polynomials in (t, k1..k5) whose coefficients are all >= 0 and
    den != 0: a sum of products of non-negative factors over a positive one.
    Returns the factored num/den, or None when `expr` is not of that form
    (which is not a proof that it can be negative).
    """
    t = sp.Symbol("t", nonnegative=True)
    S = sp.Symbol("S_zeta", real=True)
    e = sp.sympify(expr).xreplace({sp.cos(m.zeta): 1 / (1 + t), sp.sin(m.zeta): S})
    e = sp.expand(e)
    if e.has(S):
        ps = sp.Poly(e, S)
        if any(mon[0] % 2 for mon, _ in ps.terms()):
            return None
        e = e.subs(S**2, 1 - 1 / (1 + t) ** 2)
    num, den = sp.fraction(sp.together(sp.expand(e)))
    allowed = {t, *m.GAINS}
    if not (num.free_symbols | den.free_symbols) <= allowed:
        return None
    pn = sp.Poly(sp.expand(num), t, *m.GAINS)
    pd = sp.Poly(sp.expand(den), t, *m.GAINS)
    if pd.is_zero:
        return None
    if all(c >= 0 for c in pn.coeffs()) and all(c >= 0 for c in pd.coeffs()):
        return f"({sp.factor(num)})/({sp.factor(den)})"
    # An overall sign may sit in the denominator.
    if all(c <= 0 for c in pn.coeffs()) and all(c <= 0 for c in pd.coeffs()):
        return f"({sp.factor(-num)})/({sp.factor(-den)})"
    return None


#: c of eq:Vdot_bound: the minimum of these (the paper's list).
C_CANDIDATES = (m.k1, m.k1 * m.k2, m.k1 * m.k3, m.k4, m.k5)


def p5_bound(
    W: sp.Expr | None = None,
    V: sp.Expr | None = None,
    lower: sp.Expr = sp.S.One,
    c_candidates=C_CANDIDATES,
) -> Result:
    """1/cos(zeta) + k3 sin^2(zeta) >= lower on |zeta| < pi/2 (lower = 1 in the
    paper), and W - 2cV >= 0 for c = min(c_candidates), hence dV/dt = -W <= -2cV.

    W and V are the expressions P4 proved dV/dt = -W for (`run_obligations`
    passes P4's); `lower`, `c_candidates` and a W other than P4's are
    parameters only for the negative tests."""
    P = m.printed()
    W = P.W if W is None else W
    V = P.V if V is None else V
    res = Result(
        "P5",
        "1/cos(zeta) + k3 sin^2(zeta) >= 1 on |zeta| < pi/2, hence dV/dt <= -2cV",
        ["eq:Vdo", "eq:Vdot_bound"],
        "W and V taken from P4; with tan(zeta) = T, gamma = E1 - atan(k2 delta cos zeta), "
        "theta = E2 - atan(eta), both are diagonal quadratic forms in (rho, delta, T, E1, E2), "
        "checked exactly; each coefficient of W - 2cV is >= its value at c = one of "
        "{k1, k1 k2, k1 k3, k4, k5} >= c = their minimum (V's coefficients are >= 0), and that "
        "value is certified >= 0 as a ratio of polynomials in (t, k1..k5) with non-negative "
        "coefficients, cos(zeta) = 1/(1+t), t >= 0",
        "failed",
    )
    t = sp.Symbol("t", nonnegative=True)
    k3 = m.k3
    czv = 1 / (1 + t)  # cos(zeta) in (0, 1]  <=>  t >= 0
    szv2 = 1 - czv**2
    diff = sp.together(1 / czv + k3 * szv2 - lower)
    num, den = sp.fraction(diff)
    nonneg = all(c >= 0 for c in sp.Poly(sp.expand(num), t, k3).coeffs()) and all(
        c >= 0 for c in sp.Poly(sp.expand(den), t, k3).coeffs()
    )
    res.checks.append(
        {
            "what": f"1/cos(zeta) + k3 sin^2(zeta) - {lower} = ({sp.factor(num)})/({sp.factor(den)}) >= 0",
            "status": "proved" if nonneg else "failed",
        }
    )

    # W and V as quadratic forms in the squares of V_def.
    T, E1, E2 = sp.symbols("T E1 E2", real=True)
    squares = (m.rho, m.delta, T, E1, E2)
    names = ("rho^2", "delta^2", "tan^2(zeta)", "e1^2", "e2^2")
    to_sq = {
        m.gamma: E1 - sp.atan(m.k2 * m.delta * sp.cos(m.zeta)),  # eq:e1_def
        m.theta: E2 - sp.atan(P.eta),  # eq:e2_def
    }

    def diagonal(expr, label):
        e = sp.expand(sp.sympify(expr).xreplace(to_sq).xreplace({sp.tan(m.zeta): T}))
        if e.has(m.gamma, m.theta, sp.atan, sp.tan):
            return None, f"{label} is not a function of (rho, delta, tan zeta, e1, e2) alone"
        coeffs = [sp.Integer(0)] * 5
        for mon, cf in sp.Poly(e, *squares).terms():
            if sum(mon) != 2 or max(mon) != 2:
                return None, f"{label} has a term that is not a square: monomial {mon}"
            coeffs[mon.index(2)] = cf
        return coeffs, None

    w_coef, w_err = diagonal(W, "W")
    v_coef, v_err = diagonal(V, "V")
    if w_err or v_err:
        res.checks.append({"what": w_err or v_err, "status": "failed"})
        return _finish(res)
    for name, wj, vj in zip(names, w_coef, v_coef, strict=True):
        v_cert = nonnegative_certificate(vj) if vj != 0 else None
        cert, via = None, None
        for cand in c_candidates:
            cert = nonnegative_certificate(sp.expand(wj - 2 * cand * vj))
            if cert is not None:
                via = cand
                break
        ok = v_cert is not None and cert is not None
        res.checks.append(
            {
                "what": f"coefficient of {name} in W - 2cV: {wj} - 2 c ({vj}); "
                + (
                    f"V's coefficient {vj} >= 0, c <= {via}, and {wj} - 2 ({via}) ({vj}) = {cert} >= 0"
                    if ok
                    else ("V's coefficient is not certified >= 0" if v_cert is None
                          else "no c candidate makes it certifiably >= 0")
                ),
                "status": "proved" if ok else "failed",
            }
        )
    return _finish(res)


# --- P6: rewritten forms evaluated by the shipped code -------------------------


def p6_rewrites(forms: fast_forms.FastLaw | None = None, P: m.Printed | None = None) -> Result:
    P = P or m.printed()
    forms = forms or fast_forms.fast_law()
    res = Result(
        "P6",
        "Every rewritten form the shipped code evaluates equals the printed form",
        ["eq:sigma1_def", "eq:sigma2_def", "eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl",
         "eq:omega_actual", "tab:spherical_coords"],
        "sinc forms of sigma1/sigma2 by sum-to-product (generic a, b); the trig-eliminated law "
        "(half-angle sin/cos of e1/2, e2/2; sin/cos of atan algebraic) equal to the printed law by "
        "atom substitution; zeta = atan2(dz, h) equal to asin(dz/rho) for h > 0; limits at a = 0",
        "failed",
    )
    a, b = sp.symbols("a b", real=True)
    u = sp.Symbol("u", real=True)  # a = 2u
    for name, stable, paper in (
        ("sigma1 = sinc(a/2) cos(a/2 - b)", fast_forms.sigma1_stable(a, b), m.sigma1(a, b)),
        ("sigma2 = -sinc(a/2) sin(b - a/2)", fast_forms.sigma2_stable(a, b), m.sigma2(a, b)),
    ):
        d = (stable - paper).subs(a, 2 * u).replace(atoms.sinc, lambda x: sp.sin(x) / x)
        d = sp.expand_trig(sp.expand(d))
        ok = sp.simplify(sp.trigsimp(sp.together(d))) == 0
        res.checks.append({"what": name, "status": "proved" if ok else "failed"})
    lim1 = sp.limit(m.sigma1(a, b), a, 0)
    lim2 = sp.limit(m.sigma2(a, b), a, 0)
    st1 = fast_forms.sigma1_stable(a, b).subs(a, 0).replace(atoms.sinc, lambda x: sp.Integer(1))
    st2 = fast_forms.sigma2_stable(a, b).subs(a, 0).replace(atoms.sinc, lambda x: sp.Integer(1))
    res.checks.append(
        {
            "what": "continuous extension at a = 0: sigma1(0,b) = cos b, sigma2(0,b) = -sin b, "
            "and the sinc forms (sinc(0) = 1) take these values",
            "status": "proved"
            if (sp.simplify(lim1 - sp.cos(b)) == 0 and sp.simplify(lim2 + sp.sin(b)) == 0
                and sp.simplify(st1 - sp.cos(b)) == 0 and sp.simplify(st2 + sp.sin(b)) == 0)
            else "failed",
        }
    )
    for name, fast, paper in (
        ("v (eq:v_ctrl)", forms.v, P.v),
        ("q (eq:pitch_ctrl)", forms.q, P.q),
        ("r~ (eq:yaw_ctrl)", forms.r_tilde, P.r_tilde),
        ("r = r~ cos(theta) (eq:omega_actual)", forms.r, P.r_tilde * sp.cos(m.theta)),
    ):
        res.checks.append(_check(f"trig-eliminated {name}", fast, paper))
    # zeta = asin(dz/rho) computed as atan2(dz, h), h = sqrt(dx^2 + dy^2) > 0.
    dz = sp.Symbol("dz", real=True)
    h = sp.Symbol("h", positive=True)
    rho_c = sp.sqrt(h**2 + dz**2)
    lhs = sp.atan2(dz, h)  # sympy evaluates this to atan(dz/h) since h > 0
    ok = isinstance(lhs, sp.atan) and sp.simplify(sp.sin(lhs) - dz / rho_c) == 0
    res.checks.append(
        {
            "what": "zeta: atan2(dz, h) = asin(dz/rho) for h > 0 (both in (-pi/2, pi/2), equal sines)",
            "status": "proved" if ok else "failed",
        }
    )
    return _finish(res)


# --- P7: v / rho cancels ---------------------------------------------------------


def p7_no_inverse_rho(field_exprs=None) -> Result:
    res = Result(
        "P7",
        "The closed-loop vector field is free of 1/rho (v/rho cancels)",
        ["eq:spheric_3d_sys", "eq:v_ctrl"],
        "every component of the closed-loop field, brought to one fraction, has a denominator "
        "free of rho, so the field is smooth at rho = 0",
        "failed",
    )
    P = m.printed()
    fld = field_exprs if field_exprs is not None else closed_loop_field(P)
    for n, fi in zip(["rho", "delta", "gamma", "zeta", "theta"], fld, strict=True):
        den = sp.denom(sp.together(fi))
        ok = not den.has(m.rho)
        res.checks.append({"what": f"{n}' denominator free of rho", "status": "proved" if ok else "failed"})
    return _finish(res)


# --- C1..C3: the independent CasADi transcription, as gating obligations ------------


def _order(x: float) -> float:
    """10^ceil(log10 x): an order-of-magnitude bound, stable across libm versions
    (so that the committed certificate does not depend on the last bits)."""
    import math

    if not math.isfinite(x):
        return x
    return 10.0 ** math.ceil(math.log10(x)) if x > 0 else 0.0


def _fmt_point(point) -> str:
    from .casadi_check import GAIN_NAMES, STATE_NAMES

    return "(" + ", ".join(f"{n}={v!r}" for n, v in zip(STATE_NAMES + GAIN_NAMES, point, strict=True)) + ")"


def cross_check_results(cas: dict) -> list[Result]:
    """The CasADi cross-check (`casadi_check.run`) as three obligations, each with
    its own status and the exact set of points it covers:

    C1  the sympy law (the trig-eliminated form the IR is printed from) equals
        CasADi's independent transcription of the printed law, at every point;
    C2  dV/dt + W, float64, relative to the rounding scale, at every point;
    C3  dV/dt + W relative to W, in MP_DPS digits, at the near-barrier points.
    """
    from . import casadi_check as cc

    n = cas["points"]
    out = []
    law = cas["law_comparison"]
    c1 = Result(
        "C1",
        "The sympy law, V and W equal the independent CasADi transcription of the printed ones",
        ["eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl", "eq:V_def", "eq:Vdo"],
        f"both evaluated in float64 at all {n} seeded points of D (seed {cas['seed']}, every kind: "
        "generic, |zeta| within 1e-6 of pi/2, e1/e2 down to 1e-12, both); per point "
        "||u_sympy - u_CasADi||_inf / ||u_CasADi||_inf for the law u = (v, q, r~), and the "
        "relative difference of V and of W. This is what catches a change to one transcription "
        "that keeps dV/dt = -W true (P1..P8 prove the sympy law, V and W against each other)",
        "failed",
    )
    if law is None:
        c1.checks.append({"what": "no reference law was compared", "status": "failed"})
    else:
        ok = law["passed"]
        what = (
            f"max relative difference <= {_order(law['max_rel_diff']):.0e} "
            f"(tolerance {law['tolerance']:.0e})"
            if ok
            else f"max relative difference {law['max_rel_diff']:.6e} > tolerance "
            f"{law['tolerance']:.0e}: output {law['worst_output']} at {_fmt_point(law['worst_point'])}: "
            f"sympy {law['worst_reference']!r}, CasADi {law['worst_casadi']!r}"
        )
        c1.checks.append({"what": what, "status": "proved" if ok else "failed"})
    out.append(_finish(c1))

    c2 = Result(
        "C2",
        "dV/dt + W = 0 in float64 against a rounding-error scale (CasADi AD)",
        ["eq:V_def", "eq:spheric_3d_sys", "eq:Vdo"],
        f"dV/dt by CasADi's algorithmic differentiation along eq:spheric_3d_sys under the CasADi "
        f"law, at all {n} points; |dV/dt + W| / scale <= {cas['tolerance']:.0e}, scale = the "
        "term sums plus the first-order rounding sensitivity (casadi_check module doc). It can "
        "detect a residual of size W only where tolerance * scale < W: at "
        f"{cas['points_resolving_W']} of the {n} points (per kind: "
        + ", ".join(f"{k} {v['points_resolving_W']}/{v['points']}" for k, v in cas["per_kind"].items())
        + "); the near-barrier points are C3's",
        "failed",
    )
    ok2 = cas["passed"]
    c2.checks.append(
        {
            "what": (
                f"worst |dV/dt + W| / scale <= {_order(cas['worst_relative_residual']):.0e}"
                if ok2
                else f"worst |dV/dt + W| / scale {cas['worst_relative_residual']:.6e} > "
                f"{cas['tolerance']:.0e} at {_fmt_point(cas['worst_point'])}"
                + ("" if cas["all_finite"] else " (non-finite values)")
            ),
            "status": "proved" if ok2 else "failed",
        }
    )
    out.append(_finish(c2))

    mp = cas["near_barrier_mp"]
    c3 = Result(
        "C3",
        "dV/dt + W = 0 relative to W near the barrier, in higher precision",
        ["eq:V_def", "eq:spheric_3d_sys", "eq:Vdo", "eq:domainD"],
        "CasADi's own SX graph of dV/dt (AD) and W, evaluated instruction by instruction in mpmath "
        f"at {cc.MP_DPS} digits (casadi_mp), at every near-barrier point of the sample "
        + (f"({mp['points']} points with pi/2 - |zeta| in [1e-9, 1e-6], kinds near_barrier and "
           "near_barrier_tiny_e)" if mp else "(not run)")
        + f"; |dV/dt + W| / W <= {cc.MP_TOLERANCE:.0e}, with the a-priori bound of the evaluation "
        "error (instructions x 10^-digits + sinc truncation) x scale / W required below tolerance / 1000",
        "failed",
    )
    if mp is None:
        c3.checks.append({"what": "the near-barrier check was not run", "status": "failed"})
    else:
        if not mp["a_priori_bound_ok"]:
            c3.checks.append(
                {
                    "what": f"a-priori evaluation error bound {mp['a_priori_bound']:.3e} exceeds "
                    f"{mp['tolerance'] / 1000:.0e}: more digits needed",
                    "status": "failed",
                }
            )
        ok3 = mp["worst_rel_to_W"] <= mp["tolerance"]
        c3.checks.append(
            {
                "what": (
                    f"worst |dV/dt + W| / W <= {_order(mp['worst_rel_to_W']):.0e} "
                    f"(a-priori evaluation error <= {_order(mp['a_priori_bound']):.0e})"
                    if ok3
                    else f"worst |dV/dt + W| / W = {mp['worst_rel_to_W']:.6e} > {mp['tolerance']:.0e} "
                    f"at {_fmt_point(mp['worst_point'])}"
                ),
                "status": "proved" if (ok3 and mp["points"] > 0) else "failed",
            }
        )
    out.append(_finish(c3))
    return out


# --- P8: the IR equals the expressions it was made from ----------------------


def rebuild_env(fn: dict, inputs: dict) -> dict:
    """Evaluate an IR function's bindings symbolically: name -> sympy expression."""
    env = dict(inputs)
    for name, e in fn["body"]:
        if name in env:
            raise IrError(f"{fn['name']}: name {name} bound twice")
        env[name] = from_ir(e, env)
    return env


def rebuild(fn: dict, inputs: dict) -> dict:
    """Evaluate an IR function symbolically: output name -> sympy expression."""
    env = rebuild_env(fn, inputs)
    return {name: from_ir(e, env) for name, e in fn["results"]}


def infix(e) -> str:
    """An IR expression as a one-line formula (for the certificate)."""
    if isinstance(e, str):
        return e
    op, *a = e
    if op == "num":
        return a[0] if "/" not in a[0] and not a[0].startswith("-") else f"({a[0]})"
    if op == "powi":
        return f"{infix(a[0])}^{a[1]}"
    if op in ("add", "mul"):
        return "(" + (" + " if op == "add" else "*").join(infix(x) for x in a) + ")"
    if op == "neg":
        return f"-{infix(a[0])}"
    if op == "div":
        return f"({infix(a[0])}/{infix(a[1])})"
    return f"{op}({', '.join(infix(x) for x in a)})"


def check_merges(fn: dict, by_name: dict, inputs: dict) -> list[dict]:
    """P8 detail of a fused function: re-prove each recorded merge from the IR
    text (the replaced subexpression rebuilt in its part, the binding that
    replaces it rebuilt in the fused function)."""
    checks = []
    try:
        fused_env = rebuild_env(fn, inputs)
    except (IrError, KeyError, TypeError, ValueError) as err:
        return [{"what": f"{fn['name']}: merges: {err}", "status": "failed"}]
    fused_body = dict(fn["body"])
    for mg in fn.get("merges", []):
        what = (
            f"{fn['name']}: {mg['part']}'s {infix(mg['replaced'])}"
            + (f" ({mg['binding']})" if mg.get("binding") else "")
            + f" computed as {mg['by']} = {infix(fused_body.get(mg['by'], '?'))}"
        )
        try:
            part_env = rebuild_env(by_name[mg["part"]], inputs)
            kept_ir, replaced_ir = fused_body[mg["by"]], mg["replaced"]
            if kept_ir[0] in MERGE_CALLS and replaced_ir[0] in MERGE_CALLS:
                kept, replaced = from_ir(kept_ir[1], fused_env), from_ir(replaced_ir[1], part_env)
            else:
                kept, replaced = fused_env[mg["by"]], from_ir(replaced_ir, part_env)
            ok, how = prove_merge(kept_ir[0], kept, replaced_ir[0], replaced)
            ok = ok and how == mg["proof"]
        except (IrError, KeyError, TypeError, ValueError) as err:
            ok, how = False, str(err)
        checks.append({"what": f"{what} ({how})", "status": "proved" if ok else "failed"})
    return checks


def p8_ir_matches(ir_text: str, specs: list[FunctionSpec] | None = None) -> Result:
    specs = specs if specs is not None else function_specs()
    res = Result(
        "P8",
        "The IR, parsed back from its JSON text, equals the proved expressions",
        ["(all of the above)"],
        "each IR function is parsed from the emitted JSON text and rebuilt by substituting its "
        "bindings; the rebuilt outputs must equal the source expressions exactly (sympy structural "
        "equality after canonicalisation, else the exact atom reduction); any difference fails. "
        "In a fused function every recorded merge (a subexpression of a later part, rebuilt in "
        "that part, computed instead by a binding of the fused function) is re-proved first: a "
        "library call must be the same call of an argument proved equal, an algebraic "
        "subexpression must have a value proved equal",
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
        if spec.fuse:
            res.checks += check_merges(fn, by_name, inputs)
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
