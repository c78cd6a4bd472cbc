r"""Linearised loops of stagectl's controllers, as python-control systems.

Every loop is broken at one signal of the controller, the other loops closed, and
returned as the loop transfer :math:`L` in the negative-feedback convention
(``L = -d(signal fed back) / d(signal injected)``), a discrete system at the rate of
the controller that reads the broken signal.  The signal names are the plants'
(``pos_table``, ``i_coil``, ``u_cmd`` ..., ``x``, ``u_x``, ``d_x``), so the blocks can
be reused with ``control.interconnect``.

VCM cascade (:func:`stagectl.stages.vcm_xy.loops.vcm_cascade_loops`, the control law of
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
(:func:`stagectl.stages.pzt_xy.loops.pzt_pid_loops`: PID, amplifier, linearised hysteresis gain, flexure stage,
optional notch) are built the same way.  The feed-forward of a PID + FF controller
does not enter the loop: it changes the reference response only
(:attr:`Loop.reference_response`).

Examples
--------
>>> from stagectl.stages.vcm_xy.params import load_vcm
>>> from stagectl.stages.vcm_xy.cascade import CascadeGains
>>> from stagectl.stages.vcm_xy.loops import vcm_cascade_loops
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
from .margins import LoopMargins, evaluate, loop_margins
from .systems import delay, rename, sampled, subsystem

__all__ = ["Loop", "pid_loop", "notch_filter", "check_nesting", "analyse", "VCM_LOOP_ORDER",
           "gain_block", "connect", "negated"]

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


def gain_block(k: float, inp: str, out: str, dt: float, name: str) -> ct.StateSpace:
    return ct.ss([], [], [], [[float(k)]], dt, inputs=[inp], outputs=[out], name=name)


def connect(blocks, inputs, outputs, name):
    return ct.interconnect(blocks, inputs=inputs, outputs=outputs, name=name,
                           check_unused=False)


def negated(sys: ct.StateSpace, name: str) -> ct.StateSpace:
    return ct.ss(sys.A, sys.B, -sys.C, -sys.D, sys.dt, inputs=list(sys.input_labels),
                 outputs=list(sys.output_labels), states=list(sys.state_labels) or None,
                 name=name)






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
        blocks.append(gain_block(feedforward_gain, f"{measure}_ref", f"{drive}_ff", dt, "feedforward"))
        terms.append(f"{drive}_ff")
    blocks.append(ct.summing_junction(inputs=terms, output=f"{drive}_c", dt=dt, name="sum_u"))
    cl = connect(blocks, [f"{measure}_pid", f"{measure}_ref"], [measure, drive],
                       f"{name}_open")
    L = negated(subsystem(cl, measure, f"{measure}_pid", prune=False), f"L_{name}")
    closed = connect([P, rename(C, inputs={f"{measure}_pid": measure})] + blocks[2:],
                           [f"{measure}_ref"], [measure, drive], f"{name}_closed")
    return Loop(name, L, f"measurement {measure} of the PID", closed=cl,
                reference_response=subsystem(closed, measure, f"{measure}_ref", prune=False),
                info={"rate_hz": 1.0 / dt, "delay_samples": int(delay_samples)})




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
