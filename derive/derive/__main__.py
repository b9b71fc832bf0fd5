"""`python -m derive <command>`.

    prove            run the exact proof obligations P1..P8, print the table, exit 1 on failure
    emit --out DIR   P1..P8, then the CasADi cross-checks C1..C3 (all gating), then write
                     DIR/ir.json, DIR/certificate.md, DIR/certificate.json and DIR/casadi/
                     (CasADi C, benchmarks only); exit 1 if any obligation failed
    golden --out F   50-digit reference vectors (mpmath) for the conformance tests
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path


def _reexec_with_fixed_hash_seed() -> None:
    # sympy's cse and set iteration depend on string hashing; fix it so the
    # IR and the certificate are byte-identical from run to run.
    if os.environ.get("PYTHONHASHSEED") != "0":
        env = dict(os.environ, PYTHONHASHSEED="0")
        os.execve(sys.executable, [sys.executable, "-m", "derive", *sys.argv[1:]], env)


def _print_result(r, seconds: float | None) -> None:
    t = f"{seconds:6.2f} s" if seconds is not None else " " * 8
    print(f"  {r.id}  {r.status:<7} {t}  {r.title}", flush=True)
    for c in r.checks:
        if c["status"] == "failed":
            print(f"        FAILED: {c['what']}", flush=True)
            if c.get("counterexample"):
                print(f"        residual at {c['counterexample']}", flush=True)


def run_obligations(verbose: bool = True):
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
    import numpy as np
    import sympy as sp

    from . import casadi_check
    from . import model as m

    from . import fast_forms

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
    from . import casadi_c, certificate, ir, obligations

    t_start = time.perf_counter()
    print("proof obligations:", flush=True)
    results = run_obligations()
    src = certificate.sources_sha256()
    tools = certificate.toolchain()
    specs = ir.function_specs()
    ir_text = ir.dumps(ir.build_ir(src, specs, tools))
    p8 = ir.p8_ir_matches(ir_text, specs)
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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m derive", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("prove", help="run the proof obligations and print their status")
    p_emit = sub.add_parser("emit", help="prove, then write the IR, certificate and CasADi C")
    p_emit.add_argument("--out", type=Path, required=True, help="output directory")
    p_gold = sub.add_parser("golden", help="write 50-digit reference vectors (CSV)")
    p_gold.add_argument("--out", type=Path, required=True)
    p_gold.add_argument("--count", type=int, default=2400)
    p_gold.add_argument("--seed", type=int, default=20261213)
    args = parser.parse_args(argv)

    if args.command == "prove":
        from . import ir, certificate

        t0 = time.perf_counter()
        print("proof obligations:", flush=True)
        results = run_obligations()
        specs = ir.function_specs()
        p8 = ir.p8_ir_matches(
            ir.dumps(ir.build_ir(certificate.sources_sha256(), specs, certificate.toolchain())), specs
        )
        results.append(p8)
        _print_result(p8, None)
        for r in results:
            for f in r.findings:
                print(f"  finding {f['id']} ({f['equation']}): {f['statement']}")
        ok = all(r.ok for r in results)
        print(f"{'all obligations proved' if ok else 'SOME OBLIGATIONS FAILED'} "
              f"in {time.perf_counter() - t0:.1f} s (the CasADi cross-checks C1..C3 run in `emit`)")
        return 0 if ok else 1
    if args.command == "emit":
        return emit(args.out)
    if args.command == "golden":
        from . import golden

        return golden.write(args.out, args.count, args.seed)
    return 2


if __name__ == "__main__":
    _reexec_with_fixed_hash_seed()
    sys.exit(main())
