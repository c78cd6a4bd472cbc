"""One math namespace for numpy numbers and CasADi symbols.

The hinge formulas and the compliance-matrix algebra are written once against the
small namespace returned by :func:`namespace`: with plain numbers (or numpy arrays) it
is numpy, with any CasADi ``SX``/``MX``/``DM`` argument it is CasADi, so the same code
gives numbers for the CLI and an expression graph for the IPOPT check
(:mod:`stagectl.stages.flexure_xy.design`).

Examples
--------
>>> ns = namespace(2.0)
>>> float(ns.arctan(1.0) * 4)  # doctest: +ELLIPSIS
3.14159...
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["namespace", "is_symbolic"]


def is_symbolic(*values) -> bool:
    """True when any value is a CasADi ``SX``, ``MX`` or ``DM``."""
    try:
        import casadi as ca
    except ImportError:  # pragma: no cover - casadi is a dependency
        return False
    return any(isinstance(v, (ca.SX, ca.MX, ca.DM)) for v in values)


class _NumpyOps:
    symbolic = False
    pi = math.pi
    sqrt = staticmethod(np.sqrt)
    arctan = staticmethod(np.arctan)
    cos = staticmethod(np.cos)
    sin = staticmethod(np.sin)

    @staticmethod
    def matrix(rows):
        return np.array(rows, dtype=float)

    @staticmethod
    def inv(a):
        return np.linalg.inv(a)

    @staticmethod
    def eye(n):
        return np.eye(n)


class _CasadiOps:
    symbolic = True
    pi = math.pi

    def __init__(self):
        import casadi as ca
        self._ca = ca
        self.sqrt = ca.sqrt
        self.arctan = ca.atan
        self.cos = ca.cos
        self.sin = ca.sin

    def matrix(self, rows):
        ca = self._ca
        return ca.vertcat(*[ca.horzcat(*row) for row in rows])

    def inv(self, a):
        # symbolic cofactor inverse: exact and cheap for the 3x3 matrices used here
        return self._ca.inv_minor(a) if isinstance(a, self._ca.SX) else self._ca.inv(a)

    def eye(self, n):
        return self._ca.SX.eye(n)


_NUMPY = _NumpyOps()
_CASADI = None


def namespace(*values):
    """The numpy namespace, or the CasADi one when any of ``values`` is symbolic."""
    global _CASADI
    if is_symbolic(*values):
        if _CASADI is None:
            _CASADI = _CasadiOps()
        return _CASADI
    return _NUMPY
