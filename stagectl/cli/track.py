"""``stagectl track``: trajectory tracking of the VCM XY stage (Wang et al. 2014, Figs 15-19).

Trajectories: ``circle`` (``--diameter``, ``--speed``), ``line`` (45 degrees,
``--length``, ``--move-time``), ``parabolic`` (``--length``, ``--move-time``),
``complex`` (eq 37, ``--duration``) and ``csv`` (``--file`` with columns ``t``,
``x``/``y`` [s, m], optional ``vx``, ``ax``, ...).  Each axis runs its own cascade
loop (the stage is decoupled).  Prints the largest and RMS following error per axis
and the largest contouring error, in um (metres with ``--json``).

With ``--data FILE`` the errors come from a measured record instead: a CSV with
reference and measured position columns [m] (``--ref-cols x_ref,y_ref``,
``--meas-cols x,y``; one or two axes).
"""

from __future__ import annotations

import argparse
import math

from ..errors import StagectlInputError
from ..io import save_figure
from ._common import print_json, quantity_type, timed
from .step import add_gain_args

__all__ = ["register", "run", "build_trajectory", "MAX_DURATION"]

#: Longest simulated trajectory [s]: 40 000 controller ticks per second and axis, about
#: 1.5 s of run time and 8 MB of records per simulated second and axis.
MAX_DURATION = 30.0
_WHY_DURATION = "each second is 40 000 controller ticks per axis"


def register(sub) -> None:
    p = sub.add_parser("track", help="trajectory tracking errors of the VCM XY stage",
                       description="Simulate the VCM stage following a trajectory and print "
                                   "following and contouring errors.")
    p.add_argument("--axis", choices=("x", "y", "xy"), default="xy", help="axes to run (default xy)")
    p.add_argument("--trajectory", choices=("circle", "line", "parabolic", "complex", "csv"),
                   help="what to simulate (or --data for a measured record)")
    p.add_argument("--data", metavar="CSV", help="measured record: reference and measured columns")
    p.add_argument("--ref-cols", default="x_ref,y_ref", help="reference columns of --data")
    p.add_argument("--meas-cols", default="x,y", help="measured columns of --data")
    p.add_argument("--diameter", type=quantity_type("m", minimum=1e-6, maximum=1.0,
                                                    why="a circle on a precision stage"),
                   default=16e-3, help="circle diameter (16mm)")
    p.add_argument("--speed", type=quantity_type("m/s", minimum=1e-4, maximum=10.0,
                                                 why="speeds of a precision stage"),
                   default=0.05, help="circle speed, e.g. 50mm/s (default)")
    p.add_argument("--turns", type=quantity_type("1", minimum=1e-3, maximum=100,
                                                 why="each turn is simulated"),
                   default=1.0, help="circle revolutions (default 1, at most 100)")
    p.add_argument("--length", type=quantity_type("m", minimum=1e-6, maximum=1.0,
                                                  why="a move on a precision stage"),
                   default=10e-3, help="line / parabolic move length (default 10mm)")
    p.add_argument("--move-time", type=quantity_type("s", minimum=1e-3, maximum=MAX_DURATION,
                                                     why=_WHY_DURATION),
                   default=0.25, help="line / parabolic move time (default 250ms)")
    p.add_argument("--duration", type=quantity_type("s", minimum=1e-3, maximum=MAX_DURATION,
                                                    why=_WHY_DURATION),
                   default=2.0, help="complex trajectory duration (default 2s)")
    p.add_argument("--ramp", type=quantity_type("s", positive=False, minimum=0.0, maximum=10.0,
                                                why="a smooth entry of a few 100 ms"),
                   default=0.1,
                   help="smooth entry/exit of circle and complex paths (default 100ms, 0: none)")
    p.add_argument("--file", metavar="CSV", help="sampled trajectory for --trajectory csv")
    add_gain_args(p)
    p.add_argument("--plot", metavar="FILE.png", help="save errors and X-Y path")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.set_defaults(func=run)


def build_trajectory(args):
    """The trajectory the arguments describe."""
    from ..trajectories import (Circle, ComplexTrajectory, ParabolicMove, TimeWarp, line45,
                                load_trajectory_csv)

    kind = args.trajectory
    if kind == "csv":
        if not args.file:
            raise StagectlInputError("--trajectory csv needs --file")
        return load_trajectory_csv(args.file)
    if args.file:
        raise StagectlInputError("--file is only for --trajectory csv")
    if args.ramp < 0:
        raise StagectlInputError("--ramp must be >= 0")
    if kind == "circle":
        if not math.isfinite(args.turns) or args.turns <= 0:
            raise StagectlInputError("--turns must be > 0")
        tr = Circle(args.diameter, args.speed, turns=args.turns)
        return TimeWarp(tr, args.ramp) if args.ramp > 0 else tr
    if kind == "complex":
        tr = ComplexTrajectory(duration=args.duration)
        return TimeWarp(tr, args.ramp) if args.ramp > 0 else tr
    if kind == "line":
        d = args.length / math.sqrt(2) / 2
        return line45(args.length, duration=args.move_time, start=(-d, -d))
    axis = "y" if args.axis == "y" else "x"
    return ParabolicMove(-args.length / 2, args.length / 2, duration=args.move_time, axis=axis)


