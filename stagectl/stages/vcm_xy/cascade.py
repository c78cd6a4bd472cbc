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

The link-force loop (Y)
-----------------------
With ``position_loop = "link"`` (:meth:`CascadeGains.link_design`) the soft link leaves
the table's loop: the coil position (the measured coil velocity integrated from the
start, when the links are unloaded) less the table encoder is the link deflection, so
the link force is measured.  The table is servoed as a rigid body ``M2`` driven by that
force (observer ``"table"``: its friction, static or sliding, estimated from the known
force), and a stiff PD on the coil and fin sets the deflection ``F*/Keq`` the table asks
for (damping their common velocity, so the 1.7 kHz coil-fin mode is not fed back).
While the reference and the table rest the estimate is held inside the stick band and,
outside it, the compensation is the break-away level towards the target, learnt while
moving (``_link_stiction`` in the kernel).  The reference then carries nine columns:
the table's profile and the nominal coil and table friction.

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

Modules
-------
This module gathers the cascade's public names; they are defined in

- :mod:`~stagectl.stages.vcm_xy.gains`: :class:`CascadeGains` (design rules, the
  paper's gain tables, gain files), :func:`resolve_gains`, :data:`GAIN_SETS`;
- :mod:`~stagectl.stages.vcm_xy.references`: :func:`step_reference`,
  :func:`required_voltage`, :func:`check_trajectory`;
- :mod:`~stagectl.stages.vcm_xy._kernel`: the compiled kernel and the named offsets of
  its parameter and state vectors;
- :mod:`~stagectl.stages.vcm_xy.controller`: :class:`CascadeController`,
  :func:`simulate_axis`;
- :mod:`~stagectl.stages.vcm_xy.coil_profile`: :class:`CoilProfile`.

The friction compensator's shape is :func:`stagectl.nonlinear.friction.stribeck_force`
with ``Fc = 1``, ``Fst = static_ratio`` (the kernel calls its compiled magnitude).

Examples
--------
>>> from stagectl.stages.vcm_xy.params import load_vcm
>>> p, _ = load_vcm()
>>> g = CascadeGains.design_rule(p, "x")
>>> round(g.Ka * g.Ki * p.KF, 3)          # = Mr + M3 [kg], eq 27
4.306
"""


from .coil_profile import FRICTION_SMOOTHING, CoilProfile
from .controller import CascadeController, simulate_axis
from .gains import (FRICTION_COMPENSATIONS, GAIN_SETS, POSITION_LOOPS,  # noqa: F401
                    STICTION_MODES, VELOCITY_ESTIMATORS, CascadeDesign, CascadeGains, coil_stiffness,
                    loop_frequency, moving_mass, resolve_gains)
from ._kernel import NO, SIGNALS  # noqa: F401  (names of the module before the split)
from .references import check_trajectory, required_voltage, step_reference

__all__ = ["CascadeDesign", "CascadeGains", "CascadeController", "CoilProfile", "loop_frequency",
           "coil_stiffness", "FRICTION_SMOOTHING",
           "step_reference", "simulate_axis",
           "moving_mass", "required_voltage", "check_trajectory", "resolve_gains",
           "GAIN_SETS"]
