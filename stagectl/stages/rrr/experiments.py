"""3RRR workspace, theoretical vs experimental Jacobian (the 3RRR workspace paper, section 5, Figs 4-8).

Runs the paper's workspace study on both Jacobians of ``models/rrr_3dof.toml``:
the 0.5 µm actuator grid, the exact polytope, the slices at the paper's rotations,
the centre of the workspace, the central-slice comparison (height and width
ratios, relative rotation) and the actuator-stroke loss that would explain the
difference, beside the paper's preload-block finding (3 µm per 10 µm).

Every stagectl figure is computed in the run; the paper's values are only the
"paper" column.
"""

from __future__ import annotations

import math

import numpy as np

from ...io import save_figure
from ...kinematics import central_slice, centre_pose, compare_jacobians, constant_slice, exact_workspace, grid_slice, grid_workspace, largest_circle, largest_square, max_area_level, without_stroke_loss
from .stage import rrr_stages
from .params import load_rrr
from ...report import ExperimentContext, ExperimentResult, Row

__all__ = ["TITLE", "run", "PAPER"]

TITLE = "3RRR workspace: theoretical vs experimental Jacobian (3RRR workspace paper)"

#: The paper's figures (the 3RRR workspace paper, section 5), for the "paper" column only.
PAPER = {
    # centre of the workspace, gamma at Δl = (5, 5, 5) µm [µrad] (section 5, Figs 5 and 7)
    "centre_gamma_urad": {"theoretical": -900.0, "experimental": -382.0},
    # rotations of the three slices [µrad] (Figs 5 and 7)
    "slices_urad": {"theoretical": (-450.0, -900.0, -1350.0),
                    "experimental": (-192.0, -382.0, -572.0)},
    # experimental / theoretical central slice (section 5, comparison, Fig 8)
    "height_ratio": 0.46,
    "width_ratio": 0.40,
    # "were the block fixed solidly the experimental workspace would be over 30 % larger"
    "fixed_block_gain": 0.30,
}

_UM, _URAD = 1e6, 1e6


def _within(a: float, b: float, tol: float) -> bool:
    return bool(abs(a - b) <= tol)


