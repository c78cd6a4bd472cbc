"""The controller contract of the sampled-data simulator, written once and checked.

A controller is any object with these members (python-control's
``NonlinearIOSystem`` documents its update function the same way):

``dt`` : float
    Sample period of its fastest loop [s], > 0.  :func:`stagectl.sim.simulate` ticks
    it at ``0, dt, 2 dt, ...`` and holds its outputs in between (zero-order hold).
``inputs`` : sequence of str
    Names of the plant outputs it measures, in the order of ``y`` (e.g.
    ``["pos_table"]``); each must be an output of the plant.
``outputs`` : sequence of str
    Names of the plant inputs it drives, in the order of ``u`` (e.g. ``["u_cmd"]``).
``signals`` : sequence of str, optional
    Names of extra signals it reports after ``outputs`` (references, loop internals),
    recorded in the result under these names.
``reset()``
    Return to the initial state (called before every run).
``step(t, y) -> u``
    One tick at time ``t`` [s] with the measured ``y`` (array, ``len(inputs)``):
    returns ``u`` (array, ``len(outputs) + len(signals)``) in SI units.
``compile(t_ticks)``, optional
    The same law as a :class:`stagectl.sim.CompiledController` (numba kernel,
    parameters, state, reference samples at ``t_ticks``), run inside the compiled loop.

References are part of the controller: it holds its reference and evaluates it in
``step``/``compile``.  One convention holds for the controllers of stagectl
(:class:`stagectl.control.PIDController`, the PZT stage's
``FeedforwardPIDController``, the VCM stage's ``CascadeController``): a reference is

- a :class:`stagectl.trajectories.Trajectory` (every controller): its position
  ``evaluate(t).pos`` of the axis each loop follows [m].  A loop follows the axis
  named as its measured output when the trajectory has one, else the trajectory's
  axes in the order of the loops (:func:`trajectory_reference`);
- a callable ``r(t)`` (PID and PZT controllers): for a single loop vectorised over a
  time array (same shape out), for several loops an array ``(n_loops,)`` at a time;
- a number (PID): a constant set-point.

The three forms of the same reference give the same run to the bit.
"""

from __future__ import annotations

import math
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from ..errors import StagectlInputError

__all__ = ["Controller", "check_controller", "trajectory_reference"]


@runtime_checkable
class Controller(Protocol):
    """What :func:`stagectl.sim.simulate` needs of a controller (see the module text)."""

    dt: float
    inputs: Sequence[str]
    outputs: Sequence[str]

    def reset(self) -> None:
        """Return to the initial state."""

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """One tick: measured ``y`` at time ``t`` -> drive (and reported signals)."""


def _names(obj, attr: str, what: str) -> list[str]:
    names = getattr(obj, attr, None)
    if names is None:
        raise StagectlInputError(f"controller {type(obj).__name__}: missing '{attr}' ({what})")
    if isinstance(names, str) or not all(isinstance(s, str) for s in names):
        raise StagectlInputError(f"controller {type(obj).__name__}: '{attr}' must be a "
                                 f"sequence of signal names, got {names!r}")
    return list(names)


def check_controller(controller, plant=None) -> None:
    """Check ``controller`` against the controller contract, with clear errors.

    Parameters
    ----------
    controller : object
        The controller to check.
    plant : stagectl.sim.SampledPlant, optional
        When given, every name in ``inputs`` must be one of its outputs and every name
        in ``outputs`` one of its inputs.

    Raises
    ------
    StagectlInputError
        Naming the member that is missing or wrong.
    """
    name = type(controller).__name__
    dt = getattr(controller, "dt", None)
    try:
        dt = float(dt)
    except (TypeError, ValueError):
        raise StagectlInputError(f"controller {name}: 'dt' must be a sample period in s, "
                                 f"got {dt!r}") from None
    if not (math.isfinite(dt) and dt > 0):
        raise StagectlInputError(f"controller {name}: dt = {dt} s must be > 0 and finite")
    ins = _names(controller, "inputs", "the measured plant outputs")
    outs = _names(controller, "outputs", "the driven plant inputs")
    if not outs:
        raise StagectlInputError(f"controller {name}: 'outputs' is empty (it drives nothing)")
    for meth in ("reset", "step"):
        if not callable(getattr(controller, meth, None)):
            raise StagectlInputError(f"controller {name}: missing method '{meth}()'")
    if plant is not None:
        for s in ins:
            if s not in plant.output_names:
                raise StagectlInputError(f"controller {name} measures '{s}', which is not an "
                                         f"output of the plant ({', '.join(plant.output_names)})")
        for s in outs:
            if s not in plant.input_names:
                raise StagectlInputError(f"controller {name} drives '{s}', which is not an "
                                         f"input of the plant ({', '.join(plant.input_names)})")


def trajectory_reference(trajectory, loops, *, axis=None):
    """The reference function of ``trajectory`` for the loops measuring ``loops``.

    Parameters
    ----------
    trajectory : stagectl.trajectories.Trajectory
        The reference.
    loops : sequence of str
        The measured output of each loop (the controller's ``inputs``).
    axis : str or sequence of str, optional
        The trajectory axis each loop follows; None: the axis named as the loop's
        measured output if the trajectory has all of them, else the trajectory's axes
        in order (then it must have one axis per loop).

    Returns
    -------
    callable
        ``r(t)`` -> positions [m] of shape ``(len(loops),) + shape(t)``.

    Raises
    ------
    StagectlInputError
        ``trajectory`` is not a Trajectory, or its axes do not match the loops.

    Examples
    --------
    >>> from stagectl.trajectories import Circle
    >>> r = trajectory_reference(Circle(4e-3, 0.01), ["y", "x"])
    >>> r(0.0).shape
    (2,)
    """
    from ..trajectories import Trajectory

    if not isinstance(trajectory, Trajectory):
        raise StagectlInputError(f"reference: {type(trajectory).__name__} is not a Trajectory")
    loops = list(loops)
    axes = tuple(trajectory.axes)
    if axis is not None:
        names = [axis] if isinstance(axis, str) else list(axis)
        missing = [a for a in names if a not in axes]
        if missing or len(names) != len(loops):
            raise StagectlInputError(f"reference: axis {axis!r} does not name one trajectory axis "
                                     f"per loop ({len(loops)}; trajectory axes: {', '.join(axes)})")
    elif all(m in axes for m in loops):
        names = loops
    elif len(axes) == len(loops):
        names = list(axes)
    else:
        raise StagectlInputError(f"reference: a trajectory of axes {', '.join(axes)} for "
                                 f"{len(loops)} loop(s) measuring {', '.join(loops)}: name the "
                                 "axis each loop follows (axis=...)")
    idx = [axes.index(a) for a in names]

    def r(t):
        pos = trajectory.evaluate(np.ravel(np.asarray(t, dtype=float))).pos[idx]
        return pos.reshape((len(idx),) + np.shape(t))

    return r
