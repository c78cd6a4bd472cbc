"""Inverse Preisach compensator: the voltage the model says produces a desired output.

Two algorithms:

- :class:`PreisachInverse` (bisection on the current monotone branch).  From the
  current memory, the output reachable by moving the input monotonically up (down) is a
  non-decreasing (non-increasing) function of the input, wiping-out included, because
  the relay density is non-negative.  Each desired output is bracketed between the
  current input and the voltage limit and found by bisection; the memory then follows
  the chosen input.  Unreachable targets are clipped to the limit and counted.
- :func:`table_search_inverse` (thesis Fig 7.12): reference voltages from the nominal
  linear voltage-displacement relation, their model outputs as a table, and for each
  desired sample a local search of the table index for the nearest output.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..._numba_cache import package_cached
from ...errors import StagectlInputError
from ._model import PreisachModel, _advance, everett_interp

__all__ = ["PreisachInverse", "table_search_inverse"]


# cached on the package's source, not by numba's cache=True: it compiles in
# everett_interp (_model.py), and numba keys a cached kernel on its own source file only
@package_cached
@njit
def _trial(stack, psum, d, x, E, u0, h, n):
    """Output above the offset if the input moved monotonically from stack[d] to x.

    The memory is not changed (thesis eq 7-5/7-6 with the wiping-out the move implies).
    """
    cur = stack[d]
    if d == 0:
        if x <= cur:
            return 0.0
        return everett_interp(E, u0, h, n, x, stack[0])
    if x >= cur:
        k = d if (d & 1) else d + 1
        while k >= 3 and x >= stack[k - 2]:
            k -= 2
        if k - 1 == d:       # reversal at the running minimum stack[d]
            base = psum[d - 1] - everett_interp(E, u0, h, n, stack[d - 1], stack[d])
        else:
            base = psum[k - 1]
        return base + everett_interp(E, u0, h, n, x, stack[k - 1])
    k = d if not (d & 1) else d + 1
    while k >= 2 and x <= stack[k - 2]:
        k -= 2
    if k == 0:
        return 0.0
    if k - 1 == d:           # reversal at the running maximum stack[d]
        base = psum[d - 1] + everett_interp(E, u0, h, n, stack[d], stack[d - 1])
    else:
        base = psum[k - 1]
    return base - everett_interp(E, u0, h, n, stack[k - 1], x)


# cached on the package's source, not by numba's cache=True: it compiles in _advance
# (_model.py), and numba keys a cached kernel on its own source file only
@package_cached
@njit
def _inverse_kernel(yd, u_out, clipped, start, stack, psum, depth, E, u0, h, n, offset,
                    lo_lim, hi_lim, xtol, ytol):
    """Bisection inverse for ``yd[start:]``; returns the next index (early if stack full)."""
    d = depth[0]
    for t in range(start, yd.shape[0]):
        target = yd[t] - offset
        cur = stack[d]
        ycur = _trial(stack, psum, d, cur, E, u0, h, n)
        flag = 0
        if target >= ycur:
            lo = cur
            hi = hi_lim if hi_lim > cur else cur
            yhi = _trial(stack, psum, d, hi, E, u0, h, n)
            if target >= yhi:
                x = hi
                if target > yhi + ytol:
                    flag = 1
            else:
                while hi - lo > xtol:
                    mid = 0.5 * (lo + hi)
                    if _trial(stack, psum, d, mid, E, u0, h, n) < target:
                        lo = mid
                    else:
                        hi = mid
                x = 0.5 * (lo + hi)
        else:
            hi = cur
            lo = lo_lim if lo_lim < cur else cur
            ylo = _trial(stack, psum, d, lo, E, u0, h, n)
            if target <= ylo:
                x = lo
                if target < ylo - ytol:
                    flag = 1
            else:
                while hi - lo > xtol:
                    mid = 0.5 * (lo + hi)
                    if _trial(stack, psum, d, mid, E, u0, h, n) > target:
                        hi = mid
                    else:
                        lo = mid
                x = 0.5 * (lo + hi)
        nd = _advance(x, stack, psum, d, E, u0, h, n)
        if nd < 0:
            depth[0] = d
            return t
        d = nd
        u_out[t] = x
        clipped[t] = flag
    depth[0] = d
    return yd.shape[0]


class PreisachInverse:
    """Stateful inverse of a :class:`PreisachModel` by bisection on the current branch.

    Parameters
    ----------
    model : PreisachModel
        The (identified) forward model; a copy is kept as the compensator's memory.
    u_limits : (float, float) or None
        Voltages the drive can reach [V] (thesis: 0-71.7 V); None uses the model range.
        Must lie inside the model range.
    xtol : float or None
        Bisection tolerance on the input [V]; None uses 1e-9 of the input range.

    Attributes
    ----------
    clipped_ : int
        Desired outputs so far that the limits made unreachable (clipped to a limit).

    Examples
    --------
    >>> m = PreisachModel.from_density(lambda a, b: 1.0 + 0 * a, 0.0, 75.0, 15)
    >>> inv = PreisachInverse(m)
    >>> u = inv.run(np.array([500.0, 2000.0, 1000.0]))
    >>> y = m.run(u)
    >>> [round(float(v), 3) for v in y]
    [500.0, 2000.0, 1000.0]
    """

    def __init__(self, model: PreisachModel, *, u_limits=None, xtol: float | None = None):
        self.model = model.copy()
        self.model.reset()
        lo, hi = (model.u_min, model.u_max) if u_limits is None else map(float, u_limits)
        if not (model.u_min <= lo < hi <= model.u_max):
            raise StagectlInputError(f"inverse voltage limits [{lo}, {hi}] must lie inside the "
                                     f"model range [{model.u_min}, {model.u_max}]")
        self.u_limits = (lo, hi)
        self.xtol = 1e-9 * (model.u_max - model.u_min) if xtol is None else float(xtol)
        self.clipped_ = 0

    def reset(self, u0: float | None = None) -> None:
        """Negative saturation, then (if given) rise to ``u0`` [V].

        Parameters
        ----------
        u0 : float, optional
            Voltage to rise to from negative saturation [V].
        """
        self.model.reset(u0)
        self.clipped_ = 0

    @property
    def reachable(self) -> tuple[float, float]:
        """Outputs reachable from the current memory at the two voltage limits [m]."""
        m = self.model
        d = int(m._depth[0])
        f = [m.offset + _trial(m._stack, m._psum, d, x, m.everett, m.u_min, m.h, m.n_cells)
             for x in self.u_limits]
        return f[0], f[1]

    def run(self, y_desired, *, return_clipped: bool = False):
        """Voltages for the desired outputs ``y_desired`` [m], in order, from the memory.

        Returns the voltages [V] (and, with ``return_clipped``, a bool array marking the
        samples that were clipped to a voltage limit).

        Parameters
        ----------
        y_desired : array_like, shape (N,)
            Desired outputs, in order [m].
        return_clipped : bool
            Also return the mask of samples clipped to a voltage limit.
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
        ytol = 1e-9 * max(abs(m.output_range[1] - m.output_range[0]), 1e-300)
        start = 0
        while True:
            start = _inverse_kernel(yd, u, clipped, start, m._stack, m._psum, m._depth,
                                    m.everett, m.u_min, m.h, m.n_cells, m.offset,
                                    lo, hi, self.xtol, ytol)
            if start >= yd.size:
                break
            m._grow()
        self.clipped_ += int(clipped.sum())
        return (u, clipped.astype(bool)) if return_clipped else u

    def step(self, y_desired: float) -> float:
        """Voltage for one desired output [m] -> [V].

        Parameters
        ----------
        y_desired : float
            Desired output [m].
        """
        return float(self.run(np.array([y_desired]))[0])


