"""No stale compiled code, and no needless compilation.

The simulator's generated kernels are cached on disk keyed on the source of the whole
stagectl package (:mod:`stagectl._numba_cache`).  An edit to a function that a kernel
compiles in from another module (the Stribeck law of ``nonlinear/friction.py``, used by
the generated substep loop; ``pid_step`` of ``control/pid.py``, called by the PID
controller kernel the generated closed loop calls) reaches the simulator even with a
warm numba cache; an unchanged package loads its kernels instead of compiling them.

The package is copied to a temporary directory, run in a new process to fill a cache,
then edited there (a module outside the package, then the package) and run in a new
process again against the same cache after each edit."""

import json
import os
import shutil
import signal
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
# a compiled PID loop (kp = 1, the plant at rest at 0, set-point 1): first drive kp * 1,
# through a user's amplifier element (user_amp.py, outside the package, which calls
# user_gain.py): F = gain * u with the gain 2
from stagectl.control import DiscretePID, PIDController
from stagectl.plants.elements import PlantElement
from user_amp import amplifier
amp = PlantElement(amplifier, "input", inputs=["u"], outputs=["F"], params=[2.0])
pid = PIDController(DiscretePID(1.0, dt=1e-3), measure="pos", drive="u", reference=1.0)
res_pid = simulate(SampledPlant(sys_, elements=[amp]), pid, 0.01, substeps=2)
from stagectl import _numba_cache as _cache
from stagectl.nonlinear.friction import stribeck_update
# the element law called from Python (a kernel cached on the package's source)
slide = float(stribeck_update(1.0, (2.0, 3.0, 0.01))[0])
# the law itself, called from Python (the scalar signature the kernel compiled)
print(json.dumps({"slope": slope, "force": -float(stribeck_magnitude(1.0, 2.0, 3.0, 0.01)),
                  "slide": slide, "law_loaded": sum(stribeck_update.stats.cache_hits.values()),
                  "u0": float(res_pid.inputs["u"][0]), "F0": float(res_pid.signals["F"][0]),
                  "kernels": _cache.stats()}))
"""
USER_AMP = """from numba import njit
from user_gain import gain

@njit
def amplifier(t, dt, w, x, p, z):
    z[0] = gain(p[0]) * w[0]
"""
USER_GAIN = """from numba import njit

@njit
def gain(g):
    return 1.0 * g
"""


# Each run of PROBE is a new process as far as stagectl and numba's compiled code go: a
# child forked from a process that has imported numpy, numba and python-control only (so
# that their import, most of a run's time besides compiling, is paid once, not three
# times) and compiled numba's versions of a few numpy calls (below); stagectl, its
# kernels and the generated modules are imported and compiled by each child.
DRIVER = r"""
import os
import sys
import traceback

import control
import numba
import numpy

assert not any(m.startswith(("stagectl", "_stagectl")) for m in sys.modules)


# numba's own implementations of the numpy calls the generated closed loop makes (its
# Cv = C[fvel, :] copy and W = Cv @ Bf, np.zeros, min/max), compiled once here: each
# child would compile them again (about 1 s), and none of them is stagectl code or the
# user's, so what the runs load, compile and see of an edit is the same
@numba.njit
def _numpy_calls(a, idx, lo, hi):
    w = numpy.ascontiguousarray(a[idx, :]) @ a
    return w, numpy.zeros(a.shape[0]), numpy.zeros((2, 2)), min(max(lo, 0.0), hi)


_numpy_calls(numpy.eye(2), numpy.arange(2), 0.0, 1.0)
probe = compile(sys.argv[1], "<probe>", "exec")
for out in sys.stdin:
    sys.stdout.flush()
    sys.stderr.flush()
    pid = os.fork()
    if pid == 0:
        code = 0
        try:
            sys.stdout = open(out.strip(), "w")
            exec(probe, {"__name__": "__main__"})
            sys.stdout.close()
        except BaseException:
            traceback.print_exc()
            code = 1
        sys.stderr.flush()
        os._exit(code)
    print(os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]), flush=True)
