"""Evaluate a CasADi SX Function in mpmath arbitrary precision.

CasADi's SX Functions are a flat list of scalar instructions (`n_instructions`,
`instruction_id`, `instruction_input`, `instruction_output`,
`instruction_constant`). `compile_mp` translates that list, one line per
instruction, into a Python function over `mpmath.mpf`, so the very expression
graph CasADi built (including the AD of dV/dt) is evaluated with as many
digits as asked for instead of float64. Only the operations the nh3d check
graphs use are supported; any other raises `UnsupportedOp` (so a new
operation cannot be silently mis-evaluated).
"""

from __future__ import annotations

from collections.abc import Callable

import casadi as ca
import mpmath

_BINARY = {
    ca.OP_ADD: "{a} + {b}",
    ca.OP_SUB: "{a} - {b}",
    ca.OP_MUL: "{a} * {b}",
    ca.OP_DIV: "_div({a}, {b})",
    ca.OP_LT: "_b({a} < {b})",
    ca.OP_LE: "_b({a} <= {b})",
    ca.OP_EQ: "_b({a} == {b})",
    ca.OP_NE: "_b({a} != {b})",
    ca.OP_AND: "_b(bool({a}) and bool({b}))",
    ca.OP_OR: "_b(bool({a}) or bool({b}))",
    # CasADi's if_else_zero(c, x) is exactly 0 when c == 0, even for x = NaN:
    # the untaken branch of if_else (e.g. sin(x)/x at x = 0) never propagates.
    ca.OP_IF_ELSE_ZERO: "({b} if {a} else _ZERO)",
    ca.OP_ATAN2: "_mp.atan2({a}, {b})",
    ca.OP_POW: "_mp.power({a}, {b})",
    ca.OP_CONSTPOW: "_mp.power({a}, {b})",
    ca.OP_FMIN: "_mp.mpf(min({a}, {b}))",
    ca.OP_FMAX: "_mp.mpf(max({a}, {b}))",
    ca.OP_HYPOT: "_mp.hypot({a}, {b})",
}

_UNARY = {
    ca.OP_ASSIGN: "{a}",
    ca.OP_NEG: "-{a}",
    ca.OP_SQ: "{a} * {a}",
    ca.OP_TWICE: "2 * {a}",
    ca.OP_INV: "_div(_ONE, {a})",
    ca.OP_SQRT: "_mp.sqrt({a})",
    ca.OP_SIN: "_mp.sin({a})",
    ca.OP_COS: "_mp.cos({a})",
    ca.OP_TAN: "_mp.tan({a})",
    ca.OP_ATAN: "_mp.atan({a})",
    ca.OP_ASIN: "_mp.asin({a})",
    ca.OP_ACOS: "_mp.acos({a})",
    ca.OP_EXP: "_mp.exp({a})",
    ca.OP_LOG: "_mp.log({a})",
    ca.OP_FABS: "abs({a})",
    ca.OP_NOT: "_b(not {a})",
}


class UnsupportedOp(ValueError):
    """The Function uses an operation `compile_mp` does not translate."""


def _div(a, b):
    # IEEE semantics for the untaken if_else branch (x/0 -> NaN/inf); it is
    # multiplied away by if_else_zero, and a NaN anywhere else shows in the result.
    if b == 0:
        return mpmath.nan if a == 0 else mpmath.inf * mpmath.sign(a)
    return a / b


def _b(flag) -> mpmath.mpf:
    return mpmath.mpf(1) if flag else mpmath.mpf(0)


def compile_mp(fn: ca.Function) -> Callable[..., list[list[mpmath.mpf]]]:
    """A Python function evaluating the SX Function `fn` in mpmath.

    It takes one list of mpf per input (in order, dense) and returns one list
    of mpf per output; evaluate it inside `mpmath.workdps(...)`.
    """
    if not fn.is_a("SXFunction"):
        raise UnsupportedOp(f"{fn.name()} is not an SX Function")
    lines = []
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        ins = fn.instruction_input(k)
        outs = fn.instruction_output(k)
        if op == ca.OP_INPUT:
            lines.append(f"w{outs[0]} = inputs[{ins[0]}][{ins[1]}]")
        elif op == ca.OP_OUTPUT:
            lines.append(f"results[{outs[0]}][{outs[1]}] = w{ins[0]}")
        elif op == ca.OP_CONST:
            # repr() of a float64 round-trips exactly; mpf(str) is exact for it.
            lines.append(f"w{outs[0]} = _mp.mpf({fn.instruction_constant(k)!r})")
        elif op in _BINARY:
            lines.append(f"w{outs[0]} = " + _BINARY[op].format(a=f"w{ins[0]}", b=f"w{ins[1]}"))
        elif op in _UNARY:
            lines.append(f"w{outs[0]} = " + _UNARY[op].format(a=f"w{ins[0]}"))
        else:
            raise UnsupportedOp(f"{fn.name()}: CasADi operation id {op} is not translated")
    sizes = [fn.nnz_out(i) for i in range(fn.n_out())]
    src = "def _f(*inputs):\n"
    src += f"    results = [[None] * n for n in {sizes!r}]\n"
    src += "".join(f"    {line}\n" for line in lines)
    src += "    return results\n"
    namespace = {"_mp": mpmath, "_div": _div, "_b": _b, "_ZERO": mpmath.mpf(0), "_ONE": mpmath.mpf(1)}
    exec(compile(src, f"<casadi_mp {fn.name()}>", "exec"), namespace)  # noqa: S102 - generated above
    return namespace["_f"]
