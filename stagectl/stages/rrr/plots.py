"""Figures of the 3RRR workspace paper: workspace views (Figs 4, 6), slices (Figs 5, 7), overlay (Fig 8).

Each function returns a matplotlib figure (Agg backend) in µm and µrad; save it with
:func:`stagectl.io.save_figure`.  Grid points (the paper's 0.5 µm actuator grid)
are drawn as dots, the exact polytope outlines and slice polygons as lines.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ...kinematics.constant_jacobian import ConstantJacobianStage
from ...kinematics.workspace import Slice, exact_workspace, projection_outline

__all__ = ["plot_workspace_views", "plot_slices", "plot_central_slices"]

_SCALE = {"m": (1e6, "µm"), "rad": (1e6, "µrad")}


def _pyplot():
    import matplotlib.pyplot as plt

    return plt


def _axis(stage: ConstantJacobianStage, i: int) -> tuple[float, str]:
    factor, unit = _SCALE.get(stage.output_units[i], (1.0, stage.output_units[i]))
    name = "γ" if stage.outputs[i] == "gamma" else stage.outputs[i]
    return factor, f"Δ{name} [{unit}]"


def _closed(v: np.ndarray) -> np.ndarray:
    return np.vstack([v, v[:1]]) if len(v) else v


def plot_workspace_views(stage: ConstantJacobianStage, grid_poses: np.ndarray | None = None):
    """Top (x-y), front (x-γ) and side (y-γ) views of the workspace (the 3RRR workspace paper, Figs 4, 6).

    Parameters
    ----------
    stage : ConstantJacobianStage
        A three-output stage.
    grid_poses : ndarray, shape (N, 3), optional
        Grid poses [SI] to draw as dots (:func:`~stagectl.kinematics.grid_workspace`).
    """
    plt = _pyplot()
    poly = exact_workspace(stage)
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    for ax, (i, j), title in zip(axes, [(0, 1), (0, 2), (1, 2)],
                                 ["a) top view (x-y)", "b) front view (x-γ)", "c) side view (y-γ)"]):
        fi, li = _axis(stage, i)
        fj, lj = _axis(stage, j)
        if grid_poses is not None:
            ax.plot(grid_poses[:, i] * fi, grid_poses[:, j] * fj, ".", ms=1.0, color="0.55",
                    label="0.5 µm actuator grid")
        out = _closed(projection_outline(poly, i, j))
        ax.plot(out[:, 0] * fi, out[:, 1] * fj, "-", color="C0", lw=1.5, label="exact outline")
        ax.set_xlabel(li)
        ax.set_ylabel(lj)
        ax.set_title(title)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"Workspace, {stage.name} Jacobian")
    fig.tight_layout()
    return fig


def plot_slices(stage: ConstantJacobianStage, slices: Sequence[Slice],
                grid_points: Sequence[np.ndarray] | None = None):
    """Slices at constant rotation (the 3RRR workspace paper, Figs 5, 7).

    Parameters
    ----------
    stage : ConstantJacobianStage
    slices : sequence of Slice
        Exact slices (:func:`~stagectl.kinematics.constant_slice`).
    grid_points : sequence of ndarray, optional
        For each slice, grid (x, y) points within a band of its rotation [m]
        (:func:`~stagectl.kinematics.grid_slice`).
    """
    plt = _pyplot()
    fx, lx = _axis(stage, 0)
    fy, ly = _axis(stage, 1)
    fig, axes = plt.subplots(1, len(slices), figsize=(4.3 * len(slices), 4.2), squeeze=False,
                             sharex=True, sharey=True)    # one scale: areas compare by eye
    for k, (ax, sl) in enumerate(zip(axes[0], slices)):
        if grid_points is not None and len(grid_points[k]):
            g = grid_points[k]
            ax.plot(g[:, 0] * fx, g[:, 1] * fy, ".", ms=2, color="0.55", label="grid, near slice")
        v = _closed(sl.vertices)
        if len(v):
            ax.fill(v[:, 0] * fx, v[:, 1] * fy, alpha=0.25, color="C0")
            ax.plot(v[:, 0] * fx, v[:, 1] * fy, "-", color="C0", label="exact slice")
        gam = sl.level[0] * 1e6 if sl.level else float("nan")
        ax.set_title(f"{chr(97 + k)}) γ = {gam:.0f} µrad, area {sl.area * 1e12:.0f} µm²")
        ax.set_xlabel(lx)
        ax.set_ylabel(ly)
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
    axes[0][0].legend(loc="upper right", fontsize=8)
    fig.suptitle(f"Constant-rotation slices, {stage.name} Jacobian")
    fig.tight_layout()
    return fig


def plot_central_slices(slices: Mapping[str, Slice]):
    """Central slices of several Jacobians overlaid (the 3RRR workspace paper, Fig 8).

    Parameters
    ----------
    slices : mapping of str to Slice
        ``{label: central slice}``.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 5.2))
    for k, (label, sl) in enumerate(slices.items()):
        v = _closed(sl.vertices) * 1e6
        gam = sl.level[0] * 1e6 if sl.level else float("nan")
        ax.fill(v[:, 0], v[:, 1], alpha=0.2, color=f"C{k}")
        ax.plot(v[:, 0], v[:, 1], "-", color=f"C{k}", label=f"{label} (γ = {gam:.0f} µrad)")
    ax.set_xlabel("Δx [µm]")
    ax.set_ylabel("Δy [µm]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Central slices (Δl = mid-stroke)")
    fig.tight_layout()
    return fig
