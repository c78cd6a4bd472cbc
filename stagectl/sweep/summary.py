"""Summaries of a sweep's table: percentiles, worst samples, sensitivities, plots.

Sensitivity of a metric to a parameter is Spearman's rank correlation over the samples
with status ``ok`` (monotone dependence, insensitive to the metric's scale), with the
standardised regression coefficient of a joint linear fit beside it (the share a
parameter explains with the others held).  Both come from the same rows; for a grid
they describe the grid's design space.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .runner import metric_stats
from .stages import STATUS_OK
from .store import read_results

__all__ = ["summarize", "plot_summary", "sensitivity"]


def _col(table, name) -> np.ndarray:
    return np.asarray(table.column(name).to_numpy(zero_copy_only=False))


def sensitivity(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Spearman rank correlation and standardised regression coefficients of ``y`` on ``X``.

    Parameters
    ----------
    X : ndarray, shape (n, k)
        Parameter values of ``n`` samples.
    y : ndarray, shape (n,)
        One metric (finite).

    Returns
    -------
    (rho, src) : ndarray, shape (k,)
        ``nan`` where a column (or ``y``) is constant or fewer than 3 samples remain.
    """
    from scipy.stats import rankdata

    n, k = X.shape
    rho, src = np.full(k, np.nan), np.full(k, np.nan)
    if n < 3 or np.ptp(y) == 0:
        return rho, src
    ry = rankdata(y)
    varying = np.array([np.ptp(X[:, j]) > 0 for j in range(k)])
    for j in np.nonzero(varying)[0]:
        rho[j] = np.corrcoef(rankdata(X[:, j]), ry)[0, 1]
    if varying.any():
        Z = X[:, varying]
        Z = (Z - Z.mean(0)) / Z.std(0)
        coef, *_ = np.linalg.lstsq(np.column_stack([np.ones(n), Z]), (y - y.mean()) / y.std(),
                                   rcond=None)
        src[varying] = coef[1:]
    return rho, src


def _display(unit: str) -> tuple[float, str]:
    # lengths in mm at the plot edge, everything else in its SI unit
    return (1e3, "mm") if unit == "m" else (1.0, unit or "-")


def summarize(folder, *, worst: int = 5) -> dict:
    """Statistics of a finished or partial result folder.

    Parameters
    ----------
    folder : str or Path
        Written by :func:`stagectl.sweep.run_study`.
    worst : int
        Worst samples listed per metric.

    Returns
    -------
    dict
        ``study``, ``kind``, ``samples``, ``completed``, ``failed`` (with ``reasons``,
        counted by text), ``metrics`` (``{name: {p5, p50, p95, max, min, mean, n}}``),
        ``worst`` (``{name: [{index, value, parameters}]}``), ``sensitivity``
        (``{metric: {parameter: {"spearman", "src"}}}``).
    """
    table, meta = read_results(folder)
    params, metrics = meta["parameters"], meta["metrics"]
    status = np.asarray(table.column("status").to_pylist(), dtype=object)
    reasons = table.column("reason").to_pylist()
    ok = status == STATUS_OK
    index = _col(table, "index")
    X = np.column_stack([_col(table, p) for p in params]) if params else np.zeros((len(index), 0))
    out = {"study": meta["name"], "kind": meta["kind"], "samples": meta["samples"],
           "completed": int(table.num_rows), "ok": int(ok.sum()), "failed": int((~ok).sum()),
           "status": {s: int((status == s).sum()) for s in sorted(set(status.tolist()))},
           "reasons": {}, "metrics": {}, "worst": {}, "sensitivity": {}}
    for s, r in zip(status, reasons):
        if s != STATUS_OK:
            out["reasons"][r] = out["reasons"].get(r, 0) + 1
    for m in metrics:
        v = _col(table, m).astype(float)
        sel = ok & np.isfinite(v)
        st = metric_stats(v[sel])
        st["missing"] = int(ok.sum() - sel.sum())
        if sel.any():
            st["p5"] = float(np.percentile(v[sel], 5))
            st["mean"] = float(v[sel].mean())
        out["metrics"][m] = st
        order = np.argsort(v[sel], kind="stable")
        if meta["worst"].get(m, "max") == "max":
            order = order[::-1]
        rows = np.nonzero(sel)[0][order[:worst]]
        out["worst"][m] = [{"index": int(index[i]), "value": float(v[i]),
                            "parameters": {p: float(X[i, j]) for j, p in enumerate(params)}}
                           for i in rows]
        rho, src = sensitivity(X[sel], v[sel])
        out["sensitivity"][m] = {p: {"spearman": float(rho[j]), "src": float(src[j])}
                                 for j, p in enumerate(params)}
    return out


