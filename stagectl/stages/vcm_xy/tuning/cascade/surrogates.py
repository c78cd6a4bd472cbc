"""Smooth surrogates of the simulator's switches for the cascade rollout: the tanh
Stribeck law's slope, a log-sum-exp maximum, the encoder's smoothed rounding, the
smoothed last exit from the band, a smooth absolute value and clip."""

from __future__ import annotations

import functools
import math

import casadi as ca

from .....nonlinear.friction import stribeck_force

@functools.lru_cache(maxsize=None)
def _stribeck_slope(eps: float) -> ca.Function:
    """``dF/dv (v, Fc, Fst, vs)`` of the one Stribeck law's tanh surrogate (width
    ``eps``), by CasADi's differentiation of :func:`stribeck_force` itself."""
    v, fc, fst, vs = (ca.SX.sym(n) for n in ("v", "Fc", "Fst", "vs"))
    f = stribeck_force(v, fc, fst, vs, smooth=eps)
    return ca.Function("stribeck_slope", [v, fc, fst, vs], [ca.jacobian(f, v)])


def _smooth_max(x, k: float = 300.0):
    """Log-sum-exp maximum of the entries of a row (over-estimates by at most
    ``log(n)/k``)."""
    m = ca.mmax(x)
    return m + ca.log(ca.sum2(ca.exp(k * (x - m)))) / k


def smooth_quantiser(x, q: float, r):
    r"""The encoder's rounding ``q round(x/q)``, smoothed: :math:`x - \tfrac{q}{\pi}
    \operatorname{atan2}(r \sin\theta, 1 + r\cos\theta)`, :math:`\theta = 2\pi x/q`
    (the Fourier series of the sawtooth ``x - q round(x/q)`` with its n-th harmonic
    weighted by :math:`r^n`): the exact position at ``r = 0``, the staircase as
    :math:`r \to 1`, smooth for ``r < 1``.

    Parameters
    ----------
    x : casadi expression or float
        Position [m].
    q : float
        Quantum [m] (``0``: no quantisation).
    r : casadi expression or float
        Sharpness in ``[0, 1)`` [1].
    """
    if not q:
        return x
    th = (2 * math.pi / q) * x
    return x - (q / math.pi) * ca.atan2(r * ca.sin(th), 1 + r * ca.cos(th))


def _last_exit_time(e, b, width, Tp, log_weight):
    r"""Smoothed time of the last exit of the error row ``e`` from the band ``+-b`` [s].

    Outside-ness :math:`s_k = \mathrm{smoothstep}((|e_k|/b - 1 + w)/(2w))` (0 inside
    ``(1 - w) b``, 1 beyond ``(1 + w) b``, :math:`C^1`), "not settled at k"
    :math:`o_k = 1 - \exp(-3 \sum_{j \ge k} s_j)`, :math:`T = T_p \sum_k o_k`: the
    settling time ``stagectl step`` measures (the end of the last interval outside the
    band) when the error crosses the edge sharply, smooth in the gains otherwise; a
    response resting anywhere inside the band costs nothing.  Plus ``log_weight`` times
    the mean excess :math:`\log(|e|/b)^+` over the last quarter of the samples, a
    gradient for a response that has not settled by the end.
    """
    a = ca.sqrt(e * e + (1e-3 * b) ** 2)
    t = ca.fmin(ca.fmax((a / b - 1 + width) / (2 * width), 0), 1)
    sk = t * t * (3 - 2 * t)
    R = ca.sum2(sk) - ca.cumsum(sk, 1) + sk                  # sum over j >= k
    T = ca.sum2(1 - ca.exp(-3 * R)) * Tp
    N = e.shape[1]
    k0 = (3 * N) // 4
    ex = ca.fmax(ca.log(a[:, k0:] / b), 0)
    return T + log_weight * ca.sum2(ex) * Tp * N / (N - k0)


def _smooth_abs(x, d):
    return ca.sqrt(x * x + d * d)


def _smooth_clip(u, U, k):
    sp = lambda x: ca.log1p(ca.exp(-ca.fabs(k * x))) / k + ca.fmax(x, 0)   # noqa: E731 (stable softplus)
    return u - sp(u - U) + sp(-u - U)
