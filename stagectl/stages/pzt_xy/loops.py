"""The PZT stage's PID loop linearised: PID, amplifier, hysteresis gain, flexure stage,
optional notch; see :mod:`stagectl.analysis.loops` for the conventions."""

from __future__ import annotations

import math

import control as ct
import numpy as np

from ...analysis.loops import Loop, connect, gain_block, negated, notch_filter
from ...analysis.margins import evaluate, lightly_damped_modes
from ...analysis.systems import delay, rename, sampled, subsystem
from ...control.pid import DiscretePID
from ...errors import StagectlInputError
from .._axes import check_axes

__all__ = ["pzt_pid_loops"]


def pzt_pid_loops(pzt=None, flexure=None, *, axes=("x", "y"), notch_hz: float | None = None,
                  hysteresis_gain: float | None = None, feedforward: bool = False,
                  delay_samples: int = 0) -> dict[str, Loop]:
    """The PID loops of the PZT flexure stage, each axis broken with the other closed.

    The chain per axis is PID -> amplifier (second-order low-pass, zero-order-hold
    discretised as :class:`~stagectl.stages.pzt_xy.plants.PztActuator` runs it) -> hysteresis,
    linearised as the gain ``hysteresis_gain`` [m/V] -> free displacement ``d_<axis>``
    held over the tick -> flexure stage (PZT-loaded, with its cross-coupling).

    Parameters
    ----------
    pzt : PztStageParams, optional
        PZT stage parameters (bundled model by default).
    flexure : FlexureStageParams, optional
        Flexure parameters; None: the flexure model file ``pzt`` names.
    axes : sequence of str
        Axes with a closed PID (``("x",)`` or ``("x", "y")``).
    notch_hz : float, optional
        Add :func:`notch_filter` at this frequency after each PID.
    hysteresis_gain : float, optional
        Linearised actuator gain [m/V]; default the nominal gain of the true
        hysteresis (:func:`~stagectl.stages.pzt_xy.feedforward.nominal_gain`: the first
        ascending branch from 0 V to the voltage limit).
    feedforward : bool
        PID + FF: add the linearised inverse feed-forward ``1/hysteresis_gain`` to the
        reference response.
    delay_samples : int
        Computation delay in samples.

    Returns
    -------
    dict of str to Loop
        ``{"pid_x": ..., "pid_y": ...}``; ``info`` holds the flexure resonances
        (continuous and as seen at the sample rate), the notch and the gain.
    """
    from .feedforward import nominal_gain
    from .params import load_pzt, load_pzt_flexure
    from ..flexure_xy.plants import flexure_xy_stage
    from .plants import smooth_preisach_model

    pp = pzt if pzt is not None else load_pzt()[0]
    fp = flexure if flexure is not None else load_pzt_flexure(pp)
    c = pp.control
    dt = 1.0 / c.sample_rate
    axes = check_axes(axes)
    if hysteresis_gain is None:
        hysteresis_gain = nominal_gain(smooth_preisach_model(pp.hysteresis), c.voltage_limit)
    if not (math.isfinite(hysteresis_gain) and hysteresis_gain > 0):
        raise StagectlInputError(f"hysteresis_gain={hysteresis_gain} must be > 0")
    stage = flexure_xy_stage(fp)
    stage_d = sampled(subsystem(stage, ["x", "y"], ["d_x", "d_y"], prune=False), dt)
    wn = 2 * math.pi * pp.amplifier.natural_frequency
    z = pp.amplifier.damping_ratio
    blocks = [stage_d]
    for a in ("x", "y"):
        amp = ct.ss([[0.0, 1.0], [-wn * wn, -2 * z * wn]], [[0.0], [wn * wn]], [[1.0, 0.0]],
                    [[0.0]], inputs=[f"u_{a}"], outputs=[f"v_amp_{a}"],
                    states=[f"v_amp_{a}", f"dv_amp_{a}"], name=f"amplifier_{a}")
        blocks += [sampled(amp, dt), gain_block(hysteresis_gain, f"v_amp_{a}", f"d_{a}", dt,
                                           f"hysteresis_{a}")]
    modes = lightly_damped_modes(stage)
    nyq = 0.5 / dt
    info = {"hysteresis_gain_m_per_V": hysteresis_gain, "rate_hz": 1.0 / dt,
            "delay_samples": int(delay_samples), "notch_hz": notch_hz,
            "resonances": [{"frequency_hz": f, "damping": zz,
                            "alias_hz": abs(f - round(f / (2 * nyq)) * 2 * nyq)}
                           for f, zz in modes]}
    loops = {}
    for a in axes:
        parts = list(blocks)
        for b in axes:
            meas = f"{b}_pid" if b == a else b
            pid = DiscretePID(c.kp, c.ki, c.kd, dt=dt, tf=c.tf).to_statespace(
                reference=f"ref_{b}", measurement=meas, output=f"u_pid_{b}", name=f"pid_{b}")
            parts.append(pid)
            sig = f"u_pid_{b}"
            if notch_hz is not None:
                parts.append(notch_filter(notch_hz, dt, inp=sig, out=f"u_notch_{b}",
                                          name=f"notch_{b}"))
                sig = f"u_notch_{b}"
            terms = [sig]
            if feedforward:
                parts.append(gain_block(1.0 / hysteresis_gain, f"ref_{b}", f"u_ff_{b}", dt, f"ff_{b}"))
                terms.append(f"u_ff_{b}")
            parts.append(ct.summing_junction(inputs=terms, output=f"u_c_{b}", dt=dt,
                                             name=f"sum_{b}"))
            parts.append(delay(f"u_c_{b}", f"u_{b}", delay_samples, dt, name=f"delay_{b}"))
        cl = connect(parts, [f"{a}_pid", f"ref_{a}"], ["x", "y", f"u_{a}"], f"pzt_{a}_open")
        name = f"pid_{a}" + ("+ff" if feedforward else "")
        L = negated(subsystem(cl, a, f"{a}_pid", prune=False), f"L_{name}")
        closed_parts = [rename(q, inputs={f"{a}_pid": a}) if q.name == f"pid_{a}" else q
                        for q in parts]
        closed = connect(closed_parts, [f"ref_{a}"], [a], f"pzt_{a}_closed")
        loop = Loop(name, L, f"measurement {a} of the {a} PID"
                    + (" (other axis closed)" if len(axes) > 1 else ""),
                    closed=cl, reference_response=subsystem(closed, a, f"ref_{a}", prune=False),
                    info=dict(info, axis=a))
        res = []
        for r in info["resonances"]:
            w_alias = 2 * math.pi * max(r["alias_hz"], 1e-9)
            res.append(dict(r, loop_gain_db=float(20 * np.log10(abs(evaluate(L, [w_alias])[0])))))
        loop.info["resonances"] = res
        loops[name.replace("+ff", "")] = loop
    return loops
