"""The PZT loop on the full simulator: sinusoid and step runs, the simulator cost,
verification, and gains applied to or read for a stage."""

from __future__ import annotations

import dataclasses

import numpy as np

from ....errors import StagectlInputError
from .problem import _PENALTY, PztGains, PztTuningProblem, overshoot_bound, pzt_scenarios

def _controller(kind, reference, model, p, gains: PztGains, dt):
    from ..feedforward import make_pzt_controller, nominal_gain

    u_lim = (0.0, p.control.voltage_limit)
    ctrl = make_pzt_controller(kind, reference, dt=dt, model=model, measure=["x"],
                               drive=["u_x"], kp=gains.kp, ki=gains.ki, kd=gains.kd,
                               tf=gains.tf, u_limits=u_lim,
                               gain=nominal_gain(model, u_lim[1]) if model is not None else None,
                               integral_error_limit=gains.pid_integral_error_limit)
    return ctrl


def _simulated(p, model, gains: PztGains, kind, reference, duration, *, seed: int, flexure):
    """The X axis under the ``kind`` controller following ``reference(t)`` for
    ``duration`` [s] on the full simulator, sensor noise from ``seed``."""
    from ....sim import simulate
    from ..plants import pzt_xy_plant

    dt = 1.0 / p.control.sample_rate
    return simulate(pzt_xy_plant(flexure, p, axes=("x",), dt=dt),
                    _controller(kind, reference, model, p, gains, dt),
                    duration, rng=np.random.default_rng(seed), record_states=False)


def step_simulation(p, model, gains: PztGains, kind, height: float, t_step: float,
                    duration: float, *, seed: int, flexure=None):
    """The X axis stepping from rest at 0 to ``height`` [m] at ``t_step`` [s] under the
    ``kind`` controller for ``duration`` [s] on the full simulator, sensor noise from
    ``seed``: the run :func:`step_run` scores (and ``stagectl step`` runs a tuned file
    with)."""
    ref = lambda t: np.array([height if t >= t_step else 0.0])  # noqa: E731
    return _simulated(p, model, gains, kind, ref, duration, seed=seed, flexure=flexure)


def sinusoid_run(p, model, gains: PztGains, problem: PztTuningProblem, *, seed: int,
                 flexure=None, kind: str = "pid+ff") -> dict:
    """The sinusoid on the full simulator (sensor noise, rails, true hysteresis).

    Parameters
    ----------
    p : PztStageParams
        The (possibly perturbed) stage the run simulates.
    model : PreisachModel
        The compensator's model (identified on the nominal stage).
    gains : PztGains
        PID gains.
    problem : PztTuningProblem
        The sinusoid.
    seed : int
        Seed of the sensor noise.
    flexure : FlexureStageParams, optional
        The flexure stage; None: the flexure model file ``p`` names.
    kind : str
        Controller structure (:data:`~stagectl.stages.pzt_xy.feedforward.CONTROLLER_KINDS`).

    Returns
    -------
    dict
        ``max_error_pct_of_range``, ``rms_error_um``, ``max_error_um``, ``peak_voltage_V``.
    """
    ref = lambda t: np.array([problem.reference(t)])  # noqa: E731
    res = _simulated(p, model, gains, kind, ref, problem.sine_duration, seed=seed,
                     flexure=flexure)
    err = res["x"] - res["ref_x"]
    span = problem.hi - problem.lo
    return {"max_error_pct_of_range": float(100 * np.max(np.abs(err)) / span),
            "rms_error_um": float(np.sqrt(np.mean(err ** 2)) * 1e6),
            "rms_error_pct_of_range": float(100 * np.sqrt(np.mean(err ** 2)) / span),
            "max_error_um": float(np.max(np.abs(err)) * 1e6),
            "peak_voltage_V": float(np.max(res["u_x"]))}


