"""The VCM stage experiments of Wang et al. 2014 (sections 3-4): 2 mm steps, parabolic
velocity moves, the 45-degree line, the 16 mm and 4 mm circles, the complex
trajectory of eq 37 and the ISO positioning test, each paper value beside the value
simulated in this run.

Conditions the paper does not give are chosen here and printed in the notes:
the speed of the moves and circles, and the motion profile of a step command
(:func:`stagectl.stages.vcm_xy.cascade.step_reference`).  The plant is the lead's
sampled VCM model (Stribeck friction on coil and table, 48 V supply, 0.5 um
encoder); the controller is :class:`stagectl.stages.vcm_xy.cascade.CascadeController`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..cascade import (CascadeGains, resolve_gains, simulate_axis,
                               step_reference)
from ....io import save_figure
from ....metrics.step import step_metrics
from ....metrics.tracking import TrackingMetrics, tracking_errors
from ..params import VcmStageParams, load_vcm
from ....report import ExperimentContext, ExperimentResult, Row
from ....trajectories import (Circle, ComplexTrajectory, ParabolicMove, Step, TimeWarp,
                            Trajectory, line45)
from .iso import IsoErrorModel, simulate_iso230

__all__ = ["TITLE", "run", "step_test", "track", "TRACKING_CASES", "PAPER"]

TITLE = "VCM XY stage: force-compensation control, trajectories, ISO test (Wang et al. 2014)"

#: The paper's figures (Wang et al. 2014, sections 3-4).
PAPER = {
    "step_sim": {"x": (63.0, 1.1), "y": (65.0, 0.5)},     # settling ms, overshoot %
    "step_exp": {"x": (64.0, 0.7), "y": (62.0, 0.8)},
    "parabolic": {"x": 2.5, "y": 4.0},                      # +- um
    "circle": {"x": 2.5, "y": 3.0},
    "complex": {"x": 2.5, "y": 3.5},
    "iso": {"x": (1.75, 0.9), "y": (1.5, 0.8)},            # A, R um
}
BAND = 1.5e-6
HEIGHT = 2e-3
UM = 1e6


def step_test(p: VcmStageParams, axis: str, gains: CascadeGains, *, ideal: bool = False,
              t_final: float = 0.25, friction: bool = True) -> dict:
    """A 2 mm step on ``axis``: the step command through the design motion profile
    (or, with ``ideal``, an ideal position step). Returns metrics and the signals."""
    traj = (Step(0.0, HEIGHT, duration=t_final, axis=axis) if ideal
            else step_reference(0.0, HEIGHT, axis=axis, duration=t_final))
    r = simulate_axis(p, axis, gains, traj, t_final=t_final, friction=friction, check=not ideal)
    m = step_metrics(r.t, r["pos_table"], initial=0.0, target=HEIGHT, band=BAND)
    return {"metrics": m, "t": r.t, "pos": r["pos_table"], "ref": r["x_ref"],
            "peak_voltage_V": float(np.max(np.abs(r["u_cmd"]))) * p.Ks}


def track(p: VcmStageParams, traj: Trajectory, gains: dict[str, CascadeGains], *,
          skip_time: float = 0.0, axes: tuple[str, ...] | None = None,
          **options) -> tuple[TrackingMetrics, dict]:
    """Follow ``traj`` with each of its axes (``x``/``y``, the stage is decoupled:
    each axis its own loop), or only with ``axes``; following errors from the true
    table positions.  ``options`` go to :func:`~stagectl.stages.vcm_xy.cascade.simulate_axis`
    (``coil_friction``, ``friction_smoothing``)."""
    sig = {}
    axes = traj.axes if axes is None else tuple(a for a in traj.axes if a in axes)
    for ax in axes:
        r = simulate_axis(p, ax, gains[ax], traj, traj_axis=ax, **options)
        sig[ax] = (r.t, r["x_ref"], r["pos_table"])
    t = sig[axes[0]][0]
    ref = np.vstack([sig[a][1] for a in axes])
    meas = np.vstack([sig[a][2] for a in axes])
    skip = int(np.searchsorted(t, skip_time))
    return tracking_errors(ref, meas, axes=axes, skip=skip), {"t": t, "ref": ref, "meas": meas}


#: The Y lead before the smoothed table friction and the coil friction on the coil
#: velocity (for the comparison rows).
PREVIOUS_Y_LEAD = dict(coil_friction=False, friction_smoothing=0.0)


def _cases(quick: bool) -> list[tuple[str, str, Trajectory]]:
    """(name, paper key, trajectory).  Speeds are assumptions (the paper gives none)."""
    k = 0.5 if quick else 1.0
    return [
        ("parabolic X 10 mm / 0.25 s", "parabolic", ParabolicMove(-5e-3, 5e-3, duration=0.25, axis="x")),
        ("parabolic Y 10 mm / 0.25 s", "parabolic", ParabolicMove(-5e-3, 5e-3, duration=0.25, axis="y")),
        ("45-degree line 10 mm, 0.25 s each way", "line", line45(10e-3, duration=0.25, start=(-3.5e-3, -3.5e-3))),
        ("circle 16 mm, 50 mm/s", "circle", TimeWarp(Circle(16e-3, 0.05, turns=k), 0.1)),
        ("circle 4 mm, 12.6 mm/s", "circle", TimeWarp(Circle(4e-3, 4e-3 * math.pi, turns=k), 0.1)),
        ("complex trajectory eq 37", "complex", TimeWarp(ComplexTrajectory(duration=2.0 * k), 0.1)),
    ]


TRACKING_CASES = _cases(False)


def _settle_ms(m):
    """Settling time in ms for a table row, or "not settled within T ms"."""
    return m.settling_time_s * 1e3 if m.settled else m.settling_text()


def _plot_steps(ctx, steps):
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 2, figsize=(11, 7))
    for j, ax in enumerate("xy"):
        for label, s in steps[ax].items():
            axs[0, j].plot(s["t"] * 1e3, s["pos"] * 1e3, label=label)
            axs[1, j].plot(s["t"] * 1e3, (s["pos"] - HEIGHT) * UM, label=label)
        ref = steps[ax]["design-rule"]
        # the reference under the curves (thin grey), so the design-rule curve stays visible
        axs[0, j].plot(ref["t"] * 1e3, ref["ref"] * 1e3, color="0.6", lw=2.5, alpha=0.5,
                       zorder=0, label="step profile (reference)")
        axs[0, j].set_title(f"{ax.upper()} axis, 2 mm step")
        axs[0, j].set_ylabel("position [mm]")
        axs[1, j].axhspan(-1.5, 1.5, color="g", alpha=0.15, label="±1.5 µm band")
        axs[1, j].set_ylim(-15, 15)
        axs[1, j].set_xlabel("time [ms]")
        axs[1, j].set_ylabel("position - target [µm]")
        axs[0, j].legend(fontsize=7)
        axs[1, j].legend(fontsize=7)
    return save_figure(fig, ctx.plot_path("vcm_step_responses.png"))


def _plot_tracking(ctx, runs):
    import matplotlib.pyplot as plt

    paths = []
    fig, axs = plt.subplots(len(runs), 2, figsize=(11, 2.6 * len(runs)))
    for i, (name, (metrics, sig, axes)) in enumerate(runs.items()):
        for j, ax in enumerate(axes):
            axs[i, 0].plot(sig["t"], (sig["meas"][j] - sig["ref"][j]) * UM, label=f"{ax} error")
        axs[i, 0].set_title(name, fontsize=9)
        axs[i, 0].set_ylabel("error [µm]")
        axs[i, 0].legend(fontsize=7)
        if len(axes) == 2:
            # contour error magnified along the path: the reference path plus the error
            # vector scaled so that 10 µm shows as a tenth of the path's size
            rx, ry = sig["ref"][0], sig["ref"][1]
            ex, ey = sig["meas"][0] - rx, sig["meas"][1] - ry
            size = max(np.ptp(rx), np.ptp(ry), 1e-9)
            gain = 0.1 * size / 10e-6
            axs[i, 1].plot(rx * 1e3, ry * 1e3, color="0.6", lw=2.0, alpha=0.6, label="reference")
            axs[i, 1].plot((rx + gain * ex) * 1e3, (ry + gain * ey) * 1e3, lw=0.8,
                           label=f"table, error x{gain:.0f}")
            axs[i, 1].set_aspect("equal", adjustable="datalim")
            axs[i, 1].set_xlabel("x [mm]")
            axs[i, 1].set_ylabel("y [mm]")
            axs[i, 1].legend(fontsize=7)
        else:
            axs[i, 1].plot(sig["t"], sig["ref"][0] * 1e3, "k--", label="reference")
            axs[i, 1].plot(sig["t"], sig["meas"][0] * 1e3, lw=0.8, label="table")
            axs[i, 1].set_ylabel("position [mm]")
            axs[i, 1].legend(fontsize=7)
    axs[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    paths.append(save_figure(fig, ctx.plot_path("vcm_tracking.png")))
    return paths


def run(ctx: ExperimentContext) -> ExperimentResult:
    p, _ = load_vcm()
    design = p.design
    res = ExperimentResult(name="vcm_paper", title=TITLE)
    rows, values = res.rows, res.values
    gains = {ax: CascadeGains.design_rule(p, ax, design) for ax in "xy"}
    values["design_gains"] = {ax: {**gains[ax].to_dict(), **gains[ax].equivalent(p)} for ax in "xy"}

    # ---- 2 mm steps --------------------------------------------------------------------
    steps = {"x": {}, "y": {}}
    for ax in "xy":
        ctx.progress(f"2 mm step, {ax}")
        for key, g, paper in (("design-rule", gains[ax], PAPER["step_sim"][ax]),
                              ("paper-sim", resolve_gains("paper-sim", p, ax), PAPER["step_sim"][ax]),
                              ("paper-exp", resolve_gains("paper-exp", p, ax), PAPER["step_exp"][ax])):
            s = step_test(p, ax, g)
            m = s["metrics"]
            steps[ax][key] = s
            ts = _settle_ms(m)
            sse = m.steady_state_max_error_m * UM
            note = "" if key == "design-rule" else "paper gains, units assumed (see cascade.py)"
            if key == "design-rule":
                note = (f"the step follows the design's {design.settling_time * 1e3:g} ms motion "
                        "profile ([control] settling_time): the comparison with the paper mostly "
                        "reflects that choice")
            rows.append(Row(f"{ax.upper()} 2 mm step settling (±1.5 µm), {key} gains", paper[0], ts,
                            "ms", "50-75" if key == "design-rule" else "",
                            (m.settled and 50 <= ts <= 75) if key == "design-rule" else None, note))
            rows.append(Row(f"{ax.upper()} 2 mm step overshoot, {key} gains", paper[1], m.overshoot_pct,
                            "%", "<= 1.5" if key == "design-rule" else "",
                            (m.overshoot_pct <= 1.5) if key == "design-rule" else None))
            if key == "design-rule":
                rows.append(Row(f"{ax.upper()} 2 mm step steady-state error (max over tail)", 1.5, sse,
                                "um", "<= 1.5", sse <= 1.5))
                rows.append(Row(f"{ax.upper()} 2 mm step peak drive voltage", None, s["peak_voltage_V"],
                                "V", f"<= {p.U_max:g}", s["peak_voltage_V"] <= p.U_max + 1e-9))
            values[f"step_{ax}_{key}"] = {**m.to_dict(), "peak_voltage_V": s["peak_voltage_V"]}
        # the same gains on an ideal step (no motion profile: the compensators idle)
        s = step_test(p, ax, gains[ax], ideal=True)
        steps[ax]["ideal step"] = s
        m = s["metrics"]
        rows.append(Row(f"{ax.upper()} ideal 2 mm step (no profile), settling", PAPER["step_sim"][ax][0],
                        _settle_ms(m), "ms", "", None,
                        f"overshoot {m.overshoot_pct:.2f} %; friction left to the integrator"))
        values[f"step_{ax}_ideal"] = m.to_dict()
        # sensitivity to the friction the compensator does not know (printed Fst < Fc)
        for fs in ((0.0, 2.0) if ctx.quick else (0.0, 0.5, 2.0)):
            pf = dataclasses.replace(p, Fc=p.Fc * fs, Fst=p.Fst * fs)
            m = step_test(pf, ax, gains[ax], friction=fs > 0)["metrics"]
            rows.append(Row(f"{ax.upper()} step settling, plant friction x{fs:g} (gains for x1)", None,
                            _settle_ms(m), "ms", "", None,
                            f"overshoot {m.overshoot_pct:.2f} %, final error "
                            f"{m.steady_state_error_m * UM:.2f} um"))
            values[f"step_{ax}_friction_x{fs:g}"] = m.to_dict()
    if ctx.plot_path("x") is not None:
        res.plots.append(_plot_steps(ctx, steps))

    # ---- trajectories ------------------------------------------------------------------
    runs = {}
    cases = _cases(ctx.quick)
    if ctx.quick:
        cases = [cases[0], cases[3]]
    for name, key, traj in cases:
        ctx.progress(f"tracking: {name}")
        metrics, sig = track(p, traj, gains)
        runs[name] = (metrics, sig, traj.axes)
        for ax in traj.axes:
            paper = PAPER.get(key, {}).get(ax) if key != "line" else None
            e = metrics.axes[ax].max_abs * UM
            note = "" if paper is not None else "paper: figure only"
            if e > 5.0 and ax == "y":
                # what drives the miss: the assumed friction split (see the sensitivity rows)
                note = "; ".join(filter(None, [note, "the table's assumed share of the stiction "
                                               "(friction_coil_share 0.5) waits behind the soft "
                                               "fin-table link"]))
            rows.append(Row(f"{name}: max |error| {ax.upper()}", paper, e, "um", "<= 5", e <= 5.0,
                            note))
        if not math.isnan(metrics.max_contour_error):
            rows.append(Row(f"{name}: max contour error", None, metrics.max_contour_error * UM, "um"))
        values[f"track_{name}"] = metrics.to_dict()
    if ctx.plot_path("x") is not None:
        res.plots.extend(_plot_tracking(ctx, runs))
    if not ctx.quick:
        # sensitivity: all of the eq-5 friction on the coil (friction_coil_share = 1, an
        # assumption of the model file; 0.5 puts 4.5 N of stiction behind the soft Y link)
        p1 = dataclasses.replace(p, friction_coil_share=1.0)
        g1 = {ax: CascadeGains.design_rule(p1, ax, design) for ax in "xy"}
        for name, key, traj in _cases(False)[3:]:
            ctx.progress(f"tracking, friction on the coil only: {name}")
            metrics, _ = track(p1, traj, g1)
            e = metrics.axes["y"].max_abs * UM
            rows.append(Row(f"{name}: max |error| Y, all friction on the coil", PAPER[key]["y"], e,
                            "um", "", None, "sensitivity to friction_coil_share (assumed 0.5)"))
            values[f"track_{name}_coil_friction_only"] = metrics.to_dict()
        # the Y lead as it was before (switched table friction, the coil's friction
        # share switched with v_r), and the optional coil-position term Kpc
        variants = (("previous Y lead", "previous_lead", gains["y"], PREVIOUS_Y_LEAD,
                     "friction_smoothing = 0, coil_friction off"),
                    ("coil-position term", "coil_position", gains["y"].with_coil_position_term(p, "y"),
                     {}, "option Kpc = 1.8 Kp (CascadeGains.with_coil_position_term)"))
        for label, tag, gy, opts, note in variants:
            for fs in (1.0, 0.5):
                pf = dataclasses.replace(p, Fc=p.Fc * fs, Fst=p.Fst * fs)
                traj = step_reference(0.0, HEIGHT, axis="y", duration=0.25)
                r = simulate_axis(pf, "y", gy, traj, t_final=0.25, **opts)
                m = step_metrics(r.t, r["pos_table"], initial=0.0, target=HEIGHT, band=BAND)
                rows.append(Row(f"Y 2 mm step settling, {label}" + (f", plant friction x{fs:g}" if fs != 1 else ""),
                                PAPER["step_sim"]["y"][0] if fs == 1 else None,
                                _settle_ms(m), "ms", "", None,
                                f"overshoot {m.overshoot_pct:.2f} %, final error "
                                f"{m.steady_state_error_m * UM:.2f} um"))
                values[f"step_y_{tag}_friction_x{fs:g}"] = m.to_dict()
            for name, key, traj in _cases(False)[1:]:
                ctx.progress(f"tracking, {label}: {name}")
                metrics, _ = track(p, traj, {"y": gy}, axes=("y",), **opts)
                e = metrics.axes["y"].max_abs * UM
                rows.append(Row(f"{name}: max |error| Y, {label}", PAPER.get(key, {}).get("y"),
                                e, "um", "", None, note))
                values[f"track_{name}_y_{tag}"] = metrics.to_dict()

    # ---- ISO 230-2 -----------------------------------------------------------------------
    model = IsoErrorModel()
    for ax in "xy":
        ctx.progress(f"ISO 230-2 test, {ax}")
        kw = dict(n_targets=3, cycles=2, span=4e-3, dwell=0.3) if ctx.quick else {}
        sim = simulate_iso230(p, ax, gains=gains[ax], model=model, rng_seed=ctx.seed, **kw)
        r = sim.result
        A, R = PAPER["iso"][ax]
        rows.append(Row(f"{ax.upper()} ISO positioning accuracy A", A, r.A * UM, "um"))
        rows.append(Row(f"{ax.upper()} ISO repeatability R", R, r.R * UM, "um", "", None,
                        f"R_up {r.R_up * UM:.2f}, R_down {r.R_down * UM:.2f}, B {r.B * UM:.2f} um"))
        values[f"iso_{ax}"] = r.to_dict()
        values[f"iso_{ax}_servo_only_max_um"] = float(np.max(np.abs(sim.servo_deviation)) * UM)
        # readings where the loop itself left the table outside the +-1.5 um band at the
        # end of the dwell (stiction the integrator did not break within the dwell)
        stuck = int(np.sum(np.abs(sim.servo_deviation) > 1.5e-6))
        rows.append(Row(f"{ax.upper()} ISO readings with the table stuck outside +-1.5 um", 0, stuck,
                        f"of {sim.servo_deviation.size}", "", None,
                        f"servo-only deviation max {np.max(np.abs(sim.servo_deviation)) * UM:.2f} um; "
                        "stiction within the dwell drives A and R when this is not 0"))
        values[f"iso_{ax}_stuck_readings"] = stuck
        if ctx.plot_path("x") is not None:
            fig = r.plot()
            fig.axes[0].set_title(f"{ax.upper()} axis ISO 230-2 (simulated): " + fig.axes[0].get_title(),
                                  fontsize=9)
            res.plots.append(save_figure(fig, ctx.plot_path(f"vcm_iso_{ax}.png")))
    values["iso_error_model"] = model.to_dict()

    res.notes = (
        "Design rule (27)-(30) read as force -> control voltage with g = Ki*KF = 8.6 N/V; K and C are the "
        "servo's stiffness and damping from the 60 ms design settling time (omega = 159 rad/s, zeta = 1). "
        "A step command runs as a 60 ms jerk-limited move (the compensators need a motion profile); "
        "the ideal-step rows show the same gains without one. Y: coil motion profile of eq 32 and "
        "coil-velocity damping (the 67 Hz fin-table mode); the lead carries the table's Stribeck friction "
        "smoothed over a 4 ms zero-phase window and the coil's friction share switches with the coil "
        "velocity v_r + d' (the previous-lead rows show Y without them). Y moves that start from rest at "
        "full acceleration (parabolic, line) still miss +-5 um: the table (4.5 N of its assumed share of "
        "the stiction behind Keq) cannot move before the coil has deflected the link by ~40 um, and then "
        "catches up with the outer loop (friction_coil_share = 0.5 is an assumption); the optional "
        "coil-position term halves that error but makes Y sensitive to the table friction's value (its "
        "friction x0.5 row). The friction lead also makes the Y ISO figures depend more on the 10 % "
        "friction spread between cycles (they vary with --seed more than before). Move and circle speeds are assumptions "
        "(the paper gives none). Stiction (Fst = 9 N with 0.5 um counts) is the main error source: "
        "see the friction-scale rows. ISO: seeded error sources of IsoErrorModel, 10 % friction spread "
        "between cycles.")
    return res
