"""Stability checks around the simulation commands.

Before a run, the linearised loops of the controller (:mod:`stagectl.analysis`) must
be stable; after it, the simulated position must stay finite and inside the stage's
travel.  An unstable closed loop is then reported as such (exit status 2 and the
reason), never as a huge settling time or error figure.
"""

from __future__ import annotations

import logging

import numpy as np

from ..errors import StagectlInputError

__all__ = ["check_linear_loops", "check_bounded"]

log = logging.getLogger("stagectl")


def check_linear_loops(params, axis: str, gains, *, what: str) -> None:
    """Refuse gains whose linearised VCM cascade has an unstable closed loop.

    The linearisation is the cascade of :func:`stagectl.stages.vcm_xy.loops.vcm_cascade_loops`
    (backward-difference velocity, with the disturbance observer when the gains run it).
    Forms it does not linearise (the Kalman velocity, the Y state-feedback loop) are
    checked on the plain cascade of the same gains; their closed loop differs, so an
    unstable linearisation is only logged as a warning there.

    Parameters
    ----------
    params : VcmStageParams
        The controller's model.
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains
        The gains.
    what : str
        What runs them, for the message (``"--gains paper-sim on models/vcm_xy.toml"``).

    Raises
    ------
    StagectlInputError
        Naming the unstable loop and its largest closed-loop pole.
    """
    import control as ct

    from ..analysis.margins import STABILITY_TOL
    from ..stages.vcm_xy.loops import linearised, vcm_cascade_loops

    import dataclasses

    held = linearised(gains)
    plain = gains if held else dataclasses.replace(
        gains, velocity_estimator="diff", friction_compensation="fixed", position_loop="cascade")
    loops = vcm_cascade_loops(params.first(), axis, plain)
    # every loop's closed loop is the whole cascade: the outer loop first (its rate)
    for name, lp in reversed(list(loops.items())):
        with np.errstate(all="ignore"):
            poles = np.asarray(ct.poles(ct.feedback(lp.L, 1)), dtype=complex)
        if not poles.size:
            continue
        radius = float(np.max(np.abs(poles)))
        if not np.isfinite(radius) or radius - 1.0 > STABILITY_TOL:
            message = (f"the closed loop is unstable: {what} gives a linearised {name} loop "
                       f"(axis {axis}, {1 / lp.dt:g} Hz) with a closed-loop pole at |z| = {radius:.4g} "
                       f"> 1 (growing {np.log(radius) / lp.dt:.3g} /s); "
                       "see stagectl loops for its margins")
            if held:
                raise StagectlInputError(message)
            log.warning("warning: %s (the run's estimator or state loop is not in the "
                        "linearisation)", message)
            return


def check_bounded(t, position, *, travel: float, what: str, unit_scale: float = 1e3,
                  unit: str = "mm") -> None:
    """Refuse a simulated run whose position diverges (non-finite or outside the travel).

    Parameters
    ----------
    t : array_like
        Time [s].
    position : array_like
        Simulated position [m].
    travel : float
        Largest magnitude a bounded run reaches [m] (half the stroke about the centre).
    what : str
        The run, for the message.
    unit_scale, unit : float, str
        Display unit of positions.

    Raises
    ------
    StagectlInputError
        With the time and position where the run left the travel.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(position, dtype=float)
    with np.errstate(invalid="ignore"):
        out = ~np.isfinite(x) | (np.abs(x) > travel)
    if not out.any():
        return
    k = int(np.argmax(out))
    reached = ("a non-finite value" if not np.isfinite(x[k]) else
               f"{x[k] * unit_scale:.4g} {unit}")
    peak = np.nanmax(np.abs(np.where(np.isfinite(x), x, np.nan))) if np.isfinite(x).any() else np.nan
    raise StagectlInputError(
        f"the closed loop is unstable or the run leaves the travel: {what} reaches {reached} at "
        f"t = {t[k] * 1e3:.4g} ms, outside ±{travel * unit_scale:.4g} {unit}"
        + (f" (peak {peak * unit_scale:.4g} {unit})" if np.isfinite(peak) else "")
        + "; its figures would be meaningless (check the gains, the model's rates and the "
          "command)")
