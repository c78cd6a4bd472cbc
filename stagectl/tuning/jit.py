"""Options of CasADi's just-in-time C compilation, shared by the tuners.

CasADi's JIT writes the generated C source and the compiled objects next to the
current working directory unless told otherwise; a run stopped before its clean-up
leaves them there.  :func:`casadi_jit_options` puts them in the system's temporary
directory (:func:`tempfile.gettempdir`) and removes them after loading.

References
----------
.. [1] J. A. E. Andersson, J. Gillis, G. Horn, J. B. Rawlings, M. Diehl, "CasADi: a
   software framework for nonlinear optimization and optimal control", Math.
   Programming Computation 11(1), 1-36, 2019 (section on code generation and JIT).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shutil
import subprocess
import sys
import tempfile

__all__ = ["casadi_jit_options", "compiled_external"]


def casadi_jit_options(name: str, *, derivatives: bool = False) -> dict:
    """Options compiling a CasADi function with the system C compiler (``"shell"``).

    Parameters
    ----------
    name : str
        Stem of the generated files (CasADi adds a unique suffix).
    derivatives : bool
        False: the function's derivatives (which CasADi derives per number of
        directions, each a compile of its own) run interpreted; True: they are
        compiled the same way.

    Returns
    -------
    dict
        Options for :class:`casadi.Function`; source and objects in the system's
        temporary directory, removed after loading.
    """
    opts = {"jit": True, "compiler": "shell", "jit_name": name, "jit_cleanup": True,
            "jit_options": {"flags": ["-O1", "-ffp-contract=off"], "verbose": False,
                            "directory": tempfile.gettempdir() + os.sep}}
    if derivatives:
        der = dict(opts)
    else:
        der = {"jit": False}
    opts.update(der_options=der, forward_options=der, reverse_options=der)
    return opts


#: flags of the disk-cached compiles (:func:`compiled_external`), as the JIT's; no fused
#: multiply-adds (gcc contracts ``a * b + c`` on targets that have them, aarch64 among
#: them), so compiled code gives the interpreted code's numbers to the last bit
_CACHED_FLAGS = ("-O1", "-ffp-contract=off", "-shared", "-fPIC")


def compiled_external(f, name: str | None = None):
    """``f`` compiled with the system C compiler into a shared library kept on disk, keyed
    on its generated C source (and the CasADi version, the platform and the flags), and
    loaded as :func:`casadi.external`; the next process with the same function loads it
    without compiling (CasADi's JIT compiles in every process).

    The library goes to a ``casadi`` folder beside the numba kernel cache's source
    versions (:func:`stagectl._numba_cache.kernel_dir`), written atomically (synced, then
    renamed); the key is the exact C source, so it cannot go stale.  A cached library
    that does not load is replaced by a fresh compile, once; a new compile removes the
    libraries no process has loaded for the kernel cache's pruning age.

    Parameters
    ----------
    f : casadi.Function
        An SX or MX function CasADi can generate C code for.
    name : str, optional
        Stem of the library's file name; default ``f.name()``.

    Returns
    -------
    casadi.Function or None
        None when there is no C compiler, the disk cache is off or unwritable, or the
        compile fails (the caller compiles in memory, or runs ``f`` interpreted).
    """
    import casadi as ca

    try:
        cg = ca.CodeGenerator(f"{f.name()}.c", {"with_header": False})
        cg.add(f)
        source = cg.dump()
    except RuntimeError:                        # no C code for this function
        return None
    return _load_cached(source, name or f.name(), lambda lib: ca.external(f.name(), str(lib)))


def _cached_path(key: str, stem: str):
    """Path of the cached library keyed on ``key`` (its C source, or what fixes it;
    None: no cache folder)."""
    from .._numba_cache import kernel_dir

    folder = kernel_dir()
    if folder is None:
        return None
    import casadi as ca

    key = hashlib.sha256("\0".join([ca.__version__, sys.platform, platform.machine(),
                                     " ".join(_CACHED_FLAGS), key])
                         .encode()).hexdigest()[:24]
    return folder.parent / "casadi" / f"{stem}-{key}.so"


def _load_cached(key: str, stem: str, load, source=None, parallel: bool = False):
    """``load(library)`` of the library keyed on ``key`` in the disk cache, compiled from
    the C source ``source()`` (default: ``key`` is the source) when not there (and again,
    once, when it does not load; ``source()`` None: not compiled); None when there is no
    cache folder or C compiler or the compile fails."""
    from .._numba_cache import _prune, _touch

    lib = _cached_path(key, stem)
    cc = shutil.which("gcc")
    if lib is None or cc is None:
        return None
    for attempt in range(2):
        if not lib.exists():
            text = key if source is None else source()
            if text is None or not _compile_library(cc, text, lib, parallel):
                return None
            _prune(lib, "*.so")
        try:
            fn = load(lib)
            _touch(lib)                          # in use: what the pruning reads
            return fn
        except RuntimeError:
            # a library that does not load (damaged, or not this machine's): compiled
            # again once, in place of it
            try:
                lib.unlink()
            except OSError:
                return None
    return None


def _compile_library(cc: str, source: str, lib, parallel: bool = False) -> bool:
    """Compile C ``source`` into the shared library ``lib`` (written atomically);
    ``parallel``: by link-time optimisation in as many jobs as the machine has cores
    (``-flto=auto``: gcc's back end, most of a large source's compile, runs on parts of
    it at once; the code and its numbers are the same), without when that fails."""
    if parallel and _compile(cc, source, lib, ("-flto=auto",)):
        return True
    return _compile(cc, source, lib, ())


def _compile(cc: str, source: str, lib, extra: tuple) -> bool:
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            c_file = os.path.join(tmp, "f.c")
            with open(c_file, "w") as fh:
                fh.write(source)
            out = os.path.join(tmp, "f.so")
            subprocess.run([cc, *_CACHED_FLAGS, *extra, "-o", out, c_file], check=True,
                           capture_output=True, timeout=300)
            with open(out, "rb") as fh:         # on disk before it takes the name
                os.fsync(fh.fileno())
            os.replace(out, lib)                # atomic: a reader sees all or nothing
    except (OSError, subprocess.SubprocessError):
        return False
    return True
