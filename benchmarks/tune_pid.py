"""Gain tuning: CasADi/IPOPT against a derivative-free optimiser, measured in one run.

The problem: the VCM X position PID at 10 kHz on the linear axis model (PWM driver +
bond-graph plant), a 2 mm step against the Coulomb friction as a constant load,
overshoot <= 1 %, |u| <= 48 V, inside ±1.5 µm from 60 ms on (``stagectl tune``'s
default problem).  Both optimisers start from the same nominal gains; the peer is
scipy's Nelder-Mead on a penalty version, each evaluation a ``stagectl.sim`` run.
Then both gain sets run the 2 mm step on the nonlinear plant (friction, encoder).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.report import ExperimentContext, ExperimentResult, Row, benchmark_main  # noqa: E402

from stagectl.cli.tune import tune_vcm  # noqa: E402


def run(ctx: ExperimentContext) -> ExperimentResult:
    p, _ = load_vcm()
    ctx.progress("tuning with CasADi/IPOPT and Nelder-Mead")
    out, _, _ = tune_vcm(p, "x", step=2e-3, overshoot=0.01, band=1.5e-6, settle=0.06,
                         horizon=0.12, rate=p.position_rate, friction_load=True, compare=True)
    d = out["derivative_free"]
    rows = [
        Row("CasADi/IPOPT: cost J", None, out["cost"], "1", note=out["solver"]),
        Row("Nelder-Mead: cost J", None, d["cost"], "1", note=d["solver"]),
        Row("cost ratio Nelder-Mead / CasADi", None, out["cost_ratio_derivative_free_over_casadi"], "x",
            ">= 1", out["cost_ratio_derivative_free_over_casadi"] >= 1.0),
        Row("CasADi/IPOPT: time", None, out["seconds"], "s", note=f"{out['iterations']} iterations"),
        Row("Nelder-Mead: time", None, d["seconds"], "s", note=f"{d['evaluations']} evaluations"),
        Row("time ratio Nelder-Mead / CasADi", None, out["time_ratio_derivative_free_over_casadi"], "x"),
        Row("CasADi constraints all met", None, out["feasible"], ""),
        Row("Nelder-Mead constraints all met", None, d["feasible"], ""),
        Row("CasADi gains: linear-model settling (±1.5 µm)", None,
            out["linear"]["settling_time_s"] * 1e3, "ms", "<= 60", out["linear"]["settling_time_s"] <= 0.06),
        Row("CasADi gains: nonlinear-plant settling (±1.5 µm)", None,
            out["nonlinear"]["settling_time_s"] * 1e3, "ms",
            note="friction stick-slip after the overshoot; the linear friction load is a surrogate"),
        Row("CasADi gains: nonlinear-plant overshoot", None, out["nonlinear"]["overshoot_pct"], "%"),
    ]
    values = {"casadi_cost": out["cost"], "nelder_mead_cost": d["cost"],
              "cost_ratio": out["cost_ratio_derivative_free_over_casadi"],
              "casadi_s": out["seconds"], "nelder_mead_s": d["seconds"],
              "time_ratio": out["time_ratio_derivative_free_over_casadi"],
              "casadi_feasible": out["feasible"], "nelder_mead_feasible": d["feasible"],
              "gains": {"kp": out["kp_V_per_m"], "ki": out["ki_V_per_m_s"], "kd": out["kd_V_s_per_m"]},
              "linear_settling_s": out["linear"]["settling_time_s"],
              "nonlinear_settling_s": out["nonlinear"]["settling_time_s"],
              "nonlinear_overshoot_pct": out["nonlinear"]["overshoot_pct"]}
    return ExperimentResult("tune_pid", "PID tuning: CasADi/IPOPT vs Nelder-Mead (VCM X, 2 mm step)",
                            rows, values)


if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
