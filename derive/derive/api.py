"""The derivation as a Python API, for a notebook or a script.

    >>> from derive import api
    >>> P = api.model()                 # the paper's definitions and law as printed (sympy)
    >>> v, q, r_tilde = api.law()       # the law of Theorem 1, symbolic in Theta and the gains
    >>> results = api.prove()           # P1..P8, exact; each result has .ok, .checks, .findings
    >>> api.emit(Path("out"))           # P1..P8, CasADi checks C1..C3, then the IR and certificate

`python -m derive prove|emit|golden` is the command-line front end over the
same functions. For byte-identical outputs (the committed IR and certificate)
run with ``PYTHONHASHSEED=0``: sympy's common-subexpression order follows
string hashing. The CLI re-executes itself with it; in a notebook set it
before Python starts.
"""

from __future__ import annotations

import time
from pathlib import Path

from . import model as _model

#: The state Theta = (rho, delta, gamma, zeta, theta), sympy symbols (rho > 0).
STATE = _model.STATE
#: The gains (k1, ..., k5), positive sympy symbols.
GAINS = _model.GAINS

__all__ = [
    "STATE",
    "GAINS",
    "model",
    "law",
    "spherical_dynamics",
    "prove",
    "emit",
    "run_obligations",
    "casadi_summary",
]


def model() -> _model.Printed:
    """The paper's definitions and law exactly as printed, symbolic in
    :data:`STATE` and :data:`GAINS`: ``N``, ``eta``, ``B``, ``Cc``, ``e1``, ``e2``,
    ``V`` (eq:V_def), ``W`` (minus the right-hand side of eq:Vdo), and the law
    ``v``, ``q``, ``r_tilde`` (eq:v_ctrl, eq:pitch_ctrl, eq:yaw_ctrl)."""
    return _model.printed()


def law() -> tuple:
    """The law of Theorem 1 as printed: ``(v, q, r_tilde)``, sympy expressions
    in :data:`STATE` and :data:`GAINS` (eq:v_ctrl, eq:pitch_ctrl, eq:yaw_ctrl).
    The physical yaw rate is ``r = r_tilde * cos(theta)`` (eq:omega_actual)."""
    P = _model.printed()
    return P.v, P.q, P.r_tilde


def spherical_dynamics() -> tuple:
    """The open-loop spherical model (rho', delta', gamma', zeta', theta') as
    derived from the Cartesian one (eq:spheric_3d_sys), with the inputs ``v``,
    ``q``, ``r_tilde`` as free symbols of :mod:`derive.model`."""
    return _model.spherical_field_printed()


def prove(verbose: bool = False) -> list:
    """Discharge P1..P8 exactly (for symbolic positive gains) and return their
    results (``obligations.Result``: ``id``, ``ok``, ``status``, ``checks``,
    ``findings``). Prints the table when ``verbose``."""
    from . import certificate, ir, ir_specs, obligations

    results = run_obligations(verbose)
    specs = ir_specs.function_specs()
    p8 = obligations.p8_ir_matches(
        ir.dumps(ir.build_ir(certificate.sources_sha256(), specs, certificate.toolchain())), specs
    )
    results.append(p8)
    if verbose:
        _print_result(p8, None)
    return results


def _print_result(r, seconds: float | None) -> None:
    t = f"{seconds:6.2f} s" if seconds is not None else " " * 8
    print(f"  {r.id}  {r.status:<7} {t}  {r.title}", flush=True)
    for c in r.checks:
        if c["status"] == "failed":
            print(f"        FAILED: {c['what']}", flush=True)
            if c.get("counterexample"):
                print(f"        residual at {c['counterexample']}", flush=True)


def run_obligations(verbose: bool = True) -> list:
    """P1..P7 in order, each timed (P5 bounds the W that P4 proved). P8 is in
    :func:`prove`, the CasADi checks in :func:`emit`."""
    from . import obligations as o

    results = []

    def step(fn, *args):
        t0 = time.perf_counter()
        r = fn(*args)
        results.append(r)
        if verbose:
            _print_result(r, time.perf_counter() - t0)
        return r

    step(o.p1_dynamics)
    step(o.p2_sigma_expansions)
    step(o.p3_backstepped)
    p4 = step(o.p4_main_identity)
    # P5 bounds the W that P4 proved dV/dt = -W for, not a second transcription of it.
    step(o.p5_bound, p4.proved["W"], p4.proved["V"])
    step(o.p6_rewrites)
    step(o.p7_no_inverse_rho)
    return results


def casadi_summary() -> dict:
    """The CasADi cross-checks C1..C3 (an independent transcription of V and the
    law, dV/dt by algorithmic differentiation, a 40-digit near-barrier check)
    against the sympy law; the summary the certificate records."""
    import numpy as np
    import sympy as sp

    from . import casadi_check, fast_forms
    from . import model as m

    # Compare CasADi's law with the form the shipped code evaluates (the printed
    # sigma is 0/0 at e = 0, which the sample includes).
    F = fast_forms.fast_law()

    def np_sinc(x):
        safe = np.where(x == 0, 1.0, x)
        return np.where(x == 0, 1.0, np.sin(safe) / safe)

    # V and W as P4 proved them (eq:V_def, eq:Vdo), against CasADi's transcription.
    P = m.printed()
    f = sp.lambdify([m.STATE, m.GAINS], [F.v, F.q, F.r_tilde, P.V, P.W],
                    [{"sinc": np_sinc}, "numpy"])

    def sympy_law(states, gains):
        # Vectorised: states (5, n), gains (5, n) -> (5, n).
        with np.errstate(all="ignore"):
            return np.array([np.broadcast_to(u, states.shape[1]) for u in f(states, gains)],
                            dtype=float)

    return casadi_check.run(law_reference=sympy_law, near_barrier_mp=True)


def emit(out_dir: Path) -> int:
    """P1..P8 and C1..C3 (all gating), then ``out_dir/ir.json``,
    ``certificate.md``, ``certificate.json`` and ``casadi/`` (the CasADi C of the
    benchmarks). Returns 0 if every obligation holds, else 1 (files are still
    written, for inspection)."""
    from . import casadi_c, certificate, ir, ir_specs, obligations

    t_start = time.perf_counter()
    print("proof obligations:", flush=True)
    results = run_obligations()
    src = certificate.sources_sha256()
    tools = certificate.toolchain()
    specs = ir_specs.function_specs()
    ir_text = ir.dumps(ir.build_ir(src, specs, tools))
    p8 = obligations.p8_ir_matches(ir_text, specs)
    results.append(p8)
    _print_result(p8, None)
    t0 = time.perf_counter()
    cas = casadi_summary()
    print(f"CasADi cross-checks ({cas['points']} points, {time.perf_counter() - t0:.2f} s):", flush=True)
    for r in obligations.cross_check_results(cas):
        results.append(r)
        _print_result(r, None)
        if r.ok:
            for c in r.checks:
                print(f"        {c['what']}", flush=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "ir.json").write_text(ir_text)
    (out_dir / "certificate.json").write_text(certificate.to_json(results, src, tools))
    (out_dir / "certificate.md").write_text(certificate.to_markdown(results, src, tools))
    casadi_c.emit(out_dir / "casadi")
    total = time.perf_counter() - t_start
    failed = [r.id for r in results if not r.ok]
    print(f"derivation total: {total:.1f} s; "
          + ("all obligations proved" if not failed else "FAILED: " + ", ".join(failed)), flush=True)
    return 0 if not failed else 1
