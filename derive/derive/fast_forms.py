"""The forms the shipped code evaluates in place of the printed ones.

Two rewrites, both proved equal to the paper's formulas in P6:

* sigma1, sigma2 (eq:sigma1_def, eq:sigma2_def) are 0/0 at a = 0. By
  sum-to-product, sigma1(a, b) = sinc(a/2) cos(a/2 - b) and
  sigma2(a, b) = -sinc(a/2) sin(b - a/2), with sinc(x) = sin(x)/x, sinc(0) = 1:
  no cancellation, exact at a = 0.
* Trig calls are eliminated algebraically. With u1 = e1/2 and A1 = atan(w),
  w = k2 delta cos(zeta), we have gamma = 2 u1 - A1, sin(A1) = w/N and
  cos(A1) = 1/N, so one sin and one cos of u1 give sin(gamma), cos(gamma),
  sigma1(e1, gamma) and sigma2(e1, gamma); the same with u2 = e2/2,
  A2 = atan(eta), sin(A2) = eta/B, cos(A2) = 1/B for theta. tan(zeta) =
  sin/cos and sin(2 zeta) = 2 sin cos. The law then needs 8 transcendental
  calls (sin, cos of zeta, u1, u2 and two atan) instead of about 17.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import model as m
from .atoms import sinc


def sigma1_stable(a, b):
    """eq:sigma1_def as sinc(a/2) cos(a/2 - b)."""
    return sinc(a / 2) * sp.cos(a / 2 - b)


def sigma2_stable(a, b):
    """eq:sigma2_def as -sinc(a/2) sin(b - a/2)."""
    return -sinc(a / 2) * sp.sin(b - a / 2)


@dataclass(frozen=True)
class FastLaw:
    v: sp.Expr
    q: sp.Expr
    r_tilde: sp.Expr
    r: sp.Expr


def half_angle_blocks(angle, atan_arg, root, e):
    """sin/cos of `angle` and sigma1/sigma2(e, angle), where e = angle + atan(atan_arg)
    and root = sqrt(1 + atan_arg^2), from one sin and one cos of e/2."""
    u = e / 2
    su, cu = sp.sin(u), sp.cos(u)
    sc = sinc(u)
    s_angle = (2 * su * cu - (cu**2 - su**2) * atan_arg) / root  # sin(2u - A)
    c_angle = ((cu**2 - su**2) + 2 * su * cu * atan_arg) / root  # cos(2u - A)
    sig1 = sc * (cu + atan_arg * su) / root  # sinc(u) cos(A - u)
    sig2 = sc * (atan_arg * cu - su) / root  # sinc(u) sin(A - u)
    return s_angle, c_angle, sig1, sig2


def fast_law(*, sinc_half: bool = True) -> FastLaw:
    """The trig-eliminated, stable law. `sinc_half=False` is a deliberately
    wrong rewrite (sinc(e) instead of sinc(e/2)) for the negative test of P6."""
    k2, k3 = m.k2, m.k3
    sz, cz = sp.sin(m.zeta), sp.cos(m.zeta)
    tz = sz / cz
    w = k2 * m.delta * cz
    N = sp.sqrt(1 + w**2)  # eq:N_def
    eta = (k3 * sz + tz) / N  # eq:eta_def
    B = sp.sqrt(1 + eta**2)  # eq:B_def
    e1 = m.gamma + sp.atan(w)  # eq:e1_def
    e2 = m.theta + sp.atan(eta)  # eq:e2_def
    sg, cg, s1g, s2g = half_angle_blocks(m.gamma, w, N, e1)
    st, ct, s1t, s2t = half_angle_blocks(m.theta, eta, B, e2)
    if not sinc_half:
        s1g = s1g.replace(sinc, lambda x: sinc(2 * x))
    Cc = 1 + k3 * cz + tz**2 + k2**2 * m.delta**2 * (2 + k3 * cz - cz**2)
    blocks = m.Blocks(
        sz=sz, cz=cz, tz=tz, sin2z=2 * sz * cz, sg=sg, cg=cg, st=st, ct=ct,
        N=N, B=B, Cc=Cc, e1=e1, e2=e2, s1g=s1g, s2g=s2g, s1t=s1t, s2t=s2t,
    )
    v, q, r_tilde = m.law_from_blocks(blocks)
    return FastLaw(v, q, r_tilde, r_tilde * ct)
