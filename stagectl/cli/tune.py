"""``stagectl tune``: CasADi/IPOPT tuning of the VCM position PID, validated on the
nonlinear plant (friction, quantisation, saturation)."""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
from pathlib import Path

import numpy as np

from ..control.pid import DiscretePID, PIDController
from ..errors import StagectlInputError
from ..io import save_figure
from ..metrics.step import step_metrics
from ..stages.vcm_xy.params import load_vcm
from ..stages.vcm_xy.plants import vcm_axis_with_drive, vcm_sampled_plant
from ..sim import simulate
from ..tuning.pid import PidTuner
from ..report import progress_line
from ._common import count_type, print_json, quantity_type, seed_int

__all__ = ["register", "tune_vcm"]


def register(sub) -> None:
    p = sub.add_parser("tune", help="tune the controller of a stage (CasADi/IPOPT), verified on "
                                    "the nonlinear simulator",
                       description="Tune the VCM cascade (or a position PID) with CasADi/IPOPT "
                                   "over a set of plant scenarios (friction, masses, named "
                                   "parameters), then verify the gains on the full nonlinear "
                                   "sampled-data simulator (nominal plant and a Monte Carlo set) "
                                   "and write them with what they were tuned for and the "
                                   "verified metrics.")
    p.add_argument("--stage", choices=["vcm-x", "vcm-y", "pzt-xy"],
                   help="stage to tune (default vcm-x; --axis x|y is the same as vcm-x|vcm-y)")
    p.add_argument("--axis", choices=["x", "y"], help="VCM axis (older form of --stage)")
    p.add_argument("--controller", choices=["cascade", "pid"], default="cascade",
                   help="controller structure (default cascade, the one step/track/iso230 run)")
    p.add_argument("--objective", choices=["settle", "itae", "track"], default="settle",
                   help="settle: time outside the band; itae; track: RMS error on a 16 mm circle")
    p.add_argument("--model", metavar="FILE", help="VCM model file (default: bundled)")
    p.add_argument("--height", "--step", dest="step",
                   type=quantity_type("m", minimum=1e-6, maximum=1.0,
                                      why="a step within a precision stage's travel"),
                   default=2e-3,
                   help="step height (default 2mm)")
    p.add_argument("--max-overshoot", "--overshoot", dest="overshoot",
                   type=quantity_type("1", positive=False, minimum=0.0, maximum=0.99,
                                      why="an overshoot allowed of a positioning step"),
                   default=0.01,
                   help="allowed overshoot of the nominal step (default 1%%)")
    p.add_argument("--band", type=quantity_type("m", minimum=1e-9, maximum=1e-3,
                                                why="a settling band of a precision stage"),
                   default=1.5e-6, help="settling band (default 1.5um)")
    p.add_argument("--umax", type=quantity_type("V", minimum=1.0, maximum=1e3,
                                                why="supply voltages of a drive"), default=24.0,
                   help="supply voltage to tune for, <= the model's U_max (default 24V)")
    p.add_argument("--ms", type=quantity_type("1", minimum=1.05, maximum=10.0,
                                              why="a peak sensitivity Ms"), default=None,
                   help="limit on the peak sensitivity Ms of the linearised loop (default 2; "
                        "not posed for the Y link-force loop)")
    p.add_argument("--voltage-headroom", type=quantity_type("1", minimum=1.0, maximum=10.0,
                                                            why="a factor on --umax"),
                   default=None,
                   help="the drive command before the clip may reach this times --umax "
                        "(default 1.25; not posed for the Y link-force loop)")
    p.add_argument("--scenarios", type=count_type(256, "each scenario is a rolled-out plant "
                                                       "of the optimisation"), default=16,
                   help="plant scenarios of the tuning problem (default 16)")
    p.add_argument("--perturb", action="append", default=[], metavar="NAME=LO:HI",
                   help="also vary plant parameter NAME by a factor in [LO, HI] (repeatable)")
    p.add_argument("--friction-range", default="0.5:2", metavar="LO:HI",
                   help="friction factor range of the scenarios (default 0.5:2)")
    p.add_argument("--mass-spread", type=quantity_type("1", positive=False), default=0.2,
                   help="mass spread of the scenarios (default 20%%)")
    p.add_argument("--select", type=count_type(10000, "each is a simulated step per candidate"), default=48, metavar="N",
                   help="plants every candidate is judged on with the full simulator: the "
                        "tuning scenarios plus independent random draws up to N (default 48)")
    p.add_argument("--ipopt-starts", type=count_type(64, "each is a full IPOPT solve"), default=1, metavar="N",
                   help="IPOPT runs from the N best starts by their simulator cost (default 1)")
    p.add_argument("--baseline-evaluations",
                   type=count_type(100000, "each is a simulation of every selection plant"),
                   default=BASELINE_EVALUATIONS, metavar="N",
                   help="--compare: at most N simulator evaluations of the Nelder-Mead search, "
                        "which stops at its own tolerance first (default %(default)s; "
                        "baseline_converged says whether it did)")
    p.add_argument("--mc", type=count_type(10000, "each is a simulated step", minimum=0),
                   default=200,
                   help="perturbed plants of the verification (default 200)")
    p.add_argument("--seed", type=seed_int, default=2014, help="seed of the Monte Carlo plants")
    p.add_argument("--max-iter", type=count_type(10000, "IPOPT iterations per round"),
                   default=None, help="IPOPT iterations per trust-region round of a start (four "
                                      f"rounds, default {CASCADE_MAX_ITER}); pzt-xy with the "
                                      "feed-forward: the minimax solver's most steps (default 40)")
    p.add_argument("--settle", type=quantity_type("s", minimum=1e-3, maximum=2.0,
                                                  why="the rolled-out horizon"), default=None,
                   help="PID only: require settling into the band by this time (default: half "
                        "the horizon, 60ms; pzt-xy: 125ms after the step)")
    p.add_argument("--horizon", type=quantity_type("s", minimum=1e-3, maximum=2.0,
                                                   why="every tick of the horizon is part of "
                                                       "the optimisation problem"),
                   default=None,
                   help="rolled-out time (default 40ms cascade, 60ms the Y link-force loop, "
                        "120ms PID)")
    p.add_argument("--rate", type=quantity_type("Hz", minimum=500.0, maximum=2e5,
                                                why="servo rates of precision stages"),
                   default=None,
                   help="PID only: position-loop rate (default: the model's position_rate)")
    p.add_argument("--no-friction-load", action="store_true",
                   help="PID only: tune without the Coulomb-friction load on the table")
    p.add_argument("--no-feedforward", action="store_true",
                   help="pzt-xy only: tune the PID alone on the sinusoid and the step (the "
                        "thesis's PID experiment), without the inverse-hysteresis feed-forward, "
                        "with the plain integrator (no integrator input limit)")
    from ._vcm_args import add_estimator_args
    add_estimator_args(p)
    p.add_argument("--compare", action="store_true",
                   help="also solve the problem derivative-free (Nelder-Mead on the simulator)")
    p.add_argument("--out", metavar="FILE", help="write the gains file (TOML)")
    p.add_argument("--plot", metavar="FILE.png", help="save the step responses")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def tune_vcm(params, axis: str, *, step: float, overshoot: float, band: float,
             settle: float | None, horizon: float, rate: float, friction_load: bool,
             compare: bool = False) -> tuple[dict, PidTuner, dict]:
    """Tune and validate; returns (summary dict, tuner, signals for plotting)."""
    dt = 1.0 / rate
    sys = vcm_axis_with_drive(params, axis)[["pos_table"], ["u_cmd", "F_table"]]
    tuner = PidTuner(dt=dt, horizon=horizon, step=step, u_max=params.U_max / params.Ks,
                     overshoot=overshoot, band=band if settle else None, settle_time=settle,
                     disturbance=-np.sign(step) * params.Fc if friction_load else 0.0)
    tuner.tune(sys)
    r = tuner.result_
    # the checks run long enough to settle (the step command's 250 ms), not just the
    # tuning horizon: a settling time is reported whether or not --settle was given
    check = copy.copy(tuner)
    check.horizon = max(0.25, 1.5 * horizon)
    lin = check.evaluate(sys, r.gains)
    lin_m = step_metrics(lin["t"], lin["y"], initial=0.0, target=step, band=band)
    pid = DiscretePID(*r.gains, dt=dt, tf=tuner.tf, u_min=-params.U_max, u_max=params.U_max)
    res = simulate(vcm_sampled_plant(params, axis),
                   PIDController(pid, measure="pos_table", drive="u_cmd", reference=step),
                   check.horizon)
    nl_m = step_metrics(res.t, res["pos_table"], initial=0.0, target=step, band=band)
    out = {
        "axis": axis, "kp_V_per_m": r.kp, "ki_V_per_m_s": r.ki, "kd_V_s_per_m": r.kd,
        "tf_s": tuner.tf, "dt_s": dt, "cost": r.cost, "feasible": r.feasible,
        "solver": r.solver, "iterations": r.evaluations, "seconds": r.seconds,
        "spectral_radius": r.spectral_radius,
        "linear": {"settling_time_s": lin_m.settling_time_s, "settled": lin_m.settled,
                   "overshoot_pct": lin_m.overshoot_pct,
                   "peak_voltage_V": r.max_u},
        "nonlinear": {"settling_time_s": nl_m.settling_time_s, "settled": nl_m.settled,
                      "overshoot_pct": nl_m.overshoot_pct,
                      "steady_state_error_m": nl_m.steady_state_error_m,
                      "peak_voltage_V": float(np.max(np.abs(res["u_cmd"])))},
    }
    if compare:
        nm = tuner.tune_derivative_free(sys)
        out["derivative_free"] = {"kp_V_per_m": nm.kp, "ki_V_per_m_s": nm.ki, "kd_V_s_per_m": nm.kd,
                                  "cost": nm.cost, "feasible": nm.feasible, "evaluations": nm.evaluations,
                                  "seconds": nm.seconds, "solver": nm.solver}
        out["time_ratio_derivative_free_over_casadi"] = nm.seconds / r.seconds
        out["cost_ratio_derivative_free_over_casadi"] = nm.cost / r.cost
    return out, tuner, {"linear": lin, "nonlinear": res}


