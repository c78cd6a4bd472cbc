"""``stagectl pzt track``: the thesis's 0.04 Hz sinusoid on the simulated PZT stage.

The stage (models/pzt_stage.toml + models/flexure_xy.toml) is identified in the run by
the thesis's decaying-sinusoid experiment (or a saved model is used), then tracks
``lo + (hi - lo)(1 - cos 2 pi f t)/2`` with one of the four controllers of Huang (2011),
Figs 8.15-8.18.  Prints ``max_error_pct_of_range`` and ``rms_error_um``.  ``--gains FILE`` runs the PID
gains of a ``pzt-xy`` gains file (``stagectl tune --stage pzt-xy --controller pid
--objective track --out FILE``; :func:`tune_pzt` is that command's PZT path).
"""

from __future__ import annotations

import argparse
import logging
import math

import numpy as np

from ..stages.pzt_xy.feedforward import CONTROLLER_KINDS, make_pzt_controller, nominal_gain
from ..errors import StagectlInputError
from ..io import save_figure
from ..nonlinear.preisach import load_model
from ..stages.pzt_xy.params import load_pzt
from ..stages.pzt_xy.plants import pzt_xy_plant
from ..sim import simulate
from ._common import print_json, quantity_type, seed_int, timed

log = logging.getLogger("stagectl")

__all__ = ["register", "track", "tune_pzt", "compare_pzt", "PZT_SCENARIOS", "PZT_MC"]

#: defaults of the PZT tuning (``stagectl tune`` shares its flags with the VCM path,
#: whose defaults, 16 scenarios and 200 Monte Carlo plants, would take minutes here)
PZT_SCENARIOS = 3
PZT_MC = 8


def register(sub) -> None:
    p = sub.add_parser("pzt", help="PZT flexure stage: tracking with the thesis's controllers")
    ps = p.add_subparsers(dest="pzt_command", metavar="ACTION")
    ps.required = True
    pt = ps.add_parser("track", help="track the 0.04 Hz sinusoid with one controller",
                       description="Sinusoid tracking on the simulated PZT stage (X axis).")
    pt.add_argument("--controller", required=True, choices=CONTROLLER_KINDS,
                    help="open-loop, feedforward, pid or pid+ff")
    pt.add_argument("--frequency", type=quantity_type("Hz", minimum=0.005, maximum=50.0,
                                                      why="one period is simulated; 50 Hz is "
                                                          "20 samples a period at 1 kHz"),
                    default=0.04,
                    help="sinusoid frequency (default 0.04Hz)")
    pt.add_argument("--peak", type=quantity_type("m", minimum=1e-8, maximum=1e-3,
                                                 why="a range the sensor resolves, within "
                                                     "strokes of piezo stacks"), default=16e-6,
                    help="upper end of the sinusoid (default 16um; it starts at 0)")
    pt.add_argument("--duration", type=quantity_type("s", minimum=0.01, maximum=200.0,
                                                     why="25 s take about 5 s to simulate"),
                    default=None,
                    help="simulated time (default one period)")
    pt.add_argument("--model", metavar="FILE", help="PZT stage model file (default bundled)")
    pt.add_argument("--hysteresis-model", metavar="MODEL",
                    help="saved Preisach model (JSON, V -> m of platform displacement) "
                         "instead of identifying one in the run")
    pt.add_argument("--gains", metavar="FILE",
                    help="PID gains from a pzt-xy gains file (default: the model file's "
                         "[control] gains)")
    pt.add_argument("--seed", type=seed_int, default=20141, help="random seed (default 20141)")
    pt.add_argument("--plot", metavar="PNG", help="write a figure of the run")
    pt.add_argument("--json", action="store_true", help="print one JSON object")
    pt.set_defaults(func=track)


