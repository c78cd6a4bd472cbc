"""Prandtl–Ishlinskii (PI) hysteresis: play operators with weights, optional static shape.

The play (backlash) operator of threshold :math:`r \\ge 0` is

.. math::

    z_r[k] = \\max\\bigl(u[k] - r,\\; \\min(u[k] + r,\\; z_r[k-1])\\bigr),

and the classical PI operator is a weighted sum of plays,
:math:`y = y_0 + w_0 u + \\sum_{i=1}^{n} w_i z_{r_i}` with :math:`w_i \\ge 0` (Krasnosel'skii
and Pokrovskii 1989; Kuhnen 2003).  The generalised variant adds a monotone memoryless
term, a non-negative sum of one-sided ramps

.. math::

    s(u) = \\sum_k a_k \\max(u - d_k, 0) - \\sum_k b_k \\max(d_k - u, 0),
    \\qquad a_k, b_k \\ge 0,

which bends the loop asymmetrically (stiffening or saturating branches) as the
polynomial of the modified PI model of Gu et al. (2014) does, while staying monotone, so
the operator stays invertible and linear in its parameters.

The plays start at negative saturation, :math:`z_r = u_{min} + r` (the state after the
input came down to its lower limit), the convention of the Preisach model's "all relays
off", so both model classes start a record in the same state.

References
----------
.. [1] K. Kuhnen, "Modeling, identification and compensation of complex hysteretic
   nonlinearities: a modified Prandtl-Ishlinskii approach", European Journal of Control
   9(4), 407-418, 2003.
.. [2] G.-Y. Gu, L.-M. Zhu, C.-Y. Su, "Modeling and compensation of asymmetric
   hysteresis nonlinearity for piezoceramic actuators with a modified Prandtl-Ishlinskii
   model", IEEE Trans. Industrial Electronics 61(3), 1583-1595, 2014.
.. [3] M. A. Krasnosel'skii, A. V. Pokrovskii, "Systems with Hysteresis", Springer, 1989.
"""

from __future__ import annotations

import math

import numpy as np

from ...errors import StagectlInputError
from ..preisach._model import checked_input
from ._kernels import run_kernel, states_kernel

__all__ = ["PrandtlIshlinskiiModel", "play_states", "shape_basis"]






def play_states(u, thresholds, z0) -> np.ndarray:
    """Play-operator outputs of an input sequence, shape ``(len(u), len(thresholds))``.

    Parameters
    ----------
    u : array_like
        Input sequence [input unit].
    thresholds : array_like
        Play thresholds r_i >= 0 [input unit].
    z0 : array_like
        Initial play states [input unit] (not modified).
    """
    u = np.ascontiguousarray(np.asarray(u, dtype=float))
    r = np.ascontiguousarray(np.asarray(thresholds, dtype=float))
    z = np.array(z0, dtype=float)
    Z = np.empty((u.size, r.size))
    states_kernel(u, z, r, Z)
    return Z


def shape_basis(u, knots) -> np.ndarray:
    """Columns ``max(u - d_k, 0)`` then ``-max(d_k - u, 0)`` of the static shape term.

    Parameters
    ----------
    u : array_like
        Inputs [input unit].
    knots : array_like
        Ramp knots d_k [input unit].
    """
    u = np.asarray(u, dtype=float)[:, None]
    d = np.asarray(knots, dtype=float)[None, :]
    return np.hstack([np.maximum(u - d, 0.0), -np.maximum(d - u, 0.0)])


def _vector(name, v, n=None):
    a = np.ascontiguousarray(np.atleast_1d(np.asarray(v, dtype=float)))
    if a.ndim != 1 or (n is not None and a.size != n):
        raise StagectlInputError(f"{name} must be a 1-D array" +
                                 (f" of {n} values" if n is not None else ""))
    if not np.all(np.isfinite(a)):
        raise StagectlInputError(f"{name} holds NaN or infinite values")
    return a