def _emit(quiet: bool):
    def emit(line: str) -> None:
        progress_line(line)
    return emit


def _stage(args) -> str:
    if args.stage and args.axis and args.stage != f"vcm-{args.axis}":
        raise StagectlInputError(f"--stage {args.stage} and --axis {args.axis} disagree: give one")
    return args.stage or f"vcm-{args.axis or 'x'}"


def _spec(args):
    from ..stages.vcm_xy.tuning.scenarios import scenario_spec
    from ..tuning.scenarios import parse_perturbation

    try:
        lo, hi = (float(v) for v in args.friction_range.split(":", 1))
    except ValueError:
        raise StagectlInputError(f"--friction-range '{args.friction_range}': expected LO:HI, e.g. 0.5:2") from None
    return scenario_spec(friction=(lo, hi), mass=args.mass_spread,
                         extra=dict(parse_perturbation(t) for t in args.perturb))


def cascade_problem(args, axis: str, Ks: float, observer: bool = False):
    """The :class:`~stagectl.stages.vcm_xy.tuning.cascade.CascadeProblem` the arguments describe.

    Parameters
    ----------
    args : argparse.Namespace
        ``stagectl tune`` arguments.
    axis : {"x", "y"}
        VCM axis (Y starts from S-curve step profiles).
    Ks : float
        PWM driver gain (the supply over ``Ks`` is the drive command limit) [V/V].
    observer : bool
        The starting gains run the in-loop observer.
    """
    from ..stages.vcm_xy.tuning.cascade import CascadeProblem

    traj = None
    if args.objective == "track":
        from ..trajectories import Circle, TimeWarp

        traj = TimeWarp(Circle(16e-3, 0.05, turns=1.0), 0.1)
    kw = ({"move_times": (0.036, 0.042)} if axis == "y"
          else {"profile_fractions": (0.65, 0.7, 0.75, 0.8)})
    if observer:
        # the observer's design rule is the robust start; the start points compete on the
        # simulator (its cost penalises overshoot and the nominal Ms), and IPOPT runs from
        # the profile with the lowest surrogate cost (CASCADE_START_RANKING)
        kw.update(gain_starts=((),), start_points_compete=True,
                  start_ranking=CASCADE_START_RANKING, score_iterates=CASCADE_SCORE_ITERATES)
    return CascadeProblem(objective=args.objective, height=args.step, band=args.band,
                          max_overshoot=args.overshoot, u_max=args.umax / Ks,
                          ms_max=2.0 if getattr(args, "ms", None) is None else args.ms,
                          horizon=args.horizon or (0.15 if traj is not None else 0.04),
                          trajectory=traj,
                          max_iter=CASCADE_MAX_ITER if args.max_iter is None else args.max_iter,
                          ipopt_starts=getattr(args, "ipopt_starts", None),
                          voltage_headroom=getattr(args, "voltage_headroom", None) or 1.25, **kw)


