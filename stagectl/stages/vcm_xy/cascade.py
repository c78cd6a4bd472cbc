r"""Cascaded current / velocity / position control with force compensation
(Wang et al. 2014, section 3, Figs 4-11, eqs 20-30).

The controller turns every force acting on the coil and the table into a control
voltage :math:`U_c` added at the input of the current loop:

.. math::
    U_c = \underbrace{K_a a_r}_{\text{inertia, eq 21}}
        + \underbrace{K_F\,\mathrm{sign}(v_r)}_{\text{friction, eq 22}}
        + \underbrace{K_v (K_{v1} v_r - K_{v0} v_2)}_{\text{damping, eq 24}}
        + \underbrace{K_p (x_r - x_2)}_{\text{spring, eq 26}}
        + K_I \int (x_r - x_2)\,dt

    i_r = K_i U_c \;\; (\text{eq 23, clamped to } \pm I_{max}), \qquad
    u_{cmd} = G_c(s)\,(i_r - i) \;\; (\text{current PI, Fig 7}), \qquad
    U = \frac{K_s}{T_s s + 1} u_{cmd} \;\; (\text{PWM driver, eq 20})

``(x_r, v_r, a_r)`` is the reference motion profile (a
:class:`~stagectl.trajectories.Trajectory`); ``x_2`` is the table position from
the encoder and ``v_2`` its filtered backward difference.  The current loop runs
every tick at ``current_rate``; the position/velocity part every
``current_rate / position_rate`` ticks.  Both PI loops call
:func:`stagectl.control.pid.pid_step`, in Python (:meth:`CascadeController.step`)
and in the compiled simulation (:meth:`CascadeController.compile`) alike.

Interpretation of the design rules (27)-(30)
---------------------------------------------
Eq 23 reads :math:`U = I/K_i = F/(K_i K_f)` in the paper's notation; the rules
(27)-(30) all divide a force by :math:`K_i K_f`, so each compensator gain is
"the force it must produce, per newton, times the volts per newton of the drive".
With :math:`i_r = K_i U_c` the force per control volt is :math:`g = K_i K_F`
[N/V] and the gains become (this module's reading, in SI):

- (27) :math:`K_a = M/g` with :math:`M` the mass the motor accelerates as one
  rigid body below the first resonance: ``Mr + M3`` (X) and ``Mr + M1 + M2`` (Y);
- (28) :math:`K_F = F_c/g` with :math:`F_c` the total Coulomb friction (coil and
  table shares together);
- (29) :math:`K_v K_{v0} = C/g` with :math:`C` the servo's *equivalent damping* and
  (30) :math:`K_p = K/g` with :math:`K` its *equivalent stiffness*: the paper says
  the spring compensator sets "the response stiffness of the servomechanism" and
  the damping compensator its damping.  Taking the physical K1 = 2.6e7 N/m would
  put the position loop on the 1.5 kHz coil-table resonance, so K and C are the
  closed-loop stiffness and damping of the rigid body, chosen from the step
  specification (below);
- the velocity reference gain :math:`K_{v1}` also carries the viscous friction
  :math:`\mu v_r` of eq 5: :math:`K_v K_{v1} = (C + \mu)/g` (eq 25's
  :math:`K_{v0} = K_{v1}` is the case :math:`\mu = 0`);
- the integral of the following error: :math:`K_I = K \omega_I` (a PI zero at
  :math:`\omega_I`, a fraction of the loop frequency).

The loop frequency is derived from the specification: a critically damped
(:math:`\zeta = 1`) rigid-body loop has the step error
:math:`e(t)/H = (1 + \omega t)e^{-\omega t}`; it enters the band :math:`\pm b`
at :math:`t_s` when :math:`(1 + \omega t_s) e^{-\omega t_s} = b/H`, which for
``b = 1.5 um``, ``H = 2 mm`` gives :math:`\omega t_s = 9.55`.
:func:`loop_frequency` solves it; the design settling time, damping ratio and
integral ratio are the ``[control]`` entries of the model file
(:class:`CascadeDesign`).

Beyond the printed block diagram (each a field of :class:`CascadeGains`): the
feed-forward terms use the reference ``Lm/Kcp + Tp/2`` ahead (the current loop's
lag); the reference velocity of the damping loop passes the same differencing
and filter as the measured one; the back-EMF ``U_B`` of Fig 7 is fed forward
(``KB v_r``); the friction compensator follows eq 5's Stribeck shape with a
linear zone ``vs/10`` around ``v_r = 0``; Y follows the coil's profile
(:class:`CoilProfile`, with the table's Stribeck friction in the eq-32 lead,
smoothed over :data:`~stagectl.stages.vcm_xy.coil_profile.FRICTION_SMOOTHING`) and damps
with the coil velocity, with the coil's friction share switched with the coil's
velocity ``v_r + d'``; optionally the integral of that velocity error, the coil's
position error against ``x_r + d``, gets the stiffness ``Kpc`` (Y only, below).

Observer in the loop
--------------------
Optionally (:class:`CascadeGains` fields ``velocity_estimator``,
``friction_compensation``) a stationary Kalman filter of the axis augmented with a
disturbance force (:mod:`stagectl.stages.vcm_xy.cascade_observer`) runs in the same kernel
at the position rate: its velocity can replace the filtered difference, its
disturbance estimate is added to the force compensation (``-d_hat / (Ki KF)``), so
friction, load and inertia the fixed compensators do not know are compensated
(:meth:`CascadeGains.observer_design`).

State feedback on the full-model observer (Y)
---------------------------------------------
With ``position_loop = "state"`` (:meth:`CascadeGains.state_design`) the Y axis keeps the
feed-forward above (inertia, friction, viscous, back-EMF, the coil's lead) but replaces
the spring, integral and damping compensators by state feedback on the observer of the
coil, fin, link and table (``observer_form = "full"``: table encoder and coil velocity
measured, a table and a coil disturbance force): the gains place the table's poles at
``state_bandwidth`` and damp the 67 Hz link
(:func:`~stagectl.stages.vcm_xy.cascade_observer.state_feedback_gain`), the coil's
reference is the lead ``d`` plus the deflection ``-d_t/Keq`` the estimated table force
needs, and ``-(d_t + d_c)`` is added to the motor force.  While reference and table
rest, the table is held by static friction the observer's model does not have: the
estimates are held (``stiction = "freeze"``), the link deflection is taken from the
motion of its two ends, and the state feedback's integral acts alone.  The reference
then carries four more columns (lead ``d``, table velocity, nominal coil and table
friction), and the test signals of a frequency-response measurement follow them.

The coil-position term (Y)
--------------------------
The lead ``d`` of eq 32 reaches the coil only as the velocity ``v_r + d'`` of the
damping loop and the inertia force ``m_coil d''``; whatever the coil falls behind
(coil stiction, the current loop's voltage limit) stays behind, and the table, held
by its friction until the link is deflected by ``F_f2/Keq`` (37-46 um), waits for
it.  ``Kpc`` closes that integral: ``U_c += Kpc \int (v_{ref} - v_{coil}) dt =
Kpc (x_r + d - x_{coil})`` (with the coil velocity as damping feedback; zero at
the start).  Its design value makes the coil's own loop critically damped with the
design damping ``C`` acting on the coil mass: ``Kpc g = C^2 / (4 (M_r + M_1))``,
i.e. ``Kpc = Kp M / (M_r + M_1) = 1.8 Kp`` for zeta = 1 (:func:`coil_stiffness`,
:meth:`CascadeGains.with_coil_position_term`).  It is an option, off by default
(``Kpc = 0``): it halves the error of Y moves that start from rest at full
acceleration (parabolic 10 mm / 0.25 s: 21.7 -> 14.4 um), but it makes the coil
hold the nominal link deflection ``F_f2/Keq`` firmly, so a table friction off its
nominal value leaves the table off target (Y step with half the friction: stuck
11 um off instead of settling in 154 ms; ISO 230-2 Y with the 10 % friction
spread: A ~ 11 um instead of 1-3 um).  X has no compliant link.

Examples
--------
>>> from stagectl.stages.vcm_xy.params import load_vcm
>>> p, _ = load_vcm()
>>> g = CascadeGains.design_rule(p, "x")
>>> round(g.Ka * g.Ki * p.KF, 3)          # = Mr + M3 [kg], eq 27
4.306
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from ...errors import StagectlInputError
from ...params._loader import build, param, read_model_file
from .params import CascadeDesign, VcmStageParams
from ...trajectories import Trajectory, check_stroke
from .coil_profile import FRICTION_SMOOTHING, CoilProfile
from ...control.pid import N_PARAMS, N_STATE, P_KI, P_UMAX, P_UMIN, S_I, pid_params, pid_step

__all__ = ["CascadeDesign", "CascadeGains", "CascadeController", "CoilProfile", "loop_frequency",
           "coil_stiffness", "FRICTION_SMOOTHING",
           "step_reference", "simulate_axis",
           "moving_mass", "required_voltage", "check_trajectory", "resolve_gains",
           "GAIN_SETS"]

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
#: position loop: the cascade of the paper, or state feedback on the plant-model observer (Y)
POSITION_LOOPS = ("cascade", "state")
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
    if axis == "x":
        return p.Mr + p.M3
    if axis == "y":
        return p.Mr + p.M1 + p.M2
    raise StagectlInputError(f"axis must be 'x' or 'y', got '{axis}'")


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
        velocity sources; 0 (X, or the behaviour before) leaves it out.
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
    observer_form : {"kinematic", "model", "full"}
        Observer model: rigid body, or (Y) coil/fin and table with the link, or (Y)
        coil, fin and table apart (:mod:`stagectl.stages.vcm_xy.cascade_observer`).
    force_psd : float
        Observer: intensity of the white force noise with the motor force [N^2*s].
    disturbance_psd : float
        Observer: intensity of the disturbance force's rate [N^2/s].
    coil_velocity_var : float
        Observer (Y plant-model form): variance of the coil velocity measurement [(m/s)^2].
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
        Break-away force ramp of ``stiction = "breakaway"`` [N/s].
    stick_velocity : float
        Stick/slip logic: speed below which reference and table count as at rest [m/s].
    stick_band : float
        Stick/slip logic: position error beyond which a stuck table is pushed [m].
    position_loop : {"cascade", "state"}
        ``"cascade"``: the spring, integral and damping compensators of eqs 24-26;
        ``"state"`` (Y): state feedback on the plant-model observer's coil, link and
        table states with the disturbance forces rejected through the link
        (:func:`stagectl.stages.vcm_xy.cascade_observer.state_feedback_gain`).
    state_bandwidth : float
        ``position_loop = "state"``: the table's closed-loop poles (three at this
        frequency, with the integral) [rad/s].
    state_link_damping : float
        ``position_loop = "state"``: damping ratio of the closed-loop link mode [1].
    state_integral_ratio : float
        ``position_loop = "state"``: the integrator's pole as a fraction of
        ``state_bandwidth`` [1].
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
    disturbance_model: str = "force"
    stiction: str = "none"
    breakaway_rate: float = 0.0
    stick_velocity: float = 2e-4
    stick_band: float = 0.5e-6
    position_loop: str = "cascade"
    state_bandwidth: float = 0.0
    state_link_damping: float = 0.7
    state_integral_ratio: float = 0.3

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
                              ("observer_form", ("kinematic", "model", "full")),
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
        try:
            Ka, KF, Kv, Kp = table[axis]
        except KeyError:
            raise StagectlInputError(f"axis must be 'x' or 'y', got '{axis}'") from None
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
        limits come from the plant parameters ``p``.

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
        from ..._repr import format_number as n, format_quantity as q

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
    from ...tuning.gains_file import is_gains_file, read_gains_file

    if is_gains_file(spec):            # written by stagectl tune: says its stage and controller
        return read_gains_file(spec, stage=f"vcm-{axis}", controller="cascade").cascade_gains()
    return CascadeGains.from_file(spec, p, axis)


def step_reference(initial: float, target: float, *, axis: str = "x", duration: float = 0.25,
                   design: CascadeDesign | None = None, gains: CascadeGains | None = None,
                   params: VcmStageParams | None = None):
    """The motion profile of a step command: a jerk-limited move
    (:meth:`~stagectl.trajectories.SCurveMove.with_duration`) lasting the design
    settling time, then rest until ``duration`` [s].

    The inertia, friction and damping compensators need ``(x_r, v_r, a_r)``; an ideal
    step has none, so its compensation would be idle and friction would be left to the
    integrator.  With the profile the table settles when the move ends if the
    compensated loop keeps the following error inside the band.

    ``gains`` with ``profile_voltage > 0`` (and ``params``, the plant the profile is
    computed for) give the minimum-time move under that voltage; with
    ``move_time > 0`` the S-curve lasts ``move_time``.

    Parameters
    ----------
    initial, target : float
        Start and end of the step [m].
    axis : str
        Axis name of the trajectory.
    duration : float
        Total length: the move, then rest [s].
    design : CascadeDesign, optional
        Supplies the move's duration (``settling_time``); None: ``params.design`` when
        ``params`` is given, else the bundled model file's ``[control]`` group.
    gains : CascadeGains, optional
        Tuned gains whose ``profile_voltage`` / ``move_time`` choose the profile.
    params : VcmStageParams, optional
        The plant a voltage-limited profile is computed for.
    """
    from ...trajectories import Dwell, MoveSequence, SCurveMove

    d = design if design is not None else (params.design if params is not None
                                           else CascadeDesign.from_model())
    if gains is not None and gains.profile_voltage > 0:
        if params is None:
            raise StagectlInputError("step_reference: a voltage-limited profile needs params")
        from .tuning.profiles import voltage_limited_step

        return voltage_limited_step(params, axis, initial, target, gains.profile_voltage,
                                    duration=duration)
    if gains is not None and gains.move_time > 0:
        d = dataclasses.replace(d, settling_time=gains.move_time)
    move = SCurveMove.with_duration(initial, target, d.settling_time, axis=axis)
    rest = duration - move.duration
    return MoveSequence([move, Dwell(target, rest, axis=axis)]) if rest > 0 else move


def required_voltage(traj: Trajectory, p: VcmStageParams, axis: str, *, dt: float = 1e-4
                     ) -> float:
    """Largest coil voltage the rigid-body model needs to follow ``traj`` [V]:
    :math:`U = R_m i + L_m \\dot i + K_B v`, :math:`K_F i = M a + F_c\\,\\mathrm{sign}(v) + \\mu v`
    (eqs 1, 2 and 5 with the coil and table as one body)."""
    s = traj.sample(dt)
    j = traj.axes.index(axis) if axis in traj.axes else 0
    v, a = s.vel[j], s.acc[j]
    # Coulomb friction through the same linear zone |v| < vs as the compensator
    i = (moving_mass(p, axis) * a + p.Fc * np.clip(v / p.vs, -1, 1) + p.mu * v) / p.KF
    di = np.gradient(i, dt) if len(i) > 1 else np.zeros_like(i)
    return float(np.max(np.abs(p.Rm * i + p.Lm * di + p.KB * v)))


def check_trajectory(traj: Trajectory, p: VcmStageParams, axis: str, *, margin: float = 0.9
                     ) -> None:
    """Raise :class:`StagectlInputError` if ``traj`` leaves the stroke or needs more
    than ``margin`` of the supply voltage on ``axis`` (see :func:`required_voltage`)."""
    check_stroke(traj, p.stroke)
    U = required_voltage(traj, p, axis)
    if U > margin * p.U_max:
        raise StagectlInputError(
            f"trajectory needs {U:.1f} V on axis {axis}, beyond {margin:.0%} of the "
            f"{p.U_max:g} V supply: slow it down or shorten it")


# ---- compiled kernel ------------------------------------------------------------------
# params layout: [0:11] position PI, [11:22] current PI, then the scalars below
_P_POS, _P_CUR = 0, N_PARAMS
(_P_KA, _P_KF, _P_KV, _P_KV0, _P_KV1, _P_KIC, _P_IMAX, _P_NDIV, _P_TP,
 _P_TFV, _P_VSRC, _P_VLIN, _P_KBFF, _P_VS, _P_FSTR, _P_KPC) = range(2 * N_PARAMS, 2 * N_PARAMS + 16)
# the in-loop observer (stagectl.stages.vcm_xy.cascade_observer): flags and scalars, then
# its matrices F (NO x NO), G (NO), K (NO x 2), H (2 x NO), zero-padded to NO states
NO = 8
(_P_OON, _P_ON, _P_ONM, _P_OIX, _P_OIV, _P_OID, _P_OVEL, _P_OFRIC, _P_OKF, _P_OG,
 _P_OBRK, _P_OVST, _P_OEDB, _P_OSHR, _P_OFS) = range(2 * N_PARAMS + 16, 2 * N_PARAMS + 31)
_P_OF = 2 * N_PARAMS + 31
_P_OGV = _P_OF + NO * NO
_P_OGT = _P_OGV + NO
_P_OK = _P_OGT + NO
_P_OH = _P_OK + 2 * NO
# state feedback on the plant-model observer (Y, ``position_loop = "state"``): flag, number
# of reference columns before the test signals, integral gain, link stiffness, stick
# speed, then the gain row over the observer states (zero-padded to NO)
(_P_SFON, _P_NREF, _P_SFKI, _P_SFKEQ, _P_SFST, _P_SFRATE, _P_SFFC, _P_SFFT,
 _P_SFMU) = range(_P_OH + 2 * NO, _P_OH + 2 * NO + 9)
_P_SFK = _P_OH + 2 * NO + 9
_P_SFR = _P_SFK + NO
_NP = _P_SFR + NO
# state layout: [0:6] position PI, [6:12] current PI, then
_S_POS, _S_CUR = 0, N_STATE
(_S_XPREV, _S_VF, _S_IREF, _S_FIRST, _S_UC, _S_XRPREV, _S_VRF,
 _S_VLEAD, _S_CERR, _S_IACC, _S_NACC, _S_UFPREV, _S_DHAT, _S_STUCK, _S_DFROZ,
 _S_BRK, _S_SPREV) = range(2 * N_STATE, 2 * N_STATE + 17)
_S_XHAT = 2 * N_STATE + 17
# state feedback: integral of the table position error, stuck flag, held disturbances
(_S_SFI, _S_SFSTK, _S_SFDT, _S_SFDC, _S_FCPREV, _S_FTPREV, _S_SFQ,
 _S_SFX) = range(_S_XHAT + NO, _S_XHAT + NO + 8)
_NS = _S_XHAT + NO + 8

SIGNALS = ["i_ref", "U_c", "x_ref", "v_est", "d_hat"]


@njit(cache=True)
def _observer_update(y, state, params):
    """One step of the stationary observer at the outer rate; returns
    ``(d_hat, v_hat, f_hat)``.

    The known force over the last period is the force constant times the mean
    measured coil current, minus the force of the fixed friction compensation
    ``KF sign`` (the nominal friction it stands for): the observer's disturbance
    states are the force the fixed compensation leaves over.  A friction-scale state
    (index ``_P_OFS``, if any) acts as ``f_hat * s`` with ``s`` the compensator's
    friction shape of the last period: its column of ``F`` and its gain row are
    scaled by ``s`` and ``|s|`` (the gain is designed for ``|s| = 1``), so it learns
    only while the reference moves and holds its value at rest.
    """
    n = int(params[_P_ON])
    nm = int(params[_P_ONM])
    xh = state[_S_XHAT:_S_XHAT + n]
    z0 = y[0]
    z1 = y[3]
    if state[_S_FIRST] != 0.0 or state[_S_NACC] == 0.0:
        for i in range(n):
            xh[i] = 0.0
        xh[int(params[_P_OIX])] = z0
    else:
        i_mean = state[_S_IACC] / state[_S_NACC]
        # the motor force and the coil's share of the nominal friction act on the coil,
        # the table's share on the table (the same body in the rigid model)
        ff = params[_P_OG] * state[_S_UFPREV]
        fk = params[_P_OKF] * i_mean - params[_P_OSHR] * ff
        ft = -(1.0 - params[_P_OSHR]) * ff
        if params[_P_SFON] != 0.0:
            # the state feedback's observer: the nominal coil and table friction as applied
            fk = params[_P_OKF] * i_mean - state[_S_FCPREV]
            ft = -state[_S_FTPREV]
        js = int(params[_P_OFS])
        sp = state[_S_SPREV]
        xn = np.empty(n)
        for i in range(n):
            acc = params[_P_OGV + i] * fk + params[_P_OGT + i] * ft
            for j in range(n):
                fij = params[_P_OF + i * NO + j]
                if j == js and i != js:
                    fij *= sp
                acc += fij * xh[j]
            xn[i] = acc
        e0 = z0
        e1 = z1
        for j in range(n):
            e0 -= params[_P_OH + j] * xn[j]
            e1 -= params[_P_OH + NO + j] * xn[j]
        for i in range(n):
            w = min(abs(sp), 1.0) if i == js else 1.0
            xh[i] = xn[i] + w * params[_P_OK + 2 * i] * e0
            if nm > 1:
                xh[i] += w * params[_P_OK + 2 * i + 1] * e1
    state[_S_IACC] = 0.0
    state[_S_NACC] = 0.0
    dhat = 0.0
    fhat = 0.0
    js = int(params[_P_OFS])
    for i in range(int(params[_P_OID]), n):
        if i == js:
            fhat = xh[i]
        else:
            dhat += xh[i]                                  # the disturbance forces, summed
    state[_S_DHAT] = dhat
    return dhat, xh[int(params[_P_OIV])], fhat


@njit(cache=True)
def _breakaway(state, params, dcomp, vhat, vr, err, Tp):
    """Stick/slip logic on top of the observer's compensation (Karnopp-type).

    While the reference and the estimated velocity are both below ``v_stick`` the
    table counts as stuck: friction is set-valued there, and the observer, seeing no
    motion, would attribute every applied force to the disturbance and wind its
    estimate up in the direction of the force.  So the compensation is frozen at
    its value when the stick began, and (with a ``rate`` > 0) while the position
    error is beyond ``e_db`` a break-away force ramps at ``rate`` [N/s] in the
    direction of the error.  When the table moves again the observer's disturbance state is set to
    the force then applied (frozen compensation plus ramp) and takes over.
    Returns the compensation voltage.
    """
    g = params[_P_OG]
    vst = params[_P_OVST]
    stuck = abs(vhat) < vst and abs(vr) < vst
    if stuck:
        if state[_S_STUCK] == 0.0:
            state[_S_STUCK] = 1.0
            state[_S_DFROZ] = dcomp
            state[_S_BRK] = 0.0
        if abs(err) > params[_P_OEDB] and params[_P_OBRK] > 0.0:
            state[_S_BRK] += math.copysign(params[_P_OBRK] * Tp / g, err)
        return state[_S_DFROZ] + state[_S_BRK]
    if state[_S_STUCK] != 0.0:
        state[_S_STUCK] = 0.0
        held = state[_S_DFROZ] + state[_S_BRK]
        # the held force goes to the disturbance states, shared out as the observer had it
        dsum = -held * g / params[_P_OFRIC] if params[_P_OFRIC] > 0.0 else 0.0
        n = int(params[_P_ON])
        nd = n - int(params[_P_OID])
        for i in range(int(params[_P_OID]), n):
            state[_S_XHAT + i] = dsum / nd
        state[_S_DHAT] = dsum
        state[_S_BRK] = 0.0
        return held
    return dcomp


@njit(cache=True)
def _state_feedback(state, params, ref, x, vc, Tp):
    """Force of the state feedback on the plant-model observer (Y), as a voltage, and
    the disturbance compensation voltage it goes with; returns ``(u_sf, dcomp)``.

    The observer states ``[x_t, v_t, q, v_c, d_t, d_c]`` are compared with their
    references ``[x_r, v_r, d - d_t/Keq, v_r + d']`` (reference columns 0, 6, 5 and 1:
    the table's profile, the coil's lead ``d`` of :class:`CoilProfile` and its
    velocity): the link deflection the table's estimated extra force ``d_t`` needs is
    added to the lead, and ``-(d_t + d_c)`` to the motor force (the disturbance
    rejection of a state-feedback servo, the unmatched table force through the link).
    An integral of the measured table position error removes what is left.

    Stick/slip logic (Karnopp-type): while the reference and the estimated table
    velocity are below the stick speed, the table is held by static friction, which
    takes whatever force the link applies; the observer would put that force into
    ``d_t`` and the compensation would follow it (an integrator against stiction: the
    table hunts).  So the disturbance estimates are held at their values at stick,
    and written back into the observer when the table moves again.
    """
    n = int(params[_P_ON])
    xh = state[_S_XHAT:_S_XHAT + n]
    keq = params[_P_SFKEQ]
    vst = params[_P_SFST]
    it, ic, iv, iq = -1, -1, -1, -1
    for i in range(n):
        r = params[_P_SFR + i]
        if r == 5.0:
            it = i
        elif r == 6.0:
            ic = i
        elif r == 2.0:
            iv = i
        elif r == 3.0:
            iq = i
    dt_h = xh[it] if it >= 0 else 0.0
    dc_h = xh[ic] if ic >= 0 else 0.0
    if vst > 0.0:
        resting = abs(ref[6]) < vst
        if resting and (state[_S_SFSTK] != 0.0 or abs(xh[iv]) < vst):
            if state[_S_SFSTK] == 0.0:
                state[_S_SFSTK] = 1.0
                state[_S_SFDT] = dt_h
                state[_S_SFDC] = dc_h
                state[_S_SFQ] = xh[iq]
                state[_S_SFX] = x
            # the link deflection from the motion of its two ends (the coil's measured
            # velocity, the table's encoder): the observer's model has no static friction
            state[_S_SFQ] += Tp * vc
            xh[iq] = state[_S_SFQ] - (x - state[_S_SFX])
            xh[iv] = 0.0
            err = ref[0] - x
            if abs(err) > params[_P_OEDB]:
                # break-away: while the table sticks off target, the held table force
                # ramps so that the link is loaded towards the target; held while it slides
                state[_S_SFDT] -= math.copysign(params[_P_SFRATE] * Tp, err)
            dt_h, dc_h = state[_S_SFDT], state[_S_SFDC]
            if it >= 0:
                xh[it] = dt_h
            if ic >= 0:
                xh[ic] = dc_h
        elif state[_S_SFSTK] != 0.0:
            state[_S_SFSTK] = 0.0
    for i in range(n):
        if params[_P_SFR + i] == 7.0:
            # friction level: the nominal friction of table and coil, times its regressor
            fn = params[_P_SFFT] + params[_P_SFFC]
            dt_h -= xh[i] * state[_S_SPREV] * params[_P_SFFT] / fn
            dc_h -= xh[i] * state[_S_SPREV] * params[_P_SFFC] / fn
    force = -params[_P_SFKI] * state[_S_SFI]
    for i in range(n):
        r = params[_P_SFR + i]
        if r == 1.0:
            e = xh[i] - ref[0]
        elif r == 2.0:
            e = xh[i] - ref[6]
        elif r == 3.0:
            e = xh[i] - (ref[5] - dt_h / keq)
        elif r == 4.0:
            e = xh[i] - ref[1]
        else:
            e = 0.0
        force -= params[_P_SFK + i] * e
    state[_S_SFI] += Tp * (x - ref[0])
    g = params[_P_OG]
    return force / g, -params[_P_OFRIC] * (dt_h + dc_h) / g


# not cached: it compiles in pid_step (control/pid.py), and numba keys a cached kernel on
# its own source file only, so an edit there would leave a stale copy here
@njit
def _cascade_kernel(k, t, y, ref, state, params, u):
    """One tick: outer loops every NDIV ticks, current loop every tick.

    ``y = [pos_table, i_coil, vel_table, vel_coil]``,
    ``ref = [x_r(t), v_r(t), a_r(t + lead), v_r(t + lead), a_f(t + lead)]`` (``a_f``:
    the friction part of the acceleration column, for the observer), optionally followed
    by test signals added to the position feedback of the position PI, the velocity
    feedback of the damping term and the current feedback of the current PI
    (columns 5-7, for a frequency-response measurement); writes
    ``u = [u_cmd, i_ref, U_c, x_ref, v_est, d_hat]``.

    With the in-loop observer on (:mod:`stagectl.stages.vcm_xy.cascade_observer`), its
    velocity estimate replaces the filtered difference in the damping loop and/or
    its disturbance-force estimate is added to the force compensation.

    The reference velocity of the damping feedback goes through the same
    differencing and filter as the measured one, so that their difference holds the
    tracking error only; the feed-forward terms (inertia, friction, viscous part
    of eq 24) use the reference ``lead`` seconds ahead, the lag of the current loop.
    With the coil velocity as damping feedback the integral of its error, the
    coil's position error, gets the stiffness ``Kpc`` (frozen with the position
    integral at the current limit).
    """
    ndiv = int(params[_P_NDIV])
    if k % ndiv == 0:
        x = y[0]
        Tp = params[_P_TP]
        xr, vr, ar, vlead = ref[0], ref[1], ref[2], ref[3]
        if state[_S_FIRST] != 0.0:
            state[_S_XPREV] = x
            state[_S_XRPREV] = xr
            state[_S_FIRST] = 0.0
        raw = (x - state[_S_XPREV]) / Tp                   # backward difference
        raw_r = (xr - state[_S_XRPREV]) / Tp
        if params[_P_VSRC] == 1.0:
            raw = y[2]                                     # table velocity sensor
            raw_r = vr
        elif params[_P_VSRC] == 2.0:
            raw = y[3]                                     # coil velocity sensor
            raw_r = vr
        tf = params[_P_TFV]
        state[_S_VF] = (tf * state[_S_VF] + Tp * raw) / (tf + Tp)
        state[_S_VRF] = (tf * state[_S_VRF] + Tp * raw_r) / (tf + Tp)
        state[_S_XPREV] = x
        state[_S_XRPREV] = xr
        v2 = state[_S_VF]
        vrf = state[_S_VRF]
        dcomp = 0.0
        dhat, vhat, fhat = 0.0, 0.0, 0.0
        if params[_P_OON] != 0.0:
            dhat, vhat, fhat = _observer_update(y, state, params)
            if params[_P_OVEL] != 0.0:
                v2 = vhat                                  # Kalman velocity instead of the difference
                vrf = vr
        cerr_before = state[_S_CERR]
        if params[_P_VSRC] == 2.0:
            state[_S_CERR] += Tp * (raw_r - raw)          # coil position error x_r + d - x_coil
        # sign(v_r) of eq 22, with a linear zone |v_r| < v_lin so that the
        # compensation fades out as the reference comes to rest
        vlin = params[_P_VLIN]
        if vlin > 0.0:
            sgn = min(max(vlead / vlin, -1.0), 1.0)
        else:
            sgn = 0.0
            if vlead > 0.0:
                sgn = 1.0
            elif vlead < 0.0:
                sgn = -1.0
        # optional Stribeck shape of eq 5: Fc + (Fst - Fc) exp(-(v/vs)^2), relative to Fc
        vsb = params[_P_VS]
        if vsb > 0.0:
            r = vlead / vsb
            sgn *= 1.0 + (params[_P_FSTR] - 1.0) * math.exp(-r * r)
        if params[_P_OON] != 0.0:
            # estimated force (load, and the friction scale times the shape), as a voltage
            dcomp = -params[_P_OFRIC] * (dhat + fhat * sgn) / params[_P_OG]
            if params[_P_OVST] > 0.0:
                dcomp = _breakaway(state, params, dcomp, vhat, vr, xr - x, Tp)
            state[_S_DHAT] = dhat + fhat * sgn
        state[_S_SPREV] = sgn
        pos = params[_P_POS:_P_POS + N_PARAMS]
        spos = state[_S_POS:_S_POS + N_STATE]
        i_before = spos[S_I]
        # optional test signals (frequency-response measurement): reference columns
        # 4 and 5 are added to the position and velocity feedback of their own loop
        ninj = ref.shape[0]
        nref = int(params[_P_NREF]) if params[_P_NREF] > 0.0 else 5
        x_pi = x + ref[nref] if ninj > nref else x
        v2_fb = v2 + ref[nref + 1] if ninj > nref + 1 else v2
        u_p = pid_step(pos, spos, xr, x_pi)                # spring + integral, eq 26
        sfi_before = state[_S_SFI]
        if params[_P_SFON] != 0.0:
            # state feedback on the plant-model observer replaces spring, integral and damping
            fn = params[_P_SFFC] + params[_P_SFFT]
            if fn > 0.0:
                # the friction-level state's regressor: the nominal friction, viscous included
                state[_S_SPREV] = (ref[7] + ref[8] + params[_P_SFMU] * ref[6]) / fn
            u_p, dcomp = _state_feedback(state, params, ref, x_pi, y[3], Tp)
            v2_fb = vrf
        kv, kv0, kv1 = params[_P_KV], params[_P_KV0], params[_P_KV1]
        uc = (params[_P_KA] * ar + params[_P_KF] * sgn       # eqs 21, 22
              + kv * kv0 * (vrf - v2_fb) + kv * (kv1 - kv0) * vlead   # eq 24, split
              + params[_P_KPC] * state[_S_CERR]
              + dcomp
              + u_p)
        iref = params[_P_KIC] * uc                          # eq 23
        imax = params[_P_IMAX]
        if iref > imax or iref < -imax:
            # anti-windup of the position integral: no integration into the limit
            if (iref > imax and xr - x > 0.0) or (iref < -imax and xr - x < 0.0):
                spos[S_I] = i_before
                state[_S_CERR] = cerr_before
                state[_S_SFI] = sfi_before
            iref = min(max(iref, -imax), imax)
        state[_S_IREF] = iref
        state[_S_UC] = uc
        state[_S_VLEAD] = vlead
        # the fixed friction compensation applied (eq 22 and the coil profile's friction terms)
        state[_S_UFPREV] = params[_P_KF] * sgn + params[_P_KA] * ref[4]
        if params[_P_SFON] != 0.0:
            state[_S_FCPREV] = ref[7]
            state[_S_FTPREV] = ref[8]

    state[_S_IACC] += y[1]                                 # mean coil current over the period
    state[_S_NACC] += 1.0
    cur = params[_P_CUR:_P_CUR + N_PARAMS]
    scur = state[_S_CUR:_S_CUR + N_STATE]
    nref = int(params[_P_NREF]) if params[_P_NREF] > 0.0 else 5
    i_fb = y[1] + ref[nref + 2] if ref.shape[0] > nref + 2 else y[1]   # test signal
    u[0] = (pid_step(cur, scur, state[_S_IREF], i_fb)      # current loop, Fig 7
            + params[_P_KBFF] * state[_S_VLEAD])            # back-EMF U_B of Fig 7
    u[1] = state[_S_IREF]
    u[2] = state[_S_UC]
    u[3] = ref[0]
    u[4] = state[_S_VF]
    u[5] = state[_S_DHAT]


def _friction_shape(g: CascadeGains, v):
    """The friction compensator's shape of eq 22 with the Stribeck factor of eq 5 at the
    velocities ``v`` (``sgn`` of the kernel, 1 at speed) [1].

    Parameters
    ----------
    g : CascadeGains
        Supplies ``friction_linear_zone``, ``stribeck_velocity`` and ``static_ratio``.
    v : array_like
        Velocities [m/s].
    """
    v = np.asarray(v, dtype=float)
    s = np.clip(v / g.friction_linear_zone, -1, 1) if g.friction_linear_zone > 0 else np.sign(v)
    if g.stribeck_velocity > 0:
        s = s * (1 + (g.static_ratio - 1) * np.exp(-(v / g.stribeck_velocity) ** 2))
    return s


class CascadeController:
    """The cascaded force-compensation controller of one VCM axis (simulator protocol).

    Parameters
    ----------
    gains : CascadeGains
        Gains, rates and limits.
    trajectory : Trajectory
        Reference motion profile; the first axis, or the axis named ``axis``, is used.
    axis : str, optional
        Which axis of ``trajectory`` to follow.
    t_offset : float
        The reference is ``trajectory(t - t_offset)`` (rest at the start before it) [s].
    coil_profile : CoilProfile, optional
        The coil's motion profile for the Y axis (:class:`CoilProfile`); None: the
        damping loop follows the table's reference velocity.
    observer : AxisObserver, optional
        In-loop stationary Kalman observer (velocity and disturbance force); None: the
        filtered backward difference and the fixed friction compensation only.

    Attributes
    ----------
    dt : float
        Tick period = 1 / current_rate [s].
    inputs : list of str
        ``["pos_table", "i_coil", "vel_table", "vel_coil"]``.
    outputs : list of str
        ``["u_cmd"]``.
    signals : list of str
        Reported extras ``["i_ref", "U_c", "x_ref", "v_est", "d_hat"]`` (``d_hat``:
        the observer's disturbance force [N], 0 without observer).
    observer : AxisObserver, optional
        In-loop observer (:class:`stagectl.stages.vcm_xy.cascade_observer.AxisObserver`).
    """

    inputs = ["pos_table", "i_coil", "vel_table", "vel_coil"]
    outputs = ["u_cmd"]
    signals = SIGNALS

    def __init__(self, gains: CascadeGains, trajectory: Trajectory, *, axis: str | None = None,
                 t_offset: float = 0.0, coil_profile: "CoilProfile | None" = None,
                 observer=None):
        self.gains = gains
        self.observer = observer
        self.coil_profile = coil_profile
        self.trajectory = trajectory
        if axis is not None and axis not in trajectory.axes:
            raise StagectlInputError(f"trajectory has no axis '{axis}' (axes: {trajectory.axes})")
        self.axis_index = trajectory.axes.index(axis) if axis is not None else 0
        self.t_offset = float(t_offset)
        self.dt = 1.0 / gains.current_rate
        self.params = self._params()
        self.state = np.zeros(_NS)
        self.reset()

    def _params(self) -> np.ndarray:
        g = self.gains
        Tp = 1.0 / g.position_rate
        pos = pid_params(g.Kp, g.KI, 0.0, dt=Tp, tf=0.0, b=1.0, c=0.0, u_min=-math.inf,
                         u_max=math.inf, anti_windup="none", k_aw=None)
        cur = pid_params(g.Kcp, g.Kci, 0.0, dt=self.dt, tf=0.0, b=1.0, c=0.0, u_min=-g.u_max,
                         u_max=g.u_max, anti_windup="clamp", k_aw=None)
        extra = [g.Ka, g.KF, g.Kv, g.Kv0, g.Kv1, g.Ki, g.I_max,
                 float(round(g.current_rate / g.position_rate)), Tp, g.velocity_filter,
                 _VSRC[g.velocity_feedback], g.friction_linear_zone, g.Kb_ff,
                 g.stribeck_velocity, g.static_ratio, g.Kpc]
        obs = (np.zeros(_NP - _P_OON) if self.observer is None
               else np.asarray(self.observer.pack(), dtype=float))
        out = np.concatenate([pos, cur, np.array(extra, dtype=float), obs])
        assert out.shape == (_NP,) and pos[P_KI] == g.KI and cur[P_UMAX] == -cur[P_UMIN]
        return out

    def reset(self) -> None:
        """Clear the loop memories (both integrators start at 0)."""
        self.state[:] = 0.0
        for off in (_S_POS, _S_CUR):
            self.state[off + 3] = 1.0      # S_FIRST of each PID
            self.state[off + 4] = 1.0      # S_MODE: automatic
        self.state[_S_FIRST] = 1.0
        self._k = 0

    def reference(self, t) -> np.ndarray:
        """``(N, 5)`` rows ``[x_r(t), v_r(t), a_r(t + lead), v_r(t + lead), a_f(t + lead)]``
        at times ``t`` [s] (``a_f``: the friction forces / M included in the third column);
        with ``position_loop = "state"`` ``(N, 9)``: then the coil's lead ``d(t)`` [m], the
        table's ``v_r(t)`` and the nominal coil and table friction forces at ``t + lead`` [N].

        With a :class:`CoilProfile` the velocity reference of the damping loop is the
        coil's, ``v_r + d'``, and the acceleration column carries the coil's extra
        inertia force, ``a_r + (m_coil / M) d''`` (see :class:`CoilProfile`), the
        coil friction share switched with ``v_r + d'`` (``coil_friction``) and the
        change of the table friction by the lead's smoothing (both as forces / M,
        the column's scale: ``Ka = M / g``).

        Parameters
        ----------
        t : float or array_like, shape (N,)
            Times [s].
        """
        t = np.asarray(t, dtype=float) - self.t_offset
        s = self.trajectory.evaluate(t)
        lead = self.gains.feedforward_lead
        f = self.trajectory.evaluate(t + lead)
        j = self.axis_index
        v, a = s.vel[j].copy(), f.acc[j].copy()
        # the part of the acceleration column that is not the table's: the coil lead's
        # inertia and the friction terms (the observer's rigid model knows them as inputs)
        af = np.zeros_like(a)
        cols = []
        if self.coil_profile is not None:
            d0, d1, d2, dfric = self._coil_terms()
            grid = self._grid
            v += np.interp(t, grid, d1, left=0.0, right=0.0)
            af += self.coil_profile.mass_ratio * np.interp(t + lead, grid, d2, left=0.0, right=0.0)
            # option: the coil's share of the friction turns with the coil's velocity v_r + d'
            cp, g = self.coil_profile, self.gains
            vt = f.vel[j]
            vc = vt + np.interp(t + lead, grid, d1, left=0.0, right=0.0)
            shape = lambda w: ((np.clip(w / g.friction_linear_zone, -1, 1) if g.friction_linear_zone > 0  # noqa: E731
                                else np.sign(w))
                               * (1 + (g.static_ratio - 1) * np.exp(-(w / g.stribeck_velocity) ** 2)
                                  if g.stribeck_velocity > 0 else 1.0))
            if cp.coil_friction:
                af += cp.F_coil * (shape(vc) - shape(vt)) / (cp.m_coil + cp.m_table)
            if cp.friction_smoothing > 0:
                af += np.interp(t + lead, grid, dfric, left=0.0, right=0.0) / (cp.m_coil + cp.m_table)
            if self.gains.position_loop == "state":
                # the state feedback's references of the link deflection and table velocity,
                # and the nominal friction forces the compensation applies on coil and table
                f_table = cp.F_table * shape(vt)
                if cp.friction_smoothing > 0:
                    f_table = f_table + np.interp(t + lead, grid, dfric, left=0.0, right=0.0)
                f_coil = cp.F_coil * (shape(vc) if cp.coil_friction else shape(vt))
                cols = [np.interp(t, grid, d0, left=0.0, right=float(d0[-1])), s.vel[j],
                        f_coil, f_table]
        elif self.gains.position_loop == "state":
            g = self.gains
            kf = self.observer.KF if self.observer is not None else 0.0
            cols = [np.zeros_like(v), s.vel[j], np.zeros_like(v),
                    kf * g.KF * g.Ki * _friction_shape(g, f.vel[j])]
        return np.ascontiguousarray(np.column_stack([s.pos[j], v, a + af, f.vel[j], af] + cols))

    def _coil_terms(self):
        if getattr(self, "_coil_cache", None) is None:
            self._grid = np.arange(0.0, self.trajectory.duration + 0.5, self.dt)
            s = self.trajectory.evaluate(self._grid)
            j = self.axis_index
            self._coil_cache = self.coil_profile.lead(self._grid, s.vel[j], s.acc[j])
        return self._coil_cache

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """One tick (Python path): same kernel as the compiled simulation.

        Parameters
        ----------
        t : float
            Time of the tick [s].
        y : ndarray, shape (4,)
            Measured ``pos_table`` [m], ``i_coil`` [A], ``vel_table``, ``vel_coil`` [m/s].
        """
        u = np.zeros(1 + len(SIGNALS))
        _cascade_kernel(self._k, float(t), np.asarray(y, dtype=float), self.reference([t])[0],
                        self.state, self.params, u)
        self._k += 1
        return u

    def compile(self, t_ticks: np.ndarray):
        """The compiled form for :func:`stagectl.sim.simulate`.

        Parameters
        ----------
        t_ticks : ndarray, shape (nt,)
            Times of the ticks [s]; the reference is sampled at them.
        """
        from ...sim import CompiledController

        return CompiledController(_cascade_kernel, self.params.copy(), self.state.copy(),
                                  self.reference(t_ticks))


def simulate_axis(p: VcmStageParams, axis: str, gains: CascadeGains, trajectory: Trajectory, *,
                  t_final: float | None = None, traj_axis: str | None = None,
                  friction: bool = True, noise_std: float = 0.0,
                  rng: np.random.Generator | None = None, check: bool = True,
                  substeps: int = 4, coil_profile: bool = True, coil_friction: bool = True,
                  friction_smoothing: float = FRICTION_SMOOTHING,
                  plant_params: VcmStageParams | None = None):
    """Run the cascade on one VCM axis (:func:`stagectl.stages.vcm_xy.plants.vcm_sampled_plant`)
    following ``trajectory`` from rest at its start point.

    Parameters
    ----------
    p : VcmStageParams
        Plant parameters (fields may be arrays: a batch of plants).
    axis : {"x", "y"}
        Which axis model.
    gains : CascadeGains
        Controller gains.
    trajectory : Trajectory
        Reference; its axis ``traj_axis`` (default: ``axis`` if present, else the first).
    t_final : float, optional
        Simulated time [s] (default: the trajectory's duration).
    friction : bool
        Stribeck friction on coil and table.
    noise_std : float
        Encoder noise [m] (needs ``rng``).
    check : bool
        Reject trajectories beyond the stroke or the supply voltage first
        (:func:`check_trajectory`).
    coil_profile, coil_friction : bool
        Feed the Y axis the coil's motion profile (:class:`CoilProfile`), and with it
        switch the coil's friction share with the coil's velocity (default on).
    friction_smoothing : float
        Window on the table friction of the Y lead [s] (:class:`CoilProfile`;
        0: switched friction, the behaviour before).
    traj_axis : str, optional
        Axis of ``trajectory`` to follow (default: ``axis`` if the trajectory has it,
        else its first).
    rng : numpy.random.Generator, optional
        Source of the encoder noise (required with ``noise_std > 0``).
    substeps : int
        Plant substeps per current-loop tick.
    plant_params : VcmStageParams, optional
        The plant to run on, when it is not the model ``p`` the controller (coil
        profile, observer) is designed on (fields may be arrays: a batch of plants).

    Returns
    -------
    stagectl.sim.SimulationResult
    """
    from .plants import vcm_sampled_plant
    from ...sim import simulate

    if gains.U_supply > 0:
        p = dataclasses.replace(p, U_max=np.minimum(p.U_max, gains.U_supply))
    if traj_axis is None:
        traj_axis = axis if axis in trajectory.axes else trajectory.axes[0]
    if check:
        scalar = p.first()
        sub = _AxisView(trajectory, traj_axis)
        check_trajectory(sub, scalar, axis)
    scalar_p = p.first()
    profile = (CoilProfile.from_params(scalar_p, axis, gains.friction_linear_zone,
                                       coil_friction=coil_friction,
                                       friction_smoothing=friction_smoothing)
               if coil_profile else None)
    observer = None
    if gains.uses_observer:
        from .cascade_observer import AxisObserver

        observer = AxisObserver.design(scalar_p, axis, gains, noise_std=noise_std)
    ctrl = CascadeController(gains, trajectory, axis=traj_axis, coil_profile=profile,
                             observer=observer)
    plant = vcm_sampled_plant(p if plant_params is None else plant_params, axis,
                              friction=friction, noise_std=noise_std)
    x0 = {"pos_table": float(ctrl.reference([0.0])[0, 0])}
    T = trajectory.duration if t_final is None else t_final
    return simulate(plant, ctrl, T, substeps=substeps, x0=x0, rng=rng)


class _AxisView(Trajectory):
    """One axis of a multi-axis trajectory, named ``axis``."""

    def __init__(self, traj: Trajectory, axis: str):
        self._traj, self._i = traj, traj.axes.index(axis)
        self.axes, self.duration = (axis,), traj.duration

    def _evaluate(self, t):
        s = self._traj.evaluate(t)
        i = self._i
        return s.pos[i:i + 1], s.vel[i:i + 1], s.acc[i:i + 1]
