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

__all__ = ["casadi_jit_options", "compiled_external", "compiled_nlpsol", "library_cache_available"]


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
            "jit_options": {"flags": ["-O1"], "verbose": False,
                            "directory": tempfile.gettempdir() + os.sep}}
    if derivatives:
        der = dict(opts)
    else:
        der = {"jit": False}
    opts.update(der_options=der, forward_options=der, reverse_options=der)
    return opts


#: flags of the disk-cached compiles (:func:`compiled_external`), as the JIT's
_CACHED_FLAGS = ("-O1", "-shared", "-fPIC")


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


def library_cache_available() -> bool:
    """The tuners compile their NLPs into the disk cache (:func:`compiled_nlpsol`): a C
    compiler and the cache are there, and ``STAGECTL_NLP_LIBRARY`` is not ``off`` (with
    it off, a tuner runs its rollout step JIT-compiled alone, the derivatives
    interpreted: the same numbers, several times slower, no compile of each new NLP)."""
    from .._numba_cache import _OFF, kernel_dir

    if os.environ.get("STAGECTL_NLP_LIBRARY", "").strip().lower() in _OFF:
        return False
    return shutil.which("gcc") is not None and kernel_dir() is not None


def compiled_nlpsol(name: str, nlp: dict, opts: dict, *, emit=None):
    """IPOPT on an NLP whose functions (cost, constraints, their derivatives) run as C
    compiled once into a disk-cached library (:func:`compiled_external`'s cache); the NLP
    interpreted when no library can be made.

    The solver's functions (``nlp_f``, ``nlp_g``, ``nlp_grad_f``, ``nlp_jac_g``, ...,
    what CasADi's ``generate_dependencies`` writes) are generated as C and ``nlpsol``
    loads them from the library.  The key is the serialised NLP (its cost and
    constraints as CasADi functions; what CasADi derives from them is fixed by its
    version and the options that shape the derived functions), so a cached library
    loads without building the interpreted solver or its source; the numbers that
    differ between problems of one shape (plant scenarios, references) belong in the
    NLP's parameters: as constants they are in the key, and every new set compiles anew.
    A rollout's gradient by reverse-mode AD, interpreted, takes about 10 times the
    rollout; compiled, about 5 times a rollout that is itself faster.

    Parameters
    ----------
    name : str
        Solver name (and the library's file stem).
    nlp : dict
        ``{"x", "p", "f", "g"}`` of MX or SX expressions.
    opts : dict
        ``nlpsol`` options (IPOPT's ``ipopt.*`` among them).
    emit : callable, optional
        A progress line when the library is compiled (it takes seconds, once).

    Returns
    -------
    solver : casadi.Function
        The solver; its ``oracle()`` evaluates ``(f, g)`` at ``(x, p)`` (compiled too).
    compiled : bool
        The functions run compiled.

    References
    ----------
    .. [1] CasADi user guide, "Generating C code" (``generate_dependencies``; an NLP
       solver from a compiled library), https://web.casadi.org/docs/
    """
    import casadi as ca

    # the key: the NLP itself (its serialised cost and constraints; what CasADi derives
    # from them is fixed by its version and the options that shape the derived functions)
    shape = {k: opts[k] for k in ("expand", "ipopt.hessian_approximation") if k in opts}
    try:
        key = ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]]).serialize()
    except RuntimeError:
        return ca.nlpsol(name, "ipopt", nlp, dict(opts)), False
    key += repr(sorted(shape.items()))
    made = []

    def source():
        s0 = ca.nlpsol(name, "ipopt", nlp, dict(opts))
        made.append(s0)
        # what ``generate_dependencies`` writes (the oracle and the solver's functions)
        cg = ca.CodeGenerator("nlp.c", {"with_header": False})
        cg.add(s0.oracle())
        for k in s0.get_function():
            cg.add(s0.get_function(k))
        text = cg.dump()
        if emit is not None:
            emit(f"  compiling the NLP's functions to C (once; {len(text) / 1e6:.1f} MB of "
                 "source, kept in the kernel cache)")
        return text

    try:
        s = _load_cached(key, name, lambda lib: ca.nlpsol(name, "ipopt", str(lib), dict(opts)),
                         source=source)
    except RuntimeError:                        # no C code for this NLP
        s = None
    if s is not None:
        return s, True
    return (made[0] if made else ca.nlpsol(name, "ipopt", nlp, dict(opts))), False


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


def _load_cached(key: str, stem: str, load, source=None):
    """``load(library)`` of the library keyed on ``key`` in the disk cache, compiled from
    the C source ``source()`` (default: ``key`` is the source) when not there (and again,
    once, when it does not load); None when there is no cache folder or C compiler or the
    compile fails."""
    from .._numba_cache import _prune, _touch

    lib = _cached_path(key, stem)
    cc = shutil.which("gcc")
    if lib is None or cc is None:
        return None
    for attempt in range(2):
        if not lib.exists():
            if not _compile_library(cc, key if source is None else source(), lib):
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


def _compile_library(cc: str, source: str, lib) -> bool:
    """Compile C ``source`` into the shared library ``lib`` (written atomically)."""
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=lib.parent) as tmp:
            c_file = os.path.join(tmp, "f.c")
            with open(c_file, "w") as fh:
                fh.write(source)
            out = os.path.join(tmp, "f.so")
            subprocess.run([cc, *_CACHED_FLAGS, "-o", out, c_file], check=True,
                           capture_output=True, timeout=300)
            with open(out, "rb") as fh:         # on disk before it takes the name
                os.fsync(fh.fileno())
            os.replace(out, lib)                # atomic: a reader sees all or nothing
    except (OSError, subprocess.SubprocessError):
        return False
    return True
