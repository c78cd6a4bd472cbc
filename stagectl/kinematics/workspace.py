"""Workspace of a constant-Jacobian stage: grid, exact polytope, slices, inscribed shapes.

The workspace of a stage ``p = J l`` with ``lower <= l <= upper`` (the 3RRR workspace paper, eq 1) is
the image of the actuator box under J, a convex polytope (a zonotope).  the 3RRR workspace paper,
section 5 samples it on a grid (every actuator 0-10 µm in 0.5 µm steps) and shows
x-y, x-gamma and y-gamma views and slices at constant rotation.  Here the same
figures are computed exactly:

- the polytope is the convex hull of the images of the box's 2ⁿ vertices, and its
  projection on any two outputs is the 2-D hull of the projected vertices;
- a slice at constant values of the outputs beyond the first two (gamma for the
  3RRR stage) is the image under ``J[:2]`` of the section of the box by the affine
  subspace ``J[2:] l = level``.  Each vertex of that section lies on a k-face of the
  box (k = m - 2: edges for the 3RRR stage), so intersecting every k-face with the
  subspace and taking the convex hull gives the slice polygon exactly.  For a
  two-output stage (the XY flexure stage) the "slice" is the whole workspace;
- the largest axis-aligned square and the largest circle inside a slice are small
  linear programmes (:func:`scipy.optimize.linprog`).

All inputs and results are SI (m, rad); convert at the edges.

Examples
--------
>>> import numpy as np
>>> from stagectl.kinematics import ConstantJacobianStage
>>> st = ConstantJacobianStage(np.eye(2), [0, 0], [20e-6, 10e-6], outputs=["x", "y"])
>>> s = constant_slice(st)
>>> round(s.width * 1e6, 9), round(s.height * 1e6, 9), round(s.area * 1e12, 6)
(20.0, 10.0, 200.0)
>>> round(largest_circle(s)[1] * 1e6, 6)
5.0
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..errors import StagectlInputError
from .constant_jacobian import ConstantJacobianStage, box_vertices

__all__ = ["box_vertices", "actuator_grid", "grid_workspace", "WorkspacePolytope",
           "exact_workspace", "projection_outline", "Slice", "constant_slice",
           "centre_pose", "central_slice", "grid_slice", "max_area_level",
           "largest_square", "largest_circle"]

_TOL = 1e-9


def actuator_grid(stage: ConstantJacobianStage, step) -> np.ndarray:
    """Every combination of actuator elongations on a grid (the 3RRR workspace paper, section 5).

    Parameters
    ----------
    stage : ConstantJacobianStage
    step : float or array_like, shape (n,)
        Grid step of each actuator [m]; the upper limit is always included.

    Returns
    -------
    ndarray, shape (N, n)
        Actuator elongations [m] (21³ = 9261 rows for 0-10 µm in 0.5 µm steps).
    """
    step = np.broadcast_to(np.asarray(step, dtype=float), stage.lower.shape)
    if np.any(~np.isfinite(step)) or np.any(step <= 0):
        raise StagectlInputError("grid step must be > 0")
    axes = []
    for lo, hi, h in zip(stage.lower, stage.upper, step):
        count = int(np.floor((hi - lo) / h + 1e-9)) + 1
        if count > 10_000:
            raise StagectlInputError(f"grid step {h:g} m gives {count} points per actuator (> 10000)")
        ax = lo + h * np.arange(count)
        if hi - ax[-1] > _TOL * (hi - lo):
            ax = np.append(ax, hi)
        axes.append(ax)
    if np.prod([a.size for a in axes], dtype=float) > 5e6:
        raise StagectlInputError("actuator grid would exceed 5 million points; use a larger step")
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in mesh], axis=1)


def grid_workspace(stage: ConstantJacobianStage, step) -> np.ndarray:
    """Poses of :func:`actuator_grid` (the point clouds of the 3RRR workspace paper, Figs 4 and 6) [SI].

    Parameters
    ----------
    stage : ConstantJacobianStage
        The stage (Jacobian and stroke limits, SI).
    step : float or array_like, shape (n,)
        Grid step of each actuator [m] (:func:`actuator_grid`).
    """
    return stage.forward(actuator_grid(stage, step))


@dataclass(frozen=True)
class WorkspacePolytope:
    """The exact workspace: image of the actuator box under J.

    Attributes
    ----------
    points : ndarray, shape (2ⁿ, m)
        Images of the box vertices [SI]; the polytope is their convex hull.
    ranges : ndarray, shape (m, 2)
        Minimum and maximum of each output over the workspace [SI].
    centre : ndarray, shape (m,)
        Centre of symmetry, the image of the box centre [SI].
    outputs : tuple of str
        Output names.
    """

    points: np.ndarray
    ranges: np.ndarray
    centre: np.ndarray
    outputs: tuple


def exact_workspace(stage: ConstantJacobianStage) -> WorkspacePolytope:
    """The workspace polytope of ``stage`` (image of its stroke box under J).

    The range of output i is ``sum_j min/max(J_ij l_j, J_ij u_j)``, reached at a box
    vertex; the centre is ``J (lower + upper) / 2`` (the image of the box is
    centrally symmetric about it).

    Parameters
    ----------
    stage : ConstantJacobianStage
        The stage (Jacobian and stroke limits, SI).
    """
    pts = stage.forward(box_vertices(stage.lower, stage.upper))
    lo = np.minimum(stage.J * stage.lower, stage.J * stage.upper).sum(axis=1)
    hi = np.maximum(stage.J * stage.lower, stage.J * stage.upper).sum(axis=1)
    return WorkspacePolytope(pts, np.stack([lo, hi], axis=1), centre_pose(stage), stage.outputs)


def _hull_2d(pts: np.ndarray):
    """Indices of the CCW convex hull of 2-D points (None if degenerate)."""
    from scipy.spatial import ConvexHull, QhullError

    span = np.ptp(pts, axis=0)
    if len(pts) < 3 or np.any(span <= 0):
        return None
    z = (pts - pts.mean(axis=0)) / span
    try:
        return ConvexHull(z).vertices
    except QhullError:
        return None


def projection_outline(polytope: WorkspacePolytope, i: int, j: int) -> np.ndarray:
    """Outline (CCW vertices) of the workspace projected on outputs ``i`` and ``j`` [SI].

    Exact: the projection of a polytope is the convex hull of its projected vertices
    (the views of the 3RRR workspace paper, Figs 4a-c and 6a-c).

    Parameters
    ----------
    polytope : WorkspacePolytope
        The workspace (:func:`exact_workspace`).
    i, j : int
        Indices of the two outputs of the view.
    """
    pts = polytope.points[:, [i, j]]
    idx = _hull_2d(pts)
    return pts if idx is None else pts[idx]


@dataclass(frozen=True)
class Slice:
    """A section of the workspace at constant values of the outputs beyond x, y.

    Attributes
    ----------
    level : tuple of float
        The fixed outputs (the rotation gamma [rad] for the 3RRR stage; empty for a
        two-output stage).
    vertices : ndarray, shape (K, 2)
        Polygon vertices in the (x, y) plane [m], counter-clockwise; K = 0 when the
        level is outside the workspace, 1-2 when the section is degenerate.
    actuator_vertices : ndarray, shape (K, n)
        Actuator elongations of each vertex [m].
    faces : tuple of tuple of int
        For each vertex, the box face it lies on: per actuator -1 (lower limit),
        +1 (upper limit) or 0 (free).
    outputs : tuple of str
        Names of the two in-plane outputs.
    """

    level: tuple
    vertices: np.ndarray
    actuator_vertices: np.ndarray
    faces: tuple
    outputs: tuple = ("x", "y")

    @property
    def empty(self) -> bool:
        """True when the level lies outside the workspace."""
        return len(self.vertices) == 0

    @property
    def width(self) -> float:
        """Extent along the first output (x) [m]."""
        return float(np.ptp(self.vertices[:, 0])) if len(self.vertices) else 0.0

    @property
    def height(self) -> float:
        """Extent along the second output (y) [m]."""
        return float(np.ptp(self.vertices[:, 1])) if len(self.vertices) else 0.0

    @property
    def area(self) -> float:
        """Polygon area [m²] (shoelace formula)."""
        if len(self.vertices) < 3:
            return 0.0
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    @property
    def centroid(self) -> np.ndarray:
        """Area centroid [m] (vertex mean for degenerate slices)."""
        if len(self.vertices) < 3:
            return self.vertices.mean(axis=0) if len(self.vertices) else np.full(2, np.nan)
        x, y = self.vertices[:, 0], self.vertices[:, 1]
        cross = x * np.roll(y, -1) - np.roll(x, -1) * y
        a = cross.sum() / 2
        return np.array([((x + np.roll(x, -1)) * cross).sum(), ((y + np.roll(y, -1)) * cross).sum()]) / (6 * a)

    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` with unit outward normals: the slice is ``A @ xy <= b`` [m]."""
        if len(self.vertices) < 3:
            raise StagectlInputError(f"slice at level {self.level} has no interior")
        v = self.vertices
        d = np.roll(v, -1, axis=0) - v
        A = np.stack([d[:, 1], -d[:, 0]], axis=1)
        A /= np.linalg.norm(A, axis=1, keepdims=True)
        return A, np.einsum("ij,ij->i", A, v)

    def contains(self, xy) -> np.ndarray:
        """Whether each (x, y) point [m] lies in the slice (tolerance 1e-9 of its size).

        Parameters
        ----------
        xy : array_like, shape (2,) or (N, 2)
            Points in the plane of the slice [m].
        """
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        A, b = self.halfspaces()
        tol = _TOL * max(self.width, self.height)
        return np.all(xy @ A.T <= b + tol, axis=1)


