"""The paper's model and law as sympy expressions.

Everything here is either *derived* (the spherical dynamics, by differentiating
the coordinate map of Table tab:spherical_coords along the Cartesian flow
eq:cart_3d_sys) or typed *exactly as printed* in the paper
(`../shared/paper/spherical-3d-nonholonomic.tex`), with the equation label next
to it. The proof obligations in `obligations.py` check the printed statements
against each other and against the derived ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

# --- symbols -----------------------------------------------------------------

# Spherical state Theta = (rho, delta, gamma, zeta, theta) (eq. after eq:domainD).
rho = sp.Symbol("rho", positive=True)
delta, gamma, zeta, theta = sp.symbols("delta gamma zeta theta", real=True)
STATE = (rho, delta, gamma, zeta, theta)

# Gains k1..k5 > 0, free symbols everywhere (Theorem thm:GES_main).
k1, k2, k3, k4, k5 = sp.symbols("k1:6", positive=True)
GAINS = (k1, k2, k3, k4, k5)

# Inputs: surge v, pitch rate q, modified yaw rate r~ (eq:omega_actual).
v, q, r_tilde = sp.symbols("v q r_tilde", real=True)
INPUTS = (v, q, r_tilde)

# Cartesian state and a general target (caption of tab:spherical_coords).
x, y, z, psi, theta_c = sp.symbols("x y z psi theta_c", real=True)
xs, ys, zs, psis, thetas = sp.symbols("xs ys zs psis thetas", real=True)
CART = (x, y, z, psi, theta_c)
TARGET = (xs, ys, zs, psis, thetas)

S, C = sp.sin, sp.cos


# --- Cartesian model, eq:cart_3d_sys with eq:omega_actual ------------------------


def cartesian_field() -> tuple[sp.Expr, ...]:
    """eq:cart_3d_sys with r = r~ cos(theta) (eq:omega_actual), so psi' = r~."""
    r = r_tilde * C(theta_c)  # eq:omega_actual
    return (
        v * C(psi) * C(theta_c),  # eq:x_dot
        v * S(psi) * C(theta_c),  # eq:y_dot
        v * S(theta_c),
        r / C(theta_c),  # eq:theta_dot (the psi equation)
        q,
    )


# --- coordinate map, Table tab:spherical_coords (general target) ------------


def spherical_map() -> tuple[sp.Expr, ...]:
    """Cartesian -> spherical for a general target, as in the caption of
    tab:spherical_coords: rho, delta, gamma, zeta and theta - theta*."""
    dx, dy, dz = x - xs, y - ys, z - zs
    rho_c = sp.sqrt(dx**2 + dy**2 + dz**2)
    delta_c = sp.atan2(ys - y, xs - x) - psis
    gamma_c = delta_c - psi + psis
    zeta_c = sp.asin(dz / rho_c)
    return (rho_c, delta_c, gamma_c, zeta_c, theta_c - thetas)


def inverse_map() -> tuple[sp.Expr, ...]:
    """Spherical -> Cartesian, the inverse of `spherical_map` on D."""
    phi = delta + psis  # = atan2(y* - y, x* - x)
    h = rho * C(zeta)  # horizontal range
    return (
        xs - h * C(phi),
        ys - h * S(phi),
        zs + rho * S(zeta),
        delta - gamma + psis,
        theta + thetas,
    )


# --- the paper's printed spherical dynamics, eq:spheric_3d_sys ----------------


def spherical_field_printed(th=theta) -> tuple[sp.Expr, ...]:
    """eq:spheric_3d_sys as printed (eq:sph_rho .. eq:sph_psi)."""
    return (
        v * (S(th) * S(zeta) - C(th) * C(zeta) * C(gamma)),  # eq:sph_rho
        v * C(th) / (rho * C(zeta)) * S(gamma),  # eq:sph_delta
        v * C(th) / (rho * C(zeta)) * S(gamma) - r_tilde,  # eq:sph_gamma
        v / rho * (C(th) * S(zeta) * C(gamma) + S(th) * C(zeta)),  # eq:sph_phi
        q,  # eq:sph_psi
    )


# --- backstepping quantities, exactly as printed ------------------------------


def sigma1(a, b):
    """eq:sigma1_def."""
    return (S(a - b) + S(b)) / a


def sigma2(a, b):
    """eq:sigma2_def."""
    return (C(b) - C(a - b)) / a


