"""``stagectl step``: a step of one VCM axis under the cascaded force-compensation control.

Settling time into an absolute band, overshoot (% of the move and metres),
steady-state error and peak drive voltage (Wang et al. 2014, section 3: 2 mm step,
+-1.5 um band).  The step command runs as the design motion profile
(:func:`stagectl.stages.vcm_xy.cascade.step_reference`) unless ``--profile ideal``.

With ``--data FILE`` the same metrics come from a measured record instead: a CSV
with a time column [s] and a position column [m] (``--time-col``, ``--pos-col``,
names or 0-based indices, ``--rows START:STOP``), with ``--initial`` and
``--target`` given explicitly.
"""

from __future__ import annotations

import argparse

from ..errors import StagectlInputError
from ..io import save_figure
from ..io import MAX_TRAVEL
from ._common import check_limit, print_json, quantity_type, seed_int, timed

__all__ = ["register", "run", "MIN_SAMPLES"]

#: Fewest samples of a measured record: a start, a transition and an end (one sample
#: would report a perfect record).
MIN_SAMPLES = 3


def add_gain_args(p, default: str | None = "design-rule") -> None:
    """``--model``, ``--gains``, the plant and the estimators (shared with ``stagectl track``)."""
    from ._vcm_args import add_estimator_args, add_plant_args

    p.add_argument("--model", metavar="TOML", help="model file (default: the stage's bundled one)")
    p.add_argument("--gains", default=default, metavar="SET|FILE",
                   help="VCM: paper-sim, paper-exp, design-rule (default) or a gain TOML file "
                        "(e.g. written by stagectl tune --out)")
    add_plant_args(p)
    add_estimator_args(p)


def register(sub) -> None:
    p = sub.add_parser("step", help="step response of a stage's position loop (settling, "
                                     "overshoot, error)",
                       description="Simulate a step of a stage's position loop (a VCM axis under "
                                   "the cascaded force-compensation controller, the PZT stage "
                                   "under its PID or the controller a gains file records, or "
                                   "any registered stage) and print its metrics.")
    p.add_argument("--stage", metavar="NAME",
                   help="stage to simulate: vcm-x, vcm-y, pzt-xy or any registered stage "
                        "with a position loop (default: the stage a --gains file is for)")
    p.add_argument("--axis", choices=("x", "y"), help="shorthand for --stage vcm-x|vcm-y")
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
    p.add_argument("--height", type=quantity_type("m", positive=False), default=None,
                   help="step height with unit, e.g. 2mm, -500um (default: the stage's, "
                        "2mm for the VCM axes)")
    p.add_argument("--start", type=quantity_type("m", positive=False), default=0.0,
                   help="start position from the centre of travel (default 0)")
    p.add_argument("--band", type=quantity_type("m", minimum=1e-9, maximum=1e-3,
                                                why="a settling band of a precision stage"),
                   default=None,
                   help="settling band half-width (default: the stage's, 1.5um for the VCM axes)")
    p.add_argument("--duration", type=quantity_type("s", minimum=1e-3, maximum=10.0,
                                                    why="a step settles in ms; 10 s is 400 000 "
                                                        "controller ticks"),
                   default=None,
                   help="simulated time (default: the stage's, 250ms for the VCM axes)")
    p.add_argument("--profile", choices=("design", "ideal"), default="design",
                   help="step command as the design motion profile (default) or an ideal step")
    add_gain_args(p, default=None)
    p.add_argument("--seed", type=seed_int, default=None,
                   help="for stages with sensor noise (pzt-xy): the noise's seed (default 0); "
                        "with a gains file tune wrote, the tuning's seed (default the file's): "
                        "the compensator is identified from it and the noise drawn from it + "
                        "10, the step tune verified")
    p.add_argument("--plot", metavar="FILE.png", help="save the response")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.set_defaults(func=run)


