"""``stagectl workspace``: workspace of a constant-Jacobian stage (the 3RRR workspace paper).

For each Jacobian of the model file: centre pose, ranges of x, y and gamma, the
central constant-rotation slice (width, height, area, largest square and circle),
optional extra slices; then the comparison of every other Jacobian with the first
(width, height and area ratios of the central slices, relative rotation, the
stroke loss that would explain the difference).  ``--plot DIR`` writes the figures
of the 3RRR workspace paper, Figs 4-8.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from ..errors import StagectlInputError
from ..units import parse_quantity
from ._common import print_json

__all__ = ["register", "run"]

_UM = 1e6


def _rotation_list(text: str) -> list[float]:
    """argparse ``type=``: comma-separated rotations with units ("-450urad,-0.9mrad")."""
    out = []
    for part in text.split(","):
        if not part.strip():
            continue
        try:
            out.append(parse_quantity(part, "rad", name="--slices"))
        except StagectlInputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    if not out:
        raise argparse.ArgumentTypeError("--slices: no rotation given")
    big = [g for g in out if abs(g) > 0.1]
    if big:
        raise argparse.ArgumentTypeError(f"rotation {big[0]:g} rad is above the limit 0.1 rad "
                                         "(a compliant stage rotates by mrad)")
    if len(out) > 50:
        raise argparse.ArgumentTypeError(f"{len(out)} slices are above the limit 50 (each "
                                         "slice is a workspace computation)")
    return out


def register(sub) -> None:
    p = sub.add_parser(
        "workspace", help="workspace of a constant-Jacobian stage (3RRR): slices, comparison",
        description="Workspace of the 3RRR stage for every Jacobian of the model file: centre "
                    "pose, x/y/gamma ranges, exact central slice at constant rotation, and "
                    "the comparison of each Jacobian with the first (3RRR workspace paper).")
    p.add_argument("--model", default=None, metavar="PATH",
                   help="model file (default: the bundled models/rrr_3dof.toml)")
    p.add_argument("--slices", action="append", type=_rotation_list, default=None,
                   metavar="GAMMA[,GAMMA...]",
                   help="extra slices at these rotations, with units, e.g. "
                        "--slices=-450urad,-900urad (bare numbers are rad; repeatable)")
    p.add_argument("--plot", metavar="DIR", default=None,
                   help="write the figures (PNG) into DIR")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _slice_dict(sl) -> dict:
    from ..kinematics import largest_circle, largest_square

    return {"gamma_urad": sl.level[0] * _UM, "width_um": sl.width * _UM,
            "height_um": sl.height * _UM, "area_um2": sl.area * _UM ** 2,
            "largest_square_um": largest_square(sl)[1] * _UM,
            "largest_circle_radius_um": largest_circle(sl)[1] * _UM,
            "reachable": not sl.empty}


def run(args: argparse.Namespace) -> int:
    from ..kinematics import central_slice, centre_pose, compare_jacobians, constant_slice, exact_workspace, largest_circle, largest_square
    from ..stages.rrr.stage import rrr_stages
    from ..stages.rrr.params import load_rrr

    params, model = load_rrr(args.model)
    stages = rrr_stages(params)
    extra = [g for group in (args.slices or []) for g in group]
    out: dict = {"model": str(model.path), "jacobians": {}}
    for name, st in stages.items():
        c = centre_pose(st)
        poly = exact_workspace(st)
        sl = central_slice(st)
        _, side = largest_square(sl)
        _, radius = largest_circle(sl)
        out["jacobians"][name] = {
            "source": params.jacobian(name).source,
            "condition_number": st.condition_number,
            "centre": {"x_um": c[0] * _UM, "y_um": c[1] * _UM, "gamma_urad": c[2] * _UM},
            "x_range_um": (poly.ranges[0] * _UM).tolist(),
            "y_range_um": (poly.ranges[1] * _UM).tolist(),
            "gamma_range_urad": (poly.ranges[2] * _UM).tolist(),
            "central_gamma_urad": c[2] * _UM,
            "width_um": sl.width * _UM, "height_um": sl.height * _UM,
            "area_um2": sl.area * _UM ** 2,
            "largest_square_um": side * _UM, "largest_circle_radius_um": radius * _UM,
            "slices": [_slice_dict(constant_slice(st, g)) for g in extra],
        }
    names = list(stages)
    comparisons = {}
    for other in names[1:]:
        cmp = compare_jacobians(stages[names[0]], stages[other])
        comparisons[other] = {
            "reference": names[0], "other": other,
            "width_ratio": cmp.width_ratio, "height_ratio": cmp.height_ratio,
            "area_ratio": cmp.area_ratio, "rotation_deg": math.degrees(cmp.rotation),
            "scale": cmp.scale, "fit_rms": cmp.fit_rms,
            "range_ratios": list(cmp.range_ratios),
            "stroke_loss": cmp.stroke_loss,
            "stroke_loss_um_per_10um": cmp.stroke_loss * 10.0,
            "paper_preload_loss": params.preload.loss_fraction,
        }
    if comparisons:
        out["comparison"] = comparisons[names[1]]
        out["comparisons"] = comparisons
    if args.plot:
        out["plots"] = [str(p) for p in _write_plots(Path(args.plot), stages, params, extra)]
    if args.json:
        print_json(out)
    else:
        _print_text(out)
    return 0


def _write_plots(folder: Path, stages, params, extra) -> list[Path]:
    from ..io import save_figure
    from ..kinematics import central_slice, centre_pose, constant_slice, grid_slice, grid_workspace
    from ..stages.rrr.plots import plot_central_slices, plot_slices, plot_workspace_views

    written = []
    step = params.grid_step
    for name, st in stages.items():
        grid = grid_workspace(st, step)
        written.append(save_figure(plot_workspace_views(st, grid),
                                   folder / f"rrr_workspace_{name}.png"))
        g0 = centre_pose(st)[2]
        levels = extra or [0.5 * g0, g0, 1.5 * g0]
        band = 0.5 * float(step.max()) * float(np.abs(st.J[2]).max())
        slices = [constant_slice(st, g) for g in levels]
        pts = [grid_slice(st, g, step, band) for g in levels]
        written.append(save_figure(plot_slices(st, slices, pts), folder / f"rrr_slices_{name}.png"))
    written.append(save_figure(plot_central_slices({n: central_slice(s) for n, s in stages.items()}),
                               folder / "rrr_central_slices.png"))
    return written


def _print_text(out: dict) -> None:
    w = sys.stdout.write
    w(f"model: {out['model']}\n")
    for name, j in out["jacobians"].items():
        c = j["centre"]
        w(f"\n{name} (cond {j['condition_number']:.3g})\n")
        w(f"  centre           x {c['x_um']:.3f} µm, y {c['y_um']:.3f} µm, "
          f"γ {c['gamma_urad']:.1f} µrad\n")
        w(f"  x range          {j['x_range_um'][0]:.3f} .. {j['x_range_um'][1]:.3f} µm\n")
        w(f"  y range          {j['y_range_um'][0]:.3f} .. {j['y_range_um'][1]:.3f} µm\n")
        w(f"  γ range          {j['gamma_range_urad'][0]:.1f} .. {j['gamma_range_urad'][1]:.1f} µrad\n")
        w(f"  central slice    {j['width_um']:.3f} × {j['height_um']:.3f} µm, "
          f"area {j['area_um2']:.2f} µm², largest square {j['largest_square_um']:.3f} µm, "
          f"circle radius {j['largest_circle_radius_um']:.3f} µm\n")
        for s in j["slices"]:
            w(f"  slice γ {s['gamma_urad']:9.1f} µrad  {s['width_um']:.3f} × {s['height_um']:.3f} µm, "
              f"area {s['area_um2']:.2f} µm²" + ("" if s["reachable"] else "  (outside the workspace)")
              + "\n")
    for other, cmp in out.get("comparisons", {}).items():
        w(f"\n{other} / {cmp['reference']}: width {cmp['width_ratio']:.1%}, height "
          f"{cmp['height_ratio']:.1%}, area {cmp['area_ratio']:.1%}, rotated "
          f"{cmp['rotation_deg']:.2f}°; a uniform stroke loss of {cmp['stroke_loss']:.1%} "
          f"({cmp['stroke_loss_um_per_10um']:.2f} µm per 10 µm) would explain the area "
          f"(paper's preload block: {cmp['paper_preload_loss']:.0%})\n")
    for p in out.get("plots", []):
        w(f"wrote {p}\n")
