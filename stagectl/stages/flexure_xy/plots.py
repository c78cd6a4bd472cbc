"""Figures of the flexure-stage mechanics: Fig 5.2 (frequency vs dimensions), Fig 5.3
(PSO convergence) and the hinge formula sets against the beam integrals.

Each function returns a matplotlib figure (Agg backend); save it with
:func:`stagectl.io.save_figure`.
"""

from __future__ import annotations

import numpy as np

from .params import FlexureStageParams
from .design import DesignResult, frequency_map
from ...mechanics.hinges import FORMULA_SETS, hinge_compliance, hinge_compliance_quad

__all__ = ["plot_frequency_maps", "plot_pso_convergence", "plot_hinge_formulas"]


def _pyplot():
    import matplotlib.pyplot as plt
    return plt


def plot_frequency_maps(p: FlexureStageParams, *, n: int = 25, formula: str = "yong2008"):
    """Natural frequency over (r, t) and (l1, l2), the others at the thesis's
    r = 2 mm, t = 0.5 mm, l1 = l2 = 5 mm (Fig 5.2)."""
    plt = _pyplot()
    g = p.geometry
    held = {"r-t": f"l1 = {g.l1 * 1e3:g} mm, l2 = {g.l2 * 1e3:g} mm held",
            "l1-l2": f"r = {g.r * 1e3:g} mm, t = {g.t * 1e3:g} mm held"}
    fig = plt.figure(figsize=(11, 4.8))
    for k, (pair, labels) in enumerate((("r-t", ("r [mm]", "t [mm]")),
                                        ("l1-l2", ("l1 [mm]", "l2 [mm]")))):
        a, b, f = frequency_map(p, pair, n, formula=formula)
        A, B = np.meshgrid(a * 1e3, b * 1e3)
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.plot_surface(A, B, f, cmap="viridis", linewidth=0, antialiased=True)
        ax.set_xlabel(labels[0])
        ax.set_ylabel(labels[1])
        ax.set_zlabel("f [Hz]")
        ax.set_title(held[pair], fontsize=9)
    fig.suptitle(f"First natural frequency vs dimensions (Huang 2011 Fig 5.2; {formula} hinges)")
    return fig


def plot_pso_convergence(result: DesignResult, *, reference: DesignResult | None = None):
    """Global-best frequency per epoch (Fig 5.3), with an optional IPOPT reference."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    h = np.asarray(result.history)
    ax.plot(np.arange(1, len(h) + 1), h, label="PSO global best")   # a narrow range: linear axis
    if reference is not None:
        ax.axhline(reference.frequency_hz, color="k", ls="--", lw=0.8,
                   label=f"IPOPT optimum {reference.frequency_hz:.2f} Hz")
    ax.set_xlabel("epoch")
    ax.set_ylabel("global best: natural frequency [Hz]")
    ax.set_title("PSO convergence (Huang 2011 Fig 5.3)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    return fig


def plot_hinge_formulas(E: float, w: float, r: float, *, n: int = 30):
    """Each formula set's compliance factors divided by the quadrature of the beam
    integrals, over 0.05 <= t/r <= 0.65."""
    plt = _pyplot()
    ratios = np.linspace(0.05, 0.65, n)
    ref = np.array([hinge_compliance_quad(E, w, r, q * r) for q in ratios])
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharex=True)
    names = ((0, 0, r"$C_{x,F_x}$"), (1, 1, r"$C_{y,F_y}$"), (2, 2, r"$C_{\theta_z,M_z}$"))
    # distinct line styles: sets that coincide with the exact integrals stay visible
    styles = {"exact": dict(lw=3.0, alpha=0.45), "yong2008": dict(lw=1.4, ls="--"),
              "paros_weisbord": dict(lw=1.2, ls=":")}
    for formula in FORMULA_SETS:
        C = np.array([hinge_compliance(E, w, r, q * r, formula=formula) for q in ratios])
        for ax, (i, j, label) in zip(axes, names):
            ax.plot(ratios, C[:, i, j] / ref[:, i, j], label=formula.replace("_", "-"),
                    **styles.get(formula, {}))
            ax.set_title(label)
    for ax in axes:
        ax.set_xlabel("t / r")
        ax.axhline(1.0, color="k", lw=0.6)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("formula / Euler-Bernoulli quadrature")
    axes[0].legend()
    fig.suptitle(f"Right-circular hinge compliance formula sets (r = {r * 1e3:g} mm)")
    return fig