def run_data(args: argparse.Namespace) -> int:
    """Errors of a measured record (``--data``)."""
    import numpy as np

    from ..io import check_length_scale, read_csv_columns, require_samples
    from ..metrics.tracking import tracking_errors
    from .step import MIN_SAMPLES

    refc = [c.strip() for c in args.ref_cols.split(",") if c.strip()]
    measc = [c.strip() for c in args.meas_cols.split(",") if c.strip()]
    if len(refc) != len(measc) or not 1 <= len(refc) <= 2:
        raise StagectlInputError("--ref-cols and --meas-cols must name the same 1 or 2 columns")
    cols = read_csv_columns(args.data, refc + measc, header=True)
    n = len(refc)
    require_samples(args.data, cols[0].size, MIN_SAMPLES)
    for k in range(n):
        check_length_scale(args.data, refc[k], cols[k])
        span = float(np.ptp(cols[k]))
        check_length_scale(args.data, measc[k], cols[n + k], span=span or None,
                           span_what=f"the reference column '{refc[k]}'")
    axes = ("x", "y")[:n]
    m = tracking_errors(np.vstack(cols[:n]), np.vstack(cols[n:]), axes=axes)
    out = {"source": str(args.data), **m.to_dict()}
    if args.json:
        print_json(out)
        return 0
    print(f"tracking record {args.data}")
    for ax in axes:
        print(f"  {ax}: max |error| {m.axes[ax].max_abs * 1e6:8.3f} um   RMS {m.axes[ax].rms * 1e6:8.3f} um")
    if n == 2:
        print(f"  max contour error {m.max_contour_error * 1e6:8.3f} um")
    return 0


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from ..stages.vcm_xy.cascade import simulate_axis
    from ..metrics.tracking import tracking_errors
    from ..stages.vcm_xy.params import load_vcm
    from ._vcm_args import controller_gains, plant_params

    if args.data is not None:
        if args.trajectory is not None:
            raise StagectlInputError("give either --trajectory (simulate) or --data (measured record)")
        return run_data(args)
    if args.trajectory is None:
        raise StagectlInputError("give --trajectory to simulate, or --data FILE")

    params, _ = load_vcm(args.model)
    design = params.design      # the model's own [control] group
    traj = build_trajectory(args)
    if traj.duration > MAX_DURATION:
        flags = {"circle": "--turns x --diameter / --speed", "csv": "--file"}.get(
            args.trajectory, "--duration / --move-time")
        raise StagectlInputError(f"the {args.trajectory} trajectory lasts {traj.duration:.4g} s "
                                 f"({flags}), above the limit {MAX_DURATION:g} s ({_WHY_DURATION})")
    axes = [a for a in (("x", "y") if args.axis == "xy" else (args.axis,)) if a in traj.axes]
    if not axes:
        raise StagectlInputError(f"the trajectory has axes {traj.axes}, none of --axis {args.axis}")
    sig = {}
    plant = plant_params(args, params)
    est = {}
    from ._stability import check_bounded, check_linear_loops

    for ax in axes:
        gains = controller_gains(args, params, ax, design)
        check_linear_loops(plant or params, ax, gains,
                           what=f"--gains {args.gains} on "
                                f"{args.plant_model or args.model or 'the bundled model'}")
        est[ax] = {"velocity": gains.velocity_estimator, "friction": gains.friction_compensation}
        with timed(f"simulating {ax} on the {args.trajectory} trajectory ({traj.duration:.3g} s)"):
            r = simulate_axis(params, ax, gains, traj, traj_axis=ax, plant_params=plant)
        check_bounded(r.t, r["pos_table"], travel=params.stroke / 2, what=f"the {ax} table")
        sig[ax] = r
    t = sig[axes[0]].t
    ref = np.vstack([sig[a]["x_ref"] for a in axes])
    meas = np.vstack([sig[a]["pos_table"] for a in axes])
    m = tracking_errors(ref, meas, axes=axes)
    out = {"trajectory": args.trajectory, "gains": args.gains, "duration_s": traj.duration,
           "estimators": est, "plant_model": args.plant_model, "plant_scale": args.plant_scale,
           **m.to_dict()}
    for ax in axes:
        out[f"peak_voltage_{ax}_V"] = float(np.abs(sig[ax]["u_cmd"]).max() * params.Ks)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
        for j, ax in enumerate(axes):
            a1.plot(t, (meas[j] - ref[j]) * 1e6, label=f"{ax} error")
        a1.set_xlabel("time [s]")
        a1.set_ylabel("following error [um]")
        a1.legend()
        if len(axes) == 2:
            a2.plot(ref[0] * 1e3, ref[1] * 1e3, "k--", lw=0.8, label="reference")
            a2.plot(meas[0] * 1e3, meas[1] * 1e3, lw=0.8, label="table")
            a2.set_aspect("equal", adjustable="datalim")
            a2.set_xlabel("x [mm]")
            a2.set_ylabel("y [mm]")
        else:
            a2.plot(t, ref[0] * 1e3, "k--", label="reference")
            a2.plot(t, meas[0] * 1e3, label="table")
            a2.set_xlabel("time [s]")
            a2.set_ylabel(f"{axes[0]} [mm]")
        a2.legend()
        save_figure(fig, args.plot)
    if args.json:
        print_json(out)
        return 0
    print(f"{args.trajectory} trajectory ({traj.duration:.3f} s), gains {args.gains}")
    for ax in axes:
        a = m.axes[ax]
        print(f"  {ax}: max |error| {a.max_abs * 1e6:8.3f} um   RMS {a.rms * 1e6:8.3f} um")
    if len(axes) == 2:
        print(f"  max contour error {m.max_contour_error * 1e6:8.3f} um")
    return 0