def track(args: argparse.Namespace) -> int:
    from ..stages.pzt_xy.experiments.hysteresis import identify_on_simulated_stage

    p, mf = load_pzt(args.model)
    dt = 1.0 / p.control.sample_rate
    if args.hysteresis_model:
        model = load_model(args.hysteresis_model)
        source = str(args.hysteresis_model)
    else:
        with timed("identifying the hysteresis on the simulated stage"):
            model = identify_on_simulated_stage(p, np.random.default_rng(args.seed))[0].model_
        source = "identified in this run (thesis Fig 8.7 experiment)"
    u_lim = (0.0, p.control.voltage_limit)
    if model.u_min > u_lim[0] or model.u_max < u_lim[1]:
        raise StagectlInputError(f"hysteresis model range [{model.u_min}, {model.u_max}] V does "
                                 f"not cover the drive's {u_lim[0]}-{u_lim[1]} V")
    gains_src = "model file [control]"
    c = p.control
    kp, ki, kd, tf = c.kp, c.ki, c.kd, c.tf
    e_int = c.pid_integral_error_limit
    if args.gains:
        from ..stages.pzt_xy.tuning import gains_from_file

        g = gains_from_file(args.gains, p)
        kp, ki, kd, tf = g.kp, g.ki, g.kd, g.tf
        e_int = g.pid_integral_error_limit    # the file's (none in files without it)
        gains_src = str(args.gains)
    f, peak = args.frequency, args.peak
    reach = nominal_gain(model, u_lim[1]) * u_lim[1]
    if peak > reach:
        raise StagectlInputError(f"--peak {peak * 1e6:.3g} um exceeds the stage's reachable range "
                                 f"{reach * 1e6:.3g} um at {u_lim[1]:g} V (identified model)")
    duration = args.duration if args.duration is not None else 1.0 / f
    ref = lambda t: np.array([peak * 0.5 * (1.0 - np.cos(2 * np.pi * f * t))])  # noqa: E731
    ctrl = make_pzt_controller(args.controller, ref, dt=dt, model=model, measure=["x"],
                               drive=["u_x"], kp=kp, ki=ki, kd=kd, tf=tf,
                               u_limits=u_lim, gain=nominal_gain(model, u_lim[1]),
                               integral_error_limit=e_int)
    with timed(f"simulating {duration:.3g} s of tracking ({args.controller})"):
        res = simulate(pzt_xy_plant(pzt_params=p, axes=("x",), dt=dt), ctrl, duration,
                       rng=np.random.default_rng(args.seed + 1), record_states=False)
    from ._stability import check_bounded

    check_bounded(res.t, res["x"], travel=10 * p.hysteresis.free_stroke,
                  what=f"the platform under {args.controller}", unit_scale=1e6, unit="µm")
    err = res["x"] - res["ref_x"]
    ff = ctrl.feedforward[0] if ctrl.feedforward else None
    out = {"controller": args.controller, "frequency_hz": f, "range_um": peak * 1e6,
           "duration_s": duration, "sample_rate_hz": p.control.sample_rate,
           "max_error_pct_of_range": float(100 * np.max(np.abs(err)) / peak),
           "rms_error_um": float(np.sqrt(np.mean(err ** 2)) * 1e6),
           "max_error_um": float(np.max(np.abs(err)) * 1e6),
           "feedforward_clipped_samples": int(getattr(ff, "clipped_", 0)) if ff else 0,
           "voltage_max_V": float(np.max(res["u_x"])), "hysteresis_model": source,
           "gains": gains_src, "kp_V_per_m": kp, "ki_V_per_m_s": ki, "kd_V_s_per_m": kd,
           "tf_s": tf,
           "integral_error_limit_m": e_int if math.isfinite(e_int) else None,
           "model_file": str(mf.path)}
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        ax[0].plot(res.t, res["ref_x"] * 1e6, "k--", lw=0.8, label="reference")
        ax[0].plot(res.t, res["x"] * 1e6, lw=0.8, label=args.controller)
        ax[0].set(xlabel="time (s)", ylabel="x (µm)")
        ax[0].legend()
        ax[1].plot(res.t, err * 1e6, lw=0.6)
        ax[1].set(xlabel="time (s)", ylabel="error (µm)")
        save_figure(fig, args.plot)
    if args.json:
        print_json(out)
    else:
        print(f"{args.controller}: max error {out['max_error_pct_of_range']:.3f} % of the "
              f"{out['range_um']:.3g} um range, RMS {out['rms_error_um']:.4f} um "
              f"({duration:.3g} s at {p.control.sample_rate:.0f} Hz)")
    return 0


