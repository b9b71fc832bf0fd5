"""`python -m derive <command>`.

    prove            run every proof obligation, print the table, exit 1 on failure
    emit --out DIR   prove, then write DIR/ir.json, DIR/certificate.md,
                     DIR/certificate.json and DIR/casadi/ (CasADi C, benchmarks only)
    golden --out F   50-digit reference vectors (mpmath) for the conformance tests
"""

from __future__ import annotations

import argparse
import math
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


def run_obligations(verbose: bool = True):
    from . import obligations as o

    steps = [
        o.p1_dynamics,
        o.p2_sigma_expansions,
        o.p3_backstepped,
        o.p4_main_identity,
        o.p5_bound,
        o.p6_rewrites,
        o.p7_no_inverse_rho,
    ]
    results = []
    for step in steps:
        t0 = time.perf_counter()
        r = step()
        dt = time.perf_counter() - t0
        results.append(r)
        if verbose:
            print(f"  {r.id}  {r.status:<7} {dt:6.2f} s  {r.title}", flush=True)
            for c in r.checks:
                if c["status"] != "proved":
                    print(f"        FAILED: {c['what']}", flush=True)
                    if c.get("counterexample"):
                        print(f"        residual at {c['counterexample']}", flush=True)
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

    f = sp.lambdify([m.STATE, m.GAINS], [F.v, F.q, F.r_tilde], [{"sinc": np_sinc}, "numpy"])

    def sympy_law(state, gains):
        with np.errstate(all="ignore"):
            return np.array(f(state, gains), dtype=float)

    out = casadi_check.run(law_reference=sympy_law)
    return out


def _order(x: float) -> float:
    """10^ceil(log10 x): an order-of-magnitude bound, stable across libm versions."""
    return 10.0 ** math.ceil(math.log10(x)) if x > 0 else 0.0


def emit(out_dir: Path) -> int:
    from . import casadi_c, certificate, ir

    t_start = time.perf_counter()
    print("proof obligations:", flush=True)
    results = run_obligations()
    src = certificate.sources_sha256()
    specs = ir.function_specs()
    ir_text = ir.dumps(ir.build_ir(src, specs))
    p8 = ir.p8_ir_matches(ir_text, specs)
    results.append(p8)
    print(f"  {p8.id}  {p8.status:<7}          {p8.title}", flush=True)
    t0 = time.perf_counter()
    cas = casadi_summary()
    print(
        f"CasADi cross-check: {cas['points']} points, worst relative residual "
        f"{cas['worst_relative_residual']:.3e} (tol {cas['tolerance']:.1e}), "
        f"sympy-vs-CasADi law {cas['law_max_rel_diff']:.3e}, {time.perf_counter() - t0:.2f} s",
        flush=True,
    )
    cas_cert = {
        "points": cas["points"],
        "seed": cas.get("seed", 0),
        "tolerance": cas["tolerance"],
        "worst_relative_residual": _order(cas["worst_relative_residual"]),
        "law_max_rel_diff": _order(cas["law_max_rel_diff"]),
        "passed": bool(cas["passed"]),
        "note": "residuals are stated as order-of-magnitude bounds (10^ceil(log10 x)) so that "
        "the committed file does not depend on the last bits of the platform's libm",
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "ir.json").write_text(ir_text)
    (out_dir / "certificate.json").write_text(certificate.to_json(results, cas_cert, src))
    (out_dir / "certificate.md").write_text(certificate.to_markdown(results, cas_cert, src))
    casadi_c.emit(out_dir / "casadi")
    total = time.perf_counter() - t_start
    ok = all(r.ok for r in results) and cas["passed"]
    print(f"derivation total: {total:.1f} s; {'all obligations proved' if ok else 'FAILED'}", flush=True)
    return 0 if ok else 1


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
        p8 = ir.p8_ir_matches(ir.dumps(ir.build_ir(certificate.sources_sha256(), specs)), specs)
        results.append(p8)
        print(f"  {p8.id}  {p8.status:<7}          {p8.title}", flush=True)
        for r in results:
            for f in r.findings:
                print(f"  finding {f['id']} ({f['equation']}): {f['statement']}")
        ok = all(r.ok for r in results)
        print(f"{'all obligations proved' if ok else 'SOME OBLIGATIONS FAILED'} "
              f"in {time.perf_counter() - t0:.1f} s")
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
