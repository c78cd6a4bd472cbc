"""``stagectl frf``: a simulated frequency-response measurement of one VCM loop.

A multisine is injected into the feedback of the loop while the axis moves at a
constant speed on the nonlinear sampled-data model (friction, encoder
quantisation); the loop and plant FRFs are estimated (H1 with coherence) and
compared with the linearised loop up to half its crossover frequency.
"""

from __future__ import annotations

import argparse

import numpy as np

from ..io import save_figure
from ._common import count_type, print_json, quantity_type, seed_int, timed

__all__ = ["register", "run", "TARGETS"]

#: Agreement the measurement is checked against below half the crossover.
TARGETS = {"max_magnitude_difference_db": 1.0, "max_phase_difference_deg": 5.0,
           "min_coherence": 0.9}


def register(sub) -> None:
    p = sub.add_parser("frf", help="simulated FRF measurement of a VCM loop vs its linear model",
                       description="Inject a multisine into one loop of the VCM cascade on the "
                                   "nonlinear simulator, estimate the FRF (H1, coherence) and "
                                   "compare it with the linearised loop.")
    p.add_argument("--stage", choices=("vcm-x", "vcm-y"), required=True, help="stage and axis")
    p.add_argument("--gains", default="design-rule", metavar="SET|FILE",
                   help="paper-sim, paper-exp, design-rule (default) or a gain TOML file")
    p.add_argument("--model", metavar="TOML", help="VCM model file (default: bundled)")
    p.add_argument("--loop", choices=("position", "velocity", "current"), default="position",
                   help="loop to measure (default position)")
    p.add_argument("--speed", type=quantity_type("m/s", maximum=10.0,
                                                 why="speeds of a precision stage"), default=0.012,
                   help="cruise speed during the measurement (default 12mm/s)")
    p.add_argument("--period", type=quantity_type("s", minimum=0.01, maximum=60.0,
                                                  why="a multisine period of 10 ms to 60 s"),
                   default=0.8,
                   help="multisine period = 1 / frequency resolution (default 800ms)")
    p.add_argument("--periods", type=count_type(100, "each period is simulated"), default=4,
                   help="periods averaged (default 4)")
    p.add_argument("--lines", type=count_type(2000, "a line per frequency point"), default=24,
                   help="excited lines (default 24)")
    p.add_argument("--no-friction", action="store_true", help="leave the friction out")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the multisine phases")
    p.add_argument("--plot", metavar="FILE.png", help="save measured vs model Bode plot")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from ..stages.vcm_xy.frf import simulated_vcm_frf
    from ..stages.vcm_xy.cascade import CascadeDesign, resolve_gains
    from ..stages.vcm_xy.params import load_vcm

    axis = args.stage[-1]
    params, _ = load_vcm(args.model)
    g = resolve_gains(args.gains, params, axis, CascadeDesign.from_model(args.model))
    from ._stability import check_linear_loops

    check_linear_loops(params, axis, g, what=f"--gains {args.gains} on "
                                              f"{args.model or 'the bundled model'}")
    with timed(f"simulating the FRF measurement ({args.periods} periods of {args.period:g} s)"):
        r = simulated_vcm_frf(params, axis, g, loop=args.loop, speed=args.speed,
                              period=args.period, periods=args.periods, n_lines=args.lines,
                              friction=not args.no_friction, rng=np.random.default_rng(args.seed))
    s = r.summary()
    met = {k: (s[k] >= v if k == "min_coherence" else s[k] <= v) for k, v in TARGETS.items()}
    out = {"stage": args.stage, "gains": args.gains, "loop": args.loop,
           "max_magnitude_difference_db": s["max_magnitude_difference_db"],
           "max_phase_difference_deg": s["max_phase_difference_deg"],
           "min_coherence": s["min_coherence"], "f_max_hz": s["f_max_hz"],
           "crossover_hz": s["crossover_hz"], "frequency_hz": s["frequency_hz"],
           "plant": s["plant"], "targets": TARGETS, "met": met, "all_met": all(met.values()),
           "settings": r.settings, "simulated_s": r.seconds,
           "all_lines": r.to_dict()}
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
        f = r.frequency_hz
        fd = np.geomspace(f[0], f[-1], 400)
        Ld = r.model.response(2 * np.pi * fd)
        a1.semilogx(fd, 20 * np.log10(np.abs(Ld)), "-", label="linearised")
        a2.semilogx(fd, np.degrees(np.unwrap(np.angle(Ld))), "-")
        a1.semilogx(f, 20 * np.log10(np.abs(r.L_measured)), "o", label="simulated H1")
        a2.semilogx(f, np.degrees(np.unwrap(np.angle(r.L_measured))), "o")
        a3.semilogx(f, r.coherence, "o")
        for a in (a1, a2, a3):
            a.axvline(s["f_max_hz"], color="k", ls=":", lw=0.7)
            a.grid(True, which="both", alpha=0.3)
        a1.set_ylabel("|L| [dB]")
        a2.set_ylabel("angle L [deg]")
        a3.set_ylabel("coherence")
        a3.set_xlabel("frequency [Hz]")
        a1.legend()
        a1.set_title(f"{args.stage} {args.loop} loop, gains {args.gains}")
        save_figure(fig, args.plot)
    if args.json:
        print_json(out)
        return 0
    print(f"{args.stage} {args.loop} loop, gains {args.gains}: simulated FRF measurement "
          f"({r.seconds:.2f} s simulated at {args.speed * 1e3:g} mm/s, "
          f"{args.periods} periods of {args.period:g} s)")
    print(f"  crossover (linearised) {s['crossover_hz']:.2f} Hz; compared up to "
          f"{s['f_max_hz']:.2f} Hz on {len(s['frequency_hz'])} lines "
          f"({', '.join(f'{x:.2f}' for x in s['frequency_hz'])} Hz)")
    for k, v in TARGETS.items():
        print(f"  {k:30s} {s[k]:10.4f}  target {'>=' if k == 'min_coherence' else '<='} {v:g}"
              f"  {'met' if met[k] else 'MISSED'}")
    print(f"  plant u_cmd -> pos_table: {s['plant']['max_magnitude_difference_db']:.4f} dB, "
          f"{s['plant']['max_phase_difference_deg']:.4f} deg")
    return 0
