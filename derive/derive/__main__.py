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
    # The steps live in derive.api (the Python API); this is its CLI.
    from . import api

    if args.command == "prove":
        t0 = time.perf_counter()
        print("proof obligations:", flush=True)
        results = api.prove(verbose=True)
        for r in results:
            for f in r.findings:
                print(f"  finding {f['id']} ({f['equation']}): {f['statement']}")
        ok = all(r.ok for r in results)
        print(f"{'all obligations proved' if ok else 'SOME OBLIGATIONS FAILED'} "
              f"in {time.perf_counter() - t0:.1f} s (the CasADi cross-checks C1..C3 run in `emit`)")
        return 0 if ok else 1
    if args.command == "emit":
        return api.emit(args.out)
    if args.command == "golden":
        from . import golden

        return golden.write(args.out, args.count, args.seed)
    return 2


if __name__ == "__main__":
    _reexec_with_fixed_hash_seed()
    sys.exit(main())
