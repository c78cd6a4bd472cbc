"""Root pytest configuration: a compiled-code cache keyed on the package's source.

numba's ``cache=True`` keys a cached kernel on its own source file only.  A kernel
loaded from a cache written before an edit to a function it compiles in (from another
module) would run the old code, so the tests would not test the working tree.  This
file is loaded by pytest before any test module imports stagectl (hence numba), and
points ``NUMBA_CACHE_DIR`` at a directory named by a hash of every ``.py`` file of the
stagectl package (:func:`stagectl._numba_cache.source_key`, the key of the simulator's
own kernel cache), under ``.pytest_cache/`` of the repository:

- an edit of any stagectl source gives a new directory, so every kernel is compiled
  afresh from the code under test;
- a second run on unchanged sources loads the kernels the first one compiled, and the
  pytest-xdist workers of a run (``-n 2``) share them.

Older directories are removed (the newest few are kept).  ``STAGECTL_TEST_FRESH_CACHE=1``
gives the run a new empty cache instead, removed at exit (a cold run).
"""

import atexit
import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path

_ROOT = Path(__file__).resolve().parent
_KEEP = 3                                    # cache directories kept besides this one


def _source_key() -> str:
    # the library's own key function, loaded from its file alone (importing stagectl.sim
    # would import numba before NUMBA_CACHE_DIR is set)
    spec = importlib.util.spec_from_file_location("_stagectl_cache_key",
                                                  _ROOT / "stagectl" / "_numba_cache.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.source_key(_ROOT / "stagectl")


def _keyed_cache_dir() -> str:
    base = _ROOT / ".pytest_cache" / "stagectl-numba"
    key = f"{_source_key()[:20]}-py{sys.version_info[0]}{sys.version_info[1]}"
    path = base / key
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:                          # a read-only checkout: the same key in /tmp
        base = Path(tempfile.gettempdir()) / f"stagectl-numba-{os.getuid()}"
        base.mkdir(mode=0o700, exist_ok=True)
        st = base.stat()
        if st.st_uid != os.getuid() or st.st_mode & 0o022:   # not ours alone: never load it
            base = Path(tempfile.mkdtemp(prefix="stagectl-numba-"))
        path = base / key
        path.mkdir(parents=True, exist_ok=True)
    os.utime(path)                           # newest first when pruning
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        old = sorted((p for p in base.iterdir() if p.is_dir() and p != path),
                     key=lambda p: p.stat().st_mtime, reverse=True)
        for p in old[_KEEP:]:
            shutil.rmtree(p, ignore_errors=True)
    return str(path)


_SHARED = "STAGECTL_TEST_NUMBA_CACHE"        # "<controller pid>:<directory>"
_pid, _, _dir = os.environ.get(_SHARED, "").partition(":")
_FRESH = os.environ.get("STAGECTL_TEST_FRESH_CACHE", "") not in ("", "0")
if (os.environ.get("PYTEST_XDIST_WORKER") and _pid == str(os.getppid())
        and os.path.isdir(_dir)):
    _CACHE_DIR = _dir                        # an xdist worker of this run's controller
else:
    if _FRESH:
        _CACHE_DIR = tempfile.mkdtemp(prefix="stagectl-test-numba-")
        atexit.register(shutil.rmtree, _CACHE_DIR, ignore_errors=True)
    else:
        _CACHE_DIR = _keyed_cache_dir()
    os.environ[_SHARED] = f"{os.getpid()}:{_CACHE_DIR}"
os.environ["NUMBA_CACHE_DIR"] = _CACHE_DIR
os.environ.pop("STAGECTL_KERNEL_CACHE", None)  # the kernels go under NUMBA_CACHE_DIR
# The VCM tuners' NLPs run their rollout step JIT-compiled alone (as without a disk
# cache): each test poses an NLP of its own shape, and compiling its library (seconds)
# would cost more than it saves; the test of the compiled NLP library turns it on and
# checks that it solves the same, bit for bit.
os.environ["STAGECTL_NLP_LIBRARY"] = "off"
if "numba" in sys.modules:                  # imported by a plugin: repoint its config too
    sys.modules["numba"].config.CACHE_DIR = _CACHE_DIR


# One BLAS thread per test process.  The two xdist workers keep both cores busy, and
# OpenBLAS's threads, woken for small matrices too (a 9x9 matrix exponential, a 2x2
# solve), then wait for a core for a scheduler time slice: a 9x9 ``expm`` took 8 ms with
# two threads on the loaded machine against 0.02 ms with one, and the suite spent about
# a quarter more CPU.  Set before numpy is imported (the workers inherit it); a user's
# own setting of any of the three is kept, and then nothing is limited at run time.
_BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_USER_BLAS = [v for v in _BLAS_THREADS if v in os.environ]
for _v in _BLAS_THREADS:
    os.environ.setdefault(_v, "1")
if "numpy" in sys.modules and not _USER_BLAS:   # imported by a plugin: limit it at run time
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        pass
    else:
        threadpool_limits(1, user_api="blas")


def pytest_report_header(config):
    kind = "fresh for this run" if _FRESH else "keyed on the stagectl sources"
    blas = ", ".join(f"{v}={os.environ[v]}" for v in _BLAS_THREADS)
    return [f"numba cache ({kind}): {_CACHE_DIR}", f"BLAS threads: {blas}"]


# ``-n 2 --dist loadgroup`` sends each group of tests to one worker.  Each test module is
# a group of its own (its module-scoped fixtures, e.g. a Dask cluster or a quick
# experiment, are built once per run, not once per worker), except the modules that run
# the VCM loops through the simulator: they need the same generated kernels (one per
# plant size and controller), so they form one group, and in a cold run each of those
# kernels compiles once, not once on each worker at the same time (a warm run loads
# them from the cache).
_VCM_LOOP_MODULES = {"test_cascade.py", "test_cli_vcm.py", "test_sim.py", "test_examples.py",
                     "test_loops.py", "test_tuning_cascade.py", "test_robust_control.py"}
_VCM_GROUP = "vcm-loop-kernels"
# Groups handed out first, costliest first (CPU seconds of a run, measured), so that
# the many short modules fill the workers up at the end; the others follow in their
# collection order.
_COSTLY_FIRST = [_VCM_GROUP, "test_sweep.py", "test_pzt_control.py", "test_pzt_tuning.py",
                 "test_compiled_cache.py", "test_plant_elements.py", "test_tuning.py",
                 "test_hysteresis_cli.py", "test_contracts.py", "test_fea.py",
                 "test_params_and_cli.py", "test_flexure_stage.py", "test_stage_registry.py"]


def _group(item):
    name = item.path.name
    return _VCM_GROUP if name in _VCM_LOOP_MODULES else str(item.path)


def pytest_configure(config):
    if getattr(config.option, "dist", "no") == "loadgroup":
        config.option.loadscopereorder = False      # keep the order set below


def pytest_collection_modifyitems(config, items):
    if not config.pluginmanager.hasplugin("xdist"):
        return
    import pytest

    for item in items:
        item.add_marker(pytest.mark.xdist_group(_group(item)))
    if hasattr(config, "workerinput"):          # an xdist worker: its order is the queue's
        rank = {name: i for i, name in enumerate(_COSTLY_FIRST)}
        last = len(rank)
        items.sort(key=lambda it: rank.get(_group(it) if _group(it) == _VCM_GROUP
                                           else it.path.name, last))