def step_run(p, model, gains: PztGains, problem: PztTuningProblem, *, seed: int,
             flexure=None, duration: float | None = None, kind: str = "pid+ff") -> dict:
    """The PID+FF (or ``kind``) step on the full simulator, scored as the step experiment
    scores it.

    Parameters
    ----------
    p : PztStageParams
        The stage the run simulates.
    model : PreisachModel
        The compensator's model.
    gains : PztGains
        PID gains.
    problem : PztTuningProblem
        The step (height, time, settling band).
    seed : int
        Seed of the sensor noise.
    flexure : FlexureStageParams, optional
        The flexure stage; None: the flexure model file ``p`` names.
    duration : float, optional
        Simulated time [s]; default the problem's ``step_duration``.
    kind : str
        Controller structure (``"pid+ff"`` or ``"pid"``).

    Returns
    -------
    dict
        ``overshoot_pct``, ``settling_time_s`` (after the step; None when not settled),
        ``settled``, ``steady_state_error_pct``, ``peak_voltage_V``.
    """
    from ....metrics.step import step_metrics

    H, T = problem.step_height, problem.step_time
    t_final = problem.step_duration if duration is None else duration
    res = step_simulation(p, model, gains, kind, H, T, t_final, seed=seed, flexure=flexure)
    x = res["x"]
    m = step_metrics(res.t, x, initial=0.0, target=H, band=problem.settle_band * H, t_step=T)
    tail = res.t >= t_final - 0.2
    return {"overshoot_pct": float(m.overshoot_pct),
            "settling_time_s": float(m.settling_time_s) if m.settled else None,
            "settled": bool(m.settled),
            "steady_state_error_pct": float(abs(np.mean(x[tail]) - H) / H * 100),
            "peak_voltage_V": float(np.max(res["u_x"]))}


def simulator_pid_only_limit(p, model, problem: PztTuningProblem, start: PztGains, *,
                             seed: int, flexure=None) -> float | None:
    """The limit on the PID alone's max error on the nominal sinusoid the problem poses
    (:attr:`PztTuningProblem.pid_only`), measured on the full simulator [% of range].

    Parameters
    ----------
    p : PztStageParams
        Nominal stage.
    model : PreisachModel
        The compensator's model.
    problem : PztTuningProblem
        The problem (``pid_only``: ``"start"``, a number or None).
    start : PztGains
        The start gains (``pid_only = "start"``: their figure is the limit).
    seed : int
        Seed of the sensor noise (the one :func:`simulator_cost` runs with).
    flexure : FlexureStageParams, optional
        Nominal flexure stage.

    Returns
    -------
    float or None
        None when there is no limit (``pid_only`` None, or the PID alone is what is tuned).
    """
    from ..params import load_pzt_flexure

    return problem.pid_alone_limit(lambda: sinusoid_run(
        p, model, start, problem, seed=seed,
        flexure=flexure if flexure is not None else load_pzt_flexure(p),
        kind="pid")["max_error_pct_of_range"])


