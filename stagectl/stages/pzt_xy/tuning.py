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

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ...errors import StagectlInputError
from .params import pid_error_limit

__all__ = ["SCENARIO_FIELDS", "DEFAULT_SCENARIO_RANGES", "PID_ALONE_STARTS", "pid_alone_settings",
           "PztScenario", "pzt_scenarios",
           "PztTuningProblem", "PztTuningResult", "PztPidTuner", "PztGains",
           "feedforward_voltages", "sinusoid_run", "step_run", "verify_pzt_gains",
           "derivative_free_pzt", "simulator_cost", "simulator_pid_only_limit", "overshoot_bound",
           "with_gains", "loop_ms", "gains_from_file"]

#: scenario factor name -> (which parameter set, table, field)
SCENARIO_FIELDS = {
    "stroke": ("pzt", "hysteresis", "free_stroke"),
    "amplifier_frequency": ("pzt", "amplifier", "natural_frequency"),
    "amplifier_damping": ("pzt", "amplifier", "damping_ratio"),
    "rate_time": ("pzt", "stack", "rate_time"),
    "static_fraction": ("pzt", "stack", "static_fraction"),
    "creep": ("pzt", "creep", "per_decade"),
    "pzt_stiffness": ("flexure", "pzt", "stiffness"),
    "density": ("flexure", "material", "density"),
}
#: default factor ranges of the scenarios (log-uniform draws)
DEFAULT_SCENARIO_RANGES = {
    "stroke": (0.9, 1.1), "amplifier_frequency": (0.85, 1.15),
    "amplifier_damping": (0.85, 1.15), "rate_time": (0.5, 2.0),
    "static_fraction": (0.9, 1.1), "creep": (0.5, 2.0),
    "pzt_stiffness": (0.8, 1.2), "density": (0.8, 1.2),
}


@dataclass(frozen=True)
class PztGains:
    """Gains of the PZT PID (SI).

    Attributes
    ----------
    kp, ki, kd : float
        Proportional [V/m], integral [V/(m*s)] and derivative [V*s/m] gains.
    tf : float
        Derivative filter time constant [s].
    integral_error_limit : float
        Limit of the integrator's input [m] (the model file's ``[control]
        integral_error_limit``, :class:`~stagectl.control.pid.DiscretePID`); 0: none,
        the plain integrator.  Not tuned: the tuner holds the stage's value.
    """

    kp: float
    ki: float
    kd: float
    tf: float
    integral_error_limit: float = 0.0

    def __post_init__(self):
        if not (math.isfinite(self.integral_error_limit) and self.integral_error_limit >= 0):
            raise StagectlInputError(f"integral_error_limit={self.integral_error_limit} must be "
                                     "a finite number >= 0 (0: none)")

    @classmethod
    def from_params(cls, p) -> "PztGains":
        """The model file's ``[control]`` gains.

        Parameters
        ----------
        p : PztStageParams
            Stage parameters.
        """
        c = p.control
        return cls(c.kp, c.ki, c.kd, c.tf, c.integral_error_limit)

    @property
    def pid_integral_error_limit(self) -> float:
        """The limit as :class:`~stagectl.control.pid.DiscretePID` takes it [m]
        (infinite for 0: none)."""
        return pid_error_limit(self.integral_error_limit)

    def as_array(self) -> np.ndarray:
        """``[kp, ki, kd, tf]`` (the tuned gains)."""
        return np.array([self.kp, self.ki, self.kd, self.tf])

    def to_dict(self) -> dict:
        """``{"kp": ..., "ki": ..., "kd": ..., "tf": ..., "integral_error_limit": ...}`` (SI)."""
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class PztScenario:
    """A plant scenario: factors on named parameters (:data:`SCENARIO_FIELDS`).

    Attributes
    ----------
    factors : dict
        ``{name: factor}`` [1]; names missing keep the nominal value.
    """

    factors: dict = field(default_factory=dict)

    def __post_init__(self):
        for k, v in self.factors.items():
            if k not in SCENARIO_FIELDS:
                raise StagectlInputError(f"scenario factor '{k}': not one of "
                                         f"{', '.join(SCENARIO_FIELDS)}")
            if not (math.isfinite(v) and v > 0):
                raise StagectlInputError(f"scenario factor {k}={v} must be > 0")

    def apply(self, p, fp):
        """The scaled parameters.

        Parameters
        ----------
        p : PztStageParams
            Nominal PZT stage parameters.
        fp : FlexureStageParams
            Nominal flexure parameters.

        Returns
        -------
        (PztStageParams, FlexureStageParams)
        """
        sets = {"pzt": p, "flexure": fp}
        for name, f in self.factors.items():
            which, table, attr = SCENARIO_FIELDS[name]
            obj = sets[which]
            sub = getattr(obj, table)
            sets[which] = dataclasses.replace(obj, **{table: dataclasses.replace(
                sub, **{attr: getattr(sub, attr) * f})})
        return sets["pzt"], sets["flexure"]


def pzt_scenarios(n: int, ranges: dict | None = None, *, seed: int = 0) -> list[PztScenario]:
    """The nominal plant, then ``n - 1`` seeded log-uniform draws of every factor.

    Parameters
    ----------
    n : int
        Number of scenarios (>= 1; the first is nominal).
    ranges : dict, optional
        ``{name: (lo, hi)}`` factor ranges; default :data:`DEFAULT_SCENARIO_RANGES`.
    seed : int
        Seed of the :class:`numpy.random.Generator` of the draws.
    """
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise StagectlInputError(f"scenarios={n} must be a whole number >= 1")
    ranges = dict(DEFAULT_SCENARIO_RANGES if ranges is None else ranges)
    for k, (lo, hi) in ranges.items():
        if k not in SCENARIO_FIELDS:
            raise StagectlInputError(f"scenario range '{k}': not one of {', '.join(SCENARIO_FIELDS)}")
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise StagectlInputError(f"scenario range {k}=({lo}, {hi}) must satisfy 0 < lo <= hi")
    rng = np.random.default_rng(seed)
    out = [PztScenario({})]
    for _ in range(int(n) - 1):
        out.append(PztScenario({k: float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
                                for k, (lo, hi) in ranges.items()}))
    return out


#: grid of start factors ``(kp, ki, kd, tf)`` for the PID alone: without the
#: feed-forward the integral has to supply the whole voltage, so the grid reaches
#: integral gains up to 16 times the model file's (PID + FF) figure
PID_ALONE_STARTS = tuple((a, b, c, 1.0) for a in (0.5, 0.75, 1.0, 1.5)
                         for b in (2.0, 4.0, 8.0, 16.0) for c in (0.5, 1.0, 1.5))


def pid_alone_settings() -> dict:
    """:class:`PztTuningProblem` fields of the PID alone (the thesis's PID experiment):
    no feed-forward, the plain integrator (as the model file's ``[tracking_pid]``), the
    grid :data:`PID_ALONE_STARTS` and IPOPT's rounds (its integral is up to 16 times the
    model file's, far from where the minimax solver starts)."""
    return {"feedforward": False, "starts": PID_ALONE_STARTS, "integral_error_limit": 0.0,
            "solver": "ipopt"}


