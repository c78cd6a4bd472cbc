"""VCM X/Y plants (Wang et al. 2014, section 2.2): modes, DC gains, Bode plots, and the
simulator's cross-check against python-control on the linear loop."""

from __future__ import annotations

import control as ct
import numpy as np

from ....control.pid import DiscretePID, PIDController
from ....io import save_figure
from ..params import load_vcm
from ..plants import vcm_axis_with_drive, vcm_dc_gains, vcm_sampled_plant, vcm_x_axis, vcm_y_axis
from ....report import ExperimentContext, ExperimentResult, Row
from ....sim import simulate
from ..time_optimal import vcm_minimum_time_move

__all__ = ["TITLE", "run", "linear_crosscheck"]

TITLE = "VCM stage plants: bond-graph modes, simulator cross-check, physical limit"


def linear_crosscheck(p, axis: str, t_final: float = 0.05) -> float:
    """Largest relative difference between :func:`simulate` and python-control's
    ``forced_response`` of the discretised closed loop (no friction/quantisation)."""
    dt = 1.0 / p.position_rate
    plant = vcm_sampled_plant(p, axis, friction=False, quantize=False)
    plant.input_limits.clear()
    loop = PIDController(DiscretePID(1e4, 5e4, 30.0, dt=dt, tf=2e-4), measure="pos_table",
                         drive="u_cmd", reference=2e-3)
    res = simulate(plant, loop, t_final)
    sys = vcm_axis_with_drive(p, axis)[["pos_table"], ["u_cmd"]]
    sys.set_inputs(["u"])
    sys.set_outputs(["y"])
    cl = ct.interconnect([ct.c2d(sys, dt, "zoh"), loop.pid.to_statespace()], inputs=["r"], outputs=["y"])
    ref = ct.forced_response(cl, res.t, np.full(res.t.shape, 2e-3))
    return float(np.max(np.abs(res["pos_table"] - np.ravel(ref.outputs))) / np.max(np.abs(ref.outputs)))


def _modes(sys):
    return sorted({round(abs(s) / (2 * np.pi), 3) for s in sys.poles() if s.imag > 0})


def run(ctx: ExperimentContext) -> ExperimentResult:
    p, mf = load_vcm()
    rows, values = [], {}
    for axis, sys in (("x", vcm_x_axis(p)), ("y", vcm_y_axis(p))):
        modes = _modes(sys)
        g = vcm_dc_gains(sys)
        hand = 1.0 / (p.KB + p.Rm * p.mu / p.KF)
        rows.append(Row(f"{axis.upper()} axis: oscillatory modes", None, modes, "Hz",
                        note="coil connection K1 is the highest"))
        rows.append(Row(f"{axis.upper()} axis: DC gain U -> table velocity", hand,
                        g["vel_table/U"], "m/(V*s)", "= 1/(KB + Rm mu/KF)",
                        bool(np.isclose(g["vel_table/U"], hand, rtol=1e-9)),
                        note="paper column: hand derivation"))
        err = linear_crosscheck(p, axis)
        rows.append(Row(f"{axis.upper()} axis: simulator vs python-control (linear loop)", None,
                        err, "relative", "< 1e-9", err < 1e-9))
        values[f"{axis}_modes_hz"] = modes
        values[f"{axis}_dc_gain_vel_per_V"] = g["vel_table/U"]
        values[f"{axis}_linear_crosscheck_rel"] = err
    for U, ref in ((24.0, 20.5), (p.U_max, 14.3 if p.U_max == 48.0 else None)):
        t = vcm_minimum_time_move(p, "x", U_max=U).duration
        rows.append(Row(f"X: minimum-time 2 mm rest-to-rest move, |U| <= {U:g} V (rigid body)", ref,
                        t * 1e3, "ms", note="reference: rigid-body estimate; the paper's 2 mm step "
                                           "settles in 63-64 ms"))
        values[f"x_min_time_2mm_{U:g}V_s"] = t
    path = ctx.plot_path("vcm_plants_bode.png")
    if path is not None:
        import matplotlib.pyplot as plt

        fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
        w = 2 * np.pi * np.logspace(0, 3.5, 600)        # 1 Hz to about 3 kHz
        for axis in ("x", "y"):
            sys = vcm_axis_with_drive(p, axis)[["pos_table"], ["u_cmd"]]
            fr = sys.frequency_response(w)
            a1.loglog(w / (2 * np.pi), np.abs(fr.complex).ravel(), label=f"{axis.upper()} axis")
            ph = np.unwrap(np.angle(fr.complex).ravel()) * 180 / np.pi
            ph -= 360.0 * np.round(ph[0] / 360.0)         # start within +-180 deg
            a2.semilogx(w / (2 * np.pi), ph, label=f"{axis.upper()} axis")
        a1.set_ylabel("|pos / u_cmd| [m/V]")
        a1.legend()
        a2.set_ylabel("phase [deg]")
        a2.set_yticks(np.arange(-630, 1, 90))
        a2.set_xlabel("frequency [Hz]")
        for a in (a1, a2):
            a.grid(True, which="both", alpha=0.3)
        fig.suptitle("VCM axes with PWM driver (Wang et al. 2014 model, assumed Mr/Ks/Ts)")
        plots = [save_figure(fig, path)]
    else:
        plots = []
    assumed = sorted(k for k, e in mf.entries.items() if e.assumed)
    return ExperimentResult("vcm_plants", TITLE, rows, values, plots,
                            notes="Assumed (not given in the paper): " + ", ".join(assumed) + ".")