def simulator_cost(p, model, gains: PztGains, problem: PztTuningProblem, scenarios, *,
                   seed: int, flexure=None, pid_only_limit: float | None = None
                   ) -> tuple[float, dict]:
    """The tuning objective measured on the full simulator (penalised constraints).

    Worst max error over the scenarios plus ``rms_weight`` times their mean RMS error
    (% of range), plus ``100 *`` each constraint's excess (step overshoot [%], its
    :func:`overshoot_bound` over ``step_noise_draws`` sensor-noise seeds from
    ``seed + 1``, and settling on each, on the nominal plant, and, with
    ``pid_only_limit``, the PID alone's max
    error on the nominal sinusoid [% of range] beyond it: the constraint the rolled-out
    problem poses, :func:`simulator_pid_only_limit`).

    Parameters
    ----------
    p : PztStageParams
        Nominal stage.
    model : PreisachModel
        The compensator's model.
    gains : PztGains
        PID gains.
    problem : PztTuningProblem
        Objective and constraints.
    scenarios : sequence of PztScenario
        Plant scenarios (the first is the nominal one).
    seed : int
        Seed of the sensor noise.
    flexure : FlexureStageParams, optional
        Nominal flexure stage.
    pid_only_limit : float, optional
        Limit on the PID alone's max error on the nominal sinusoid [% of range]; None:
        not scored.

    Returns
    -------
    (float, dict)
        The cost and its parts.
    """
    from ..params import load_pzt_flexure

    fp = flexure if flexure is not None else load_pzt_flexure(p)
    mx, rms, vmax = [], [], 0.0
    for sc in scenarios:
        ps, fs = sc.apply(p, fp)
        r = sinusoid_run(ps, model, gains, problem, seed=seed, flexure=fs, kind=problem.kind)
        mx.append(r["max_error_pct_of_range"])
        rms.append(r["rms_error_pct_of_range"])
        vmax = max(vmax, r["peak_voltage_V"])
    # the step on ``step_noise_draws`` sensor-noise realisations, its overshoot limit
    # held as the rolled-out problem poses it (:func:`overshoot_bound`)
    steps = [step_run(p, model, gains, problem, seed=seed + 1 + k, flexure=fp, kind=problem.kind)
             for k in range(problem.step_noise_draws)]
    st = steps[0]
    os_bound = float(overshoot_bound([r["overshoot_pct"] for r in steps],
                                     problem.overshoot_noise_z))
    os_excess = max(os_bound - 100 * problem.max_overshoot, 0.0)
    settle_excess = 0.0 if all(r["settled"] and r["settling_time_s"] <= problem.settle_time
                               for r in steps) else 1.0
    pid_excess, pid_only = 0.0, None
    if pid_only_limit is not None and problem.feedforward:
        pid_only = sinusoid_run(p, model, gains, problem, seed=seed, flexure=fp,
                                kind="pid")["max_error_pct_of_range"]
        pid_excess = max(pid_only - pid_only_limit, 0.0)
    cost = (max(mx) + problem.rms_weight * float(np.mean(rms))
            + _PENALTY * (os_excess + settle_excess + pid_excess))
    return float(cost), {"max_error_pct": mx, "rms_error_pct": rms, "step": st,
                         "step_overshoot_pct_draws": [r["overshoot_pct"] for r in steps],
                         "step_overshoot_bound_pct": os_bound,
                         "peak_voltage_V": vmax, "pid_only_max_error_pct": pid_only}


def verify_pzt_gains(p, model, gains: PztGains, problem: PztTuningProblem, *,
                     n_mc: int = 8, ranges: dict | None = None, seed: int = 20141,
                     flexure=None, progress=None) -> dict:
    """Verify gains on the full simulator: nominal sinusoid and step, then ``n_mc``
    seeded perturbed plants (sinusoid), all with the problem's structure
    (:attr:`PztTuningProblem.kind`); ``pid_only_max_error_pct_of_range`` is the PID
    alone on the nominal sinusoid either way.

    Parameters
    ----------
    p : PztStageParams
        Nominal stage.
    model : PreisachModel
        The compensator's model (identified on the nominal stage).
    gains : PztGains
        PID gains.
    problem : PztTuningProblem
        The sinusoid and step.
    n_mc : int
        Perturbed plants (0: nominal only).
    ranges : dict, optional
        Factor ranges of the perturbed plants; default :data:`DEFAULT_SCENARIO_RANGES`.
    seed : int
        Seed of the noise and of the perturbed plants (not the tuning's): the
        sinusoid's noise is ``seed + 1``, as ``stagectl pzt track --seed`` draws it, and
        the step's ``seed + 10``, as the step experiment draws it (2 s run).
    flexure : FlexureStageParams, optional
        Nominal flexure stage.
    progress : callable, optional
        ``progress(line)``.

    Returns
    -------
    dict
        ``max_error_pct_of_range``, ``rms_error_um``, ``peak_voltage_V`` (nominal
        sinusoid), ``step_overshoot_pct``, ``step_settling_time_s``,
        ``step_steady_state_error_pct`` (nominal step) and, with ``n_mc``, the worst and
        95th-percentile max error over the perturbed plants.
    """
    from ..params import load_pzt_flexure

    emit = progress or (lambda line: None)
    fp = flexure if flexure is not None else load_pzt_flexure(p)
    emit("verifying on the full simulator: nominal sinusoid and step")
    sn = sinusoid_run(p, model, gains, problem, seed=seed + 1, flexure=fp, kind=problem.kind)
    st = step_run(p, model, gains, problem, seed=seed + 10, flexure=fp, duration=2.0,
                  kind=problem.kind)
    po = sinusoid_run(p, model, gains, problem, seed=seed + 1, flexure=fp, kind="pid")
    out = {"max_error_pct_of_range": sn["max_error_pct_of_range"],
           "rms_error_um": sn["rms_error_um"], "max_error_um": sn["max_error_um"],
           "peak_voltage_V": sn["peak_voltage_V"],
           "step_overshoot_pct": st["overshoot_pct"],
           "step_settling_time_s": st["settling_time_s"], "step_settled": st["settled"],
           "step_steady_state_error_pct": st["steady_state_error_pct"],
           "step_peak_voltage_V": st["peak_voltage_V"],
           "pid_only_max_error_pct_of_range": po["max_error_pct_of_range"],
           "monte_carlo_plants": int(n_mc)}
    if n_mc > 0:
        scen = pzt_scenarios(n_mc + 1, ranges, seed=seed + 1000)[1:]
        mx = []
        for j, sc in enumerate(scen):
            ps, fs = sc.apply(p, fp)
            mx.append(sinusoid_run(ps, model, gains, problem, seed=seed + 21 + j,
                                   flexure=fs, kind=problem.kind)["max_error_pct_of_range"])
            emit(f"  perturbed plant {j + 1}/{n_mc}: max error {mx[-1]:.3f} % of range")
        out.update({"mc_max_error_pct_worst": float(np.max(mx)),
                    "mc_max_error_pct_p95": float(np.percentile(mx, 95)),
                    "mc_max_error_pct_median": float(np.median(mx))})
    return out


