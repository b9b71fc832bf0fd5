"""Reference closed-loop trajectories of the nh3d law: timing and golden data.

Two sub-commands (run from the workspace root with the derive package on the
path, e.g. ``PYTHONPATH=derive .venv/bin/python crates/bench/python/traj_reference.py``):

``bench [--repeats N] [--t-end T]``
    Times one closed-loop trajectory from Theta_1(0) = (1, -pi/2, -3pi/4,
    pi/4, pi/4) with the paper's gains (0.6, 0.5, 0.25, 1, 0.5) over 60 s at
    rtol 1e-9, atol 1e-12 with

    * scipy ``solve_ivp`` DOP853, the field lambdified from the sympy
      closed-loop field of ``derive.ir.function_specs()`` (function
      ``closed_loop_field``, the expressions the generated Rust is made from)
      with plain ``math`` callables and a ``math`` sinc, and
    * CasADi CVODES (``casadi.integrator('F', 'cvodes', ...)``, BDF/Newton
      defaults of CasADi 3.8), the *same* sympy expressions translated to
      CasADi SX (with ``casadi_check.sinc``).

    The two are timed in interleaved rounds (scipy, cvodes, scipy, ...) and
    the medians are printed as one JSON object on stdout. As a sanity check
    the CasADi field is compared at Theta_1(0) with the independent
    hand-transcribed law of ``derive.casadi_check`` plus its spherical
    dynamics (``field_check_vs_casadi_check``).

``stiff [--repeats N]``
    Times CasADi CVODES (same integrator and SX field as ``bench``) from the
    near-singular starts of ``crates/bench/examples/near_singular.rs``,
    (1, 0.7, -0.4, atan(T), 0.3) with tan zeta0 = T = 100 and 1000, over
    30 s at rtol 1e-9, atol 1e-12, and prints per start the median wall
    time and CVODES's counters (field evaluations, Jacobians (by AD), linear
    solver setups, i.e. LU factorisations, steps) as JSON. Run by
    ``stiff_bench`` in the same process tree as its Rust timings.

``golden --out DIR``
    Writes ``DIR/golden_traj_theta{1,2,3}.csv`` for the paper's three initial
    conditions: scipy DOP853 at rtol 1e-12, atol 1e-14, sampled every 0.5 s
    to t = 30 (dense output), columns t,rho,delta,gamma,zeta,theta,V. Each
    trajectory is cross-checked against Radau at the same tolerances; the
    largest difference is written in the second comment line. The first line
    is ``# made by: <the exact command>``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

from derive import ir
from derive import casadi_check

GAINS = (0.6, 0.5, 0.25, 1.0, 0.5)
PI = math.pi
ICS = {
    "theta1": (1.0, -PI / 2, -3 * PI / 4, PI / 4, PI / 4),
    "theta2": (1.0, PI / 2, PI / 2, -PI / 4, -PI / 2),
    "theta3": (1.0, PI, 0.0, 0.0, PI / 2),
}
BENCH_T_END = 60.0
BENCH_RTOL, BENCH_ATOL = 1e-9, 1e-12
GOLDEN_RTOL, GOLDEN_ATOL = 1e-12, 1e-14
GOLDEN_T_END, GOLDEN_DT = 30.0, 0.5
SINC_TAYLOR_THRESHOLD = casadi_check.SINC_TAYLOR_THRESHOLD


def math_sinc(x: float) -> float:
    """sin(x)/x, 1 at 0; same branch rule as the generated primitive and casadi_check."""
    if abs(x) < SINC_TAYLOR_THRESHOLD:
        x2 = x * x
        return 1 - x2 / 6 * (1 - x2 / 20 * (1 - x2 / 42))
    return math.sin(x) / x


def _specs():
    return {s.name: s for s in ir.function_specs()}


def sympy_closed_loop():
    """(input symbols, [rho_dot, ..., theta_dot]) from the IR function specs."""
    spec = _specs()["closed_loop_field"]
    return [s for _, s in spec.inputs], [e for _, e in spec.outputs]


def sympy_lyapunov():
    spec = _specs()["lyapunov"]
    return [s for _, s in spec.inputs], spec.outputs[0][1]


def math_field():
    """f(t, y) for scipy: lambdified with math callables, gains bound."""
    syms, exprs = sympy_closed_loop()
    fn = sp.lambdify(syms, exprs, modules=[{"sinc": math_sinc}, "math"], cse=True)
    k1, k2, k3, k4, k5 = GAINS

    def f(t, y):
        return fn(y[0], y[1], y[2], y[3], y[4], k1, k2, k3, k4, k5)

    return f


def math_lyapunov():
    syms, expr = sympy_lyapunov()
    fn = sp.lambdify(syms, expr, modules=[{"sinc": math_sinc}, "math"], cse=True)
    return lambda y: fn(*y, *GAINS)


def casadi_field():
    """(x SX[5], p SX[5], ode SX[5]) from the same sympy expressions."""
    import casadi as ca

    syms, exprs = sympy_closed_loop()
    mapping = {
        "sin": ca.sin,
        "cos": ca.cos,
        "tan": ca.tan,
        "atan": ca.atan,
        "atan2": ca.atan2,
        "sqrt": ca.sqrt,
        "Abs": ca.fabs,
        "sinc": casadi_check.sinc,
    }
    fn = sp.lambdify(syms, exprs, modules=[mapping], cse=True)
    x = ca.SX.sym("x", 5)
    p = ca.SX.sym("k", 5)
    out = fn(*[x[i] for i in range(5)], *[p[i] for i in range(5)])
    return x, p, ca.vertcat(*out)


def casadi_check_field(x, p):
    """The independent hand-transcribed law + spherical dynamics of casadi_check."""
    c = casadi_check._law(x, p, {})
    f, _ = casadi_check._dynamics(c, c.v, c.q, c.r_tilde)
    return f


def run_scipy(f, y0, t_end, rtol, atol, method="DOP853", t_eval=None):
    return solve_ivp(f, (0.0, t_end), y0, method=method, rtol=rtol, atol=atol, t_eval=t_eval)


def bench(repeats: int, t_end: float) -> dict:
    import casadi as ca

    y0 = list(ICS["theta1"])
    f = math_field()
    x, p, ode = casadi_field()
    F = ca.integrator(
        "F",
        "cvodes",
        {"x": x, "p": p, "ode": ode},
        0.0,
        t_end,
        {"abstol": BENCH_ATOL, "reltol": BENCH_RTOL},
    )
    # Same field? (sympy-derived SX vs independent casadi_check transcription)
    fx = ca.Function("fx", [x, p], [ode])
    fc = ca.Function("fc", [x, p], [casadi_check_field(x, p)])
    a = np.array(fx(y0, GAINS)).ravel()
    b = np.array(fc(y0, GAINS)).ravel()
    m = np.array(f(0.0, y0))
    field_check = float(max(np.max(np.abs(a - b)), np.max(np.abs(a - m))))

    V = math_lyapunov()
    # warm-up (lambdify caches, CVODES memory allocation)
    sol = run_scipy(f, y0, t_end, BENCH_RTOL, BENCH_ATOL)
    res = F(x0=y0, p=GAINS)
    scipy_ms, cvodes_ms = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sol = run_scipy(f, y0, t_end, BENCH_RTOL, BENCH_ATOL)
        scipy_ms.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        res = F(x0=y0, p=GAINS)
        cvodes_ms.append((time.perf_counter() - t0) * 1e3)
    if not sol.success:
        raise RuntimeError(f"scipy failed: {sol.message}")
    y_scipy = sol.y[:, -1]
    y_cv = np.array(res["xf"]).ravel()
    st = F.stats()
    return {
        "ic": "theta1",
        "t_end": t_end,
        "rtol": BENCH_RTOL,
        "atol": BENCH_ATOL,
        "repeats": repeats,
        "scipy": {
            "method": "DOP853",
            "median_ms": statistics.median(scipy_ms),
            "min_ms": min(scipy_ms),
            "nfev": int(sol.nfev),
            "steps": int(len(sol.t) - 1),
            "final_state": [float(v) for v in y_scipy],
            "final_V": float(V(y_scipy)),
        },
        "cvodes": {
            "median_ms": statistics.median(cvodes_ms),
            "min_ms": min(cvodes_ms),
            "nfev": int(st.get("nfevals", -1)),
            "steps": int(st.get("nsteps", -1)),
            "final_state": [float(v) for v in y_cv],
            "final_V": float(V(y_cv)),
        },
        "field_check_vs_casadi_check": field_check,
        "versions": {
            "python": sys.version.split()[0],
            "scipy": __import__("scipy").__version__,
            "sympy": sp.__version__,
            "casadi": ca.__version__,
            "numpy": np.__version__,
        },
    }


STIFF_TANS = (100.0, 1000.0)
STIFF_T_END = 30.0


def stiff_start(tan_zeta0: float) -> list[float]:
    """The near_singular example's start with tan zeta0 given."""
    return [1.0, 0.7, -0.4, math.atan(tan_zeta0), 0.3]


