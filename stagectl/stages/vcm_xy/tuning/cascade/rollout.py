"""The current-loop ticks of one outer period, symbolic (CasADi): the rollout's inner
loop around the axis's zero-order-hold model with tanh friction."""

from __future__ import annotations

import casadi as ca

from ...cascade import CascadeGains
from .....nonlinear.friction import stribeck_force
from .problem import CascadeProblem
from .surrogates import _smooth_clip, _stribeck_slope

def _current_ticks(pr: CascadeProblem, base: CascadeGains, ndiv: int, x, iref, vlead, Icur,
                   Ad, Bd, C, friction, pi_clamp: bool = False):
    """The ``ndiv`` current-loop ticks of one outer period, symbolic: the current PI and
    back-EMF feed-forward, the drive's smooth clip at ``pr.u_max`` and the plant's ZOH
    step with the tanh friction of coil and table (linearly implicit with
    ``pr.friction_implicit``).

    Returns ``(x, Icur, isum, upre, ys)``: the plant state and current-PI integral after
    the period, the sum of the measured coil currents at the ticks, the command before
    the clip at each tick and the plant outputs ``C x`` at each tick (before its update).
    With ``pi_clamp`` the current PI's output is clipped at ``base.u_max`` and its
    integral held while beyond it in the error's direction, as the kernel's PI does
    (smoothly; a loop that drives into the supply limit winds it otherwise).
    """
    Fc, Fst, share, vs = friction
    dt = 1.0 / base.current_rate
    eps = pr.friction_eps

    def fric(v):
        return stribeck_force(v, Fc, Fst, vs, smooth=eps)       # the tanh surrogate

    dfric_law = _stribeck_slope(eps)

    def dfric(v):
        return dfric_law(v, Fc, Fst, vs)                       # d fric / dv, exact

    # velocity rows of the coil and the table, and their response to the friction
    # forces over one tick (for the linearly implicit friction below)
    cv, ct_ = C[3, :], C[1, :]
    beta = [[ca.mtimes(cv, Bd[:, 1]), ca.mtimes(cv, Bd[:, 2])],
            [ca.mtimes(ct_, Bd[:, 1]), ca.mtimes(ct_, Bd[:, 2])]]
    shares = (share, 1 - share)
    upre, ys = [], []
    isum_n = 0.0
    for _ in range(ndiv):
        yi = ca.mtimes(C, x)
        ys.append(yi)
        isum_n = isum_n + yi[2]
        ei = iref - yi[2]
        upi = base.Kcp * ei + Icur
        if pi_clamp:
            ku = 200.0 / base.u_max
            # logistic steps as tanh (no overflow in their derivatives)
            sg = 0.5 + 0.5 * ca.tanh(ei / 2e-3)              # the error's direction, smooth
            hold = ((0.5 + 0.5 * ca.tanh(0.5 * ku * (upi - base.u_max))) * sg
                    + (0.5 + 0.5 * ca.tanh(0.5 * ku * (-upi - base.u_max))) * (1 - sg))
            upi = _smooth_clip(upi, base.u_max, ku)
        u = upi + base.Kb_ff * vlead
        upre.append(u)
        us = _smooth_clip(u, pr.u_max, 20.0 / pr.u_max * 10)
        xf = ca.mtimes(Ad, x) + Bd[:, 0] * us
        v0 = (yi[3], yi[1])
        f0 = [-s_ * fric(v) for s_, v in zip(shares, v0)]
        if pr.friction_implicit:
            # F = f(v0) + f'(v0) (v1 - v0), v1 = v_free + beta F: a 2x2 solve per tick,
            # stable for a steep tanh (a stiction-like hold at rest)
            d = [-s_ * dfric(v) for s_, v in zip(shares, v0)]
            vfree = (ca.mtimes(cv, xf), ca.mtimes(ct_, xf))
            r0 = [f0[i] + d[i] * (vfree[i] - v0[i]) for i in range(2)]
            a11, a12 = 1 - d[0] * beta[0][0], -d[0] * beta[0][1]
            a21, a22 = -d[1] * beta[1][0], 1 - d[1] * beta[1][1]
            det = a11 * a22 - a12 * a21
            F_coil = (a22 * r0[0] - a12 * r0[1]) / det
            F_table = (a11 * r0[1] - a21 * r0[0]) / det
        else:
            F_coil, F_table = f0
        x = xf + Bd[:, 1] * F_coil + Bd[:, 2] * F_table
        Icur = Icur + dt * base.Kci * ei * ((1 - hold) if pi_clamp else 1)
    return x, Icur, isum_n, upre, ys
