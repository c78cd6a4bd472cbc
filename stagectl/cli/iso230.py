"""``stagectl iso230``: ISO 230-2 positioning accuracy and repeatability.

Two sources of runs:

- ``--data FILE``: measured runs, a CSV with header ``target,direction,run,measured``
  (target and measured positions in metres, direction ``+`` or ``-``, run a number);
- ``--axis x|y``: the simulated ISO test of Wang et al. 2014 (12 mm, 7 targets, 5
  bidirectional cycles) on the VCM stage model under the cascaded controller, with
  the seeded error-source model of :mod:`stagectl.stages.vcm_xy.experiments.iso`.

Prints the figures (A, R, E, B, M and the one-way ones) in um, or in metres with
``--json``; ``--plot FILE.png`` saves the deviation curves (Wang et al. 2014, Fig 16).
"""

from __future__ import annotations

import argparse

import numpy as np

from ..errors import StagectlInputError
from ..io import save_figure
from ..metrics.iso230 import SCALAR_KEYS, read_iso230_csv
from ._common import count_type, print_json, quantity_type, seed_int, timed

__all__ = ["register", "run", "MAX_TARGETS", "MAX_CYCLES", "MAX_APPROACHES"]

#: Limits of the simulated test: targets, cycles and target approaches (targets x cycles).
MAX_TARGETS, MAX_CYCLES, MAX_APPROACHES = 50, 20, 250


def register(sub) -> None:
    p = sub.add_parser("iso230", help="ISO 230-2 accuracy/repeatability from measured or simulated runs",
                       description="ISO 230-2 positioning accuracy and repeatability (A, R, E, B, M "
                                   "and one-way figures) from a CSV of measured bidirectional runs "
                                   "(--data) or a simulated test of the VCM stage (--axis).")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--data", metavar="FILE",
                     help="CSV with header target,direction,run,measured (metres, '+'/'-')")
    src.add_argument("--axis", choices=("x", "y"), help="simulate the ISO test on this VCM axis")
    p.add_argument("--model", metavar="TOML", help="VCM model file (default: bundled vcm_xy.toml)")
    p.add_argument("--gains", default="design-rule",
                   help="controller gains for --axis: paper-sim, paper-exp, design-rule or a TOML file")
    from ._vcm_args import add_estimator_args, add_plant_args
    add_plant_args(p)
    add_estimator_args(p)
    p.add_argument("--range", dest="span", type=quantity_type("m"), default=12e-3,
                   help="travel of the simulated test (default 12mm)")
    p.add_argument("--targets", type=count_type(MAX_TARGETS, "each target adds about 1.5 s of "
                                                   "run time per cycle"),
                   default=7, help=f"number of targets (default 7, at most {MAX_TARGETS})")
    p.add_argument("--cycles", type=count_type(MAX_CYCLES, "each cycle is a bidirectional run "
                                                 "over every target"), default=5,
                   help="bidirectional cycles (default 5)")
    p.add_argument("--seed", type=seed_int, default=20141, help="random seed of the error sources")
    p.add_argument("--plot", metavar="FILE.png", help="save the deviation curves")
    p.add_argument("--json", action="store_true", help="print one JSON object (metres)")
    p.set_defaults(func=run)


def _check_units(path, res) -> None:
    """Refuse runs whose target and measured columns are evidently in another unit."""

    from ..errors import DataFileError
    from ..io import check_length_scale

    check_length_scale(path, "target", res.targets)
    dev = float(np.max(np.abs(np.concatenate([res.mean_up, res.mean_down]))))
    span = float(np.ptp(res.targets))
    if dev > 1e-5 and dev > 0.1 * span:
        raise DataFileError(path, f"mean deviations measured - target reach {dev:g} m, "
                                  f"{100 * dev / span:.0f} % of the {span:g} m target span: "
                                  "the measured and target columns seem to be in different "
                                  "units (both must be metres)", column="measured")


def run(args: argparse.Namespace) -> int:
    if args.data is not None:
        res = read_iso230_csv(args.data)
        _check_units(args.data, res)
        source = f"measured runs from {args.data}"
        extra = {}
    else:
        if args.targets < 2 or args.cycles < 2:
            raise StagectlInputError("--targets and --cycles must be >= 2 for ISO 230-2")
        if args.targets * args.cycles > MAX_APPROACHES:
            raise StagectlInputError(
                f"--targets {args.targets} x --cycles {args.cycles} = "
                f"{args.targets * args.cycles} target approaches per direction, above the limit "
                f"{MAX_APPROACHES} (about 1.5 s of run time each)")
        from ..stages.vcm_xy.experiments.iso import simulate_iso230
        from ..stages.vcm_xy.params import load_vcm
        from ._vcm_args import controller_gains, plant_params

        params, _ = load_vcm(args.model)
        if args.span > params.stroke:
            raise StagectlInputError(f"--range {args.span * 1e3:g} mm is longer than the "
                                     f"stage's stroke {params.stroke * 1e3:g} mm")
        design = params.design  # the model's own [control] group
        gains = controller_gains(args, params, args.axis, design)
        from ._stability import check_linear_loops

        plant = plant_params(args, params)
        check_linear_loops(plant or params, args.axis, gains,
                           what=f"--gains {args.gains} on "
                                f"{args.plant_model or args.model or 'the bundled model'}")
        with timed(f"simulating the ISO test on {args.axis} ({args.targets} targets, "
                   f"{args.cycles} cycles, about {1.5 * args.targets * args.cycles / 5:.0f} s)"):
            sim = simulate_iso230(params, args.axis, gains=gains, span=args.span,
                                  n_targets=args.targets, cycles=args.cycles,
                                  rng_seed=args.seed, plant_params=plant)
        res = sim.result
        source = (f"simulated ISO test, axis {args.axis}, gains {args.gains}, velocity "
                  f"{gains.velocity_estimator}, friction {gains.friction_compensation}, "
                  f"seed {args.seed}")
        worst = float(np.max(np.abs(sim.servo_deviation)))
        if not np.isfinite(worst) or worst > 1e-3:
            raise StagectlInputError(
                f"the closed loop is unstable or does not reach its targets: the servo "
                f"deviation reaches {worst * 1e3:.4g} mm (the ISO figures would be "
                "meaningless; check the gains and the model's rates)")
        stuck = int((abs(sim.servo_deviation) > 1.5e-6).sum())
        extra = {"error_sources": sim.sources, "stuck_readings": stuck,
                 "velocity": gains.velocity_estimator, "friction": gains.friction_compensation}
    if args.plot:
        fig = res.plot()
        fig.axes[0].set_title(fig.axes[0].get_title() + f"\n{source}", fontsize=8)
        save_figure(fig, args.plot)
    if args.json:
        out = res.to_dict()
        out.update(extra)
        out["source"] = source
        print_json(out)
        return 0
    print(f"ISO 230-2 ({source})")
    for k in SCALAR_KEYS:
        print(f"  {k:7s} {getattr(res, k) * 1e6:9.3f} um")
    print(f"  targets {len(res.targets)}, runs per direction "
          f"{int(res.n_up.min())}..{int(res.n_up.max())} (+), "
          f"{int(res.n_down.min())}..{int(res.n_down.max())} (-)")
    return 0
