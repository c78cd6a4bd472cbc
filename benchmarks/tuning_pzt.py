"""PZT stage PID + feed-forward tuning: CasADi (exact-tick minimax) against a derivative-free
peer, and the verified figures of the hand gains, the model file's gains and the tuned gains.

The problem is ``stagectl tune --stage pzt-xy --controller pid --objective track``: the
PID + inverse-Preisach feed-forward (the compensator identified in the run by the
thesis's Fig 8.7 experiment) rolled out over the 0.04 Hz, 16 um sinusoid (one period) on
3 plant scenarios (nominal + 2 seeded draws of stroke, amplifier bandwidth and damping,
hysteresis rate dependence and memoryless share, creep, PZT stiffness and stage mass),
worst max + mean RMS error, with the 9.6 um step's overshoot <= 1 % (the mean + 2
standard deviations over 8 sensor-noise draws) and 2 % settling within 0.125 s on the
nominal plant.  The peer is scipy's Nelder-Mead from the same start (40 evaluations),
every evaluation full simulator runs of the same scenarios, both scored with the same
simulator cost; both start from the model file's ``[control]`` gains (the hand gains'
ki was set for the plain integrator: with the input limit the PID alone would barely
integrate, and the grid around it does not reach a useful ki), and the tuning may not worsen
the PID-alone sinusoid (the thesis's PID experiment runs the same gains; the simulator
cost scores that limit too).  Every
figure is simulated in this run on the full simulator
(sensor noise, amplifier rails, rate-dependent PI stack hysteresis, log creep); the
sinusoid's max error is given for several noise seeds because it is a peak of a noisy
signal.  The full run also tunes the PID alone (``--no-feedforward``, IPOPT's rounds from
its grid of starts: the thesis's
PID experiment, its own step within 1 % overshoot and settled within 0.35 s) and sets
it beside the model file's ``[tracking_pid]`` gains and the ``[control]`` gains run
alone.  The tuner and the peer run the model file's integrator input limit
(``[control] integral_error_limit``, held); the hand gains are verified with the plain
integrator they were set for.  ``--quick``: no peer, no PID-alone tuning, 2 Monte Carlo
plants, 2 noise seeds.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.report import ExperimentContext, ExperimentResult, Row, benchmark_main  # noqa: E402

THESIS_PID_FF = 2.95        # Huang 2011, section 8.4: PID + FF max error, % of range
#: the gains the model file held before this tuner (chosen by a grid search on the
#: previous, Preisach-density plant), a reference row (plain integrator):
#: kp [V/m], ki [V/(m s)], kd [V s/m], tf [s]
HAND_GAINS = (8.0e6, 10.0e6, 0.3e6, 0.01)


def _figures(p, model, gains, problem, seeds, n_mc, seed, progress):
    from stagectl.stages.pzt_xy import tuning as T

    ver = T.verify_pzt_gains(p, model, gains, problem, n_mc=n_mc, seed=seed, progress=progress)
    mx = [T.sinusoid_run(p, model, gains, problem, seed=s)["max_error_pct_of_range"]
          for s in seeds]
    ver["max_error_pct_noise_seeds"] = mx
    ver["max_error_pct_mean"] = float(np.mean(mx))
    os_ = [T.step_run(p, model, gains, problem, seed=seed + 10 + k, duration=2.0)["overshoot_pct"]
           for k in range(10)]
    ver["step_overshoot_pct_noise_seeds"] = os_
    ver["step_overshoot_pct_max_over_seeds"] = float(np.max(os_))
    ver["step_overshoot_fraction_within_1pct"] = float(np.mean(np.array(os_) <= 1.0))
    ver["ms"] = T.loop_ms(p, gains)
    return ver


def _pid_alone(ctx, p, model, seed, seeds, rows, values, figs):
    """The PID alone tuned for the sinusoid (``tune --no-feedforward --settle 0.35s``),
    against the model file's [tracking_pid] gains and the [control] gains run alone."""
    from stagectl.stages.pzt_xy import tuning as T

    problem = T.PztTuningProblem(settle_time=0.35, noise_seed=seed,   # as tune --no-feedforward
                                 **T.pid_alone_settings())
    scen = T.pzt_scenarios(3, seed=seed)
    t0 = time.perf_counter()
    res = T.PztPidTuner(p, model, problem, scen, progress=ctx.progress).tune()
    wall = time.perf_counter() - t0
    tp = p.tracking_pid
    sets = {"tuned": res.gains}
    if tp is not None:
        sets["model file [tracking_pid]"] = T.PztGains(tp.kp, tp.ki, tp.kd, tp.tf)
    ver = {}
    for name, g in sets.items():
        ctx.progress(f"pzt tuning: verifying the PID alone with the {name} gains")
        v = T.verify_pzt_gains(p, model, g, problem, n_mc=0, seed=seed)
        v["max_error_pct_noise_seeds"] = [
            T.sinusoid_run(p, model, g, problem, seed=s_, kind="pid")["max_error_pct_of_range"]
            for s_ in seeds]
        v["max_error_pct_mean"] = float(np.mean(v["max_error_pct_noise_seeds"]))
        v["ms"] = T.loop_ms(p, g)
        ver[name] = v
    t = ver["tuned"]
    base = figs["model file"]["pid_only_max_error_pct_of_range"]
    mf = ver.get("model file [tracking_pid]")
    rows += [
        Row("tuned PID alone (no FF): 0.04 Hz sinusoid max error", 5.9,
            t["max_error_pct_of_range"], "% of range", "< [control] gains alone",
            t["max_error_pct_of_range"] < base,
            f"[control] gains alone {base:.3f} %; mean over {len(seeds)} noise seeds "
            f"{t['max_error_pct_mean']:.3f} %"
            + ("" if mf is None else f"; model file [tracking_pid] {mf['max_error_pct_of_range']:.3f} %")),
        Row("tuned PID alone: 9.6 um step overshoot", None, t["step_overshoot_pct"], "%", "<= 1",
            t["step_overshoot_pct"] <= 1.0,
            f"settling within {problem.settle_time:g} s required (the open-loop settling of "
            "Fig 8.5; the PID alone cannot reach the PID+FF's 0.125 s)"),
        Row("tuned PID alone: Ms of the linearised loop", None, t["ms"], "", "", None,
            f"tuned in {wall:.1f} s; gains kp {res.gains.kp * 1e-6:.4g} V/um, "
            f"ki {res.gains.ki * 1e-6:.4g} V/(um s), kd {res.gains.kd * 1e-6:.4g} V s/um"),
    ]
    values["pid_alone"] = {"gains": {k: g.to_dict() for k, g in sets.items()}, "verified": ver,
                           "tuning_time_s": wall, "solver_status": res.solver_status,
                           "binding_constraints": res.binding, "problem": problem.to_dict()}