def run(ctx: ExperimentContext) -> ExperimentResult:
    """Run the workspace study (``ctx.quick``: 1 µm grid instead of 0.5 µm)."""
    params, model = load_rrr()
    stages = rrr_stages(params)
    names = list(stages)
    ref_name = names[0]
    step = params.grid_step * (2.0 if ctx.quick else 1.0)
    rows: list[Row] = []
    values: dict = {"grid_step_um": float(step[0] * _UM), "jacobians": {}}
    plots = []
    centrals = {}
    for name, st in stages.items():
        ctx.progress(f"{name}: grid, polytope, slices")
        grid = grid_workspace(st, step)
        poly = exact_workspace(st)
        c = centre_pose(st)
        sl = central_slice(st)
        centrals[name] = sl
        band = 0.5 * float(step.max()) * float(np.abs(st.J[2]).max())
        g_central = grid_slice(st, c[2], step, band)
        best_level, best_area = max_area_level(st)
        sq_c, sq_side = largest_square(sl)
        ci_c, ci_r = largest_circle(sl)
        paper_levels = PAPER["slices_urad"].get(name)
        levels = ([v / _URAD for v in paper_levels] if paper_levels
                  else [c[2] * f for f in (0.5, 1.0, 1.5)])
        slices = [constant_slice(st, lv) for lv in levels]
        grid_err = float(np.max(np.abs(np.vstack([grid.min(axis=0), grid.max(axis=0)]).T - poly.ranges)
                                / np.ptp(poly.ranges, axis=1)[:, None]))
        values["jacobians"][name] = {
            "condition_number": st.condition_number,
            "centre_um_urad": (c * np.array([_UM, _UM, _URAD])).tolist(),
            "x_range_um": (poly.ranges[0] * _UM).tolist(),
            "y_range_um": (poly.ranges[1] * _UM).tolist(),
            "gamma_range_urad": (poly.ranges[2] * _URAD).tolist(),
            "grid_points": int(len(grid)),
            "grid_vs_exact_range_rel_error": grid_err,
            "central_width_um": sl.width * _UM, "central_height_um": sl.height * _UM,
            "central_area_um2": sl.area * _UM ** 2,
            "grid_central_width_um": float(np.ptp(g_central[:, 0]) * _UM),
            "grid_central_height_um": float(np.ptp(g_central[:, 1]) * _UM),
            "max_area_gamma_urad": best_level * _URAD, "max_area_um2": best_area * _UM ** 2,
            "largest_square_side_um": sq_side * _UM,
            "largest_square_centre_um": (sq_c * _UM).tolist(),
            "largest_circle_radius_um": ci_r * _UM,
            "slices": [{"gamma_urad": lv * _URAD, "width_um": s.width * _UM,
                        "height_um": s.height * _UM, "area_um2": s.area * _UM ** 2}
                       for lv, s in zip(levels, slices)],
        }
        pg = PAPER["centre_gamma_urad"].get(name)
        rows.append(Row(f"{name}: centre γ at Δl = mid-stroke", pg, c[2] * _URAD, "µrad",
                        "within 0.5 %", None if pg is None else _within(c[2] * _URAD, pg, 0.005 * abs(pg)),
                        "paper rounds 15 µm·ΣJ_γ" if name == ref_name else ""))
        rows.append(Row(f"{name}: centre (x, y) at Δl = mid-stroke", "(0, 0)",
                        f"({c[0] * _UM:.3g}, {c[1] * _UM:.3g})", "µm", "", None,
                        "paper: slice centre Δx = Δy = 0" + (
                            "; J_exp rows 1-2 do not sum to 0, so it is not" if name != ref_name else "")))
        rows.append(Row(f"{name}: rotation of the largest slice", pg, best_level * _URAD, "µrad",
                        "= centre γ (±0.5 %)",
                        _within(best_level, c[2], 0.005 * abs(c[2])),
                        "bounded search over γ; paper picks the largest of 3 slices"))
        rows.append(Row(f"{name}: central slice width × height (exact)", None,
                        f"{sl.width * _UM:.2f} × {sl.height * _UM:.2f}", "µm", "", None,
                        f"area {sl.area * _UM ** 2:.1f} µm²; largest square {sq_side * _UM:.2f} µm, "
                        f"circle r {ci_r * _UM:.2f} µm"))
        for lv, s in zip(levels, slices):
            rows.append(Row(f"{name}: slice at γ = {lv * _URAD:.0f} µrad, area", None,
                            s.area * _UM ** 2, "µm²", "", None,
                            f"{s.width * _UM:.2f} × {s.height * _UM:.2f} µm"))
        rows.append(Row(f"{name}: grid ranges vs exact polytope ranges", 0.0, grid_err, "rel.",
                        "<= 1e-9", grid_err <= 1e-9, "grid includes every box vertex"))
        path = ctx.plot_path(f"rrr_workspace_{name}.png")
        if path is not None:
            from .plots import plot_slices, plot_workspace_views

            plots.append(save_figure(plot_workspace_views(st, grid), path))
            gpts = [grid_slice(st, lv, step, band) for lv in levels]
            plots.append(save_figure(plot_slices(st, slices, gpts),
                                     ctx.plot_path(f"rrr_slices_{name}.png")))

    ctx.progress("comparison")
    comparisons = {}
    for other in names[1:]:
        cmp = compare_jacobians(stages[ref_name], stages[other])
        gw = (values["jacobians"][other]["grid_central_width_um"]
              / values["jacobians"][ref_name]["grid_central_width_um"])
        gh = (values["jacobians"][other]["grid_central_height_um"]
              / values["jacobians"][ref_name]["grid_central_height_um"])
        loss = params.preload.loss_fraction
        fixed = compare_jacobians(stages[ref_name], without_stroke_loss(stages[other], loss))
        # measured on the exact slices (for a linear map it must equal 1/(1-loss)^2 - 1)
        gain_area = fixed.area_ratio / cmp.area_ratio - 1.0
        comparisons[other] = {
            **{k: v for k, v in cmp.as_dict().items() if k not in ("reference", "other")},
            "rotation_deg": math.degrees(cmp.rotation),
            "grid_width_ratio": gw, "grid_height_ratio": gh,
            "stroke_loss_um_per_10um": cmp.stroke_loss * 10.0,
            "paper_preload_loss": loss,
            "fixed_block_area_gain": gain_area, "fixed_block_extent_gain": fixed.width_ratio / cmp.width_ratio - 1.0,
            "fixed_block_width_ratio": fixed.width_ratio,
            "fixed_block_height_ratio": fixed.height_ratio,
            "fixed_block_area_ratio": fixed.area_ratio,
        }
        tag = f"{other}/{ref_name}"
        rows += [
            Row(f"{tag}: central slice height ratio (exact)", PAPER["height_ratio"] * 100,
                cmp.height_ratio * 100, "%", "±1 %-pt",
                _within(cmp.height_ratio, PAPER["height_ratio"], 0.01), f"grid band: {gh * 100:.1f} %"),
            Row(f"{tag}: central slice width ratio (exact)", PAPER["width_ratio"] * 100,
                cmp.width_ratio * 100, "%", "±1 %-pt",
                _within(cmp.width_ratio, PAPER["width_ratio"], 0.01), f"grid band: {gw * 100:.1f} %"),
            Row(f"{tag}: central slice area ratio", None, cmp.area_ratio * 100, "%", "", None,
                "paper gives no area ratio"),
            Row(f"{tag}: rotation between slice shapes", "rotated", math.degrees(cmp.rotation), "deg",
                "", None, f"similarity fit, scale {cmp.scale:.3f}, rms misfit {cmp.fit_rms:.1%}"),
            Row(f"{tag}: stroke loss needed for the area ratio (paper: preload give)", loss * 10, cmp.stroke_loss * 10,
                "µm per 10 µm", "", None,
                f"width {(1 - cmp.stroke_factor_width) * 10:.2f}, height "
                f"{(1 - cmp.stroke_factor_height) * 10:.2f}; paper's preload block explains part"),
            Row(f"{tag}: area gain with the preload block fixed", f"> {PAPER['fixed_block_gain']:.0%}",
                gain_area * 100, "%", "> 30", gain_area > PAPER["fixed_block_gain"],
                f"extent gain {100 / (1 - loss) - 100:.0f} %"),
            Row(f"{tag}: width / height / area ratio, preload loss removed", None,
                f"{fixed.width_ratio:.0%} / {fixed.height_ratio:.0%} / {fixed.area_ratio:.0%}", "", "",
                None, "J_exp / (1 - 0.3) vs J_theoretical: still far apart"),
        ]
    values["comparison"] = comparisons
    path = ctx.plot_path("rrr_central_slices.png")
    if path is not None:
        from .plots import plot_central_slices

        plots.append(save_figure(plot_central_slices(centrals), path))
    notes = ("Exact slices are plane cuts of the actuator box (edge intersections + hull); "
             "'grid band' ratios use the paper-style 0.5 µm grid points within half a grid step "
             f"of the central rotation. Model file: {model.path}.")
    return ExperimentResult(name="rrr_workspace", title=TITLE, rows=rows, values=values,
                            plots=plots, notes=notes)