def _level_array(stage: ConstantJacobianStage, level) -> np.ndarray:
    k = stage.n_outputs - 2
    if k < 0:
        raise StagectlInputError(f"{stage.name}: slices need at least two outputs (x, y)")
    g = np.atleast_1d(np.asarray(level if level is not None else [], dtype=float)).reshape(-1)
    if g.size != k:
        raise StagectlInputError(
            f"{stage.name}: a slice fixes {k} output(s) "
            f"({', '.join(stage.outputs[2:]) or 'none'}), got {g.size} value(s)")
    if not np.all(np.isfinite(g)):
        raise StagectlInputError(f"{stage.name}: slice level must be finite")
    return g


def constant_slice(stage: ConstantJacobianStage, level=None) -> Slice:
    """Exact section of the workspace at constant outputs beyond (x, y).

    Implements the slices of the 3RRR workspace paper, Figs 5 and 7 ("workspace area in the x-y
    plane at different angles of rotation") as a plane cut of the actuator box:
    with ``G = J[2:]`` (k rows) the section is ``{l in box : G l = level}``; each of
    its vertices lies on a k-face of the box (k actuators free, the others at a
    limit), where ``G_S l_S = level - G_F l_F`` is solved exactly.  The slice is the
    convex hull of ``J[:2] l`` over those vertices.

    Parameters
    ----------
    stage : ConstantJacobianStage
        Stage with m >= 2 outputs; outputs 0 and 1 are the slice plane.
    level : float or array_like, shape (m - 2,), optional
        Values of outputs 2.. [SI, rad for gamma]; omit for a two-output stage.

    Returns
    -------
    Slice
    """
    g = _level_array(stage, level)
    J, lo, hi = stage.J, stage.lower, stage.upper
    m, n = J.shape
    k = m - 2
    G = J[2:]
    found_l, found_f = [], []
    for free in itertools.combinations(range(n), k):
        free = list(free)
        fixed = [j for j in range(n) if j not in free]
        signs = np.array(list(itertools.product((-1, 1), repeat=len(fixed))), dtype=int).reshape(-1, len(fixed))
        lf = np.where(signs < 0, lo[fixed], hi[fixed])
        l = np.empty((len(signs), n))
        l[:, fixed] = lf
        if k:
            M = G[:, free]
            if np.linalg.cond(M) > 1e12:
                continue
            rhs = g[None, :] - lf @ G[:, fixed].T
            l[:, free] = np.linalg.solve(M, rhs.T).T
            tol = _TOL * (hi[free] - lo[free])
            ok = np.all((l[:, free] >= lo[free] - tol) & (l[:, free] <= hi[free] + tol), axis=1)
            l[:, free] = np.clip(l[:, free], lo[free], hi[free])
        else:
            ok = np.ones(len(signs), bool)
        face = np.zeros((len(signs), n), dtype=int)
        face[:, fixed] = signs
        found_l.append(l[ok])
        found_f.append(face[ok])
    # A box vertex lying exactly on the subspace (a face parallel to it) is caught by the
    # faces through it that cross the subspace; a face inside it adds nothing new.
    L = np.concatenate(found_l) if found_l else np.empty((0, n))
    F = np.concatenate(found_f) if found_f else np.empty((0, n), dtype=int)
    out = tuple(stage.outputs[:2])
    if len(L) == 0:
        return Slice(tuple(g), np.empty((0, 2)), np.empty((0, n)), (), out)
    xy = L @ J[:2].T
    idx = _hull_2d(xy)
    if idx is None:
        # degenerate section: keep the two extreme points along its longest direction
        if len(xy) > 1 and np.ptp(xy, axis=0).max() > 0:
            axis = int(np.argmax(np.ptp(xy, axis=0)))
            idx = np.unique([int(np.argmin(xy[:, axis])), int(np.argmax(xy[:, axis]))])
        else:
            idx = np.array([0])
    return Slice(tuple(g), xy[idx], L[idx], tuple(tuple(int(v) for v in F[i]) for i in idx), out)


