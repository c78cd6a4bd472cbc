"""The piezo-driven flexure XY stage's entry in the stage registry: ``pzt-xy``."""

from __future__ import annotations

import numpy as np

from .._registry import Experiment, Stage, StepRun
from .params import load_pzt

__all__ = ["STAGES", "EXPERIMENTS", "pzt_step", "pzt_plant"]


def pzt_plant(params):
    """The flexure stage behind the PZT free displacements (inputs ``d_x, d_y`` [m]).

    Parameters
    ----------
    params : PztStageParams
        PZT-stage parameters (the flexure part comes from the bundled flexure model).

    Returns
    -------
    control.StateSpace
    """
    from ..flexure_xy.plants import flexure_xy_stage

    return flexure_xy_stage()


def pzt_step(params, *, model=None, height: float = 9.6e-6, start: float = 0.0,
             duration: float = 0.5, gains: str = "model", seed: int | None = None) -> StepRun:
    """A step of the X axis behind the simulated PZT: under the model file's discrete PID,
    or under the controller a ``pzt-xy`` gains file records.

    A gains file from ``stagectl tune --stage pzt-xy`` (one with its ``[tuning]`` record;
    another runs its gains in the model file's PID step) runs the structure it was tuned
    for (``[tuning] structure``: the PID alone, or the PID with the inverse-Preisach
    feed-forward, whose compensator is identified in the run on the simulated stage as
    the tuner identifies it, from ``seed``) and the tuner's verification step: the
    step at the time the file records (``step_time_s``; default 0.1 s, the tuning
    problem's), the sensor noise from ``seed + 10``. With the tuning's ``--seed`` (the
    default), ``duration`` 2 s and the tuning's settling band this is the run ``tune``
    verified, so its settling time and overshoot are the ones ``tune`` reported.

    Parameters
    ----------
    params : PztStageParams
        Stage parameters (from :func:`~stagectl.stages.pzt_xy.params.load_pzt`).
    model : str or Path, optional
        Unused (the parameters already come from it); kept for the common signature.
    height, start : float
        Step height [m], > 0, and start position [m]: 0 (the stage steps from rest at 0).
    duration : float
        Simulated time [s].
    gains : str
        ``"model"``: the PID gains of the model file's ``[control]`` group; otherwise
        the path of a ``pzt-xy`` PID gains file (``stagectl tune --stage pzt-xy --out``).
    seed : int, optional
        Seed of the sensor noise (default 0), or, with a file ``tune`` wrote, of the
        identification and the noise (default the tuning's ``--seed``).

    Returns
    -------
    StepRun
    """
    from ...errors import StagectlInputError
    from ...sim import check_run_size, simulate
    from .feedforward import make_pzt_controller
    from .plants import pzt_xy_plant

    if start != 0 or height <= 0:
        # the simulated stage, its hysteresis memory and the tuner's verification all
        # start at rest at 0
        raise StagectlInputError("pzt-xy steps from rest at 0 upwards: give a positive "
                                 "--height and no --start")
    c = params.control
    dt = 1.0 / c.sample_rate
    check_run_size(duration, dt)
    x0, x1 = start, start + height
    label = "model"
    if gains != "model":
        from ...tuning.gains_file import read_gains_file
        from .tuning import gains_from_file, with_gains

        gf = read_gains_file(gains, stage="pzt-xy", controller="pid")
        g, tuning = gains_from_file(gf, params), gf.tuning
        if tuning:
            return _tuned_step(params, gains, g, tuning, x1, duration, seed)
        # a file without the tuning's record: its gains (and integrator input limit;
        # none in files without one) in the model file's PID step
        params, label = with_gains(params, g), str(gains)
        c = params.control
    ref = lambda t: np.array([x1 if t > 0 else x0])  # noqa: E731
    ctrl = make_pzt_controller("pid", ref, dt=dt, model=None, measure=["x"], drive=["u_x"],
                               kp=c.kp, ki=c.ki, kd=c.kd, tf=c.tf,
                               u_limits=(0.0, c.voltage_limit),
                               integral_error_limit=c.pid_integral_error_limit)
    plant = pzt_xy_plant(pzt_params=params, axes=("x",), dt=dt)
    res = simulate(plant, ctrl, duration, rng=np.random.default_rng(0 if seed is None else seed),
                   record_states=False)
    return StepRun(res, "x", x0, x1, drive="u_x",
                   info={"gains": label, "controller": "pid",
                         "noise_seed": 0 if seed is None else seed})


def _tuned_step(params, path, g, tuning: dict, x1: float, duration: float,
                seed: int | None) -> StepRun:
    """:func:`pzt_step` under the gains ``g`` of a file ``tune`` wrote (its ``[tuning]``
    record): their structure, the tuner's verification step."""
    from ...errors import StagectlInputError
    from .experiments.hysteresis import identify_on_simulated_stage
    from .tuning import PztTuningProblem
    from .tuning.verify import step_simulation

    # files written before the PID alone was tunable record no structure: PID + FF
    kind = tuning.get("structure", "pid+ff")
    if kind not in ("pid", "pid+ff"):
        raise StagectlInputError(f"gains file {path}: [tuning] structure = {kind!r}: expected "
                                 "'pid' or 'pid+ff'")
    if seed is None:
        seed = tuning.get("scenario_seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63 - 10:
            raise StagectlInputError(f"gains file {path}: [tuning] scenario_seed = {seed!r}: "
                                     "expected a whole number >= 0")
    t_step = tuning.get("step_time_s", PztTuningProblem().step_time)
    if isinstance(t_step, bool) or not isinstance(t_step, (int, float)) or not (
            0 <= t_step < duration):
        raise StagectlInputError(f"gains file {path}: [tuning] step_time_s = {t_step!r}: "
                                 f"expected a time in [0, {duration:g}) s (the step's "
                                 "--duration)")
    hyst = (identify_on_simulated_stage(params, np.random.default_rng(seed))[0].model_
            if kind == "pid+ff" else None)
    res = step_simulation(params, hyst, g, kind, x1, float(t_step), duration, seed=seed + 10)
    return StepRun(res, "x", 0.0, x1, drive="u_x", t_step=float(t_step),
                   info={"gains": str(path), "controller": kind, "tuning_seed": seed,
                         "noise_seed": seed + 10})


STAGES = (Stage(name="pzt-xy", model="pzt_stage.toml", load=load_pzt, plant=pzt_plant,
                step=pzt_step, default_height=9.6e-6, default_duration=0.5,
                default_band=0.02 * 9.6e-6,
                title="Flexure XY stage driven by PZT stacks with Preisach hysteresis (Huang 2011)"),)

EXPERIMENTS = (
    Experiment("pzt_hysteresis", "stagectl.stages.pzt_xy.experiments.hysteresis"),
    Experiment("pzt_control", "stagectl.stages.pzt_xy.experiments.control"),
)
