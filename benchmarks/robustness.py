"""Robustness of the VCM cascade (Wang et al. 2014 stage): the controller designed on
the nominal model, the plant's friction (Fc, Fst, mu together: 0, 0.5, 1, 2, 3x) and
moving masses (+-20 %) different; 2 mm step settling (+-1.5 um), overshoot and final
error with the fixed friction compensator and with the disturbance observer (and its
variants), the ISO 230-2 test over seeds, and the Y parabolic move and 45-degree line.

Targets (measured, never assumed): the step settles within 75 ms with <= 1.5 %
overshoot for friction 0-2x and masses +-20 %; ISO A <= 1.75 / R <= 0.9 um (X),
A <= 1.5 / R <= 0.8 um (Y), no reading stuck outside +-1.5 um, on seeds 1-4; Y
parabolic 10 mm / 0.25 s and 45-degree line within +-5 um.

Controllers (:data:`stagectl.stages.vcm_xy.experiments.robust.CONTROLLERS`): the fixed
compensator, the disturbance observer and its variants, and on Y the state feedback on
the full coil/fin/table observer (``state`` and its variants) and the table servoed
through the link force measured from the coil position (``link``, the Y default, and
``link-freeze``).  The last table lists, per Y controller, the step cases meeting the
target, the ISO A/R (worst seed) and the tracking errors: what was tried on Y.

``--iso-seeds 1-8`` (default) sets the ISO seeds (each ISO test simulates 5 cycles of
12 mm: about 20-30 s per seed, axis and controller on one core); ``--quick``: seeds
1-2, fewer step cases; ``--json``: one JSON object; ``--plots DIR``: settling time
against friction scale.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from stagectl.stages.vcm_xy.experiments import robust as vr  # noqa: E402
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.report import ExperimentContext, Row, format_table, to_jsonable  # noqa: E402

UM = 1e6


def _seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        try:
            lo, hi = int(a), int(b or a)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--iso-seeds '{text}': expected e.g. 1-8 or 1,3,5") from None
        if lo < 0 or hi < lo:
            raise argparse.ArgumentTypeError(f"--iso-seeds '{text}': bad range {part}")
        out.extend(range(lo, hi + 1))
    return out


def tracking_rows(p, ctx, controllers):
    """Y parabolic 10 mm / 0.25 s and the 45-degree line, per controller (Y axis)."""
    from stagectl.stages.vcm_xy.experiments.paper import TRACKING_CASES, track

    out = []
    for name, key, traj in TRACKING_CASES:
        if key not in ("parabolic", "line") or "y" not in traj.axes:
            continue
        for c in controllers:
            ctx.progress(f"tracking {name}, {c}")
            m, _ = track(p, traj, {"y": vr.controller(p, "y", c)}, axes=("y",))
            out.append({"case": name, "controller": c, "max_abs_error_m": m.axes["y"].max_abs})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--plots", metavar="DIR", help="write the settling-time figure into DIR")
    ap.add_argument("--quick", action="store_true", help="fewer cases, ISO seeds 1-2")
    ap.add_argument("--iso-seeds", type=_seeds, default=None, help="ISO seeds (default 1-8)")
    ap.add_argument("--no-iso", action="store_true", help="skip the ISO test")
    args = ap.parse_args(argv)
    ctx = ExperimentContext(out_dir=Path(args.plots) if args.plots else None, quick=args.quick,
                            verbose=not args.json)
    t0 = time.perf_counter()
    p, _ = load_vcm()
    controllers = ("fixed", "observer", "state", "link") if args.quick else vr.CONTROLLERS
    fr = (0.0, 1.0, 2.0) if args.quick else vr.FRICTION_SCALES
    steps = vr.robustness_rows(p, controllers=controllers, friction_scales=fr, progress=ctx.progress)
    seeds = [] if args.no_iso else (args.iso_seeds or ([1, 2] if args.quick else list(range(1, 9))))
    iso = vr.iso_rows(p, seeds=seeds, progress=ctx.progress) if seeds else []
    track = tracking_rows(p, ctx, ("fixed", "observer", "state", "link", "link-freeze",
                                   "link-shrink"))

    rows = []
    for r in steps:
        ts = "not settled" if r["settling_time_s"] is None else r["settling_time_s"] * 1e3
        required = (r["case"].startswith("mass")
                    or r["scales"].get("friction") in vr.REQUIRED_FRICTION)
        rows.append(Row(f"{r['axis'].upper()} step {r['case']}, {r['controller']}", None, ts, "ms",
                        "<= 75, os <= 1.5 %" if required else "",
                        r["meets_target"] if required else None,
                        f"overshoot {r['overshoot_pct']:.2f} %, final error "
                        f"{r['steady_state_error_m'] * UM:+.2f} um"))
    summary = {}
    for ax in ("x", "y"):
        for c in controllers:
            sel = [r for r in steps if r["axis"] == ax and r["controller"] == c
                   and (r["case"].startswith("mass") or r["scales"].get("friction") in vr.REQUIRED_FRICTION)]
            if not sel:
                continue                       # a Y-only controller on X
            n_ok = sum(r["meets_target"] for r in sel)
            summary[f"{ax}_{c}"] = {"cases_meeting_target": n_ok, "cases": len(sel)}
            rows.append(Row(f"{ax.upper()} {c}: required step cases meeting the target", None,
                            f"{n_ok}/{len(sel)}", "", "all", n_ok == len(sel)))
    for ax in ("x", "y"):
        A_t, R_t = vr.ISO_TARGET[ax]
        for c in ("fixed", "observer", "state", "link", "link-shrink"):
            sel = [r for r in iso if r["axis"] == ax and r["controller"] == c]
            if not sel:
                continue
            for r in sel:
                req = r["seed"] in (1, 2, 3, 4)
                rows.append(Row(f"{ax.upper()} ISO {c}, seed {r['seed']}: A / R", 
                                f"{A_t * UM:g} / {R_t * UM:g}",
                                f"{r['A_m'] * UM:.2f} / {r['R_m'] * UM:.2f}", "um",
                                "A, R <= paper, 0 stuck" if req else "",
                                r["meets_target"] if req else None,
                                f"{r['stuck_readings']} readings stuck outside +-1.5 um"))
            A = np.array([r["A_m"] for r in sel])
            summary[f"iso_{ax}_{c}"] = {"A_max_m": float(A.max()), "A_min_m": float(A.min()),
                                        "R_max_m": float(max(r["R_m"] for r in sel)),
                                        "seeds": [r["seed"] for r in sel]}
    for r in track:
        e = r["max_abs_error_m"] * UM
        rows.append(Row(f"Y {r['case']}: max |error|, {r['controller']}", 4.0 if "parabolic" in r["case"] else None,
                        e, "um", "<= 5", e <= 5.0))
    # what was tried on Y, one row per controller: steps meeting the target, ISO, tracking
    variants = []
    for c in dict.fromkeys(r["controller"] for r in steps if r["axis"] == "y"):
        st = summary.get(f"y_{c}", {})
        isel = [r for r in iso if r["axis"] == "y" and r["controller"] == c and r["seed"] in (1, 2, 3, 4)]
        tr = {r["case"]: r["max_abs_error_m"] for r in track if r["controller"] == c}
        variants.append({"controller": c, "steps_meeting_target": st.get("cases_meeting_target"),
                         "steps": st.get("cases"),
                         "iso_A_max_m": max((r["A_m"] for r in isel), default=None),
                         "iso_R_max_m": max((r["R_m"] for r in isel), default=None),
                         "iso_stuck": sum(r["stuck_readings"] for r in isel) if isel else None,
                         "tracking_max_m": tr or None})
    plot = None
    if ctx.plot_path("x") is not None:
        import matplotlib
        matplotlib.use("Agg")
        plot = str(vr.plot_settling(steps, ctx.plot_path("vcm_robust_settling.png")))
    seconds = time.perf_counter() - t0
    if args.json:
        print(json.dumps(to_jsonable({"steps": steps, "iso": iso, "tracking": track,
                                      "summary": summary, "iso_seeds": seeds, "plot": plot,
                                      "seconds": seconds, "y_variants": variants})))
        return 0
    print("VCM cascade robustness: designed on the nominal model, run on perturbed plants\n")
    print(format_table(rows))
    print(f"\nISO seeds measured: {seeds or 'none'}; ISO targets apply to seeds 1-4.")
    print("\nY controllers tried (steps meeting the target; ISO worst of seeds 1-4 where "
          "measured; max |error| of the tracking cases):")
    print(f"  {'controller':<20}{'steps':>7}{'ISO A / R [um]':>18}{'stuck':>7}  tracking [um]")
    for v in variants:
        steps_txt = (f"{v['steps_meeting_target']}/{v['steps']}" if v["steps"] else "-")
        iso_txt = ("-" if v["iso_A_max_m"] is None
                   else f"{v['iso_A_max_m'] * UM:.2f} / {v['iso_R_max_m'] * UM:.2f}")
        stuck_txt = "-" if v["iso_stuck"] is None else str(v["iso_stuck"])
        tr_txt = ("-" if not v["tracking_max_m"] else
                  ", ".join(f"{e * UM:.2f}" for e in v["tracking_max_m"].values()))
        print(f"  {v['controller']:<20}{steps_txt:>7}{iso_txt:>18}{stuck_txt:>7}  {tr_txt}")
    print(f"({seconds:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