"""


class _Runs:
    """Runs of PROBE in ``tree`` against the numba cache folder ``cache``."""

    def __init__(self, tree, cache):
        env = {**os.environ, "PYTHONPATH": str(tree), "NUMBA_CACHE_DIR": str(cache)}
        self.tree, self.log = tree, tree / "driver.log"
        with self.log.open("w") as err:
            self.proc = subprocess.Popen([sys.executable, "-c", DRIVER, PROBE], cwd=tree,
                                         env=env, stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=err, text=True,
                                         start_new_session=True)
        self.n = 0

    def __call__(self):
        import select

        self.n += 1
        out = self.tree / f"run{self.n}.json"
        self.proc.stdin.write(f"{out}\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], 300)
        status = self.proc.stdout.readline().strip() if ready else "timed out"
        assert status == "0", f"run {self.n}: {status}\n{self.log.read_text()}"
        return json.loads(out.read_text().strip().splitlines()[-1])

    def close(self):
        self.proc.stdin.close()
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:            # a run that hangs: it and the driver
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()
        self.proc.stdout.close()


def _edit(path, old, new):
    src = path.read_text()
    assert src.count(old) == 1, f"{path.name}: the line to edit is not there once"
    path.write_text(src.replace(old, new))


def test_edit_of_inlined_functions_reaches_warm_cached_simulator(tmp_path):
    tree = tmp_path / "tree"
    shutil.copytree(REPO / "stagectl", tree / "stagectl",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copytree(REPO / "models", tree / "models")
    (tree / "user_amp.py").write_text(USER_AMP)
    (tree / "user_gain.py").write_text(USER_GAIN)
    run = _Runs(tree, tmp_path / "numba_cache")
    try:
        _edit_and_check(tree, tmp_path / "numba_cache", run)
    finally:
        run.close()


def _edit_and_check(tree, cache, run):
    before = run()
    assert before["force"] == pytest.approx(-2.0, rel=1e-12)
    assert before["slope"] == pytest.approx(3.0, rel=1e-3)
    assert before["u0"] == pytest.approx(1.0, rel=1e-12)
    assert before["F0"] == pytest.approx(2.0, rel=1e-12)
    assert before["slide"] == pytest.approx(-2.0, rel=1e-12) and before["law_loaded"] == 0
    assert any(cache.rglob("*.nbi")), "the first run should have filled the cache"
    # the substep loop (Python-path controller) and the closed loop: both on disk
    assert before["kernels"]["on_disk"] == 2 and before["kernels"]["compiled"] == 2

    # an edit outside the package, in a module the user's element calls: the closed loop
    # follows it; the substep loop of the Python-path run, unchanged, is loaded, not compiled
    _edit(tree / "user_gain.py", "    return 1.0 * g\n", "    return 5.0 * g\n")
    user = run()
    assert user == {**before, "F0": pytest.approx(10.0, rel=1e-12), "law_loaded": 1,
                    "kernels": {"built": 2, "on_disk": 2, "loaded": 1, "compiled": 1}}

    _edit(tree / "stagectl" / "nonlinear" / "friction.py",
          "    return Fc + (Fst - Fc) * np.exp(-r * r)\n",
          "    return 2.0 * Fc + (Fst - 2.0 * Fc) * np.exp(-r * r)\n")
    _edit(tree / "stagectl" / "control" / "pid.py",
          "    p = params[P_KP] * (params[P_B] * r - y)\n",
          "    p = 3.0 * params[P_KP] * (params[P_B] * r - y)\n")

    after = run()
    assert after["force"] == pytest.approx(-4.0, rel=1e-12)     # the Python path sees the edit
    assert after["slide"] == pytest.approx(-4.0, rel=1e-12) and after["law_loaded"] == 0
    # and so does the compiled simulator: (5 - 4) / 1 instead of the stale (5 - 2) / 1
    assert after["slope"] == pytest.approx(1.0, rel=1e-3)
    # and the closed loop through the controller kernel: 3 kp instead of the stale kp
    assert after["u0"] == pytest.approx(3.0, rel=1e-12)
    # and the user's element through the helper module it calls: 5 x 2 x 3 instead of 2 x 3
    assert after["F0"] == pytest.approx(30.0, rel=1e-12)
    assert after["kernels"]["loaded"] == 0 and after["kernels"]["compiled"] == 2


def test_kernels_compiling_in_other_modules_are_keyed_on_the_whole_package(tmp_path):
    # stribeck_update compiles in V_STICK of plants/elements.py: numba's own cache=True
    # would stamp it with friction.py alone; its stamp holds the package's source key
    from stagectl import _numba_cache
    from stagectl.nonlinear.friction import stribeck_update
    from stagectl.nonlinear.preisach import _identify, _inverse

    for kernel in (stribeck_update, _identify._regressor_kernel, _inverse._inverse_kernel,
                   _inverse._trial):
        stamp = kernel._cache._cache_file._source_stamp
        assert isinstance(stamp, tuple) and stamp[1] == _numba_cache.source_key()
    # the key of a copy of the package is the same; one edited byte in any file changes it
    copy = tmp_path / "stagectl"
    shutil.copytree(REPO / "stagectl", copy, ignore=shutil.ignore_patterns("__pycache__"))
    assert _numba_cache.source_key(copy) == _numba_cache.source_key()
    edited = tmp_path / "edited" / "stagectl"           # (a key is computed once per folder)
    shutil.copytree(copy, edited)
    _edit(edited / "plants" / "elements.py", "V_STICK = 1e-9\n", "V_STICK = 2e-9\n")
    assert _numba_cache.source_key(edited) != _numba_cache.source_key()


def test_every_disk_cached_kernel_of_the_package_is_keyed_on_the_package():
    # numba's cache=True alone is stale-safe only for a kernel that compiles in nothing
    # from another module (pid_step's offsets, the PID kernel inside the PZT loop, ...);
    # the one rule: every dispatcher of the package with a disk cache has the package key
    import importlib
    import pkgutil

    import stagectl
    from numba.core.registry import CPUDispatcher

    from stagectl import _numba_cache

    key, seen = _numba_cache.source_key(), []
    for mod in pkgutil.walk_packages(stagectl.__path__, "stagectl."):
        if mod.name.endswith("__main__"):              # runs the CLI when imported
            continue
        try:
            m = importlib.import_module(mod.name)
        except ImportError:                             # an optional extra (FEA, sweeps)
            continue
        for name, obj in vars(m).items():
            if (isinstance(obj, CPUDispatcher) and obj.py_func.__module__ == m.__name__
                    and obj._cache.__class__.__name__ != "NullCache"):
                seen.append(f"{m.__name__}.{name}")
                stamp = obj._cache._cache_file._source_stamp
                assert isinstance(stamp, tuple) and stamp[1] == key, seen[-1]
    assert {"stagectl.control.pid.pid_step", "stagectl.stages.pzt_xy.feedforward._ffpid_kernel",
            "stagectl.nonlinear.friction.stribeck_update"} <= set(seen)
    import re

    for path in (REPO / "stagectl").rglob("*.py"):                # no decorator of its own
        assert not re.search(r"jit\([^)]*cache\s*=\s*True", path.read_text(encoding="utf-8")), path


def test_a_new_source_version_prunes_folders_unused_for_two_weeks(tmp_path):
    from stagectl import _numba_cache

    old, recent = tmp_path / "src-old", tmp_path / "src-recent"
    for d in (old, recent):
        d.mkdir()
        (d / "k_x.py").write_text("x = 1\n")
    ages = {old: _numba_cache._PRUNE_AGE + 3600, recent: _numba_cache._PRUNE_AGE - 3600}
    for d, age in ages.items():
        t = os.path.getmtime(d) - age
        os.utime(d, (t, t))
    _numba_cache._write_once(tmp_path / "src-new" / "k_y.py", "y = 2\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["src-new", "src-recent"]
    assert (tmp_path / "src-new" / "k_y.py").read_text() == "y = 2\n"