def centre_pose(stage: ConstantJacobianStage) -> np.ndarray:
    """Pose at mid-stroke of every actuator, ``J (lower + upper) / 2`` [SI].

    The 3RRR workspace paper, section 5: Δl = (5, 5, 5) µm is "the centre of the workspace".

    Parameters
    ----------
    stage : ConstantJacobianStage
        The stage (Jacobian and stroke limits, SI).
    """
    return stage.forward(0.5 * (stage.lower + stage.upper))


def central_slice(stage: ConstantJacobianStage) -> Slice:
    """The slice through :func:`centre_pose` (the 3RRR workspace paper, Fig 8).

    Parameters
    ----------
    stage : ConstantJacobianStage
        The stage (Jacobian and stroke limits, SI).
    """
    return constant_slice(stage, centre_pose(stage)[2:])


def grid_slice(stage: ConstantJacobianStage, level, step, band) -> np.ndarray:
    """Paper-style approximate slice: grid poses whose fixed outputs lie within ``band``.

    Parameters
    ----------
    stage : ConstantJacobianStage
    level : float or array_like
        Fixed outputs [SI].
    step : float
        Actuator grid step [m].
    band : float or array_like
        Half-width of the accepted band around ``level`` [SI].

    Returns
    -------
    ndarray, shape (N, 2)
        (x, y) of the accepted grid poses [m].  An approximation, for plots and
        cross-checks only; :func:`constant_slice` is exact.
    """
    g = _level_array(stage, level)
    p = grid_workspace(stage, step)
    keep = np.all(np.abs(p[:, 2:] - g) <= np.asarray(band, dtype=float), axis=1)
    return p[keep, :2]