def plot_summary(folder, plot_dir) -> list[Path]:
    """Histograms of the metrics, the sensitivity matrix and, for a two-dimensional
    grid, a map of each metric over the grid (as the thesis's Fig 5.2).

    Parameters
    ----------
    folder : str or Path
        Result folder.
    plot_dir : str or Path
        Where the PNG files go.

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib.pyplot as plt

    from ..io import save_figure

    table, meta = read_results(folder)
    s = summarize(folder)
    params, metrics = meta["parameters"], meta["metrics"]
    plot_dir = Path(plot_dir)
    ok = np.asarray(table.column("status").to_pylist(), dtype=object) == STATUS_OK
    written = []
    ncol = min(3, len(metrics))
    nrow = -(-len(metrics) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.2 * nrow), squeeze=False)
    for ax, m in zip(axes.ravel(), metrics):
        v = _col(table, m).astype(float)[ok]
        v = v[np.isfinite(v)]
        if v.size:
            ax.hist(v, bins=min(50, max(5, int(np.sqrt(v.size)))), color="C0")
            st = s["metrics"][m]
            for q, ls in (("p50", "-"), ("p95", "--")):
                ax.axvline(st[q], color="k", ls=ls, lw=0.8, label=q)
            ax.legend(fontsize=7)
        missing = s["metrics"][m]["missing"]
        ax.set_title(m + (f" ({v.size} finite, {missing} without a value)" if missing else ""),
                     fontsize=9)
        ax.set_ylabel("samples")
    for ax in axes.ravel()[len(metrics):]:
        ax.set_visible(False)
    fig.suptitle(f"{meta['name']}: {s['ok']} ok of {s['completed']} samples")
    written.append(save_figure(fig, plot_dir / "histograms.png"))

    if params:
        R = np.array([[s["sensitivity"][m][p]["spearman"] for p in params] for m in metrics])
        fig, ax = plt.subplots(figsize=(1.0 + 0.8 * len(params), 1.0 + 0.45 * len(metrics)))
        im = ax.imshow(np.nan_to_num(R), cmap="RdBu_r", vmin=-1, vmax=1, aspect="auto")
        ax.set_xticks(range(len(params)), params, rotation=45, ha="right")
        ax.set_yticks(range(len(metrics)), metrics)
        for i in range(len(metrics)):
            for j in range(len(params)):
                if np.isfinite(R[i, j]):
                    ax.text(j, i, f"{R[i, j]:.2f}", ha="center", va="center", fontsize=7)
        fig.colorbar(im, ax=ax, label="Spearman rank correlation")
        ax.set_title("sensitivity of each metric to each parameter")
        written.append(save_figure(fig, plot_dir / "sensitivity.png"))

    shape = meta.get("grid_shape") or []
    if meta["kind"] == "grid" and len(shape) == 2 and table.num_rows:
        idx = _col(table, "index")
        a_vals = np.full(shape, np.nan)
        b_vals = np.full(shape, np.nan)
        ia, ib = np.unravel_index(idx, shape)
        a_vals[ia, ib] = _col(table, params[0])
        b_vals[ia, ib] = _col(table, params[1])
        units = meta.get("units", {})
        (sa, ua), (sb, ub) = (_display(units.get(p, "")) for p in params)
        for m in metrics:
            Z = np.full(shape, np.nan)
            v = _col(table, m).astype(float)
            Z[ia, ib] = np.where(ok, v, np.nan)
            fig, ax = plt.subplots(figsize=(5.5, 4.2))
            pc = ax.pcolormesh(b_vals * sb, a_vals * sa, Z, shading="nearest", cmap="viridis")
            fig.colorbar(pc, ax=ax, label=m)
            if np.isfinite(Z).sum() > 4 and np.nanmin(Z) < np.nanmax(Z):
                cs = ax.contour(b_vals * sb, a_vals * sa, Z, colors="w", linewidths=0.6)
                ax.clabel(cs, fontsize=7)
            ax.set_xlabel(f"{params[1]} [{ub}]")
            ax.set_ylabel(f"{params[0]} [{ua}]")
            ax.set_title(f"{meta['name']}: {m}")
            written.append(save_figure(fig, plot_dir / f"map_{m}.png"))
    return written
