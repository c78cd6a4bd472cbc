"""A disk cache for generated numba kernels that cannot go stale.

numba's ``cache=True`` keys a compiled function on the source of its own file only: a
function it compiles in from another module (a controller kernel, a plant element's
update, the friction law) is not part of the key, so after an edit there a warm cache
would run the old code.  The simulator's loops are generated per plant shape and
compile in such functions, so they are cached here in a way that is keyed on all of
them:

- the generated source names every function it calls as a module global imported by
  its qualified name (``from stagectl.nonlinear.friction import stribeck_update``), so
  the compiled code depends on nothing but importable source;
- it is written to a module file whose directory is named by a hash of every ``.py``
  file of the stagectl package (:func:`source_key`), and whose name is a hash of the
  generated source itself, then imported and compiled with ``cache=True``.  Any edit of
  any stagectl source gives a new directory, so a new module and a new compilation.

A function from outside the stagectl package (a user's controller kernel or plant
element) is keyed on what it compiles in: the hash of its module's file and, for every
global its code names, the constant's value, the module (numpy, math), the stagectl
function, or, for another function from outside, the same again.  A function that
cannot be keyed so (a closure, a function that is not a top-level global of its
module, a global of another kind) makes the source compile in memory, once per
process, as numba does for any function without ``cache=True``.

Where the modules go: ``$STAGECTL_KERNEL_CACHE`` if set (``0``, ``off`` or ``none``
turn the disk cache off), else ``$NUMBA_CACHE_DIR/stagectl-kernels``, else the user's
cache directory (``$XDG_CACHE_HOME/stagectl/kernels``, by default
``~/.cache/stagectl/kernels``).  A directory that cannot be written turns the disk cache
off for the process.  When a new source version makes its folder, the folders of other
versions that nothing wrote to for two weeks are removed.

This module imports nothing from stagectl or numba at module level, so that a test
configuration can load it on its own to key its numba cache the same way.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
import tempfile
import threading
from pathlib import Path

__all__ = ["source_key", "kernel_dir", "compile_generated", "package_cached", "stats"]

_PACKAGE = Path(__file__).resolve().parent             # the stagectl package folder
_OFF = {"0", "off", "none", "no", "false"}
_LOCK = threading.Lock()
_COMPILED: dict = {}                                    # (source, refs) -> dispatcher


@functools.lru_cache(maxsize=None)
def _package_key(package: str) -> str:
    h = hashlib.sha256()
    root = Path(package)
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if "__pycache__" in rel:
            continue
        h.update(rel.encode() + b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def source_key(package: str | os.PathLike | None = None) -> str:
    """Hash of every ``.py`` file (path and content) of a package folder.

    Parameters
    ----------
    package : path, optional
        The package folder; default the stagectl package this module belongs to.

    Returns
    -------
    str
        A hex digest; it changes with any edit, addition or removal of a source file.
        Computed once per process and folder.
    """
    return _package_key(str(Path(package).resolve() if package else _PACKAGE))


def kernel_dir() -> Path | None:
    """The folder of this source version's generated kernel modules, or None when the
    disk cache is off (see the module text).

    Returns
    -------
    pathlib.Path or None
    """
    env = os.environ.get("STAGECTL_KERNEL_CACHE", "").strip()
    if env.lower() in _OFF:
        return None
    if env:
        root = Path(env)
    elif os.environ.get("NUMBA_CACHE_DIR"):
        root = Path(os.environ["NUMBA_CACHE_DIR"]) / "stagectl-kernels"
    else:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"),
                                                                ".cache")
        root = Path(base) / "stagectl" / "kernels"
    return root / f"src-{source_key()[:20]}"


def _in_package(module) -> bool:
    try:
        Path(module.__file__).resolve().relative_to(_PACKAGE)
    except (TypeError, ValueError, AttributeError):
        return False
    return True


def _import_name(obj) -> tuple[str, str] | None:
    """``(module, name)`` under which ``obj`` (a numba dispatcher) is a top-level global of
    an importable module, or None."""
    py_func = getattr(obj, "py_func", None)
    if py_func is None:
        return None
    mod_name, name = getattr(py_func, "__module__", None), getattr(py_func, "__qualname__", "")
    module = sys.modules.get(mod_name or "")
    if module is None or "." in name or getattr(module, name, None) is not obj:
        return None
    return mod_name, name


#: modules whose functions numba implements itself (its version is part of numba's key)
_NUMBA_IMPLEMENTED = {"numpy", "math", "cmath", "numba", "builtins"}


def _code_names(code) -> set:
    names = set(code.co_names)
    for c in code.co_consts:
        if hasattr(c, "co_names"):                  # nested code (comprehensions)
            names |= _code_names(c)
    return names


@functools.lru_cache(maxsize=None)
def _file_digest(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _outside_key(obj, seen: set) -> str | None:
    """What a dispatcher from outside the package compiles in, as text: its module file's
    hash and, for every global its code names, the value (constants), the module
    (numpy, math, ...), the stagectl object, or the same again (other dispatchers).
    None when something else is used (it cannot be keyed, so it is not disk-cached)."""
    py_func = obj.py_func
    module = sys.modules.get(getattr(py_func, "__module__", None) or "")
    path = getattr(module, "__file__", None)
    if py_func.__closure__ or not path or not os.path.isfile(path):
        return None
    st = os.stat(path)
    parts = [f"{py_func.__module__}.{py_func.__qualname__} "
             f"{_file_digest(path, st.st_mtime_ns, st.st_size)}"]
    glb = py_func.__globals__
    for name in sorted(_code_names(py_func.__code__)):
        if name not in glb:
            continue                                # an attribute name or a builtin
        v = glb[name]
        if isinstance(v, (bool, int, float, complex, str, type(None))):
            parts.append(f"{name} = {v!r}")         # numba compiles globals in as constants
        elif isinstance(v, tuple) or (hasattr(v, "dtype") and not isinstance(v, type(sys))):
            return None                             # an array, tuple or numpy scalar global:
                                                    # compiled in by value; not keyed here
        elif hasattr(v, "py_func"):
            if _import_name(v) and _in_package(sys.modules[v.py_func.__module__]):
                parts.append(f"{name} = {v.py_func.__module__}.{v.py_func.__qualname__}")
            elif id(v) not in seen:
                seen.add(id(v))
                sub = _outside_key(v, seen)
                if sub is None:
                    return None
                parts.append(f"{name}: {sub}")
        else:
            mod = v.__name__ if isinstance(v, type(sys)) else (
                getattr(v, "__module__", None) or type(v).__module__)
            if isinstance(v, type(sys)) and _in_package(v):
                parts.append(f"{name} = module {mod}")
            elif (mod or "").split(".")[0] in _NUMBA_IMPLEMENTED:
                parts.append(f"{name} = {mod}.{getattr(v, '__name__', type(v).__name__)}")
            elif not isinstance(v, type(sys)) and _in_package(sys.modules.get(mod or "")):
                parts.append(f"{name} = {mod}.{getattr(v, '__qualname__', type(v).__name__)}")
            else:
                return None
    return "\n".join(parts)


def _dependency_key(obj) -> str | None:
    """The part of the cache key a called dispatcher adds: "" for a stagectl function
    (the package's source is the key already), the text of :func:`_outside_key` for
    one defined elsewhere, None when it cannot be keyed."""
    imp = _import_name(obj)
    if imp is None:
        return None
    if _in_package(sys.modules[imp[0]]):
        return ""
    return _outside_key(obj, {id(obj)})


#: a folder of another source version unused for this long is removed [s]
_PRUNE_AGE = 14 * 86400


def _prune(folder: Path, pattern: str = "src-*") -> None:
    """Remove the entries matching ``pattern`` beside ``folder`` (default: the kernel
    folders of other source versions) that no process has used for :data:`_PRUNE_AGE`
    (every load or write marks its entry, :func:`_touch`)."""
    import shutil
    import time

    for other in folder.parent.glob(pattern):
        try:
            if other != folder and time.time() - other.stat().st_mtime > _PRUNE_AGE:
                if other.is_dir():
                    shutil.rmtree(other, ignore_errors=True)
                else:
                    other.unlink()
        except OSError:
            pass


def _touch(folder: Path) -> None:
    """Mark a kernel folder as in use (its time is what :func:`_prune` reads); numba
    writes its index files elsewhere and loading writes nothing."""
    try:
        os.utime(folder)
    except OSError:
        pass


def _write_once(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` unless it holds it already (atomic rename)."""
    if path.is_file() and path.read_text(encoding="utf-8") == text:
        return
    if not path.parent.is_dir():                # a new source version: drop stale ones
        path.parent.mkdir(parents=True, exist_ok=True)
        _prune(path.parent)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _module_source(source: str, name: str, imports: dict, label: str, options: str,
                   outside: str) -> str:
    lines = [f'"""Generated by stagectl: {label}."""', "import numpy as np",
             "from numba import njit"]
    if outside:                                 # what the functions from elsewhere compile in
        digest = hashlib.sha256(outside.encode()).hexdigest()
        lines.insert(1, f"# functions from outside stagectl, keyed: {digest}")
    for alias, (mod, attr) in sorted(imports.items()):
        lines.append(f"from {mod} import {attr} as {alias}" if attr != alias
                     else f"from {mod} import {attr}")
    decorated = source.replace(f"def {name}(", f"@njit({options})\ndef {name}(", 1)
    return "\n".join(lines) + "\n\n\n" + decorated


def compile_generated(source: str, name: str, refs: dict, label: str, *,
                      nogil: bool = False):
    """The numba dispatcher of the generated function ``name`` in ``source``.

    Parameters
    ----------
    source : str
        Source of one top-level function (no decorator); it may use ``np`` (numpy) and
        the names of ``refs`` as globals.
    name : str
        The function's name.
    refs : dict
        ``{global name: numba dispatcher}`` the source calls.
    label : str
        What the function is (in the generated module's text and in-memory file name).
    nogil : bool
        Compile with ``nogil=True``.

    Returns
    -------
    numba dispatcher
        Built once per process for each source and set of ``refs``; cached on disk
        (loaded instead of compiled in a later process) when every one of ``refs`` is
        a top-level function of a stagectl module and the disk cache is on.
    """
    key = (source, name, tuple(sorted((k, id(v)) for k, v in refs.items())), nogil)
    with _LOCK:
        hit = _COMPILED.get(key)
        if hit is not None:
            return hit[0]
        from numba import njit

        imports = {alias: _import_name(obj) for alias, obj in refs.items()}
        deps = [_dependency_key(obj) for obj in refs.values()]
        folder = kernel_dir() if all(d is not None for d in deps) else None
        fn = None
        if folder is not None:
            options = "cache=True" + (", nogil=True" if nogil else "")
            text = _module_source(source, name, imports, label, options,
                                  "\n".join(d for d in deps if d))
            digest = hashlib.sha256(text.encode()).hexdigest()[:24]
            path = folder / f"k_{digest}.py"
            try:
                _write_once(path, text)
            except OSError:
                folder = None                       # not writable: in memory instead
            else:
                # registered under its own name: numba finds a function's globals (and a
                # cached function's environment) through its module in sys.modules
                mod_name = f"_stagectl_kernel_{digest}"
                module = sys.modules.get(mod_name)
                try:
                    if module is None:
                        spec = importlib.util.spec_from_file_location(mod_name, path)
                        module = importlib.util.module_from_spec(spec)
                        sys.modules[mod_name] = module
                        spec.loader.exec_module(module)
                    fn = getattr(module, name)
                except (OSError, RuntimeError, AttributeError):
                    # the file went (another process pruned it) or numba finds no
                    # writable cache location for it: compile in memory instead
                    sys.modules.pop(mod_name, None)
                    fn = None
                else:
                    _touch(folder)                  # in use: not pruned by other versions
        if fn is None:
            import numpy

            ns = {"np": numpy} | dict(refs)
            exec(compile(source, f"<stagectl.sim {label}>", "exec"), ns)
            fn = njit(nogil=nogil)(ns[name])
        _COMPILED[key] = (fn, tuple(refs.values()))   # the refs kept alive with their ids
        return fn


def stats() -> dict:
    """What this process did with its generated kernels.

    Returns
    -------
    dict
        ``built``: generated functions made; ``on_disk``: those cached on disk;
        ``loaded``: compiled signatures loaded from the disk cache; ``compiled``:
        signatures compiled in this process.
    """
    with _LOCK:
        fns = [fn for fn, _ in _COMPILED.values()]
    on_disk = [fn for fn in fns if getattr(fn, "_cache", None) is not None
               and type(fn._cache).__name__ != "NullCache"]
    loaded = sum(sum(fn.stats.cache_hits.values()) for fn in on_disk)
    sigs = sum(len(fn.signatures) for fn in fns)
    return {"built": len(fns), "on_disk": len(on_disk), "loaded": loaded,
            "compiled": sigs - loaded}


@functools.lru_cache(maxsize=None)
def _package_function_cache():
    """numba's per-function disk cache with the package's source key in the stamp."""
    from numba.core import caching

    class _PackageStamp:
        def get_source_stamp(self):
            return (super().get_source_stamp(), source_key())

    locators = [type(f"Package{c.__name__}", (_PackageStamp, c), {})
                for c in caching.CacheImpl._locator_classes]
    impl = type("PackageCacheImpl", (caching.CompileResultCacheImpl,),
                {"_locator_classes": locators})
    return type("PackageFunctionCache", (caching.FunctionCache,), {"_impl_class": impl})


def package_cached(dispatcher):
    """Cache a kernel that compiles in functions of other stagectl modules on disk, keyed
    on the source of the whole package (a decorator above ``@njit``).

    numba's ``cache=True`` keys a kernel on its own file only, which is stale-safe only
    for a kernel that calls nothing from another module.  This cache's stamp is the
    file's and :func:`source_key`, so an edit of any stagectl source recompiles it.

    Parameters
    ----------
    dispatcher : numba dispatcher
        A kernel of the stagectl package, made with ``numba.njit`` without ``cache``.

    Returns
    -------
    numba dispatcher
        The same dispatcher.  Left without a disk cache when numba's cache machinery is
        not the one this was written for, or when ``NUMBA_CACHE_LOCATOR_CLASSES`` picks
        other locators (never a cache keyed on less).
    """
    try:
        from numba.core import config

        if config.CACHE_LOCATOR_CLASSES or not _in_package(
                sys.modules.get(dispatcher.py_func.__module__)):
            return dispatcher
        dispatcher._cache = _package_function_cache()(dispatcher.py_func)
    except (AttributeError, ImportError, TypeError, RuntimeError):
        pass
    return dispatcher