def with_gains(p, gains: PztGains):
    """``p`` with its ``[control]`` PID gains (and integrator input limit) replaced by
    ``gains``.

    Parameters
    ----------
    p : PztStageParams
        Stage parameters.
    gains : PztGains
        The gains.
    """
    return dataclasses.replace(p, control=dataclasses.replace(
        p.control, kp=gains.kp, ki=gains.ki, kd=gains.kd, tf=gains.tf,
        integral_error_limit=gains.integral_error_limit))


def loop_ms(p, gains: PztGains) -> float:
    """Peak sensitivity Ms of the linearised X PID loop (:func:`~stagectl.stages.pzt_xy.loops.pzt_pid_loops`).

    Parameters
    ----------
    p : PztStageParams
        Stage parameters.
    gains : PztGains
        PID gains.
    """
    from ..loops import pzt_pid_loops

    return float(pzt_pid_loops(with_gains(p, gains), axes=("x",))["pid_x"].margins().Ms)


def gains_from_file(path, p) -> PztGains:
    """The PID gains of a ``pzt-xy`` gains file, checked against the stage's sample rate,
    with the integrator input limit the file records (``integral_error_limit``; a file
    without it, written before the tuner modelled the limit: 0, the plain integrator).

    Parameters
    ----------
    path : str, Path or GainsFile
        The gains file (:mod:`stagectl.tuning.gains_file`), or its content as read for
        stage ``pzt-xy``, controller ``pid``.
    p : PztStageParams
        The stage parameters the gains will run with.

    Raises
    ------
    StagectlInputError
        Not a gains file, a file for another stage or controller, or gains for another
        sample period.
    """
    from ....tuning.gains_file import GainsFile, read_gains_file

    if isinstance(path, GainsFile):
        gf, path = path, path.path
    else:
        gf = read_gains_file(path, stage="pzt-xy", controller="pid")
    g = gf.gains
    dt = 1.0 / p.control.sample_rate
    if abs(g["dt"] - dt) > 1e-9 * dt:
        raise StagectlInputError(f"gains file {path}: dt = {g['dt']:g} s, but the PZT stage's "
                                 f"controller runs at dt = {dt:g} s (model [control] sample_rate)")
    e_lim = g.get("integral_error_limit", 0.0)
    if e_lim < 0:
        raise StagectlInputError(f"gains file {path}: integral_error_limit = {e_lim:g} m must be "
                                 ">= 0 (0: none)")
    return PztGains(g["kp"], g["ki"], g["kd"], g["tf"], e_lim)