def compare_pzt(p, model, problem, scenarios, gains, *, start, seed: int, tuning,
                identification, progress=None, **peer):
    """The derivative-free peer (:func:`~stagectl.stages.pzt_xy.tuning.derivative_free_pzt`)
    beside the tuned ``gains``, both on the simulator cost, and the two optimisers' own
    times (``tune --compare`` and ``benchmarks/tuning_pzt.py``).

    The identified compensator both need is made once before either, so neither side
    counts it: the tuner's time is its ``tuning`` time less the ``identification``.

    Parameters
    ----------
    p, model, problem, scenarios
        The stage, the compensator's model, the tuning problem and its scenarios.
    gains : PztGains
        The tuned gains.
    start : PztGains
        The peer's start.
    seed : int
        Seed of the simulator cost's sensor noise (and the peer's).
    tuning, identification : (float, float)
        Wall and CPU seconds [s] of the identification and the tuning together, and of
        the identification alone (CPU: the process's and its finished children's).
    progress : callable, optional
        ``progress(line)``.
    **peer
        Further arguments of the peer (``max_evaluations``).

    Returns
    -------
    (dict, dict)
        The figures (``casadi_s``, ``casadi_cpu_s``, ``baseline_s``, ``baseline_cpu_s``,
        ``casadi_cost``, ``baseline_cost``, ``baseline_evaluations``, ``baseline_gains``,
        ``cpu_ratio_baseline_over_casadi``) and the peer's result.
    """
    from ..stages.pzt_xy import tuning as T
    from .tune import _cpu_s

    c1 = _cpu_s()
    bl = T.derivative_free_pzt(p, model, problem, scenarios, start=start, seed=seed,
                               progress=progress, **peer)
    bl_cpu = _cpu_s() - c1
    casadi_cost, _ = T.simulator_cost(p, model, gains, problem, scenarios, seed=seed,
                                      pid_only_limit=bl["pid_only_limit"])
    cas_s, cas_cpu = tuning[0] - identification[0], tuning[1] - identification[1]
    return ({"casadi_s": cas_s, "baseline_s": bl["seconds"],
             "casadi_cost": casadi_cost, "baseline_cost": bl["cost"],
             "baseline_evaluations": bl["evaluations"],
             "baseline_gains": bl["gains"].to_dict(),
             "casadi_cpu_s": cas_cpu, "baseline_cpu_s": bl_cpu,
             "cpu_ratio_baseline_over_casadi": bl_cpu / max(cas_cpu, 1e-9)}, bl)


