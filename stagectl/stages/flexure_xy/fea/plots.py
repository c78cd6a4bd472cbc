"""Figures of the finite-element check: deformed shapes, stress map, mode shapes.

The functions return matplotlib figures; :func:`write_plots` saves them.  No backend
is chosen here (the CLI does that).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_deformed", "plot_stress", "plot_modes", "write_plots"]


def _nodal(model, u):
    nd = model.basis.nodal_dofs
    return u[nd[0]], u[nd[1]]


def _draw(ax, model, u, scale, values, label, cmap="viridis"):
    p = model.skmesh.p * 1e3
    ux, uy = _nodal(model, u)
    x, y = p[0] + scale * ux * 1e3, p[1] + scale * uy * 1e3
    tc = ax.tripcolor(x, y, model.skmesh.t.T, facecolors=values, cmap=cmap, shading="flat")
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.figure.colorbar(tc, ax=ax, label=label, shrink=0.8)


def _auto_scale(model, u, target_mm=4.0):
    ux, uy = _nodal(model, u)
    peak = float(np.max(np.hypot(ux, uy))) * 1e3
    return target_mm / peak if peak > 0 else 1.0


def plot_deformed(model, u, title: str):
    """Deformed shape (exaggerated) coloured by displacement magnitude [um].

    Parameters
    ----------
    model : PlaneStressModel
    u : ndarray
        Displacement vector [m].
    title : str
        Figure title.
    """
    import matplotlib.pyplot as plt

    ux, uy = _nodal(model, u)
    mag = np.hypot(ux, uy)[model.skmesh.t].mean(axis=0) * 1e6
    scale = _auto_scale(model, u)
    fig, ax = plt.subplots(figsize=(8, 7))
    _draw(ax, model, u, scale, mag, "|u| [um]")
    ax.set_title(f"{title} (displacements x{scale:.3g})")
    return fig


def plot_stress(model, u, vm, title: str):
    """Von Mises stress map [MPa] (largest vertex value of each triangle).

    Parameters
    ----------
    model : PlaneStressModel
    u : ndarray
        Displacement vector [m].
    vm : ndarray (nel, 3)
        Vertex von Mises stress [Pa].
    title : str
        Figure title.
    """
    import matplotlib.pyplot as plt

    fig, (ax, zoom) = plt.subplots(1, 2, figsize=(15, 7))
    values = vm.max(axis=1) / 1e6
    for a in (ax, zoom):
        _draw(a, model, u, 0.0, values, "von Mises [MPa]", cmap="inferno")
    k = int(np.argmax(values))
    cx, cy = model.skmesh.p[:, model.skmesh.t[:, k]].mean(axis=1) * 1e3
    zoom.set_xlim(cx - 6, cx + 6)
    zoom.set_ylim(cy - 6, cy + 6)
    zoom.set_title(f"most stressed notch, at ({cx:.1f}, {cy:.1f}) mm")
    ax.set_title(f"{title}: max {vm.max() / 1e6:.1f} MPa")
    return fig


def plot_modes(model, shapes, freqs, labels):
    """The first mode shapes (2 x 2 grid), coloured by displacement magnitude.

    Parameters
    ----------
    model : PlaneStressModel
    shapes : ndarray (ndof, k)
        Mode shapes.
    freqs : sequence of float
        Natural frequencies [Hz].
    labels : sequence of str
        Short description of each mode.
    """
    import matplotlib.pyplot as plt

    k = min(4, shapes.shape[1])
    fig, axes = plt.subplots(2, 2, figsize=(13, 11))
    for i, ax in enumerate(axes.flat):
        if i >= k:
            ax.set_axis_off()
            continue
        u = shapes[:, i]
        ux, uy = _nodal(model, u)
        mag = np.hypot(ux, uy)[model.skmesh.t].mean(axis=0)
        _draw(ax, model, u, _auto_scale(model, u, 6.0), mag / mag.max(), "relative |u|")
        ax.set_title(f"mode {i + 1}: {freqs[i]:.1f} Hz ({labels[i]})")
    fig.tight_layout()
    return fig


def write_plots(fields: dict, out_dir) -> list[Path]:
    """Write the deformed shapes, the stress map and the mode shapes as PNG files.

    Parameters
    ----------
    fields : dict
        ``"_fields"`` of :func:`stagectl.stages.flexure_xy.fea.compare.fea_comparison` with ``keep=True``.
    out_dir : path
        Output folder.
    """
    from ....io import save_figure

    out = Path(out_dir)
    mo = fields["model"]
    files = [
        save_figure(plot_deformed(mo, fields["u_input_y"], "Y input force 1 N"),
                    out / "fea_deformed_input_y.png"),
        save_figure(plot_deformed(mo, fields["u_platform_moment"], "platform moment 1 N m"),
                    out / "fea_deformed_platform_moment.png"),
        save_figure(plot_stress(mo, fields["u_100"], fields["von_mises"],
                                "von Mises at f = [100, 100] N"),
                    out / "fea_von_mises_100N.png"),
        save_figure(plot_modes(mo, fields["shapes"], fields["freqs"], fields["labels"]),
                    out / "fea_modes.png"),
    ]
    return files
