"""Lazy public names for a package (PEP 562): import a submodule on first use.

A package lists its public names and the submodule that defines each; the names are
in ``__all__`` (so ``from package import *``, ``dir()`` and the documentation see
them) but importing the package imports none of the submodules, so a command that
needs one of them does not pay for the others (numba, CasADi).

Examples
--------
>>> import stagectl.metrics as m
>>> "step_metrics" in m.__all__, m.step_metrics.__module__
(True, 'stagectl.metrics.step')
"""

from __future__ import annotations

import importlib
import sys
from typing import Callable, Mapping

__all__ = ["attach"]


def attach(package: str, table: Mapping[str, str]) -> tuple[Callable, Callable]:
    """``__getattr__`` and ``__dir__`` for ``package`` whose names live in submodules.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    table : mapping of str to str
        Public name -> module defining it (relative, e.g. ``".step"``, or absolute).

    Returns
    -------
    (callable, callable)
        The module-level ``__getattr__`` and ``__dir__``.
    """

    def __getattr__(name: str):
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(table))

    return __getattr__, __dir__
