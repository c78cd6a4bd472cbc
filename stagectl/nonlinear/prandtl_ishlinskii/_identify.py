"""Identification of Prandtl–Ishlinskii models by non-negative least squares.

The PI output is linear in its weights: with the play states ``Z`` of the record (run from
negative saturation, then rising to the first sample, the convention the Preisach
identification uses), ``y = y_0 + w_0 u + Z w (+ S [a; b])``, and the weights are found
by bounded least squares with ``w_0, w, a, b >= 0`` (the offset is free).  The thresholds
are a uniform grid ``r_i = i / (n - 1) * max_threshold * (u_max - u_min)``, i = 0..n-1, the
first being the linear term (Kuhnen 2003; 10 thresholds up to 45 % of the range is a common
choice).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import lsq_linear

from ...errors import StagectlInputError
from .._records import _check_record, _score, identification_range
from ._model import PrandtlIshlinskiiModel, play_states, shape_basis

__all__ = ["PrandtlIshlinskiiIdentifier"]


class PrandtlIshlinskiiIdentifier:
    """Identify a :class:`PrandtlIshlinskiiModel` from an input/output record.

    Parameters
    ----------
    n_operators : int
        Thresholds of the grid including the linear term r = 0 (>= 2).
    max_threshold : float
        Largest threshold as a fraction of the input range (0 < value < 1).
    u_range : (float, float) or None
        Model input range [V]; None: the record's range.
    shape_knots : int
        Knots of the static ramp term (the generalised variant); 0: classical PI.
    max_rows : int
        At most this many samples enter the least-squares problem (the plays still
        see every sample).
    holdout_fraction : float
        The last fraction of the record is held out once to report the
        identification's own held-out error (then the model is refitted on all of it);
        0 skips that.

    Attributes
    ----------
    model_ : PrandtlIshlinskiiModel
        The identified model.
    method_ : str
        ``"pi"`` or ``"gpi"`` (generalised).
    residual_rms_ : float
        RMS of the fit residual on the record [output unit].
    holdout_ : dict or None
        Errors on the held-out tail when fitted on the rest (keys of
        :func:`stagectl.nonlinear.preisach.prediction_errors`).

    Examples
    --------
    >>> true = PrandtlIshlinskiiModel(0, 10, [1.0, 2.0], [0.5, 0.25], linear_weight=1.0)
    >>> u = 5 + 5 * np.sin(np.linspace(0, 12, 600)) * np.linspace(1, 0.3, 600)
    >>> ident = PrandtlIshlinskiiIdentifier(n_operators=3, max_threshold=0.2,
    ...                                     u_range=(0, 10)).fit(u, true.copy().run(u))
    >>> [round(float(v), 6) for v in ident.model_.weights]
    [0.5, 0.25]
    """

    def __init__(self, n_operators: int = 10, *, max_threshold: float = 0.45, u_range=None,
                 shape_knots: int = 0, max_rows: int = 20000, holdout_fraction: float = 0.2):
        self.n_operators = n_operators
        self.max_threshold = max_threshold
        self.u_range = u_range
        self.shape_knots = shape_knots
        self.max_rows = max_rows
        self.holdout_fraction = holdout_fraction

    def fit(self, u, y, t=None) -> "PrandtlIshlinskiiIdentifier":
        """Identify the model from input ``u`` [V] and output ``y`` [m] (time ``t`` optional).

        Parameters
        ----------
        u, y : array_like
            The record.
        t : array_like or None
            Time [s], checked to increase.
        """
        n = int(self.n_operators)
        if n < 2:
            raise StagectlInputError(f"n_operators {n} must be >= 2 (the linear term and a play)")
        if not 0 < self.max_threshold < 1:
            raise StagectlInputError(f"max_threshold {self.max_threshold} must be in (0, 1)")
        if int(self.shape_knots) < 0:
            raise StagectlInputError("shape_knots must be >= 0")
        if not 0 <= self.holdout_fraction < 0.9:
            raise StagectlInputError("holdout_fraction must be in [0, 0.9)")
        u, y = _check_record(u, y, t)
        u, u_min, u_max = identification_range(u, self.u_range)
        span = u_max - u_min
        r = np.linspace(0.0, self.max_threshold, n)[1:] * span
        m_knots = int(self.shape_knots)
        knots = u_min + span * np.arange(1, m_knots + 1) / (m_knots + 1)
        probe = PrandtlIshlinskiiModel(u_min, u_max, r, np.zeros(r.size))
        probe.reset(u0=float(u[0]))
        Z = play_states(u, r, probe.states)
        cols = [u[:, None], Z]
        if m_knots:
            cols.append(shape_basis(u, knots))
        A = np.hstack(cols)
        stride = max(1, int(math.ceil(u.size / self.max_rows)))
        rows = np.arange(0, u.size, stride)
        self.holdout_ = None
        if self.holdout_fraction > 0:
            cut = int(round((1.0 - self.holdout_fraction) * u.size))
            tr, te = rows[rows < cut], np.arange(cut, u.size)
            if tr.size >= A.shape[1] + 2 and te.size >= 2:
                x, y0 = self._solve(A[tr], y[tr], u_min, u_max)
                pred = A[te] @ x + y0
                self.holdout_ = _score(pred, y[te])
                self.holdout_["rows"] = [int(cut), int(u.size)]
        x, y0 = self._solve(A[rows], y[rows], u_min, u_max)
        w0, w = float(x[0]), x[1:1 + r.size]
        up = x[1 + r.size:1 + r.size + m_knots]
        down = x[1 + r.size + m_knots:]
        self.model_ = PrandtlIshlinskiiModel(u_min, u_max, r, w, linear_weight=w0, offset=y0,
                                             shape_knots=knots if m_knots else None,
                                             shape_up=up if m_knots else None,
                                             shape_down=down if m_knots else None)
        self.method_ = "gpi" if m_knots else "pi"
        pred = A @ x + y0
        self.residual_rms_ = float(np.sqrt(np.mean((pred - y) ** 2)))
        return self

    @staticmethod
    def _solve(A, b, u_min, u_max):
        scale = np.linalg.norm(A, axis=0) / math.sqrt(A.shape[0])
        scale[scale == 0] = 1.0
        ymean = float(np.mean(b))
        ys = float(np.std(b)) or 1.0
        As = np.hstack([A / scale, np.ones((A.shape[0], 1))])
        lb = np.zeros(As.shape[1])
        # a strictly positive linear weight keeps the model invertible (w0 > 0)
        lb[0] = 1e-6 * ys / max(u_max - u_min, 1e-300) * scale[0] / ys
        lb[-1] = -np.inf
        ub = np.full(As.shape[1], np.inf)
        sol = lsq_linear(As, (b - ymean) / ys, bounds=(lb, ub), method="bvls",
                         lsmr_tol="auto")
        x = sol.x[:-1] * ys / scale
        y0 = ymean + sol.x[-1] * ys
        return x, float(y0)