@dataclass(frozen=True)
class PztTuningProblem:
    """What the PZT PID + feed-forward is tuned for.

    Attributes
    ----------
    frequency : float
        Sinusoid frequency [Hz] (the thesis's 0.04 Hz).
    lo, hi : float
        Range of the sinusoid ``lo + (hi - lo)(1 - cos 2 pi f t)/2`` [m].
    duration : float or None
        Rolled-out time of the sinusoid [s]; None: one period.
    step_height : float
        Height of the step whose overshoot and settling are constrained [m].
    step_time : float
        Time of the step [s].
    step_duration : float
        Rolled-out time of the step run [s].
    max_overshoot : float
        Largest overshoot of the step [1].
    settle_time : float
        The step must be inside ``settle_band`` this long after the step [s].
    settle_band : float
        Half-width of the settling band, fraction of the step [1].
    rms_weight : float
        Weight ``w`` of the mean RMS error beside the worst max error [1].
    decimate : int
        Every ``decimate``-th tick enters the max-error constraints (and the PID
        alone's).  The figures a round is judged by take every tick; with a
        ``decimate`` above 1 IPOPT can lower the max over the ticks it sees while the
        max over all ticks grows (the sensor noise in the loop makes the error jagged
        from tick to tick).
    max_iter : int
        IPOPT iterations per trust-region round.
    starts : tuple of tuple
        Grid of candidate starts, factors on the start gains ``(kp, ki, kd, tf)`` [1].
    n_starts : int
        Starts refined by IPOPT, the best-scored grid points.
    rescore_starts : int
        The grid is scored on the nominal plant; this many of its best are ranked again
        on every scenario (the objective's worst case) before the ``n_starts`` are taken.
    trust_region : float
        First box of each IPOPT round, a factor around the current gains [1] (grown
        after an accepted round, shrunk after a rejected one).
    rounds : int
        Trust-region rounds per start.
    bounds : tuple of tuple
        ``((lo, hi), ...)`` of ``kp`` [V/m], ``ki`` [V/(m*s)], ``kd`` [V*s/m], ``tf`` [s].
    backoff : tuple of float
        When an IPOPT round ends (at ``max_iter``) outside the constraints, the points
        these fractions of the way from the round's feasible start to its end are
        tried, the first feasible one being the round's candidate [1].
    noise_seed : int
        Seed of the sensor-noise realisations in the rolled-out loop: the draws
        :func:`stagectl.sim.simulate` makes with it, as :func:`simulator_cost` runs with
        ``seed = noise_seed`` (every sinusoid with ``noise_seed``, step draw ``k`` with
        ``noise_seed + 1 + k``), so the rolled-out problem is the simulator cost's (the
        verification draws its own).
    step_noise_draws : int
        Sensor-noise draws of the step run (the sensor's ``noise_std``): the settling
        constraints hold on each, the overshoot constraint on their spread (below).
    overshoot_noise_z : float
        The overshoot limit holds for the mean plus ``overshoot_noise_z`` standard
        deviations of the overshoot over the ``step_noise_draws`` draws (a one-sided
        normal quantile: 2 for about 98 % of sensor-noise realisations) [1]: the
        controller feeds the sensor noise back, so the true position's overshoot moves
        by about 0.06 % (one standard deviation) from one realisation to the next, and
        gains posed exactly on the limit for one realisation exceed it for about half
        the others.  0: the limit holds on each draw itself.
    jit : bool
        Compile the rolled-out functions with the system C compiler (CasADi ``jit``).
    jit_derivatives : bool
        With ``jit``, compile the tick's derivatives too (each derivative CasADi forms is
        a compile of its own); False: they run interpreted.
    pid_only : "start", float or None
        Limit on the max error of the PID alone (no feed-forward) on the nominal
        sinusoid, % of range: the same gains run the thesis's PID experiment.
        ``"start"``: the start gains' figure (the tuning may not worsen it); None: free.
        Ignored without the feed-forward (the sinusoid tuned is then the PID alone).
    feedforward : bool
        True: tune the PID + inverse feed-forward (thesis eq 7-9, the default); False:
        tune the PID alone (the thesis's PID experiment, Fig 8.17), the sinusoid and
        the step both run without the feed-forward.
    integral_error_limit : float or None
        Limit of the PID's integrator input [m], held during the tuning (the tuner and
        the derivative-free peer): None, the stage's ``[control] integral_error_limit``;
        0: none (the plain integrator).
    hessian : str
        IPOPT's ``hessian_approximation``: ``"limited-memory"`` (L-BFGS) or
        ``"exact"``, here the Gauss-Newton Hessian (the rollout's second derivatives
        taken as zero, the functions of its positions differentiated twice).
    solver : str
        ``"minimax"``: trust-region sequential linear programming on the exact-tick
        penalised cost from each of ``minimax_starts`` (``starts``, ``n_starts``,
        ``rescore_starts``, ``rounds``, ``max_iter``, ``decimate``, ``backoff`` and the
        IPOPT options unused); ``"ipopt"``: the grid and IPOPT's trust-region rounds.
    minimax_starts : tuple of tuple
        Starts of the minimax solver, factors on the start gains ``(kp, ki, kd, tf)``
        [1], the least result kept.  Default: the start gains with ``kp`` and ``kd``
        lowered by 15 %.  The cost has several local minima: this start was chosen on
        the noise seeds 2014 and 20141 and then checked on 7, 3 and 11, where it ended
        4.4-7.1 % lower than the start gains themselves (which stop in the minimum next
        to them).
    minimax_iter : int
        Most steps of the minimax solver per start.
    """

    frequency: float = 0.04
    lo: float = 0.0
    hi: float = 16e-6
    duration: float | None = None
    step_height: float = 9.6e-6
    step_time: float = 0.1
    step_duration: float = 1.0
    max_overshoot: float = 0.01
    settle_time: float = 0.125
    settle_band: float = 0.02
    rms_weight: float = 1.0
    decimate: int = 5
    max_iter: int = 6
    starts: tuple = tuple((a, b, c, d) for a in (0.75, 1.0, 1.25, 1.5)
                          for b in (0.6, 0.8, 1.0, 1.25) for c in (1.0, 1.17, 1.33)
                          for d in (0.8, 1.0, 1.3))
    n_starts: int = 1
    rescore_starts: int = 8
    trust_region: float = 1.15
    rounds: int = 4
    bounds: tuple = ((0.0, 60e6), (0.0, 600e6), (0.0, 3e6), (1e-3, 0.05))
    noise_seed: int = 7
    step_noise_draws: int = 8
    overshoot_noise_z: float = 2.0
    backoff: tuple = (0.5, 0.25)
    jit: bool = True
    jit_derivatives: bool = True
    pid_only: object = "start"
    hessian: str = "limited-memory"
    feedforward: bool = True
    integral_error_limit: float | None = None
    solver: str = "minimax"
    minimax_starts: tuple = ((0.85, 1.0, 0.85, 1.0),)
    minimax_iter: int = 40

    def __post_init__(self):
        for name in ("frequency", "step_height", "step_time", "step_duration",
                     "settle_time", "settle_band"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise StagectlInputError(f"{name}={v} must be a finite number > 0")
        if not self.hi > self.lo >= 0:
            raise StagectlInputError(f"sinusoid range {self.lo}..{self.hi} m: need 0 <= lo < hi")
        if not 0 <= self.max_overshoot < 1:
            raise StagectlInputError(f"max_overshoot={self.max_overshoot} must be in [0, 1)")
        if self.step_time + self.settle_time >= self.step_duration:
            raise StagectlInputError("step_time + settle_time must lie inside step_duration")
        if not (isinstance(self.step_noise_draws, (int, np.integer)) and self.step_noise_draws >= 1):
            raise StagectlInputError(f"step_noise_draws={self.step_noise_draws} must be a whole "
                                     "number >= 1")
        if not (math.isfinite(self.overshoot_noise_z) and self.overshoot_noise_z >= 0):
            raise StagectlInputError(f"overshoot_noise_z={self.overshoot_noise_z} must be a finite "
                                     "number >= 0")
        e = self.integral_error_limit
        if e is not None and not (math.isfinite(e) and e >= 0):
            raise StagectlInputError(f"integral_error_limit={e} must be a finite number >= 0 "
                                     "(0: none) or None (the stage's)")
        if self.solver not in ("minimax", "ipopt"):
            raise StagectlInputError(f"solver={self.solver!r} must be 'minimax' or 'ipopt'")
        if not (isinstance(self.minimax_iter, (int, np.integer))
                and not isinstance(self.minimax_iter, bool) and self.minimax_iter >= 1):
            raise StagectlInputError(f"minimax_iter={self.minimax_iter!r} must be a whole "
                                     "number >= 1")
        try:
            fac = np.asarray(self.minimax_starts, dtype=float)
        except (TypeError, ValueError):
            fac = None
        if (fac is None or fac.ndim != 2 or fac.shape[0] < 1 or fac.shape[1] != 4
                or not np.all(np.isfinite(fac)) or not np.all(fac > 0)):
            raise StagectlInputError(f"minimax_starts={self.minimax_starts!r}: one or more "
                                     "(kp, ki, kd, tf) factors, finite and > 0")
        if self.hessian not in ("limited-memory", "exact"):
            raise StagectlInputError(f"hessian={self.hessian!r} must be 'limited-memory' or "
                                     "'exact'")
        if not (isinstance(self.decimate, (int, np.integer)) and self.decimate >= 1):
            raise StagectlInputError(f"decimate={self.decimate} must be a whole number >= 1")
        if len(self.bounds) != 4 or any(not lo <= hi for lo, hi in self.bounds):
            raise StagectlInputError("bounds: four (lo, hi) pairs for kp, ki, kd, tf")

    @property
    def kind(self) -> str:
        """The controller structure tuned (``"pid+ff"`` or ``"pid"``)."""
        return "pid+ff" if self.feedforward else "pid"

    @property
    def label(self) -> str:
        """``"PID+FF"`` or ``"PID alone"`` (progress and report text)."""
        return "PID+FF" if self.feedforward else "PID alone"

    def held_integral_error_limit(self, p) -> float:
        """The integrator input limit the tuning holds [m] (0: none).

        Parameters
        ----------
        p : PztStageParams
            The stage (its ``[control] integral_error_limit`` when the problem gives none).
        """
        e = self.integral_error_limit
        return float(p.control.integral_error_limit if e is None else e)

    def pid_alone_limit(self, start_figure) -> float | None:
        """The limit on the PID alone's max error on the nominal sinusoid the problem
        poses (:attr:`pid_only`) [% of range].

        Parameters
        ----------
        start_figure : callable
            ``start_figure()``: the start gains' figure, called for ``pid_only="start"``
            only.

        Returns
        -------
        float or None
            None when there is no limit (``pid_only`` None, or the PID alone is what is
            tuned).
        """
        if not self.feedforward or self.pid_only is None:
            return None
        return start_figure() if self.pid_only == "start" else float(self.pid_only)

    @property
    def sine_duration(self) -> float:
        """Rolled-out time of the sinusoid [s]."""
        return 1.0 / self.frequency if self.duration is None else float(self.duration)

    def reference(self, t):
        """The sinusoid at times ``t`` [s] -> [m].

        Parameters
        ----------
        t : float or ndarray
            Times [s].
        """
        return self.lo + (self.hi - self.lo) * 0.5 * (1.0 - np.cos(2 * np.pi * self.frequency * t))

    def step_reference(self, t):
        """The step at times ``t`` [s] -> [m].

        Parameters
        ----------
        t : float or ndarray
            Times [s].
        """
        return np.where(np.asarray(t) >= self.step_time, self.step_height, 0.0)

    def to_dict(self) -> dict:
        """The problem as plain numbers (for the gains file and JSON)."""
        d = dataclasses.asdict(self)
        d["starts"] = [list(s) for s in self.starts]
        d["bounds"] = [list(b) for b in self.bounds]
        d["backoff"] = list(self.backoff)
        d["minimax_starts"] = [list(s) for s in self.minimax_starts]
        return d


@dataclass
class PztTuningResult:
    """Outcome of :meth:`PztPidTuner.tune`.

    Attributes
    ----------
    gains : PztGains
        The gains kept.
    cost : float
        Surrogate objective at the gains (worst max error + weighted RMS, % of range).
    surrogate : dict
        Per-scenario max and RMS errors (% of range), the step's overshoot (%) and
        largest error after the settling time (% of the step), peak voltage (V) of the
        rolled-out loop.
    solver_status : str
        IPOPT's return status of the kept start (the minimax solver: why it stopped).
    iterations : int
        IPOPT iterations (the minimax solver: its steps) over all starts.
    starts : list of dict
        Every start's gains, status and cost.
    seconds : float
        Wall time [s].
    binding : list of str
        Constraints active at the solution (or violated, when infeasible).
    """

    gains: PztGains
    cost: float
    surrogate: dict
    solver_status: str
    iterations: int
    starts: list
    seconds: float
    binding: list



class _LinearProgramFailed(RuntimeError):
    """A minimax step's linear program has no solution (its message)."""

def overshoot_bound(overshoots, z: float):
    """The overshoot the limit holds for: the mean plus ``z`` sample standard deviations
    of the overshoots of the step's sensor-noise draws (the largest when ``z`` is 0 or
    there is one draw); numbers or CasADi expressions (the rolled-out loop's and the
    simulator's figure are this one formula).

    Parameters
    ----------
    overshoots : sequence
        Overshoot of each draw [%].
    z : float
        Standard deviations above the mean (:attr:`PztTuningProblem.overshoot_noise_z`) [1].
    """
    import functools

    import casadi as ca

    K = len(overshoots)
    if z == 0 or K == 1:
        return functools.reduce(ca.fmax, overshoots)
    mean = sum(overshoots) / K
    var = sum((o - mean) ** 2 for o in overshoots) / (K - 1)
    return mean + z * ca.sqrt(var + 1e-12)


def feedforward_voltages(model, reference, *, u_limits) -> np.ndarray:
    """Voltages the inverse-Preisach feed-forward gives for a reference sequence.

    The same object the controllers run
    (:class:`~stagectl.stages.pzt_xy.feedforward.InverseFeedforward`), from its reset,
    one tick per sample (its inverse run over the whole sequence at once).

    Parameters
    ----------
    model : PreisachModel
        The identified model [V -> m].
    reference : array_like
        Desired displacement per tick [m].
    u_limits : (float, float)
        Voltage limits [V].
    """
    from .feedforward import InverseFeedforward

    ff = InverseFeedforward(model, u_limits=u_limits)
    ff.reset()
    return ff.inverse.run(np.asarray(reference, dtype=float))


# ----------------------------------------------------------------------------- rollout

def _scenario_matrices(p, fp, dt: float) -> dict:
    """Numbers of one scenario's actuator and stage, as the simulator runs them."""
    import control as ct

    from ...nonlinear.elements import amplifier_ad_bd
    from .plants import _stack_thresholds, pzt_actuator, pzt_flexure_plant

    act = pzt_actuator(p, dt)
    Aa, Ba = amplifier_ad_bd(act.amplifier.natural_frequency, act.amplifier.damping_ratio, dt)
    plant = pzt_flexure_plant(fp, p, noise=False)
    sysx = ct.ss(plant.sys.A, plant.sys.B[:, :1], plant.sys.C[:1, :], 0)
    d = ct.c2d(sysx, dt, "zoh")
    sp = p.stack
    r, w = _stack_thresholds(sp.operators, sp.max_threshold, sp.threshold_decay)
    taus = p.creep.tau_min * 10.0 ** np.arange(p.creep.decades)
    hp = p.hysteresis
    return {"As": np.asarray(d.A), "Bs": np.asarray(d.B).ravel(), "Cs": np.asarray(d.C).ravel(),
            "Aa": np.asarray(Aa), "Ba": np.asarray(Ba), "r": r, "w": w, "P0": float(np.sum(w * r)),
            "stroke": hp.free_stroke, "s": sp.static_fraction, "ka": sp.asymmetry,
            "tau": sp.rate_time, "gamma": p.creep.per_decade, "ca": np.exp(-dt / taus),
            "v_min": act.v_min, "v_max": act.v_max, "h_min": hp.voltage_min,
            "h_max": hp.voltage_max}


#: scenario numbers carried through the rolled-out state, in this order (sizes from
#: the stage: ``ns`` stage states, ``npl`` plays, ``nc`` creep lags)
_THETA_SCALARS = ("P0", "stroke", "s", "ka", "tau", "gamma", "v_min", "v_max", "h_min", "h_max")


def _theta(m: dict) -> np.ndarray:
    """One scenario's numbers as a flat vector (see :data:`_THETA_SCALARS`)."""
    return np.concatenate([m["As"].ravel(), m["Bs"], m["Cs"], m["Aa"].ravel(), m["Ba"], m["r"],
                           m["w"], m["ca"], [m[k] for k in _THETA_SCALARS]])


def _tick_function(ns: int, npl: int, nc: int, dt: float, u_limits, jit: bool = False,
                   integral_error_limit: float = math.inf, jit_derivatives: bool = True,
                   sensitivities: bool = False):
    """CasADi function of one tick: ``(z, [r, u_ff, noise]) -> (z+, [y, u_cmd, u])``.

    ``z`` is the loop state (stage, amplifier, plays, previous normalised input,
    creep lags, PID), then the gains ``(kp, ki, kd, tf)`` and the scenario's numbers
    (:func:`_theta`), both carried unchanged, so one function rolls out every
    scenario and the gains' derivatives flow through the state.  The PID's integrator
    input is clipped to ``+-integral_error_limit`` [m] (infinite: none), as
    :class:`~stagectl.control.pid.DiscretePID` clips it.  With ``jit`` the function
    (and, with ``jit_derivatives``, its derivatives) is compiled with the system C
    compiler (:func:`stagectl.tuning.jit.casadi_jit_options`).
    """
    import casadi as ca

    from ...tuning.pid import casadi_pid_step

    nx = ns + 2 + npl + 1 + nc + 4
    nth = ns * ns + 2 * ns + 4 + 2 + 2 * npl + nc + len(_THETA_SCALARS)
    zz = ca.SX.sym("z", nx + 4 + nth)
    inp = ca.SX.sym("inp", 3)
    r, uff, noise = inp[0], inp[1], inp[2]
    x, g, th = zz[:nx], zz[nx:nx + 4], zz[nx + 4:]
    cut = np.cumsum([0, ns * ns, ns, ns, 4, 2, npl, npl, nc])
    As = ca.reshape(th[cut[0]:cut[1]], ns, ns).T          # row-major ravel
    Bs, Cs = th[cut[1]:cut[2]], th[cut[2]:cut[3]]
    Aa, Ba = ca.reshape(th[cut[3]:cut[4]], 2, 2).T, th[cut[4]:cut[5]]
    thr, w, lag = th[cut[5]:cut[6]], th[cut[6]:cut[7]], th[cut[7]:cut[8]]
    P0, stroke, s, ka, tau, gamma, v_min, v_max, h_min, h_max = (
        th[cut[8] + i] for i in range(len(_THETA_SCALARS)))
    i = 0
    xs = x[i:i + ns]; i += ns                       # noqa: E702
    xa = x[i:i + 2]; i += 2                         # noqa: E702
    z = x[i:i + npl]; i += npl                      # noqa: E702
    a_prev = x[i]; i += 1                           # noqa: E702
    cr = x[i:i + nc]; i += nc                       # noqa: E702
    pid = x[i:i + 4]
    lo, hi = float(u_limits[0]), float(u_limits[1])
    y = ca.dot(Cs, xs)
    u_pid, _, pid_n = casadi_pid_step(pid, g, r, y + noise, dt=dt, u_min=lo - uff,
                                      u_max=hi - uff, integral_error_limit=integral_error_limit)
    u_cmd = uff + u_pid
    u = ca.fmin(ca.fmax(u_cmd, lo), hi)
    # actuator (PztActuator.step): rails, stack hysteresis, creep, amplifier update
    v = ca.fmin(ca.fmax(xa[0], v_min), v_max)
    a = (ca.fmin(ca.fmax(v, h_min), h_max) - h_min) / (h_max - h_min)
    sc = 1.0 + tau * ca.fabs(a - a_prev) / dt
    zn = ca.fmin(ca.fmax(z, a - thr * sc), a + thr * sc)
    P = ca.dot(w, zn)
    dh = stroke * ((1.0 - s) * (P - P0) + s * (a + ka * a * (1.0 - a)))
    d = dh + gamma * ca.sum1(cr)
    crn = lag * cr + (1.0 - lag) * dh
    xan = ca.mtimes(Aa, xa) + Ba * u
    xsn = ca.mtimes(As, xs) + Bs * d
    zn_all = ca.vertcat(xsn, xan, zn, a, crn, pid_n, g, th)
    out = ca.vertcat(y, u_cmd, u)
    import shutil

    from ...tuning.jit import casadi_jit_options

    # the JIT needs the system C compiler; without one the function runs interpreted
    opts = (casadi_jit_options("stagectl_pzt_jit", derivatives=jit_derivatives)
            if jit and shutil.which("gcc") else {})
    if not sensitivities:
        return ca.Function("pzt_tick", [zz, inp], [zn_all, out], opts), nx
    # forward sensitivities to the gains carried in the state: S = d(loop state)/d(gains)
    # (nx x 4, column-major after z), S+ = (dx+/dx) S + dx+/dg, and the outputs'
    # derivatives (dy/dg, du_cmd/dg, du/dg, column-major after the outputs): the
    # directional derivatives CasADi's forward mode forms, one tick at a time
    S = ca.SX.sym("S", nx, 4)
    xg = zz[:nx + 4]
    seed = ca.vertcat(S, ca.SX.eye(4))
    Sn = ca.jtimes(zn_all[:nx], xg, seed)
    dout = ca.jtimes(out, xg, seed)
    return ca.Function("pzt_tick_sens", [ca.vertcat(zz, ca.vec(S)), inp],
                       [ca.vertcat(zn_all, ca.vec(Sn)), ca.vertcat(out, ca.vec(dout))],
                       casadi_jit_options("stagectl_pzt_sens_jit") if opts else {}), nx


def _initial_state(m: dict, nx: int) -> np.ndarray:
    """Loop state at rest at 0 V (plays as :meth:`StackHysteresis.reset` leaves them,
    the PID's first-sample flag set)."""
    ns, npl = m["As"].shape[0], m["r"].size
    x0 = np.zeros(nx)
    x0[ns + 2:ns + 2 + npl] = m["r"]
    x0[-1] = 1.0
    return x0


def _rollout(f, n: int, block: int = 50, cache: dict | None = None):
    """``f`` rolled out over ``n`` ticks as nested ``mapaccum`` (inner blocks of
    ``block`` ticks: far quicker to build and differentiate than one long one).

    ``cache``: a dict keeping the inner block, shared by rollouts of several lengths.

    Returns ``(function, padded length)``; pad the inputs to that length and keep the
    first ``n`` outputs.
    """
    cache = {} if cache is None else cache
    if "block" not in cache:
        cache["block"] = f.mapaccum("block", block)
    outer = -(-int(n) // block)
    return cache["block"].mapaccum("rollout", outer), outer * block


def _padded(a: np.ndarray, n: int) -> np.ndarray:
    """Columns of ``a`` repeated from the last one up to ``n`` columns."""
    if a.shape[1] >= n:
        return a
    return np.hstack([a, np.repeat(a[:, -1:], n - a.shape[1], axis=1)])


def _rollouts_callback():
    """The class :class:`_Rollouts` (defined on first use: it derives from
    :class:`casadi.Callback`, and casadi is imported lazily)."""
    global _Rollouts
    if _Rollouts is not None:
        return _Rollouts
    import casadi as ca

    class Unary(ca.Callback):
        """A callback of one input and one output, with the sparsity of ``self._f``."""

        def __init__(self, name, f):
            ca.Callback.__init__(self)
            self._f = f
            self.construct(name, {})

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return self._f.sparsity_in(0)

        def get_sparsity_out(self, i):
            return self._f.sparsity_out(0)

    class Rollouts(Unary):
        """A vector function of the gains given by two CasADi functions, its value and
        its Jacobian (the sensitivity rollout), so that the NLP built on it does not
        differentiate the rollout graph."""

        def __init__(self, name, value, jacobian):
            self._value, self._jacobian = value, jacobian
            Unary.__init__(self, name, value)

        def eval(self, arg):
            return [self._value(arg[0])]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            x = ca.MX.sym("x", self._value.sparsity_in(0))
            y = ca.MX.sym("y", self._value.sparsity_out(0))
            if self._jac_cb is None:
                self._jac_cb = Jacobian(name + "_rollout", self._jacobian)
            return ca.Function(name, [x, y], [self._jac_cb(x)], inames, onames, opts)

        _jac_cb = None

    class Jacobian(Unary):
        """The rollout's Jacobian, the last one kept (IPOPT asks for it again for the
        Hessian); its own derivative is taken as zero: the Hessian of the Lagrangian
        is then the Gauss-Newton one (the rollout linearised, the functions of its
        positions, squares, RMS, maxima, differentiated twice)."""

        def __init__(self, name, jacobian):
            self._jacobian, self._last = jacobian, (None, None)
            Unary.__init__(self, name, jacobian)

        def eval(self, arg):
            x = np.asarray(arg[0]).ravel()
            if self._last[0] is None or not np.array_equal(self._last[0], x):
                self._last = (x.copy(), self._jacobian(arg[0]))
            return [self._last[1]]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            x = ca.MX.sym("x", self._jacobian.sparsity_in(0))
            o = ca.MX.sym("o", self._jacobian.sparsity_out(0))
            zero = ca.MX(ca.Sparsity(o.numel(), x.numel()))
            return ca.Function(name, [x, o], [zero], inames, onames, opts)

    _Rollouts = Rollouts
    return Rollouts


_Rollouts = None

#: ticks per block of the minimax solver's rollouts (a block per CasADi call)
_NUMERIC_BLOCK = 500
#: the minimax solver stops when its trust region is below this relative half-width [1]
_MIN_BOX = 1e-3
#: weight of a constraint's excess in the simulator cost and the minimax solver's
#: penalised cost [1 per % of range, per %]
_PENALTY = 100.0
#: weight of a constraint's excess when the IPOPT path ranks its grid of starts [1]
_START_PENALTY = 10.0


class PztPidTuner:
    """Tune the PZT PID (with the inverse feed-forward) over plant scenarios.

    Parameters
    ----------
    params : PztStageParams
        Nominal PZT stage parameters.
    model : PreisachModel
        The compensator's identified hysteresis model (fixed during tuning).
    problem : PztTuningProblem
        Objective and constraints.
    scenarios : sequence of PztScenario
        Plant scenarios (the first should be nominal; the step constraints use it).
    flexure : FlexureStageParams, optional
        Nominal flexure stage; None: the flexure model file ``params`` names.
    progress : callable, optional
        ``progress(line)`` for progress lines.
    """

    def __init__(self, params, model, problem: PztTuningProblem, scenarios, *, flexure=None,
                 progress=None):
        from .params import load_pzt_flexure

        self.p = params
        self.fp = flexure if flexure is not None else load_pzt_flexure(params)
        self.model = model
        self.problem = problem
        self.scenarios = list(scenarios) or [PztScenario({})]
        self.progress = progress or (lambda line: None)
        self.dt = 1.0 / params.control.sample_rate
        self.u_limits = (0.0, params.control.voltage_limit)

    def _sequences(self):
        pr, dt = self.problem, self.dt
        ts = np.arange(int(round(pr.sine_duration / dt)) + 1) * dt
        rs = pr.reference(ts)
        tt = np.arange(int(round(pr.step_duration / dt)) + 1) * dt
        rt = pr.step_reference(tt)
        std = self.p.sensor.noise_std
        # the sensor noise simulate() draws for the one noisy measurement of the X loop
        # (stagectl.sim: rng.standard_normal((1, ticks, 1)) * std), with the seeds
        # simulator_cost runs the sinusoids and the step draws with
        def sim_noise(seed, n):
            return np.random.default_rng(seed).standard_normal(n) * std
        noise = [sim_noise(pr.noise_seed, ts.size) for _ in self.scenarios]
        if pr.feedforward:
            us = feedforward_voltages(self.model, rs, u_limits=self.u_limits)
            ut = feedforward_voltages(self.model, rt, u_limits=self.u_limits)
        else:
            us, ut = np.zeros(ts.size), np.zeros(tt.size)
        return (ts, rs, us,
                noise, tt, rt, ut,
                [sim_noise(pr.noise_seed + 1 + k, tt.size)
                 for k in range(max(1, pr.step_noise_draws))])

    def _run_setup(self):
        """The rolled-out runs both solvers pose (:meth:`build`, :meth:`_numeric_setup`):
        the sinusoid on every scenario, the step on its noise draws and the PID alone on
        the nominal sinusoid (both on the nominal plant), in the order of the position
        vector (:meth:`_parts`).  Sets the gains' scale, the sinusoid's reference and
        range, the run lengths and the settling ticks.

        Returns
        -------
        (runs, dims, integral_error_limit)
            ``runs``: per run the scenario's matrices (:func:`_scenario_matrices`) and
            its inputs ``[r; u_ff; noise]`` (3 x ticks); ``dims``: the tick's
            ``(ns, npl, nc)``; the PID's integrator input limit (:func:`_tick_function`).
        """
        pr = self.problem
        ts, rs, us, ns_, tt, rt, ut, nt_ = self._sequences()
        g0 = PztGains.from_params(self.p).as_array()
        self._scale = np.where(g0 > 0, g0, 1.0)
        ms = [_scenario_matrices(*sc.apply(self.p, self.fp), self.dt) for sc in self.scenarios]
        m0 = ms[0]
        runs = ([(m, np.vstack([rs, us, nk])) for m, nk in zip(ms, ns_)]
                + [(m0, np.vstack([rt, ut, nk])) for nk in nt_]
                + [(m0, np.vstack([rs, 0 * us, ns_[0]]))])
        self._rs, self._span = rs, pr.hi - pr.lo
        self._N, self._Nt, self._S, self._K = ts.size, tt.size, len(ms), len(nt_)
        self._late = np.flatnonzero(tt >= pr.step_time + pr.settle_time - 1e-12)
        dims = (m0["As"].shape[0], m0["r"].size, m0["ca"].size)
        return runs, dims, pid_error_limit(pr.held_integral_error_limit(self.p))

    def _parts(self, v):
        """The rows of ``v`` (the runs' positions one after the other, or rows of their
        Jacobian; numbers or CasADi) per run (:meth:`_run_setup`): the sinusoids (a list,
        ``N`` ticks each), the step draws (a list, ``Nt`` each), the PID alone (``N``)."""
        N, Nt, S, K = self._N, self._Nt, self._S, self._K
        a = S * N + K * Nt
        return ([v[j * N:(j + 1) * N] for j in range(S)],
                [v[S * N + k * Nt:S * N + (k + 1) * Nt] for k in range(K)], v[a:a + N])

    def build(self):
        """Build the NLP.

        Returns
        -------
        (solver, diag, gfun)
            The IPOPT solver over ``[gains / scale, epsilon, rho_1..rho_S]``, a function
            of the scaled gains giving the per-scenario max and RMS errors, the peak
            voltage and the step's overshoot and late error, and the constraint function.
        """
        import casadi as ca

        pr = self.problem
        runs_in, (ns, npl, nc), e_lim = self._run_setup()
        scale, rs, span = self._scale, self._rs, self._span
        S, K, N, Nt = self._S, self._K, self._N, self._Nt
        gs = ca.MX.sym("gs", 4)
        eps = ca.MX.sym("eps")
        rho = ca.MX.sym("rho", S)
        g = gs * ca.DM(scale)
        f, nx = _tick_function(ns, npl, nc, self.dt, self.u_limits, jit=pr.jit,
                               integral_error_limit=e_lim, jit_derivatives=pr.jit_derivatives)
        inner = {}
        rolls = {n: _rollout(f, n, cache=inner) for n in (N, Nt)}
        runs, outs = [], []         # (initial state, padded inputs, ticks): IPOPT's rollouts
        for m, inp in runs_in:
            n = inp.shape[1]
            roll, n_pad = rolls[n]
            z0 = ca.vertcat(ca.DM(_initial_state(m, nx)), g, ca.DM(_theta(m)))
            inp = ca.DM(_padded(inp, n_pad))
            runs.append((z0, inp, n))
            outs.append(roll(z0, inp)[1][:, :n])
        errs, rms, ucmds = [], [], []
        for out in outs[:S]:
            e = 100.0 * (out[0, :] - ca.DM(rs).T) / span
            errs.append(e)
            rms.append(ca.sqrt(ca.sum2(e ** 2) / N))
            ucmds.append(out[1, :])
        # the step on ``step_noise_draws`` noise draws: its overshoot moves +-0.2 % with it
        ysteps = [out[0, :] for out in outs[S:S + K]]
        # the PID alone (no feed-forward) on the nominal sinusoid: the same gains run
        # the thesis's PID experiment, whose figure the tuning must not worsen
        out_p = outs[-1]
        e_pid = 100.0 * (out_p[0, :] - ca.DM(rs).T) / span
        # IPOPT's constraints are formed from the positions of these runs, one vector
        # Y(gains) whose Jacobian the sensitivity rollout gives (the same derivative as
        # CasADi's forward mode through the nested mapaccum, whose graph takes seconds
        # to build): the diagnostics below keep the direct expressions
        fs, _ = _tick_function(ns, npl, nc, self.dt, self.u_limits, jit=pr.jit,
                               integral_error_limit=e_lim, sensitivities=True)
        inner_s = {}
        sens = {n: _rollout(fs, n, cache=inner_s)[0] for n in {N, Nt}}
        zs = ca.DM.zeros(4 * nx)
        yv = ca.vertcat(*[out[0, :].T for out in outs])
        jv = ca.vertcat(*[ca.mtimes(sens[n](ca.vertcat(z0, zs), inp)[1][3:15:3, :n].T,
                                    ca.diag(ca.DM(scale))) for z0, inp, n in runs])
        cb = _rollouts_callback()("pzt_rollouts", ca.Function("Y", [gs], [yv]),
                       ca.Function("dY", [gs], [jv]))
        Y = cb(gs)
        sin_y, steps_y, pid_y = self._parts(Y)
        errs_n = [100.0 * (y.T - ca.DM(rs).T) / span for y in sin_y]
        rms_n = [ca.sqrt(ca.sum2(e ** 2) / N) for e in errs_n]
        ysteps_n = [y.T for y in steps_y]
        e_pid_n = 100.0 * (pid_y.T - ca.DM(rs).T) / span
        H = pr.step_height
        ystep = ca.vertcat(*ysteps)                   # one row per noise draw
        late = self._late
        dec = np.arange(0, N, pr.decimate)
        os_bound = overshoot_bound([100.0 * (ca.mmax(ys) / H - 1.0) for ys in ysteps],
                                   pr.overshoot_noise_z)
        # the NLP's pieces: the constraints on the ticks given (:meth:`_nlp`)
        self._nlp_parts = {"gs": gs, "eps": eps, "rho": rho, "errs": errs_n, "rms": rms_n,
                           "ysteps": ysteps_n, "e_pid": e_pid_n}
        self._yfun = cb                 # (a Callback lives while referenced)
        full = {"sine": [dec] * S, "pid": dec, "late": [late] * len(ysteps)}
        solver, gfun, self._lbg, self._ubg, self._names = self._nlp(full)
        diag = ca.Function("diag", [gs], [ca.vertcat(*[ca.mmax(ca.fabs(e)) for e in errs]),
                                          ca.vertcat(*rms),
                                          ca.mmax(ca.vertcat(*[ca.mmax(u) for u in ucmds])),
                                          100.0 * (ca.mmax(ystep) / H - 1.0),
                                          100.0 * ca.mmax(ca.fabs(ystep[:, late] - H)) / H,
                                          ca.mmax(ca.fabs(e_pid[dec])), os_bound])
        # the grid of starts is scored on the nominal plant only
        diag0 = ca.Function("diag0", [gs], [ca.mmax(ca.fabs(errs[0])), rms[0], ca.mmax(ucmds[0]),
                                            100.0 * (ca.mmax(ystep) / H - 1.0),
                                            100.0 * ca.mmax(ca.fabs(ystep[:, late] - H)) / H,
                                            ca.mmax(ca.fabs(e_pid[dec])), os_bound])
        self._diag0 = diag0
        return solver, diag, gfun

    def _nlp(self, ticks: dict):
        """IPOPT over ``[gains / scale, epsilon, rho_1..rho_S]`` with the max-error,
        PID-alone and settling constraints on the ticks given (the PID alone's bound
        infinite: :meth:`tune` sets it in ``ubg``).

        Parameters
        ----------
        ticks : dict
            ``"sine"``: per scenario the sinusoid's ticks in the max-error constraints;
            ``"pid"``: the PID alone's; ``"late"``: per step draw the settling ticks.

        Returns
        -------
        (solver, gfun, lbg, ubg, names)
        """
        import casadi as ca

        pr, q = self.problem, self._nlp_parts
        eps, rho, S, H = q["eps"], q["rho"], len(q["errs"]), pr.step_height
        # epigraphs: the objective is linear, every derivative comes from the
        # constraints' Jacobian (the sensitivity rollout over the four gains)
        J = eps + pr.rms_weight * ca.sum1(rho) / S
        cons, lbg, ubg, names = [], [], [], []

        def add(expr, hi, name):
            cons.append(expr)
            n = expr.numel()
            lbg.append(np.full(n, -np.inf))
            ubg.append(np.full(n, hi))
            names.extend([name] * n)

        for j, e in enumerate(q["errs"]):
            add((e[ticks["sine"][j]] ** 2).T - eps ** 2, 0.0, "max tracking error")
            add(q["rms"][j] - rho[j], 0.0, "rms tracking error")
        ysteps = q["ysteps"]
        if pr.overshoot_noise_z > 0:
            add(overshoot_bound([100.0 * (ca.mmax(ys) / H - 1.0) for ys in ysteps],
                                pr.overshoot_noise_z), 100.0 * pr.max_overshoot, "step overshoot")
        for k, ys in enumerate(ysteps):
            if pr.overshoot_noise_z == 0:
                add((100.0 * (ys / H - 1.0)).T, 100.0 * pr.max_overshoot, "step overshoot")
            add(((ys[ticks["late"][k]] - H) / (pr.settle_band * H)).T ** 2, 1.0, "step settling")
        add((q["e_pid"][ticks["pid"]] ** 2).T, np.inf, "PID-only tracking error")
        xv = ca.vertcat(q["gs"], eps, rho)
        g = ca.vertcat(*cons)
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                "ipopt.max_iter": int(pr.max_iter), "ipopt.tol": 1e-6,
                "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 3,
                "ipopt.hessian_approximation": pr.hessian}
        solver = ca.nlpsol("pzt_pid_tune", "ipopt", {"x": xv, "f": J, "g": g}, opts)
        return (solver, ca.Function("g", [xv], [g]), np.concatenate(lbg), np.concatenate(ubg),
                names)

    def _set_pid_limit(self, start_figure):
        """The PID alone's limit of the rolled-out problem [% of range] (infinite: none):
        :meth:`PztTuningProblem.pid_alone_limit` with the start gains' rolled-out figure
        ``start_figure()``."""
        lim = self.problem.pid_alone_limit(start_figure)
        self._pid_limit = math.inf if lim is None else lim

    def _scaled_starts(self, g_start, factors):
        """The scaled gain bounds ``(lb, ub)`` (:attr:`PztTuningProblem.bounds` over the
        scale) and the scaled starts, ``g_start`` times each of ``factors`` clipped to
        them."""
        lb = np.array([b[0] for b in self.problem.bounds]) / self._scale
        ub = np.array([b[1] for b in self.problem.bounds]) / self._scale
        return lb, ub, [np.clip(g_start * np.asarray(f, dtype=float) / self._scale, lb, ub)
                        for f in factors]

    def _surrogate(self, diag, gains: np.ndarray) -> dict:
        mx, rms, up, os_, late, pid, osb = (np.asarray(v).ravel()
                                            for v in diag(gains / self._scale))
        return {"max_error_pct": [float(v) for v in mx], "rms_error_pct": [float(v) for v in rms],
                "worst_max_error_pct": float(mx.max()), "mean_rms_error_pct": float(rms.mean()),
                "peak_voltage_V": float(up[0]), "step_overshoot_pct": float(os_[0]),
                "step_overshoot_bound_pct": float(osb[0]),
                "step_late_error_pct": float(late[0]),
                "pid_only_max_error_pct": float(pid[0])}

    def _penalised(self, s: dict, weight: float, voltage: bool = False) -> float:
        """The penalised cost of the surrogate figures ``s``: worst max error + weighted
        mean RMS error + ``weight *`` each constraint's excess (overshoot bound [%], late
        error [% of the step] beyond the settling band, with ``voltage`` the peak voltage
        beyond the limit [% of it], the PID alone's max error beyond its limit).

        The IPOPT path ranks its grid of starts with ``weight`` :data:`_START_PENALTY` and
        the voltage; the minimax solver's merit (:meth:`_merit`) is ``weight``
        :data:`_PENALTY` without it, :func:`simulator_cost`'s figure where the
        constraints hold.
        """
        pr = self.problem
        lim = self._pid_limit
        ex = (max(s["step_overshoot_bound_pct"] - 100.0 * pr.max_overshoot, 0.0)
              + max(s["step_late_error_pct"] - 100.0 * pr.settle_band, 0.0))
        if voltage:
            ex += max(s["peak_voltage_V"] / self.u_limits[1] - 1.0, 0.0) * 100
        ex += max(s["pid_only_max_error_pct"] - lim, 0.0) if math.isfinite(lim) else 0.0
        return s["worst_max_error_pct"] + pr.rms_weight * s["mean_rms_error_pct"] + weight * ex

    def tune(self, start: PztGains | None = None) -> PztTuningResult:
        """Solve from the best starts of a coarse grid; keep the feasible one of least cost.

        The grid (the problem's ``starts``, factors on ``start``) is scored on the
        rolled-out loop with the constraint excess penalised; IPOPT starts from the
        ``n_starts`` best.

        Parameters
        ----------
        start : PztGains, optional
            Gains the start factors multiply; default the model file's.

        Raises
        ------
        StagectlInputError
            No start reaches a point meeting the constraints (the message names the
            binding ones).
        """
        t0 = time.perf_counter()
        pr = self.problem
        self.progress(f"pzt-xy {pr.label}: building the rolled-out loop ({len(self.scenarios)} "
                      f"scenarios, {pr.sine_duration:g} s sinusoid + {pr.step_duration:g} s "
                      "step)")
        if pr.solver == "minimax":
            return self._tune_minimax(start, t0)
        solver, diag, _ = self.build()
        S = len(self.scenarios)
        g_start = (start or PztGains.from_params(self.p)).as_array()
        self._set_pid_limit(
            lambda: self._surrogate(self._diag0, g_start)["pid_only_max_error_pct"])
        sel = np.array([n == "PID-only tracking error" for n in self._names])
        self._ubg[sel] = self._pid_limit ** 2 if math.isfinite(self._pid_limit) else np.inf
        lb, ub, x0s = self._scaled_starts(g_start, pr.starts)
        grid = []
        for x0 in x0s:
            s0 = self._surrogate(self._diag0, x0 * self._scale)
            grid.append((self._penalised(s0, _START_PENALTY, voltage=True), x0, s0))
        grid.sort(key=lambda q: q[0])
        self.progress(f"  {len(grid)} grid starts scored on the nominal plant in {time.perf_counter() - t0:.1f} s; "
                      f"best penalised cost {grid[0][0]:.3f}")
        if pr.rescore_starts > 0 and S > 1:
            # the objective is the worst case over the scenarios: the best nominal
            # starts are ranked again on all of them
            top = []
            for _, x0, _ in grid[:int(pr.rescore_starts)]:
                s1 = self._surrogate(diag, x0 * self._scale)
                top.append((self._penalised(s1, _START_PENALTY, voltage=True), x0, s1))
            grid = sorted(top, key=lambda q: q[0]) + grid[int(pr.rescore_starts):]
            self.progress(f"  best {len(top)} ranked on all {S} scenarios "
                          f"({time.perf_counter() - t0:.1f} s): best penalised cost {grid[0][0]:.3f}")
        runs, iters = [], 0
        chosen = grid[:max(1, int(pr.n_starts))]
        for j, (_, x0, _) in enumerate(chosen):
            cur = self._assess(diag, x0)
            cur.update(start=[float(v) for v in x0 * self._scale], source="grid", rounds=[])
            rho = pr.trust_region
            for k in range(int(pr.rounds)):
                # IPOPT inside a box around the current point (the step response is
                # sensitive to the gains: the linearisation holds only nearby)
                lbx = np.maximum(lb, cur["x"] / rho)
                ubx = np.minimum(ub, cur["x"] * rho)
                xi = np.concatenate([cur["x"], [1.02 * cur["surrogate"]["worst_max_error_pct"]],
                                     1.02 * np.asarray(cur["surrogate"]["rms_error_pct"])])
                sol = solver(x0=xi, lbx=np.concatenate([lbx, np.zeros(1 + S)]),
                             ubx=np.concatenate([ubx, np.full(1 + S, np.inf)]),
                             lbg=self._lbg, ubg=self._ubg)
                st = solver.stats()
                iters += int(st.get("iter_count", 0))
                cand = self._assess(diag, np.asarray(sol["x"]).ravel()[:4])
                if cur["feasible"] and not cand["feasible"]:
                    # a round cut short by max_iter ends at an interior-point iterate that
                    # may cross a constraint it approaches (typically the overshoot by a
                    # few hundredths of a percent): back off towards the feasible point
                    for a in pr.backoff:
                        trial = self._assess(diag, cur["x"] + a * (cand["x"] - cur["x"]))
                        if trial["feasible"]:
                            cand = dict(trial, backoff=a)
                            break
                better = ((cand["feasible"] and (not cur["feasible"]
                                                 or cand["cost"] < cur["cost"] - 1e-4))
                          or (not cur["feasible"] and cand["violation"] < cur["violation"]))
                cur["rounds"].append({"status": st["return_status"], "box": rho,
                                      "backoff": cand.get("backoff", 1.0),
                                      "iterations": int(st.get("iter_count", 0)),
                                      "cost": cand["cost"], "feasible": cand["feasible"],
                                      "accepted": bool(better)})
                self.progress(
                    f"  start {j + 1}/{len(chosen)}, round {k + 1}: IPOPT {st['return_status']} "
                    f"after {st.get('iter_count', 0)} iterations in a x{rho:.2f} box "
                    f"({time.perf_counter() - t0:.1f} s): cost {cand['cost']:.4f} "
                    f"({'feasible' if cand['feasible'] else 'infeasible'}), "
                    + ("accepted" if better else f"kept {cur['cost']:.4f}"))
                if better:
                    rounds, start = cur["rounds"], cur["start"]
                    cur = dict(cand, start=start, source="ipopt", rounds=rounds,
                               status=st["return_status"])
                    rho = min(rho ** 1.5, pr.trust_region ** 2)
                else:
                    rho = math.sqrt(rho)
                    if rho < 1.01:
                        break
            runs.append(cur)
        return self._result(runs, iters, t0)

    def _result(self, runs: list, iters: int, t0: float) -> PztTuningResult:
        """The result of the starts' ``runs`` (:meth:`_judge` dicts with ``start``,
        ``rounds``, ``status``): the feasible one of least cost."""
        pr = self.problem
        ok = [r for r in runs if r["feasible"]]
        if not ok:
            bind = sorted({b for r in runs for b in r["binding"]})
            raise StagectlInputError(
                "no PID gains meet the constraints on the rolled-out loop; binding: "
                + ", ".join(bind) + " (relax --max-overshoot, the settling band or time, the "
                "PID-alone limit or the gain bounds)")
        best = min(ok, key=lambda r: r["cost"])
        status = best.get("status", "grid start kept (no IPOPT round improved it)")
        starts = [{k: v for k, v in r.items() if k != "x"} for r in runs]
        return PztTuningResult(PztGains(*(best["x"] * self._scale),
                                        pr.held_integral_error_limit(self.p)), best["cost"],
                               best["surrogate"], status, iters, starts,
                               time.perf_counter() - t0, best["binding"])

    def _assess(self, diag, x) -> dict:
        """Surrogate figures, cost, feasibility and binding constraints at scaled gains,
        on every tick (the figures of :meth:`_surrogate`, not the constraints of one
        round's ticks)."""
        return self._judge(x, self._surrogate(diag, x * self._scale))

    def _judge(self, x, s: dict) -> dict:
        """Cost, feasibility and binding constraints of the surrogate figures ``s`` at
        the scaled gains ``x``."""
        pr = self.problem
        lim = getattr(self, "_pid_limit", math.inf)
        # each constraint's largest value as the NLP poses it, and its bound
        checks = {"step overshoot": (s["step_overshoot_bound_pct"] if pr.overshoot_noise_z > 0
                                     else s["step_overshoot_pct"], 100.0 * pr.max_overshoot),
                  "step settling": ((s["step_late_error_pct"] / (100.0 * pr.settle_band)) ** 2,
                                    1.0),
                  "PID-only tracking error": (s["pid_only_max_error_pct"] ** 2,
                                              lim ** 2 if math.isfinite(lim) else np.inf)}
        excess = {n: max(v - u, 0.0) / max(abs(u), 1.0) if math.isfinite(u) else 0.0
                  for n, (v, u) in checks.items()}
        feasible = bool(max(excess.values()) <= 1e-4)
        active = sorted(n for n, (v, u) in checks.items()
                        if math.isfinite(u) and v >= u - 1e-3 * max(abs(u), 1.0))
        return {"x": np.asarray(x, dtype=float).copy(),
                "gains": [float(v) for v in x * self._scale],
                "cost": s["worst_max_error_pct"] + pr.rms_weight * s["mean_rms_error_pct"],
                "feasible": feasible, "violation": float(sum(excess.values())),
                "binding": active if feasible else sorted(n for n, v in excess.items()
                                                          if v > 1e-4),
                "surrogate": s}

    # ----------------------------------------------------------- exact-tick minimax

    def _numeric_setup(self):
        """The rolled-out runs as numbers for the minimax path (:meth:`_roll`): the
        sinusoid on every scenario, the step on its noise draws, the PID alone on the
        nominal sinusoid, each as ``(initial loop state, scenario numbers, padded inputs,
        ticks)``, and the tick and its sensitivity tick rolled out in blocks."""
        import casadi as ca

        from ...tuning.jit import compiled_external

        pr = self.problem
        runs, (ns, npl, nc), e_lim = self._run_setup()

        def tick(sens):
            # compiled once into the disk cache (else by CasADi's JIT in this process)
            args = (ns, npl, nc, self.dt, self.u_limits)
            kw = dict(integral_error_limit=e_lim, jit_derivatives=False, sensitivities=sens)
            fn, nx = _tick_function(*args, jit=False, **kw)
            lib = compiled_external(fn) if pr.jit else None
            if pr.jit and lib is None:
                fn = _tick_function(*args, jit=True, **kw)[0]
            return (fn if lib is None else lib), nx

        f, nx = tick(False)
        fs, _ = tick(True)
        B = _NUMERIC_BLOCK

        def block(tick, name, rows):
            # B ticks, returning the last state and the outputs ``rows`` of every tick
            # (only those _roll reads: each block's outputs are copied out of CasADi)
            acc = tick.mapaccum(name, B)
            z, u = ca.MX.sym("z", tick.sparsity_in(0)), ca.MX.sym("u", 3, B)
            zb, out = acc(z, u)
            return ca.Function(name, [z, u], [zb[:, -1], out[list(rows), :]])

        # position, voltage; with sensitivities also d position / d (kp, ki, kd, tf)
        self._blocks = (block(f, "pzt_block", (0, 1)),
                        block(fs, "pzt_block_sens", (0, 1, 3, 6, 9, 12)), B, nx)
        # each run's inputs padded to whole blocks, as CasADi matrices of one block each,
        # made once (a roll then passes them as they are instead of converting numpy
        # slices on every call)
        self._runs = []
        for m, inp in runs:
            n, nb = inp.shape[1], -(-inp.shape[1] // B)
            inp = _padded(inp, nb * B)
            self._runs.append((_initial_state(m, nx), _theta(m),
                               [ca.DM(inp[:, i * B:(i + 1) * B]) for i in range(nb)], n))

    def _roll(self, x, sensitivities: bool = False):
        """Every run's positions [m] at the scaled gains ``x`` (and, with
        ``sensitivities``, their Jacobian to ``x``, one row per tick) and the sinusoids'
        largest commanded voltage [V]."""
        blk, blk_s, B, nx = self._blocks
        f = blk_s if sensitivities else blk
        g = np.asarray(x, dtype=float) * self._scale
        ys, js, umax = [], [], -np.inf
        for j, (x0, th, inp, n) in enumerate(self._runs):
            z = np.concatenate([x0, g, th] + ([np.zeros(4 * nx)] if sensitivities else []))
            outs = []
            for u in inp:
                z, o = f(z, u)
                outs.append(o.full())
            o = np.hstack(outs)[:, :n]
            ys.append(o[0])
            if j < self._S:
                umax = max(umax, float(np.max(o[1])))
            if sensitivities:
                js.append(o[2:6].T * self._scale)        # d y / d x (x = gains / scale)
        return np.concatenate(ys), (np.vstack(js) if sensitivities else None), umax

    def _split(self, y):
        """Positions of :meth:`_roll` as the sinusoids' errors [% of range], the step
        draws' positions [m] and the PID alone's error [% of range]."""
        c = 100.0 / self._span
        e, steps, ep = self._parts(y)
        return [c * (v - self._rs) for v in e], steps, c * (ep - self._rs)

    def _overshoot_of(self, o):
        """The overshoot bound of draws' overshoots ``o`` [%] (:func:`overshoot_bound`)."""
        return float(overshoot_bound(list(o), self.problem.overshoot_noise_z))

    def _figures(self, y, umax=0.0) -> dict:
        """The surrogate figures (:class:`PztTuningResult`) of the positions ``y``, on
        every tick."""
        H = self.problem.step_height
        e, steps, ep = self._split(y)
        mx = [float(np.max(np.abs(v))) for v in e]
        rms = [math.sqrt(float(np.mean(v ** 2))) for v in e]
        o = np.array([100.0 * (float(np.max(v)) / H - 1.0) for v in steps])
        late = np.concatenate([v[self._late] for v in steps])
        return {"max_error_pct": mx, "rms_error_pct": rms, "worst_max_error_pct": max(mx),
                "mean_rms_error_pct": float(np.mean(rms)), "peak_voltage_V": float(umax),
                "step_overshoot_pct": float(o.max()),
                "step_overshoot_bound_pct": self._overshoot_of(o),
                "step_late_error_pct": 100.0 * float(np.max(np.abs(late - H))) / H,
                "pid_only_max_error_pct": float(np.max(np.abs(ep)))}

    def _merit(self, y, J=None, s=None):
        """The penalised cost of the positions ``y`` (:meth:`_penalised` with ``weight``
        :data:`_PENALTY`, on every tick).  With the Jacobian ``J``: also the pieces of its
        linearisation (:meth:`_lp_step`).  ``s``: the figures of ``y`` (:meth:`_figures`)
        when the caller has them."""
        H = self.problem.step_height
        s = self._figures(y) if s is None else s
        phi = self._penalised(s, _PENALTY)
        if J is None:
            return phi
        N, S = self._N, self._S
        c = 100.0 / self._span
        e, steps, ep = self._split(y)
        A, Js, Jp = self._parts(J)
        A = [c * a for a in A]
        drms = sum(v @ a / (N * r) for v, a, r in zip(e, A, s["rms_error_pct"])) / S
        late = self._late
        return phi, {"e": np.concatenate(e), "A": np.vstack(A),
                     "rms": s["mean_rms_error_pct"], "drms": drms,
                     "steps": [(100.0 * (v / H - 1.0), 100.0 * Jk / H)
                               for v, Jk in zip(steps, Js)],
                     "late": 100.0 * (np.concatenate([v[late] for v in steps]) - H) / H,
                     "Alate": 100.0 * np.vstack([Jk[late] for Jk in Js]) / H,
                     "ep": ep, "Ap": c * Jp}

    def _lp_step(self, m, lo, hi):
        """The step ``d`` of the linearised penalised cost (:meth:`_merit`) in the box
        ``lo <= d <= hi``, and its predicted cost.

        A linear program over ``[d, t, s_os, s_late, s_pid, m_1..m_K]``: ``t`` the worst
        max error, the ``s`` the constraints' excesses, ``m_k`` the overshoot of step draw
        ``k``.  Every max over ticks is posed by constraint generation: the ticks near
        the current worst first, then, until the step's linearisation puts none above its
        bound, those it does; ticks that cannot reach the least the block's worst can
        fall to in the box are never candidates.  The overshoot bound (mean + ``z`` sample
        standard deviations of the draws) is convex in the draws' overshoots, the
        standard deviation being a max of linear functions, ``max_u u.(o - mean(o)) /
        sqrt(K - 1)`` over unit ``u``: its cuts are generated the same way (Kelley's
        cutting planes), with ``o_k`` the draw's ``m_k`` where the cut's weight is >= 0
        and its peak tick's linearisation (an upper bound there) where it is < 0.
        """
        import scipy.optimize

        pr = self.problem
        K = len(m["steps"])
        nv = 8 + K
        r = np.maximum(np.abs(lo), np.abs(hi))
        lim = self._pid_limit
        # (values, Jacobian rows, bound or None (the column is the max itself), column, signs)
        blocks = [(m["e"], m["A"], None, 4, (1.0, -1.0)),
                  (m["late"], m["Alate"], 100.0 * pr.settle_band, 6, (1.0, -1.0))]
        if math.isfinite(lim):
            blocks.append((m["ep"], m["Ap"], lim, 7, (1.0, -1.0)))
        blocks += [(v, A, None, 8 + k, (1.0,)) for k, (v, A) in enumerate(m["steps"])]
        cand = []
        for v, A, bound, col, signs in blocks:
            reach = np.abs(A) @ r
            size = np.abs(v) if len(signs) == 2 else v
            worst = float(np.max(size))
            floor = float(np.max(size - reach))
            if bound is not None:
                floor = max(floor, bound)
            for sgn in signs:
                k = np.flatnonzero(sgn * v + reach >= floor)
                first = (sgn * v[k] >= worst - 0.02 * abs(worst) if bound is None
                         else sgn * v[k] >= 0.5 * bound)
                cand.append([v, A, bound, col, sgn, k, k[first]])
        cobj = np.zeros(nv)
        cobj[:4] = pr.rms_weight * m["drms"]
        cobj[4] = 1.0
        cobj[5:8] = _PENALTY
        z_os, lim_os = pr.overshoot_noise_z, 100.0 * pr.max_overshoot
        peak = [int(np.argmax(v)) for v, _ in m["steps"]]

        def cut_rows(o):
            if z_os == 0 or K == 1:                  # the largest draw: each o_k <= limit
                weights = list(np.eye(K))
            else:
                dev = o - o.mean()
                u = dev / max(float(np.linalg.norm(dev)), 1e-300)
                weights = [1.0 / K + z_os * u / math.sqrt(K - 1)]
            rows = []
            for wk in weights:
                G, b = np.zeros(nv), lim_os
                for k, (v, A) in enumerate(m["steps"]):
                    if wk[k] >= 0:
                        G[8 + k] = wk[k]
                    else:
                        G[:4] += wk[k] * A[peak[k]]
                        b -= wk[k] * v[peak[k]]
                G[5] = -1.0
                rows.append((G, b))
            return rows

        cuts = cut_rows(np.array([v[i] for (v, _), i in zip(m["steps"], peak)]))
        bounds = ([(lo[i], hi[i]) for i in range(4)] + [(None, None)] + [(0, None)] * 3
                  + [(None, None)] * K)
        # (a pass cap reached with rows still out: the step of the rows so far, a
        # relaxation whose predicted cost is low; the ratio test judges it on every tick)
        for _ in range(100):
            Gs, bs = [np.vstack([g for g, _ in cuts])], [np.array([b for _, b in cuts])]
            for v, A, bound, col, sgn, k, act in cand:
                G = np.zeros((act.size, nv))
                G[:, :4] = sgn * A[act]
                G[:, col] = -1.0
                Gs.append(G)
                bs.append((0.0 if bound is None else bound) - sgn * v[act])
            res = scipy.optimize.linprog(cobj, A_ub=np.vstack(Gs), b_ub=np.concatenate(bs),
                                         bounds=bounds, method="highs")
            if res.status != 0:
                raise _LinearProgramFailed(res.message)
            z = res.x
            more = False
            for q in cand:
                v, A, bound, col, sgn, k, act = q
                val = sgn * (v[k] + A[k] @ z[:4]) - z[col] - (0.0 if bound is None else bound)
                out = (val > 1e-9) & ~np.isin(k, act)
                if out.any():                       # the most violated rows join
                    q[6] = np.union1d(act, k[out][np.argsort(-val[out])[:2000]])
                    more = True
            o_lin = np.array([float(np.max(v + A @ z[:4])) for v, A in m["steps"]])
            if self._overshoot_of(o_lin) - z[5] > lim_os + 1e-6:
                cuts += cut_rows(o_lin)
                more = True
            if not more:
                break
        return z[:4], float(res.fun + pr.rms_weight * m["rms"])

    def _minimax(self, x0, lb, ub, t0, label=""):
        """Trust-region sequential linear programming on the penalised cost
        (:meth:`_merit`) from the scaled gains ``x0`` inside ``lb..ub``.

        Each step is :meth:`_lp_step` in a box of relative half-width ``delta`` (first
        ``trust_region - 1``); a step is taken when the cost falls by more than a tenth
        of the predicted fall, and ``delta`` is doubled after a good step to its edge,
        halved after a poor one.  A rejected step is corrected once (second-order
        correction [3]_): the linearisation shifted by the curvature the trial showed,
        solved again in the same box.  Ends when the predicted fall is below 0.01 % of
        the cost, ``delta`` below 0.1 % or after ``minimax_iter`` steps.

        Returns
        -------
        (x, phi, steps, status, best)
            The last point, its penalised cost, the steps taken, how it ended, and the
            :meth:`_judge` figures of the feasible point of least cost it passed (the
            start's figures if none was feasible).
        """
        pr = self.problem
        x = np.asarray(x0, dtype=float).copy()
        y, J, umax = self._roll(x, sensitivities=True)
        fig = self._figures(y, umax)
        phi, m = self._merit(y, J, fig)
        best = self._judge(x, fig)
        delta = pr.trust_region - 1.0
        it, status = 0, f"{pr.minimax_iter} steps"
        for it in range(1, int(pr.minimax_iter) + 1):
            lo = np.maximum(lb - x, -delta * x)
            hi = np.minimum(ub - x, delta * x)
            try:
                d, pred = self._lp_step(m, lo, hi)
            except _LinearProgramFailed as exc:
                status = f"stopped: a step's linear program failed ({exc})"
                break
            red = phi - pred
            if red <= 1e-4 * max(phi, 1.0):
                status = "converged (predicted decrease below 0.01 %)"
                break
            yt = self._roll(x + d)[0]
            phit = self._merit(yt)
            if phi - phit <= 0.1 * red:
                # second-order correction: the positions' linearisation shifted by what
                # the trial showed beyond it, the step solved again in the same box
                _, mc = self._merit(yt - J @ d, J)
                try:
                    d2, _ = self._lp_step(mc, lo, hi)
                except _LinearProgramFailed:
                    d2 = None
                if d2 is not None:
                    y2 = self._roll(x + d2)[0]
                    phi2 = self._merit(y2)
                    if phi - phi2 > 0.1 * red:
                        d, phit = d2, phi2
            rho = (phi - phit) / red
            step = float(np.max(np.abs(d) / x))
            if rho > 0.1:
                x = x + d
                y, J, umax = self._roll(x, sensitivities=True)
                fig = self._figures(y, umax)
                phi, m = self._merit(y, J, fig)
                r = self._judge(x, fig)
                if r["feasible"] and (not best["feasible"] or r["cost"] <= best["cost"]):
                    best = r
                if rho > 0.75 and step > 0.9 * delta:
                    delta = min(2.0 * delta, 0.5)
            if rho < 0.25:
                delta = 0.5 * min(delta, step)
            if it % 5 == 0:
                self.progress(f"  {label}step {it}: cost {phi:.4f}, box +-{100 * delta:.2g} % "
                              f"({time.perf_counter() - t0:.1f} s)")
            if delta < _MIN_BOX:
                status = f"converged (trust region below {100 * _MIN_BOX:g} %)"
                break
        return x, phi, it, status, best

    def _tune_minimax(self, start: PztGains | None, t0: float) -> PztTuningResult:
        """:meth:`tune` with ``solver="minimax"``: :meth:`_minimax` from each of the
        problem's ``minimax_starts``; the feasible result of least cost is kept."""
        pr = self.problem
        self._numeric_setup()
        S = self._S
        g_start = (start or PztGains.from_params(self.p)).as_array()
        self._set_pid_limit(
            lambda: self._figures(self._roll(g_start / self._scale)[0])["pid_only_max_error_pct"])
        lb, ub, x0s = self._scaled_starts(g_start, pr.minimax_starts)
        self.progress(f"  set up in {time.perf_counter() - t0:.1f} s ({S} scenarios); "
                      f"exact-tick minimax from {len(pr.minimax_starts)} start(s)")
        runs, steps = [], 0
        for j, x0 in enumerate(x0s):
            x, phi, it, status, best = self._minimax(
                x0, lb, ub, t0, label=f"start {j + 1}/{len(pr.minimax_starts)}, ")
            steps += it
            y, _, umax = self._roll(x)
            r = self._judge(x, self._figures(y, umax))
            if not r["feasible"] and best["feasible"]:
                # the last point is over a limit (the penalty allows it): the feasible
                # point of least cost the solver passed is kept instead
                r = dict(best)
                status += "; the last point infeasible, kept the best feasible one"
            r.update(start=[float(v) for v in x0 * self._scale], source="minimax",
                     status=status, steps=it, rounds=[])
            self.progress(f"  start {j + 1}/{len(pr.minimax_starts)}: cost {r['cost']:.4f} "
                          f"({'feasible' if r['feasible'] else 'infeasible'}) after {it} steps, "
                          f"{status} ({time.perf_counter() - t0:.1f} s)")
            runs.append(r)
        return self._result(runs, steps, t0)


# ----------------------------------------------------------------------------- simulator

def _controller(kind, reference, model, p, gains: PztGains, dt):
    from .feedforward import make_pzt_controller, nominal_gain

    u_lim = (0.0, p.control.voltage_limit)
    ctrl = make_pzt_controller(kind, reference, dt=dt, model=model, measure=["x"],
                               drive=["u_x"], kp=gains.kp, ki=gains.ki, kd=gains.kd,
                               tf=gains.tf, u_limits=u_lim,
                               gain=nominal_gain(model, u_lim[1]) if model is not None else None,
                               integral_error_limit=gains.pid_integral_error_limit)
    return ctrl


def _simulated(p, model, gains: PztGains, kind, reference, duration, *, seed: int, flexure):
    """The X axis under the ``kind`` controller following ``reference(t)`` for
    ``duration`` [s] on the full simulator, sensor noise from ``seed``."""
    from ...sim import simulate
    from .plants import pzt_xy_plant

    dt = 1.0 / p.control.sample_rate
    return simulate(pzt_xy_plant(flexure, p, axes=("x",), dt=dt),
                    _controller(kind, reference, model, p, gains, dt),
                    duration, rng=np.random.default_rng(seed), record_states=False)


def sinusoid_run(p, model, gains: PztGains, problem: PztTuningProblem, *, seed: int,
                 flexure=None, kind: str = "pid+ff") -> dict:
    """The sinusoid on the full simulator (sensor noise, rails, true hysteresis).

    Parameters
    ----------
    p : PztStageParams
        The (possibly perturbed) stage the run simulates.
    model : PreisachModel
        The compensator's model (identified on the nominal stage).
    gains : PztGains
        PID gains.
    problem : PztTuningProblem
        The sinusoid.
    seed : int
        Seed of the sensor noise.
    flexure : FlexureStageParams, optional
        The flexure stage; None: the flexure model file ``p`` names.
    kind : str
        Controller structure (:data:`~stagectl.stages.pzt_xy.feedforward.CONTROLLER_KINDS`).

    Returns
    -------
    dict
        ``max_error_pct_of_range``, ``rms_error_um``, ``max_error_um``, ``peak_voltage_V``.
    """
    ref = lambda t: np.array([problem.reference(t)])  # noqa: E731
    res = _simulated(p, model, gains, kind, ref, problem.sine_duration, seed=seed,
                     flexure=flexure)
    err = res["x"] - res["ref_x"]
    span = problem.hi - problem.lo
    return {"max_error_pct_of_range": float(100 * np.max(np.abs(err)) / span),
            "rms_error_um": float(np.sqrt(np.mean(err ** 2)) * 1e6),
            "rms_error_pct_of_range": float(100 * np.sqrt(np.mean(err ** 2)) / span),
            "max_error_um": float(np.max(np.abs(err)) * 1e6),
            "peak_voltage_V": float(np.max(res["u_x"]))}


def step_run(p, model, gains: PztGains, problem: PztTuningProblem, *, seed: int,
             flexure=None, duration: float | None = None, kind: str = "pid+ff") -> dict:
    """The PID+FF (or ``kind``) step on the full simulator, scored as the step experiment
    scores it.

    Parameters
    ----------
    p : PztStageParams
        The stage the run simulates.
    model : PreisachModel
        The compensator's model.
    gains : PztGains
        PID gains.
    problem : PztTuningProblem
        The step (height, time, settling band).
    seed : int
        Seed of the sensor noise.
    flexure : FlexureStageParams, optional
        The flexure stage; None: the flexure model file ``p`` names.
    duration : float, optional
        Simulated time [s]; default the problem's ``step_duration``.
    kind : str
        Controller structure (``"pid+ff"`` or ``"pid"``).

    Returns
    -------
    dict
        ``overshoot_pct``, ``settling_time_s`` (after the step; None when not settled),
        ``settled``, ``steady_state_error_pct``, ``peak_voltage_V``.
    """
    from ...metrics.step import step_metrics

    H, T = problem.step_height, problem.step_time
    ref = lambda t: np.array([H if t >= T else 0.0])  # noqa: E731
    t_final = problem.step_duration if duration is None else duration
    res = _simulated(p, model, gains, kind, ref, t_final, seed=seed, flexure=flexure)
    x = res["x"]
    m = step_metrics(res.t, x, initial=0.0, target=H, band=problem.settle_band * H, t_step=T)
    tail = res.t >= t_final - 0.2
    return {"overshoot_pct": float(m.overshoot_pct),
            "settling_time_s": float(m.settling_time_s) if m.settled else None,
            "settled": bool(m.settled),
            "steady_state_error_pct": float(abs(np.mean(x[tail]) - H) / H * 100),
            "peak_voltage_V": float(np.max(res["u_x"]))}


def simulator_pid_only_limit(p, model, problem: PztTuningProblem, start: PztGains, *,
                             seed: int, flexure=None) -> float | None:
    """The limit on the PID alone's max error on the nominal sinusoid the problem poses
    (:attr:`PztTuningProblem.pid_only`), measured on the full simulator [% of range].

    Parameters
    ----------
    p : PztStageParams
        Nominal stage.
    model : PreisachModel
        The compensator's model.
    problem : PztTuningProblem
        The problem (``pid_only``: ``"start"``, a number or None).
    start : PztGains
        The start gains (``pid_only = "start"``: their figure is the limit).
    seed : int
        Seed of the sensor noise (the one :func:`simulator_cost` runs with).
    flexure : FlexureStageParams, optional
        Nominal flexure stage.

    Returns
    -------
    float or None
        None when there is no limit (``pid_only`` None, or the PID alone is what is tuned).
    """
    from .params import load_pzt_flexure

    return problem.pid_alone_limit(lambda: sinusoid_run(
        p, model, start, problem, seed=seed,
        flexure=flexure if flexure is not None else load_pzt_flexure(p),
        kind="pid")["max_error_pct_of_range"])


def simulator_cost(p, model, gains: PztGains, problem: PztTuningProblem, scenarios, *,
                   seed: int, flexure=None, pid_only_limit: float | None = None
                   ) -> tuple[float, dict]:
    """The tuning objective measured on the full simulator (penalised constraints).

    Worst max error over the scenarios plus ``rms_weight`` times their mean RMS error
    (% of range), plus ``100 *`` each constraint's excess (step overshoot [%], its
    :func:`overshoot_bound` over ``step_noise_draws`` sensor-noise seeds from
    ``seed + 1``, and settling on each, on the nominal plant, and, with
    ``pid_only_limit``, the PID alone's max
    error on the nominal sinusoid [% of range] beyond it: the constraint the rolled-out
    problem poses, :func:`simulator_pid_only_limit`).

    Parameters
    ----------
    p : PztStageParams
        Nominal stage.
    model : PreisachModel
        The compensator's model.
    gains : PztGains
        PID gains.
    problem : PztTuningProblem
        Objective and constraints.
    scenarios : sequence of PztScenario
        Plant scenarios (the first is the nominal one).
    seed : int
        Seed of the sensor noise.
    flexure : FlexureStageParams, optional
        Nominal flexure stage.
    pid_only_limit : float, optional
        Limit on the PID alone's max error on the nominal sinusoid [% of range]; None:
        not scored.

    Returns
    -------
    (float, dict)
        The cost and its parts.
    """
    from .params import load_pzt_flexure

    fp = flexure if flexure is not None else load_pzt_flexure(p)
    mx, rms, vmax = [], [], 0.0
    for sc in scenarios:
        ps, fs = sc.apply(p, fp)
        r = sinusoid_run(ps, model, gains, problem, seed=seed, flexure=fs, kind=problem.kind)
        mx.append(r["max_error_pct_of_range"])
        rms.append(r["rms_error_pct_of_range"])
        vmax = max(vmax, r["peak_voltage_V"])
    # the step on ``step_noise_draws`` sensor-noise realisations, its overshoot limit
    # held as the rolled-out problem poses it (:func:`overshoot_bound`)
    steps = [step_run(p, model, gains, problem, seed=seed + 1 + k, flexure=fp, kind=problem.kind)
             for k in range(problem.step_noise_draws)]
    st = steps[0]
    os_bound = float(overshoot_bound([r["overshoot_pct"] for r in steps],
                                     problem.overshoot_noise_z))
    os_excess = max(os_bound - 100 * problem.max_overshoot, 0.0)
    settle_excess = 0.0 if all(r["settled"] and r["settling_time_s"] <= problem.settle_time
                               for r in steps) else 1.0
    pid_excess, pid_only = 0.0, None
    if pid_only_limit is not None and problem.feedforward:
        pid_only = sinusoid_run(p, model, gains, problem, seed=seed, flexure=fp,
                                kind="pid")["max_error_pct_of_range"]
        pid_excess = max(pid_only - pid_only_limit, 0.0)
    cost = (max(mx) + problem.rms_weight * float(np.mean(rms))
            + _PENALTY * (os_excess + settle_excess + pid_excess))
    return float(cost), {"max_error_pct": mx, "rms_error_pct": rms, "step": st,
                         "step_overshoot_pct_draws": [r["overshoot_pct"] for r in steps],
                         "step_overshoot_bound_pct": os_bound,
                         "peak_voltage_V": vmax, "pid_only_max_error_pct": pid_only}


def verify_pzt_gains(p, model, gains: PztGains, problem: PztTuningProblem, *,
                     n_mc: int = 8, ranges: dict | None = None, seed: int = 20141,
                     flexure=None, progress=None) -> dict:
    """Verify gains on the full simulator: nominal sinusoid and step, then ``n_mc``
    seeded perturbed plants (sinusoid), all with the problem's structure
    (:attr:`PztTuningProblem.kind`); ``pid_only_max_error_pct_of_range`` is the PID
    alone on the nominal sinusoid either way.

    Parameters
    ----------
    p : PztStageParams
        Nominal stage.
    model : PreisachModel
        The compensator's model (identified on the nominal stage).
    gains : PztGains
        PID gains.
    problem : PztTuningProblem
        The sinusoid and step.
    n_mc : int
        Perturbed plants (0: nominal only).
    ranges : dict, optional
        Factor ranges of the perturbed plants; default :data:`DEFAULT_SCENARIO_RANGES`.
    seed : int
        Seed of the noise and of the perturbed plants (not the tuning's): the
        sinusoid's noise is ``seed + 1``, as ``stagectl pzt track --seed`` draws it, and
        the step's ``seed + 10``, as the step experiment draws it (2 s run).
    flexure : FlexureStageParams, optional
        Nominal flexure stage.
    progress : callable, optional
        ``progress(line)``.

    Returns
    -------
    dict
        ``max_error_pct_of_range``, ``rms_error_um``, ``peak_voltage_V`` (nominal
        sinusoid), ``step_overshoot_pct``, ``step_settling_time_s``,
        ``step_steady_state_error_pct`` (nominal step) and, with ``n_mc``, the worst and
        95th-percentile max error over the perturbed plants.
    """
    from .params import load_pzt_flexure

    emit = progress or (lambda line: None)
    fp = flexure if flexure is not None else load_pzt_flexure(p)
    emit("verifying on the full simulator: nominal sinusoid and step")
    sn = sinusoid_run(p, model, gains, problem, seed=seed + 1, flexure=fp, kind=problem.kind)
    st = step_run(p, model, gains, problem, seed=seed + 10, flexure=fp, duration=2.0,
                  kind=problem.kind)
    po = sinusoid_run(p, model, gains, problem, seed=seed + 1, flexure=fp, kind="pid")
    out = {"max_error_pct_of_range": sn["max_error_pct_of_range"],
           "rms_error_um": sn["rms_error_um"], "max_error_um": sn["max_error_um"],
           "peak_voltage_V": sn["peak_voltage_V"],
           "step_overshoot_pct": st["overshoot_pct"],
           "step_settling_time_s": st["settling_time_s"], "step_settled": st["settled"],
           "step_steady_state_error_pct": st["steady_state_error_pct"],
           "step_peak_voltage_V": st["peak_voltage_V"],
           "pid_only_max_error_pct_of_range": po["max_error_pct_of_range"],
           "monte_carlo_plants": int(n_mc)}
    if n_mc > 0:
        scen = pzt_scenarios(n_mc + 1, ranges, seed=seed + 1000)[1:]
        mx = []
        for j, sc in enumerate(scen):
            ps, fs = sc.apply(p, fp)
            mx.append(sinusoid_run(ps, model, gains, problem, seed=seed + 21 + j,
                                   flexure=fs, kind=problem.kind)["max_error_pct_of_range"])
            emit(f"  perturbed plant {j + 1}/{n_mc}: max error {mx[-1]:.3f} % of range")
        out.update({"mc_max_error_pct_worst": float(np.max(mx)),
                    "mc_max_error_pct_p95": float(np.percentile(mx, 95)),
                    "mc_max_error_pct_median": float(np.median(mx))})
    return out


def derivative_free_pzt(p, model, problem: PztTuningProblem, scenarios, *, start: PztGains,
                        seed: int, max_evaluations: int = 60, flexure=None,
                        progress=None) -> dict:
    """The peer: Nelder-Mead on :func:`simulator_cost` (each evaluation full simulator runs),
    the PID-alone limit the problem poses (:func:`simulator_pid_only_limit`, from
    ``start``) scored with the rest.

    Parameters
    ----------
    p : PztStageParams
        Nominal stage.
    model : PreisachModel
        The compensator's model.
    problem : PztTuningProblem
        Objective and constraints.
    scenarios : sequence of PztScenario
        The same scenarios as the CasADi problem.
    start : PztGains
        Starting gains.
    seed : int
        Seed of the sensor noise of every evaluation.
    max_evaluations : int
        Most cost evaluations.
    flexure : FlexureStageParams, optional
        Nominal flexure stage.
    progress : callable, optional
        ``progress(line)``.

    Returns
    -------
    dict
        ``gains`` (PztGains), ``cost``, ``evaluations``, ``seconds``, ``pid_only_limit``
        (score other gains with it to compare them).
    """
    import scipy.optimize

    emit = progress or (lambda line: None)
    t0 = time.perf_counter()
    # the integrator input limit held as the CasADi tuner holds it
    E = problem.held_integral_error_limit(p)
    start = dataclasses.replace(start, integral_error_limit=E)
    pid_limit = simulator_pid_only_limit(p, model, problem, start, seed=seed, flexure=flexure)
    scale = np.where(start.as_array() > 0, start.as_array(), 1.0)
    lo = np.array([b[0] for b in problem.bounds])
    hi = np.array([b[1] for b in problem.bounds])
    count = [0]

    def f(x):
        count[0] += 1
        g = x * scale
        if np.any(g < lo) or np.any(g > hi):
            return 1e3
        c, _ = simulator_cost(p, model, PztGains(*g, E), problem, scenarios, seed=seed,
                              flexure=flexure, pid_only_limit=pid_limit)
        if count[0] % 10 == 0:
            emit(f"  Nelder-Mead: {count[0]} evaluations, cost {c:.4f}")
        return c

    r = scipy.optimize.minimize(f, np.ones(4), method="Nelder-Mead",
                                options={"maxfev": int(max_evaluations), "xatol": 1e-3,
                                         "fatol": 1e-4})
    return {"gains": PztGains(*(r.x * scale), E), "cost": float(r.fun),
            "evaluations": count[0], "seconds": time.perf_counter() - t0,
            "message": str(r.message), "pid_only_limit": pid_limit}


def with_gains(p, gains: PztGains):
    """``p`` with its ``[control]`` PID gains (and integrator input limit) replaced by
    ``gains``.

    Parameters
    ----------
    p : PztStageParams
        Stage parameters.
    gains : PztGains
        The gains.
    """
    return dataclasses.replace(p, control=dataclasses.replace(
        p.control, kp=gains.kp, ki=gains.ki, kd=gains.kd, tf=gains.tf,
        integral_error_limit=gains.integral_error_limit))


def loop_ms(p, gains: PztGains) -> float:
    """Peak sensitivity Ms of the linearised X PID loop (:func:`~stagectl.stages.pzt_xy.loops.pzt_pid_loops`).

    Parameters
    ----------
    p : PztStageParams
        Stage parameters.
    gains : PztGains
        PID gains.
    """
    from .loops import pzt_pid_loops

    return float(pzt_pid_loops(with_gains(p, gains), axes=("x",))["pid_x"].margins().Ms)


def gains_from_file(path, p) -> PztGains:
    """The PID gains of a ``pzt-xy`` gains file, checked against the stage's sample rate,
    with the integrator input limit the file records (``integral_error_limit``; a file
    without it, written before the tuner modelled the limit: 0, the plain integrator).

    Parameters
    ----------
    path : str or Path
        The gains file (:mod:`stagectl.tuning.gains_file`).
    p : PztStageParams
        The stage parameters the gains will run with.

    Raises
    ------
    StagectlInputError
        Not a gains file, a file for another stage or controller, or gains for another
        sample period.
    """
    from ...tuning.gains_file import read_gains_file

    gf = read_gains_file(path, stage="pzt-xy", controller="pid")
    g = gf.gains
    dt = 1.0 / p.control.sample_rate
    if abs(g["dt"] - dt) > 1e-9 * dt:
        raise StagectlInputError(f"gains file {path}: dt = {g['dt']:g} s, but the PZT stage's "
                                 f"controller runs at dt = {dt:g} s (model [control] sample_rate)")
    e_lim = g.get("integral_error_limit", 0.0)
    if e_lim < 0:
        raise StagectlInputError(f"gains file {path}: integral_error_limit = {e_lim:g} m must be "
                                 ">= 0 (0: none)")
    return PztGains(g["kp"], g["ki"], g["kd"], g["tf"], e_lim)
