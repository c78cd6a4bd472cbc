"""The VCM stage's cascade on a 16 mm circle, with the table 20 % heavier than designed.

The cascaded force-compensation controller (current PI, damping, spring and
integral terms, inertia and friction feed-forward; ``sc.CascadeGains.design_rule``)
is designed for the stage in the model file.  Here the real table is 20 % heavier
(``M3``: a fixture or a workpiece), and the question is what the mismatch costs on
the paper's 16 mm circle at 50 mm/s.

Each axis runs its own cascade (the stage is decoupled: X and Y are separate axes
with their own dynamics, Y with its guiding-fin mechanism), following the circle
entered and left smoothly (``sc.TimeWarp``).  The contour error - the distance of
the table from the circle, which is what a machined part shows - comes from
``sc.tracking_errors`` and is cross-checked with the closed form
``sc.circle_contour_error``.

The inertia feed-forward ``Ka a_r`` is sized for the nominal mass, so 20 % of the
``M3 a_r`` force is missing and the feedback loops must make it up: the following
error grows in proportion to the centripetal acceleration ``v^2 / r``.  In the
stage's model ``M3`` is the X table's mass only (Y moves its guiding fin and table,
``M1`` and ``M2``), so the Y following error is the same in both runs.

Run ``python examples/vcm_cascade_circle.py`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

import stagectl as sc


def run_circle(p_plant, gains: dict, traj) -> tuple:
    """Both axes of the stage ``p_plant`` under ``gains``; reference and measured paths."""
    ref, meas = [], []
    for axis in ("x", "y"):
        res = sc.simulate_axis(p_plant, axis, gains[axis], traj, traj_axis=axis)
        ref.append(res["x_ref"])
        meas.append(res["pos_table"])
    return res.t, np.vstack(ref), np.vstack(meas)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--diameter", type=float, default=16e-3, help="circle diameter [m]")
    ap.add_argument("--speed", type=float, default=0.05, help="tangential speed [m/s]")
    ap.add_argument("--mass-change", type=float, default=0.20,
                    help="relative change of the table mass M3 (0.2: +20 %%)")
    ap.add_argument("--ramp", type=float, default=0.1, help="entry/exit ramp [s]")
    ap.add_argument("--quick", action="store_true",
                    help="one turn at 100 mm/s (half the simulated time)")
    ap.add_argument("--plot", help="save the magnified contour error to this file")
    args = ap.parse_args(argv)
    if args.quick:
        args.speed = 0.1

    p, _ = sc.load_vcm()
    heavy = dataclasses.replace(p, M3=p.M3 * (1 + args.mass_change))
    gains = {axis: sc.CascadeGains.design_rule(p, axis) for axis in ("x", "y")}   # nominal design
    traj = sc.TimeWarp(sc.Circle(args.diameter, args.speed), args.ramp)
    print(gains["x"])
    skip_s = args.ramp                                   # leave the entry ramp out of the stats

    out = {}
    for label, plant_p in (("nominal table", p), (f"table M3 {args.mass_change:+.0%}", heavy)):
        t, ref, meas = run_circle(plant_p, gains, traj)
        skip = int(np.searchsorted(t, skip_s))
        m = sc.tracking_errors(ref, meas, skip=skip)
        closed = sc.circle_contour_error((0.0, 0.0), args.diameter / 2, meas[:, skip:])
        out[label] = {"metrics": m, "closed_form_max_contour_m": float(np.max(closed)),
                      "t": t, "ref": ref, "meas": meas}

    print(f"\n{args.diameter * 1e3:g} mm circle at {args.speed * 1e3:g} mm/s "
          f"(centripetal {args.speed ** 2 / (args.diameter / 2):.2f} m/s^2), M3 = {p.M3:.3f} kg "
          f"nominal, gains designed for it:")
    print(f"{'plant':18s} {'max |e_x|':>10s} {'max |e_y|':>10s} {'max contour':>12s} "
          f"{'rms contour':>12s} {'(closed form)':>14s}")
    for label, o in out.items():
        m = o["metrics"]
        print(f"{label:18s} {m.axes['x'].max_abs * 1e6:7.2f} um {m.axes['y'].max_abs * 1e6:7.2f} um "
              f"{m.max_contour_error * 1e6:9.2f} um {m.rms_contour_error * 1e6:9.2f} um "
              f"{o['closed_form_max_contour_m'] * 1e6:11.2f} um")
    nom, hv = (o["metrics"] for o in out.values())
    print(f"the heavier table multiplies the largest contour error by "
          f"{hv.max_contour_error / nom.max_contour_error:.2f}")

    if args.plot:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 5.5))
        r0 = args.diameter / 2
        radial = {k: np.hypot(*o["meas"]) - r0 for k, o in out.items()}     # [m]
        # one magnification for both curves: the largest error drawn at a quarter radius
        gain = 0.25 * r0 / max(max(np.max(np.abs(d)) for d in radial.values()), 1e-12)
        for label, o in out.items():
            th = np.arctan2(o["meas"][1], o["meas"][0])
            rr = (r0 + gain * radial[label]) * 1e3
            ax.plot(rr * np.cos(th), rr * np.sin(th), lw=0.8, label=label)
        ax.set_title(f"radial error magnified x{gain:.0f}")
        th = np.linspace(0, 2 * np.pi, 400)
        ax.plot(r0 * np.cos(th) * 1e3, r0 * np.sin(th) * 1e3, "k--", lw=0.6, label="reference")
        ax.set_aspect("equal")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.legend(fontsize=7)
        fig.savefig(args.plot, dpi=120)
        plt.close(fig)
    return {k: {kk: vv for kk, vv in o.items() if kk in ("metrics", "closed_form_max_contour_m")}
            for k, o in out.items()}


if __name__ == "__main__":
    results = main()
