"""The Python API (derive.api): importable, documented, and the same
expressions the obligations prove and the CLI emits."""

from __future__ import annotations

import inspect
import math

import sympy as sp

from derive import api, fast_forms
from derive import model as m


def test_every_public_name_is_documented():
    for name in api.__all__:
        obj = getattr(api, name)
        if callable(obj):
            assert inspect.getdoc(obj), f"derive.api.{name} has no docstring"


def test_law_is_the_printed_law_and_agrees_with_the_shipped_form():
    v, q, r = api.law()
    P = m.printed()
    assert (v, q, r) == (P.v, P.q, P.r_tilde)
    assert api.model().V == P.V
    # At a generic point the printed law equals the trig-eliminated form the
    # generated code evaluates (P6 proves it; this checks the API hands out
    # the same expressions).
    point = dict(zip(api.STATE, (1.3, 0.4, -0.7, 0.5, 0.2), strict=True))
    point.update(zip(api.GAINS, (0.6, 0.5, 0.25, 1.0, 0.5), strict=True))
    F = fast_forms.fast_law()

    def plain(e):  # the fast form's sinc helper as sin(x)/x (x != 0 here)
        return e.replace(lambda x: x.func.__name__ == "sinc", lambda x: sp.sin(x.args[0]) / x.args[0])

    for printed, fast in ((v, F.v), (q, F.q), (r, F.r_tilde)):
        a = float(printed.subs(point).evalf(30))
        b = float(plain(fast).subs(point).evalf(30))
        assert math.isclose(a, b, rel_tol=1e-12), (a, b)


def test_a_wrong_point_is_not_silently_accepted():
    # The companion: the comparison above distinguishes different inputs.
    v, _, _ = api.law()
    p1 = dict(zip(api.STATE, (1.3, 0.4, -0.7, 0.5, 0.2), strict=True))
    p1 |= dict(zip(api.GAINS, (0.6, 0.5, 0.25, 1.0, 0.5), strict=True))
    p2 = dict(p1) | {api.STATE[0]: 1.4}
    assert not math.isclose(float(v.subs(p1)), float(v.subs(p2)), rel_tol=1e-12)


def test_dynamics_are_the_derived_spherical_field():
    f = api.spherical_dynamics()
    assert len(f) == 5 and all(isinstance(e, sp.Expr) for e in f)
