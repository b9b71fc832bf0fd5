"""The IR's function specifications: which proved expressions become which
generated function, with its inputs, outputs, documentation and equation
labels (docs/ir-schema.md). Lowered by `ir_lower`, fused by `ir_fuse`,
assembled into the IR document by `ir`."""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from . import atoms, fast_forms
from . import model as m

STATE_NAMES = ["rho", "delta", "gamma", "zeta", "theta"]
GAIN_NAMES = ["k1", "k2", "k3", "k4", "k5"]
TARGET_NAMES = ["xs", "ys", "zs", "psis", "thetas"]


@dataclass
class FunctionSpec:
    """One IR function before CSE: named inputs (sympy symbols), outputs and docs."""

    name: str
    summary: str
    doc: list[str]
    equations: list[str]
    inputs: list[tuple[str, sp.Symbol]]
    outputs: list[tuple[str, sp.Expr]]
    # A fused function: the IR of these functions (same inputs), merged by
    # `fuse_functions`; `outputs` are theirs in order, possibly renamed.
    fuse: tuple[str, ...] = ()
    # Fused functions only: also replace subexpressions of the later parts by
    # earlier, provably equal ones (`proved_merges`); the first part's outputs
    # stay bit-identical, the later parts' outputs change in the last bits.
    merge: bool = False
    # Emit tan(x) as sin(x)/cos(x) (the outputs stay the proved tan forms; P8
    # proves the emitted ones equal to them by the atom reduction). For the
    # parts of the fused functions: their sin(zeta), cos(zeta) are computed
    # anyway, a tangent call is not.
    tan_as_quotient: bool = False


def derivative(e: sp.Expr, s: sp.Symbol) -> sp.Expr:
    """de/ds, with the derivative of the IR primitive sinc written as the IR
    primitive dsinc (sympy leaves the derivative of an undefined function
    unevaluated: Derivative(sinc(x), x), or Subs(...) of one at a compound
    argument)."""
    d = sp.diff(e, s)

    def is_sinc_derivative(x) -> bool:
        return (
            isinstance(x, sp.Derivative)
            and isinstance(x.expr, atoms.sinc)
            and len(x.variable_count) == 1
            and x.variable_count[0][1] == 1
        )

    # Inner nodes first: Derivative(sinc(xi), xi) -> dsinc(xi), then the
    # Subs(dsinc(xi), xi, arg) around it -> dsinc(arg).
    d = d.replace(is_sinc_derivative, lambda x: atoms.dsinc(x.expr.args[0]))
    d = d.replace(lambda x: isinstance(x, sp.Subs), lambda x: x.doit())
    if d.has(sp.Derivative) or d.has(sp.Subs):
        raise ValueError(f"d/d{s}: an unevaluated derivative is left: {d.atoms(sp.Derivative)}")
    return d


def closed_loop_jacobian_exprs(closed: list[sp.Expr]) -> list[tuple[str, sp.Expr]]:
    """The Jacobian of the closed-loop field, row-major: output
    d_<x>_dot_d_<y> is d(x_dot)/dy (gains symbolic). The field is autonomous
    (no t in it), so df/dt = 0 and this is all an implicit integrator needs."""
    return [
        (f"d_{n}_dot_d_{c}", derivative(f, s))
        for n, f in zip(STATE_NAMES, closed, strict=True)
        for c, s in zip(STATE_NAMES, m.STATE, strict=True)
    ]


def _state_inputs():
    return list(zip(STATE_NAMES, m.STATE, strict=True)) + list(zip(GAIN_NAMES, m.GAINS, strict=True))