def run_data(args: argparse.Namespace) -> int:
    """Metrics of a measured record (``--data``)."""
    from ..io import check_length_scale, parse_row_slice, read_csv_columns, require_samples
    from ..metrics.step import step_metrics

    if args.initial is None or args.target is None:
        raise StagectlInputError("--data needs --initial and --target")
    if args.target == args.initial:
        raise StagectlInputError("--target equals --initial: no step to measure")
    for flag, v in (("--initial", args.initial), ("--target", args.target)):
        check_limit(flag, abs(v), "m", maximum=MAX_TRAVEL, why="a precision stage's travel")
    if args.band is None:
        args.band = 1.5e-6          # the paper's band (Wang et al. 2014, section 3)
    t, y = read_csv_columns(args.data, [args.time_col, args.pos_col], rows=parse_row_slice(args.rows))
    require_samples(args.data, t.size, MIN_SAMPLES)
    check_length_scale(args.data, args.pos_col, y, span=args.target - args.initial,
                       span_what="the step --initial to --target")
    if not t[0] <= args.t_step < t[-1]:
        raise StagectlInputError(f"--t-step {args.t_step:g} s is outside the record of "
                                 f"{args.data} ({t[0]:g} to {t[-1]:g} s)")
    m = step_metrics(t, y, initial=args.initial, target=args.target, band=args.band,
                     t_step=args.t_step)
    out = {"source": str(args.data), **m.to_dict()}
    if args.json:
        print_json(out)
    else:
        print(f"step record {args.data}: {args.initial * 1e3:g} -> {args.target * 1e3:g} mm")
        print(f"  settling time (±{args.band * 1e6:g} µm)  {m.settling_text(width=8)}")
        print(f"  overshoot                  {m.overshoot_pct:8.3f} %  ({m.overshoot_m * 1e6:.3f} um)")
        print(f"  steady-state error         {m.steady_state_error_m * 1e6:8.3f} um")
    return 0


def _stage_name(args) -> str:
    """``--stage NAME``, with ``--axis x|y`` the shorthand of ``--stage vcm-x|vcm-y``;
    without either, the stage a ``--gains`` file is for."""
    if args.axis is not None and args.stage is not None and args.stage != f"vcm-{args.axis}":
        raise StagectlInputError(f"--axis {args.axis} means --stage vcm-{args.axis}, "
                                 f"not --stage {args.stage}: give one of them")
    if args.axis is None and args.stage is None:
        stage = _stage_of_gains_file(args.gains)
        if stage is None:
            raise StagectlInputError("give --stage NAME (or --axis x|y) to simulate, or --data FILE")
        return stage
    return args.stage or f"vcm-{args.axis}"


def _stage_of_gains_file(gains: str | None) -> str | None:
    """The stage a ``--gains`` file from ``stagectl tune`` was written for, else None
    (a gains set name such as ``paper-sim``, or no ``--gains``)."""
    from pathlib import Path

    if gains is None:
        return None
    if not Path(gains).is_file():
        if Path(gains).suffix or "/" in gains or "\\" in gains:
            raise StagectlInputError(f"--gains {gains}: no such file")
        return None
    from ..tuning.gains_file import read_gains_file

    return read_gains_file(gains).stage


def _takes(fn, name: str) -> bool:
    """``fn`` declares a parameter ``name`` (a ``**kw`` catch-all does not count: what
    it forwards to is not known)."""
    import inspect

    return name in inspect.signature(fn).parameters


def _peak_key(unit: str) -> str:
    return "peak_voltage_V" if unit == "V" else f"peak_drive_{unit.replace('/', '_per_')}"