def max_area_level(stage: ConstantJacobianStage) -> tuple[float, float]:
    """Rotation of the largest slice and its area, for a three-output stage.

    The 3RRR workspace paper, section 5 reads the largest constant-rotation area off three slices;
    here a bounded scalar search (Brent) over the rotation range finds it.  The
    square root of the section area of a convex body is concave along parallel
    sections (Brunn-Minkowski), so the search is unimodal.

    Parameters
    ----------
    stage : ConstantJacobianStage
        The stage (Jacobian and stroke limits, SI).

    Returns
    -------
    level : float
        Rotation of the largest slice [rad].
    area : float
        Its area [m²].
    """
    from scipy.optimize import minimize_scalar

    if stage.n_outputs != 3:
        raise StagectlInputError(f"{stage.name}: max_area_level needs exactly three outputs")
    lo, hi = exact_workspace(stage).ranges[2]
    span = hi - lo
    res = minimize_scalar(lambda t: -constant_slice(stage, lo + t * span).area,
                          bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-7})
    level = lo + float(res.x) * span
    return level, constant_slice(stage, level).area


def _scaled_halfspaces(sl: Slice):
    A, b = sl.halfspaces()
    c0 = sl.centroid
    size = max(sl.width, sl.height)
    return A, (b - A @ c0) / size, c0, size