def stiff(repeats: int) -> dict:
    import casadi as ca

    x, p, ode = casadi_field()
    V = math_lyapunov()
    out = {"t_end": STIFF_T_END, "rtol": BENCH_RTOL, "atol": BENCH_ATOL, "repeats": repeats, "starts": []}
    for tan_z in STIFF_TANS:
        F = ca.integrator(
            "F",
            "cvodes",
            {"x": x, "p": p, "ode": ode},
            0.0,
            STIFF_T_END,
            {"abstol": BENCH_ATOL, "reltol": BENCH_RTOL},
        )
        y0 = stiff_start(tan_z)
        res = F(x0=y0, p=GAINS)  # warm-up
        ms = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = F(x0=y0, p=GAINS)
            ms.append((time.perf_counter() - t0) * 1e3)
        st = F.stats()
        y = np.array(res["xf"]).ravel()
        out["starts"].append(
            {
                "tan_zeta0": tan_z,
                "median_ms": statistics.median(ms),
                "nfev": int(st["nfevals"]),
                "njev": int(st["n_call_jacF"]),
                "nlu": int(st["nlinsetups"]),
                "steps": int(st["nsteps"]),
                "final_V_ratio": float(V(y) / V(y0)),
                "xf": [float(v) for v in y],
            }
        )
    out["casadi"] = ca.__version__
    return out