def tune_pzt(args: argparse.Namespace) -> int:
    """``stagectl tune --stage pzt-xy --controller pid --objective track``: tune the PZT
    stage's PID + inverse feed-forward on the 0.04 Hz sinusoid
    (:class:`~stagectl.stages.pzt_xy.tuning.PztPidTuner`), verify on the full simulator,
    write the gains file.

    Parameters
    ----------
    args : argparse.Namespace
        ``stagectl tune`` arguments (``--scenarios``, ``--mc``, ``--max-overshoot``,
        ``--max-iter``, ``--seed``, ``--model``, ``--perturb NAME=LO:HI`` (a scenario
        factor range, NAME from :data:`~stagectl.stages.pzt_xy.tuning.SCENARIO_FIELDS`),
        ``--compare``, ``--no-feedforward`` (tune the PID alone), ``--out``, ``--json``);
        ``--scenarios``, ``--mc`` and ``--max-iter`` left at the command's defaults (16,
        200, 12) become :data:`PZT_SCENARIOS`, :data:`PZT_MC` and the problem's IPOPT
        iterations per trust-region round; the voltage limit is the model file's
        ``[control] voltage_limit`` (``--umax`` is a VCM option).
    """
    import time

    from ..report import progress_line
    from ..stages.pzt_xy import tuning as T
    from ..stages.pzt_xy.experiments.hysteresis import identify_on_simulated_stage
    from ..tuning.gains_file import GainsFile, file_sha256, write_gains_file

    if args.controller != "pid":
        raise StagectlInputError("--stage pzt-xy runs a PID with the inverse-hysteresis "
                                 f"feed-forward: give --controller pid (not {args.controller})")
    if args.objective != "track":
        raise StagectlInputError("--stage pzt-xy tunes the tracking of the thesis's 0.04 Hz "
                                 f"sinusoid: give --objective track (not {args.objective})")
    if getattr(args, "plot", None):
        raise StagectlInputError("--plot: for pzt-xy plot the run with stagectl pzt track "
                                 "--gains FILE --plot PNG")
    from ..tuning.scenarios import parse_perturbation

    ranges = dict(T.DEFAULT_SCENARIO_RANGES)
    for text in getattr(args, "perturb", []) or []:
        name, rng = parse_perturbation(text)
        if name not in T.SCENARIO_FIELDS:
            raise StagectlInputError(f"--perturb {text}: pzt-xy scenarios vary "
                                     f"{', '.join(T.SCENARIO_FIELDS)}")
        ranges[name] = rng
    emit = progress_line
    n_sc = PZT_SCENARIOS if args.scenarios == 16 else args.scenarios
    n_mc = PZT_MC if args.mc == 200 else args.mc
    from .tune import _cpu_s

    p, mf = load_pzt(args.model)
    t0, c0 = time.perf_counter(), _cpu_s()
    emit("identifying the compensator's Preisach model on the simulated stage "
         "(thesis Fig 8.7 experiment)")
    model = identify_on_simulated_stage(p, np.random.default_rng(args.seed))[0].model_
    ident_s, ident_cpu = time.perf_counter() - t0, _cpu_s() - c0
    # --max-iter: IPOPT's iterations per round, and the minimax solver's most steps
    kw = ({} if args.max_iter is None
          else {"max_iter": args.max_iter, "minimax_iter": args.max_iter})
    if getattr(args, "no_feedforward", False):
        # the PID alone with the plain integrator, as the model file's [tracking_pid]
        # (held at the stage's 0.3 um limit it integrates at most ki * 0.3 um and tracks
        # worse); the PID + feed-forward holds the stage's limit.  The PID alone needs an
        # integral up to 16 times the model file's: the grid of starts and IPOPT's rounds
        # (the minimax solver starts next to the model file's gains)
        kw.update(T.pid_alone_settings())
    if getattr(args, "settle", None) is not None:
        kw["settle_time"] = args.settle
    # the rolled-out loop draws the sensor noise the simulator cost draws with --seed
    problem = T.PztTuningProblem(max_overshoot=args.overshoot, noise_seed=args.seed, **kw)
    scen = T.pzt_scenarios(n_sc, ranges, seed=args.seed)
    tuner = T.PztPidTuner(p, model, problem, scen, progress=emit)
    res = tuner.tune()
    tuning_s, tuning_cpu = time.perf_counter() - t0, _cpu_s() - c0
    steps = "minimax steps" if problem.solver == "minimax" else "IPOPT iterations"
    emit(f"tuned in {tuning_s:.1f} s ({res.iterations} {steps}); verifying on the "
         "full simulator")
    g = res.gains
    ver = T.verify_pzt_gains(p, model, g, problem, n_mc=n_mc, ranges=ranges, seed=args.seed,
                             progress=emit)
    # the verified figures against the constraints posed (the surrogate held them; the
    # simulator, with its sensor noise, may not): said, never hidden
    violated = []
    if ver["step_overshoot_pct"] > 100 * problem.max_overshoot:
        violated.append(f"step overshoot {ver['step_overshoot_pct']:.3g} % > "
                        f"{100 * problem.max_overshoot:.3g} % (--max-overshoot)")
    if ver["step_settling_time_s"] is None or ver["step_settling_time_s"] > problem.settle_time:
        st = ver["step_settling_time_s"]
        violated.append("step not settled" if st is None else
                        f"step settling {st * 1e3:.4g} ms > {problem.settle_time * 1e3:.4g} ms")
    for v_ in violated:
        log.warning("warning: verified on the full simulator: %s", v_)
    start = T.PztGains.from_params(p)
    ver0 = T.verify_pzt_gains(p, model, start, problem, n_mc=0, seed=args.seed)
    ms = T.loop_ms(p, g)
    out = {"stage": "pzt-xy", "controller": "pid", "objective": "track",
           "feedforward": problem.feedforward,
           "gains": {"kp_V_per_m": g.kp, "ki_V_per_m_s": g.ki, "kd_V_s_per_m": g.kd,
                     "tf_s": g.tf, "dt_s": 1.0 / p.control.sample_rate,
                     "integral_error_limit_m": g.integral_error_limit or None},
           "max_error_pct_of_range": ver["max_error_pct_of_range"],
           "rms_error_um": ver["rms_error_um"],
           "settling_time_s": ver["step_settling_time_s"], "settling_time_p95_s": None,
           "settling_time_p95_note": "the Monte Carlo plants run the sinusoid only",
           "overshoot_pct": ver["step_overshoot_pct"], "peak_voltage_V": ver["peak_voltage_V"],
           "ms": ms, "tuning_time_s": tuning_s, "tuning_cpu_s": tuning_cpu,
           "identification_s": ident_s, "identification_cpu_s": ident_cpu,
           "solver_status": res.solver_status,
           "iterations": res.iterations, "surrogate_cost": res.cost,
           "binding_constraints": res.binding, "constraints_violated": violated,
           "scenarios": len(scen),
           "scenario_factors": [s.factors for s in scen], "verified": ver,
           "model_file_gains": {"gains": start.to_dict(), "verified": ver0,
                                "ms": T.loop_ms(p, start)},
           "surrogate": res.surrogate, "starts": res.starts, "problem": problem.to_dict()}
    if args.compare:
        emit("derivative-free peer: Nelder-Mead on the full simulator")
        cmp, _ = compare_pzt(p, model, problem, scen, g, start=start, seed=args.seed,
                             tuning=(tuning_s, tuning_cpu), identification=(ident_s, ident_cpu),
                             progress=emit)
        out.update(cmp)
        out.update({"time_ratio_baseline_over_casadi": cmp["baseline_s"] / cmp["casadi_s"],
                    "cost_ratio_baseline_over_casadi": cmp["baseline_cost"] / cmp["casadi_cost"]})
    if args.out:
        meta = {"title": ("PZT flexure stage PID + inverse-Preisach feed-forward, tuned for "
                          "the 0.04 Hz sinusoid" if problem.feedforward else
                          "PZT flexure stage PID alone (no feed-forward), tuned for the "
                          "0.04 Hz sinusoid"),
                "model": str(mf.path), "model_sha256": file_sha256(mf.path),
                "solver": ("casadi + linear programs (exact-tick minimax, trust region)"
                           if problem.solver == "minimax" else
                           "casadi/ipopt (trust-region rounds)"),
                "solver_status": res.solver_status}
        tuning = {"objective": "worst max + RMS tracking error of the sinusoid",
                  "structure": problem.kind,
                  "frequency_hz": problem.frequency, "range_m": problem.hi - problem.lo,
                  "step_height_m": problem.step_height, "step_time_s": problem.step_time,
                  "max_overshoot": problem.max_overshoot,
                  "settle_time_s": problem.settle_time, "settle_band": problem.settle_band,
                  "scenarios": len(scen), "scenario_seed": args.seed,
                  "scenario_ranges": ", ".join(f"{k}={a:g}:{b:g}" for k, (a, b)
                                               in ranges.items()),
                  "tuning_time_s": tuning_s, "ms": ms}
        verified = {k: v for k, v in ver.items() if v is not None}
        write_gains_file(args.out, GainsFile("pid", "pzt-xy",
                                             {"kp": g.kp, "ki": g.ki, "kd": g.kd, "tf": g.tf,
                                              "dt": 1.0 / p.control.sample_rate,
                                              "integral_error_limit": g.integral_error_limit},
                                             meta, tuning, verified),
                         source=f"stagectl tune --stage pzt-xy ({res.solver_status})")
        out["gains_file"] = args.out
    if args.json:
        print_json(out)
        return 0
    v = ver
    print(f"pzt-xy {problem.label} tuned ({len(scen)} scenarios) in {tuning_s:.1f} s: "
          f"{res.solver_status}, Ms {ms:.2f}")
    print(f"  kp = {g.kp * 1e-6:.4g} V/um   ki = {g.ki * 1e-6:.4g} V/(um s)   "
          f"kd = {g.kd * 1e-6:.4g} V s/um   tf = {g.tf * 1e3:.3g} ms")
    print(f"  verified 0.04 Hz sinusoid: max error {v['max_error_pct_of_range']:.3f} % of range, "
          f"RMS {v['rms_error_um']:.4f} um (model-file gains: "
          f"{ver0['max_error_pct_of_range']:.3f} %, {ver0['rms_error_um']:.4f} um)")
    st = v["step_settling_time_s"]
    print(f"  verified 9.6 um step: overshoot {v['step_overshoot_pct']:.2f} % (model-file gains "
          f"{ver0['step_overshoot_pct']:.2f} %), settling "
          + ("not settled" if st is None else f"{st * 1e3:.0f} ms"))
    if n_mc:
        print(f"  over {n_mc} perturbed plants: max error worst {v['mc_max_error_pct_worst']:.3f} %, "
              f"median {v['mc_max_error_pct_median']:.3f} %")
    if "casadi_cost" in out:
        print(f"  derivative-free peer: cost {out['baseline_cost']:.4f} in {out['baseline_s']:.1f} s; "
              f"CasADi cost {out['casadi_cost']:.4f} in {out['casadi_s']:.1f} s")
    if args.out:
        print(f"  gains written to {args.out}")
    return 0