def largest_circle(sl: Slice) -> tuple[np.ndarray, float]:
    """Largest circle inside a slice (Chebyshev centre, a linear programme).

    ``max r`` subject to ``a_i · c + r <= b_i`` for every edge (unit normals a_i).

    Parameters
    ----------
    sl : Slice
        A slice of the workspace (:func:`constant_slice`).

    Returns
    -------
    centre : ndarray, shape (2,)
        Circle centre [m].
    radius : float
        Radius [m] (0 for a slice without interior).
    """
    from scipy.optimize import linprog

    if len(sl.vertices) < 3:
        return (sl.centroid, 0.0)
    A, b, c0, size = _scaled_halfspaces(sl)
    A_ub = np.hstack([A, np.ones((len(A), 1))])
    res = linprog([0, 0, -1], A_ub=A_ub, b_ub=b, bounds=[(None, None)] * 2 + [(0, None)],
                  method="highs")
    if not res.success:  # pragma: no cover - the centroid is always feasible
        raise RuntimeError(f"largest_circle: linprog failed: {res.message}")
    return c0 + res.x[:2] * size, float(res.x[2] * size)


def largest_square(sl: Slice, angle: float = 0.0) -> tuple[np.ndarray, float]:
    """Largest square (sides at ``angle`` [rad] to the x axis) inside a slice (LP).

    ``max h`` subject to ``a_i · (c + h d_k) <= b_i`` for the four corner
    directions ``d_k = R(angle) (±1, ±1)`` and every edge: with a convex polygon,
    the square is inside when its corners are.

    Parameters
    ----------
    sl : Slice
        A slice of the workspace (:func:`constant_slice`).
    angle : float
        Orientation of the square's sides to the x axis [rad].

    Returns
    -------
    centre : ndarray, shape (2,)
        Square centre [m].
    side : float
        Side length [m] (0 for a slice without interior).
    """
    from scipy.optimize import linprog

    if len(sl.vertices) < 3:
        return (sl.centroid, 0.0)
    A, b, c0, size = _scaled_halfspaces(sl)
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s], [s, c]])
    corners = np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float) @ R.T
    rows = [np.hstack([A, (A @ d)[:, None]]) for d in corners]
    res = linprog([0, 0, -1], A_ub=np.vstack(rows), b_ub=np.tile(b, 4),
                  bounds=[(None, None)] * 2 + [(0, None)], method="highs")
    if not res.success:  # pragma: no cover
        raise RuntimeError(f"largest_square: linprog failed: {res.message}")
    return c0 + res.x[:2] * size, float(2 * res.x[2] * size)
