"""`python -m derive emit` fails, naming the output, the point and both values,
when one of the two transcriptions of the law is changed in a way that keeps
dV/dt = -W true (the change P1..P8 cannot see). Runs the real command on a
copy of derive/ with model.py mutated (~1-2 minutes)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

DERIVE_DIR = Path(__file__).resolve().parents[1]

# A skew coupling q += e1/1000, r~ += e2/1000 in eq:pitch_ctrl / eq:yaw_ctrl:
# dV/dt gains e2 e1/1000 - e1 e2/1000 = 0.
RETURN = "    return v_law, q_law, r_law\n"
SKEW = "    q_law, r_law = q_law + e1 / 1000, r_law + e2 / 1000\n"


def test_emit_fails_on_an_identity_preserving_change_to_the_sympy_law(tmp_path):
    copy = tmp_path / "derive"
    shutil.copytree(DERIVE_DIR / "derive", copy / "derive",
                    ignore=shutil.ignore_patterns("__pycache__"))
    for pins in ("pyproject.toml", "requirements.lock"):
        shutil.copy(DERIVE_DIR / pins, copy / pins)
    model = copy / "derive" / "model.py"
    text = model.read_text()
    assert text.count(RETURN) == 1
    model.write_text(text.replace(RETURN, SKEW + RETURN))
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=str(copy), PYTHONHASHSEED="0")
    proc = subprocess.run(
        [sys.executable, "-m", "derive", "emit", "--out", str(out)],
        cwd=copy, env=env, capture_output=True, text=True, timeout=900,
    )
    log = proc.stdout + proc.stderr
    assert proc.returncode == 1, log
    for pid in ("P1", "P2", "P3", "P4", "P5", "P6", "P7", "P8", "C2", "C3"):
        assert f"  {pid}  proved" in log, (pid, log)
    assert "  C1  failed" in log, log
    assert "FAILED: max relative difference" in log
    assert " at (rho=" in log and "sympy " in log and "CasADi " in log
    assert "derivation total" in log and "FAILED: C1" in log
