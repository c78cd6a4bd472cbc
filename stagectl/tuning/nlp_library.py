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
  loads the library.  Inside :func:`compiles_on_success` the compiles start when the
  block ends without an exception (a run that fails compiles nothing).  A run is never slower than without the library for more than the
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

import contextlib
import contextvars
import os
import shutil
import subprocess
import tempfile
import time

from .._numba_cache import _OFF, _prune
from .jit import _cached_path, _load_cached

__all__ = ["nlp_library_mode", "compiled_nlpsol", "compiles_on_success"]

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
        raise StagectlInputError(f"STAGECTL_NLP_LIBRARY={v!r}: expected background, now or "
                                 f"off (or one of {', '.join(sorted(_OFF))} for off)")
    if v != "off" and (shutil.which("gcc") is None or kernel_dir() is None):
        return "off"
    return v


def compiled_nlpsol(name: str, nlp: dict, opts: dict, *, extra: tuple = (), fallback=None,
                    emit=None, interpret=False):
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
    interpret : bool
        Interpreted whatever :func:`nlp_library_mode` says (``fallback``'s NLP when
        given, else ``nlp``).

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

    mode = "off" if interpret else nlp_library_mode()
    names = [n for n, _ in extra]

    def interpreted(pair=None):
        q, ex = pair if pair is not None else (fallback() if fallback else (nlp, extra))
        fns = [ca.Function(n, [q["x"], q["p"]], [e]) for n, (_, e) in zip(names, ex)]
        return ca.nlpsol(name, "ipopt", q, dict(opts)), fns, False

    if mode == "off":
        return interpreted()
    # every option that shapes the derived functions: all but IPOPT's own (its Hessian
    # approximation aside), printing and the callback
    shape = {k: v for k, v in opts.items()
             if (not k.startswith("ipopt.") or k == "ipopt.hessian_approximation")
             and k not in ("print_time", "iteration_callback")}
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
                emit(f"  compiling the NLP's functions to C (once, for this NLP; "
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
            got = _load_cached(key, name, load, source=lambda: None)
        except RuntimeError:
            got = None
        if got is not None:
            return got
    failed = lib.parent / f".failed-{lib.stem}"
    if failed.exists():
        if emit is not None:
            emit("  the NLP's library failed to compile before: this run solves without it "
                 f"(STAGECTL_NLP_LIBRARY=now compiles it here and reports; or remove {failed.name} "
                 "from the kernel cache's casadi folder)")
        return interpreted()
    if _building(lib.parent):
        if emit is not None:
            emit("  an NLP library is being compiled in the background: this run solves "
                 "without one")
        return interpreted()
    def start():
        # the C source is generated here, when the compile starts (inside
        # compiles_on_success: after the run, out of its time)
        try:
            text = source()
        except RuntimeError:                    # no C code for this NLP
            return
        if _compile_in_background(text, lib, failed) and emit is not None:
            emit(f"  compiling the NLP's functions to C in the background (once, for this "
                 f"NLP; {len(text) / 1e6:.1f} MB of source): the next run loads it")

    deferred = _DEFERRED.get()
    if deferred is not None:
        if emit is not None:
            emit("  the NLP's functions are compiled to C in the background when this run "
                 "succeeds (once, for this NLP): this run solves without the library")
        deferred.append((lib, failed, emit, start))
    else:
        start()
    return interpreted()


#: background compiles asked for inside :func:`compiles_on_success` (None: outside; a
#: context variable: each thread or task has its own)
_DEFERRED: contextvars.ContextVar = contextvars.ContextVar("stagectl_deferred_compiles",
                                                          default=None)


@contextlib.contextmanager
def compiles_on_success():
    """A block whose background library compiles (``STAGECTL_NLP_LIBRARY=background``)
    start when it ends without an exception: a run that fails (an infeasible problem,
    an interrupt) leaves no compile behind.  Blocks nest; the outermost starts them."""
    outer = _DEFERRED.get() is None
    token = _DEFERRED.set([]) if outer else None
    try:
        yield
        if outer:
            started = set()
            for lib, failed, emit, start in _DEFERRED.get():
                if lib in started or lib.exists():
                    continue
                if failed.exists() or _building(lib.parent):
                    if emit is not None:
                        emit("  the NLP library's compile is not started: "
                             + ("it failed before" if failed.exists()
                                else "another is being compiled in the background"))
                    continue
                started.add(lib)
                start()
    finally:
        if outer:
            _DEFERRED.reset(token)


def _building(folder) -> bool:
    """A background compile into ``folder`` started less than :data:`_BUILD_STALE` ago
    (one at a time); older build folders, of compiles that were stopped, are removed."""
    now = time.time()
    busy = False
    for d in folder.glob(".build-*"):
        try:
            if now - d.stat().st_mtime < _BUILD_STALE:
                busy = True
            else:
                shutil.rmtree(d, ignore_errors=True)
        except OSError:
            pass
    return busy


#: the detached compiles started by this process (kept to be reaped when they end)
_CHILDREN: list = []


def _compile_in_background(source: str, lib, failed) -> bool:
    """Start a detached low-priority process compiling C ``source`` into ``lib`` with
    :func:`stagectl.tuning.jit._compile_library` (written to a temporary name, then
    renamed: a reader sees all or nothing); a failed compile leaves the marker file
    ``failed``.  False when it cannot start."""
    import sys

    _CHILDREN[:] = [c for c in _CHILDREN if c.poll() is None]      # reap the finished
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=f".build-{lib.stem}-", dir=lib.parent)
        c_file = os.path.join(tmp, "nlp.c")
        with open(c_file, "w") as fh:
            fh.write(source)
        code = ("import os, shutil, sys; from pathlib import Path; "
                "from stagectl.tuning.jit import _compile_library as c; "
                "src, lib, failed, tmp = sys.argv[1:]; "
                "ok = c(shutil.which('gcc'), Path(src).read_text(), Path(lib)); "
                "ok or Path(failed).touch(); shutil.rmtree(tmp, ignore_errors=True)")
        nice = ["nice", "-n", "10"] if shutil.which("nice") else []
        _CHILDREN.append(subprocess.Popen(
            [*nice, sys.executable, "-c", code, c_file, str(lib), str(failed), tmp],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True))
    except OSError:
        return False
    _prune(lib, "*.so")
    return True
