"""Loop analysis in the frequency domain: margins, Ms / Mt and bandwidths of every loop
(VCM cascade on both axes with the design-rule and the paper's gains, and on X with the
disturbance observer in the loop (its default), the PZT stage's
PID), the nesting of the cascade, the flexure resonance, and a simulated FRF
measurement on the nonlinear VCM model against the linearised loops."""

from __future__ import annotations

import math

import numpy as np

from ..frf import simulated_vcm_frf
from ....analysis.loops import analyse, check_nesting
from ...pzt_xy.loops import pzt_pid_loops
from ..loops import vcm_cascade_loops
from ..cascade import CascadeGains, resolve_gains
from ....errors import StagectlInputError
from ..params import load_vcm
from ....report import ExperimentContext, ExperimentResult, Row

__all__ = ["TITLE", "run", "FRF_TARGETS", "loop_table"]

TITLE = "Loop analysis: margins, sensitivities, bandwidths, simulated FRF"

#: Agreement of the simulated FRF with the linearised loop below half the crossover.
FRF_TARGETS = {"max_magnitude_difference_db": 1.0, "max_phase_difference_deg": 5.0,
               "min_coherence": 0.9}
_KEYS = ("crossover_hz", "phase_margin_deg", "gain_margin_db", "disk_margin", "Ms", "Mt",
         "bandwidth_hz", "stable", "pole_growth")


def _short(m) -> str:
    return (f"fc {m.crossover_hz:.4g} Hz, PM {m.phase_margin_deg:.1f} deg, "
            f"GM {m.gain_margin_db:.1f} dB, DM {m.disk_margin:.2f}, Ms {m.Ms:.2f}, "
            f"Mt {m.Mt:.2f}, BW {m.bandwidth_hz:.4g} Hz")


def loop_table(p) -> tuple[list[Row], dict]:
    """Rows and values of every VCM cascade loop and the PZT PID.

    Parameters
    ----------
    p : VcmStageParams
        VCM plant parameters.
    """
    rows, values = [], {}
    for axis in ("x", "y"):
        specs = ["design-rule", "paper-sim", "paper-exp"] + (["observer"] if axis == "x" else [])
        for spec in specs:
            # "observer": X's default, the disturbance observer in the loop (stiffer design)
            g = (CascadeGains.observer_design(p, axis) if spec == "observer"
                 else resolve_gains(spec, p, axis))
            m = analyse(vcm_cascade_loops(p, axis, g))
            key = f"vcm-{axis} {spec}"
            values[key] = {k: {q: getattr(v, q) for q in _KEYS} for k, v in m.items()}
            # the paper's gains are in units of its unknown Ki, Kf scalings: read as
            # stagectl's design-rule units (an assumption) they can miss here
            why = (" (the paper's gains read in assumed units: their Ki, Kf scalings are not "
                   "given)" if spec.startswith("paper") else "")
            for k, v in m.items():
                rows.append(Row(f"{key}: {k} loop", None, _short(v), "", "closed loop stable",
                                v.stable, "" if v.stable else
                                f"closed-loop pole |z| - 1 = {v.pole_growth:.2e}{why}"))
            nest = check_nesting(m)
            values[key]["nesting"] = nest
            ok = all(n["ok"] for n in nest)
            rows.append(Row(f"{key}: inner loops faster (crossover ratios)", None,
                            ", ".join(f"{n['inner']}/{n['outer']} x{n['crossover_ratio']:.1f}"
                                      for n in nest), "", "> 1", ok,
                            "" if ok else why.strip(" ()")))
    # a plain discrete PID on the X axis (the loop of the simulator cross-check in
    # stagectl.stages.vcm_xy.experiments.plants: kp 1e4 V/m, ki 5e4 V/(m s), kd 30 V s/m, 10 kHz)
    from ....analysis.loops import pid_loop
    from ....control.pid import DiscretePID
    from ..plants import vcm_axis_with_drive

    m = pid_loop(DiscretePID(1e4, 5e4, 30.0, dt=1.0 / p.position_rate, tf=2e-4),
                 vcm_axis_with_drive(p, "x"), measure="pos_table", drive="u_cmd",
                 name="vcm_x_pid").margins()
    values["vcm-x pid"] = {q: getattr(m, q) for q in _KEYS}
    rows.append(Row("vcm-x: plain PID position loop (kp 1e4, ki 5e4, kd 30)", None, _short(m), "",
                    "closed loop stable", m.stable))
    for ff in (False, True):
        loops = pzt_pid_loops(axes=("x", "y"), feedforward=ff)
        lp = loops["pid_x"]
        m = lp.margins()
        key = "pzt-xy " + ("pid+ff" if ff else "pid")
        values[key] = {"pid_x": {q: getattr(m, q) for q in _KEYS}, "resonances": lp.info["resonances"]}
        rows.append(Row(f"{key}: x loop (y closed)", None, _short(m), "", "closed loop stable",
                        m.stable, "the feed-forward leaves L unchanged" if ff else ""))
        bw = _ref_bandwidth(lp)
        values[key]["reference_bandwidth_hz"] = bw
        rows.append(Row(f"{key}: reference -> x bandwidth", None, bw, "Hz"))
    r = values["pzt-xy pid"]["resonances"][0]
    notched = pzt_pid_loops(axes=("x", "y"), notch_hz=r["alias_hz"])["pid_x"]
    rn = notched.info["resonances"][0]
    mn = notched.margins()
    values["pzt-xy pid notch"] = {"notch_hz": r["alias_hz"], "resonances": notched.info["resonances"],
                                  "pid_x": {q: getattr(mn, q) for q in _KEYS}}
    rows.append(Row("pzt-xy: flexure mode (PZT-loaded), alias at 1 kHz sampling", None,
                    f"{r['frequency_hz']:.0f} Hz (zeta {r['damping']:.3f}) -> {r['alias_hz']:.0f} Hz",
                    ""))
    rows.append(Row("pzt-xy: |L| at the aliased mode, without / with notch", None,
                    f"{r['loop_gain_db']:.1f} / {rn['loop_gain_db']:.1f}", "dB",
                    note=f"notch costs {m.phase_margin_deg - mn.phase_margin_deg:.2f} deg of PM"))
    return rows, values


