"""50-digit reference vectors for the conformance tests (`python -m derive golden`).

The printed law (eq:v_ctrl, eq:pitch_ctrl, eq:yaw_ctrl), V (eq:V_def) and e1, e2
are evaluated with mpmath at 60 working digits from the *printed* formulas (not
the trig-eliminated form the shipped code uses), with sigma1/sigma2 taken from
eq:sigma1_def/eq:sigma2_def and, exactly at a = 0, from their continuous
extensions cos b and -sin b. States are float64 numbers (what the Rust code
receives), written with repr() so they round-trip exactly; outputs are written
with 25 significant digits.
"""

from __future__ import annotations

import csv
import math
import random
from pathlib import Path

import mpmath
import sympy as sp

from . import model as m

COLUMNS = ["kind", "rho", "delta", "gamma", "zeta", "theta", "k1", "k2", "k3", "k4", "k5",
           "v", "q", "r_tilde", "r", "V", "e1", "e2"]
E_SPECIAL = [0.0, 1e-16, -1e-16, 1e-12, -1e-12, 1e-8, -1e-8, 1e-4, -1e-4]
PAPER_GAINS = (0.6, 0.5, 0.25, 1.0, 0.5)


class Sig1(sp.Function):
    """eq:sigma1_def, evaluated by mpmath with its limit at a = 0."""


class Sig2(sp.Function):
    """eq:sigma2_def, evaluated by mpmath with its limit at a = 0."""


def _sig1(a, b):
    return mpmath.cos(b) if a == 0 else (mpmath.sin(a - b) + mpmath.sin(b)) / a


def _sig2(a, b):
    return -mpmath.sin(b) if a == 0 else (mpmath.cos(b) - mpmath.cos(a - b)) / a


def evaluator():
    P = m.printed(sigma1_fn=Sig1, sigma2_fn=Sig2)
    outs = [P.v, P.q, P.r_tilde, P.r_tilde * sp.cos(m.theta), P.V, P.e1, P.e2]
    return sp.lambdify([m.STATE, m.GAINS], outs, [{"Sig1": _sig1, "Sig2": _sig2}, "mpmath"])


def sample_states(count: int, seed: int):
    """(kind, state, gains) triples covering D: generic, near-singular shells,
    and special e1, e2 values."""
    rng = random.Random(seed)
    half_pi = math.pi / 2
    out = []
    for i in range(count):
        gains = PAPER_GAINS if i % 3 else tuple(math.exp(rng.uniform(math.log(0.1), math.log(10))) for _ in range(5))
        kind = "rho0" if i % 25 == 0 else ("generic", "shell", "e-special")[i % 3]
        rho = 10 ** rng.uniform(-3, 2) if rng.random() < 0.9 else rng.uniform(0, 100)
        delta, gamma, theta = (rng.uniform(-20, 20) for _ in range(3))
        zeta = rng.uniform(-1, 1) * (half_pi - 1e-9)
        if kind == "shell":
            zeta = math.copysign(half_pi - 10 ** rng.uniform(-9, -1), rng.uniform(-1, 1))
        if kind == "rho0":
            rho = 0.0
        if kind == "e-special":
            k2, k3 = gains[1], gains[2]
            if rng.random() < 0.1:
                delta, gamma = 0.0, 0.0  # e1 exactly 0
            else:
                gamma = -math.atan(k2 * delta * math.cos(zeta)) + rng.choice(E_SPECIAL)
            eta = (k3 * math.sin(zeta) + math.tan(zeta)) / math.sqrt(1 + (k2 * delta * math.cos(zeta)) ** 2)
            theta = -math.atan(eta) + rng.choice(E_SPECIAL)
        out.append((kind, (rho, delta, gamma, zeta, theta), gains))
    return out


def write(path: Path, count: int, seed: int) -> int:
    f = evaluator()
    rows = []
    with mpmath.workdps(60):
        for kind, state, gains in sample_states(count, seed):
            vals = f([mpmath.mpf(x) for x in state], [mpmath.mpf(k) for k in gains])
            rows.append([kind, *[repr(float(x)) for x in state], *[repr(float(k)) for k in gains],
                         *[mpmath.nstr(x, 25, min_fixed=0, max_fixed=0) for x in vals]])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as fh:
        fh.write(f"# made by: python -m derive golden --out {path.as_posix()} --count {count} --seed {seed}\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(COLUMNS)
        w.writerows(rows)
    tmp.replace(path)
    print(f"wrote {len(rows)} reference vectors to {path}")
    return 0
