"""``stagectl pzt track``: the thesis's 0.04 Hz sinusoid on the simulated PZT stage.

The stage (models/pzt_stage.toml + models/flexure_xy.toml) is identified in the run by
the thesis's decaying-sinusoid experiment (or a saved model is used), then tracks
``lo + (hi - lo)(1 - cos 2 pi f t)/2`` with one of the four controllers of Huang (2011),
Figs 8.15-8.18.  Prints ``max_error_pct_of_range`` and ``rms_error_um``.
"""

from __future__ import annotations

import argparse

import numpy as np

from ..stages.pzt_xy.feedforward import CONTROLLER_KINDS, make_pzt_controller, nominal_gain
from ..errors import StagectlInputError
from ..io import save_figure
from ..nonlinear.preisach import load_model
from ..stages.pzt_xy.params import load_pzt
from ..stages.pzt_xy.plants import pzt_xy_plant
from ..sim import simulate
from ._common import print_json, quantity_type, seed_int, timed

__all__ = ["register", "track"]


def register(sub) -> None:
    p = sub.add_parser("pzt", help="PZT flexure stage: tracking with the thesis's controllers")
    ps = p.add_subparsers(dest="pzt_command", metavar="ACTION")
    ps.required = True
    pt = ps.add_parser("track", help="track the 0.04 Hz sinusoid with one controller",
                       description="Sinusoid tracking on the simulated PZT stage (X axis).")
    pt.add_argument("--controller", required=True, choices=CONTROLLER_KINDS,
                    help="open-loop, feedforward, pid or pid+ff")
    pt.add_argument("--frequency", type=quantity_type("Hz", minimum=0.005, maximum=50.0,
                                                      why="one period is simulated; 50 Hz is "
                                                          "20 samples a period at 1 kHz"),
                    default=0.04,
                    help="sinusoid frequency (default 0.04Hz)")
    pt.add_argument("--peak", type=quantity_type("m", minimum=1e-8, maximum=1e-3,
                                                 why="a range the sensor resolves, within "
                                                     "strokes of piezo stacks"), default=16e-6,
                    help="upper end of the sinusoid (default 16um; it starts at 0)")
    pt.add_argument("--duration", type=quantity_type("s", minimum=0.01, maximum=200.0,
                                                     why="25 s take about 5 s to simulate"),
                    default=None,
                    help="simulated time (default one period)")
    pt.add_argument("--model", metavar="FILE", help="PZT stage model file (default bundled)")
    pt.add_argument("--hysteresis-model", metavar="MODEL",
                    help="saved Preisach model (JSON, V -> m of platform displacement) "
                         "instead of identifying one in the run")
    pt.add_argument("--seed", type=seed_int, default=20141, help="random seed (default 20141)")
    pt.add_argument("--plot", metavar="PNG", help="write a figure of the run")
    pt.add_argument("--json", action="store_true", help="print one JSON object")
    pt.set_defaults(func=track)


def track(args: argparse.Namespace) -> int:
    from ..stages.pzt_xy.experiments.hysteresis import identify_on_simulated_stage

    p, mf = load_pzt(args.model)
    dt = 1.0 / p.control.sample_rate
    if args.hysteresis_model:
        model = load_model(args.hysteresis_model)
        source = str(args.hysteresis_model)
    else:
        with timed("identifying the hysteresis on the simulated stage"):
            model = identify_on_simulated_stage(p, np.random.default_rng(args.seed))[0].model_
        source = "identified in this run (thesis Fig 8.7 experiment)"
    u_lim = (0.0, p.control.voltage_limit)
    if model.u_min > u_lim[0] or model.u_max < u_lim[1]:
        raise StagectlInputError(f"hysteresis model range [{model.u_min}, {model.u_max}] V does "
                                 f"not cover the drive's {u_lim[0]}-{u_lim[1]} V")
    f, peak = args.frequency, args.peak
    reach = nominal_gain(model, u_lim[1]) * u_lim[1]
    if peak > reach:
        raise StagectlInputError(f"--peak {peak * 1e6:.3g} um exceeds the stage's reachable range "
                                 f"{reach * 1e6:.3g} um at {u_lim[1]:g} V (identified model)")
    duration = args.duration if args.duration is not None else 1.0 / f
    ref = lambda t: np.array([peak * 0.5 * (1.0 - np.cos(2 * np.pi * f * t))])  # noqa: E731
    c = p.control
    ctrl = make_pzt_controller(args.controller, ref, dt=dt, model=model, measure=["x"],
                               drive=["u_x"], kp=c.kp, ki=c.ki, kd=c.kd, tf=c.tf,
                               u_limits=u_lim, gain=nominal_gain(model, u_lim[1]))
    with timed(f"simulating {duration:.3g} s of tracking ({args.controller})"):
        res = simulate(pzt_xy_plant(pzt_params=p, axes=("x",), dt=dt), ctrl, duration,
                       rng=np.random.default_rng(args.seed + 1), record_states=False)
    from ._stability import check_bounded

    check_bounded(res.t, res["x"], travel=10 * p.hysteresis.free_stroke,
                  what=f"the platform under {args.controller}", unit_scale=1e6, unit="µm")
    err = res["x"] - res["ref_x"]
    ff = ctrl.feedforward[0] if ctrl.feedforward else None
    out = {"controller": args.controller, "frequency_hz": f, "range_um": peak * 1e6,
           "duration_s": duration, "sample_rate_hz": p.control.sample_rate,
           "max_error_pct_of_range": float(100 * np.max(np.abs(err)) / peak),
           "rms_error_um": float(np.sqrt(np.mean(err ** 2)) * 1e6),
           "max_error_um": float(np.max(np.abs(err)) * 1e6),
           "feedforward_clipped_samples": int(getattr(ff, "clipped_", 0)) if ff else 0,
           "voltage_max_V": float(np.max(res["u_x"])), "hysteresis_model": source,
           "model_file": str(mf.path)}
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        ax[0].plot(res.t, res["ref_x"] * 1e6, "k--", lw=0.8, label="reference")
        ax[0].plot(res.t, res["x"] * 1e6, lw=0.8, label=args.controller)
        ax[0].set(xlabel="time (s)", ylabel="x (µm)")
        ax[0].legend()
        ax[1].plot(res.t, err * 1e6, lw=0.6)
        ax[1].set(xlabel="time (s)", ylabel="error (µm)")
        save_figure(fig, args.plot)
    if args.json:
        print_json(out)
    else:
        print(f"{args.controller}: max error {out['max_error_pct_of_range']:.3f} % of the "
              f"{out['range_um']:.3g} um range, RMS {out['rms_error_um']:.4f} um "
              f"({duration:.3g} s at {p.control.sample_rate:.0f} Hz)")
    return 0