def run(args: argparse.Namespace) -> int:
    from ..metrics.step import step_metrics
    from ..stages import get_stage

    if args.data is not None:
        if args.axis is not None or args.stage is not None:
            raise StagectlInputError("give either --stage/--axis (simulate) or --data (measured record)")
        if args.seed is not None:
            raise StagectlInputError("--seed: a measured record (--data) has no random input")
        return run_data(args)
    name = _stage_name(args)
    stage = get_stage(name)
    if stage.step is None:
        raise StagectlInputError(f"stage '{name}' has no position loop to step")
    height = stage.default_height if args.height is None else args.height
    duration = stage.default_duration if args.duration is None else args.duration
    band = stage.default_band if args.band is None else args.band
    if height == 0:
        raise StagectlInputError("--height must not be 0")
    check_limit("--height", abs(height), "m", minimum=1e-8, maximum=MAX_TRAVEL,
                why="a step a position sensor resolves, within a precision stage's travel")
    params, _ = stage.load(args.model)
    kw = {"model": args.model, "height": height, "start": args.start, "duration": duration}
    vcm = name.startswith("vcm-")
    plant = None
    if vcm:
        from ._vcm_args import controller_gains, plant_params

        from ._stability import check_linear_loops

        kw["gains"] = controller_gains(args, params, name[-1], params.design)
        plant = plant_params(args, params)
        kw["plant_params"] = plant
        check_linear_loops(plant or params, name[-1], kw["gains"],
                           what=f"--gains {args.gains or 'design-rule'} on "
                                f"{args.plant_model or args.model or 'the bundled model'}")
    elif args.plant_model or args.plant_scale:
        raise StagectlInputError(f"--plant-model/--plant-scale apply to the VCM stages, not '{name}'")
    elif args.gains is not None:
        kw["gains"] = args.gains
    if args.profile != "design":
        if not _takes(stage.step, "profile"):
            raise StagectlInputError(f"--profile: the {name} step has one reference (a step "
                                     "at its start); the motion profiles are the VCM axes'")
        kw["profile"] = args.profile
    if args.seed is not None:
        if not _takes(stage.step, "seed"):
            raise StagectlInputError(f"--seed: the {name} step has no random input "
                                     "(it applies to stages with sensor noise, e.g. pzt-xy)")
        kw["seed"] = args.seed
    with timed(f"simulating the {name} step ({duration * 1e3:g} ms)"):
        run_ = stage.step(params, **kw)
    r, x0, x1 = run_.result, run_.initial, run_.target
    from ._stability import check_bounded

    check_bounded(r.t, r[run_.position], travel=params.stroke / 2 if vcm else MAX_TRAVEL,
                  what=f"the {name} step's {run_.position}")
    m = step_metrics(r.t, r[run_.position], initial=x0, target=x1, band=band, t_step=run_.t_step)
    out = {"stage": name, **({"axis": name[-1]} if vcm else {}),
           "gains": args.gains or run_.info.get("gains"), "profile": args.profile,
           **({"velocity": kw["gains"].velocity_estimator,
               # in --friction's terms: the Y state and link loops are position loops
               # of their own (their friction_compensation field is the observer's)
               "friction": (kw["gains"].position_loop
                            if kw["gains"].position_loop in ("state", "link")
                            else kw["gains"].friction_compensation),
               "position_loop": kw["gains"].position_loop,
               "plant_model": args.plant_model, "plant_scale": args.plant_scale} if vcm else {}),
           **{k: run_.info[k] for k in ("controller", "tuning_seed", "noise_seed")
              if k in run_.info},
           "height_m": height, **m.to_report(duration)}
    if run_.drive is not None:
        # peak_voltage_V for a voltage drive, peak_drive_<unit> for another (a force...)
        out[_peak_key(run_.drive_unit)] = float(abs(r[run_.drive]).max() * run_.drive_scale)
    if "i_coil" in r.names:
        out["peak_current_A"] = float(abs(r["i_coil"]).max())
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        ref = next((n for n in ("x_ref", f"ref_{run_.position}") if n in r.names), None)
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        a1.plot(r.t * 1e3, r[run_.position] * 1e3, label="measured position")
        if ref is not None:
            a1.plot(r.t * 1e3, r[ref] * 1e3, "k--", lw=0.8, label="reference")
        a1.set_ylabel("position [mm]")
        a1.legend()
        a2.plot(r.t * 1e3, (r[run_.position] - x1) * 1e6, label="position - target")
        a2.axhspan(-band * 1e6, band * 1e6, color="g", alpha=0.15, label=f"±{band * 1e6:g} µm band")
        a2.set_ylim(-10 * band * 1e6, 10 * band * 1e6)
        a2.set_xlabel("time [ms]")
        a2.set_ylabel("position - target [µm]")
        a2.legend()
        a1.set_title(f"{name} step {height * 1e3:g} mm: {m.settling_text()}, "
                     f"overshoot {m.overshoot_pct:.2f} %")
        save_figure(fig, args.plot)
    if args.json:
        print_json(out)
        return 0
    label = run_.info.get("gains_label")
    print(f"{name} step {height * 1e3:g} mm from {x0 * 1e3:g} mm, gains {out['gains']}"
          + (f" ({label})" if label else "")
          + (f", controller {out['controller']}" if "controller" in out else "")
          + (f", noise seed {out['noise_seed']}" if "noise_seed" in out else "")
          + f", profile {args.profile}")
    if plant is not None:
        print(f"  plant: {args.plant_model or 'the model'}"
              + (f", scaled {' '.join(args.plant_scale)}" if args.plant_scale else ""))
    print(f"  settling time (±{band * 1e6:g} µm)  "
          + (m.settling_text(width=8) if m.settled else out["not_settled"]))
    print(f"  overshoot                  {m.overshoot_pct:8.3f} %  ({m.overshoot_m * 1e6:.3f} µm)")
    print(f"  steady-state error         {m.steady_state_error_m * 1e6:8.3f} µm "
          f"(max {m.steady_state_max_error_m * 1e6:.3f} µm over the last {m.tail_s * 1e3:.0f} ms)")
    if run_.drive is not None:
        print(f"  peak drive                 {out[_peak_key(run_.drive_unit)]:8.2f} {run_.drive_unit}")
    return 0
