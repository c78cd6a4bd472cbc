"""Compiled (numba) inner loops of the sampled-data simulator.

One plant substep of length ``h``: ``x <- Ad x + Bd u + Bf f`` with ``u`` held
(zero-order hold) and the friction forces ``f`` held over the substep, chosen by a
time-stepping rule for set-valued friction: a body that would reverse or that is at
rest is stopped exactly at the end of the substep if the force needed for that
is within the friction limit (stick), otherwise it slides with the Stribeck force
(Gauss-Seidel over the friction elements, which the plant couples through ``Bf``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..nonlinear.friction import stribeck_magnitude

__all__ = ["advance", "measure", "run_batch", "V_STICK"]

#: speed below which a body counts as at rest [m/s]
V_STICK = 1e-9


@njit(cache=True)
def _matvec(M, v, out):
    for i in range(M.shape[0]):
        s = 0.0
        for j in range(M.shape[1]):
            s += M[i, j] * v[j]
        out[i] = s


# not cached: it compiles in stribeck_magnitude (nonlinear/friction.py), and numba keys
# a cached kernel on its own source file only, so an edit there would leave a stale copy
@njit
def _friction(v0, vfree, W, fr, f):
    nf = fr.shape[0]
    for j in range(nf):
        if abs(v0[j]) > V_STICK:
            f[j] = -math.copysign(stribeck_magnitude(abs(v0[j]), fr[j, 0], fr[j, 1], fr[j, 2]), v0[j])
        else:
            f[j] = 0.0
    for sweep in range(3):
        for j in range(nf):
            vw = vfree[j]
            for l in range(nf):
                if l != j:
                    vw += W[j, l] * f[l]
            wjj = W[j, j]
            if abs(v0[j]) > V_STICK:
                fmag = stribeck_magnitude(abs(v0[j]), fr[j, 0], fr[j, 1], fr[j, 2])
                fs = -math.copysign(fmag, v0[j])
                if (vw + wjj * fs) * v0[j] > 0.0 or wjj <= 0.0:
                    f[j] = fs                       # keeps sliding the same way
                    continue
                fmax = max(fr[j, 1], fmag)
            else:
                fmax = fr[j, 1]                     # break-away force at rest
            f0 = -vw / wjj                          # force that ends the substep at rest
            if abs(f0) <= fmax:
                f[j] = f0
            else:
                f[j] = -math.copysign(fmax, vw)


# not cached: it compiles in stribeck_magnitude (nonlinear/friction.py) through
# _friction (see there)
@njit
def advance(x, ud, Ad, Bf, Cv, W, fr, nsub, f, work):
    """``nsub`` substeps from ``x`` (in place) with the held input term ``ud = Bd u``.

    ``work`` is scratch space of at least ``n + 2 nf`` floats (no allocation per call).
    """
    n = x.shape[0]
    nf = fr.shape[0]
    xn = work[:n]
    v0 = work[n:n + nf]
    vfree = work[n + nf:n + 2 * nf]
    for s in range(nsub):
        _matvec(Ad, x, xn)
        for i in range(n):
            xn[i] += ud[i]
        if nf > 0:
            _matvec(Cv, x, v0)
            _matvec(Cv, xn, vfree)
            _friction(v0, vfree, W, fr, f)
            for i in range(n):
                for j in range(nf):
                    xn[i] += Bf[i, j] * f[j]
        for i in range(n):
            x[i] = xn[i]


@njit(cache=True)
def measure(y, meas_idx, quant, noise_row, ym):
    """Measured outputs: selected ``y`` plus noise, rounded to the quantum."""
    for j in range(meas_idx.shape[0]):
        v = y[meas_idx[j]] + noise_row[j]
        q = quant[j]
        ym[j] = np.rint(v / q) * q if q > 0.0 else v


@njit(cache=True)
def _pick(a, b):
    return a[b] if a.shape[0] > 1 else a[0]


# not cached: numba cannot reload a cached function whose argument is a dispatcher
# (the controller kernel); compiling it costs a few seconds once per process
@njit
def run_batch(kernel, Ad, Bu, Bf, Bdist, C, meas_idx, quant, noise, ulo, uhi, fvel, fr,
              dist, x0, cparams, cstate, ref, nsub, Tc, nu,
              out_y, out_ym, out_u, out_x):
    """Closed-loop runs of a batch; each run ``b`` uses index ``b`` of every batched array
    (or index 0 of arrays with a leading dimension of 1).

    Serial on purpose: on a 2-core machine threads gain < 2x, and numba's spinning
    worker threads slow the BLAS calls made between simulations."""
    nb = out_y.shape[0]
    nt = out_y.shape[1]
    record_x = out_x.shape[1] == nt
    for b in range(nb):
        Adb = _pick(Ad, b)
        Bub = _pick(Bu, b)
        Bfb = _pick(Bf, b)
        Bdb = _pick(Bdist, b)
        Cb = _pick(C, b)
        frb = _pick(fr, b)
        Cv = np.ascontiguousarray(Cb[fvel, :])
        W = Cv @ Bfb
        x = _pick(x0, b).copy()
        state = _pick(cstate, b).copy()
        params = _pick(cparams, b)
        refb = _pick(ref, b)
        noiseb = _pick(noise, b)
        distb = _pick(dist, b)
        u = np.zeros(out_u.shape[2])
        ym = np.zeros(meas_idx.shape[0])
        f = np.zeros(frb.shape[0])
        work = np.empty(x.shape[0] + 2 * frb.shape[0])
        y = np.zeros(Cb.shape[0])
        ud = np.zeros(x.shape[0])
        for k in range(nt):
            _matvec(Cb, x, y)
            measure(y, meas_idx, quant, noiseb[k if noiseb.shape[0] > 1 else 0], ym)
            kernel(k, k * Tc, ym, refb[k], state, params, u)
            for i in range(nu):
                u[i] = min(max(u[i], ulo[i]), uhi[i])
            out_y[b, k] = y
            out_ym[b, k] = ym
            out_u[b, k] = u
            if record_x:
                out_x[b, k] = x
            drow = distb[k if distb.shape[0] > 1 else 0]
            for i in range(x.shape[0]):
                s = 0.0
                for j in range(nu):
                    s += Bub[i, j] * u[j]
                for j in range(drow.shape[0]):
                    s += Bdb[i, j] * drow[j]
                ud[i] = s
            advance(x, ud, Adb, Bfb, Cv, W, frb, nsub, f, work)