def start_gains(params, model_path, axis: str, args):
    """The starting gains: the controller ``stagectl step`` runs on ``axis`` by default
    (X: the design rule with the disturbance observer; Y: the link-force loop's design,
    :meth:`~stagectl.stages.vcm_xy.gains.CascadeGains.link_design`), or the
    ``--velocity`` / ``--friction`` given (``state``, designed by pole placement, is
    not tuned).

    Parameters
    ----------
    params : VcmStageParams
        Nominal plant.
    model_path : str or None
        Model file whose ``[control]`` group gives the design rule.
    axis : {"x", "y"}
        VCM axis.
    args : argparse.Namespace
        ``stagectl tune`` arguments (``velocity``, ``friction``: None for the default).
    """
    from ..stages.vcm_xy.cascade import CascadeDesign, CascadeGains
    from ._vcm_args import DEFAULT_FRICTION, DEFAULT_VELOCITY

    design = CascadeDesign.from_model(model_path)
    friction = getattr(args, "friction", None) or DEFAULT_FRICTION[axis]
    velocity = getattr(args, "velocity", None) or DEFAULT_VELOCITY[axis]
    if friction == "link":
        # the Y link-force loop: its bandwidths, dampings and observer are tuned
        # (stagectl.stages.vcm_xy.tuning.link)
        if axis != "y":
            raise StagectlInputError(f"--friction link: the link-force loop is the Y axis's "
                                     f"(its compliant link), not axis {axis}")
        other = velocity != "diff" or args.objective != "settle"
        if other and getattr(args, "friction", None) is None:
            # Y's default with options the link tuner does not pose: the fixed compensator,
            # as ``stagectl step`` falls back to it
            friction = "fixed"
        elif other:
            raise StagectlInputError("--friction link: the link-force loop is tuned for the "
                                     "settle objective with --velocity diff")
        else:
            for flag, attr in (("--ms", "ms"), ("--voltage-headroom", "voltage_headroom")):
                if getattr(args, attr, None) is not None:
                    raise StagectlInputError(
                        f"{flag}: not posed for the Y link-force loop (its linearised loop and "
                        f"command limit are not in the problem); leave it out, or give "
                        f"--friction fixed|observer")
            return CascadeGains.link_design(params, axis, design)
    if friction == "state":
        if getattr(args, "friction", None) == friction:
            raise StagectlInputError("--friction state: the Y state-feedback loop is designed "
                                     "by pole placement, not tuned")
        friction = "fixed"
    if friction == "observer":
        return CascadeGains.observer_design(params, axis, design, velocity=velocity,
                                            friction=friction)
    return CascadeGains.design_rule(params, axis, design).with_estimators(velocity, friction,
                                                                          design=design)