@dataclass(frozen=True)
class Blocks:
    """The building blocks the law is written in. `printed()` fills them with
    the paper's definitions; `fast_forms.fast_law()` with trig-eliminated,
    numerically stable equivalents (proved equal in P6)."""

    sz: sp.Expr
    cz: sp.Expr
    tz: sp.Expr
    sin2z: sp.Expr
    sg: sp.Expr
    cg: sp.Expr
    st: sp.Expr
    ct: sp.Expr
    N: sp.Expr
    B: sp.Expr
    Cc: sp.Expr
    e1: sp.Expr
    e2: sp.Expr
    s1g: sp.Expr  # sigma1(e1, gamma)
    s2g: sp.Expr  # sigma2(e1, gamma)
    s1t: sp.Expr  # sigma1(e2, theta)
    s2t: sp.Expr  # sigma2(e2, theta)


def law_from_blocks(b: Blocks, *, q_sign_flip: int | None = None):
    """eq:v_ctrl, eq:pitch_ctrl and eq:yaw_ctrl, transcribed term by term."""
    N, B, e1, e2 = b.N, b.B, b.e1, b.e2
    v_law = k1 * rho * N * B  # eq:v_ctrl
    q_terms = [  # eq:pitch_ctrl, term by term
        -k5 * e2,
        k1 * k2 * delta**2 * b.s2t * B,
        k1
        / (N**2 * B)
        * (
            k2**2 * delta * b.ct * b.cz * b.sg * (k3 * b.sz + b.tz)
            - (b.ct * b.sz * b.cg + b.st * b.cz) * b.Cc
        ),
        -k1 * rho**2 * B * (b.sz * b.s1t * N - b.cz * b.s2t),
        -k1 * b.tz * B / b.cz**2 * (b.sz * b.s2t + b.cz * b.s1t * N),
    ]
    if q_sign_flip is not None:
        q_terms[q_sign_flip] = -q_terms[q_sign_flip]
    q_law = sp.Add(*q_terms)
    r_law = (  # eq:yaw_ctrl
        k4 * e1
        + k1 * N * B / b.cz * b.ct * b.sg
        + k1 * k2 * B / N * (b.ct * b.sg - delta * (b.ct * b.sz**2 * b.cg + b.st * b.sin2z / 2))
        - k1 * rho**2 * b.cz * N * (b.s2g + e2 * b.s2g * b.s2t * B)
        + k1 * delta * b.s1g * N / b.cz * (1 + e2 * b.s2t * B)
        + k1 * b.tz * N / b.cz**2 * b.sz * (b.s2g + e2 * b.s2g * b.s2t * B)
    )
    return v_law, q_law, r_law


@dataclass(frozen=True)
class Printed:
    """The printed definitions and law, as functions of Theta and the gains."""

    N: sp.Expr
    eta: sp.Expr
    B: sp.Expr
    Cc: sp.Expr
    e1: sp.Expr
    e2: sp.Expr
    V: sp.Expr
    W: sp.Expr
    v: sp.Expr
    q: sp.Expr
    r_tilde: sp.Expr


def printed(
    *,
    q_sign_flip: int | None = None,
    c_tan_exponent: int = 2,
    sigma1_fn=sigma1,
    sigma2_fn=sigma2,
) -> Printed:
    """The paper's formulas as printed.

    The keyword arguments exist only for the negative tests: they inject a
    deliberate error (a sign flipped in term `q_sign_flip` of eq:pitch_ctrl, a
    wrong exponent in C, a wrong sigma2) that the obligations must catch.
    """
    N = sp.sqrt(1 + k2**2 * delta**2 * C(zeta) ** 2)  # eq:N_def
    eta = (k3 * S(zeta) + sp.tan(zeta)) / N  # eq:eta_def
    B = sp.sqrt(1 + eta**2)  # eq:B_def
    Cc = (  # C(delta, zeta), printed after eq:B_def
        1
        + k3 * C(zeta)
        + sp.tan(zeta) ** c_tan_exponent
        + k2**2 * delta**2 * (2 + k3 * C(zeta) - C(zeta) ** 2)
    )
    e1 = gamma + sp.atan(k2 * delta * C(zeta))  # eq:e1_def
    e2 = theta + sp.atan(eta)  # eq:e2_def
    V = sp.Rational(1, 2) * (rho**2 + delta**2 + sp.tan(zeta) ** 2 + e1**2 + e2**2)  # eq:V_def
    W = (  # minus the right-hand side of eq:Vdo
        k1 * rho**2 * (1 / C(zeta) + k3 * S(zeta) ** 2)
        + k1 * k2 * delta**2
        + k1 * k3 * sp.tan(zeta) ** 2
        + k4 * e1**2
        + k5 * e2**2
    )
    blocks = Blocks(
        sz=S(zeta), cz=C(zeta), tz=sp.tan(zeta), sin2z=S(2 * zeta),
        sg=S(gamma), cg=C(gamma), st=S(theta), ct=C(theta),
        N=N, B=B, Cc=Cc, e1=e1, e2=e2,
        s1g=sigma1_fn(e1, gamma), s2g=sigma2_fn(e1, gamma),
        s1t=sigma1_fn(e2, theta), s2t=sigma2_fn(e2, theta),
    )
    v_law, q_law, r_law = law_from_blocks(blocks, q_sign_flip=q_sign_flip)
    return Printed(N, eta, B, Cc, e1, e2, V, W, v_law, q_law, r_law)


