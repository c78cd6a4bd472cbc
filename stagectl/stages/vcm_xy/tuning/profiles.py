r"""Step motion profiles for the VCM cascade: the minimum-time rest-to-rest move under
a voltage below the supply (:func:`stagectl.stages.vcm_xy.time_optimal.minimum_time_move`,
rigid body with Coulomb friction), as a sampled trajectory the feed-forward can
follow.

A smooth S-curve of one duration (:meth:`stagectl.trajectories.SCurveMove.with_duration`)
needs its peak acceleration and its peak speed at nearly the same time; under the
back-EMF of the VCM (``KB v``) that costs far more voltage than the bang-bang move of
the same length, so the profile of a fast step is the minimum-time move under
``U_profile < U_supply``, the difference left to the feedback.
"""

from __future__ import annotations

import functools

import numpy as np

from ....errors import StagectlInputError
from ....trajectories import Dwell, MoveSequence, SampledTrajectory
from ..gains import moving_mass

__all__ = ["voltage_limited_move", "voltage_limited_step"]


@functools.lru_cache(maxsize=32)
def _move(M, KF, KB, Rm, Lm, mu, Fc, U, distance):
    from ..time_optimal import minimum_time_move

    m = minimum_time_move(M=M, KF=KF, KB=KB, Rm=Rm, Lm=Lm, mu=mu, U_max=U, distance=distance,
                          Fc=Fc, n_intervals=200)
    acc = (KF * m.i - mu * m.v - Fc * (m.v > 0)) / M
    acc[0] = (KF * m.i[0]) / M if m.i[0] * KF > Fc else 0.0
    acc[-1] = 0.0
    x = m.x * (distance / m.x[-1])
    v = np.maximum(m.v, 0.0)
    v[-1] = 0.0
    return m.t.copy(), x, v, acc


def voltage_limited_move(p, axis: str, start: float, end: float, U_profile: float):
    """Minimum-time move of the rigid-body axis from ``start`` to ``end`` under
    ``|U| <= U_profile`` (nominal friction ``Fc``), as a :class:`SampledTrajectory`.

    Parameters
    ----------
    p : VcmStageParams
        Plant parameters (scalars).
    axis : {"x", "y"}
        Axis (mass: coil plus X table, or coil plus Y fin and table).
    start, end : float
        Positions [m].
    U_profile : float
        Voltage the profile may use [V].
    """
    d = float(end - start)
    if d == 0:
        raise StagectlInputError("voltage-limited move: zero-length move")
    t, x, v, a = _move(float(moving_mass(p, axis)), float(p.KF), float(p.KB), float(p.Rm),
                       float(p.Lm), float(p.mu), float(p.Fc), float(U_profile), abs(d))
    s = np.sign(d)
    return SampledTrajectory(t, start + s * x, s * v, s * a, axes=(axis,))


def voltage_limited_step(p, axis: str, initial: float, target: float, U_profile: float, *,
                         duration: float = 0.25):
    """:func:`voltage_limited_move` followed by rest until ``duration`` [s].

    Parameters
    ----------
    p : VcmStageParams
        Plant parameters.
    axis : {"x", "y"}
        Axis.
    initial, target : float
        Positions [m].
    U_profile : float
        Voltage of the profile [V].
    duration : float
        Length of the whole reference [s].
    """
    move = voltage_limited_move(p, axis, initial, target, U_profile)
    rest = duration - move.duration
    return MoveSequence([move, Dwell(target, rest, axis=axis)]) if rest > 0 else move
