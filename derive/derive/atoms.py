"""Exact identity checking by replacing transcendentals with algebraic atoms.

An expression in Theta = (rho, delta, gamma, zeta, theta), the gains and the
inputs is rewritten *exactly* as a rational function of the atoms

    sz, cz          sin(zeta), cos(zeta)
    N, B            eq:N_def, eq:B_def (positive square roots)
    u1, s1, c1      u1 = e1/2, sin(u1), cos(u1)
    u2, s2, c2      u2 = e2/2, sin(u2), cos(u2)
    A1, A2          atan(k2 delta cos zeta), atan(eta)

using gamma = 2 u1 - A1 and theta = 2 u2 - A2 (eq:e1_def, eq:e2_def) and
sin(A1) = k2 delta cz / N, cos(A1) = 1/N, sin(A2) = eta/B, cos(A2) = 1/B
(sin and cos of an arctangent are algebraic). The atoms u1, u2, A1, A2, rho,
delta are then independent, and the only algebraic relations left are

    sz^2 + cz^2 = 1,  s1^2 + c1^2 = 1,  s2^2 + c2^2 = 1,
    N^2 = 1 + k2^2 delta^2 cz^2,  N^2 cz^2 B^2 = N^2 cz^2 + sz^2 (k3 cz + 1)^2.

An identity holds if the numerator of the difference reduces to the zero
polynomial modulo these relations (pseudo-division by each, in the order B, N,
sz, s1, s2, all of whose leading coefficients are non-zero on D). Zero is a
proof. A non-zero remainder is *not* read as a counterexample by itself: the
caller evaluates the difference numerically to find one.
"""

from __future__ import annotations

from functools import cache

import sympy as sp

from . import model as m

sz, cz = sp.symbols("sz cz", real=True)
N, B = sp.symbols("N B", positive=True)
u1, s1, c1, u2, s2, c2 = sp.symbols("u1 s1 c1 u2 s2 c2", real=True)
A1, A2 = sp.symbols("A1 A2", real=True)
Z = sp.Symbol("Z_zeta", real=True)  # zeta, legal only inside sin/cos/tan

W_ATOM = m.k2 * m.delta * cz  # the argument of A1
ETA_ATOM = (m.k3 * sz + sz / cz) / N  # eq:eta_def in atoms
R_N = 1 + W_ATOM**2
R_B = 1 + ETA_ATOM**2

sinc = sp.Function("sinc")  # stable primitive sin(x)/x, 1 at 0 (IR op `sinc`)
# d/dx sinc(x) = (x cos x - sin x)/x^2, 0 at 0 (IR op `dsinc`): the closed-loop
# Jacobian needs it where the law has sinc(e/2) (ir.closed_loop_jacobian_exprs).
dsinc = sp.Function("dsinc")

# Order matters: each relation eliminates the square of its leading atom and
# introduces only atoms later in the list.
RELATIONS = (
    (B, N**2 * cz**2 * B**2 - N**2 * cz**2 - sz**2 * (m.k3 * cz + 1) ** 2),
    (N, N**2 - 1 - m.k2**2 * m.delta**2 * cz**2),
    (sz, sz**2 + cz**2 - 1),
    (s1, s1**2 + c1**2 - 1),
    (s2, s2**2 + c2**2 - 1),
)

_ANGLE_TRIG = {
    Z: (sz, cz),
    u1: (s1, c1),
    u2: (s2, c2),
    A1: (W_ATOM / N, 1 / N),
    A2: (ETA_ATOM / B, 1 / B),
}


class AtomizeError(ValueError):
    """An expression contains something the atom map does not cover."""


def _sin_cos_of_linear(arg: sp.Expr) -> tuple[sp.Expr, sp.Expr]:
    """sin and cos of an integer combination of angle atoms, by expanding
    exp(i arg) = prod (cos X + i sin X)^n."""
    arg = sp.expand(arg)
    coeffs = arg.as_coefficients_dict()
    z = sp.Integer(1)
    for atom, n in coeffs.items():
        if atom not in _ANGLE_TRIG or not (n.is_Integer):
            raise AtomizeError(f"trig argument {arg} is not an integer combination of angle atoms")
        s, c = _ANGLE_TRIG[atom]
        base = c + sp.I * s if n > 0 else c - sp.I * s
        z = z * base ** abs(int(n))
    z = sp.expand(z)
    return sp.im(z), sp.re(z)


