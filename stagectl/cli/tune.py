"""``stagectl tune``: CasADi/IPOPT tuning of the VCM position PID, validated on the
nonlinear plant (friction, quantisation, saturation)."""

from __future__ import annotations

import argparse
from datetime import datetime, timezone

import numpy as np

from ..control.pid import DiscretePID, PIDController
from ..io import save_figure, write_atomic
from ..metrics.step import step_metrics
from ..stages.vcm_xy.params import load_vcm
from ..params.pid import PidGains, pid_gains_toml
from ..stages.vcm_xy.plants import vcm_axis_with_drive, vcm_sampled_plant
from ..sim import simulate
from ..tuning.pid import PidTuner
from ._common import print_json, quantity_type

__all__ = ["register", "tune_vcm"]


def register(sub) -> None:
    p = sub.add_parser("tune", help="tune the VCM position PID with CasADi/IPOPT",
                       description="Tune kp, ki, kd of the discrete position PID of a VCM axis "
                                   "on its linear model (step + friction load, overshoot, "
                                   "voltage and settling-band constraints) with CasADi/IPOPT, "
                                   "then run the step on the nonlinear plant.")
    p.add_argument("--axis", choices=["x", "y"], default="x")
    p.add_argument("--model", metavar="FILE", help="VCM model file (default: bundled)")
    p.add_argument("--step", type=quantity_type("m"), default=2e-3, help="step height (default 2mm)")
    p.add_argument("--overshoot", type=quantity_type("1", positive=False), default=0.01,
                   help="allowed overshoot (default 1%%)")
    p.add_argument("--band", type=quantity_type("m"), default=1.5e-6, help="settling band (default 1.5um)")
    p.add_argument("--settle", type=quantity_type("s"), default=None,
                   help="require settling into the band by this time (e.g. 60ms)")
    p.add_argument("--horizon", type=quantity_type("s"), default=0.12, help="tuning horizon (default 120ms)")
    p.add_argument("--rate", type=quantity_type("Hz"), default=None,
                   help="position-loop rate (default: the model's position_rate)")
    p.add_argument("--no-friction-load", action="store_true",
                   help="tune without the Coulomb-friction load on the table")
    p.add_argument("--compare", action="store_true",
                   help="also run the derivative-free peer (Nelder-Mead) and report ratios")
    p.add_argument("--out", metavar="FILE", help="write the gains (TOML model-file format)")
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
    lin = tuner.evaluate(sys, r.gains)
    lin_m = step_metrics(lin["t"], lin["y"], initial=0.0, target=step, band=band)
    pid = DiscretePID(*r.gains, dt=dt, tf=tuner.tf, u_min=-params.U_max, u_max=params.U_max)
    res = simulate(vcm_sampled_plant(params, axis),
                   PIDController(pid, measure="pos_table", drive="u_cmd", reference=step),
                   1.5 * horizon)
    nl_m = step_metrics(res.t, res["pos_table_meas"], initial=0.0, target=step, band=band)
    out = {
        "axis": axis, "kp_V_per_m": r.kp, "ki_V_per_m_s": r.ki, "kd_V_s_per_m": r.kd,
        "tf_s": tuner.tf, "dt_s": dt, "cost": r.cost, "feasible": r.feasible,
        "solver": r.solver, "iterations": r.evaluations, "seconds": r.seconds,
        "spectral_radius": r.spectral_radius,
        "linear": {"settling_time_s": lin_m.settling_time_s, "overshoot_pct": lin_m.overshoot_pct,
                   "peak_voltage_V": r.max_u},
        "nonlinear": {"settling_time_s": nl_m.settling_time_s, "overshoot_pct": nl_m.overshoot_pct,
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


def run(args: argparse.Namespace) -> int:
    params, mf = load_vcm(args.model)
    rate = args.rate or params.position_rate
    out, tuner, sig = tune_vcm(params, args.axis, step=args.step, overshoot=args.overshoot,
                               band=args.band, settle=args.settle, horizon=args.horizon,
                               rate=rate, friction_load=not args.no_friction_load,
                               compare=args.compare)
    if args.out:
        g = PidGains(tuner.result_.kp, tuner.result_.ki, tuner.result_.kd, tuner.tf, 1.0 / rate)
        stamp = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
        write_atomic(args.out, pid_gains_toml(g, f"stagectl tune ({tuner.result_.solver}), {stamp}", {
            "title": f"VCM {args.axis.upper()} position PID", "model": str(mf.path)}))
        out["gains_file"] = args.out
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
        lin, res = sig["linear"], sig["nonlinear"]
        a1.plot(lin["t"] * 1e3, lin["y"] * 1e3, label="linear model (tuned on)")
        a1.plot(res.t * 1e3, res["pos_table_meas"] * 1e3, label="nonlinear plant (encoder)")
        a1.set_ylabel("position [mm]")
        a1.legend()
        a2.plot(res.t * 1e3, res["u_cmd"])
        a2.set_ylabel("u_cmd [V]")
        a2.set_xlabel("time [ms]")
        save_figure(fig, args.plot)
    if args.json:
        print_json(out)
        return 0
    print(f"VCM {args.axis.upper()} position PID tuned by {out['solver']} in {out['seconds']:.2f} s "
          f"({out['iterations']} iterations)")
    print(f"  kp = {out['kp_V_per_m']:.6g} V/m   ki = {out['ki_V_per_m_s']:.6g} V/(m s)   "
          f"kd = {out['kd_V_s_per_m']:.6g} V s/m   (tf = {out['tf_s'] * 1e6:.0f} us)")
    for k in ("linear", "nonlinear"):
        m = out[k]
        print(f"  {k:9s}: settling {m['settling_time_s'] * 1e3:7.2f} ms, overshoot "
              f"{m['overshoot_pct']:.3f} %, peak {m['peak_voltage_V']:.1f} V")
    if "derivative_free" in out:
        d = out["derivative_free"]
        print(f"  Nelder-Mead peer: cost {d['cost']:.5g} (CasADi {out['cost']:.5g}), "
              f"{d['seconds']:.2f} s, {d['evaluations']} evaluations, feasible={d['feasible']}")
    return 0
