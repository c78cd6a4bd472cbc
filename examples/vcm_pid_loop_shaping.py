"""PID for the VCM stage's X axis by loop shaping, checked in the sampled-data simulator.

A stage engineer's first design: a PID on the table encoder driving the PWM command
``u_cmd``, with no model of the friction.

1. Take the linear plant ``u_cmd -> pos_table`` (PWM driver, coil, coil-table
   spring, table) from ``sc.vcm_axis_with_drive``.
2. Shape the loop with python-control: choose a crossover frequency, put the
   integral zero a factor below it, and pick the derivative time that gives the
   phase margin asked for; read the margins back with ``ct.stability_margins``, for
   the continuous loop and for the discrete loop (the PID's own discrete
   state-space form behind a zero-order-hold plant).
3. Run a 2 mm step in the sampled-data simulator, once with the plant's Stribeck
   friction and encoder quantisation and once without friction, and measure the
   settling time into the +-1.5 um band and the overshoot.

What the friction does: a linear PID has no term that cancels the Coulomb/static
friction (11 N on this stage).  After the overshoot the table stops outside the
band and sticks: the proportional force on a few tens of micrometres is below the
breakaway force, so nothing moves until the integrator has unwound far enough for
the motor force to beat the static friction; then the table slides in.  The stuck
interval adds directly to the settling time (the script measures it: the time the
table rests outside the band): the integrator has to swing from the force that
kept the table moving to the breakaway force the other way, at the slow rate of
``ki`` times the ten-micrometre overshoot.  Without friction the same gains settle
an order of magnitude sooner.  That gap is why the stage's own controller is a cascade with
friction and inertia compensation (see ``vcm_cascade_circle.py``).

Run ``python examples/vcm_pid_loop_shaping.py`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import warnings

import control as ct
import numpy as np

import stagectl as sc


def design_pid(P: ct.StateSpace, crossover_hz: float, phase_margin_deg: float, *,
               integral_factor: float = 4.0, filter_factor: float = 10.0):
    """Parallel PID gains ``(kp, ki, kd, tf)`` giving ``|C P| = 1`` at the crossover
    frequency [Hz] with the requested phase margin [deg]."""
    from scipy.optimize import brentq

    wc = 2 * np.pi * crossover_hz
    Ti = integral_factor / wc                 # integral zero a factor below crossover [s]
    tf = 1.0 / (filter_factor * wc)           # derivative filter pole above crossover [s]
    s = ct.tf("s")

    def shape(Td):                            # the PID with kp = 1
        return 1 + 1 / (Ti * s) + Td * s / (tf * s + 1)

    def margin(Td):                           # phase margin at wc [deg] minus the target
        return 180.0 + np.degrees(np.angle(shape(Td)(1j * wc) * P(1j * wc))) - phase_margin_deg

    Td_max = 1.0 / wc * 20
    if margin(0.0) > 0 or margin(Td_max) < 0:
        raise ValueError(f"a PID cannot give {phase_margin_deg} deg at {crossover_hz} Hz "
                         "with these zeros: pick another crossover")
    Td = brentq(margin, 0.0, Td_max, xtol=1e-12)   # derivative time for the margin [s]
    kp = 1.0 / abs(shape(Td)(1j * wc) * P(1j * wc))
    return kp, kp / Ti, kp * Td, tf


def margins(L) -> dict:
    """Gain margin [dB], phase margin [deg] and their frequencies [Hz] of a loop."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")            # python-control's 'frd' fallback note
        gm, pm, _, w_gm, w_pm, _ = ct.stability_margins(L)
    return {"gain_margin_db": float(20 * np.log10(gm)), "phase_margin_deg": float(pm),
            "gain_margin_hz": float(w_gm / (2 * np.pi)), "crossover_hz": float(w_pm / (2 * np.pi))}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--crossover", type=float, default=20.0, help="crossover frequency [Hz]")
    ap.add_argument("--phase-margin", type=float, default=55.0, help="phase margin [deg]")
    ap.add_argument("--setpoint-weight", type=float, default=0.5,
                    help="set-point weight b of the proportional term (1: plain PID)")
    ap.add_argument("--duration", type=float, default=1.0, help="simulated time [s]")
    ap.add_argument("--quick", action="store_true", help="(the simulation is already fast)")
    ap.add_argument("--plot", help="save a figure of the two step responses to this file")
    args = ap.parse_args(argv)

    p, model = sc.load_vcm()
    print(model)
    sys = sc.vcm_axis_with_drive(p, "x")
    P = sys["pos_table", "u_cmd"]                      # [m/V]
    dt = 1.0 / p.position_rate                         # the stage's servo period [s]

    kp, ki, kd, tf = design_pid(P, args.crossover, args.phase_margin)
    s = ct.tf("s")
    C = kp + ki / s + kd * s / (tf * s + 1)
    cont = margins(C * P)

    u_lim = p.U_max / p.Ks                             # supply limit seen at u_cmd [V]
    pid = sc.DiscretePID(kp, ki, kd, dt=dt, tf=tf, b=args.setpoint_weight,
                         u_min=-u_lim, u_max=u_lim)
    # the discrete loop: the PID's y -> u path (u = ... - C_y y) behind the ZOH plant
    Cy = -pid.to_statespace()["u", "y"]
    disc = margins(Cy * ct.c2d(ct.ss(P), dt, "zoh"))

    print(f"\n{pid}")
    print(f"{'loop':10s} {'crossover':>10s} {'phase margin':>13s} {'gain margin':>12s}")
    for name, m in (("continuous", cont), ("discrete", disc)):
        print(f"{name:10s} {m['crossover_hz']:8.1f} Hz {m['phase_margin_deg']:9.1f} deg "
              f"{m['gain_margin_db']:7.1f} dB (at {m['gain_margin_hz']:.0f} Hz)")

    height, band = 2e-3, 1.5e-6
    steps = {}
    for label, friction in (("with friction", True), ("without friction", False)):
        plant = sc.vcm_sampled_plant(p, "x", friction=friction)     # quantised encoder
        loop = sc.PIDController(pid, measure="pos_table", drive="u_cmd", reference=height)
        res = sc.simulate(plant, loop, args.duration)
        m = sc.step_metrics(res.t, res["pos_table"], initial=0.0, target=height, band=band)
        steps[label] = (res, m)

    print(f"\n2 mm step, +-{band * 1e6:.1f} um band, {args.duration * 1e3:.0f} ms simulated:")
    stuck = {}
    for label, (res, m) in steps.items():
        # time the table rests (|v| < 10 um/s) outside the band after the move began
        resting = (np.abs(res["vel_table"]) < 1e-5) & (np.abs(res["pos_table"] - height) > band)
        resting &= res.t > res.t[np.argmax(np.abs(res["pos_table"]) > 0.5 * height)]
        stuck[label] = float(np.count_nonzero(resting) * dt)
        settle = f"settling {m.settling_text(8)}" if m.settled else m.settling_text()
        print(f"  {label:17s} {settle}, overshoot {m.overshoot_pct:5.2f} % "
              f"({m.overshoot_m * 1e6:.1f} um), resting outside the band {stuck[label] * 1e3:5.1f} ms, "
              f"peak |u_cmd| {np.max(np.abs(res['u_cmd'])):.1f} V")
    fr, nofr = steps["with friction"][1], steps["without friction"][1]
    if fr.settled and nofr.settled:
        print(f"  -> friction makes the settling {fr.settling_time_s / nofr.settling_time_s:.2f} "
              "times longer: the table sticks after the overshoot until the integrator "
              "unwinds past the breakaway force.")
    elif nofr.settled:
        print(f"  -> with friction the table is still stuck {fr.steady_state_error_m * 1e6:+.1f} um "
              f"off target when the record ends ({fr.settling_text()}).")

    if args.plot:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 3.5))
        for label, (res, _) in steps.items():
            ax.plot(res.t * 1e3, (res["pos_table"] - height) * 1e6, label=label, lw=0.8)
        ax.axhspan(-band * 1e6, band * 1e6, color="0.85", label="±1.5 µm band")
        ax.set_ylim(-50, 50)
        ax.set_xlabel("time [ms]")
        ax.set_ylabel("position error [µm]")
        ax.legend()
        fig.savefig(args.plot, dpi=120)
        plt.close(fig)
    return {"gains": (kp, ki, kd, tf), "continuous": cont, "discrete": disc,
            "steps": {k: m for k, (_, m) in steps.items()}, "stuck_s": stuck}


if __name__ == "__main__":
    results = main()