def _ref_bandwidth(lp) -> float:
    from ....analysis.margins import bandwidth

    try:
        return bandwidth(lp.reference_response) / (2 * math.pi)
    except StagectlInputError:
        return float("nan")


def run(ctx: ExperimentContext) -> ExperimentResult:
    p, _ = load_vcm()
    ctx.progress("linearised loops and margins")
    rows, values = loop_table(p)
    frf = {}
    cases = [("x", "design-rule", "position")]
    if not ctx.quick:
        cases += [("x", "paper-sim", "position"), ("x", "paper-exp", "position"),
                  ("x", "design-rule", "velocity"), ("x", "design-rule", "current"),
                  ("y", "design-rule", "position")]
    for axis, spec, loop in cases:
        key = f"vcm-{axis} {spec} {loop}"
        ctx.progress(f"simulated FRF measurement: {key}")
        g = resolve_gains(spec, p, axis)
        try:
            r = simulated_vcm_frf(p, axis, g, loop=loop, rng=np.random.default_rng(ctx.seed))
        except StagectlInputError as exc:
            frf[key] = {"error": str(exc)}
            rows.append(Row(f"FRF {key}", None, "not measurable", "", "", False, str(exc)))
            continue
        s = r.summary()
        frf[key] = {k: s[k] for k in ("max_magnitude_difference_db", "max_phase_difference_deg",
                                      "min_coherence", "f_max_hz", "crossover_hz",
                                      "frequency_hz", "plant")}
        n = len(s["frequency_hz"])
        for k, v in FRF_TARGETS.items():
            ok = s[k] >= v if k == "min_coherence" else s[k] <= v
            unit = {"max_magnitude_difference_db": "dB", "max_phase_difference_deg": "deg",
                    "min_coherence": ""}[k]
            rows.append(Row(f"FRF {key}: {k} (<= {s['f_max_hz']:.3g} Hz, {n} lines)", None,
                            s[k], unit, (">= " if k == "min_coherence" else "<= ") + f"{v:g}", ok))
    values["frf"] = frf
    return ExperimentResult("loop_analysis", TITLE, rows, values,
                            notes="Loops broken at the feedback of their own controller, the "
                                  "others closed; PM is the angular distance of L from -1 at "
                                  "the crossovers; FRF on the nonlinear model during a "
                                  "12 mm/s cruise (friction sliding, 0.5 um encoder).")