#: --compare's cap on the Nelder-Mead search's simulator evaluations: above what it takes
#: to its stopping tolerance on the VCM defaults (X 340, Y 285), so that the peer's time
#: is its time to solve the problem, not a budget's
BASELINE_EVALUATIONS = 1000
#: IPOPT iterations per round of the cascade and link tuners when --max-iter is not given
CASCADE_MAX_ITER = 6
#: the link tuner's simulator grid from its best candidate (``LinkTuner(stiffness_steps=,
#: coil_damping_steps=)``): factors on the table loop's frequency with its damping ratio
#: divided by them (the same damping coefficient), by factors on the coil loop's damping
#: ratio. The rollout has no stick short of the target, the slow plants' cause (friction
#: up to 2x with a heavy table), so it does not locate the stiffness they want; a stiffer
#: table loop alone loses perturbed plants sooner than with the coil loop better damped
#: (from the IPOPT point of the defaults: frequency x1.45 alone left over 5 % of 200 plants
#: unsettled, with the coil damping x1.2 p95 47 ms). Tune's p95 with the grid 46.3 ms,
#: without 62.5 ms (README)
LINK_STIFFNESS_STEPS = (0.9, 1.1, 1.2, 1.3, 1.4, 1.5)
LINK_COIL_DAMPING_STEPS = (1.0, 1.2)
#: step profiles of the link loop's starts: S-curves of these durations [s] (the shortest
#: within 90 % of a 24 V supply on the model)
LINK_MOVE_TIMES = (0.036, 0.04)
#: velocity scale of the link loop rollout's tanh friction [m/s]: with the cascade's
#: 2e-5 m/s the resting table on the steep tanh, pushed by the stiff loops, makes the
#: rollout chaotic (exact gradients of 1e10 against central differences of 0.1); with
#: 2e-4 m/s they agree to about 2 %
LINK_FRICTION_EPS = 2e-4
#: rolled-out time of the link loop's step [s]
LINK_HORIZON = 0.06
#: width of the X cascade rollout's encoder reading error while the reference moves
#: [counts] (:meth:`~stagectl.stages.vcm_xy.tuning.cascade.CascadeTuner._reading_errors`):
#: off; with one count (the link tuner's) the simulator scored the tuned X gains no
#: better (30.1 ms at 6 IPOPT iterations a round against 28.7 ms without, 28.8 against
#: 28.7 ms at 20; with the link tuner's 2e-4 m/s tanh too, 28.4 and 28.8 ms over two
#: seeds of the draws), the derivative-free peer's 27.7 ms in none
CASCADE_NOISE_COUNTS = 0.0
#: which step profile the X cascade tuner's IPOPT starts from (``CascadeProblem.start_ranking``):
#: the lowest surrogate cost, where the simulator's score of the untuned start gains ranks
#: the profiles where IPOPT starts, not where it ends. Measured on X (16 scenarios, 48
#: selection plants, 201 verification plants; seeds 2014, 7, 20141): selection cost 26.78,
#: 28.46, 28.87 ms by the surrogate against 29.10, 30.25, 28.87 ms by the simulator score
#: (verification plants 27.39, 27.20, 30.93 against 29.52, 29.96, 30.93 ms); the same
#: IPOPT time. The Y link tuner keeps the simulator ranking (its two S-curves score 43.3
#: and 44.2 ms, its surrogate prefers the slower)
CASCADE_START_RANKING = "surrogate"
#: the X cascade tuner scores every feasible IPOPT iterate on the selection plants
#: (``CascadeProblem.score_iterates``): measured on X (16 scenarios, 48 selection plants,
#: seeds 2014, 7, 20141) the selection cost fell from 26.78, 28.46, 28.87 ms (only the
#: rounds' solutions scored) to 26.31, 26.49, 28.87 ms, with 20 more simulator
#: scores (the derivative-free peer's: 27.61, 28.23, 27.74 ms)
CASCADE_SCORE_ITERATES = True
#: step lengths along each IPOPT round's step that the cascade tuner (not the link
#: tuner) tries on the simulator (``CascadeProblem.line_search``; empty: off): off; with
#: (0.25, 0.5, 1.5, 2, 3) X's simulator cost fell from 28.7 to 28.4 ms (5 more simulator
#: scores), the derivative-free peer's 27.7 ms not reached
CASCADE_LINE_SEARCH = ()


