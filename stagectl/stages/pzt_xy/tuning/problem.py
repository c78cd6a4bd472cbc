"""The PZT tuning problem: its gains, plant scenarios, settings and result."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ....errors import StagectlInputError
from ..params import pid_error_limit

#: weight of a constraint's excess in the simulator cost and the minimax solver's
#: penalised cost [1 per % of range, per %]
_PENALTY = 100.0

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
    from ..feedforward import InverseFeedforward

    ff = InverseFeedforward(model, u_limits=u_limits)
    ff.reset()
    return ff.inverse.run(np.asarray(reference, dtype=float))