def golden(out: str, command: str) -> list[str]:
    f = math_field()
    V = math_lyapunov()
    n = int(round(GOLDEN_T_END / GOLDEN_DT))
    t_eval = np.array([k * GOLDEN_DT for k in range(n + 1)])
    os.makedirs(out, exist_ok=True)
    written = []
    for name, y0 in ICS.items():
        sol = run_scipy(f, list(y0), GOLDEN_T_END, GOLDEN_RTOL, GOLDEN_ATOL, t_eval=t_eval)
        ref = run_scipy(
            f, list(y0), GOLDEN_T_END, GOLDEN_RTOL, GOLDEN_ATOL, method="Radau", t_eval=t_eval
        )
        if not (sol.success and ref.success):
            raise RuntimeError(f"{name}: {sol.message} / {ref.message}")
        diff = float(np.max(np.abs(sol.y - ref.y)))
        path = os.path.join(out, f"golden_traj_{name}.csv")
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(f"# made by: {command}\n")
            fh.write(
                f"# {name}(0) = {list(y0)!r}, gains {list(GAINS)!r}; scipy DOP853 rtol "
                f"{GOLDEN_RTOL:g} atol {GOLDEN_ATOL:g} (nfev {sol.nfev}), dense output every "
                f"{GOLDEN_DT:g} s; max |DOP853 - Radau(same tol)| = {diff:.3e}\n"
            )
            fh.write("t,rho,delta,gamma,zeta,theta,V\n")
            for k, t in enumerate(sol.t):
                y = sol.y[:, k]
                vals = [float(t)] + [float(v) for v in y] + [float(V(y))]
                fh.write(",".join(repr(v) for v in vals) + "\n")
        written.append(f"{path}: {len(sol.t)} rows, nfev {sol.nfev}, max |DOP853-Radau| {diff:.3e}")
    return written


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("bench", help="time scipy DOP853 and CasADi CVODES; JSON on stdout")
    b.add_argument("--repeats", type=int, default=21)
    b.add_argument("--t-end", type=float, default=BENCH_T_END)
    st = sub.add_parser("stiff", help="time CVODES from the tan zeta0 = 100, 1000 starts; JSON on stdout")
    st.add_argument("--repeats", type=int, default=11)
    g = sub.add_parser("golden", help="write tests/data/golden_traj_*.csv")
    g.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    if args.cmd == "bench":
        print(json.dumps(bench(args.repeats, args.t_end), indent=2))
    elif args.cmd == "stiff":
        print(json.dumps(stiff(args.repeats)))
    else:
        command = "PYTHONPATH=derive .venv/bin/python crates/bench/python/traj_reference.py " + " ".join(
            argv
        )
        for line in golden(args.out, command):
            print(line, file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
