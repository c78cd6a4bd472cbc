r"""Robust tuning of the VCM cascade (:mod:`stagectl.stages.vcm_xy.cascade`) with CasADi/IPOPT.

The sampled-data loop that :class:`~stagectl.stages.vcm_xy.cascade.CascadeController`
runs is rolled out symbolically over a set of plant scenarios
(:mod:`stagectl.tuning.scenarios`): the outer position/velocity part every
``Tp = 1/position_rate`` and, inside it, ``ndiv`` ticks of the current PI around
the zero-order-hold discretisation of the axis behind its PWM driver.  The kernel's
arithmetic is mirrored term by term (filtered backward-difference or coil
velocity, filtered reference velocity, eq-22 friction compensation with its linear
zone and Stribeck shape, eq-24 split, position PI, eq 23, current PI and back-EMF
feed-forward), with two smooth surrogates where the simulator switches:

- friction on coil and table: :math:`F(v) = \tanh(v/\varepsilon)\,(F_c + (F_{st}-F_c)
  e^{-(v/v_s)^2})` (the simulator's stick/slip rule and eq 5 in the limit
  :math:`\varepsilon \to 0`), linearly implicit over each tick (a 2x2 solve for the
  coil and table forces) so that a steep tanh holds the body at rest;
- the drive limit: a smooth clip :math:`u - s(u - U) + s(-u - U)` with
  :math:`s(x) = \tfrac{1}{k}\log(1 + e^{kx})`.

The decision vector is the compensation and loop gains ``Ka, KF, Kv, Kv1, Kp, KI``,
the velocity-filter time constant and, when the gains run the in-loop disturbance
observer (:mod:`stagectl.stages.vcm_xy.cascade_observer`), its two noise
intensities ``force_psd`` and ``disturbance_psd`` (all log-scaled by the starting set,
bounded).  The observer is rolled out as the kernel runs it (prediction with the mean
measured current of the last period minus the fixed compensation's force, correction
with the position, ``-d_hat / (Ki KF)`` added to the control volts); its stationary
Kalman gain follows from the two intensities through the a-priori Riccati equation,
solved in CasADi by a fixed number of structure-preserving doubling steps, so the
gain has exact derivatives (:func:`observer_gain_function`).  The step's reference
profile is fixed per start and is a parameter of the NLP (built once, solved from
each start): the minimum-time move under a fraction of the supply
(:mod:`stagectl.stages.vcm_xy.tuning.profiles`), the fractions ``profile_fractions``
each a start.  With a ``select`` score (the full simulator over a set of plants larger
than the scenarios) the starts are ranked first and IPOPT runs from the best
``ipopt_starts``; start points and IPOPT solutions compete on that score.
Objectives (``objective``):

``settle``
    the settling time the verifier measures, the end of the last interval outside the
    band, smoothed (``settle_form = "last-exit"``, :func:`.surrogates._last_exit_time`): with the
    band edge a smooth step of relative width ``w`` (:math:`s_k` from 0 inside
    ``(1 - w) b`` to 1 beyond ``(1 + w) b``), :math:`T^{(j)} = T_p \sum_k (1 -
    \exp(-3 \sum_{i \ge k} s_i))`, plus ``log_weight`` times the log excess over the
    last quarter (a gradient for a response still outside at the end); a response
    resting anywhere inside the band costs nothing.  (``"time-outside"``: the smoothed
    time spent outside a band tightened by ``band_margin``; there, resting 0.6-1 um
    inside a 1.5 um band costs about as much as the move itself, so its optimum
    minimises the rest error rather than the settling time.)  Minimised: the
    simulator cost's mix :math:`w_n T^{(0)} + (1 - w_n)(\mathrm{mean}_j T^{(j)} +
    \mathrm{smax}_j T^{(j)})/2` (nominal first).  The band edge's width ``w`` is a
    continuation over IPOPT rounds (``band_widths``, wide to sharp).
``itae``
    :math:`\mathrm{mean}_j \sum_k t_k |e_k|` (smoothed absolute value).
``track``
    :math:`\mathrm{mean}_j \sqrt{\mathrm{mean}_k e_k^2}` over the given trajectory.

What the rollout leaves out is the encoder: with the rounding to 0.5 um switched off
in the simulator, the rollout's settling times agree with it within about 0.1 ms on
nominal and perturbed plants; with it on, the simulator's command chatters near rest
(the differenced position steps by one count) and some plants stick outside the band
for tens of ms.  That effect is chaotic in the gains: a smooth quantiser in the rollout
(:func:`smooth_quantiser`, ``quantiser_sharpness`` > 0, each scenario its own grating
offset) ranks random gain sets a little more like the simulator, but its derivatives
grow by orders of magnitude over the horizon (the rollout becomes sensitive to its
initial conditions), so it is off by default.  The link tuner's model of the
rounding, a seeded uniform reading error of ``noise_counts`` counts while the
reference moves (:meth:`CascadeTuner._reading_errors`), keeps the derivatives exact
(with it, as without, the X rollout's gradient is the central difference at the
default tanh width), but the simulator scored the X gains tuned with it no better
(``stagectl tune`` leaves it off for X).  The simulator judges every candidate
instead: IPOPT runs in trust-region rounds (``trust_radius`` around the best
point so far, halved after a round whose solution the simulator does not score
better), each round's best feasible iterate a candidate.  With ``line_search``, IPOPT
only proposes a direction, the round's step in the log-gains (from the surrogate's
exact gradient); its length is chosen on the simulator, the true cost
(:func:`simulator_line_search`: longer steps while the simulator's score falls,
shorter ones when IPOPT's own does not lower it; every step within the gain bounds
and the NLP's constraints), and after the rounds the total step of a start is
lengthened the same way.  Each of those steps is one more simulator score, counted
in ``CascadeTuningResult.simulator_evals``.  On X the simulator's score is rough at
the scale of IPOPT's steps (a 1 % change of the gains moves it by 1-2 ms) and rises
along IPOPT's directions beyond twice their length, so the line search picks a
better point among few but not the derivative-free peer's, which moves the position
gains far from IPOPT's directions; ``stagectl tune`` leaves it off.  The step function is
compiled to C by CasADi's JIT (``jit``).

Constraints: overshoot of the nominal step, peak drive voltage (before the smooth
clip, every tick; the nominal plant by default), peak current reference, and the peak
sensitivity :math:`M_s = \max_\omega |1/(1 + L(e^{j\omega T_p}))|` of the
linearised loop, broken at the current reference, with the current loop lifted to
the outer rate and the observer in it (``|1 + L|^2 >= 1/Ms_max^2`` on a frequency
grid; the nominal plant by default, as the simulator cost poses it).
IPOPT gets exact first derivatives from CasADi's algorithmic differentiation and a
limited-memory Hessian.

References
----------
.. [1] F. Wang et al., "Dynamic modeling and control of a novel XY positioning stage
   for semiconductor packaging", Trans. Inst. Meas. Control 37(2), 2014.
.. [2] J. A. E. Andersson et al., "CasADi: a software framework for nonlinear
   optimization and optimal control", Math. Prog. Comp. 11, 2019.
.. [3] K. J. Astrom, T. Hagglund, *Advanced PID Control*, ISA, 2006 (Ms as a
   robustness measure, section 4.4).
"""

from .linearised import (ObserverModel, lifted_loop, observer_gain_function, peak_sensitivities,
                         peak_sensitivity)
from .line_search import simulator_line_search
from .problem import (OBSERVER_FIELDS, TUNED_FIELDS, CascadeProblem, CascadeTuningResult,
                      InfeasibleTuningError)
from .surrogates import smooth_quantiser
from .tuner import CascadeTuner

__all__ = ["CascadeProblem", "CascadeTuner", "CascadeTuningResult", "TUNED_FIELDS",
           "OBSERVER_FIELDS", "lifted_loop", "peak_sensitivity", "peak_sensitivities",
           "InfeasibleTuningError", "smooth_quantiser",
           "ObserverModel", "observer_gain_function", "simulator_line_search"]
