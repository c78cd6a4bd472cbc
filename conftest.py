"""Root pytest configuration: a fresh compiled-code cache for every test run.

numba's ``cache=True`` keys a cached kernel on its own source file only.  A kernel
loaded from a cache written before an edit to a function it compiles in (from another
module) would run the old code, so the tests would not test the working tree.  This
file is loaded by pytest before any test module imports stagectl (hence numba), and
points ``NUMBA_CACHE_DIR`` at a new temporary directory, removed at exit.
"""

import atexit
import os
import shutil
import sys
import tempfile

_CACHE_DIR = tempfile.mkdtemp(prefix="stagectl-test-numba-")
os.environ["NUMBA_CACHE_DIR"] = _CACHE_DIR
atexit.register(shutil.rmtree, _CACHE_DIR, ignore_errors=True)
if "numba" in sys.modules:                  # imported by a plugin: repoint its config too
    sys.modules["numba"].config.CACHE_DIR = _CACHE_DIR


def pytest_report_header(config):
    return f"numba cache (fresh for this run): {_CACHE_DIR}"
