"""``stagectl step``: a step of one VCM axis under the cascaded force-compensation control.

Settling time into an absolute band, overshoot (% of the move and metres),
steady-state error and peak drive voltage (Wang et al. 2014, section 3: 2 mm step,
+-1.5 um band).  The step command runs as the design motion profile
(:func:`stagectl.control.cascade.step_reference`) unless ``--profile ideal``.

With ``--data FILE`` the same metrics come from a measured record instead: a CSV
with a time column [s] and a position column [m] (``--time-col``, ``--pos-col``,
names or 0-based indices, ``--rows START:STOP``), with ``--initial`` and
``--target`` given explicitly.
"""

from __future__ import annotations

import argparse

from ..errors import StagectlInputError
from ..io import save_figure
from ._common import print_json, quantity_type

__all__ = ["register", "run"]


def add_gain_args(p) -> None:
    """``--model``, ``--gains``, the plant and the estimators (shared with ``stagectl track``)."""
    from ._vcm_args import add_estimator_args, add_plant_args

    p.add_argument("--model", metavar="TOML", help="VCM model file (default: bundled vcm_xy.toml)")
    p.add_argument("--gains", default="design-rule", metavar="SET|FILE",
                   help="paper-sim, paper-exp, design-rule (default) or a gain TOML file")
    add_plant_args(p)
    add_estimator_args(p)


def register(sub) -> None:
    p = sub.add_parser("step", help="step response of a VCM axis (settling, overshoot, error)",
                       description="Simulate a step of one VCM axis under the cascaded "
                                   "force-compensation controller and print its metrics.")
    p.add_argument("--axis", choices=("x", "y"), help="axis to simulate")
    p.add_argument("--data", metavar="CSV", help="measured step record instead of a simulation")
    p.add_argument("--time-col", default="t", help="time column of --data (name or index; default t)")
    p.add_argument("--pos-col", default="x", help="position column of --data (default x)")
    p.add_argument("--rows", metavar="START:STOP", help="rows of --data to use")
    p.add_argument("--initial", type=quantity_type("m", positive=False),
                   help="position before the step, for --data (e.g. 0mm)")
    p.add_argument("--target", type=quantity_type("m", positive=False),
                   help="commanded position, for --data (e.g. 2mm)")
    p.add_argument("--t-step", type=quantity_type("s", positive=False), default=0.0,
                   help="time of the step in --data (default 0)")
    p.add_argument("--height", type=quantity_type("m", positive=False), default=2e-3,
                   help="step height with unit, e.g. 2mm, -500um (default 2mm)")
    p.add_argument("--start", type=quantity_type("m", positive=False), default=0.0,
                   help="start position from the centre of travel (default 0)")
    p.add_argument("--band", type=quantity_type("m"), default=1.5e-6,
                   help="settling band half-width (default 1.5um)")
    p.add_argument("--duration", type=quantity_type("s"), default=0.25,
                   help="simulated time (default 250ms)")
    p.add_argument("--profile", choices=("design", "ideal"), default="design",
                   help="step command as the design motion profile (default) or an ideal step")
    add_gain_args(p)
    p.add_argument("--plot", metavar="FILE.png", help="save the response")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.set_defaults(func=run)


def run_data(args: argparse.Namespace) -> int:
    """Metrics of a measured record (``--data``)."""
    from ..io import parse_row_slice, read_csv_columns
    from ..metrics.step import step_metrics

    if args.initial is None or args.target is None:
        raise StagectlInputError("--data needs --initial and --target")
    t, y = read_csv_columns(args.data, [args.time_col, args.pos_col], rows=parse_row_slice(args.rows))
    m = step_metrics(t, y, initial=args.initial, target=args.target, band=args.band,
                     t_step=args.t_step)
    out = {"source": str(args.data), **m.to_dict()}
    if args.json:
        print_json(out)
    else:
        print(f"step record {args.data}: {args.initial * 1e3:g} -> {args.target * 1e3:g} mm")
        print(f"  settling time (+-{args.band * 1e6:g} um)  {m.settling_time_s * 1e3:8.2f} ms")
        print(f"  overshoot                  {m.overshoot_pct:8.3f} %  ({m.overshoot_m * 1e6:.3f} um)")
        print(f"  steady-state error         {m.steady_state_error_m * 1e6:8.3f} um")
    return 0


