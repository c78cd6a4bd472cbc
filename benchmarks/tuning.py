"""Robust cascade tuning: CasADi/IPOPT against a derivative-free peer, and the verified
metrics of paper, design-rule and tuned gains (VCM, 2 mm step and 16 mm circle).

The problem is ``stagectl tune --stage vcm-x`` (and ``vcm-y``) with the axis's default
controller (X: the design rule with the in-loop disturbance observer, whose noise
intensities are tuned with the compensation and loop gains; Y: the link-force loop, its
bandwidths, dampings, observer and deflection filter tuned by
:class:`stagectl.stages.vcm_xy.tuning.link.LinkTuner`, no Ms limit): the loop over 16
plant scenarios (friction 0.5-2x, masses +-20 %), settle objective, overshoot <= 1 %,
|U| <= 24 V, Ms <= 2 (X, nominal loop);
every candidate judged on 48 plants (the 16 and 32 independent draws) with the full
simulator.  The peer is scipy's Nelder-Mead minimising that same simulator cost
(w ts_nominal + (1 - w) (mean ts + mean of the slowest 20 %) / 2, unsettled = 2 x the
record, plus the overshoot and Ms penalties) over the same 48 plants, from the best of
the same starts (on Y over the link tuner's decision vector), run to its own stopping
tolerance (``xatol`` 1e-3, ``fatol`` 1e-5; at most 1000 evaluations): its time is its
time to solve the problem; both measured in this run after the simulator's compilation
(``nlp_library_compiled`` says whether CasADi's NLP ran from its compiled library: a first
run on a machine compiles the libraries in the background and solves without them, the
same numbers more slowly).  Every
figure below is simulated in this run on the full nonlinear sampled-data simulator;
the Monte Carlo sets are 200 seeded perturbed plants (independent of the scenarios).
``--quick``: X only, 4 scenarios, 8 selection plants, 50 Monte Carlo plants.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.report import ExperimentContext, ExperimentResult, Row, benchmark_main  # noqa: E402

PAPER_MS = {"x": 63.0, "y": 65.0}      # Wang et al. 2014, section 3 (simulated 2 mm steps)


def _args(quick: bool, compare: bool, seed: int) -> argparse.Namespace:
    from stagectl.cli.tune import BASELINE_EVALUATIONS

    # ms / voltage_headroom None: the CLI's defaults (Ms <= 2, 1.25 x umax for the
    # cascade; not posed for the Y link-force loop)
    return argparse.Namespace(step=2e-3, band=1.5e-6, overshoot=0.01, umax=24.0, ms=None,
                              voltage_headroom=None, select=8 if quick else 48,
                              ipopt_starts=1, baseline_evaluations=50 if quick else BASELINE_EVALUATIONS,
                              scenarios=4 if quick else 16, perturb=[], friction_range="0.5:2",
                              mass_spread=0.2, mc=50 if quick else 200, seed=seed, max_iter=6,
                              horizon=None, objective="settle", compare=compare,
                              velocity=None, friction=None)


def _circle_errors(p, axis, gains):
    from stagectl.stages.vcm_xy.cascade import simulate_axis
    from stagectl.trajectories import Circle, TimeWarp

    traj = TimeWarp(Circle(16e-3, 0.05, turns=1.0), 0.1)
    r = simulate_axis(p, axis, gains, traj, traj_axis=axis)
    e = r["pos_table"] - r["x_ref"]
    return float(np.max(np.abs(e))), float(np.sqrt(np.mean(e ** 2)))


def _ms(v):
    return None if v is None else v * 1e3


def run(ctx: ExperimentContext) -> ExperimentResult:
    from stagectl.cli.tune import start_gains, tune_cascade
    from stagectl.stages.vcm_xy.cascade import resolve_gains
    from stagectl.stages.vcm_xy.params import load_vcm
    from stagectl.stages.vcm_xy.tuning.cascade import InfeasibleTuningError
    from stagectl.stages.vcm_xy.tuning.verify import verify_step

    p, _ = load_vcm()
    rows, values = [], {}
    for axis in (("x",) if ctx.quick else ("x", "y")):
        args = _args(ctx.quick, compare=True, seed=2014)
        ctx.progress(f"{axis}: tuning (CasADi) and verifying")
        relaxed = None
        try:
            out, tuned = tune_cascade(p, None, axis, args, ctx.progress)
        except InfeasibleTuningError as exc:
            # the default problem has no feasible start: say so, then relax it
            relaxed = {"voltage_headroom": 3.0, "ms": 8.0}
            rows.append(Row(f"{axis.upper()} default problem (Ms <= 2, command <= 1.25 x 24 V)",
                            None, "infeasible", "", note=str(exc).split(";")[1].strip()))
            values[f"{axis}_default_problem"] = {"feasible": False, "message": str(exc)}
            vars(args).update(relaxed)
            ctx.progress(f"{axis}: infeasible ({exc}); relaxed to {relaxed}")
            out, tuned = tune_cascade(p, None, axis, args, ctx.progress)
        v = out["verified"]
        sets = {"paper-sim": resolve_gains("paper-sim", p, axis),
                "design-rule": resolve_gains("design-rule", p, axis), "tuned": tuned}
        if axis == "x":
            # the X default controller (design rule with the observer): the tuner's start
            sets["observer design-rule"] = start_gains(p, None, axis, args)
        ver = {}
        for name, g in sets.items():
            ctx.progress(f"{axis}: verifying {name} gains (step, Monte Carlo, circle)")
            m = v if name == "tuned" else verify_step(p, axis, g, n_mc=args.mc, seed=args.seed)
            cmax, crms = _circle_errors(p, axis, g)
            ver[name] = {"step_settling_s": m["settling_time_s"],
                         "step_overshoot_pct": m["overshoot_pct"],
                         "step_peak_voltage_V": m["peak_voltage_V"],
                         "step_settling_p95_s": m.get("settling_time_p95_s"),
                         "step_settled_fraction": m.get("settled_fraction"),
                         "circle16_max_error_m": cmax, "circle16_rms_error_m": crms}
        values[axis] = {"verified": ver, "tuning_time_s": out["tuning_time_s"],
                        "tuning_cpu_s": out["tuning_cpu_s"], "relaxed": relaxed,
                        "solver_status": out["solver_status"], "ms": out["ms"],
                        "ms_nominal": out["ms_nominal"],
                        "nlp_library_compiled": out["nlp_library_compiled"],
                        "gains": out["gains"], "velocity": out["velocity_estimator"],
                        "friction": out["friction_compensation"],
                        "settling_time_s": v["settling_time_s"],
                        "settling_time_p95_s": v.get("settling_time_p95_s"),
                        "overshoot_pct": v["overshoot_pct"], "peak_voltage_V": v["peak_voltage_V"]}
        A = axis.upper() + (" (relaxed: Ms <= 8, command <= 3 x 24 V)" if relaxed else "")
        t = ver["tuned"]
        rows += [
            Row(f"{A} tuned: 2 mm step settling (±1.5 µm, nominal)", PAPER_MS[axis],
                _ms(t["step_settling_s"]), "ms", "<= 35",
                t["step_settling_s"] is not None and t["step_settling_s"] <= 0.035,
                ("link-force loop" if out["position_loop"] == "link" else "cascade")
                + f", velocity {out['velocity_estimator']}, friction "
                f"{out['friction_compensation']}; verified on the nonlinear simulator; paper "
                "value for reference"),
            Row(f"{A} tuned: overshoot (nominal)", None, t["step_overshoot_pct"], "%", "<= 1",
                t["step_overshoot_pct"] <= 1.0),
            Row(f"{A} tuned: peak voltage (nominal)", None, t["step_peak_voltage_V"], "V", "<= 24",
                t["step_peak_voltage_V"] <= 24.0 + 1e-9),
            Row(f"{A} tuned: p95 settling over {args.mc} perturbed plants", None,
                _ms(t["step_settling_p95_s"]), "ms", "<= 50",
                t["step_settling_p95_s"] is not None and t["step_settling_p95_s"] <= 0.05,
                f"settled within 250 ms: {100 * t['step_settled_fraction']:.0f} % (— = p95 plant "
                "never settles)"),
            *([Row(f"{A} tuned: Ms of the linearised nominal loop", None, out["ms_nominal"], "",
                   f"<= {out['constraints']['ms_max']:g}",
                   out["ms_nominal"] <= out["constraints"]["ms_max"] + 1e-9,
                   f"the largest over the {args.scenarios} scenarios {out['ms']:.3f} (not bounded)")]
              if out["ms_nominal"] is not None else []),
            Row(f"{A} tuning time ({args.scenarios} scenarios, {args.select} selection plants)",
                None, out["tuning_time_s"], "s", "<= 60", out["tuning_time_s"] <= 60,
                f"{out['tuning_cpu_s']:.1f} CPU s (shared 2-core machine); {out['solver_status']}"),
        ]
        for name in [k for k in sets if k != "tuned"]:
            g = ver[name]
            rows.append(Row(f"{A} {name}: step settling / p95 / circle max error", None,
                            f"{_fmt_ms(g['step_settling_s'])} / {_fmt_ms(g['step_settling_p95_s'])} / "
                            f"{g['circle16_max_error_m'] * 1e6:.2f} µm", "",
                            note=f"{g['step_peak_voltage_V']:.0f} V peak (the stage's 48 V supply)"))
        rows.append(Row(f"{A} tuned: 16 mm circle max |error|", None,
                        t["circle16_max_error_m"] * 1e6, "µm",
                        note=f"RMS {t['circle16_rms_error_m'] * 1e6:.2f} µm (tuned for the step)"))
        if "casadi_cost" in out:
            cr = out["cost_ratio_baseline_over_casadi"]
            tr = out["time_ratio_baseline_over_casadi"]
            keys = ("casadi_s", "baseline_s", "casadi_cost", "baseline_cost", "casadi_cpu_s",
                    "baseline_cpu_s", "baseline_evaluations", "baseline_converged",
                    "baseline_s_to_casadi_cost",
                    "cost_ratio_baseline_over_casadi", "time_ratio_baseline_over_casadi",
                    "cpu_ratio_baseline_over_casadi", "baseline_verified", "casadi_cost_heldout",
                    "baseline_cost_heldout", "cost_ratio_heldout_baseline_over_casadi")
            # X's at the top level (the keys of the first version), Y's under "y"
            (values if axis == "x" else values[axis]).update({k: out[k] for k in keys})
            # the BLAS threads both optimisers ran with (the peer's simulator cost calls
            # numpy's linear algebra; its threads spin on a loaded machine)
            values["blas_threads"] = {k: os.environ.get(k, "library default")
                                      for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                "MKL_NUM_THREADS")}
            reach = out["baseline_s_to_casadi_cost"]
            bv = out["baseline_verified"]
            rows += [
                Row(f"{A} simulator cost: CasADi / Nelder-Mead", None,
                    f"{out['casadi_cost'] * 1e3:.2f} / {out['baseline_cost'] * 1e3:.2f}", "ms",
                    note=f"Nelder-Mead gains verified: nominal {_fmt_ms(bv['settling_time_s'])}, "
                         f"p95 {_fmt_ms(bv['settling_time_p95_s'])}"),
                Row(f"{A} cost ratio Nelder-Mead / CasADi", None, cr, "x", ">= 1", cr >= 1.0),
                Row(f"{A} cost ratio on the {args.mc + 1} verification plants (not selected on)", None,
                    out["cost_ratio_heldout_baseline_over_casadi"], "x",
                    note=f"CasADi {out['casadi_cost_heldout'] * 1e3:.2f} ms, Nelder-Mead "
                         f"{out['baseline_cost_heldout'] * 1e3:.2f} ms"),
                Row(f"{A} time ratio Nelder-Mead / CasADi", None, tr, "x", ">= 5",
                    tr >= 5.0 and cr >= 1.0,
                    f"CasADi {out['casadi_s']:.1f} s ({out['casadi_cpu_s']:.1f} CPU s, NLP "
                    + ("compiled" if out["nlp_library_compiled"] else
                       "not compiled yet: run again") + "), "
                    f"Nelder-Mead {out['baseline_s']:.1f} s ({out['baseline_cpu_s']:.1f} CPU s, "
                    f"{out['baseline_evaluations']} simulator runs, "
                    + ("to its tolerance" if out["baseline_converged"] else "stopped by the cap")
                    + "; BLAS threads "
                    f"{os.environ.get('OPENBLAS_NUM_THREADS', 'default')}); Nelder-Mead reached "
                    "CasADi's cost after "
                    + (f"{reach:.1f} s" if reach is not None else "— (never)")),
            ]
    return ExperimentResult("tuning", "Robust VCM cascade tuning (CasADi/IPOPT vs Nelder-Mead), verified",
                            rows, values)


def _fmt_ms(t):
    return "—" if t is None else f"{t * 1e3:.1f} ms"


if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
