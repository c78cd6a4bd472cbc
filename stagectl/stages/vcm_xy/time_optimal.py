r"""Minimum-time rest-to-rest move of a voice-coil axis (CasADi/IPOPT), the physical
limit a positioning loop is measured against.

Rigid-body model of one VCM axis (coil and table moving as one mass
:math:`M = M_r + M_{table}`, Wang et al. 2014 eqs 1-2 with the viscous term of eq 5):

.. math::

    L_m \dot i = U - R_m i - K_B v, \qquad M \dot v = K_F i - \mu v - F_c, \qquad \dot x = v

with :math:`|U| \le U_{max}`, from rest at 0 to rest at the distance ``d``
(:math:`v = 0`, :math:`i = i_{hold}`).  Direct multiple shooting with ``N``
intervals of a free common length, RK4 integration, IPOPT.

Examples
--------
>>> from stagectl.stages.vcm_xy.params import load_vcm
>>> p, _ = load_vcm()
>>> round(vcm_minimum_time_move(p, "x", U_max=24.0).duration * 1e3, 1)   # ms, 2 mm
20.5
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...errors import StagectlInputError

__all__ = ["MinimumTimeMove", "minimum_time_move", "vcm_minimum_time_move"]


@dataclass(frozen=True)
class MinimumTimeMove:
    """Result: duration [s], time grid [s], voltage [V], current [A], velocity [m/s],
    position [m] on the shooting grid."""

    duration: float
    t: np.ndarray
    U: np.ndarray
    i: np.ndarray
    v: np.ndarray
    x: np.ndarray
    status: str


def minimum_time_move(*, M: float, KF: float, KB: float, Rm: float, Lm: float, mu: float,
                      U_max: float, distance: float, Fc: float = 0.0,
                      n_intervals: int = 100) -> MinimumTimeMove:
    """Minimum-time rest-to-rest move (all quantities SI); see the module docstring."""
    for name, v in (("M", M), ("KF", KF), ("Rm", Rm), ("Lm", Lm), ("U_max", U_max),
                    ("distance", distance)):
        if not (math.isfinite(v) and v > 0):
            raise StagectlInputError(f"{name}={v} must be > 0")
    if Fc >= KF * U_max / Rm:
        raise StagectlInputError(f"Fc={Fc} N exceeds the stall force KF*U_max/Rm; the axis cannot move")
    N = int(n_intervals)
    X = ca.MX.sym("X", 3, N + 1)          # i, v, x
    U = ca.MX.sym("U", 1, N)
    T = ca.MX.sym("T")
    s, u = ca.MX.sym("s", 3), ca.MX.sym("u")
    sign = ca.if_else(s[1] >= 0, 1, -1) if Fc else 0
    rhs = ca.vertcat((u - Rm * s[0] - KB * s[1]) / Lm,
                     (KF * s[0] - mu * s[1] - Fc * sign) / M, s[1])
    f = ca.Function("f", [s, u], [rhs])
    h = T / N
    g = []
    for k in range(N):
        xk, uk = X[:, k], U[0, k]
        k1 = f(xk, uk)
        k2 = f(xk + h / 2 * k1, uk)
        k3 = f(xk + h / 2 * k2, uk)
        k4 = f(xk + h * k3, uk)
        g.append(X[:, k + 1] - (xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)))
    i_hold = Fc / KF if Fc else 0.0
    g += [X[:, 0], X[:, N] - ca.DM([i_hold, 0.0, distance])]
    # rough start: the rigid body's bang-bang time with the stall force
    a = (KF * U_max / Rm - Fc) / M
    T0 = 2 * math.sqrt(distance / a)
    tt = np.linspace(0, 1, N + 1)
    x0 = np.concatenate([np.zeros((1, N + 1)), np.zeros((1, N + 1)), distance * tt[None]], axis=0)
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U), T), "f": T, "g": ca.vertcat(*g)}
    solver = ca.nlpsol("min_time", "ipopt", nlp, {"ipopt.print_level": 0, "ipopt.sb": "yes",
                                                  "print_time": False, "ipopt.max_iter": 500})
    nx = 3 * (N + 1)
    lbx = np.concatenate([-np.inf * np.ones(nx), -U_max * np.ones(N), [1e-6]])
    ubx = np.concatenate([np.inf * np.ones(nx), U_max * np.ones(N), [100 * T0]])
    sol = solver(x0=np.concatenate([x0.ravel(order="F"), np.zeros(N), [T0]]),
                 lbx=lbx, ubx=ubx, lbg=0, ubg=0)
    st = solver.stats()
    if not st["success"]:
        raise StagectlInputError(f"minimum-time problem not solved: {st['return_status']}")
    z = np.asarray(sol["x"]).ravel()
    Xs = z[:nx].reshape((3, N + 1), order="F")
    Us = z[nx:nx + N]
    Tm = float(z[-1])
    return MinimumTimeMove(Tm, np.linspace(0, Tm, N + 1), Us, Xs[0], Xs[1], Xs[2], st["return_status"])


def vcm_minimum_time_move(p, axis: str = "x", *, distance: float = 2e-3,
                          U_max: float | None = None, friction: bool = False,
                          n_intervals: int = 100) -> MinimumTimeMove:
    """:func:`minimum_time_move` for a VCM axis of :class:`~stagectl.stages.vcm_xy.params.VcmStageParams`
    (mass: coil plus X table, or coil plus Y fin and table)."""
    M = p.Mr + (p.M3 if axis == "x" else p.M1 + p.M2)
    return minimum_time_move(M=M, KF=p.KF, KB=p.KB, Rm=p.Rm, Lm=p.Lm, mu=p.mu,
                             U_max=p.U_max if U_max is None else U_max, distance=distance,
                             Fc=p.Fc if friction else 0.0, n_intervals=n_intervals)