def run(args: argparse.Namespace) -> int:
    from ..control.cascade import CascadeDesign, simulate_axis, step_reference
    from ..metrics.step import step_metrics
    from ..params import load_vcm
    from ..trajectories import Step
    from ._vcm_args import controller_gains, plant_params

    if args.data is not None:
        if args.axis is not None:
            raise StagectlInputError("give either --axis (simulate) or --data (measured record)")
        return run_data(args)
    if args.axis is None:
        raise StagectlInputError("give --axis x|y to simulate, or --data FILE")
    if args.height == 0:
        raise StagectlInputError("--height must not be 0")
    params, _ = load_vcm(args.model)
    design = CascadeDesign.from_model(args.model)      # the model's own [control] group
    gains = controller_gains(args, params, args.axis, design)
    plant = plant_params(args, params)
    x0, x1 = args.start, args.start + args.height
    if args.profile == "ideal":
        traj = Step(x0, x1, duration=args.duration, axis=args.axis)
        from ..trajectories import check_stroke
        check_stroke(traj, params.stroke)
    else:
        traj = step_reference(x0, x1, axis=args.axis, duration=args.duration, design=design)
    r = simulate_axis(params, args.axis, gains, traj, t_final=args.duration,
                      check=args.profile != "ideal", plant_params=plant)
    m = step_metrics(r.t, r["pos_table"], initial=x0, target=x1, band=args.band)
    out = {"axis": args.axis, "gains": args.gains, "profile": args.profile,
           "velocity": gains.velocity_estimator, "friction": gains.friction_compensation,
           "plant_model": args.plant_model, "plant_scale": args.plant_scale,
           "height_m": args.height, **m.to_report(args.duration),
           "peak_voltage_V": float(abs(r["u_cmd"]).max() * params.Ks),
           "peak_current_A": float(abs(r["i_coil"]).max())}
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        a1.plot(r.t * 1e3, r["pos_table"] * 1e3, label="table")
        a1.plot(r.t * 1e3, r["x_ref"] * 1e3, "k--", lw=0.8, label="reference")
        a1.set_ylabel("position [mm]")
        a1.legend()
        a2.plot(r.t * 1e3, (r["pos_table"] - x1) * 1e6)
        a2.axhspan(-args.band * 1e6, args.band * 1e6, color="g", alpha=0.15)
        a2.set_ylim(-10 * args.band * 1e6, 10 * args.band * 1e6)
        a2.set_xlabel("time [ms]")
        a2.set_ylabel("position - target [um]")
        settle = (f"settling {m.settling_time_s * 1e3:.1f} ms" if m.settled
                  else out["not_settled"].split(":")[0])
        a1.set_title(f"{args.axis.upper()} step {args.height * 1e3:g} mm, gains {args.gains}: "
                     f"{settle}, overshoot {m.overshoot_pct:.2f} %")
        save_figure(fig, args.plot)
    if args.json:
        print_json(out)
        return 0
    print(f"{args.axis.upper()} step {args.height * 1e3:g} mm from {x0 * 1e3:g} mm, gains {args.gains} "
          f"({gains.label}), profile {args.profile}")
    if plant is not None:
        print(f"  plant: {args.plant_model or 'the model'}"
              + (f", scaled {' '.join(args.plant_scale)}" if args.plant_scale else ""))
    if m.settled:
        print(f"  settling time (+-{args.band * 1e6:g} um)  {m.settling_time_s * 1e3:8.2f} ms")
    else:
        print(f"  settling time (+-{args.band * 1e6:g} um)  {out['not_settled']}")
    print(f"  overshoot                  {m.overshoot_pct:8.3f} %  ({m.overshoot_m * 1e6:.3f} um)")
    print(f"  steady-state error         {m.steady_state_error_m * 1e6:8.3f} um "
          f"(max {m.steady_state_max_error_m * 1e6:.3f} um over the last {m.tail_s * 1e3:.0f} ms)")
    print(f"  peak drive voltage         {out['peak_voltage_V']:8.2f} V")
    return 0
