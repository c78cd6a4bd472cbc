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
