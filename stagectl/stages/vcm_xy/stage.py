"""The VCM direct-drive XY stage's entries in the stage registry: ``vcm-x``, ``vcm-y``."""

from __future__ import annotations

import functools

from .._registry import Experiment, Stage, StepRun
from .params import load_vcm
from .plants import vcm_dc_gains, vcm_x_axis, vcm_y_axis

__all__ = ["STAGES", "EXPERIMENTS", "SWEEP_ADAPTERS", "vcm_step"]

#: The adapter ``stagectl sweep`` runs for ``[stage] name = "vcm_xy"``.
SWEEP_ADAPTERS = {"vcm_xy": "stagectl.stages.vcm_xy.sweep:VcmStage"}


def vcm_step(params, axis: str, *, model=None, height: float = 2e-3, start: float = 0.0,
             duration: float = 0.25, gains="design-rule", profile: str = "design",
             plant_params=None) -> StepRun:
    """A step of one VCM axis under the cascaded force-compensation controller.

    Parameters
    ----------
    params : VcmStageParams
        Stage parameters (from :func:`~stagectl.stages.vcm_xy.params.load_vcm`).
    axis : {"x", "y"}
        Axis.
    model : str or Path, optional
        Unused: the controller follows ``params.design``, the ``[control]`` group of
        the file ``params`` came from.
    height, start : float
        Step height and start position from the centre of travel [m].
    duration : float
        Simulated time [s].
    gains : str or CascadeGains
        ``"paper-sim"``, ``"paper-exp"``, ``"design-rule"``, a gains file, or the gains.
    profile : {"design", "ideal"}
        Step command as the design motion profile or as an ideal step.
    plant_params : VcmStageParams, optional
        The plant to run on when it is not the model the controller is designed on.

    Returns
    -------
    StepRun
    """
    from ...sim import check_run_size
    from ...trajectories import Step, check_stroke
    from .cascade import resolve_gains, simulate_axis, step_reference

    check_run_size(duration, 1.0 / max(params.current_rate, params.position_rate))

    design = params.design
    g = resolve_gains(gains, params, axis, design) if isinstance(gains, str) else gains
    x0, x1 = start, start + height
    if profile == "ideal":
        traj = Step(x0, x1, duration=duration, axis=axis)
        check_stroke(traj, params.stroke)
    else:
        traj = step_reference(x0, x1, axis=axis, duration=duration, design=design, gains=g,
                              params=params)
    # a voltage-limited profile (tuned gains) is feasible by construction
    r = simulate_axis(params, axis, g, traj, t_final=duration,
                      check=profile != "ideal" and g.profile_voltage == 0,
                      plant_params=plant_params)
    return StepRun(r, "pos_table", x0, x1, drive="u_cmd", drive_scale=float(params.Ks),
                   info={"gains": gains if isinstance(gains, str) else g.label,
                         "gains_label": g.label, "profile": profile})


def _stage(axis: str) -> Stage:
    return Stage(
        name=f"vcm-{axis}", model="vcm_xy.toml", load=load_vcm,
        title=f"VCM direct-drive XY stage, {axis.upper()} axis (Wang et al. 2014)",
        plant=vcm_x_axis if axis == "x" else vcm_y_axis,
        step=functools.partial(vcm_step, axis=axis),     # its signature: what step passes
        describe=lambda sys: {"dc_gain": vcm_dc_gains(sys)},
        default_height=2e-3, default_duration=0.25, default_band=1.5e-6)


STAGES = (_stage("x"), _stage("y"))

EXPERIMENTS = (
    Experiment("vcm_plants", "stagectl.stages.vcm_xy.experiments.plants"),
    Experiment("vcm_paper", "stagectl.stages.vcm_xy.experiments.paper"),
    Experiment("vcm_robust", "stagectl.stages.vcm_xy.experiments.robust"),
    Experiment("loop_analysis", "stagectl.stages.vcm_xy.experiments.loop_analysis"),
)
