"""Reference trajectories: position, velocity and acceleration of one or more axes.

Every trajectory is a :class:`Trajectory`: named axes, a duration, and
:meth:`Trajectory.evaluate` giving position [m], velocity [m/s] and acceleration
[m/s^2] at any time (before ``t = 0`` it holds its start, after ``duration`` its
end, at rest).  Coordinates are measured from the centre of travel, so a stroke
``S`` allows ``|x| <= S/2`` (:func:`check_stroke`).

What is here (Wang et al. 2014, sections 3-4, and):

- :class:`Step` - an ideal position step (the paper's 2 mm step tests, Figs 12, 14);
- :class:`ParabolicMove` - point-to-point move whose velocity is a parabola in time
  (the paper's "parabola velocity" moves, Fig 15);
- :class:`SCurveMove` - jerk-limited (7-segment) point-to-point move with velocity,
  acceleration and jerk limits;
- :class:`MoveSequence` - 1-D moves and dwells one after another (ISO test cycles);
- :func:`line45` - the 45-degree line of Fig 17, out and back;
- :class:`Circle` - the circles of Fig 18 (16 mm and 4 mm diameter) at a given speed;
- :class:`ComplexTrajectory` - the smooth trajectory of eq 37;
- :class:`TimeWarp` - the same path, entered and left smoothly (no velocity step at
  the start of a circle or of eq 37);
- :class:`SampledTrajectory` / :func:`load_trajectory_csv` - a sampled trajectory
  from arrays or a CSV file (cubic-spline derivatives when velocity and
  acceleration are not given).

Examples
--------
>>> move = ParabolicMove(0.0, 2e-3, duration=0.1)
>>> s = move.evaluate([0.0, 0.05, 0.1])
>>> s.pos[0].round(6).tolist(), round(float(s.vel[0, 1]), 4)
([0.0, 0.001, 0.002], 0.03)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import DataFileError, StagectlInputError

__all__ = ["TrajectorySample", "Trajectory", "Step", "ModelStep", "ParabolicMove", "SCurveMove",
           "MoveSequence", "Dwell", "Circle", "ComplexTrajectory", "TimeWarp",
           "SampledTrajectory", "Stacked", "line45", "load_trajectory_csv",
           "check_stroke"]


@dataclass(frozen=True)
class TrajectorySample:
    """A trajectory evaluated at times ``t``.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Times [s].
    pos, vel, acc : ndarray, shape (n_axes, N)
        Position [m], velocity [m/s], acceleration [m/s^2] per axis.
    axes : tuple of str
        Axis names, in row order.
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    axes: tuple[str, ...]

    def axis(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(pos, vel, acc)`` of axis ``name``."""
        try:
            i = self.axes.index(name)
        except ValueError:
            raise StagectlInputError(f"trajectory has no axis '{name}' (axes: {self.axes})") from None
        return self.pos[i], self.vel[i], self.acc[i]


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise StagectlInputError(f"{name} must be finite, got {value}")
    return value


def _positive(name: str, value: float) -> float:
    value = _finite(name, value)
    if value <= 0:
        raise StagectlInputError(f"{name} must be > 0, got {value}")
    return value


class Trajectory:
    """Base class: named axes, a duration and position/velocity/acceleration.

    Subclasses implement ``_evaluate(t)`` for ``0 <= t <= duration`` returning three
    arrays of shape ``(n_axes, N)``.
    """

    axes: tuple[str, ...] = ("x",)
    duration: float = 0.0

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def evaluate(self, t) -> TrajectorySample:
        """Position [m], velocity [m/s] and acceleration [m/s^2] at times ``t`` [s].

        Outside ``[0, duration]`` the trajectory rests at its start or end point.

        Parameters
        ----------
        t : float or array_like, shape (N,)
            Times [s].
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        tc = np.clip(t, 0.0, self.duration)
        p, v, a = self._evaluate(tc)
        p, v, a = (np.array(np.broadcast_to(z, (len(self.axes), len(t))), dtype=float)
                   for z in (p, v, a))
        outside = (t < 0.0) | (t > self.duration)
        v[:, outside] = 0.0
        a[:, outside] = 0.0
        return TrajectorySample(t, p, v, a, tuple(self.axes))

    def sample(self, dt: float, t_final: float | None = None) -> TrajectorySample:
        """Evaluate on the grid ``0, dt, 2 dt, ...`` up to ``t_final`` (default: duration).

        Parameters
        ----------
        dt : float
            Grid step [s].
        t_final : float, optional
            End of the grid [s] (default: the duration).
        """
        dt = _positive("dt", dt)
        t_final = self.duration if t_final is None else _finite("t_final", t_final)
        n = int(math.floor(t_final / dt + 1e-9)) + 1
        return self.evaluate(np.arange(n) * dt)

    @property
    def start(self) -> np.ndarray:
        """Start position of each axis [m]."""
        return self.evaluate([0.0]).pos[:, 0]

    @property
    def end(self) -> np.ndarray:
        """End position of each axis [m]."""
        return self.evaluate([self.duration]).pos[:, 0]

    def limits(self, dt: float = 1e-4) -> dict[str, np.ndarray]:
        """Extremes sampled every ``dt``: ``pos_min``, ``pos_max``, ``vel_max``, ``acc_max``
        (the last two are absolute values), one entry per axis.

        Parameters
        ----------
        dt : float
            Sampling step [s].
        """
        s = self.sample(dt)
        return {"pos_min": s.pos.min(axis=1), "pos_max": s.pos.max(axis=1),
                "vel_max": np.abs(s.vel).max(axis=1), "acc_max": np.abs(s.acc).max(axis=1)}


def check_stroke(traj: Trajectory, stroke: float, *, dt: float = 1e-4) -> None:
    """Raise :class:`StagectlInputError` when ``traj`` leaves the travel ``|x| <= stroke/2``.

    Parameters
    ----------
    traj : Trajectory
        The reference, in coordinates measured from the centre of travel [m].
    stroke : float
        Full travel of each axis [m] (50 mm for the VCM stage, Wang et al. 2014 Table 1).
    dt : float
        Sampling step used to find the extremes [s].
    """
    lim = traj.limits(dt)
    half = stroke / 2.0
    for i, ax in enumerate(traj.axes):
        lo, hi = lim["pos_min"][i], lim["pos_max"][i]
        if lo < -half * (1 + 1e-12) or hi > half * (1 + 1e-12):
            raise StagectlInputError(
                f"trajectory axis {ax} spans {lo * 1e3:.3f} .. {hi * 1e3:.3f} mm, beyond the "
                f"{stroke * 1e3:g} mm stroke (+-{half * 1e3:g} mm about the centre of travel)")


class Step(Trajectory):
    """An ideal position step from ``initial`` to ``target`` at ``t = 0`` (one axis).

    Velocity and acceleration are zero: the step tests of Wang et al. 2014 (Figs 12,
    14) feed the position loop with a step.

    Parameters
    ----------
    initial, target : float
        Positions before and after the step [m].
    duration : float
        How long the reference lasts [s] (only sets :attr:`duration`).
    axis : str
        Axis name.
    """

    def __init__(self, initial: float, target: float, *, duration: float = 0.2, axis: str = "x"):
        self.initial = _finite("initial", initial)
        self.target = _finite("target", target)
        self.duration = _positive("duration", duration)
        self.axes = (axis,)

    def _evaluate(self, t):
        p = np.where(t > 0.0, self.target, self.initial)[None, :]
        z = np.zeros_like(p)
        return p, z, z

    def evaluate(self, t) -> TrajectorySample:
        """Position [m] (the step at ``t > 0``), zero velocity and acceleration.

        Parameters
        ----------
        t : float or array_like, shape (N,)
            Times [s].
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        p = np.where(t > 0.0, self.target, self.initial)[None, :]
        z = np.zeros_like(p)
        return TrajectorySample(t, p, z, z.copy(), self.axes)

    @property
    def end(self) -> np.ndarray:
        return np.array([self.target])


class ModelStep(Trajectory):
    """A step through a critically damped second-order reference model (one axis).

    The motion profile of a step command as the design loop itself would answer it
    (the prefilter of a two-degree-of-freedom design):

    Order 2 (double pole, acceleration jumps at the start) and order 3 (triple pole,
    acceleration starts at 0), with :math:`\\tau = \\omega t`:

    .. math::
        x_2 = x_0 + H\\,(1 - (1 + \\tau) e^{-\\tau}), \\qquad
        x_3 = x_0 + H\\,(1 - (1 + \\tau + \\tau^2/2) e^{-\\tau})

    Parameters
    ----------
    initial, target : float
        Positions before and after the step [m] (``H = target - initial``).
    omega : float
        Model natural frequency [rad/s].
    order : {2, 3}
        Number of coincident real poles.
    duration : float
        How long the reference lasts [s].
    axis : str
        Axis name.
    """

    def __init__(self, initial: float, target: float, *, omega: float, order: int = 2,
                 duration: float = 0.2, axis: str = "x"):
        if order not in (2, 3):
            raise StagectlInputError(f"ModelStep order must be 2 or 3, got {order}")
        self.order = order
        self.initial = _finite("initial", initial)
        self.target = _finite("target", target)
        self.omega = _positive("omega", omega)
        self.duration = _positive("duration", duration)
        self.axes = (axis,)

    def _evaluate(self, t):
        H, w = self.target - self.initial, self.omega
        tau = w * t
        ex = np.exp(-tau)
        if self.order == 2:
            p = self.initial + H * (1 - (1 + tau) * ex)
            v = H * w * tau * ex
            a = H * w * w * (1 - tau) * ex
        else:
            p = self.initial + H * (1 - (1 + tau + tau ** 2 / 2) * ex)
            v = H * w * tau ** 2 / 2 * ex
            a = H * w * w * (tau - tau ** 2 / 2) * ex
        return p[None], v[None], a[None]


class ParabolicMove(Trajectory):
    """Point-to-point move with a parabolic velocity profile (Wang et al. 2014, Fig 15).

    With ``tau = t / T`` and ``D = end - start``:

    .. math::
        x = x_0 + D (3\\tau^2 - 2\\tau^3), \\quad v = \\frac{6D}{T}\\tau(1-\\tau),
        \\quad a = \\frac{6D}{T^2}(1 - 2\\tau)

    The peak speed is ``1.5 |D| / T``; the acceleration jumps by ``6|D|/T^2`` at the
    start and the end.

    Parameters
    ----------
    start, end : float
        Positions [m].
    duration : float, optional
        Move time T [s].
    v_peak : float, optional
        Peak speed [m/s]; gives ``T = 1.5 |D| / v_peak``.  Give exactly one of the two.
    axis : str
        Axis name.
    """

    def __init__(self, start: float, end: float, *, duration: float | None = None,
                 v_peak: float | None = None, axis: str = "x"):
        self.p0 = _finite("start", start)
        self.p1 = _finite("end", end)
        dist = abs(self.p1 - self.p0)
        if (duration is None) == (v_peak is None):
            raise StagectlInputError("ParabolicMove: give exactly one of duration and v_peak")
        if duration is None:
            duration = 1.5 * dist / _positive("v_peak", v_peak) if dist > 0 else 0.0
            if dist == 0:
                raise StagectlInputError("ParabolicMove: zero-length move needs a duration")
        self.duration = _positive("duration", duration)
        self.axes = (axis,)

    def _evaluate(self, t):
        T, D = self.duration, self.p1 - self.p0
        tau = t / T
        p = self.p0 + D * (3 * tau ** 2 - 2 * tau ** 3)
        v = 6 * D / T * tau * (1 - tau)
        a = 6 * D / T ** 2 * (1 - 2 * tau)
        return p[None], v[None], a[None]


class SCurveMove(Trajectory):
    """Jerk-limited point-to-point move (7-segment S-curve).

    Jerk is ``+j, 0, -j, 0, -j, 0, +j`` over seven segments; the cruise speed and
    the peak acceleration are lowered when the move is too short to reach
    ``v_max`` or ``a_max``.  The profile is symmetric and rest-to-rest.

    Parameters
    ----------
    start, end : float
        Positions [m].
    v_max, a_max, j_max : float
        Velocity [m/s], acceleration [m/s^2] and jerk [m/s^3] limits.
    axis : str
        Axis name.

    Examples
    --------
    >>> m = SCurveMove(0.0, 0.01, v_max=0.2, a_max=5.0, j_max=500.0)
    >>> lim = m.limits(1e-5)
    >>> bool(lim["vel_max"][0] <= 0.2 + 1e-9), bool(lim["acc_max"][0] <= 5.0 + 1e-9)
    (True, True)
    >>> round(float(m.end[0]), 9)
    0.01
    """

    def __init__(self, start: float, end: float, *, v_max: float, a_max: float, j_max: float,
                 axis: str = "x"):
        self.p0 = _finite("start", start)
        self.p1 = _finite("end", end)
        self.v_max = _positive("v_max", v_max)
        self.a_max = _positive("a_max", a_max)
        self.j_max = _positive("j_max", j_max)
        self.axes = (axis,)
        dist = abs(self.p1 - self.p0)
        if dist == 0:
            raise StagectlInputError("SCurveMove: zero-length move")
        self._sign = 1.0 if self.p1 > self.p0 else -1.0
        j = self.j_max

        def accel_phase(v):
            ap = min(self.a_max, math.sqrt(v * j))
            return ap, v / ap + ap / j          # peak acceleration, duration of the phase

        v = self.v_max
        ap, Ta = accel_phase(v)
        if v * Ta > dist:                       # cannot reach v_max: bisect the cruise speed
            lo, hi = 0.0, v
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                if mid * accel_phase(mid)[1] > dist:
                    hi = mid
                else:
                    lo = mid
            v = lo
            ap, Ta = accel_phase(v)
        Tj = ap / j
        Tca = max(Ta - 2 * Tj, 0.0)
        Tv = max((dist - v * Ta) / v, 0.0)
        self.v_cruise, self.a_peak = v, ap
        durations = np.array([Tj, Tca, Tj, Tv, Tj, Tca, Tj])
        jerks = np.array([j, 0, -j, 0, -j, 0, j], dtype=float)
        # exact polynomial integration of the piecewise-constant jerk
        self._t0 = np.concatenate([[0.0], np.cumsum(durations)])
        self._jerk = jerks
        state = np.zeros((8, 3))                # p, v, a at each boundary
        for k, (h, jk) in enumerate(zip(durations, jerks)):
            p, vv, a = state[k]
            state[k + 1] = (p + vv * h + a * h ** 2 / 2 + jk * h ** 3 / 6,
                            vv + a * h + jk * h ** 2 / 2, a + jk * h)
        self._state = state
        self._scale = dist / state[-1, 0]       # removes round-off of the bisection
        self.duration = float(self._t0[-1])

    @classmethod
    def with_duration(cls, start: float, end: float, duration: float, *, axis: str = "x"
                      ) -> "SCurveMove":
        """The smoothest S-curve of a given duration ``T``: four equal jerk phases and
        no constant-acceleration or cruise phase, i.e. ``v_max = 2D/T``,
        ``a_max = 8D/T^2``, ``j_max = 32D/T^3`` (``D = |end - start|``).

        Parameters
        ----------
        start, end : float
            Start and end positions [m].
        duration : float
            Duration ``T`` of the move [s].
        axis : str
            Axis name.

        Examples
        --------
        >>> m = SCurveMove.with_duration(0.0, 2e-3, 0.06)
        >>> round(m.duration, 9), round(m.v_cruise, 6)
        (0.06, 0.066667)
        """
        T = _positive("duration", duration)
        D = abs(_finite("end", end) - _finite("start", start))
        if D == 0:
            raise StagectlInputError("SCurveMove: zero-length move")
        # limits a hair above the exact values so that v_max and a_max are just reached
        k = 1 + 1e-12
        return cls(start, end, v_max=2 * D / T * k, a_max=8 * D / T ** 2 * k,
                   j_max=32 * D / T ** 3, axis=axis)

    def _evaluate(self, t):
        k = np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, 6)
        h = t - self._t0[k]
        p0, v0, a0 = self._state[k].T
        jk = self._jerk[k]
        p = p0 + v0 * h + a0 * h ** 2 / 2 + jk * h ** 3 / 6
        v = v0 + a0 * h + jk * h ** 2 / 2
        a = a0 + jk * h
        s = self._sign * self._scale
        return (self.p0 + s * p)[None], (s * v)[None], (s * a)[None]


class Dwell(Trajectory):
    """Rest at ``position`` [m] for ``duration`` [s] (one axis).

    Parameters
    ----------
    position : float
        Rest position [m].
    duration : float
        Rest time [s].
    axis : str
        Axis name.
    """

    def __init__(self, position: float, duration: float, *, axis: str = "x"):
        self.position = _finite("position", position)
        self.duration = _positive("duration", duration)
        self.axes = (axis,)

    def _evaluate(self, t):
        p = np.full((1, len(t)), self.position)
        return p, np.zeros_like(p), np.zeros_like(p)


class MoveSequence(Trajectory):
    """Trajectories of the same axes played one after another.

    Each piece must start where the previous one ended (within 1 nm).

    Parameters
    ----------
    pieces : sequence of Trajectory
        The pieces, in order.
    """

    def __init__(self, pieces: Sequence[Trajectory]):
        pieces = list(pieces)
        if not pieces:
            raise StagectlInputError("MoveSequence needs at least one piece")
        self.axes = tuple(pieces[0].axes)
        for k, (a, b) in enumerate(zip(pieces, pieces[1:])):
            if tuple(b.axes) != self.axes:
                raise StagectlInputError(f"MoveSequence piece {k + 1} has axes {b.axes}, "
                                         f"expected {self.axes}")
            if np.max(np.abs(a.end - b.start)) > 1e-9:
                raise StagectlInputError(f"MoveSequence piece {k + 1} starts at {b.start} m, "
                                         f"not where piece {k} ends ({a.end} m)")
        self.pieces = pieces
        self._t0 = np.concatenate([[0.0], np.cumsum([p.duration for p in pieces])])
        self.duration = float(self._t0[-1])

    def _evaluate(self, t):
        n = len(self.axes)
        out = [np.empty((n, len(t))) for _ in range(3)]
        k = np.clip(np.searchsorted(self._t0, t, side="right") - 1, 0, len(self.pieces) - 1)
        for i, piece in enumerate(self.pieces):
            sel = k == i
            if np.any(sel):
                s = piece.evaluate(t[sel] - self._t0[i])
                out[0][:, sel], out[1][:, sel], out[2][:, sel] = s.pos, s.vel, s.acc
        return tuple(out)


class Stacked(Trajectory):
    """One-axis trajectories side by side as a multi-axis trajectory.

    The duration is the longest piece's; shorter ones rest at their end.
    """

    def __init__(self, pieces: Sequence[Trajectory], axes: Sequence[str]):
        pieces = list(pieces)
        if len(pieces) != len(axes) or any(len(p.axes) != 1 for p in pieces):
            raise StagectlInputError("Stacked needs one single-axis trajectory per axis name")
        self.pieces = pieces
        self.axes = tuple(axes)
        self.duration = max(p.duration for p in pieces)

    def _evaluate(self, t):
        ss = [p.evaluate(t) for p in self.pieces]
        return tuple(np.vstack([getattr(s, f) for s in ss]) for f in ("pos", "vel", "acc"))


def line45(length: float, *, duration: float, start=(0.0, 0.0), dwell: float = 0.05,
           back: bool = True) -> Trajectory:
    """The 45-degree line of Wang et al. 2014, Fig 17: X and Y move together.

    Each way is a :class:`ParabolicMove` of ``length / sqrt(2)`` per axis (so the
    path length is ``length``), then a dwell; with ``back`` the stage returns.

    Parameters
    ----------
    length : float
        Length of the line along the diagonal [m].
    duration : float
        Time of each way [s].
    start : (float, float)
        Start point [m].
    dwell : float
        Rest at each end [s].
    back : bool
        Return to the start (the paper shows the "positive" and "negative" motion).

    Examples
    --------
    >>> tr = line45(10e-3, duration=0.2)
    >>> tr.axes, round(float(tr.duration), 3)
    (('x', 'y'), 0.5)
    """
    length = _positive("length", length)
    d = length / math.sqrt(2.0)
    per_axis = []
    for ax, p0 in zip(("x", "y"), start):
        pieces = [ParabolicMove(p0, p0 + d, duration=duration, axis=ax), Dwell(p0 + d, dwell, axis=ax)]
        if back:
            pieces += [ParabolicMove(p0 + d, p0, duration=duration, axis=ax), Dwell(p0, dwell, axis=ax)]
        per_axis.append(MoveSequence(pieces))
    return Stacked(per_axis, ("x", "y"))


class Circle(Trajectory):
    """A circle at constant tangential speed (Wang et al. 2014, Fig 18).

    .. math::
        x = c_x + r\\cos(\\omega t + \\varphi_0), \\quad y = c_y + r\\sin(\\omega t + \\varphi_0),
        \\quad \\omega = v / r

    Starting on the circle at full speed means a velocity step; wrap it in
    :class:`TimeWarp` to enter and leave the circle smoothly on the same path.

    Parameters
    ----------
    diameter : float
        Circle diameter [m] (the paper: 16 mm and 4 mm).
    speed : float
        Tangential speed [m/s].
    centre : (float, float)
        Centre [m].
    turns : float
        Number of revolutions [1].
    phase : float
        Start angle [rad] (0: start at ``(c_x + r, c_y)``).
    """

    def __init__(self, diameter: float, speed: float, *, centre=(0.0, 0.0), turns: float = 1.0,
                 phase: float = 0.0):
        self.radius = _positive("diameter", diameter) / 2.0
        self.speed = _positive("speed", speed)
        self.centre = (_finite("centre x", centre[0]), _finite("centre y", centre[1]))
        self.omega = self.speed / self.radius
        self.phase = _finite("phase", phase)
        self.duration = _positive("turns", turns) * 2 * math.pi / self.omega
        self.axes = ("x", "y")

    def _evaluate(self, t):
        r, w = self.radius, self.omega
        th = w * t + self.phase
        c, s = np.cos(th), np.sin(th)
        p = np.vstack([self.centre[0] + r * c, self.centre[1] + r * s])
        v = np.vstack([-r * w * s, r * w * c])
        a = np.vstack([-r * w ** 2 * c, -r * w ** 2 * s])
        return p, v, a


class ComplexTrajectory(Trajectory):
    """The smooth trajectory of Wang et al. 2014, eq 37 (reconstructed from the garbled print):

    .. math::
        x_r = 4\\sin(\\pi t - \\pi/2) + 2\\sin(8\\pi t - \\pi/2), \\quad
        y_r = 4\\sin(\\pi t) + 2\\sin(8\\pi t) \\quad \\text{[mm, t in s]}

    Parameters
    ----------
    duration : float
        How long to follow it [s] (one period of the slow term is 2 s).
    scale : float
        Multiplies the amplitudes (1: the paper's 4 mm and 2 mm).
    time_scale : float
        Replaces ``t`` by ``t * time_scale`` (1: the paper's speed).
    """

    def __init__(self, duration: float = 2.0, *, scale: float = 1.0, time_scale: float = 1.0):
        self.duration = _positive("duration", duration)
        self.scale = _finite("scale", scale)
        self.time_scale = _positive("time_scale", time_scale)
        self.axes = ("x", "y")

    def _evaluate(self, t):
        k = self.time_scale
        A1, A2 = 4e-3 * self.scale, 2e-3 * self.scale
        w1, w2 = math.pi * k, 8 * math.pi * k
        terms = []
        for shift in (-math.pi / 2, 0.0):
            a1, a2 = w1 * t + shift, w2 * t + shift
            terms.append((A1 * np.sin(a1) + A2 * np.sin(a2),
                          A1 * w1 * np.cos(a1) + A2 * w2 * np.cos(a2),
                          -A1 * w1 ** 2 * np.sin(a1) - A2 * w2 ** 2 * np.sin(a2)))
        return tuple(np.vstack([terms[0][i], terms[1][i]]) for i in range(3))


class TimeWarp(Trajectory):
    """The path of ``base`` with its time ``tau(t)`` ramped in and out smoothly.

    The speed factor ``dtau/dt`` rises from 0 to 1 over ``ramp`` seconds as
    ``3s^2 - 2s^3`` (``s = t/ramp``), stays 1, and falls back to 0 over the last
    ``ramp`` seconds, so the path is unchanged but starts and ends at rest without a
    velocity step:

    .. math::
        p(t) = p_b(\\tau), \\quad v = v_b(\\tau)\\dot\\tau, \\quad
        a = a_b(\\tau)\\dot\\tau^2 + v_b(\\tau)\\ddot\\tau

    Parameters
    ----------
    base : Trajectory
        The trajectory to follow (its duration must be at least ``ramp``).
    ramp : float
        Ramp time [s]; the result lasts ``base.duration + ramp``.
    """

    def __init__(self, base: Trajectory, ramp: float):
        self.base = base
        self.ramp = _positive("ramp", ramp)
        if base.duration < self.ramp:
            raise StagectlInputError(f"TimeWarp: ramp {ramp} s is longer than the trajectory "
                                     f"({base.duration} s)")
        self.axes = tuple(base.axes)
        self.duration = base.duration + self.ramp

    def _tau(self, t):
        R, D = self.ramp, self.duration

        def up(tt):                               # tau, dtau, ddtau over a ramp starting at rest
            s = np.clip(tt / R, 0.0, 1.0)
            return R * (s ** 3 - s ** 4 / 2), 3 * s ** 2 - 2 * s ** 3, (6 * s - 6 * s ** 2) / R

        tau = np.empty_like(t)
        dt1 = np.ones_like(t)
        dt2 = np.zeros_like(t)
        a = t < R
        tau[a], dt1[a], dt2[a] = up(t[a])
        b = t > D - R
        tb, db1, db2 = up(D - t[b])
        tau[b], dt1[b], dt2[b] = self.base.duration - tb, db1, -db2
        m = ~(a | b)
        tau[m] = t[m] - R / 2
        return tau, dt1, dt2

    def _evaluate(self, t):
        tau, d1, d2 = self._tau(t)
        s = self.base.evaluate(tau)
        return s.pos, s.vel * d1, s.acc * d1 ** 2 + s.vel * d2


class SampledTrajectory(Trajectory):
    """A trajectory given by samples; linear between samples when velocity and
    acceleration are given, else a cubic spline (scipy ``CubicSpline``, natural end
    conditions) supplies them.

    Time is shifted so that the first sample is ``t = 0``.

    Parameters
    ----------
    t : array_like, shape (N,)
        Strictly increasing sample times [s].
    pos : array_like, shape (n_axes, N) or (N,)
        Positions [m].
    vel, acc : array_like, optional
        Velocities [m/s] and accelerations [m/s^2], same shape as ``pos``.
    axes : sequence of str
        Axis names.
    """

    def __init__(self, t, pos, vel=None, acc=None, *, axes: Sequence[str] = ("x",)):
        t = np.asarray(t, dtype=float)
        pos = np.atleast_2d(np.asarray(pos, dtype=float))
        if t.ndim != 1 or len(t) < 2:
            raise StagectlInputError("sampled trajectory needs at least 2 samples")
        if pos.shape != (len(axes), len(t)):
            raise StagectlInputError(f"sampled trajectory: positions have shape {pos.shape}, "
                                     f"expected {(len(axes), len(t))}")
        for name, arr in (("time", t), ("position", pos), ("velocity", vel), ("acceleration", acc)):
            if arr is not None and not np.all(np.isfinite(arr)):
                raise StagectlInputError(f"sampled trajectory: {name} holds NaN or inf")
        if np.any(np.diff(t) <= 0):
            k = int(np.argmax(np.diff(t) <= 0))
            raise StagectlInputError(f"sampled trajectory: time is not strictly increasing at sample {k + 1}")
        self.axes = tuple(axes)
        self._t = t - t[0]
        self.duration = float(self._t[-1])
        self._pos = pos
        if vel is None or acc is None:
            from scipy.interpolate import CubicSpline
            self._spline = CubicSpline(self._t, pos, axis=1, bc_type="natural")
        else:
            self._spline = None
            self._vel = np.atleast_2d(np.asarray(vel, dtype=float))
            self._acc = np.atleast_2d(np.asarray(acc, dtype=float))

    def _evaluate(self, t):
        if self._spline is not None:
            sp = self._spline
            return sp(t), sp(t, 1), sp(t, 2)
        interp = lambda arr: np.vstack([np.interp(t, self._t, row) for row in arr])  # noqa: E731
        return interp(self._pos), interp(self._vel), interp(self._acc)


def load_trajectory_csv(path: str | Path, *, time_column: str = "t",
                        axes: Sequence[str] = ("x", "y")) -> SampledTrajectory:
    """Load a sampled trajectory from a CSV file with a header row.

    Columns: ``time_column`` [s] and one position column per axis [m] named after
    the axis (``x``, ``y``); optional ``v<axis>`` [m/s] and ``a<axis>`` [m/s^2]
    columns give velocity and acceleration (all axes or none), else they come from
    a cubic spline.  Axes whose column is missing are left out, but at least one
    must be present.  A missing or non-numeric cell raises
    :class:`~stagectl.errors.DataFileError` naming the row and column.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    time_column : str
        Name of the time column [s].
    axes : sequence of str
        Names of the position columns to read [m].
    """
    from .io import read_csv_columns, read_csv_rows

    path = Path(path)
    header = [c.strip() for c in read_csv_rows(path)[0]]
    if time_column not in header:
        raise DataFileError(path, f"no '{time_column}' column (header: {', '.join(header)})")
    present = [a for a in axes if a in header]
    if not present:
        raise DataFileError(path, f"no position column among {list(axes)} (header: {', '.join(header)})")
    cols = [time_column] + present
    has_va = all(f"v{a}" in header and f"a{a}" in header for a in present)
    if has_va:
        cols += [f"v{a}" for a in present] + [f"a{a}" for a in present]
    data = read_csv_columns(path, cols, header=True)
    n = len(present)
    t, pos = data[0], np.vstack(data[1:1 + n])
    vel = np.vstack(data[1 + n:1 + 2 * n]) if has_va else None
    acc = np.vstack(data[1 + 2 * n:]) if has_va else None
    try:
        return SampledTrajectory(t, pos, vel, acc, axes=present)
    except StagectlInputError as exc:
        raise DataFileError(path, str(exc)) from None
