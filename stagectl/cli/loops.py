"""``stagectl loops``: frequency-domain figures of every loop of a stage's controller.

Per loop: crossover, phase / gain / disk margins, peak sensitivities Ms and Mt,
closed-loop bandwidth; the check that each inner loop is faster than the loop
around it; for the PZT stage the flexure resonance (and a notch's effect).
``--plot DIR`` writes Bode, Nyquist and sensitivity plots.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..errors import StagectlInputError
from ..io import check_writable_dir, save_figure
from ._common import print_json, quantity_type

__all__ = ["register", "run", "build_loops", "STAGES", "KEYS"]

STAGES = ("vcm-x", "vcm-y", "pzt-xy")
#: The figures printed per loop.
KEYS = ("crossover_hz", "phase_margin_deg", "gain_margin_db", "disk_margin", "Ms", "Mt",
        "bandwidth_hz")


def _nonnegative_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"delay {v} must be >= 0")
    if v > 100:
        raise argparse.ArgumentTypeError(f"delay {v} is above the limit 100 samples (each "
                                         "sample of delay is a state of every loop)")
    return v


def register(sub) -> None:
    p = sub.add_parser("loops", help="margins, sensitivities and bandwidths of every loop",
                       description="Linearise the stage's controller loop by loop and print "
                                   "crossover, margins, Ms, Mt and bandwidth per loop.")
    p.add_argument("--stage", choices=STAGES, required=True, help="stage and axis")
    p.add_argument("--gains", metavar="SET|FILE",
                   help="VCM: paper-sim, paper-exp, design-rule (default) or a gain TOML file; "
                        "PZT: 'model' (the model file's PID, default)")
    p.add_argument("--model", metavar="TOML", help="model file (default: the bundled one)")
    p.add_argument("--controller", choices=("pid", "pid+ff"), default="pid",
                   help="PZT controller (the feed-forward changes the reference response only)")
    p.add_argument("--notch", type=quantity_type("Hz", minimum=1.0, maximum=1e6,
                                                 why="a notch on a structural mode"),
                   metavar="FREQ",
                   help="PZT: add a notch at FREQ (e.g. 430Hz) after each PID")
    p.add_argument("--delay", type=_nonnegative_int, default=0, metavar="N",
                   help="computation delay in samples at each controller output (default 0, "
                        "the simulator's timing)")
    p.add_argument("--friction", choices=("fixed", "observer"),
                   help="VCM: friction compensation of the cascade, as in stagectl step (default: "
                        "X observer with --gains design-rule -- the in-loop disturbance observer, "
                        "X's default controller -- else fixed; the Y state-feedback loop is not "
                        "linearised)")
    p.add_argument("--plot", metavar="DIR", help="write Bode, Nyquist and sensitivity PNGs here")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.set_defaults(func=run)


def build_loops(stage: str, gains: str | None = None, *, model: str | None = None,
                controller: str = "pid", notch: float | None = None, delay: int = 0,
                friction: str | None = None):
    """``(loops, label, order)`` for a stage name of :data:`STAGES`.

    Parameters
    ----------
    stage : str
        ``vcm-x``, ``vcm-y`` or ``pzt-xy``.
    gains : str, optional
        VCM gain set or file; PZT ``"model"``.
    model : str, optional
        Model file.
    controller : {"pid", "pid+ff"}
        PZT controller kind.
    notch : float, optional
        PZT notch frequency [Hz].
    delay : int
        Computation delay [samples].
    friction : {"fixed", "observer"}, optional
        VCM friction compensation (default: X ``observer`` with the design rule, else
        ``fixed``).
    """
    from ..analysis.loops import VCM_LOOP_ORDER
    from ..stages.pzt_xy.loops import pzt_pid_loops
    from ..stages.vcm_xy.loops import vcm_cascade_loops

    if stage.startswith("vcm-"):
        from ..stages.vcm_xy.cascade import CascadeDesign, CascadeGains, resolve_gains
        from ..stages.vcm_xy.params import load_vcm

        if notch is not None:
            raise StagectlInputError("--notch applies to the PZT stage only")
        axis = stage[-1]
        spec = gains or "design-rule"
        params, _ = load_vcm(model)
        design = CascadeDesign.from_model(model)
        g = resolve_gains(spec, params, axis, design)
        if friction is None:
            friction = "observer" if axis == "x" and spec == "design-rule" else "fixed"
        if friction == "observer":
            g = (CascadeGains.observer_design(params, axis, design) if spec == "design-rule"
                 else g.with_estimators("diff", "observer", design=design))
        return vcm_cascade_loops(params, axis, g, delay_samples=delay), g.label, VCM_LOOP_ORDER
    if stage == "pzt-xy":
        from ..stages.pzt_xy.params import load_pzt

        if friction is not None:
            raise StagectlInputError("--friction applies to the VCM stages only")

        if gains not in (None, "model"):
            raise StagectlInputError(f"--gains {gains}: the PZT stage takes its PID from the "
                                     "model file (--gains model, or --model FILE)")
        pp, _ = load_pzt(model)
        loops = pzt_pid_loops(pp, notch_hz=notch, feedforward=controller == "pid+ff",
                              delay_samples=delay)
        c = pp.control
        label = (f"model PID kp={c.kp * 1e-6:g} V/um, ki={c.ki * 1e-6:g} V/(um s), "
                 f"kd={c.kd * 1e-6:g} V s/um, tf={c.tf:g} s, {controller}")
        return loops, label, None
    raise StagectlInputError(f"--stage must be one of {', '.join(STAGES)}, got {stage!r}")


def _plots(loops, margins, out: Path, stem: str) -> list[str]:
    import control as ct
    import matplotlib.pyplot as plt
    import numpy as np

    from ..analysis.margins import evaluate, frequency_grid

    written = []
    systems = [lp.L for lp in loops.values()]
    fig = plt.figure(figsize=(8, 6))
    responses = [ct.frequency_response(L, np.geomspace(2 * math.pi * 0.1, 0.99 * math.pi / L.dt,
                                                       800)) for L in systems]
    ct.bode_plot(responses, Hz=True, dB=True, label=list(loops),
                 title=f"Loop transfers, {stem}")
    written.append(str(save_figure(fig, out / f"{stem}_bode.png")))

    fig, axs = plt.subplots(1, len(loops), figsize=(4.2 * len(loops), 4.2), squeeze=False)
    for ax, (name, lp) in zip(axs[0], loops.items()):
        w = frequency_grid(lp.L, w_min=2 * math.pi * 0.01)
        Lw = evaluate(lp.L, w)
        ax.plot(Lw.real, Lw.imag, "b", lw=1, label="L")
        ax.plot(Lw.real, -Lw.imag, "b--", lw=0.6)
        th = np.linspace(0, 2 * np.pi, 200)
        m = margins[name]
        ax.plot(np.cos(th), np.sin(th), "k:", lw=0.6)
        ax.plot([-1], [0], "r+", ms=10)
        ax.set_xlim(-3, 2)
        ax.set_ylim(-2.5, 2.5)
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
        ax.set_title(f"{name}: PM {m.phase_margin_deg:.1f} deg, DM {m.disk_margin:.2f}")
        ax.set_xlabel("Re L")
    axs[0][0].set_ylabel("Im L")
    written.append(str(save_figure(fig, out / f"{stem}_nyquist.png")))

    fig, axs = plt.subplots(1, len(loops), figsize=(4.2 * len(loops), 3.6), squeeze=False)
    for ax, (name, lp) in zip(axs[0], loops.items()):
        w = frequency_grid(lp.L, w_min=2 * math.pi * 0.1)
        Lw = evaluate(lp.L, w)
        f = w / (2 * math.pi)
        ax.semilogx(f, 20 * np.log10(np.abs(1 / (1 + Lw))), label="|S|")
        ax.semilogx(f, 20 * np.log10(np.abs(Lw / (1 + Lw))), label="|T|")
        m = margins[name]
        ax.axhline(20 * math.log10(m.Ms), color="C0", ls=":", lw=0.7)
        ax.axhline(-3, color="k", ls=":", lw=0.7)
        ax.set_ylim(-60, 20)
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(f"{name}: Ms {m.Ms:.2f}, Mt {m.Mt:.2f}")
        ax.set_xlabel("frequency [Hz]")
        ax.legend()
    axs[0][0].set_ylabel("[dB]")
    written.append(str(save_figure(fig, out / f"{stem}_sensitivity.png")))
    return written


def run(args: argparse.Namespace) -> int:
    from ..analysis.loops import analyse, check_nesting

    out_dir = check_writable_dir(Path(args.plot)) if args.plot else None
    loops, label, order = build_loops(args.stage, args.gains, model=args.model,
                                      controller=args.controller, notch=args.notch,
                                      delay=args.delay, friction=args.friction)
    margins = analyse(loops)
    result = {"stage": args.stage, "gains": args.gains or ("model" if args.stage == "pzt-xy"
                                                            else "design-rule"),
              "label": label, "delay_samples": args.delay,
              "loops": {k: {**{q: getattr(m, q) for q in KEYS},
                            "stable": m.stable, "pole_growth": m.pole_growth,
                            "rate_hz": 1.0 / m.dt, "lower_gain_margin_db": m.lower_gain_margin_db,
                            "Ms_hz": m.Ms_hz, "crossovers_hz": m.crossovers_hz}
                        for k, m in margins.items()}}
    if order is not None:
        result["nesting"] = check_nesting(margins, order)
    for k, lp in loops.items():
        if "resonances" in lp.info:
            result["loops"][k]["resonances"] = lp.info["resonances"]
            result["loops"][k]["notch_hz"] = lp.info.get("notch_hz")
    if out_dir is not None:
        import matplotlib
        matplotlib.use("Agg")
        stem = f"{args.stage}_{Path(result['gains']).stem}"
        result["plots"] = _plots(loops, margins, out_dir, stem)
    if args.json:
        print_json(result)
        return 0
    print(f"{args.stage}: {label}" + (f", delay {args.delay} samples" if args.delay else ""))
    head = (f"  {'loop':10s} {'rate':>8s} {'fc [Hz]':>9s} {'PM [deg]':>9s} {'GM [dB]':>8s} "
            f"{'DM':>6s} {'Ms':>6s} {'Mt':>6s} {'BW [Hz]':>9s}  stable")
    print(head)
    for k, m in margins.items():
        print(f"  {k:10s} {1 / m.dt / 1e3:6.1f}k {m.crossover_hz:9.2f} {m.phase_margin_deg:9.2f} "
              f"{m.gain_margin_db:8.2f} {m.disk_margin:6.3f} {m.Ms:6.3f} {m.Mt:6.3f} "
              f"{m.bandwidth_hz:9.2f}  {'yes' if m.stable else 'NO (growth %.2e)' % m.pole_growth}")
    for n in result.get("nesting", []):
        print(f"  {n['inner']} vs {n['outer']}: crossover x{n['crossover_ratio']:.2f}, "
              f"bandwidth x{n['bandwidth_ratio']:.2f} -> "
              f"{'inner faster' if n['ok'] else 'NOT faster'}")
    for k, lp in loops.items():
        for r in lp.info.get("resonances", [])[:1]:
            print(f"  {k}: flexure mode {r['frequency_hz']:.0f} Hz (zeta {r['damping']:.3f}), "
                  f"alias {r['alias_hz']:.0f} Hz at {lp.info['rate_hz']:g} Hz sampling, "
                  f"|L| there {r['loop_gain_db']:.1f} dB"
                  + (f" with a notch at {lp.info['notch_hz']:g} Hz" if lp.info.get("notch_hz") else ""))
    for f in result.get("plots", []):
        print(f"  plot: {f}")
    return 0
