r"""Linearised loops of stagectl's controllers, as python-control systems.

Every loop is broken at one signal of the controller, the other loops closed, and
returned as the loop transfer :math:`L` in the negative-feedback convention
(``L = -d(signal fed back) / d(signal injected)``), a discrete system at the rate of
the controller that reads the broken signal.  The signal names are the plants'
(``pos_table``, ``i_coil``, ``u_cmd`` ..., ``x``, ``u_x``, ``d_x``), so the blocks can
be reused with ``control.interconnect``.

VCM cascade (:func:`vcm_cascade_loops`, the control law of
:mod:`stagectl.stages.vcm_xy.cascade` without its limits and feed-forward)
    - the current PI runs every tick ``Tc = 1/current_rate`` on the zero-order-hold
      model of axis + PWM driver (:func:`~stagectl.analysis.systems.sampled`);
    - the position PI, the velocity estimate (backward difference of the encoder and
      its low-pass, or a velocity sensor) and the damping term run every
      ``Tp = N Tc``; they see the closed current loop lifted to ``Tp``
      (:func:`~stagectl.analysis.systems.lift`, exact: the current reference is held
      for ``N`` ticks);
    - ``position`` is broken at the position feedback of the position PI (the
      velocity estimate keeps the encoder), ``velocity`` at the velocity feedback of
      the damping term, both at ``Tp`` and exact;
    - ``current`` is broken at the current feedback of the current PI, at ``Tc``; the
      outer loops enter it through their fundamental frequency response
      (:func:`~stagectl.analysis.systems.upsample`: ``C(z^N)`` times the hold's
      average), the aliases dropped.
    - ``delay`` adds whole samples of computation delay at each controller output
      (the simulator computes within the tick: ``delay = 0`` is what it runs).

Any discrete PID (:func:`pid_loop`) on a continuous plant, and the PZT stage's PID
(:func:`pzt_pid_loops`: PID, amplifier, linearised hysteresis gain, flexure stage,
optional notch) are built the same way.  The feed-forward of a PID + FF controller
does not enter the loop: it changes the reference response only
(:attr:`Loop.reference_response`).

Examples
--------
>>> from stagectl.stages.vcm_xy.params import load_vcm
>>> from stagectl.stages.vcm_xy.cascade import CascadeGains
>>> p, _ = load_vcm()
>>> loops = vcm_cascade_loops(p, "x", CascadeGains.design_rule(p, "x"))
>>> sorted(loops), loops["position"].L.input_labels
(['current', 'position', 'velocity'], ['pos_table_pi'])
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np

from ..control.pid import DiscretePID
from ..errors import StagectlInputError
from .margins import LoopMargins, evaluate, lightly_damped_modes, loop_margins
from .systems import delay, lift, rename, sampled, subsystem, upsample

__all__ = ["Loop", "vcm_cascade_loops", "pid_loop", "pzt_pid_loops", "notch_filter",
           "check_nesting", "analyse", "VCM_LOOP_ORDER"]

#: The cascade's loops from the inside out.
VCM_LOOP_ORDER = ("current", "velocity", "position")


@dataclass
class Loop:
    """One linearised loop.

    Attributes
    ----------
    name : str
        Loop name.
    L : control.StateSpace
        Loop transfer (negative feedback), input ``<signal>_in`` style name of the
        injected signal, output the fed-back signal.
    break_point : str
        Where the loop is broken, in words.
    closed : control.StateSpace or None
        The whole closed loop with the break input and useful outputs (plant
        signals), for responses other than ``L``.
    reference_response : control.StateSpace or None
        Reference to measured output with every loop closed (and the linear
        feed-forward, if any).
    info : dict
        Extra facts (resonances, notch, linearisation gains).
    """

    name: str
    L: ct.StateSpace
    break_point: str
    closed: ct.StateSpace | None = None
    reference_response: ct.StateSpace | None = None
    info: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        """Sample period of the loop [s]."""
        return float(self.L.dt)

    def margins(self, omega=None) -> LoopMargins:
        """:func:`~stagectl.analysis.margins.loop_margins` of :attr:`L`."""
        return loop_margins(self.L, name=self.name, omega=omega)

    def response(self, omega) -> np.ndarray:
        """Complex ``L`` at ``omega`` [rad/s]."""
        return evaluate(self.L, omega)


def _gain(k: float, inp: str, out: str, dt: float, name: str) -> ct.StateSpace:
    return ct.ss([], [], [], [[float(k)]], dt, inputs=[inp], outputs=[out], name=name)


def _interconnect(blocks, inputs, outputs, name):
    return ct.interconnect(blocks, inputs=inputs, outputs=outputs, name=name,
                           check_unused=False)


def _negate(sys: ct.StateSpace, name: str) -> ct.StateSpace:
    return ct.ss(sys.A, sys.B, -sys.C, -sys.D, sys.dt, inputs=list(sys.input_labels),
                 outputs=list(sys.output_labels), states=list(sys.state_labels) or None,
                 name=name)


def _velocity_estimator(source: str, Tp: float, tf: float) -> ct.StateSpace:
    """``v_est`` of the cascade kernel: backward difference of ``pos_table`` (or a
    velocity sensor) through ``v[k] = (tf v[k-1] + Tp raw[k]) / (tf + Tp)``."""
    a = tf / (tf + Tp)
    b = (1.0 - a)
    if source == "pos_table":
        A = [[0.0, 0.0], [-b / Tp, a]]
        B = [[1.0], [b / Tp]]
        C = [[-b / Tp, a]]
        D = [[b / Tp]]
        states = ["x_prev", "v_filt"]
    else:
        A, B, C, D = [[a]], [[b]], [[a]], [[b]]
        states = ["v_filt"]
    return ct.ss(A, B, C, D, Tp, inputs=[source], outputs=["v_est"], states=states,
                 name="velocity_estimate")


def vcm_cascade_loops(p, axis: str, gains, *, delay_samples: int = 0) -> dict[str, Loop]:
    """The current, velocity and position loops of the VCM cascade on one axis.

    Parameters
    ----------
    p : VcmStageParams
        Plant parameters (scalars).
    axis : {"x", "y"}
        Axis model.
    gains : CascadeGains
        Controller gains, rates and filter.
    delay_samples : int
        Computation delay at each controller output, in samples of that
        controller's period (0: the simulator's timing, output within the tick).

    Returns
    -------
    dict of str to Loop
        ``"current"`` (at ``1/current_rate``), ``"velocity"`` and ``"position"``
        (at ``1/position_rate``).
    """
    from ..stages.vcm_xy.plants import vcm_axis_with_drive

    g = gains
    Tc, Tp = 1.0 / g.current_rate, 1.0 / g.position_rate
    N = int(round(g.current_rate / g.position_rate))
    outs = ["pos_table", "vel_table", "i_coil", "vel_coil"]
    P = sampled(subsystem(vcm_axis_with_drive(p, axis), outs, ["u_cmd"], prune=False), Tc,
                name=f"vcm_{axis}_d")
    cur_pi = DiscretePID(g.Kcp, g.Kci, 0.0, dt=Tc, tf=0.0).to_statespace(
        reference="i_ref", measurement="i_coil", output="u_pi", name="current_pi")
    cur_delay = delay("u_pi", "u_cmd", delay_samples, Tc, name="current_delay")
    pos_pi = DiscretePID(g.Kp, g.KI, 0.0, dt=Tp, tf=0.0).to_statespace(
        reference="x_ref", measurement="pos_table", output="U_p", name="position_pi")
    vsrc = {"encoder": "pos_table", "table": "vel_table", "coil": "vel_coil"}[g.velocity_feedback]
    est = _velocity_estimator(vsrc, Tp, g.velocity_filter)
    damp = _gain(-g.Kv * g.Kv0, "v_est", "U_v", Tp, "damping")
    terms = ["U_p", "U_v"]
    outer = [pos_pi, est, damp]
    if g.velocity_feedback == "coil" and g.Kpc > 0:
        # coil-position term: cerr[k] = cerr[k-1] - Tp v_coil[k], U_pc = Kpc cerr[k]
        outer.append(ct.ss([[1.0]], [[-Tp]], [[g.Kpc]], [[-g.Kpc * Tp]], Tp, inputs=["vel_coil"],
                           outputs=["U_pc"], states=["coil_error"], name="coil_position"))
        terms.append("U_pc")
    outer += [ct.summing_junction(inputs=terms, output="U_c", dt=Tp, name="sum_Uc"),
              _gain(g.Ki, "U_c", "i_ref0", Tp, "current_reference"),
              delay("i_ref0", "i_ref", delay_samples, Tp, name="outer_delay")]
    measured = sorted({"pos_table", vsrc}, key=outs.index)

    inner = _interconnect([P, cur_pi, cur_delay], ["i_ref"], outs + ["u_cmd"], "current_loop")
    inner_slow = lift(inner, N, name="current_loop_lifted")

    loops = {}
    # position loop: break the position feedback of the position PI
    pi_b = rename(pos_pi, inputs={"pos_table": "pos_table_pi"})
    blocks = [inner_slow, pi_b] + outer[1:]
    cl = _interconnect(blocks, ["pos_table_pi", "x_ref"], outs + ["i_ref", "v_est"],
                       "position_open")
    loops["position"] = Loop(
        "position", _negate(subsystem(cl, "pos_table", "pos_table_pi", prune=False), "L_position"),
        "position feedback of the position PI (velocity estimate and current loop closed)",
        closed=cl)
    # velocity loop: break the velocity feedback of the damping term
    damp_b = rename(damp, inputs={"v_est": "v_est_fb"})
    blocks = [inner_slow, pos_pi, est, damp_b] + outer[3:]
    cl = _interconnect(blocks, ["v_est_fb", "x_ref"], outs + ["i_ref", "v_est"], "velocity_open")
    loops["velocity"] = Loop(
        "velocity", _negate(subsystem(cl, "v_est", "v_est_fb", prune=False), "L_velocity"),
        "velocity feedback of the damping term (position and current loops closed)", closed=cl)
    # reference response, every loop closed
    full = _interconnect([inner_slow] + outer, ["x_ref"], outs + ["i_ref"], "cascade_closed")
    loops["position"].reference_response = subsystem(full, "pos_table", "x_ref", prune=False,
                                                     name="T_position")
    # current loop at the fast rate, outer loops through their fundamental response
    outer_ctrl = _interconnect(outer, measured, ["i_ref"], "outer_controller")
    outer_fast = upsample(outer_ctrl, N, name="outer_controller_fast")
    cur_b = rename(cur_pi, inputs={"i_coil": "i_coil_pi"})
    cl = _interconnect([P, cur_b, cur_delay, outer_fast], ["i_coil_pi"], outs + ["u_cmd"],
                       "current_open")
    loops["current"] = Loop(
        "current", _negate(subsystem(cl, "i_coil", "i_coil_pi", prune=False), "L_current"),
        "current feedback of the current PI (outer loops closed, fundamental response)",
        closed=cl)
    for lp in loops.values():
        lp.info.update(axis=axis, rate_hz=1.0 / lp.dt, delay_samples=int(delay_samples))
    return {k: loops[k] for k in VCM_LOOP_ORDER}


def notch_filter(f_hz: float, dt: float, *, depth_db: float = -30.0, width: float = 0.3,
                 inp: str = "u", out: str = "u_notch", name: str = "notch") -> ct.StateSpace:
    r"""Discrete notch at ``f_hz``: :math:`(s^2 + 2\zeta_z\omega s + \omega^2) /
    (s^2 + 2\zeta_p\omega s + \omega^2)` by Tustin with pre-warping at ``f_hz``.

    Parameters
    ----------
    f_hz : float
        Notch frequency [Hz], below the Nyquist frequency ``1/(2 dt)``.
    dt : float
        Sample period [s].
    depth_db : float
        Gain at the notch [dB], negative (``zeta_z / zeta_p = 10^(depth/20)``).
    width : float
        Damping ``zeta_p`` of the denominator (relative width) [1].
    inp, out : str
        Signal names.
    name : str
        System name.
    """
    if not (0 < f_hz < 0.5 / dt):
        raise StagectlInputError(f"notch frequency {f_hz} Hz must lie between 0 and the "
                                 f"Nyquist frequency {0.5 / dt:g} Hz")
    if not depth_db < 0 or not width > 0:
        raise StagectlInputError("notch depth_db must be < 0 and width > 0")
    w = 2 * math.pi * f_hz
    zp = float(width)
    zz = zp * 10 ** (depth_db / 20)
    c = ct.tf([1, 2 * zz * w, w * w], [1, 2 * zp * w, w * w])
    d = ct.c2d(c, dt, method="tustin", prewarp_frequency=w)
    return ct.ss(d, inputs=[inp], outputs=[out], name=name)


def pid_loop(pid: DiscretePID, plant: ct.StateSpace, *, measure: str, drive: str,
             delay_samples: int = 0, feedforward_gain: float | None = None,
             name: str = "pid") -> Loop:
    """The loop of a discrete PID on a continuous plant (zero-order hold).

    Parameters
    ----------
    pid : DiscretePID
        The controller; its ``dt`` is the loop's sample period.
    plant : control.StateSpace
        Continuous plant with named signals.
    measure, drive : str
        Plant output measured and plant input driven.
    delay_samples : int
        Computation delay in samples.
    feedforward_gain : float, optional
        A static feed-forward ``u_ff = k r`` (e.g. the inverse of a linearised
        actuator gain); it enters :attr:`Loop.reference_response` only.
    name : str
        Loop name.
    """
    dt = pid.dt
    P = sampled(subsystem(plant, measure, drive), dt)
    C = pid.to_statespace(reference=f"{measure}_ref", measurement=f"{measure}_pid",
                          output=f"{drive}_pid", name=f"{name}_controller")
    blocks = [P, C, delay(f"{drive}_c", drive, delay_samples, dt, name=f"{name}_delay")]
    terms = [f"{drive}_pid"]
    if feedforward_gain is not None:
        blocks.append(_gain(feedforward_gain, f"{measure}_ref", f"{drive}_ff", dt, "feedforward"))
        terms.append(f"{drive}_ff")
    blocks.append(ct.summing_junction(inputs=terms, output=f"{drive}_c", dt=dt, name="sum_u"))
    cl = _interconnect(blocks, [f"{measure}_pid", f"{measure}_ref"], [measure, drive],
                       f"{name}_open")
    L = _negate(subsystem(cl, measure, f"{measure}_pid", prune=False), f"L_{name}")
    closed = _interconnect([P, rename(C, inputs={f"{measure}_pid": measure})] + blocks[2:],
                           [f"{measure}_ref"], [measure, drive], f"{name}_closed")
    return Loop(name, L, f"measurement {measure} of the PID", closed=cl,
                reference_response=subsystem(closed, measure, f"{measure}_ref", prune=False),
                info={"rate_hz": 1.0 / dt, "delay_samples": int(delay_samples)})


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
        Flexure parameters (bundled model by default).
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
    from ..stages.pzt_xy.feedforward import nominal_gain
    from ..stages.flexure_xy.params import load_flexure
    from ..stages.pzt_xy.params import load_pzt
    from ..stages.flexure_xy.plants import flexure_xy_stage
    from ..stages.pzt_xy.plants import smooth_preisach_model

    pp = pzt if pzt is not None else load_pzt()[0]
    fp = flexure if flexure is not None else load_flexure()[0]
    c = pp.control
    dt = 1.0 / c.sample_rate
    axes = tuple(axes)
    if not axes or any(a not in ("x", "y") for a in axes):
        raise StagectlInputError(f"axes must be 'x' and/or 'y', got {axes}")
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
        blocks += [sampled(amp, dt), _gain(hysteresis_gain, f"v_amp_{a}", f"d_{a}", dt,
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
                parts.append(_gain(1.0 / hysteresis_gain, f"ref_{b}", f"u_ff_{b}", dt, f"ff_{b}"))
                terms.append(f"u_ff_{b}")
            parts.append(ct.summing_junction(inputs=terms, output=f"u_c_{b}", dt=dt,
                                             name=f"sum_{b}"))
            parts.append(delay(f"u_c_{b}", f"u_{b}", delay_samples, dt, name=f"delay_{b}"))
        cl = _interconnect(parts, [f"{a}_pid", f"ref_{a}"], ["x", "y", f"u_{a}"], f"pzt_{a}_open")
        name = f"pid_{a}" + ("+ff" if feedforward else "")
        L = _negate(subsystem(cl, a, f"{a}_pid", prune=False), f"L_{name}")
        closed_parts = [rename(q, inputs={f"{a}_pid": a}) if q.name == f"pid_{a}" else q
                        for q in parts]
        closed = _interconnect(closed_parts, [f"ref_{a}"], [a], f"pzt_{a}_closed")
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


def check_nesting(margins: dict[str, LoopMargins], order=VCM_LOOP_ORDER, *,
                  min_ratio: float = 1.0) -> list[dict]:
    """Whether each inner loop is faster than the loop around it.

    Parameters
    ----------
    margins : dict of str to LoopMargins
        Margins by loop name.
    order : sequence of str
        Loop names from the inside out.
    min_ratio : float
        Required ratio of inner to outer crossover frequency [1].

    Returns
    -------
    list of dict
        ``{"inner", "outer", "crossover_ratio", "bandwidth_ratio", "ok"}`` per pair.
    """
    out = []
    for inner, outer in zip(order[:-1], order[1:]):
        mi, mo = margins[inner], margins[outer]
        rc = mi.crossover_hz / mo.crossover_hz
        rb = mi.bandwidth_hz / mo.bandwidth_hz
        out.append({"inner": inner, "outer": outer, "crossover_ratio": rc,
                    "bandwidth_ratio": rb, "ok": bool(rc > min_ratio and rb > min_ratio)})
    return out


def analyse(loops: dict[str, Loop], omega=None) -> dict[str, LoopMargins]:
    """:meth:`Loop.margins` of every loop.

    Parameters
    ----------
    loops : dict of str to Loop
        The loops.
    omega : array_like, optional
        Common frequency grid [rad/s] (default: one per loop).
    """
    return {k: lp.margins(omega) for k, lp in loops.items()}
