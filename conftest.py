"""Root pytest configuration: a fresh compiled-code cache for every test run.

numba's ``cache=True`` keys a cached kernel on its own source file only.  A kernel
loaded from a cache written before an edit to a function it compiles in (from another
module) would run the old code, so the tests would not test the working tree.  This
file is loaded by pytest before any test module imports stagectl (hence numba), and
points ``NUMBA_CACHE_DIR`` at a new temporary directory, removed at exit.

Under pytest-xdist (``-n 2``) the controlling process makes the directory and its
workers (its direct children, started after this file ran there) share it, so a kernel
one worker compiled and cached is loaded by the other instead of compiled again; it is
still new for the run.
"""

import atexit
import os
import shutil
import sys
import tempfile

_SHARED = "STAGECTL_TEST_NUMBA_CACHE"        # "<controller pid>:<directory>"
_pid, _, _dir = os.environ.get(_SHARED, "").partition(":")
if (os.environ.get("PYTEST_XDIST_WORKER") and _pid == str(os.getppid())
        and os.path.isdir(_dir)):
    _CACHE_DIR = _dir                        # an xdist worker of this run's controller
else:
    _CACHE_DIR = tempfile.mkdtemp(prefix="stagectl-test-numba-")
    os.environ[_SHARED] = f"{os.getpid()}:{_CACHE_DIR}"
    atexit.register(shutil.rmtree, _CACHE_DIR, ignore_errors=True)
os.environ["NUMBA_CACHE_DIR"] = _CACHE_DIR
if "numba" in sys.modules:                  # imported by a plugin: repoint its config too
    sys.modules["numba"].config.CACHE_DIR = _CACHE_DIR


def pytest_report_header(config):
    return f"numba cache (fresh for this run): {_CACHE_DIR}"


# ``-n 2 --dist loadgroup`` sends each group of tests to one worker.  Each test module is
# a group of its own (its module-scoped fixtures, e.g. a Dask cluster or a quick
# experiment, are built once per run, not once per worker), except the modules that run
# the VCM loops through the simulator: they need the same generated kernels (one per
# plant size and controller, compiled on first use in a process and never cached on
# disk), so they form one group and each of those kernels compiles once per run.
_VCM_LOOP_MODULES = {"test_cascade.py", "test_cli_vcm.py", "test_sim.py", "test_examples.py",
                     "test_loops.py", "test_tuning_cascade.py", "test_robust_control.py"}
_VCM_GROUP = "vcm-loop-kernels"
# Groups handed out first, costliest first (CPU seconds of a run, measured), so that
# the many short modules fill the workers up at the end; the others follow in their
# collection order.
_COSTLY_FIRST = [_VCM_GROUP, "test_sweep.py", "test_pzt_control.py", "test_tuning.py",
                 "test_contracts.py", "test_compiled_cache.py", "test_hysteresis_cli.py",
                 "test_stage_registry.py"]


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
