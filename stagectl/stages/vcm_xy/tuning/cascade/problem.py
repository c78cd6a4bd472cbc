"""What the VCM cascade tuner solves for and what it returns: the tuned fields, the
problem (objective, constraints, scenarios, solver settings) and the result."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ...cascade import CascadeGains
from .....errors import StagectlInputError

#: the gain fields the tuner moves (scaled by the starting set); the last two are the
#: in-loop observer's noise intensities (its Kalman gain follows from them)
TUNED_FIELDS = ("Ka", "KF", "Kv", "Kv1", "Kp", "KI", "velocity_filter", "force_psd",
                "disturbance_psd")
#: the observer's noise intensities among :data:`TUNED_FIELDS`
OBSERVER_FIELDS = ("force_psd", "disturbance_psd")


class InfeasibleTuningError(StagectlInputError):
    """No start met the constraints; ``report`` names the binding one(s)."""

    def __init__(self, message: str, report: dict):
        super().__init__(message)
        self.report = report


@dataclass(frozen=True)
class CascadeProblem:
    """What to tune for.

    Parameters
    ----------
    objective : {"settle", "itae", "track"}
        Cost (see the module docstring).
    height : float
        Step height [m] (settle, itae).
    band : float
        Settling band half-width [m].
    max_overshoot : float
        Overshoot limit of the nominal step, fraction of the height [1].
    u_max : float
        Drive command limit (the supply the gains are tuned for, over ``Ks``) [V].
    ms_max : float
        Limit on the peak sensitivity of the linearised loop [1] (``inf``: none).
    horizon : float
        Rolled-out time [s].
    profile_fractions : tuple of float
        Voltages of the step's minimum-time motion profile tried, as fractions of
        ``u_max``, each a start [1].
    move_times : tuple of float
        Durations of the step's S-curve profile tried instead (when not empty), each a
        start [s] (Y: the compliant fin-table link rings after the bang-bang move).
    gain_starts : tuple
        Starting points in gain space, each ``((field, multiplier), ...)`` of the
        starting gains; every profile is tried with every one.
    gain_bounds : tuple of float
        Each tuned gain within ``[lo, hi]`` times its starting value [1].
    psd_bounds : tuple of float
        Each of the observer's noise intensities within ``[lo, hi]`` times its starting
        value [1].
    voltage_headroom : float
        The drive clips at ``u_max`` (smoothly in the rollout); the command before the
        clip at the last current-loop tick of each outer period (after the current
        loop's answer to the new reference) may ask at most ``voltage_headroom * u_max`` [1].
    band_softness : float
        ``kappa`` of the settle surrogate [1].
    log_weight : float
        Weight of the log-excess term of the settle surrogate [1].
    tuned : tuple of str
        Which of :data:`TUNED_FIELDS` move (the others stay at the start).
    hessian : {"exact", "limited-memory"}
        IPOPT's Hessian: CasADi's exact second derivatives or L-BFGS.
    expand : bool
        Expand the NLP to CasADi's scalar graph (faster evaluations, more memory).
    voltage_skip : float
        The voltage constraint starts this late [s]: the first samples carry the start
        transient of the reference (Y: the coil profile's lead), which the tuned gains
        do not change.
    voltage_nominal_only : bool
        The command limit before the clip and the current reference's limit hold on the
        nominal plant only (a plant with
        twice the friction needs more than the profile's voltage: there the drive
        clips, in the rollout as in the simulator).
    ms_nominal_only : bool
        The Ms limit holds on the nominal plant only (as the simulator cost of
        :func:`stagectl.stages.vcm_xy.tuning.baseline.simulator_cost` penalises it); the
        result reports the largest Ms over the scenarios.
    ms_points : int
        Frequency grid of the Ms constraint (log-spaced from 1 rad/s to Nyquist, the
        grid of :func:`peak_sensitivity`).
    friction_implicit : bool
        Friction of the rollout linearly implicit over each tick (allows a steep tanh,
        ``friction_eps`` far below the Stribeck velocity: the surrogate then holds at
        rest as the simulator's stick rule does, instead of creeping).
    band_margin : float
        The band of the surrogate is ``band_margin * band`` [1].
    settle_form : {"last-exit", "time-outside"}
        The settle surrogate: the smoothed time of the last exit from the band (the
        verified settling time) or the smoothed time spent outside the band.
    band_widths : tuple of float
        ``last-exit``: widths of the band edge's smooth step, fractions of the band [1],
        one IPOPT round each (a continuation, wide to sharp): each round starts from
        the best point so far; every round's solution is a candidate.
    quantiser_sharpness : float
        ``r`` of the encoder's smooth quantiser in the rollout (:func:`smooth_quantiser`;
        0: the controller sees the exact position) [1].
    tail_sharpness : float
        ``k`` of the log-sum-exp maximum over the scenarios' settle surrogates in the
        settle cost (the simulator cost's tail term) [1/s].
    ms_aggregate : bool
        The Ms limit as one constraint (a smooth minimum of ``|1 + L|`` over the grid)
        instead of one per frequency (fewer slacks for the interior-point method).
    jit : bool
        Compile the rollout's step to C (CasADi's JIT with the system C compiler;
        interpreted when none runs).
    trust_radius : float
        Each IPOPT round moves the log-gains at most this far from its start (halved
        after a round whose solution does not lower the ``select`` score, or without
        ``select`` the surrogate cost) [1].
    nominal_weight : float
        Weight ``w`` of the nominal plant's settling time in the settle cost [1].
    friction_eps : float
        Velocity scale of the tanh friction surrogate [m/s].
    trajectory : Trajectory, optional
        Reference of the ``track`` objective.
    max_iter : int
        IPOPT iterations per round (``band_widths``) of a start.
    start_points_compete : bool
        With a ``select`` score, every start point (not only those meeting the NLP's
        constraints on every scenario) competes with the IPOPT solutions.
    start_ranking : {"simulator", "surrogate"}
        Which starts IPOPT runs from (the best ``ipopt_starts``): ``"simulator"``, by
        their ``select`` score (the cascade tuner: the scored ones first, the others by
        their surrogate cost; without ``select``, by the surrogate cost); ``"surrogate"``,
        by the NLP's cost at the start, the cost IPOPT lowers (the start gains were
        designed for no particular profile; their score ranks where IPOPT starts, the
        surrogate where it is headed).
    mu_strategy, mu_init : str, float
        IPOPT's barrier strategy and first barrier parameter.
    lbfgs_init : float, optional
        Initial curvature of the limited-memory Hessian (the first steps in the log of
        the gains are about ``|gradient| / lbfgs_init``); None: IPOPT's default scaling.
    curvature_scaling : bool
        Scale each log-gain by ``1/sqrt(|h|)`` (``h``: the nominal cost's second
        derivative at the start, exact, at most 1) before IPOPT runs: the cost is a
        narrow valley in the inertia gain and flat in others.
    ipopt_starts : int, optional
        IPOPT runs from this many starts only: the best by the tuner's ``select``
        score (feasible starts), then by surrogate cost; None: from every start.
    line_search : tuple of float
        Step lengths tried on the ``select`` score along each IPOPT round's step (the
        round's start to its solution, in the log-gains; :func:`simulator_line_search`):
        those above 1 in turn while the score falls, those below 1 when the solution
        itself does not lower it. Empty: off (the solution or nothing is kept).
    score_iterates : bool
        With a ``select`` score, every feasible IPOPT iterate of a round whose solve
        succeeds (not only its solution) is scored on the simulator and competes (the
        cascade tuner; the link tuner scores its solutions only); the best scored point of the
        round is the next round's start. The iterates are points the surrogate's descent
        passed; on a simulator cost that the encoder's rounding makes rough in the
        gains, the solution is not always the best of them.
    """

    objective: str = "settle"
    height: float = 2e-3
    band: float = 1.5e-6
    max_overshoot: float = 0.01
    u_max: float = 24.0
    ms_max: float = 2.0
    horizon: float = 0.04
    profile_fractions: tuple = (0.8,)
    move_times: tuple = ()
    gain_starts: tuple = ((), (("Kp", 2.0), ("KI", 10.0)))
    gain_bounds: tuple = (0.1, 30.0)
    psd_bounds: tuple = (1e-3, 1e3)
    voltage_headroom: float = 1.25
    band_softness: float = 0.5
    log_weight: float = 0.05
    tuned: tuple = ("Ka", "KF", "Kv", "Kp", "KI", "velocity_filter", "force_psd",
                    "disturbance_psd")
    hessian: str = "limited-memory"
    voltage_skip: float = 1e-3
    voltage_nominal_only: bool = True
    ms_nominal_only: bool = True
    ms_points: int = 400
    friction_implicit: bool = True
    expand: bool = False
    band_margin: float = 1.0
    settle_form: str = "last-exit"
    band_widths: tuple = (0.3, 0.25, 0.2, 0.15)
    quantiser_sharpness: float = 0.0
    trust_radius: float = 0.3
    ms_aggregate: bool = True
    tail_sharpness: float = 500.0
    jit: bool = True
    nominal_weight: float = 0.5
    friction_eps: float = 2e-5
    trajectory: object = None
    max_iter: int = 12
    ipopt_starts: int | None = None
    mu_strategy: str = "monotone"
    mu_init: float = 1e-6
    lbfgs_init: float | None = None
    curvature_scaling: bool = True
    start_points_compete: bool = False
    start_ranking: str = "simulator"
    line_search: tuple = ()
    score_iterates: bool = False

    def __post_init__(self):
        if self.objective not in ("settle", "itae", "track"):
            raise StagectlInputError(f"--objective must be settle, itae or track, got '{self.objective}'")
        for name in ("height", "band", "u_max", "horizon", "ms_max", "friction_eps",
                     "voltage_headroom"):
            v = getattr(self, name)
            if not (v > 0):
                raise StagectlInputError(f"{name}={v} must be > 0")
        if not 0 <= self.max_overshoot < 1:
            raise StagectlInputError(f"max overshoot {self.max_overshoot} must be in [0, 1)")
        if self.settle_form not in ("last-exit", "time-outside"):
            raise StagectlInputError(f"settle form must be last-exit or time-outside, got "
                                     f"'{self.settle_form}'")
        if not self.band_widths or any(not (0 < w < 1) for w in self.band_widths):
            raise StagectlInputError(f"band widths {self.band_widths} must lie in (0, 1)")
        if any(b >= a for a, b in zip(self.band_widths, self.band_widths[1:])):
            raise StagectlInputError(f"band widths {self.band_widths} must decrease (the "
                                     "continuation goes from a wide band edge to a sharp one)")
        if not 0 <= self.quantiser_sharpness < 1:
            raise StagectlInputError(f"quantiser sharpness {self.quantiser_sharpness} must lie "
                                     "in [0, 1)")
        if self.objective == "track" and self.trajectory is None:
            raise StagectlInputError("the track objective needs a trajectory")
        if any(not (0 < f < 1) for f in self.profile_fractions):
            raise StagectlInputError(f"profile fractions {self.profile_fractions} must lie in (0, 1)")
        if self.start_ranking not in ("simulator", "surrogate"):
            raise StagectlInputError(f"start ranking must be simulator or surrogate, got "
                                     f"'{self.start_ranking}'")
        if any(not (0 < a < math.inf) or a == 1 for a in self.line_search):
            raise StagectlInputError(f"line-search step lengths {self.line_search} must be > 0, "
                                     "finite and not 1")

    def to_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("objective", "height", "band", "max_overshoot", "u_max",
                                             "ms_max", "horizon", "band_margin", "nominal_weight",
                                             "friction_eps", "settle_form",
                                             "quantiser_sharpness", "start_ranking",
                                             "score_iterates")}
        d["band_widths"] = list(self.band_widths)
        d["profile_fractions"] = list(self.profile_fractions)
        d["move_times"] = list(self.move_times)
        d["gain_bounds"] = list(self.gain_bounds)
        return d


@dataclass
class CascadeTuningResult:
    """Outcome of :meth:`CascadeTuner.tune`.

    Attributes
    ----------
    gains : CascadeGains
        The tuned gains (``move_time`` and ``U_supply`` set).
    cost : float
        The surrogate objective at the kept gains (at the sharpest band edge).
    solver_status : str
        IPOPT's return status of the kept start.
    iterations : int
        IPOPT iterations over all starts.
    seconds : float
        Wall time.
    ms : float
        Largest peak sensitivity over the scenarios (linearised loop, the observer
        designed on the nominal plant as the simulator runs it).
    surrogate : dict
        Per-scenario surrogate figures (settling-time variables, peak voltage).
    starts : list of dict
        Every start: move time, status, cost.
    simulator_evals : int
        Calls of the tuner's ``select`` score (starts, IPOPT solutions, line-search steps).
    simulator_cost : float or None
        The kept gains' ``select`` score, the figure they were kept by (None: the tuner
        had no ``select``, the surrogate cost ranked the candidates).
    """

    gains: CascadeGains
    cost: float
    solver_status: str
    iterations: int
    seconds: float
    ms: float
    surrogate: dict
    starts: list = field(default_factory=list)
    simulator_evals: int = 0
    simulator_cost: float | None = None
