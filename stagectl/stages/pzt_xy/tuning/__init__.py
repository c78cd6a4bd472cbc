r"""Tuning of the PZT stage's discrete PID + inverse-hysteresis feed-forward (CasADi/IPOPT).

The loop tuned is the one the experiments run (thesis eq 7-9/7-10): per axis
``u = P^-1(y_d) + u_PID``, the feed-forward from the Preisach model identified on the
stage, the PID of :class:`stagectl.control.pid.DiscretePID` (clamp anti-windup, its
limits following the feed-forward, its integrator input clipped to the model file's
``[control] integral_error_limit``, held, not tuned), the drive amplifier, the true
stack hysteresis (rate-dependent Prandtl-Ishlinskii plays), log creep and the flexure stage.  The
feed-forward voltage depends only on the reference, so it is computed once; the rest
of the chain is rolled out tick by tick in CasADi (the PID by
:func:`stagectl.tuning.pid.casadi_pid_step`, the same arithmetic as the simulator's),
so IPOPT gets exact derivatives of

.. math::

    \min_{K_p, K_i, K_d, T_f,\, \epsilon} \; \epsilon + w\,\overline{e_{rms}}
    \quad \text{s.t.} \quad |e^s_k| \le \epsilon \;\; \forall s, k, \qquad
    \overline{o} + z\,\sigma_o \le \mathrm{os}, \qquad
    |y^{step,n}_k - H| \le b\,H \;\; (t_k \ge t_{step} + t_s) \;\; \forall n,
    \qquad u^s_k \le u_{max},

with :math:`e^s_k` the tracking error of the sinusoid (percent of its range) on
plant scenario :math:`s` (actuator stroke, amplifier bandwidth and damping,
hysteresis rate dependence and memoryless share, creep, PZT stiffness, stage mass;
:func:`pzt_scenarios`), and the step constraints on the nominal plant, on several
sensor-noise draws :math:`n` (the loop feeds the noise back, so the true position's
overshoot moves with the realisation: the limit holds for the mean overshoot
:math:`\overline{o}` of the draws plus ``z`` of their standard deviations
:math:`\sigma_o`, :func:`overshoot_bound`); the same gains
without the feed-forward (the thesis's PID experiment) may not track the sinusoid
worse than the start gains.  The max and the RMS are posed as epigraphs
(``epsilon``, ``rho``), so the objective is the worst case over the scenarios.  The
compensator stays the one identified on the nominal stage: on the other scenarios it
faces a true actuator it was not identified on.

The default solver (``solver="minimax"``) minimises this exactly, on every tick: the
penalised cost (the max and RMS errors plus ``100 *`` each constraint's excess; the
figure :func:`simulator_cost` measures wherever the step settles, which counts an
unsettled step as a fixed excess of 1) by trust-region sequential linear programming
on the four gains [3]_, each step a linear program whose max-over-ticks rows are
generated as the step's linearisation needs them, the overshoot bound's standard
deviation by cutting planes [4]_, a rejected step corrected once for the curvature it
showed; from a few starts, the least result kept.  The step response is very sensitive
to the gains (a 10 % change of ``kp`` moves the position by a few percent of the step),
so a linearisation holds only nearby.  ``solver="ipopt"``: a grid of starts is scored
on the rolled-out loop, and IPOPT refines the best one in trust-region rounds (a box
around the current gains, grown after a round that lowers the cost with every
constraint met, shrunk otherwise; a round is kept only then), the max-error
constraints on every ``decimate``-th tick.

The Jacobian (IPOPT's constraints', the linear programs') comes from a sensitivity rollout (the tick carries the
derivatives of the loop state to the four gains, ``S+ = (dx+/dx) S + dx+/dg``): the
derivative CasADi's forward mode forms through the rollout, without building that
graph (seconds for the sinusoid's 25 000 ticks).

The rolled-out loop draws the sensor noise :func:`stagectl.sim.simulate` draws with
the problem's ``noise_seed``, so its figures are those of :func:`simulator_cost` at that
seed.  The result is verified on the full simulator (:func:`verify_pzt_gains`: the
experiments' sinusoid and step with sensor noise, nominal and perturbed plants);
those figures are what is reported and written to the gains file.
:func:`derivative_free_pzt` solves the same problem with Nelder-Mead on the full
simulator, for comparison.

References
----------
.. [1] J. Huang, "Design, Modeling and Control of a Compliant Parallel XY Micro-motion
   Stage with Complete Decoupling Property", MSc thesis, University of Macau, 2011,
   sections 7.2 and 8.4.
.. [2] A. Waechter, L. T. Biegler, "On the implementation of an interior-point filter
   line-search algorithm for large-scale nonlinear programming", Math. Programming
   106(1), 25-57, 2006.
.. [3] R. Fletcher, "Practical Methods of Optimization", 2nd ed., Wiley, 1987, chapter 14
   (exact penalty functions, trust regions, second-order correction).
.. [4] J. E. Kelley, "The cutting-plane method for solving convex programs", J. SIAM
   8(4), 703-712, 1960.
"""

from .problem import (DEFAULT_SCENARIO_RANGES, PID_ALONE_STARTS, SCENARIO_FIELDS, PztGains,
                      PztScenario, PztTuningProblem, PztTuningResult, feedforward_voltages,
                      overshoot_bound, pid_alone_settings, pzt_scenarios)
from .tuner import PztPidTuner
from .verify import (gains_from_file, loop_ms, simulator_cost, simulator_pid_only_limit,
                     sinusoid_run, step_run, verify_pzt_gains, with_gains)
from .baseline import derivative_free_pzt

__all__ = ["SCENARIO_FIELDS", "DEFAULT_SCENARIO_RANGES", "PID_ALONE_STARTS", "pid_alone_settings",
           "PztScenario", "pzt_scenarios",
           "PztTuningProblem", "PztTuningResult", "PztPidTuner", "PztGains",
           "feedforward_voltages", "sinusoid_run", "step_run", "verify_pzt_gains",
           "derivative_free_pzt", "simulator_cost", "simulator_pid_only_limit", "overshoot_bound",
           "with_gains", "loop_ms", "gains_from_file"]
