r"""Gains of the cascaded force-compensation controller of a VCM axis: the design rules
(Wang et al. 2014, eqs 27-30, read as in :mod:`stagectl.stages.vcm_xy.cascade`), the
paper's gain tables, gain files and the named gain sets.

Examples
--------
>>> import numpy as np
>>> from stagectl.stages.vcm_xy.params import load_vcm
>>> p, _ = load_vcm()
>>> g = CascadeGains.design_rule(p, "y")
>>> bool(np.isclose(g.equivalent(p)["M_kg"], moving_mass(p, "y")))   # eq 27 solved for M
True
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from ..._repr import format_number as n, format_quantity as q
from ...errors import StagectlInputError
from ...params._loader import build, param, read_model_file
from ...tuning.gains_file import (GainsFile, GainsFormat, is_gains_file, read_gains_file,
                                  register_gains_format)
from .gains_file import CASCADE_OPTIONAL, CASCADE_TEXT, CASCADE_UNITS
from .params import CascadeDesign, VcmStageParams
from .plants import check_axis

__all__ = ["CascadeDesign", "CascadeGains", "GAIN_SETS", "VELOCITY_ESTIMATORS",
           "FRICTION_COMPENSATIONS", "STICTION_MODES", "POSITION_LOOPS", "loop_frequency",
           "coil_stiffness", "moving_mass", "resolve_gains", "cascade_gains", "CASCADE_FORMAT"]

GAIN_SETS = ("paper-sim", "paper-exp", "design-rule")
#: velocity of the damping loop: filtered backward difference or the in-loop Kalman filter
VELOCITY_ESTIMATORS = ("diff", "kf")
#: friction compensation: the fixed KF sign(v_r), or that plus the observer's disturbance force
FRICTION_COMPENSATIONS = ("fixed", "observer")
#: stick/slip logic of the observer compensation: none, freeze the estimate while stuck,
#: or freeze and ramp a break-away force
STICTION_MODES = ("none", "freeze", "breakaway")
_TEXT_FIELDS = ("label", "velocity_feedback", "velocity_estimator", "friction_compensation",
                "observer_form", "disturbance_model", "stiction", "position_loop")
#: position loop: the cascade of the paper, state feedback on the plant-model observer (Y),
#: or the table servoed through a link-force loop on the measured link deflection (Y)
POSITION_LOOPS = ("cascade", "state", "link")
#: velocity feedback source of the damping loop, as the kernel codes it
_VSRC = {"encoder": 0.0, "table": 1.0, "coil": 2.0}


def loop_frequency(settling_time: float, band: float, height: float, *, order: int = 2) -> float:
    """Natural frequency [rad/s] of ``order`` coincident real poles whose step of
    ``height`` [m] enters ``+-band`` [m] at ``settling_time`` [s]: solves
    :math:`(1 + z) e^{-z} = b/H` (order 2) or :math:`(1 + z + z^2/2) e^{-z} = b/H`
    (order 3), :math:`\\omega = z / t_s` (bisection).

    Examples
    --------
    >>> round(loop_frequency(0.06, 1.5e-6, 2e-3) * 0.06, 2)
    9.55
    >>> round(loop_frequency(0.06, 1.5e-6, 2e-3, order=3) * 0.06, 2)
    11.57
    """
    if not (settling_time > 0 and band > 0 and height > band):
        raise StagectlInputError("loop_frequency: need settling_time > 0 and height > band > 0")
    d = band / height
    lo, hi = 0.0, 100.0
    for _ in range(200):
        z = 0.5 * (lo + hi)
        if (1 + z + (z * z / 2 if order == 3 else 0.0)) * math.exp(-z) > d:
            lo = z
        else:
            hi = z
    return 0.5 * (lo + hi) / settling_time


def coil_stiffness(p: VcmStageParams, axis: str, C: float) -> float:
    """Stiffness of the Y coil-position term [N/m]: ``C^2 / (4 (Mr + M1))``, the
    coil (with the guiding fin) critically damped by the servo damping ``C``
    [N*s/m]; 0 for X (no compliant link).

    Examples
    --------
    >>> from stagectl.stages.vcm_xy.params import load_vcm
    >>> p, _ = load_vcm()
    >>> round(coil_stiffness(p, "y", 860.0)), coil_stiffness(p, "x", 860.0)
    (122857, 0.0)
    """
    moving_mass(p, axis)                                 # rejects an unknown axis
    return C * C / (4 * (p.Mr + p.M1)) if axis == "y" else 0.0


def moving_mass(p: VcmStageParams, axis: str) -> float:
    """Rigid-body mass the VCM accelerates [kg]: ``Mr + M3`` (X), ``Mr + M1 + M2`` (Y)."""
    if check_axis(axis) == "x":
        return p.Mr + p.M3
    return p.Mr + p.M1 + p.M2


@dataclass(frozen=True)
class CascadeGains:
    """Gains of the cascaded force-compensation controller, SI.

    Attributes
    ----------
    Ka : float
        Inertia compensator [V/(m/s^2)] (eq 21).
    KF : float
        Friction compensator [V] (eq 22).
    Kv : float
        Damping compensator [V*s/m] (eq 24).
    Kv0, Kv1 : float
        Velocity feedback and velocity reference coefficients [1] (eq 24).
    Kp : float
        Spring compensator [V/m] (eq 26).
    KI : float
        Integral of the position following error [V/(m*s)].
    Ki : float
        Current reference per control volt [A/V] (eq 23).
    Kcp : float
        Current-loop PI proportional gain [V/A].
    Kci : float
        Current-loop PI integral gain [V/(A*s)].
    position_rate, current_rate : float
        Loop rates [Hz]; ``current_rate`` must be a whole multiple.
    velocity_filter : float
        Time constant of the velocity low-pass filter [s].
    velocity_feedback : str
        ``"encoder"`` (backward difference of the table encoder, the paper's v2),
        ``"table"`` (an ideal table velocity sensor) or ``"coil"`` (the coil
        velocity, collocated with the motor force).
    friction_linear_zone : float
        ``sign(v_r)`` of the friction compensator is ``clip(v_r / v_lin, -1, 1)``
        with this ``v_lin`` [m/s] (0: the plain sign).
    feedforward_lead : float
        The inertia, friction and viscous feed-forward use the reference this much
        ahead [s]: the lag of the current loop, ``Lm / Kcp`` (its closed-loop time
        constant with the PI zero on the coil pole) plus half an outer sample.
    stribeck_velocity, static_ratio : float
        With ``stribeck_velocity = vs > 0`` the friction compensator follows the
        shape of eq 5, ``KF sign(v_r) (1 + (Fst/Fc - 1) exp(-(v_r/vs)^2))``, with
        ``static_ratio = Fst/Fc`` [m/s], [1]; 0 gives the paper's ``KF sign(v_r)``.
    move_time : float
        Duration of a step's S-curve motion profile [s] (:func:`step_reference`); 0:
        the design settling time of the model's ``[control]`` group.
    profile_voltage : float
        With ``profile_voltage > 0`` a step's motion profile is the minimum-time move
        of the rigid body under this voltage [V]
        (:func:`stagectl.stages.vcm_xy.tuning.profiles.voltage_limited_step`) instead of an S-curve.
    U_supply : float
        Supply voltage the gains were tuned for [V]: :func:`simulate_axis` limits the
        coil voltage to ``min(U_max, U_supply)``; 0: the plant's ``U_max``.
    Kpc : float
        Coil-position term [V/m]: stiffness on the integral of the damping loop's
        velocity error when that loop feeds back the coil velocity (Y: the coil's
        position error against its profile ``x_r + d``); ignored with the other
        velocity sources; 0 (X) leaves it out.
    Kb_ff : float
        Back-EMF feed-forward at the current-loop output [V*s/m]: ``Kb_ff v_r`` is
        added to ``u_cmd`` (the ``U_B`` of Fig 7, ``KB / Ks``; 0 leaves it to the PI).
    I_max : float
        Current reference limit [A].
    u_max : float
        Limit of the current-loop output ``u_cmd`` [V].
    label : str
        Where the gains come from.
    velocity_estimator : {"diff", "kf"}
        Velocity of the damping loop: the filtered backward difference of
        ``velocity_feedback`` (``"diff"``) or the in-loop stationary Kalman filter
        (``"kf"``, :mod:`stagectl.stages.vcm_xy.cascade_observer`).
    friction_compensation : {"fixed", "observer"}
        ``"fixed"``: the compensator of eq 22 alone; ``"observer"``: plus the
        observer's disturbance-force estimate (``-d_hat / (Ki KF)``).
    observer_form : {"kinematic", "model", "full", "table"}
        Observer model: rigid body, or (Y) coil/fin and table with the link, or (Y)
        coil, fin and table apart, or (Y, ``position_loop = "link"``) the table alone
        driven by the measured link force (:mod:`stagectl.stages.vcm_xy.cascade_observer`).
    force_psd : float
        Observer: intensity of the white force noise with the motor force [N^2*s].
    disturbance_psd : float
        Observer: intensity of the disturbance force's rate [N^2/s].
    coil_velocity_var : float
        Observer (Y plant-model form): variance of the coil velocity measurement [(m/s)^2].
    coil_position_var : float
        Observer (Y plant-model form): variance of the coil position measurement [m^2],
        the measured coil velocity integrated from the start (the links unloaded); 0:
        the coil position is not measured.
    disturbance_model : {"force", "friction"}
        Observer disturbance state: a random-walk force (``"force"``), or a random-walk
        correction of the Coulomb friction level acting through the compensator's
        friction shape (``"friction"``: learnt while moving, held at rest).
    stiction : {"none", "freeze", "breakaway"}
        Stick/slip logic of the observer compensation (``_breakaway`` in the
        kernel): none; ``"freeze"`` holds the compensation while reference and table
        are at rest (the observer would otherwise wind up against static friction
        and hunt); ``"breakaway"`` also ramps a break-away force at ``breakaway_rate``
        in the direction of the position error.
    breakaway_rate : float
        Break-away force ramp of ``stiction = "breakaway"`` [N/s]; with
        ``position_loop = "link"`` relative to the learnt break-away level [1/s].
    stick_velocity : float
        Stick/slip logic: speed below which reference and table count as at rest [m/s].
    stick_band : float
        Stick/slip logic: position error beyond which a stuck table is pushed [m].
    position_loop : {"cascade", "state", "link"}
        ``"cascade"``: the spring, integral and damping compensators of eqs 24-26;
        ``"state"`` (Y): state feedback on the plant-model observer's coil, link and
        table states with the disturbance forces rejected through the link
        (:func:`stagectl.stages.vcm_xy.cascade_observer.state_feedback_gain`);
        ``"link"`` (Y): the table servoed as a rigid body whose actuator is the link
        force, measured from the coil position (:meth:`link_design`).
    state_bandwidth : float
        ``position_loop = "state"``: the table's closed-loop poles (three at this
        frequency, with the integral) [rad/s]; ``"link"``: the table loop's frequency.
    state_link_damping : float
        ``position_loop = "state"``: damping ratio of the closed-loop link mode [1].
    state_integral_ratio : float
        ``position_loop = "state"``: the integrator's pole as a fraction of
        ``state_bandwidth`` [1]; ``"link"``: the table loop's PI zero as that fraction.
    link_coil_bandwidth : float
        ``position_loop = "link"``: natural frequency of the coil's position loop that
        sets the link deflection [rad/s].
    link_coil_damping : float
        ``position_loop = "link"``: damping ratio of that loop [1].
    link_velocity_crossover : float
        ``position_loop = "link"``: the coil loop damps the common velocity of coil
        and fin, the known forces on them integrated and pulled to the measured coil
        velocity below this crossover [rad/s] (0: the measured coil velocity).
    link_breakaway_share : float
        ``position_loop = "link"``, ``stiction = "breakaway"``: the share of the learnt
        break-away level applied at once when the table sticks off target (the ramp
        adds the rest) [1].
    link_force_filter : float
        ``position_loop = "link"``: time constant of the low-pass filter on the link
        deflection the table asks of the coil loop [s].
    link_overshoot_shrink : float
        ``position_loop = "link"``: when a break-away push carried the resting table past
        the target, the learnt break-away level is multiplied by this [1] (1: kept).
    link_table_damping : float
        ``position_loop = "link"``: damping ratio of the table loop at
        ``state_bandwidth`` (1: critically damped, the design) [1].
    link_stick_persist : float
        ``position_loop = "link"``: the error of a resting table must stay outside
        ``stick_band`` this long before the break-away force acts [s].
    link_coil_integral_ratio : float
        ``position_loop = "link"``: the coil loop's PI zero as a fraction of
        ``link_coil_bandwidth`` (the integral carries the coil's friction) [1].
    link_slip_band : float
        ``position_loop = "link"``: a table stuck again within this distance of where
        it stuck (its encoder's reading) resumes the stick logic's push instead of
        restarting it [m] (0: every stick restarts it; :meth:`link_design`:
        ``design.link_slip_counts_y`` encoder counts).
    link_park_delay : float
        ``position_loop = "link"``: once the reference has rested this long, a table
        reading the target count is parked at the edge of its count nearest the target
        (the coil moved in its own coordinate until the table reads the next count) [s]
        (0: off; :meth:`link_design`: ``design.link_park_delay_y``).  It needs the
        stick logic's rest detection: with ``stiction = "none"`` (no stick speed) it
        never engages.
    """

    Ka: float
    KF: float
    Kv: float
    Kv0: float
    Kv1: float
    Kp: float
    KI: float
    Ki: float
    Kcp: float
    Kci: float
    position_rate: float
    current_rate: float
    velocity_filter: float
    I_max: float
    u_max: float
    velocity_feedback: str = "encoder"
    friction_linear_zone: float = 0.0
    feedforward_lead: float = 0.0
    Kb_ff: float = 0.0
    stribeck_velocity: float = 0.0
    static_ratio: float = 1.0
    Kpc: float = 0.0
    move_time: float = 0.0
    profile_voltage: float = 0.0
    U_supply: float = 0.0
    label: str = ""
    velocity_estimator: str = "diff"
    friction_compensation: str = "fixed"
    observer_form: str = "kinematic"
    force_psd: float = 0.0
    disturbance_psd: float = 0.0
    coil_velocity_var: float = 1e-8
    coil_position_var: float = 0.0
    disturbance_model: str = "force"
    stiction: str = "none"
    breakaway_rate: float = 0.0
    stick_velocity: float = 2e-4
    stick_band: float = 0.5e-6
    position_loop: str = "cascade"
    state_bandwidth: float = 0.0
    state_link_damping: float = 0.7
    state_integral_ratio: float = 0.3
    link_coil_bandwidth: float = 0.0
    link_coil_damping: float = 0.7
    link_velocity_crossover: float = 0.0
    link_coil_integral_ratio: float = 0.0
    link_breakaway_share: float = 1.0
    link_stick_persist: float = 0.0
    link_force_filter: float = 0.0
    link_overshoot_shrink: float = 1.0
    link_slip_band: float = 0.0
    link_table_damping: float = 1.0
    link_park_delay: float = 0.0

    def __post_init__(self):
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if f.name not in _TEXT_FIELDS and not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise StagectlInputError(f"cascade gain {f.name}={v!r} must be finite and >= 0")
        for name in ("Ki", "position_rate", "current_rate", "I_max", "u_max"):
            if getattr(self, name) <= 0:
                raise StagectlInputError(f"cascade gain {name} must be > 0")
        for name, allowed in (("velocity_estimator", VELOCITY_ESTIMATORS),
                              ("friction_compensation", FRICTION_COMPENSATIONS),
                              ("observer_form", ("kinematic", "model", "full", "table")),
                              ("disturbance_model", ("force", "friction")),
                              ("stiction", STICTION_MODES),
                              ("position_loop", POSITION_LOOPS)):
            if getattr(self, name) not in allowed:
                raise StagectlInputError(f"{name} must be one of {', '.join(allowed)}, "
                                         f"got {getattr(self, name)!r}")
        if self.position_loop == "state" and not (self.friction_compensation == "observer"
                                                  and self.observer_form in ("model", "full")
                                                  and self.state_bandwidth > 0):
            raise StagectlInputError("position_loop 'state' needs friction_compensation "
                                     "'observer', observer_form 'model' or 'full' and state_bandwidth > 0")
        if self.position_loop == "link" and self.observer_form != "table":
            raise StagectlInputError("position_loop 'link' needs observer_form 'table'")
        if (self.observer_form == "table" and self.position_loop != "link"
                and self.friction_compensation == "observer"):
            raise StagectlInputError("observer_form 'table' (the link force as the table's "
                                     "known force) is the observer of position_loop 'link'")
        if self.position_loop == "link" and not (self.friction_compensation == "observer"
                                                 and self.state_bandwidth > 0
                                                 and self.link_coil_bandwidth > 0):
            raise StagectlInputError("position_loop 'link' needs friction_compensation "
                                     "'observer', state_bandwidth > 0 and link_coil_bandwidth > 0")
        if self.uses_observer and not (self.disturbance_psd > 0 or self.force_psd > 0):
            raise StagectlInputError("the observer needs force_psd > 0 or disturbance_psd > 0")
        if self.velocity_feedback not in _VSRC:
            raise StagectlInputError(f"velocity_feedback must be one of {', '.join(_VSRC)}, "
                                     f"got {self.velocity_feedback!r}")
        ratio = self.current_rate / self.position_rate
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise StagectlInputError(f"current_rate {self.current_rate} Hz is not a whole multiple "
                                     f"of position_rate {self.position_rate} Hz")

    @property
    def uses_observer(self) -> bool:
        """Whether the loop runs the in-loop observer (Kalman velocity or observer friction)."""
        return self.velocity_estimator == "kf" or self.friction_compensation == "observer"

    # -- constructors -------------------------------------------------------------------
    @classmethod
    def _hardware(cls, p: VcmStageParams, Ki: float, velocity_filter: float, axis: str) -> dict:
        # Y: the guiding fin - table link (Keq, C2) is a 67 Hz mode with 0.19 damping;
        # damping fed back from the table velocity (non-collocated) destabilises it for
        # loop frequencies above about 100 rad/s (tests/test_cascade.py), so Y's damping
        # compensator feeds back the coil velocity (assumed measured: the LAL300 coil
        # has its own encoder).  X's coil and table move as one body up to 1.5 kHz: the
        # backward difference of the table encoder, as in the paper (v2).
        return dict(Ki=Ki, Kcp=p.Kcp, Kci=p.Kci, position_rate=p.position_rate,
                    current_rate=p.current_rate, velocity_filter=velocity_filter,
                    I_max=p.I_max, u_max=p.U_max / p.Ks,
                    velocity_feedback="coil" if axis == "y" else "encoder",
                    friction_linear_zone=p.vs / 10, stribeck_velocity=p.vs,
                    static_ratio=p.Fst / p.Fc if p.Fc > 0 else 1.0,
                    feedforward_lead=p.Lm / p.Kcp + 0.5 / p.position_rate,
                    Kb_ff=p.KB / p.Ks)

    @classmethod
    def design_rule(cls, p: VcmStageParams, axis: str, design: CascadeDesign | None = None
                    ) -> "CascadeGains":
        """Gains from the design rules (27)-(30) and the plant parameters (see the module
        docstring for the interpretation), with the ``[control]`` design choices.

        Parameters
        ----------
        p : VcmStageParams
            Stage parameters (plant, drive, loop rates, ``[control]`` design group).
        axis : {"x", "y"}
            Which axis.
        design : CascadeDesign, optional
            Design choices (settling time, band, damping, integral ratio, ``Ki``); None:
            ``p.design``, the ``[control]`` group of the file ``p`` came from.
        """
        d = p.design if design is None else design
        M = moving_mass(p, axis)
        g = d.Ki * p.KF                                  # force per control volt [N/V]
        w = loop_frequency(d.settling_time, d.band, d.step_height)
        K = M * w * w                                    # equivalent servo stiffness [N/m]
        C = 2 * d.zeta * M * w                           # equivalent servo damping [N*s/m]
        Kv0 = 1.0
        Kv = C / g / Kv0                                 # eq 29
        return cls(Ka=M / g,                             # eq 27
                   KF=p.Fc / g,                          # eq 28
                   Kv=Kv, Kv0=Kv0, Kv1=Kv0 * (C + p.mu) / C,
                   Kp=K / g,                             # eq 30
                   KI=K / g * d.integral_ratio * w,
                   label=f"design rule (27)-(30), omega = {w:.1f} rad/s, zeta = {d.zeta:g}",
                   **cls._hardware(p, d.Ki, d.velocity_filter_for(axis), axis))

    @classmethod
    def observer_design(cls, p: VcmStageParams, axis: str, design: CascadeDesign | None = None, *,
                        velocity: str = "diff", friction: str = "observer") -> "CascadeGains":
        """The design rule for a loop with the disturbance observer: on X the rigid-body
        loop is designed for ``design.observer_settling_time`` (stiffer: the observer,
        not the integral, carries the friction the compensator does not know), on Y
        for ``design.settling_time``; then :meth:`with_estimators`.

        Parameters
        ----------
        p : VcmStageParams
            The model.
        axis : {"x", "y"}
            Axis.
        design : CascadeDesign, optional
            ``[control]`` design choices (default: the bundled model's).
        velocity, friction : str
            See :meth:`with_estimators`.
        """
        d = CascadeDesign.from_model() if design is None else design
        ts = d.observer_settling_time if axis == "x" else d.settling_time
        base = cls.design_rule(p, axis, dataclasses.replace(d, settling_time=ts))
        if axis == "y":
            d = dataclasses.replace(d, disturbance_psd=d.disturbance_psd_y)
        return base.with_estimators(velocity, friction, design=d)

    @classmethod
    def state_design(cls, p: VcmStageParams, axis: str = "y", design: CascadeDesign | None = None,
                     *, stiction: str = "freeze") -> "CascadeGains":
        """The Y axis with state feedback on the full-model observer
        (``position_loop = "state"``): the design rule's feed-forward (inertia, friction,
        viscous, back-EMF and the coil's lead of :class:`CoilProfile`), the spring,
        integral and damping compensators replaced by pole placement on the coil, fin,
        link and table states (:func:`~stagectl.stages.vcm_xy.cascade_observer.state_feedback_gain`),
        and the observer's table and coil disturbance forces rejected (the table's
        through the link deflection).

        Why (measured with ``benchmarks/robustness.py``): the cascade's table loop
        stiffness through the soft link is ``K = M w^2`` (about 7e4 N/m), so a friction
        the compensator does not know (``F_f2/K``: tens of um) stays in the following
        error, and an observer force added at the coil (the ``observer`` controller)
        integrates against the table's stiction behind the link and hunts.  The
        full-model observer separates the table force from the coil force (table
        encoder, coil velocity), the state feedback puts it where it acts, and the
        stick logic holds the estimates while the table is held by static friction.

        Parameters
        ----------
        p : VcmStageParams
            The model.
        axis : {"y"}
            Only Y has the compliant link.
        design : CascadeDesign, optional
            ``[control]`` design choices (default: ``p.design``).
        stiction : {"freeze", "breakaway", "none"}
            Stick logic of the state feedback (:data:`STICTION_MODES`).

        References
        ----------
        .. [1] G. F. Franklin, J. D. Powell, M. Workman, *Digital Control of Dynamic
           Systems*, 3rd ed., Addison-Wesley, 1998, ch. 8.
        .. [2] C. D. Johnson, "Accommodation of external disturbances in linear regulator
           and servomechanism problems", IEEE Trans. Automatic Control 16(6), 1971.
        .. [3] D. Karnopp, "Computer simulation of stick-slip friction in mechanical
           dynamic systems", J. Dyn. Syst. Meas. Control 107(1), 1985.
        """
        if axis != "y":
            raise StagectlInputError(f"the state-feedback loop is the Y axis's (compliant link), "
                                     f"got axis '{axis}'")
        d = p.design if design is None else design
        base = cls.design_rule(p, axis, d)
        return dataclasses.replace(
            base, friction_compensation="observer", velocity_estimator="diff",
            observer_form="full", position_loop="state", stiction=stiction,
            force_psd=d.force_psd, disturbance_psd=d.state_disturbance_psd_y,
            coil_velocity_var=d.coil_velocity_var_y, state_bandwidth=d.state_bandwidth_y,
            state_integral_ratio=d.state_integral_ratio_y,
            state_link_damping=d.state_link_damping_y,
            breakaway_rate=1000.0 if stiction == "breakaway" else 0.0,
            label=base.label + f", state feedback {d.state_bandwidth_y:g} rad/s on the full observer")

    @classmethod
    def link_design(cls, p: VcmStageParams, axis: str = "y",
                    design: CascadeDesign | None = None, *,
                    stiction: str = "breakaway") -> "CascadeGains":
        r"""The Y axis with the table servoed through the link force
        (``position_loop = "link"``).

        The coil position is the measured coil velocity integrated from the start, so
        the link deflection ``q = x_c - x_t`` and with it the link force
        ``F_L = Keq q + C2 (v_c - v_t)`` are measured, not estimated.  The table is then
        a rigid body ``M2`` driven by a known force: a disturbance observer on it alone
        (``observer_form = "table"``) estimates its friction, static or sliding, as the
        X axis's observer does (the holding force while it sticks is ``-F_L``, which
        the coil side could not tell apart from its own friction).  The table loop
        asks for the link force

        .. math:: F_L^* = M_2 a_r + \hat F_{f} + \mu v_r + K e + C (v_r - \hat v_t)
                  + K_I \int e\,dt

        (``K, C`` of a critically damped loop on ``M2`` at ``design.link_bandwidth_y``;
        no integral: the observer carries the friction), and a stiff loop
        on the coil (``link_coil_bandwidth``, the motor force collocated with the
        measured coil motion) sets the deflection ``F_L^*/Keq``, with the measured
        link force, the coil's nominal friction and its inertia fed forward.  The
        soft link is no longer in the table's loop: the table's stiction is met by
        the link force it needs, not by the integral winding the coil through the
        link's play of ``2 F_st/Keq``.

        Parameters
        ----------
        p : VcmStageParams
            The model.
        axis : {"y"}
            Only Y has the compliant link.
        design : CascadeDesign, optional
            ``[control]`` design choices (default: ``p.design``).
        stiction : {"breakaway", "freeze", "none"}
            Stick logic (``_link_stiction`` of the kernel): while reference and table
            rest, hold the table force estimate inside the band and, outside it,
            compensate the learnt break-away level towards the target (with a ramp at
            ``design.link_breakaway_rate_y``); ``"freeze"``: hold only; ``"none"``: the
            observer's estimate throughout.

        References
        ----------
        .. [1] G. F. Franklin, J. D. Powell, A. Emami-Naeini, *Feedback Control of
           Dynamic Systems*, 4th ed., Prentice Hall, 2002, sec. 4.3 (cascade control).
        .. [2] C. D. Johnson, "Accommodation of external disturbances in linear regulator
           and servomechanism problems", IEEE Trans. Automatic Control 16(6), 1971.
        """
        if axis != "y":
            raise StagectlInputError(f"the link-force loop is the Y axis's (compliant link), "
                                     f"got axis '{axis}'")
        if stiction not in STICTION_MODES:
            raise StagectlInputError(f"stiction must be one of {', '.join(STICTION_MODES)}, "
                                     f"got {stiction!r}")
        d = p.design if design is None else design
        base = cls.design_rule(p, axis, d)
        w = d.link_bandwidth_y
        return dataclasses.replace(
            base, friction_compensation="observer", velocity_estimator="diff",
            observer_form="table", position_loop="link", stiction=stiction,
            breakaway_rate=d.link_breakaway_rate_y if stiction == "breakaway" else 0.0,
            force_psd=d.force_psd, disturbance_psd=d.link_disturbance_psd_y,
            state_bandwidth=w, state_integral_ratio=0.0,
            link_coil_bandwidth=d.link_coil_bandwidth_y,
            link_coil_damping=d.link_coil_damping_y,
            link_velocity_crossover=d.link_velocity_crossover_y,
            stick_band=0.5 * float(p.encoder_resolution),
            link_overshoot_shrink=d.link_overshoot_shrink_y,
            link_slip_band=d.link_slip_counts_y * float(p.encoder_resolution),
            link_park_delay=d.link_park_delay_y,
            label=base.label + f", table loop {w:.0f} rad/s through the link force, "
                               f"coil loop {d.link_coil_bandwidth_y:g} rad/s")

    def with_estimators(self, velocity: str = "diff", friction: str = "fixed", *,
                        design: CascadeDesign | None = None) -> "CascadeGains":
        """The same gains with the velocity estimator and friction compensation chosen.

        Parameters
        ----------
        velocity : {"diff", "kf"}
            Filtered backward difference or the in-loop Kalman filter.
        friction : {"fixed", "observer"}
            ``KF sign(v_r)`` alone, or plus the observer's disturbance force.
        design : CascadeDesign, optional
            Source of the observer's noise intensities when these gains have none.
        """
        for name, v, allowed in (("velocity", velocity, VELOCITY_ESTIMATORS),
                                 ("friction", friction, FRICTION_COMPENSATIONS)):
            if v not in allowed:
                raise StagectlInputError(f"{name} must be one of {', '.join(allowed)}, got {v!r}")
        kw = dict(velocity_estimator=velocity, friction_compensation=friction)
        if velocity == "kf" or friction == "observer":
            d = CascadeDesign.from_model() if design is None else design
            if self.disturbance_psd == 0 and self.force_psd == 0:
                kw.update(disturbance_psd=d.disturbance_psd, force_psd=d.force_psd)
            kw["label"] = self.label + f", velocity {velocity}, friction {friction}"
        return dataclasses.replace(self, **kw)

    @classmethod
    def _paper(cls, p, axis, table, label, design):
        d = p.design if design is None else design
        Ka, KF, Kv, Kp = table[check_axis(axis)]
        # Units assumed for the printed numbers (the paper gives none): Ka in V/(m/s^2)
        # and KF in V (with Ki = 0.1 A/V, X's Ka = 0.5 is eq 27 for Mr + M3 = 4.3 kg);
        # Kp in V/mm; Kv in V/(mm/s) with Kv0 = Kv1 = 0.1 (not printed).  The integral
        # gain is not printed either: the design rule's ratio is used.
        Kp_si = Kp * 1e3
        w = math.sqrt(Kp_si / Ka) if Ka > 0 else 0.0
        return cls(Ka=Ka, KF=KF, Kv=Kv * 1e3, Kv0=0.1, Kv1=0.1, Kp=Kp_si,
                   KI=Kp_si * d.integral_ratio * w, label=label,
                   **cls._hardware(p, d.Ki, d.velocity_filter_for(axis), axis))

    @classmethod
    def paper_sim(cls, p: VcmStageParams, axis: str, design: CascadeDesign | None = None):
        """The paper's simulation gains (section 3): X Ka=0.5, KF=5, Kv=2, Kp=21;
        Y 0.6, 9, 3, 15 (units assumed, see the source).

        Parameters
        ----------
        p : VcmStageParams
            Stage parameters (plant, drive, loop rates, ``[control]`` design group).
        axis : {"x", "y"}
            Which axis.
        design : CascadeDesign, optional
            Design choices (settling time, band, damping, integral ratio, ``Ki``); None:
            ``p.design``, the ``[control]`` group of the file ``p`` came from.
        """
        return cls._paper(p, axis, {"x": (0.5, 5.0, 2.0, 21.0), "y": (0.6, 9.0, 3.0, 15.0)},
                          "paper simulation gains (Wang et al. 2014, section 3)", design)

    @classmethod
    def paper_exp(cls, p: VcmStageParams, axis: str, design: CascadeDesign | None = None):
        """The paper's experimental gains (section 4): X 0.6, 7, 5, 16; Y 0.8, 8, 5, 12.

        Parameters
        ----------
        p : VcmStageParams
            Stage parameters (plant, drive, loop rates, ``[control]`` design group).
        axis : {"x", "y"}
            Which axis.
        design : CascadeDesign, optional
            Design choices (settling time, band, damping, integral ratio, ``Ki``); None:
            ``p.design``, the ``[control]`` group of the file ``p`` came from.
        """
        return cls._paper(p, axis, {"x": (0.6, 7.0, 5.0, 16.0), "y": (0.8, 8.0, 5.0, 12.0)},
                          "paper experiment gains (Wang et al. 2014, section 4)", design)

    @classmethod
    def from_file(cls, path: str | Path, p: VcmStageParams, axis: str = "x") -> "CascadeGains":
        """Gains from a TOML file of ``value``/``unit``/``source`` entries ``Ka`` [V/(m/s^2)],
        ``KF`` [V], ``Kv`` [V*s/m], ``Kp`` [V/m], optional ``Kv0``, ``Kv1`` [1], ``KI``
        [V/(m*s)], ``Ki`` [A/V], ``velocity_filter`` [s]; the current loop, rates and
        limits come from the plant parameters ``p``.  Any other entry is refused
        (:class:`~stagectl.errors.ModelFileError` naming the file, the key and the closest
        known key).

        Parameters
        ----------
        path : str or Path
            The gain file (TOML, entries with value, unit and source).
        p : VcmStageParams
            Stage parameters (plant, drive, loop rates, ``[control]`` design group).
        axis : {"x", "y"}
            Which axis.
        """
        model = read_model_file(path)
        g = build(_GainFile, model)
        model.check_no_unknown_keys()       # a misspelt optional gain is not left at its default
        return cls(Ka=g.Ka, KF=g.KF, Kv=g.Kv, Kv0=g.Kv0, Kv1=g.Kv1, Kp=g.Kp, KI=g.KI,
                   label=f"gains from {path}", **cls._hardware(p, g.Ki, g.velocity_filter, axis))

    def with_coil_position_term(self, p: VcmStageParams, axis: str) -> "CascadeGains":
        """The same gains with the Y coil-position term ``Kpc`` at its design value,
        ``coil_stiffness(p, axis, C) / g`` with the damping ``C`` these gains stand for
        (an option, off by default: see the module docstring).

        Parameters
        ----------
        p : VcmStageParams
            Stage parameters (plant, drive, loop rates, ``[control]`` design group).
        axis : {"x", "y"}
            Which axis.
        """
        g = self.Ki * p.KF
        return dataclasses.replace(self, Kpc=coil_stiffness(p, axis, self.Kv * self.Kv0 * g) / g)

    def without_compensation(self) -> "CascadeGains":
        """The same loops with no force compensation (Ka = KF = 0, Kv1 = 0): a PID-only
        position loop (P on the error, I, D from the measured velocity)."""
        return dataclasses.replace(self, Ka=0.0, KF=0.0, Kv1=0.0, label=self.label + ", PID only")

    def equivalent(self, p: VcmStageParams) -> dict[str, float]:
        """Forces the gains stand for: mass [kg], friction [N], damping [N*s/m],
        stiffness [N/m], through ``g = Ki KF`` (rules 27-30 solved for M, Fc, C, K).

        Parameters
        ----------
        p : VcmStageParams
            Stage parameters (plant, drive, loop rates, ``[control]`` design group).
        """
        g = self.Ki * p.KF
        return {"M_kg": self.Ka * g, "Fc_N": self.KF * g, "C_Nspm": self.Kv * self.Kv0 * g,
                "K_Npm": self.Kp * g, "KI_Npms": self.KI * g}

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def __repr__(self) -> str:
        text = (f"CascadeGains({self.label!r}: Ka={n(self.Ka)} V/(m/s^2), KF={n(self.KF)} V, "
                f"Kv={n(self.Kv)} V*s/m, Kv0={n(self.Kv0)}, Kv1={n(self.Kv1)}, "
                f"Kp={n(self.Kp)} V/m, KI={n(self.KI)} V/(m*s)")
        if self.Kpc:
            text += f", Kpc={n(self.Kpc)} V/m"
        return (text + f"; Ki={n(self.Ki)} A/V, current PI Kcp={n(self.Kcp)} V/A, "
                f"Kci={n(self.Kci)} V/(A*s); {q(self.position_rate, 'Hz')} / "
                f"{q(self.current_rate, 'Hz')}, velocity from {self.velocity_feedback!r})")


@dataclass(frozen=True)
class _GainFile:
    Ka: float = param("V/(m/s^2)", check="nonnegative")
    KF: float = param("V", check="nonnegative")
    Kv: float = param("V*s/m", check="nonnegative")
    Kp: float = param("V/m", check="nonnegative")
    Kv0: float = param("1", check="nonnegative", default=1.0)
    Kv1: float = param("1", check="nonnegative", default=1.0)
    KI: float = param("V/(m*s)", check="nonnegative", default=0.0)
    Ki: float = param("A/V", default=0.1)
    velocity_filter: float = param("s", check="nonnegative", default=2e-4)


def resolve_gains(spec: str, p: VcmStageParams, axis: str,
                  design: CascadeDesign | None = None) -> CascadeGains:
    """``paper-sim``, ``paper-exp``, ``design-rule`` or a path to a gain TOML file.

    ``design`` is the ``[control]`` group to design with; None: ``p.design``, the
    group of the file ``p`` came from.

    Parameters
    ----------
    spec : str
        ``"paper-sim"``, ``"paper-exp"``, ``"design-rule"`` or a gain file.
    p : VcmStageParams
        Stage parameters (plant, drive, loop rates, ``[control]`` design group).
    axis : {"x", "y"}
        Which axis.
    design : CascadeDesign, optional
        Design choices (settling time, band, damping, integral ratio, ``Ki``); None: ``p.design``, the ``[control]`` group of the file ``p`` came from.
    """
    if spec == "paper-sim":
        return CascadeGains.paper_sim(p, axis, design)
    if spec == "paper-exp":
        return CascadeGains.paper_exp(p, axis, design)
    if spec == "design-rule":
        return CascadeGains.design_rule(p, axis, design)
    if not Path(spec).is_file():
        raise StagectlInputError(f"--gains: '{spec}' is neither one of {', '.join(GAIN_SETS)} "
                                 "nor an existing file")
    if is_gains_file(spec):            # written by stagectl tune: says its stage and controller
        return cascade_gains(read_gains_file(spec, stage=f"vcm-{axis}", controller="cascade"))
    return CascadeGains.from_file(spec, p, axis)


def cascade_gains(gf: GainsFile):
    """The :class:`~stagectl.stages.vcm_xy.gains.CascadeGains` of a cascade gains file.

    Parameters
    ----------
    gf : GainsFile
        A file read by :func:`stagectl.tuning.gains_file.read_gains_file`.

    Raises
    ------
    StagectlInputError
        ``gf`` holds another controller structure.
    """
    if gf.controller != "cascade":
        raise StagectlInputError(f"{gf.path}: a {gf.controller} gains file, not a cascade one")
    return CascadeGains(**gf.gains, label=f"gains from {gf.path or 'gains file'}")


def _cascade_unit(key: str, text) -> str:
    """Unit of a cascade gains-file entry: the link loop's break-away ramp is relative
    to its learnt break-away level [1/s], the cascade's a force rate [N/s]."""
    if key == "breakaway_rate" and text.get("position_loop") == "link":
        return "1/s"
    return CASCADE_UNITS[key]


#: the cascade's gains-file format, registered as ``"cascade"``
CASCADE_FORMAT = GainsFormat(CASCADE_UNITS, optional=CASCADE_OPTIONAL, text=CASCADE_TEXT,
                             text_defaults={"velocity_feedback": "encoder"}, build=cascade_gains,
                             unit_of=_cascade_unit)
register_gains_format("cascade", CASCADE_FORMAT)