def _matches(a: sp.Expr, b: sp.Expr) -> bool:
    return reduce_to_zero(a - b)


def atomize(expr: sp.Expr) -> sp.Expr:
    """Rewrite `expr` exactly as a rational function of the atoms."""
    return _atomize(sp.sympify(expr))


@cache
def _atomize(e: sp.Expr) -> sp.Expr:
    if e.is_Number:
        return e
    if e.is_Symbol:
        if e == m.gamma:
            return 2 * u1 - A1
        if e == m.theta:
            return 2 * u2 - A2
        if e == m.zeta:
            return Z
        return e
    if e.is_Add:
        return sp.Add(*[_atomize(a) for a in e.args])
    if e.is_Mul:
        return sp.Mul(*[_atomize(a) for a in e.args])
    if e.is_Pow:
        base, ex = e.args
        b = _atomize(base)
        if ex.is_Integer:
            return b**ex
        if ex.is_Rational and ex.q == 2:
            for radicand, root in ((R_N, N), (R_B, B)):
                if _matches(b, radicand):
                    return root**ex.p
            raise AtomizeError(f"square root of an unknown radicand: {base}")
        raise AtomizeError(f"non-integer power {e}")
    if isinstance(e, (sp.sin, sp.cos, sp.tan)):
        s, c = _sin_cos_of_linear(_atomize(e.args[0]))
        return {sp.sin: s, sp.cos: c, sp.tan: s / c}[e.func]
    if isinstance(e, sp.atan):
        a = _atomize(e.args[0])
        if _matches(a, W_ATOM):
            return A1
        if _matches(a, ETA_ATOM):
            return A2
        raise AtomizeError(f"arctangent of an unknown argument: {e}")
    if isinstance(e, sinc):
        a = _atomize(e.args[0])
        s, _ = _sin_cos_of_linear(a)
        return s / a
    if isinstance(e, dsinc):
        a = _atomize(e.args[0])
        s, c = _sin_cos_of_linear(a)
        return (a * c - s) / a**2
    raise AtomizeError(f"cannot atomize {e.func}: {e}")


def numerator(expr: sp.Expr) -> sp.Expr:
    num, _den = sp.fraction(sp.together(expr))
    return num


def _poly(p: sp.Expr) -> sp.Poly:
    # A non-zero constant has no generators, and sp.Poly needs one.
    return sp.Poly(p) if p.free_symbols else sp.Poly(p, sp.Dummy("const"))


def reduce_poly(num: sp.Expr) -> sp.Poly | None:
    """Normal form of a polynomial numerator modulo RELATIONS (None if zero)."""
    gens_all = sorted(num.free_symbols, key=sp.default_sort_key)
    if not gens_all:
        return None if num == 0 else _poly(num)
    p = num
    for lead, rel in RELATIONS:
        if not p.free_symbols or lead not in p.free_symbols:
            continue
        others = sorted((p.free_symbols | rel.free_symbols) - {lead}, key=sp.default_sort_key)
        P = sp.Poly(p, lead, *others)
        R = sp.Poly(rel, lead, *others)
        P = P.prem(R)
        p = P.as_expr()
        if p == 0:
            return None
    return None if sp.expand(p) == 0 else _poly(sp.expand(p))


def reduce_to_zero(expr: sp.Expr) -> bool:
    """True iff the atomized rational function `expr` is identically zero
    modulo the relations (a proof); False otherwise (not a disproof)."""
    if expr.has(Z):
        raise AtomizeError("zeta appears outside sin/cos/tan")
    return reduce_poly(numerator(expr)) is None


def identity(lhs: sp.Expr, rhs: sp.Expr) -> tuple[bool, sp.Expr]:
    """Prove lhs == rhs on D exactly. Returns (proved, reduced residual)."""
    diff = atomize(lhs) - atomize(rhs)
    if diff.has(Z):
        raise AtomizeError("zeta appears outside sin/cos/tan")
    num = numerator(diff)
    red = reduce_poly(num)
    return (red is None), (sp.Integer(0) if red is None else red.as_expr())