def _profiles(problem, params) -> list:
    """The step profiles the tuner starts from (``CascadeGains`` fields)."""
    if problem.objective == "track":
        return [{}]
    return ([{"move_time": T, "profile_voltage": 0.0} for T in problem.move_times]
            or [{"profile_voltage": f * problem.u_max * params.Ks, "move_time": 0.0}
                for f in problem.profile_fractions])


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children (the C compiler of
    CasADi's JIT runs as one)."""
    import os

    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def tune_cascade(params, model_path, axis: str, args, emit) -> tuple[dict, object]:
    """Tune, verify (and compare); returns (summary dict, tuned CascadeGains).

    Parameters
    ----------
    params : VcmStageParams
        Nominal plant.
    model_path : str or None
        Model file whose ``[control]`` group gives the starting (design-rule) gains.
    axis : {"x", "y"}
        VCM axis.
    args : argparse.Namespace
        ``stagectl tune`` arguments.
    emit : callable
        Progress lines.
    """
    from ..tuning.nlp_library import compiles_on_success

    # a library compile this run needs starts when the tuning, its verification and the
    # peer are done (none of them shares the cores with it) and only if they succeed
    with compiles_on_success():
        return _tune_cascade(params, model_path, axis, args, emit)


def _tune_cascade(params, model_path, axis: str, args, emit) -> tuple[dict, object]:
    import time

    from ..stages.vcm_xy.tuning.baseline import simulator_cost
    from ..stages.vcm_xy.tuning.cascade import CascadeTuner, peak_sensitivity
    from ..stages.vcm_xy.tuning.link import LINK_TUNED_FIELDS, LinkTuner
    from ..stages.vcm_xy.tuning.verify import verify_step
    from ..tuning.scenarios import selection_scenarios, tuning_scenarios

    from ..tuning.nlp_library import nlp_library_mode

    if args.umax > params.U_max:
        raise StagectlInputError(f"--umax {args.umax:g} V is above the model's supply U_max "
                                 f"{params.U_max:g} V")
    nlp_library_mode()                  # a bad STAGECTL_NLP_LIBRARY: said before any work
    t0, c0 = time.perf_counter(), _cpu_s()
    spec = _spec(args)
    scen = tuning_scenarios(params, args.scenarios, spec, seed=args.seed)
    plants = [q for q, _ in scen]
    n_sel = max(getattr(args, "select", len(plants)), len(plants))
    sel = [q for q, _ in selection_scenarios(params, len(plants), n_sel, spec, seed=args.seed)]
    start = start_gains(params, model_path, axis, args)
    problem = cascade_problem(args, axis, params.Ks, observer=start.uses_observer)
    link = start.position_loop == "link"
    if link:
        # the link loop: S-curve profiles, no Ms limit (the linearised link loop is not
        # posed), a horizon the Y move settles in
        problem = dataclasses.replace(problem, move_times=LINK_MOVE_TIMES,
                                      ms_max=math.inf, gain_starts=((),),
                                      start_ranking="simulator", score_iterates=False,
                                      friction_eps=LINK_FRICTION_EPS,
                                      band_widths=(0.3, 0.2),
                                      horizon=args.horizon or LINK_HORIZON)
    what = ("link-force loop" if link else
            f"cascade ({args.objective}; velocity {start.velocity_estimator}, friction "
            f"{start.friction_compensation})")
    emit(f"tuning the VCM {axis.upper()} {what} over "
         f"{len(plants)} plant scenarios with CasADi/IPOPT, candidates judged on {len(sel)} "
         "plants with the full simulator")
    # the simulator's kernel compiles on first use and the step profiles are solved once
    # (cached): both before either optimiser is timed
    for prof in _profiles(problem, params):
        simulator_cost(sel[:1], axis, dataclasses.replace(start, U_supply=args.umax, **prof),
                       problem, duration=0.002)
    warm_s = time.perf_counter() - t0
    t1, c1 = time.perf_counter(), _cpu_s()
    tuner = LinkTuner if link else CascadeTuner
    if not link:
        problem = dataclasses.replace(problem, line_search=CASCADE_LINE_SEARCH)
    tuner = tuner(problem, progress=emit, select=lambda g: simulator_cost(sel, axis, g, problem),
                  **({"stiffness_steps": LINK_STIFFNESS_STEPS,
                      "coil_damping_steps": LINK_COIL_DAMPING_STEPS} if link
                     else {"noise_counts": CASCADE_NOISE_COUNTS}))
    res = tuner.tune(plants, axis, start)
    casadi_s, casadi_cpu = time.perf_counter() - t1, _cpu_s() - c1
    tuning_s, tuning_cpu = time.perf_counter() - t0, _cpu_s() - c0
    emit(f"tuned in {tuning_s:.1f} s ({tuning_cpu:.1f} CPU s; {res.iterations} IPOPT iterations, "
         f"{res.solver_status}); verifying on the nonlinear simulator")
    ver = verify_step(params, axis, res.gains, height=args.step, band=args.band, n_mc=args.mc,
                      spec=spec, seed=args.seed, progress=emit)
    g = res.gains
    out = {"stage": f"vcm-{axis}", "controller": "cascade", "objective": args.objective,
           "gains": {k: getattr(g, k) for k in ("Ka", "KF", "Kv", "Kv0", "Kv1", "Kp", "KI",
                                                 "velocity_filter", "force_psd", "disturbance_psd",
                                                 "profile_voltage", "move_time", "U_supply")
                     + (LINK_TUNED_FIELDS if link else ())},
           "position_loop": g.position_loop,
           "velocity_estimator": g.velocity_estimator,
           "friction_compensation": g.friction_compensation,
           "settling_time_s": ver["settling_time_s"],
           "settling_time_p95_s": ver.get("settling_time_p95_s"),
           "overshoot_pct": ver["overshoot_pct"], "peak_voltage_V": ver["peak_voltage_V"],
           # the largest Ms over the scenarios, and the nominal loop's, which --ms bounds
           # (the link loop: not posed)
           "ms": res.ms if math.isfinite(res.ms) else None,
           "ms_nominal": (peak_sensitivity(params, axis, g) if math.isfinite(problem.ms_max)
                          else None),
           "tuning_time_s": tuning_s, "tuning_cpu_s": tuning_cpu,
           "simulator_warmup_s": warm_s, "solver_status": res.solver_status,
           "iterations": res.iterations, "surrogate_cost": res.cost,
           "selection_cost": res.simulator_cost, "starts": res.starts,
           "nlp_library_compiled": tuner.nlp_compiled,
           "casadi_simulator_evals": tuner.simulator_evals,
           "scenarios": len(plants), "selection_plants": len(sel), "verified": ver,
           "constraints": problem.to_dict()}
    if args.objective == "track":
        from ..stages.vcm_xy.cascade import simulate_axis

        r = simulate_axis(params, axis, g, problem.trajectory, traj_axis=axis)
        e = r["pos_table"] - r["x_ref"]
        out["verified"]["track_rms_m"] = float(np.sqrt(np.mean(e ** 2)))
        out["verified"]["track_max_m"] = float(np.max(np.abs(e)))
    if args.compare:
        from ..stages.vcm_xy.tuning.baseline import derivative_free_cascade

        emit("derivative-free peer: Nelder-Mead on the full simulator, the same starts and plants")
        profiles = _profiles(problem, params)
        base = dataclasses.replace(start, U_supply=problem.u_max * params.Ks)
        fields = None
        if link:                # the link tuner's decision vector, from its start
            from ..stages.vcm_xy.tuning.link import link_start

            fields = tuner.decision_fields
            base = link_start(base, fields)
        c2 = _cpu_s()
        bl = derivative_free_cascade(sel, axis, base, problem, profiles=profiles, fields=fields,
                                     max_evaluations=getattr(args, "baseline_evaluations",
                                                             BASELINE_EVALUATIONS),
                                     progress=emit)
        bl_cpu = _cpu_s() - c2
        casadi_cost = simulator_cost(sel, axis, g, problem)
        reach = next((t for t, c in bl["trace"] if c <= casadi_cost), None)
        if args.mc > 0:
            # the same cost on the verification's plants, which the optimisers did not
            # select on (but the nominal, and one random draw of the same seed stream, are
            # also tuning plants; the peer's many looks at the selection plants can fit where
            # the encoder's counts fall on them; the CasADi tuner's few cannot)
            from ..tuning.scenarios import monte_carlo_scenarios

            held = [params] + [q for q, _ in monte_carlo_scenarios(params, args.mc, spec,
                                                                  seed=args.seed)]
            held_c, held_b = (simulator_cost(held, axis, x, problem) for x in (g, bl["gains"]))
            out.update({"casadi_cost_heldout": held_c, "baseline_cost_heldout": held_b,
                        "cost_ratio_heldout_baseline_over_casadi": held_b / held_c})
        out.update({"casadi_s": casadi_s, "casadi_cpu_s": casadi_cpu, "baseline_s": bl["seconds"],
                    "baseline_cpu_s": bl_cpu, "casadi_cost": casadi_cost,
                    "baseline_cost": bl["cost"], "baseline_evaluations": bl["evaluations"],
                    "baseline_converged": bl["converged"],
                    "baseline_gains": {k: getattr(bl["gains"], k) for k in out["gains"]},
                    "baseline_s_to_casadi_cost": reach,
                    "time_ratio_baseline_over_casadi": bl["seconds"] / casadi_s,
                    "cpu_ratio_baseline_over_casadi": bl_cpu / max(casadi_cpu, 1e-9),
                    "cost_ratio_baseline_over_casadi": bl["cost"] / casadi_cost})
        bv = verify_step(params, axis, bl["gains"], height=args.step, band=args.band,
                         n_mc=args.mc, spec=spec, seed=args.seed)
        out["baseline_verified"] = {k: bv.get(k) for k in ("settling_time_s", "overshoot_pct",
                                                           "peak_voltage_V", "settling_time_p95_s",
                                                           "settled_fraction")}
    return out, g


def run(args: argparse.Namespace) -> int:
    from ..stages.vcm_xy.gains_file import cascade_file
    from ..tuning.gains_file import file_sha256, write_gains_file

    stage = _stage(args)
    if args.out:
        from ..io import check_writable_dir
        check_writable_dir(Path(args.out).resolve().parent)
    if stage == "pzt-xy":
        from .pzt import tune_pzt

        return tune_pzt(args)
    if getattr(args, "no_feedforward", False):
        raise StagectlInputError("--no-feedforward: only --stage pzt-xy has an inverse-hysteresis "
                                 "feed-forward to leave out")
    axis = stage[-1]
    params, mf = load_vcm(args.model)
    emit = _emit(args.json)
    if args.controller == "pid":
        return run_pid(args, params, mf, axis, emit)
    out, g = tune_cascade(params, args.model, axis, args, emit)
    if args.out:
        meta = {"title": f"VCM {axis.upper()} cascade, tuned for the {args.objective} objective",
                "model": str(mf.path), "model_sha256": file_sha256(mf.path),
                "solver": "casadi/ipopt", "solver_status": out["solver_status"]}
        tuning = {**{k: v for k, v in out["constraints"].items()}, "scenarios": out["scenarios"],
                  "scenario_friction": list(_spec(args).friction),
                  "scenario_mass": args.mass_spread,
                  "scenario_extra": ", ".join(args.perturb), "scenario_seed": args.seed,
                  "selection_plants": out["selection_plants"],
                  "tuning_time_s": out["tuning_time_s"], "ms": out["ms"]}
        write_gains_file(args.out, cascade_file(g, stage, meta=meta, tuning=tuning,
                                                verified=out["verified"]),
                         source=f"stagectl tune --stage {stage} ({out['solver_status']})")
        out["gains_file"] = args.out
    if args.plot:
        _plot_step(params, axis, g, args)
    if args.json:
        print_json(out)
        return 0
    v = out["verified"]
    link = out["position_loop"] == "link"
    print(f"VCM {axis.upper()} {'link-force loop' if link else 'cascade'} tuned "
          f"({args.objective}, {out['scenarios']} scenarios, "
          f"velocity {out['velocity_estimator']}, friction {out['friction_compensation']}) in "
          f"{out['tuning_time_s']:.1f} s ({out['tuning_cpu_s']:.1f} CPU s): "
          f"{out['solver_status']}" + ("" if link else f", Ms {out['ms']:.2f}"))
    shown = (("state_bandwidth", "link_table_damping", "link_coil_bandwidth", "link_coil_damping",
              "force_psd", "disturbance_psd", "link_force_filter", "move_time") if link
             else ("Ka", "KF", "Kv", "Kv1", "Kp", "KI", "velocity_filter", "force_psd",
                   "disturbance_psd"))
    print("  " + "  ".join(f"{k}={out['gains'][k]:.5g}" for k in shown))
    print(f"  verified nominal 2 mm step: settling {_ms(v['settling_time_s'])}, overshoot "
          f"{v['overshoot_pct']:.3f} %, peak {v['peak_voltage_V']:.1f} V")
    if "settling_time_p95_s" in v:
        print(f"  verified over {v['monte_carlo_plants']} perturbed plants: p95 settling "
              f"{_ms(v['settling_time_p95_s'])}, median {_ms(v['settling_time_median_s'])}, "
              f"{100 * v['settled_fraction']:.0f} % settled within {v['duration_s'] * 1e3:.0f} ms")
    if "casadi_cost" in out:
        reach = out["baseline_s_to_casadi_cost"]
        print(f"  derivative-free peer: cost {out['baseline_cost'] * 1e3:.2f} ms in "
              f"{out['baseline_s']:.1f} s ({out['baseline_cpu_s']:.1f} CPU s); CasADi cost "
              f"{out['casadi_cost'] * 1e3:.2f} ms in {out['casadi_s']:.1f} s "
              f"({out['casadi_cpu_s']:.1f} CPU s); Nelder-Mead reached CasADi's cost after "
              + (f"{reach:.1f} s" if reach is not None else "— (never)"))
    if args.out:
        print(f"  gains written to {args.out}")
    return 0


def _ms(t):
    return "not settled" if t is None else f"{t * 1e3:.2f} ms"


def _plot_step(params, axis, g, args):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..stages.vcm_xy.tuning.verify import step_run

    (m,), r, _ = step_run(params, axis, g, height=args.step, band=args.band)
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    a1.plot(r.t * 1e3, r["pos_table"] * 1e3, label="table")
    a1.plot(r.t * 1e3, r["x_ref"] * 1e3, "k--", lw=0.8, label="reference")
    a1.set_ylabel("position [mm]")
    a1.legend()
    a2.plot(r.t * 1e3, (r["pos_table"] - args.step) * 1e6)
    a2.axhspan(-args.band * 1e6, args.band * 1e6, color="g", alpha=0.15)
    a2.set_ylim(-10 * args.band * 1e6, 10 * args.band * 1e6)
    a2.set_ylabel("error [um]")
    a2.set_xlabel("time [ms]")
    save_figure(fig, args.plot)


def run_pid(args, params, mf, axis, emit) -> int:
    """The position PID on the linear axis model (with the friction load), verified on
    the nonlinear plant over a record long enough to settle."""
    from ..tuning.gains_file import GainsFile, file_sha256, write_gains_file

    rate = args.rate or params.position_rate
    emit(f"tuning the VCM {axis.upper()} position PID with CasADi/IPOPT")
    horizon = args.horizon or 0.12
    # without a settling requirement the squared-error optimum need not enter the band
    # at all: the band constraint is always posed (default from half the horizon on)
    out, tuner, sig = tune_vcm(params, axis, step=args.step, overshoot=args.overshoot,
                               band=args.band, settle=args.settle or 0.5 * horizon, horizon=horizon,
                               rate=rate, friction_load=not args.no_friction_load,
                               compare=args.compare)
    nl = out["nonlinear"]
    out.update({"stage": f"vcm-{axis}", "controller": "pid",
                "settling_time_s": nl["settling_time_s"], "settling_time_p95_s": None,
                "overshoot_pct": nl["overshoot_pct"], "peak_voltage_V": nl["peak_voltage_V"],
                "tuning_time_s": out["seconds"], "solver_status": out["solver"]})
    if args.out:
        r = tuner.result_
        meta = {"title": f"VCM {axis.upper()} position PID", "model": str(mf.path),
                "model_sha256": file_sha256(mf.path), "solver": "casadi/ipopt",
                "solver_status": r.solver}
        write_gains_file(args.out, GainsFile("pid", f"vcm-{axis}",
                                             {"kp": r.kp, "ki": r.ki, "kd": r.kd, "tf": tuner.tf,
                                              "dt": 1.0 / rate}, meta,
                                             {"objective": "weighted squared error", "height": args.step,
                                              "band": args.band, "max_overshoot": args.overshoot},
                                             {k: v for k, v in nl.items() if v is not None}))
        out["gains_file"] = args.out
    if args.json:
        print_json(out)
        return 0
    print(f"VCM {axis.upper()} position PID tuned by {out['solver']} in {out['seconds']:.2f} s "
          f"({out['iterations']} iterations)")
    print(f"  kp = {out['kp_V_per_m']:.6g} V/m   ki = {out['ki_V_per_m_s']:.6g} V/(m s)   "
          f"kd = {out['kd_V_s_per_m']:.6g} V s/m   (tf = {out['tf_s'] * 1e6:.0f} us)")
    for k in ("linear", "nonlinear"):
        m = out[k]
        print(f"  {k:9s}: settling {_ms(m['settling_time_s'])}, overshoot "
              f"{m['overshoot_pct']:.3f} %, peak {m['peak_voltage_V']:.1f} V")
    return 0
