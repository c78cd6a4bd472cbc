"""Tracking and contouring errors (Wang et al. 2014, section 4, Figs 15-19).

- :func:`tracking_errors`: per-axis following error ``e = measured - reference``,
  its largest magnitude and RMS (the paper's "dynamic position tracking errors are
  within +-2.5 um").
- :func:`contour_error`: distance of each measured point to the reference *path*
  (a polyline through the reference samples), independent of timing.
- :func:`circle_contour_error`: the same for a circle, in closed form
  ``| |p - c| - r |``; a cross-check of :func:`contour_error`.

Examples
--------
>>> import numpy as np
>>> th = np.linspace(0, 2 * np.pi, 2001)
>>> ref = np.vstack([np.cos(th), np.sin(th)]) * 8e-3
>>> meas = ref * (1 + 1e-4)                    # 0.8 um outside the circle
>>> round(float(contour_error(ref, meas).max() * 1e6), 3)
0.8
>>> round(float(circle_contour_error((0, 0), 8e-3, meas).max() * 1e6), 3)
0.8
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ..errors import StagectlInputError

__all__ = ["AxisTracking", "TrackingMetrics", "tracking_errors", "contour_error",
           "circle_contour_error"]


@dataclass(frozen=True)
class AxisTracking:
    """Following error of one axis [m].

    Attributes
    ----------
    max_abs : float
        Largest ``|e|`` [m].
    rms : float
        RMS of ``e`` [m].
    max_pos, max_neg : float
        Largest and smallest (most negative) ``e`` [m].
    """

    max_abs: float
    rms: float
    max_pos: float
    max_neg: float


@dataclass(frozen=True)
class TrackingMetrics:
    """Per-axis following errors and, for two axes, the contouring error [m].

    Attributes
    ----------
    axes : dict of str to AxisTracking
        Following error statistics per axis.
    max_contour_error : float
        Largest distance of the measured path to the reference path (``nan`` with
        one axis) [m].
    rms_contour_error : float
        RMS of that distance [m].
    errors : dict of str to ndarray
        The error signals: per axis ``e``, and ``"contour"`` with two axes [m].
    """

    axes: dict[str, AxisTracking]
    max_contour_error: float = float("nan")
    rms_contour_error: float = float("nan")
    errors: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        """Flat JSON-ready dict: ``max_error_x_m``, ``rms_error_x_m``, ..., ``max_contour_error_m``."""
        out = {}
        for ax, m in self.axes.items():
            out[f"max_error_{ax}_m"] = m.max_abs
            out[f"rms_error_{ax}_m"] = m.rms
        out["max_contour_error_m"] = self.max_contour_error
        out["rms_contour_error_m"] = self.rms_contour_error
        return out

    def __repr__(self) -> str:
        from .._repr import format_quantity as q

        parts = [f"{ax}: max {q(m.max_abs, 'm')}, rms {q(m.rms, 'm')}" for ax, m in self.axes.items()]
        if np.isfinite(self.max_contour_error):
            parts.append(f"contour: max {q(self.max_contour_error, 'm')}, "
                         f"rms {q(self.rms_contour_error, 'm')}")
        return "TrackingMetrics(" + "; ".join(parts) + ")"

    def _repr_html_(self) -> str:
        from .._repr import format_quantity as q, html_table

        rows = [(f"following error {ax}", q(m.max_abs, "m"), q(m.rms, "m"))
                for ax, m in self.axes.items()]
        if np.isfinite(self.max_contour_error):
            rows.append(("contour error", q(self.max_contour_error, "m"),
                         q(self.rms_contour_error, "m")))
        return html_table(rows, header=("", "max |e|", "rms"), caption="TrackingMetrics")


def _as_2d(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2:
        raise StagectlInputError(f"{name} must be (n_axes, N), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise StagectlInputError(f"{name} holds NaN or inf")
    return a


def tracking_errors(reference, measured, *, axes: Sequence[str] = ("x", "y"),
                    skip: int = 0, contour: bool = True) -> TrackingMetrics:
    """Following errors of a measured motion against its reference.

    Parameters
    ----------
    reference, measured : array_like, shape (n_axes, N)
        Reference and measured positions at the same instants [m].
    axes : sequence of str
        Names of the rows (the first ``n_axes`` names are used).
    skip : int
        Samples to leave out at the start (a start-up transient).
    contour : bool
        Also compute the contouring error when there are two axes.

    Returns
    -------
    TrackingMetrics
    """
    ref = _as_2d("reference", reference)
    meas = _as_2d("measured", measured)
    if ref.shape != meas.shape:
        raise StagectlInputError(f"reference {ref.shape} and measured {meas.shape} differ in shape")
    if len(axes) < ref.shape[0]:
        raise StagectlInputError(f"{ref.shape[0]} axes of data but only names {list(axes)}")
    if not 0 <= skip < ref.shape[1]:
        raise StagectlInputError(f"skip = {skip} leaves no samples")
    ref, meas = ref[:, skip:], meas[:, skip:]
    err = meas - ref
    per_axis, errors = {}, {}
    for i in range(ref.shape[0]):
        e = err[i]
        per_axis[axes[i]] = AxisTracking(max_abs=float(np.max(np.abs(e))),
                                         rms=float(np.sqrt(np.mean(e ** 2))),
                                         max_pos=float(np.max(e)), max_neg=float(np.min(e)))
        errors[axes[i]] = e
    cmax = crms = float("nan")
    if contour and ref.shape[0] == 2:
        d = contour_error(ref, meas)
        cmax, crms = float(np.max(d)), float(np.sqrt(np.mean(d ** 2)))
        errors["contour"] = d
    return TrackingMetrics(per_axis, cmax, crms, errors)


def _point_segment_distance(p, a, b):
    ab = b - a
    L2 = np.einsum("ij,ij->i", ab, ab)
    s = np.where(L2 > 0, np.einsum("ij,ij->i", p - a, ab) / np.where(L2 > 0, L2, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    q = a + s[:, None] * ab
    return np.hypot(*(p - q).T)


def contour_error(path, points, *, k: int = 8) -> np.ndarray:
    """Distance of each point to the polyline ``path`` [m].

    Parameters
    ----------
    path : array_like, shape (2, M)
        Reference path vertices [m], in order (M >= 2).
    points : array_like, shape (2, N)
        Measured points [m].
    k : int
        The ``k`` nearest path vertices of each point (scipy ``cKDTree``) and the
        segments on either side of them are searched.  Exact when the path is
        sampled finely compared with its curvature and the errors, as for a
        reference sampled at the servo rate.

    Returns
    -------
    ndarray, shape (N,)
    """
    from scipy.spatial import cKDTree

    path = _as_2d("path", path)
    pts = _as_2d("points", points)
    if path.shape[0] != 2 or pts.shape[0] != 2:
        raise StagectlInputError("contour_error needs two-axis (x, y) data")
    # drop repeated vertices (a path at rest)
    keep = np.ones(path.shape[1], dtype=bool)
    keep[1:] = np.any(np.diff(path, axis=1) != 0, axis=0)
    V = path[:, keep].T
    P = pts.T
    if len(V) < 2:
        return np.hypot(*(P - V[0]).T)
    k = min(k, len(V))
    _, idx = cKDTree(V).query(P, k=k)
    idx = np.atleast_2d(idx.T).T if k > 1 else idx[:, None]
    best = np.full(len(P), np.inf)
    for j in range(idx.shape[1]):
        for off in (-1, 0):
            s0 = np.clip(idx[:, j] + off, 0, len(V) - 2)
            best = np.minimum(best, _point_segment_distance(P, V[s0], V[s0 + 1]))
    return best


def circle_contour_error(centre, radius: float, points) -> np.ndarray:
    """Distance of each point to the circle of ``centre`` [m] and ``radius`` [m]:
    ``| |p - c| - r |``.

    Parameters
    ----------
    centre : (float, float)
        Circle centre [m].
    radius : float
        Circle radius [m].
    points : array_like, shape (2, N)
        Measured points [m].
    """
    pts = _as_2d("points", points)
    if pts.shape[0] != 2:
        raise StagectlInputError("circle_contour_error needs two-axis (x, y) data")
    return np.abs(np.hypot(pts[0] - centre[0], pts[1] - centre[1]) - radius)
