"""No stale compiled code: an edit to a function that a compiled simulator kernel
compiles in (the Stribeck law of ``nonlinear/friction.py``, used by ``sim/_kernel.py``)
reaches the simulator even with a warm numba cache.

The package is copied to a temporary directory, run once in a subprocess to fill a
shared cache, edited there, and run again against the same cache."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

# a free unit mass pushed by 5 N against Stribeck friction (Fc = 2 N, Fst = 3 N): once
# sliding fast (v >> vs) it accelerates at (5 - Fc) / m
PROBE = r"""
import json
import control as ct
import numpy as np
from stagectl.nonlinear.friction import StribeckFriction, stribeck_magnitude
from stagectl.sim import SampledPlant, simulate

class ConstantForce:
    dt = 1e-3
    inputs = ["vel"]
    outputs = ["F"]
    def reset(self):
        pass
    def step(self, t, y):
        return np.array([5.0])

sys_ = ct.ss([[0, 1], [0, 0]], [[0, 0], [1.0, 1.0]], np.eye(2), np.zeros((2, 2)),
             inputs=["F", "F_fric"], outputs=["pos", "vel"], states=["pos", "vel"])
fr = StribeckFriction("vel", "F_fric", Fc=2.0, Fst=3.0, vs=0.01)
res = simulate(SampledPlant(sys_, frictions=[fr]), ConstantForce(), 0.3, substeps=10)
slope = float(np.polyfit(res.t[100:], res["vel"][100:], 1)[0])
# the law itself, called from Python (the scalar signature the kernel compiled)
print(json.dumps({"slope": slope, "force": -float(stribeck_magnitude(1.0, 2.0, 3.0, 0.01))}))
"""


def _run(tree, cache):
    env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=tree, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_edit_of_inlined_friction_law_reaches_warm_cached_simulator(tmp_path):
    tree = tmp_path / "tree"
    shutil.copytree(REPO / "stagectl", tree / "stagectl",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copytree(REPO / "models", tree / "models")
    cache = tmp_path / "numba_cache"

    before = _run(tree, cache)
    assert before["force"] == pytest.approx(-2.0, rel=1e-12)
    assert before["slope"] == pytest.approx(3.0, rel=1e-3)
    assert any(cache.rglob("*.nbi")), "the first run should have filled the cache"

    friction = tree / "stagectl" / "nonlinear" / "friction.py"
    src = friction.read_text()
    old = "    return Fc + (Fst - Fc) * np.exp(-r * r)\n"
    assert src.count(old) == 1
    friction.write_text(src.replace(old, "    return 2.0 * Fc + (Fst - 2.0 * Fc) * np.exp(-r * r)\n"))

    after = _run(tree, cache)
    assert after["force"] == pytest.approx(-4.0, rel=1e-12)     # the Python path sees the edit
    # and so does the compiled simulator: (5 - 4) / 1 instead of the stale (5 - 2) / 1
    assert after["slope"] == pytest.approx(1.0, rel=1e-3)
    assert np.isfinite(after["slope"])
