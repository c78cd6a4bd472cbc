"""Compiled (numba) kernels of the Prandtl–Ishlinskii operators: the play operator, the
forward model, the play states, and the analytic and bisection inverses.

They live in one module because numba keys a cached kernel on its own source file: the
play update inlined here is then never stale in a cached kernel.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from ..._numba_cache import package_cached

__all__: list[str] = []


@package_cached
@njit(inline="always")
def _play(z, x, r):
    """One play-operator update: the state ``z`` clamped to ``[x - r, x + r]``."""
    lo = x - r
    if z < lo:
        return lo
    hi = x + r
    if z > hi:
        return hi
    return z


@package_cached
@njit(inline="always")
def _add_shape(s, x, knots, up, down):
    """``s`` plus the piecewise-linear memoryless part at input ``x``."""
    for k in range(knots.shape[0]):
        if x > knots[k]:
            s += up[k] * (x - knots[k])
        else:
            s -= down[k] * (knots[k] - x)
    return s


@package_cached
@njit
def run_kernel(u, y, z, r, w, w0, offset, knots, up, down):
    """Apply inputs ``u`` from play states ``z`` (updated in place); write outputs ``y``."""
    for t in range(u.shape[0]):
        x = u[t]
        s = offset + w0 * x
        for i in range(r.shape[0]):
            zi = _play(z[i], x, r[i])
            z[i] = zi
            s += w[i] * zi
        y[t] = _add_shape(s, x, knots, up, down)


@package_cached
@njit
def states_kernel(u, z, r, Z):
    """Play outputs for every sample: ``Z[t, i]`` (state ``z`` updated in place)."""
    for t in range(u.shape[0]):
        x = u[t]
        for i in range(r.shape[0]):
            zi = _play(z[i], x, r[i])
            z[i] = zi
            Z[t, i] = zi


@package_cached
@njit
def analytic_kernel(yd, u_out, clipped, z, r, w, w0, offset, r_inv, w_inv, w0_inv,
                    lo_lim, hi_lim, ytol):
    """Kuhnen's analytic inverse (a PI operator of its own), clipped to the drive limits."""
    n = r.shape[0]
    zp = np.empty(n)
    for t in range(yd.shape[0]):
        yt = yd[t] - offset
        # inverse play states from the forward ones: z'_j = W_j z_j + sum_{i>j} w_i z_i
        tail = 0.0
        for j in range(n - 1, -1, -1):
            zp[j] = tail
            tail += w[j] * z[j]
        W = w0
        x = w0_inv * yt
        for j in range(n):
            W += w[j]
            x += w_inv[j] * _play(W * z[j] + zp[j], yt, r_inv[j])
        flag = 0
        if x > hi_lim:
            x = hi_lim
            flag = 1
        elif x < lo_lim:
            x = lo_lim
            flag = 1
        s = w0 * x
        for i in range(n):
            zi = _play(z[i], x, r[i])
            z[i] = zi
            s += w[i] * zi
        if flag and abs(s - yt) <= ytol:
            flag = 0
        u_out[t] = x
        clipped[t] = flag


@package_cached
@njit
def trial(z, x, r, w, w0, offset, knots, up, down):
    """The output the model would give for input ``x`` from states ``z`` (unchanged)."""
    s = offset + w0 * x
    for i in range(r.shape[0]):
        s += w[i] * _play(z[i], x, r[i])
    return _add_shape(s, x, knots, up, down)


@package_cached
@njit
def bisection_kernel(yd, u_out, clipped, z, r, w, w0, offset, knots, up, down,
                     lo_lim, hi_lim, xtol, ytol):
    """Inverse by bisection on the current branch (any monotone model), clipped."""
    for t in range(yd.shape[0]):
        target = yd[t]
        flag = 0
        ylo = trial(z, lo_lim, r, w, w0, offset, knots, up, down)
        yhi = trial(z, hi_lim, r, w, w0, offset, knots, up, down)
        if target >= yhi:
            x = hi_lim
            if target > yhi + ytol:
                flag = 1
        elif target <= ylo:
            x = lo_lim
            if target < ylo - ytol:
                flag = 1
        else:
            lo = lo_lim
            hi = hi_lim
            while hi - lo > xtol:
                mid = 0.5 * (lo + hi)
                if trial(z, mid, r, w, w0, offset, knots, up, down) < target:
                    lo = mid
                else:
                    hi = mid
            x = 0.5 * (lo + hi)
        for i in range(r.shape[0]):
            z[i] = _play(z[i], x, r[i])
        u_out[t] = x
        clipped[t] = flag