def backstepped_printed(P: Printed):
    """eq:backstepped_sys1 (rho, delta, zeta) and eq:backstepped_sys2 (e1, e2),
    as printed, with r~ and q left free."""
    N, B, e1, e2 = P.N, P.B, P.e1, P.e2
    s1g, s2g = sigma1(e1, gamma), sigma2(e1, gamma)
    s1t, s2t = sigma1(e2, theta), sigma2(e2, theta)
    rho_dot = (
        -k1 * rho * (1 / C(zeta) + k3 * S(zeta) ** 2)
        + k1 * rho * B * (S(zeta) * s1t * N - C(zeta) * s2t) * e2
        - k1 * rho * C(zeta) * N * (s2g + e2 * s2g * s2t * B) * e1
    )
    delta_dot = (
        -k1 * k2 * delta
        - (k1 * k2 * delta * s2t * B) * e2
        + k1 * s1g * N / C(zeta) * (1 + e2 * s2t * B) * e1
    )
    zeta_dot = (
        -k1 * k3 * sp.tan(zeta) * C(zeta) ** 2
        + k1 * B * (S(zeta) * s2t + C(zeta) * s1t * N) * e2
        + k1 * N * S(zeta) * (s2g + e2 * s2g * s2t * B) * e1
    )
    e1_dot = (
        -r_tilde
        + k1 * N * B / C(zeta) * C(theta) * S(gamma)
        + k1
        * k2
        * B
        / N
        * (
            C(theta) * S(gamma)
            - delta * (C(theta) * S(zeta) ** 2 * C(gamma) + S(theta) * S(2 * zeta) / 2)
        )
    )
    e2_dot = q - k1 / (N**2 * B) * (
        k2**2 * delta * C(theta) * C(zeta) * S(gamma) * (k3 * S(zeta) + sp.tan(zeta))
        - (C(theta) * S(zeta) * C(gamma) + S(theta) * C(zeta)) * P.Cc
    )
    return rho_dot, delta_dot, zeta_dot, e1_dot, e2_dot


def sigma_expansions_printed(P: Printed, sigma1_fn=sigma1, sigma2_fn=sigma2):
    """eq:sin_gamma_exp .. eq:cos_psi_exp as (lhs, rhs) pairs (the sigma
    arguments exist for the negative tests)."""
    sigma1, sigma2 = sigma1_fn, sigma2_fn  # noqa: F811 - shadow on purpose
    e1, e2, eta = P.e1, P.e2, P.eta
    den_n = sp.sqrt(1 + k2**2 * delta**2 * C(zeta) ** 2)
    den_b = sp.sqrt(1 + eta**2)
    return {
        "eq:sin_gamma_exp": (S(gamma), -k2 * delta * C(zeta) / den_n + e1 * sigma1(e1, gamma)),
        "eq:cos_gamma_exp": (C(gamma), 1 / den_n + e1 * sigma2(e1, gamma)),
        "eq:sin_psi_exp": (S(theta), -eta / den_b + e2 * sigma1(e2, theta)),
        "eq:cos_psi_exp": (C(theta), 1 / den_b + e2 * sigma2(e2, theta)),
    }


def time_derivative(expr: sp.Expr, field) -> sp.Expr:
    """d/dt expr(Theta) along a spherical vector field (chain rule)."""
    return sp.Add(*[sp.diff(expr, s) * f for s, f in zip(STATE, field, strict=True)])