class PrandtlIshlinskiiModel:
    """Prandtl–Ishlinskii operator: weighted play operators, optional monotone shape term.

    Parameters
    ----------
    u_min, u_max : float
        Input range [input unit, V for a PZT]; the plays start at negative saturation
        ``z_i = u_min + r_i``.
    thresholds : array_like, shape (n,)
        Play thresholds, non-decreasing and >= 0 [input unit].
    weights : array_like, shape (n,)
        Play weights [output unit / input unit]; non-negative for an identified
        (invertible) model, of either sign for an inverse operator.
    linear_weight : float
        Weight w_0 of the input itself (the play of threshold 0) [output / input].
    offset : float
        Constant output term y_0 [output unit].
    shape_knots, shape_up, shape_down : array_like or None
        Knots d_k [input unit] and weights a_k, b_k >= 0 [output / input] of the
        static ramps (the generalised variant); None: classical PI.

    Examples
    --------
    One play of threshold 1 V and weight 2 beside a unit linear term:

    >>> m = PrandtlIshlinskiiModel(0.0, 10.0, [1.0], [2.0], linear_weight=1.0)
    >>> [round(float(v), 6) for v in m.run(np.array([5.0, 3.0]))]
    [13.0, 11.0]
    """

    def __init__(self, u_min: float, u_max: float, thresholds, weights, *,
                 linear_weight: float = 1.0, offset: float = 0.0, shape_knots=None,
                 shape_up=None, shape_down=None):
        if not (math.isfinite(u_min) and math.isfinite(u_max) and u_max > u_min):
            raise StagectlInputError(f"input range [{u_min}, {u_max}] is not a finite, "
                                     "increasing interval")
        r = _vector("thresholds", thresholds)
        w = _vector("weights", weights, r.size)
        if np.any(r < 0) or np.any(np.diff(r) < 0):
            raise StagectlInputError("thresholds must be >= 0 and non-decreasing")
        for name, v in (("linear_weight", linear_weight), ("offset", offset)):
            if not math.isfinite(v):
                raise StagectlInputError(f"{name} must be finite")
        knots = _vector("shape_knots", [] if shape_knots is None else shape_knots)
        up = _vector("shape_up", np.zeros(knots.size) if shape_up is None else shape_up,
                     knots.size)
        down = _vector("shape_down", np.zeros(knots.size) if shape_down is None
                       else shape_down, knots.size)
        if np.any(up < 0) or np.any(down < 0):
            raise StagectlInputError("shape_up and shape_down weights must be >= 0 "
                                     "(the static term must be monotone)")
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.thresholds = r
        self.weights = w
        self.linear_weight = float(linear_weight)
        self.offset = float(offset)
        self.shape_knots = knots
        self.shape_up = up
        self.shape_down = down
        self.clipped_ = 0
        self._z = np.zeros(r.size)
        self._u = self.u_min
        self.reset()

    # -- properties -----------------------------------------------------------------
    @property
    def n_operators(self) -> int:
        """Number of play operators (besides the linear term)."""
        return int(self.thresholds.size)

    @property
    def is_classical(self) -> bool:
        """True when there is no static shape term (the analytic inverse applies)."""
        return not (np.any(self.shape_up > 0) or np.any(self.shape_down > 0))

    @property
    def input(self) -> float:
        """The current input [input unit]."""
        return float(self._u)

    @property
    def states(self) -> np.ndarray:
        """The current play states z_i [input unit] (a copy)."""
        return self._z.copy()

    @property
    def output(self) -> float:
        """The current output [output unit]."""
        return self.offset + self.linear_weight * self._u + float(self.weights @ self._z) \
            + float(self.static(self._u))

    @property
    def output_range(self) -> tuple[float, float]:
        """Outputs at negative saturation and at ``u_max`` reached from it [output unit]."""
        m = self.copy()
        m.reset()
        lo = m.output
        return lo, float(m.run(np.array([self.u_max]))[0])

    def static(self, u):
        """The static shape term s(u) [output unit] (0 for the classical model)."""
        if self.shape_knots.size == 0:
            return np.zeros_like(np.asarray(u, dtype=float))
        B = shape_basis(np.atleast_1d(u), self.shape_knots)
        out = B @ np.concatenate([self.shape_up, self.shape_down])
        return out if np.ndim(u) else float(out[0])

    # -- state ----------------------------------------------------------------------
    def copy(self) -> "PrandtlIshlinskiiModel":
        """An independent copy in the same state."""
        m = PrandtlIshlinskiiModel(self.u_min, self.u_max, self.thresholds, self.weights,
                                   linear_weight=self.linear_weight, offset=self.offset,
                                   shape_knots=self.shape_knots, shape_up=self.shape_up,
                                   shape_down=self.shape_down)
        m._z = self._z.copy()
        m._u = self._u
        return m

    def reset(self, u0: float | None = None) -> None:
        """Negative saturation (``z_i = u_min + r_i``); then, if given, rise to ``u0``."""
        self._z = self.u_min + self.thresholds.copy()
        self._u = self.u_min
        self.clipped_ = 0
        if u0 is not None:
            self.run(np.array([float(u0)]))

    def set_state(self, u: float, z) -> None:
        """Set the current input [input unit] and play states ``z`` [input unit]."""
        z = _vector("play states", z, self.n_operators)
        self._z = z.copy()
        self._u = float(u)

    # -- evaluation -----------------------------------------------------------------
    def check_input(self, u, *, clip: bool = False, name: str = "input") -> np.ndarray:
        """Validate inputs against the model range (as the Preisach model does).

        NaN raises; values outside ``[u_min, u_max]`` raise, or with ``clip=True`` are
        clipped and reported by a :class:`HysteresisClipWarning` and ``clipped_``.

        Parameters
        ----------
        u : array_like
            Inputs [input unit].
        clip : bool
            Clip instead of raising.
        name : str
            What the inputs are, for the messages.
        """
        return checked_input(self, u, clip=clip, name=name)

    def run(self, u, *, clip: bool = False, check: bool = True) -> np.ndarray:
        """Apply the input sequence ``u`` from the current state; return the outputs.

        Parameters
        ----------
        u : array_like
            Inputs [input unit].
        clip : bool
            Clip out-of-range inputs (reported) instead of raising.
        check : bool
            Check the inputs against the range (False: any finite input is applied;
            an inverse operator, whose input is an output, uses this).

        Returns
        -------
        ndarray
            Outputs [output unit].
        """
        if check:
            u = self.check_input(u, clip=clip)
        else:
            u = np.ascontiguousarray(np.atleast_1d(np.asarray(u, dtype=float)))
        y = np.empty_like(u)
        if u.size:
            run_kernel(u, y, self._z, self.thresholds, self.weights, self.linear_weight,
                        self.offset, self.shape_knots, self.shape_up, self.shape_down)
            self._u = float(u[-1])
        return y

    def step(self, u: float, *, clip: bool = False) -> float:
        """Apply one input sample; return the output."""
        return float(self.run(np.array([u], dtype=float), clip=clip)[0])

    # -- analytic inverse (Kuhnen 2003) ---------------------------------------------
    def inverse_parameters(self):
        """Thresholds, weights and linear weight of the inverse PI operator.

        For ``y = w_0 u + sum_i w_i z_{r_i}`` with ``w_0 > 0``, ``w_i >= 0`` and
        ``0 = r_0 <= r_1 <= ...``, the inverse is a PI operator with (Kuhnen 2003)

        ``r'_j = sum_{i<=j} w_i (r_j - r_i)``, ``w'_0 = 1 / w_0`` and
        ``w'_j = -w_j / (W_{j-1} W_j)``, ``W_j = w_0 + sum_{1<=i<=j} w_i``.

        Returns
        -------
        r_inv, w_inv : ndarray
            Inverse thresholds [output unit] and weights [input / output].
        w0_inv : float
            Inverse linear weight [input / output].
        """
        if not self.is_classical:
            raise StagectlInputError("the analytic inverse needs a classical PI model (no "
                                     "static shape term); use the bisection inverse")
        w0 = self.linear_weight
        w = self.weights
        if not w0 > 0 or np.any(w < 0):
            raise StagectlInputError("the PI inverse needs linear_weight > 0 and "
                                     f"non-negative play weights (linear_weight {w0:.3g}, "
                                     f"min weight {w.min() if w.size else 0:.3g})")
        r = self.thresholds
        W = w0 + np.cumsum(w)                               # W_j, j = 1..n
        Wprev = np.concatenate([[w0], W[:-1]])
        # sum_{i=0..j} w_i (r_j - r_i) = W_j r_j - sum_{i=1..j} w_i r_i
        r_inv = W * r - np.cumsum(w * r)
        w_inv = -w / (Wprev * W)
        return r_inv, w_inv, 1.0 / w0

    def inverse_states(self) -> np.ndarray:
        """Play states of the inverse operator matching the current state (Kuhnen 2003).

        ``z'_j = W_j z_j + sum_{i>j} w_i z_i`` in the coordinate ``y - offset``.
        """
        w = self.weights
        W = self.linear_weight + np.cumsum(w)
        tail = np.concatenate([np.cumsum((w * self._z)[::-1])[::-1][1:], [0.0]])
        return W * self._z + tail

    def inverse_operator(self) -> "PrandtlIshlinskiiModel":
        """The inverse as a PI operator (output -> input), in the matching state.

        Its input range is the output range; it runs with ``check=False`` semantics for
        targets beyond it (use :class:`PrandtlIshlinskiiInverse` for limited drives).
        """
        r_inv, w_inv, w0_inv = self.inverse_parameters()
        off = self.offset
        lo, hi = self.output_range
        inv = PrandtlIshlinskiiModel(min(lo, hi - 1e-300), hi if hi > lo else lo + 1.0,
                                     r_inv, w_inv, linear_weight=w0_inv,
                                     offset=-off * (w0_inv + float(w_inv.sum())))
        inv.set_state(self.output, self.inverse_states() + off)
        return inv

    def __repr__(self) -> str:
        kind = "classical" if self.is_classical else "generalised"
        return (f"PrandtlIshlinskiiModel({kind}, u=[{self.u_min:.4g}, {self.u_max:.4g}], "
                f"n_operators={self.n_operators})")
