"""Inverse Prandtl–Ishlinskii compensator: the input the model says gives a desired output.

The classical PI operator has an analytic inverse that is again a PI operator (Kuhnen
2003, :meth:`~._model.PrandtlIshlinskiiModel.inverse_parameters`).
:class:`PrandtlIshlinskiiInverse` evaluates it sample by sample from the forward model's
play states (the inverse's states follow from them), steps the forward model with the
chosen input and so stays exact when a drive limit clips the input.  The generalised
model (static shape term) is inverted by bisection: with the play states frozen, the
output reached by moving to input x is non-decreasing in x, so each target is bracketed
by the drive limits.

References
----------
.. [1] K. Kuhnen, "Modeling, identification and compensation of complex hysteretic
   nonlinearities: a modified Prandtl-Ishlinskii approach", European Journal of Control
   9(4), 407-418, 2003.
"""

from __future__ import annotations

import numpy as np

from ...errors import StagectlInputError
from ._kernels import analytic_kernel, bisection_kernel
from ._model import PrandtlIshlinskiiModel

__all__ = ["PrandtlIshlinskiiInverse"]








class PrandtlIshlinskiiInverse:
    """Stateful inverse of a :class:`PrandtlIshlinskiiModel` within drive limits.

    Parameters
    ----------
    model : PrandtlIshlinskiiModel
        The identified forward model (a copy is kept as the compensator's memory).
    u_limits : (float, float) or None
        Inputs the drive can reach [V]; None uses the model range.  Must lie inside it.
    method : {"auto", "analytic", "bisection"}
        ``analytic``: Kuhnen's inverse operator (classical models only);
        ``bisection``: on the frozen play states (any model); ``auto``: analytic when the
        model is classical.
    xtol : float or None
        Bisection tolerance on the input [V]; None: 1e-12 of the input range.

    Attributes
    ----------
    clipped_ : int
        Desired outputs so far that the limits made unreachable.
    method_ : str
        The algorithm used.

    Examples
    --------
    >>> m = PrandtlIshlinskiiModel(0.0, 10.0, [1.0, 2.0], [0.5, 0.25], linear_weight=1.0)
    >>> inv = PrandtlIshlinskiiInverse(m)
    >>> u = inv.run(np.array([3.0, 9.0, 4.0]))
    >>> [round(float(v), 9) for v in m.run(u)]
    [3.0, 9.0, 4.0]
    """

    def __init__(self, model: PrandtlIshlinskiiModel, *, u_limits=None, method: str = "auto",
                 xtol: float | None = None):
        if method not in ("auto", "analytic", "bisection"):
            raise StagectlInputError(f"unknown inverse method '{method}' "
                                     "(auto, analytic, bisection)")
        self.model = model.copy()
        self.model.reset()
        lo, hi = (model.u_min, model.u_max) if u_limits is None else map(float, u_limits)
        if not (model.u_min <= lo < hi <= model.u_max):
            raise StagectlInputError(f"inverse voltage limits [{lo}, {hi}] must lie inside the "
                                     f"model range [{model.u_min}, {model.u_max}]")
        self.u_limits = (lo, hi)
        if method == "auto":
            method = "analytic" if model.is_classical else "bisection"
        if method == "analytic":
            self._inv = model.inverse_parameters()      # raises for a generalised model
        self.method_ = method
        self.xtol = 1e-12 * (model.u_max - model.u_min) if xtol is None else float(xtol)
        self.clipped_ = 0

    def reset(self, u0: float | None = None) -> None:
        """Negative saturation, then (if given) rise to ``u0`` [V]."""
        self.model.reset(u0)
        self.clipped_ = 0

    def run(self, y_desired, *, return_clipped: bool = False):
        """Inputs for the desired outputs ``y_desired`` [m], in order, from the memory.

        Parameters
        ----------
        y_desired : array_like
            Desired outputs [output unit].
        return_clipped : bool
            Also return a bool array marking samples clipped to a drive limit.

        Returns
        -------
        ndarray (and ndarray of bool)
            Inputs [input unit].
        """
        yd = np.ascontiguousarray(np.atleast_1d(np.asarray(y_desired, dtype=float)))
        bad = ~np.isfinite(yd)
        if bad.any():
            raise StagectlInputError(f"desired output sample {int(np.flatnonzero(bad)[0])} "
                                     "is NaN or infinite")
        m = self.model
        u = np.empty_like(yd)
        clipped = np.zeros(yd.size, dtype=np.int8)
        lo, hi = self.u_limits
        span = abs(m.output_range[1] - m.output_range[0])
        ytol = 1e-9 * max(span, 1e-300)
        if yd.size:
            if self.method_ == "analytic":
                r_inv, w_inv, w0_inv = self._inv
                analytic_kernel(yd, u, clipped, m._z, m.thresholds, m.weights,
                                 m.linear_weight, m.offset, r_inv, w_inv, w0_inv, lo, hi, ytol)
            else:
                bisection_kernel(yd, u, clipped, m._z, m.thresholds, m.weights,
                                  m.linear_weight, m.offset, m.shape_knots, m.shape_up,
                                  m.shape_down, lo, hi, self.xtol, ytol)
            m._u = float(u[-1])
        self.clipped_ += int(clipped.sum())
        return (u, clipped.astype(bool)) if return_clipped else u

    def step(self, y_desired: float) -> float:
        """Input for one desired output [m] -> [V]."""
        return float(self.run(np.array([y_desired]))[0])