def function_specs() -> list[FunctionSpec]:
    """The functions of docs/ir-schema.md, built from the proved expressions."""
    P = m.printed()
    F = fast_forms.fast_law()
    fld = m.spherical_field_printed()
    grad = [sp.diff(P.V, s) for s in m.STATE]
    # a(Theta): dV/dt = a . (v, q, r~) along eq:spheric_3d_sys (affine in the inputs, no drift).
    a_v = sp.Add(*[g * f.subs({m.v: 1, m.q: 0, m.r_tilde: 0}) for g, f in zip(grad, fld, strict=True)])
    a_q = sp.Add(*[g * f.subs({m.v: 0, m.q: 1, m.r_tilde: 0}) for g, f in zip(grad, fld, strict=True)])
    a_r = sp.Add(*[g * f.subs({m.v: 0, m.q: 0, m.r_tilde: 1}) for g, f in zip(grad, fld, strict=True)])
    closed = [f.subs({m.v: F.v, m.q: F.q, m.r_tilde: F.r_tilde}) for f in fld]
    dot_names = [f"{n}_dot" for n in STATE_NAMES]
    cart_in = list(zip(["x", "y", "z", "psi", "theta"], m.CART, strict=True))
    cart_in += list(zip(TARGET_NAMES, m.TARGET, strict=True))
    dx, dy, dz = m.x - m.xs, m.y - m.ys, m.z - m.zs
    h = sp.sqrt(dx**2 + dy**2)
    delta_c = sp.atan2(m.ys - m.y, m.xs - m.x) - m.psis
    inv = m.inverse_map()
    law_out = [("v", F.v), ("q", F.q), ("r_tilde", F.r_tilde), ("r", F.r)]
    row_out = [("a_v", a_v), ("a_q", a_q), ("a_r_tilde", a_r)]
    # In the fused functions V is named V_lyap: `V` and `v` would both become the
    # Rust field `v` in law_and_filter_terms (docs/ir-schema.md).
    filter_out = [("V_lyap", P.V)] + row_out
    # cos(theta) bounds the yaw input of a filter (|r~ cos theta| <= r_max,
    # eq:omega_actual); input_row computes it already, so the fused functions
    # return it at no cost.
    pitch_out = [("cos_theta", sp.cos(m.theta))]
    return [
        FunctionSpec(
            "law",
            "The feedback law of Theorem 1: surge v, pitch rate q, yaw rates r~ and r.",
            [
                "Trig-eliminated, numerically stable form (sigma1/sigma2 through sinc of e/2;",
                "sin/cos of gamma and theta from the half angles e1/2, e2/2), proved equal to",
                "the printed law in P6. Exact at e1 = 0 and e2 = 0.",
            ],
            ["eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl", "eq:omega_actual"],
            _state_inputs(),
            law_out,
        ),
        FunctionSpec(
            "errors",
            "Backstepping errors e1, e2.",
            [],
            ["eq:e1_def", "eq:e2_def", "eq:eta_def", "eq:N_def"],
            _state_inputs(),
            [("e1", P.e1), ("e2", P.e2)],
        ),
        FunctionSpec(
            "lyapunov",
            "The strict barrier control Lyapunov function V.",
            [],
            ["eq:V_def"],
            _state_inputs(),
            [("V", P.V)],
            tan_as_quotient=True,
        ),
        FunctionSpec(
            "lyapunov_gradient",
            "Gradient of V with respect to the spherical state.",
            [],
            ["eq:V_def"],
            _state_inputs(),
            [(f"dV_d{n}", g) for n, g in zip(STATE_NAMES, grad, strict=True)],
        ),
        FunctionSpec(
            "input_row",
            "Input row a(Theta): dV/dt = a_v v + a_q q + a_r_tilde r~ along the open loop.",
            ["a_v contains 1/rho (only a_v * v is smooth at rho = 0)."],
            ["eq:spheric_3d_sys", "eq:V_def"],
            _state_inputs(),
            row_out,
            tan_as_quotient=True,
        ),
        FunctionSpec(
            "pitch_cosine",
            "cos(theta): the physical yaw rate is r = r~ cos(theta).",
            [
                "A part of the fused functions below (a filter bounds |r~ cos theta|); on its own",
                "it is the library cosine.",
            ],
            ["eq:omega_actual"],
            _state_inputs(),
            pitch_out,
        ),
        FunctionSpec(
            "filter_terms",
            "V and the input row a(Theta) together, for a CLF safety filter.",
            [
                "V_lyap is V, a_v, a_q, a_r_tilde are the input row: the IR of lyapunov and",
                "input_row merged, identical subexpressions computed once (V_lyap is bit-identical",
                "to lyapunov's), and input_row's two arctangents, its square root and the",
                "subexpressions around them replaced by lyapunov's forms of the same values, each",
                "replacement proved exactly (`merges` in ir.json, re-proved in P8), so the input row",
                "differs from input_row's in the last bits (tests/tests/fused.rs bounds it).",
                "a_v contains 1/rho (only a_v * v is smooth at rho = 0). cos_theta is input_row's",
                "cos(theta), returned for the filter's bound on |r~ cos theta| (pitch_cosine).",
            ],
            ["eq:V_def", "eq:spheric_3d_sys"],
            _state_inputs(),
            filter_out + pitch_out,
            fuse=("lyapunov", "input_row", "pitch_cosine"),
            merge=True,
        ),
        FunctionSpec(
            "law_and_filter_terms",
            "The law, V and the input row a(Theta) together, for a CLF safety filter.",
            [
                "v, q, r_tilde, r are the law's trig-eliminated stable forms, bit-identical to law's",
                "(proved in P6); V_lyap, a_v, a_q, a_r_tilde are V and the input row: the IR of law,",
                "lyapunov and input_row merged, identical subexpressions computed once, and the",
                "arctangents atan(k2 delta cos zeta) and atan(eta), the square root N and the",
                "subexpressions around them that lyapunov and input_row write in other algebraic",
                "forms replaced by the law's bindings, each replacement proved exactly (`merges` in",
                "ir.json, re-proved in P8): 2 atan calls instead of 5. So V_lyap and the input row",
                "differ from lyapunov's and input_row's in the last bits (tests/tests/fused.rs).",
                "a_v contains 1/rho (only a_v * v is smooth at rho = 0). cos_theta is input_row's",
                "cos(theta), returned for the filter's bound on |r~ cos theta| (pitch_cosine).",
            ],
            ["eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl", "eq:omega_actual", "eq:V_def", "eq:spheric_3d_sys"],
            _state_inputs(),
            law_out + filter_out + pitch_out,
            fuse=("law", "lyapunov", "input_row", "pitch_cosine"),
            merge=True,
        ),
        FunctionSpec(
            "decay",
            "W(Theta), with dV/dt = -W along the closed loop.",
            [],
            ["eq:Vdo"],
            _state_inputs(),
            [("W", P.W)],
        ),
        FunctionSpec(
            "open_loop_field",
            "Spherical open-loop vector field f(Theta, u).",
            ["Contains 1/rho: defined for rho > 0 only."],
            ["eq:spheric_3d_sys"],
            list(zip(STATE_NAMES, m.STATE, strict=True)) + [("v", m.v), ("q", m.q), ("r_tilde", m.r_tilde)],
            list(zip(dot_names, fld, strict=True)),
        ),
        FunctionSpec(
            "closed_loop_field",
            "Closed-loop spherical vector field with v/rho cancelled (smooth at rho = 0).",
            ["Proved free of 1/rho in P7."],
            ["eq:spheric_3d_sys", "eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl"],
            _state_inputs(),
            list(zip(dot_names, closed, strict=True)),
        ),
        FunctionSpec(
            "closed_loop_jacobian",
            "Jacobian of closed_loop_field with respect to the state, row-major (25 entries).",
            [
                "`d_<x>_dot_d_<y>` = d(x_dot)/dy, differentiated symbolically from closed_loop_field's",
                "expressions (gains symbolic) and CSE'd. The field is autonomous: df/dt = 0, so an",
                "implicit (Rosenbrock) integrator needs nothing else. The derivative of sinc is the",
                "primitive dsinc, exact at 0 (no 0/0). Smooth at rho = 0, like the field.",
            ],
            ["eq:spheric_3d_sys", "eq:v_ctrl", "eq:pitch_ctrl", "eq:yaw_ctrl"],
            _state_inputs(),
            closed_loop_jacobian_exprs(closed),
        ),
        FunctionSpec(
            "cartesian_to_spherical",
            "Cartesian state to spherical coordinates relative to a general target.",
            [
                "zeta is computed as atan2(z - z*, horizontal range), equal to",
                "asin((z - z*)/rho) off the z-axis through the target (P6).",
                "Angles come out in [-pi, pi] (before any unwrapping by a tracker).",
            ],
            ["tab:spherical_coords"],
            cart_in,
            [
                ("rho", sp.sqrt(dx**2 + dy**2 + dz**2)),
                ("delta", delta_c),
                ("gamma", delta_c - m.psi + m.psis),
                ("zeta", sp.atan2(dz, h)),
                ("theta_rel", m.theta_c - m.thetas),
            ],
        ),
        FunctionSpec(
            "spherical_to_cartesian",
            "Spherical coordinates relative to a target back to the Cartesian state.",
            [],
            ["tab:spherical_coords"],
            list(zip(STATE_NAMES, m.STATE, strict=True)) + list(zip(TARGET_NAMES, m.TARGET, strict=True)),
            list(zip(["x", "y", "z", "psi", "theta_abs"], inv, strict=True)),
        ),
    ]
