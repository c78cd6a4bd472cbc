"""Robustness of the VCM cascade: the controller designed on the nominal model, run on
plants whose friction and moving masses differ from it.

Each case scales the plant (:func:`stagectl.stages.vcm_xy.scale.scale_vcm_params`):
friction ``Fc``, ``Fst`` and ``mu`` together (0, 0.5, 1, 2, 3x), or the moving masses
(+-20 %).  The 2 mm step of Wang et al. 2014 (section 3, +-1.5 um band) is judged by
settling time, overshoot and final error; a step that does not settle is reported as
such (``settling_time_s`` None and the reason).

The controllers compared (:data:`CONTROLLERS`):

- ``fixed``: the design rule with the fixed friction compensator ``KF sign(v_r)`` of
  eq 22 and the filtered backward difference (the paper's structure);
- ``observer``: :meth:`~stagectl.stages.vcm_xy.cascade.CascadeGains.observer_design`, the
  disturbance observer's force estimate on top of the fixed compensator, with the
  backward difference;
- ``observer-kf``: the same with the observer's (Kalman) velocity in the damping loop;
- ``observer-breakaway``: ``observer`` with the stick/slip logic (break-away force ramp
  while stuck, the observer's estimate frozen);
- ``observer-freeze``: ``observer`` with the estimate frozen while stuck (no ramp);
- ``observer-friction``: the disturbance state a correction of the Coulomb friction
  level through the compensator's friction shape (learnt while moving, held at rest);
- ``observer-model``: the plant-model observer form (Y: coil/fin and table with the
  link, disturbances on both; X: the same as ``observer``);
- ``state`` (Y): :meth:`~stagectl.stages.vcm_xy.cascade.CascadeGains.state_design`, state
  feedback on the full coil/fin/table observer with the table and coil disturbance
  forces, the estimates held while the table sticks; ``state-none``: never held;
  ``state-breakaway``: held, and the table force ramped towards the target while the
  table sticks off it; ``state-friction``: one friction-level state scaling the nominal
  friction instead of the two disturbance forces;
- ``link`` (Y): :meth:`~stagectl.stages.vcm_xy.cascade.CascadeGains.link_design`, the table
  servoed as a rigid body through the link force measured from the coil position, a
  stiff coil loop setting the link deflection, the table's friction from an observer on
  the table alone, and the stick logic: the learnt break-away level towards the target
  while the table sticks off it; ``link-freeze``: the estimate only held while the table
  sticks; ``link-shrink``: a push that carries the table past the target shrinks the
  learnt level.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..cascade import CascadeDesign, CascadeGains, simulate_axis, step_reference
from ....errors import StagectlInputError
from ....metrics.step import step_metrics
from ..params import VcmStageParams
from ..scale import scale_vcm_params

__all__ = ["CONTROLLERS", "DEFAULT_CONTROLLERS", "Y_ONLY", "FRICTION_SCALES", "MASS_SCALES", "controller", "step_case",
           "robustness_rows", "meets_step_target", "STEP_TARGET", "iso_rows", "plot_settling",
           "cases", "TITLE", "run"]

#: Plant friction scales (Fc, Fst, mu together) and moving-mass scales of the study.
FRICTION_SCALES = (0.0, 0.5, 1.0, 2.0, 3.0)
MASS_SCALES = (0.8, 1.2)
CONTROLLERS = ("fixed", "observer", "observer-kf", "observer-breakaway", "observer-freeze",
               "observer-friction", "observer-model", "state", "state-none", "state-breakaway",
               "state-friction", "link", "link-freeze", "link-shrink")
#: The default controller per axis (what measures best in ``benchmarks/robustness.py``;
#: the CLI's ``--friction`` default says the same): X the disturbance observer, Y the
#: table servoed through the measured link force.
DEFAULT_CONTROLLERS = {"x": "observer", "y": "link"}
#: controllers that exist on Y only (the state feedback and the link-force loop through
#: the compliant link)
Y_ONLY = ("state", "state-none", "state-breakaway", "state-friction", "link", "link-freeze",
          "link-shrink")
#: the ``link-shrink`` controller's factor on the break-away level after an overshooting push
LINK_SHRINK = 0.7
#: The target of a robust step: settled into +-1.5 um within 75 ms, overshoot <= 1.5 %.
STEP_TARGET = {"settling_time_s": 0.075, "overshoot_pct": 1.5}
HEIGHT = 2e-3
BAND = 1.5e-6
#: break-away ramp of the ``observer-breakaway`` controller [N/s]
BREAKAWAY_RATE = 2000.0
#: coil-velocity variance of the ``observer-model`` controller [(m/s)^2] (1e-8 makes its coil
#: disturbance estimate fast enough to oscillate with the current loop)
MODEL_COIL_VELOCITY_VAR = 1e-4


def controller(p: VcmStageParams, axis: str, name: str,
               design: CascadeDesign | None = None) -> CascadeGains:
    """The gains of controller ``name`` (:data:`CONTROLLERS`) designed on ``p``.

    Parameters
    ----------
    p : VcmStageParams
        The nominal model.
    axis : {"x", "y"}
        Axis.
    name : str
        One of :data:`CONTROLLERS`.
    design : CascadeDesign, optional
        ``[control]`` design choices.
    """
    if name == "fixed":
        return CascadeGains.design_rule(p, axis, design)
    if name == "observer":
        return CascadeGains.observer_design(p, axis, design)
    if name == "observer-kf":
        return CascadeGains.observer_design(p, axis, design, velocity="kf")
    if name == "observer-breakaway":
        return dataclasses.replace(CascadeGains.observer_design(p, axis, design),
                                   stiction="breakaway", breakaway_rate=BREAKAWAY_RATE)
    if name == "observer-freeze":
        return dataclasses.replace(CascadeGains.observer_design(p, axis, design), stiction="freeze")
    if name == "observer-friction":
        return dataclasses.replace(CascadeGains.observer_design(p, axis, design),
                                   disturbance_model="friction")
    if name == "observer-model":
        return dataclasses.replace(CascadeGains.observer_design(p, axis, design),
                                   observer_form="model", coil_velocity_var=MODEL_COIL_VELOCITY_VAR)
    if name in Y_ONLY and axis != "y":
        raise StagectlInputError(f"controller {name!r} is the Y axis's, got axis '{axis}'")
    if name == "state":
        return CascadeGains.state_design(p, axis, design)
    if name == "state-none":
        return CascadeGains.state_design(p, axis, design, stiction="none")
    if name == "state-breakaway":
        return CascadeGains.state_design(p, axis, design, stiction="breakaway")
    if name == "state-friction":
        return dataclasses.replace(CascadeGains.state_design(p, axis, design),
                                   disturbance_model="friction")
    if name == "link":
        return CascadeGains.link_design(p, axis, design)
    if name == "link-freeze":
        return CascadeGains.link_design(p, axis, design, stiction="freeze")
    if name == "link-shrink":
        return dataclasses.replace(CascadeGains.link_design(p, axis, design),
                                   link_overshoot_shrink=LINK_SHRINK)
    raise StagectlInputError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")


def step_case(p: VcmStageParams, axis: str, gains: CascadeGains, scales: dict, *,
              t_final: float = 0.25) -> dict:
    """The 2 mm step with ``gains`` (designed on ``p``) on the plant ``p`` scaled by ``scales``.

    Parameters
    ----------
    p : VcmStageParams
        The nominal model.
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains
        Controller.
    scales : dict
        Plant scales (:func:`~stagectl.stages.vcm_xy.scale.scale_vcm_params`).
    t_final : float
        Simulated time [s].

    Returns
    -------
    dict
        :meth:`~stagectl.metrics.step.StepMetrics.to_report` fields plus ``meets_target``.
    """
    plant = scale_vcm_params(p, scales)
    traj = step_reference(0.0, HEIGHT, axis=axis, duration=t_final)
    r = simulate_axis(p, axis, gains, traj, t_final=t_final, plant_params=plant,
                      friction=plant.Fc > 0 or plant.Fst > 0)
    m = step_metrics(r.t, r["pos_table"], initial=0.0, target=HEIGHT, band=BAND)
    out = m.to_report(t_final)
    out["meets_target"] = meets_step_target(m)
    return out


def meets_step_target(m) -> bool:
    """Settled within :data:`STEP_TARGET`'s time with at most its overshoot.

    Parameters
    ----------
    m : StepMetrics
        Metrics of a step.
    """
    return bool(m.settled and m.settling_time_s <= STEP_TARGET["settling_time_s"]
                and m.overshoot_pct <= STEP_TARGET["overshoot_pct"])


def cases(friction_scales=FRICTION_SCALES, mass_scales=MASS_SCALES) -> list[tuple[str, dict]]:
    """``(label, scales)`` of the study.

    Parameters
    ----------
    friction_scales, mass_scales : sequence of float
        Factors of the friction (Fc, Fst, mu) and of the moving masses.
    """
    out = [(f"friction x{f:g}", {"friction": f}) for f in friction_scales]
    out += [(f"mass x{m:g}", {"mass": m}) for m in mass_scales]
    return out


def robustness_rows(p: VcmStageParams, axes=("x", "y"), controllers=CONTROLLERS,
                    friction_scales=FRICTION_SCALES, mass_scales=MASS_SCALES,
                    design: CascadeDesign | None = None, progress=None) -> list[dict]:
    """Every (axis, controller, case) step of the study.

    Parameters
    ----------
    p : VcmStageParams
        The nominal model (the controllers are designed on it).
    axes, controllers : sequence of str
        What to run.
    friction_scales, mass_scales : sequence of float
        The plant cases.
    design : CascadeDesign, optional
        ``[control]`` design choices.
    progress : callable, optional
        Called with a short text before each run.

    Returns
    -------
    list of dict
        One row per run: ``axis``, ``controller``, ``case``, ``scales`` and the step fields.
    """
    rows = []
    for ax in axes:
        for name in controllers:
            if name in Y_ONLY and ax != "y":
                continue
            g = controller(p, ax, name, design)
            for label, sc in cases(friction_scales, mass_scales):
                if progress is not None:
                    progress(f"{ax} {name} {label}")
                rows.append({"axis": ax, "controller": name, "case": label, "scales": sc,
                             **step_case(p, ax, g, sc)})
    return rows


def settling_ms(row: dict) -> float:
    """Settling time of a row [ms], ``nan`` for a step that did not settle (for plots).

    Parameters
    ----------
    row : dict
        A :func:`robustness_rows` row.
    """
    t = row["settling_time_s"]
    return math.nan if t is None else 1e3 * t


def plot_settling(rows: list[dict], path):
    """Settling time against plant friction scale, per axis and controller; unsettled
    steps drawn at the top of the axes as open markers.

    Parameters
    ----------
    rows : list of dict
        :func:`robustness_rows` output.
    path : str or Path
        Figure file.
    """
    import matplotlib.pyplot as plt

    from ....io import save_figure

    axes = sorted({r["axis"] for r in rows})
    fig, axs = plt.subplots(1, len(axes), figsize=(5.5 * len(axes), 4), squeeze=False)
    top = 260.0
    for j, ax in enumerate(axes):
        a = axs[0, j]
        for name in dict.fromkeys(r["controller"] for r in rows):
            sel = [r for r in rows if r["axis"] == ax and r["controller"] == name
                   and "friction" in r["scales"]]
            f = np.array([r["scales"]["friction"] for r in sel])
            ts = np.array([settling_ms(r) for r in sel])
            (line,) = a.plot(f, np.where(np.isnan(ts), np.nan, ts), "o-", label=name)
            bad = np.isnan(ts)
            if bad.any():
                a.plot(f[bad], np.full(bad.sum(), top), "o", mfc="none", color=line.get_color())
        a.axhline(STEP_TARGET["settling_time_s"] * 1e3, color="k", ls="--", lw=0.8,
                  label="75 ms target")
        a.set_ylim(0, top + 10)
        a.set_xlabel("plant friction / nominal (Fc, Fst, mu)")
        a.set_ylabel("2 mm step settling into +-1.5 um [ms]")
        a.set_title(f"{ax.upper()} axis (open markers at the top: not settled in 250 ms)",
                    fontsize=9)
        a.legend(fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


#: ISO 230-2 targets of Wang et al. 2014 (section 4): A, R [m] per axis
ISO_TARGET = {"x": (1.75e-6, 0.9e-6), "y": (1.5e-6, 0.8e-6)}
#: the friction scales the robust step target covers (3x is reported, not required)
REQUIRED_FRICTION = (0.0, 0.5, 1.0, 2.0)


def iso_rows(p: VcmStageParams, axes=("x", "y"),
             controllers=("fixed", "observer", "state", "link", "link-shrink"),
             seeds=range(1, 9), design: CascadeDesign | None = None, progress=None) -> list[dict]:
    """The simulated ISO 230-2 test (10 % friction spread between cycles, the error
    sources of :class:`~stagectl.stages.vcm_xy.experiments.iso.IsoErrorModel`) per axis,
    controller and seed.

    Parameters
    ----------
    p : VcmStageParams
        The nominal model.
    axes, controllers : sequence of str
        What to run.
    seeds : iterable of int
        Seeds of the error model.
    design : CascadeDesign, optional
        ``[control]`` design choices.
    progress : callable, optional
        Called with a short text before each run.
    """
    from .iso import simulate_iso230

    rows = []
    for ax in axes:
        for name in controllers:
            if name in Y_ONLY and ax != "y":
                continue
            g = controller(p, ax, name, design)
            for s in seeds:
                if progress is not None:
                    progress(f"ISO 230-2 {ax} {name} seed {s}")
                sim = simulate_iso230(p, ax, gains=g, rng_seed=int(s))
                stuck = int(np.sum(np.abs(sim.servo_deviation) > BAND))
                A, R = ISO_TARGET[ax]
                rows.append({"axis": ax, "controller": name, "seed": int(s), "A_m": sim.result.A,
                             "R_m": sim.result.R, "stuck_readings": stuck,
                             "meets_target": bool(sim.result.A <= A and sim.result.R <= R
                                                  and stuck == 0)})
    return rows


TITLE = "VCM XY stage: robustness to friction and mass the controller does not know"


def run(ctx):
    """The step study for the fixed compensator and the observer (both axes) and the
    ISO test of each axis's default controller, as a report (``stagectl reproduce``).

    Parameters
    ----------
    ctx : ExperimentContext
        Output folder, seed, quick flag.
    """
    from ..params import load_vcm
    from ....report import ExperimentResult, Row

    p, _ = load_vcm()
    res = ExperimentResult(name="vcm_robust", title=TITLE)
    fr = (0.0, 1.0, 2.0) if ctx.quick else FRICTION_SCALES
    steps = robustness_rows(p, controllers=("fixed", "observer", "state", "link"), friction_scales=fr,
                            mass_scales=() if ctx.quick else MASS_SCALES, progress=ctx.progress)
    for r in steps:
        req = r["case"].startswith("mass") or r["scales"].get("friction") in REQUIRED_FRICTION
        ts = "not settled" if r["settling_time_s"] is None else r["settling_time_s"] * 1e3
        res.rows.append(Row(f"{r['axis'].upper()} 2 mm step, plant {r['case']}, {r['controller']}",
                            None, ts, "ms", "<= 75, os <= 1.5 %" if req else "",
                            r["meets_target"] if req else None,
                            f"overshoot {r['overshoot_pct']:.2f} %, final error "
                            f"{r['steady_state_error_m'] * 1e6:+.2f} um"))
    res.values["steps"] = steps
    if not ctx.quick:
        for ax, name in DEFAULT_CONTROLLERS.items():
            r = iso_rows(p, axes=(ax,), controllers=(name,), seeds=(ctx.seed,), progress=ctx.progress)[0]
            A, R = ISO_TARGET[ax]
            res.rows.append(Row(f"{ax.upper()} ISO 230-2 A / R, {name}, seed {ctx.seed}",
                                f"{A * 1e6:g} / {R * 1e6:g}",
                                f"{r['A_m'] * 1e6:.2f} / {r['R_m'] * 1e6:.2f}", "um",
                                "<= paper, 0 stuck", r["meets_target"],
                                f"{r['stuck_readings']} readings stuck outside +-1.5 um"))
            res.values[f"iso_{ax}_{name}"] = r
    path = ctx.plot_path("vcm_robust_settling.png")
    if path is not None:
        res.plots.append(plot_settling(steps, path))
    res.notes = ("Controllers designed on the nominal model; the plant's friction (Fc, Fst, mu "
                 "together) and moving masses scaled. observer: disturbance-force observer "
                 "(stationary Kalman gain in the compiled loop) on top of KF*sign(v_r), X loop "
                 "designed for 20 ms (the X default). The rigid-body observer fights Y's 67 Hz "
                 "fin-table link (see the rows); state: Y state feedback on the full "
                 "coil/fin/table observer with table and coil disturbance forces; link: the Y "
                 "table servoed through the link force measured from the coil position, with a "
                 "learnt break-away level while it sticks (the Y default). "
                 "What drives the misses: fixed compensation stops where stiction holds the "
                 "table (Fst = 9 N against 0.5 um counts) once the friction or the mass is not "
                 "what it assumes; on Y the table's share of the stiction (friction_coil_share "
                 "0.5, assumed) sits behind the soft fin-table link (Keq, about 9e4 N/m seen "
                 "at the table), so an error left when the table stops stays until the "
                 "integrator breaks it free, and breaking free makes it hunt.")
    return res