def table_search_inverse(model: PreisachModel, y_desired, *, nominal_gain: float,
                         u_offset: float = 0.0, u_limits=None):
    """Feed-forward voltages by the thesis's table search (Fig 7.12).

    Reference voltages ``u_r = u_offset + y_d / nominal_gain`` (the nominal linear
    relation of Fig 7.12(b), clipped to the limits) are run through the model from
    negative saturation, giving reference outputs ``y_r``.  For each desired sample k
    the index m starts at k and moves up or down while that brings ``y_r(m)`` nearer to
    ``y_d(k)``; ``u_d(k) = u_r(m)``.  The resolution is that of the reference table.

    Parameters
    ----------
    model : PreisachModel
        Forward model (not modified).
    y_desired : array_like
        Desired outputs [m], sampled at the controller rate.
    nominal_gain : float
        Nominal displacement per volt [m/V].
    u_offset : float
        Voltage of zero nominal displacement [V].
    u_limits : (float, float) or None
        Voltage limits [V]; None uses the model range.

    Returns
    -------
    ndarray
        Voltages [V].
    """
    yd = np.asarray(y_desired, dtype=float)
    if np.any(~np.isfinite(yd)):
        raise StagectlInputError("desired output holds NaN or infinite samples")
    if not nominal_gain > 0:
        raise StagectlInputError("nominal_gain must be > 0")
    lo, hi = (model.u_min, model.u_max) if u_limits is None else map(float, u_limits)
    u_r = np.clip(u_offset + yd / nominal_gain, lo, hi)
    m = model.copy()
    m.reset()
    y_r = m.run(u_r)
    return _table_search(yd, u_r, y_r)


@package_cached
@njit
def _table_search(yd, u_r, y_r):
    n = yd.shape[0]
    out = np.empty(n)
    for k in range(n):
        m = k
        best = abs(yd[k] - y_r[m])
        while True:
            moved = False
            if m + 1 < n and abs(yd[k] - y_r[m + 1]) < best:
                m += 1
                best = abs(yd[k] - y_r[m])
                moved = True
            elif m - 1 >= 0 and abs(yd[k] - y_r[m - 1]) < best:
                m -= 1
                best = abs(yd[k] - y_r[m])
                moved = True
            if not moved:
                break
        out[k] = u_r[m]
    return out