def run(ctx: ExperimentContext) -> ExperimentResult:
    from stagectl.stages.pzt_xy import tuning as T
    from stagectl.stages.pzt_xy.experiments.hysteresis import identify_on_simulated_stage
    from stagectl.stages.pzt_xy.params import load_pzt

    p, _ = load_pzt()
    seed = ctx.seed
    n_mc = 2 if ctx.quick else 8
    seeds = [seed + 1 + 100 * k for k in range(2 if ctx.quick else 5)]
    from stagectl.cli.pzt import compare_pzt
    from stagectl.cli.tune import _cpu_s

    t0, c0, k0 = time.perf_counter(), time.process_time(), _cpu_s()
    ctx.progress("pzt tuning: identifying the compensator (Fig 8.7 experiment)")
    model = identify_on_simulated_stage(p, np.random.default_rng(seed))[0].model_
    ident_wall, ident_cpu = time.perf_counter() - t0, _cpu_s() - k0
    problem = T.PztTuningProblem(noise_seed=seed)       # the simulator cost's noise draws
    scen = T.pzt_scenarios(3, seed=seed)
    res = T.PztPidTuner(p, model, problem, scen, progress=ctx.progress).tune(
        start=T.PztGains.from_params(p))
    wall, cpu, cpu_all = time.perf_counter() - t0, time.process_time() - c0, _cpu_s() - k0
    sets = {"hand": T.PztGains(*HAND_GAINS), "model file": T.PztGains.from_params(p),
            "tuned": res.gains}
    figs = {}
    for name, g in sets.items():
        ctx.progress(f"pzt tuning: verifying the {name} gains")
        figs[name] = _figures(p, model, g, problem, seeds, n_mc, seed, ctx.progress)
    t, h = figs["tuned"], figs["hand"]
    rows = [
        Row("tuned PID+FF: 0.04 Hz sinusoid max error (nominal)", THESIS_PID_FF,
            t["max_error_pct_of_range"], "% of range", "<= 2", t["max_error_pct_of_range"] <= 2.0,
            f"RMS {t['rms_error_um']:.4f} um"),
        Row(f"tuned: max error, mean over {len(seeds)} noise seeds", None, t["max_error_pct_mean"],
            "% of range", "<= hand gains", t["max_error_pct_mean"] <= h["max_error_pct_mean"],
            f"hand gains {h['max_error_pct_mean']:.3f} %, model file "
            f"{figs['model file']['max_error_pct_mean']:.3f} %"),
        Row("tuned: 9.6 um step overshoot", 0.0, t["step_overshoot_pct"], "%", "<= 1",
            t["step_overshoot_pct"] <= 1.0, f"hand gains {h['step_overshoot_pct']:.2f} %"),
        Row("tuned: step overshoot, largest over 10 noise seeds", None,
            t["step_overshoot_pct_max_over_seeds"], "%", "<= 1",
            t["step_overshoot_pct_max_over_seeds"] <= 1.0,
            f"within 1 % on {100 * t['step_overshoot_fraction_within_1pct']:.0f} % of the seeds; "
            f"hand gains up to {h['step_overshoot_pct_max_over_seeds']:.2f} %"),
        Row("tuned: 9.6 um step settling (2 %, after the step)", 0.125,
            "not settled" if t["step_settling_time_s"] is None
            else t["step_settling_time_s"],
            "s", "< 0.125", t["step_settling_time_s"] is not None
            and t["step_settling_time_s"] < 0.125),
        Row("tuned gains, PID alone (no FF): sinusoid max error", 5.9,
            t["pid_only_max_error_pct_of_range"], "% of range", "<= hand gains",
            t["pid_only_max_error_pct_of_range"] <= h["pid_only_max_error_pct_of_range"] + 0.05,
            f"hand gains {h['pid_only_max_error_pct_of_range']:.3f} %; the thesis's PID "
            "experiment runs the same gains (0.05 % noise allowance)"),
        Row(f"tuned: worst max error over {n_mc} perturbed plants", None,
            t["mc_max_error_pct_worst"], "% of range", "", None,
            f"hand gains {h['mc_max_error_pct_worst']:.3f} %"),
        Row("tuned: Ms of the linearised loop", None, t["ms"], "", "", None,
            f"hand gains {h['ms']:.2f}"),
        Row("tuning time (identification + CasADi), wall", None, wall, "s", "< 60", wall < 60.0,
            f"CPU {cpu:.1f} s in this process (the C compiler runs in its own)"),
    ]
    values = {"tuning_time_s": wall, "tuning_cpu_s": cpu, "solver_status": res.solver_status,
              "iterations": res.iterations, "surrogate_cost": res.cost,
              "binding_constraints": res.binding, "gains": {k: g.to_dict() for k, g in sets.items()},
              "verified": figs, "scenarios": [s.factors for s in scen], "problem": problem.to_dict()}
    if not ctx.quick:
        ctx.progress("pzt tuning: derivative-free peer (Nelder-Mead on the full simulator)")
        cmp, bl = compare_pzt(p, model, problem, scen, res.gains,
                              start=T.PztGains.from_params(p), seed=seed, tuning=(wall, cpu_all),
                              identification=(ident_wall, ident_cpu), max_evaluations=40,
                              progress=ctx.progress)
        casadi_cost, cas_wall, cas_cpu = cmp["casadi_cost"], cmp["casadi_s"], cmp["casadi_cpu_s"]
        bl_cpu, crt = cmp["baseline_cpu_s"], cmp["cpu_ratio_baseline_over_casadi"]
        cr, tr = bl["cost"] / casadi_cost, bl["seconds"] / cas_wall
        values.update(cmp)
        values.update({"identification_s": ident_wall, "identification_cpu_s": ident_cpu,
                       "pid_only_limit": bl["pid_only_limit"]})
        rows += [
            Row("simulator cost: CasADi / Nelder-Mead", None,
                f"{casadi_cost:.4f} / {bl['cost']:.4f}", "", "", None,
                f"Nelder-Mead: {bl['evaluations']} evaluations"),
            Row("cost ratio Nelder-Mead / CasADi", None, cr, "x", ">= 1", cr >= 1.0),
            Row("time ratio Nelder-Mead / CasADi, wall", None, tr, "x", ">= 5", tr >= 5.0,
                f"CasADi {cas_wall:.1f} s, Nelder-Mead {bl['seconds']:.1f} s (the "
                f"identification both use, {ident_wall:.1f} s, in neither)"),
            Row("time ratio Nelder-Mead / CasADi, CPU", None, crt, "x", ">= 5", crt >= 5.0,
                f"CasADi {cas_cpu:.1f} CPU s with the C compiler, Nelder-Mead {bl_cpu:.1f} "
                "CPU s (with its BLAS threads)"),
        ]
    if not ctx.quick:
        _pid_alone(ctx, p, model, seed, seeds, rows, values, figs)
    return ExperimentResult("tuning_pzt", "PZT PID + feed-forward tuning (CasADi minimax vs "
                            "Nelder-Mead), verified on the full simulator", rows, values,
                            notes="The thesis gives no PID gains; 'hand' are the earlier "
                                  "model-file gains, 'model file' the current ones.")


if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
