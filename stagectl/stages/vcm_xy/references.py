"""Reference motion of the VCM cascade: the step command's motion profile and the
feasibility of a trajectory (stroke and supply voltage) on one axis."""

from __future__ import annotations

import dataclasses

import numpy as np

from ...errors import StagectlInputError
from ...trajectories import Dwell, MoveSequence, SCurveMove, Trajectory, check_stroke
from .gains import CascadeGains, moving_mass
from .params import CascadeDesign, VcmStageParams
from .tuning.profiles import voltage_limited_step

__all__ = ["step_reference", "required_voltage", "check_trajectory"]


def step_reference(initial: float, target: float, *, axis: str = "x", duration: float = 0.25,
                   design: CascadeDesign | None = None, gains: CascadeGains | None = None,
                   params: VcmStageParams | None = None):
    """The motion profile of a step command: a jerk-limited move
    (:meth:`~stagectl.trajectories.SCurveMove.with_duration`) lasting the design
    settling time, then rest until ``duration`` [s].

    The inertia, friction and damping compensators need ``(x_r, v_r, a_r)``; an ideal
    step has none, so its compensation would be idle and friction would be left to the
    integrator.  With the profile the table settles when the move ends if the
    compensated loop keeps the following error inside the band.

    ``gains`` with ``profile_voltage > 0`` (and ``params``, the plant the profile is
    computed for) give the minimum-time move under that voltage; with
    ``move_time > 0`` the S-curve lasts ``move_time``.

    Parameters
    ----------
    initial, target : float
        Start and end of the step [m].
    axis : str
        Axis name of the trajectory.
    duration : float
        Total length: the move, then rest [s].
    design : CascadeDesign, optional
        Supplies the move's duration (``settling_time``); None: ``params.design`` when
        ``params`` is given, else the bundled model file's ``[control]`` group.
    gains : CascadeGains, optional
        Tuned gains whose ``profile_voltage`` / ``move_time`` choose the profile.
    params : VcmStageParams, optional
        The plant a voltage-limited profile is computed for.
    """
    d = design if design is not None else (params.design if params is not None
                                           else CascadeDesign.from_model())
    if gains is not None and gains.profile_voltage > 0:
        if params is None:
            raise StagectlInputError("step_reference: a voltage-limited profile needs params")
        return voltage_limited_step(params, axis, initial, target, gains.profile_voltage,
                                    duration=duration)
    if gains is not None and gains.move_time > 0:
        d = dataclasses.replace(d, settling_time=gains.move_time)
    move = SCurveMove.with_duration(initial, target, d.settling_time, axis=axis)
    rest = duration - move.duration
    return MoveSequence([move, Dwell(target, rest, axis=axis)]) if rest > 0 else move


def required_voltage(traj: Trajectory, p: VcmStageParams, axis: str, *, dt: float = 1e-4
                     ) -> float:
    """Largest coil voltage the rigid-body model needs to follow ``traj`` [V]:
    :math:`U = R_m i + L_m \\dot i + K_B v`, :math:`K_F i = M a + F_c\\,\\mathrm{sign}(v) + \\mu v`
    (eqs 1, 2 and 5 with the coil and table as one body)."""
    s = traj.sample(dt)
    j = traj.axes.index(axis) if axis in traj.axes else 0
    v, a = s.vel[j], s.acc[j]
    # Coulomb friction through the same linear zone |v| < vs as the compensator
    i = (moving_mass(p, axis) * a + p.Fc * np.clip(v / p.vs, -1, 1) + p.mu * v) / p.KF
    di = np.gradient(i, dt) if len(i) > 1 else np.zeros_like(i)
    return float(np.max(np.abs(p.Rm * i + p.Lm * di + p.KB * v)))


def check_trajectory(traj: Trajectory, p: VcmStageParams, axis: str, *, margin: float = 0.9
                     ) -> None:
    """Raise :class:`StagectlInputError` if ``traj`` leaves the stroke or needs more
    than ``margin`` of the supply voltage on ``axis`` (see :func:`required_voltage`)."""
    check_stroke(traj, p.stroke)
    U = required_voltage(traj, p, axis)
    if U > margin * p.U_max:
        raise StagectlInputError(
            f"trajectory needs {U:.1f} V on axis {axis}, beyond {margin:.0%} of the "
            f"{p.U_max:g} V supply: slow it down or shorten it")



class _AxisView(Trajectory):
    """One axis of a multi-axis trajectory, named ``axis``."""

    def __init__(self, traj: Trajectory, axis: str):
        self._traj, self._i = traj, traj.axes.index(axis)
        self.axes, self.duration = (axis,), traj.duration

    def _evaluate(self, t):
        s = self._traj.evaluate(t)
        i = self._i
        return s.pos[i:i + 1], s.vel[i:i + 1], s.acc[i:i + 1]
