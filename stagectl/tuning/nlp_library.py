"""IPOPT on an NLP whose functions run as C compiled once into the disk cache.

An NLP of the tuners (a rollout over plant scenarios, its cost and constraints) is
evaluated by IPOPT some tens of times per solve with its gradient.  Interpreted, a
rollout's reverse-mode gradient takes about ten times the rollout; generated as C and
compiled, the cost, the constraints and their derivatives all run several times faster.
:func:`compiled_nlpsol` generates the solver's functions (``nlp_f``, ``nlp_g``,
``nlp_grad_f``, ``nlp_jac_g``, ..., what CasADi's ``generate_dependencies`` writes) and
any extra functions of the same NLP into one library, kept in the disk cache of
:mod:`stagectl.tuning.jit`, and ``nlpsol`` loads them from it.

The key is the serialised NLP (its cost, constraints and extra functions as CasADi
functions; what CasADi derives from them is fixed by its version and the options that
shape the derived functions), so a cached library loads without building the
interpreted solver or its source, and cannot be stale.  The numbers that differ between
problems of one shape (plant scenarios, references) belong in the NLP's parameters: as
constants they are in the key, and every new set compiles anew.

A large NLP compiles for tens of seconds.  ``STAGECTL_NLP_LIBRARY`` says when:

- ``background`` (the default): a library not in the cache is compiled by a background
  process (at low priority) while this run solves the caller's equivalent fast
  interpreted NLP (``fallback``: its rollout step JIT-compiled alone); the next run
  loads the library.  A run is never slower than without the library for more than the
  source's generation (a second or two) and the compile's share of the cores;
- ``now``: compiled here and now, this run waits;
- ``off``: no library; the fallback NLP.

Each path gives the same numbers (the same operations in the same order).

References
----------
.. [1] CasADi user guide, "Generating C code" (``generate_dependencies``; an NLP solver
   from a compiled library), https://web.casadi.org/docs/
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time

from .._numba_cache import _OFF, _prune, _touch
from .jit import _CACHED_FLAGS, _cached_path, _load_cached

__all__ = ["nlp_library_mode", "compiled_nlpsol"]

_MODES = ("background", "now", "off")
#: a background compile younger than this [s] is left to finish (not started again)
_BUILD_STALE = 900.0


def nlp_library_mode() -> str:
    """``"background"``, ``"now"`` or ``"off"``: ``STAGECTL_NLP_LIBRARY`` (unset or
    empty: background; ``0``, ``no``, ``false``, ``none``: off); ``"off"`` also when
    there is no C compiler or disk cache.

    Raises
    ------
    StagectlInputError
        Another value.
    """
    from .._numba_cache import kernel_dir
    from ..errors import StagectlInputError

    v = os.environ.get("STAGECTL_NLP_LIBRARY", "").strip().lower() or "background"
    if v in _OFF:
        v = "off"
    if v not in _MODES:
        raise StagectlInputError(f"STAGECTL_NLP_LIBRARY={v!r}: expected one of "
                                 f"{', '.join(_MODES)}")
    if v != "off" and (shutil.which("gcc") is None or kernel_dir() is None):
        return "off"
    return v


def compiled_nlpsol(name: str, nlp: dict, opts: dict, *, extra: tuple = (), fallback=None,
                    emit=None):
    """IPOPT on ``nlp`` with its functions compiled into the disk cache (module text).

    Parameters
    ----------
    name : str
        Solver name (and the library's file stem).
    nlp : dict
        ``{"x", "p", "f", "g"}`` of MX expressions.
    opts : dict
        ``nlpsol`` options (IPOPT's ``ipopt.*`` among them).
    extra : tuple of (str, MX)
        More functions of ``(x, p)`` to compile with it: name and expression.
    fallback : callable, optional
        ``fallback() -> (nlp, extra)``: the same NLP and extra expressions built to run
        fast interpreted; default ``nlp`` and ``extra`` themselves.
    emit : callable, optional
        A progress line when a library is compiled.

    Returns
    -------
    solver : casadi.Function
        The solver; its ``oracle()`` evaluates ``(f, g)`` at ``(x, p)``.
    functions : list of casadi.Function
        The ``extra`` functions, of ``(x, p)``, in order.
    compiled : bool
        The functions run from the library.
    """
    import casadi as ca

    mode = nlp_library_mode()
    names = [n for n, _ in extra]

    def interpreted(pair=None):
        q, ex = pair if pair is not None else (fallback() if fallback else (nlp, extra))
        fns = [ca.Function(n, [q["x"], q["p"]], [e]) for n, (_, e) in zip(names, ex)]
        return ca.nlpsol(name, "ipopt", q, dict(opts)), fns, False

    if mode == "off":
        return interpreted()
    shape = {k: opts[k] for k in ("expand", "ipopt.hessian_approximation") if k in opts}
    try:
        key = ca.Function("nlp", [nlp["x"], nlp["p"]],
                          [nlp["f"], nlp["g"]] + [e for _, e in extra]).serialize()
    except RuntimeError:
        return interpreted()
    key += repr(sorted(shape.items())) + repr(names)
    lib = _cached_path(key, name)

    def load(path):
        s = ca.nlpsol(name, "ipopt", str(path), dict(opts))
        return s, [ca.external(n, str(path)) for n in names], True

    def source():
        s0 = ca.nlpsol(name, "ipopt", nlp, dict(opts))
        # what ``generate_dependencies`` writes (the oracle and the solver's functions),
        # and the extra functions
        cg = ca.CodeGenerator("nlp.c", {"with_header": False})
        cg.add(s0.oracle())
        for k in s0.get_function():
            cg.add(s0.get_function(k))
        for n, e in extra:
            cg.add(ca.Function(n, [nlp["x"], nlp["p"]], [e]))
        return cg.dump()

    if mode == "now":
        def source_now():
            text = source()
            if emit is not None:
                emit(f"  compiling the NLP's functions to C (once, for NLPs of this shape; "
                     f"{len(text) / 1e6:.1f} MB of source, kept in the kernel cache)")
            return text

        try:
            got = _load_cached(key, name, load, source=source_now, parallel=True)
        except RuntimeError:                    # no C code for this NLP
            got = None
        return got if got is not None else interpreted()
    # background
    if lib.exists():
        try:
            got = load(lib)
            _touch(lib)                          # in use: what the pruning reads
            return got
        except RuntimeError:                     # damaged, or not this machine's
            try:
                lib.unlink()
            except OSError:
                return interpreted()
    if not _building(lib):
        try:
            text = source()
        except RuntimeError:
            return interpreted()
        if _compile_in_background(text, lib) and emit is not None:
            emit(f"  compiling the NLP's functions to C in the background (once, for NLPs "
                 f"of this shape; {len(text) / 1e6:.1f} MB of source): this run solves with "
                 "the rollout step compiled alone, the next loads the library")
    elif emit is not None:
        emit("  the NLP's library is still being compiled in the background: this run "
             "solves with the rollout step compiled alone")
    return interpreted()


def _building(lib) -> bool:
    """A background compile of ``lib`` started less than :data:`_BUILD_STALE` ago."""
    now = time.time()
    for d in lib.parent.glob(f".build-{lib.stem}-*"):
        try:
            if now - d.stat().st_mtime < _BUILD_STALE:
                return True
        except OSError:
            pass
    return False


def _compile_in_background(source: str, lib) -> bool:
    """Start a detached low-priority process compiling C ``source`` into ``lib`` (the
    kernel cache's flags; written to a temporary name, then renamed: a reader sees all
    or nothing; its build folder removed after).  False when it cannot start."""
    cc = shutil.which("gcc")
    if cc is None:
        return False
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=f".build-{lib.stem}-", dir=lib.parent)
        c_file = os.path.join(tmp, "nlp.c")
        with open(c_file, "w") as fh:
            fh.write(source)
        out = os.path.join(tmp, "nlp.so")
        nice = ["nice", "-n", "10"] if shutil.which("nice") else []
        script = ('"$@" && { sync "$OUT" 2>/dev/null || true; } && mv -f "$OUT" "$LIB"; '
                  'rm -rf "$TMP"')
        subprocess.Popen(["sh", "-c", script, "sh", *nice, cc, *_CACHED_FLAGS, "-o", out,
                          c_file], env=dict(os.environ, OUT=out, LIB=str(lib), TMP=tmp),
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL, start_new_session=True)
    except OSError:
        return False
    _prune(lib, "*.so")
    return True
