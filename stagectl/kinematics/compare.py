"""Two Jacobians of one stage compared: slice ratios, relative rotation, stroke loss.

The 3RRR workspace paper, section 5 ("Comparison of results") overlays the central slices of the
theoretical and experimental workspaces (Fig 8): the experimental one is 46 % as
high and 40 % as wide, "a similar shape though rotated", and the difference is put
down partly to the PZT preload block, which gave way by just over 3 µm for 10 µm
of PZT extension.  This module measures those figures for any two constant
Jacobians of one stage:

- width, height and area ratios of the central slices (other / reference);
- the rotation and scale of the similarity transform that best maps the
  reference slice onto the other (least squares over the vertices that lie on the
  same box faces; Umeyama 1991);
- the uniform actuator-stroke loss that would explain the area (or width, height)
  difference: a stage whose actuators deliver a fraction ``s`` of their stroke has
  Jacobian ``s J`` and every slice through its centre scales by ``s``, so the area
  ratio is ``s²``.

Examples
--------
>>> import numpy as np
>>> from stagectl.kinematics import ConstantJacobianStage
>>> ref = ConstantJacobianStage(np.eye(2), [0, 0], [10e-6, 10e-6], outputs=["x", "y"])
>>> c = compare_jacobians(ref, with_stroke_loss(ref, 0.3))
>>> round(c.area_ratio, 6), round(c.stroke_loss, 6)
(0.49, 0.3)
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..errors import StagectlInputError
from .constant_jacobian import ConstantJacobianStage
from .workspace import Slice, central_slice, exact_workspace

__all__ = ["JacobianComparison", "compare_jacobians", "slice_rotation",
           "with_stroke_loss", "without_stroke_loss"]


@dataclass(frozen=True)
class JacobianComparison:
    """How the workspace of ``other`` compares with that of ``reference``.

    Attributes
    ----------
    reference, other : str
        Stage names.
    width_ratio, height_ratio, area_ratio : float
        Central-slice width (x extent), height (y extent) and area, other / reference [1].
    rotation : float
        Rotation of the other central slice relative to the reference [rad]
        (counter-clockwise positive), from the best similarity fit.
    scale : float
        Scale of that similarity fit [1].
    fit_rms : float
        RMS vertex misfit of the similarity fit, relative to the other slice's size
        (0 when the shapes differ only by rotation and scale) [1].
    matched_vertices : int
        Vertices used by the fit (those on the same box face in both slices).
    range_ratios : tuple of float
        Extent of each output over the whole workspace, other / reference [1].
    stroke_factor_area, stroke_factor_width, stroke_factor_height : float
        Uniform fraction of the actuator strokes that, applied to the reference,
        reproduces the other's central-slice area (``sqrt(area_ratio)``), width or
        height [1].
    stroke_loss : float
        ``1 - stroke_factor_area``: the share of each actuator's stroke lost (e.g. to
        a yielding preload block) that would explain the area difference [1].
    """

    reference: str
    other: str
    width_ratio: float
    height_ratio: float
    area_ratio: float
    rotation: float
    scale: float
    fit_rms: float
    matched_vertices: int
    range_ratios: tuple
    stroke_factor_area: float
    stroke_factor_width: float
    stroke_factor_height: float
    stroke_loss: float

    def as_dict(self) -> dict:
        """Plain dict (for JSON)."""
        return asdict(self)


def slice_rotation(reference: Slice, other: Slice) -> tuple[float, float, float, int]:
    """Rotation and scale mapping ``reference`` onto ``other`` (least-squares similarity).

    Vertices are paired by the box face they lie on (a slice vertex is where the
    cutting plane crosses a given box edge, so the same edge gives corresponding
    vertices in both slices); the fit is Umeyama's (1991) closed form:
    ``min_{s, R, t} sum |y_k - (s R x_k + t)|²``.

    Parameters
    ----------
    reference, other : Slice
        The two slices (vertices [m], box faces).

    Returns
    -------
    rotation : float
        [rad], counter-clockwise positive; NaN with fewer than 3 pairs.
    scale : float
    rms : float
        RMS residual relative to the other slice's size.
    pairs : int
        Number of paired vertices.
    """
    index = {f: i for i, f in enumerate(other.faces)}
    pairs = [(i, index[f]) for i, f in enumerate(reference.faces) if f in index]
    if len(pairs) < 3:
        return float("nan"), float("nan"), float("nan"), len(pairs)
    X = reference.vertices[[i for i, _ in pairs]]
    Y = other.vertices[[j for _, j in pairs]]
    Xc, Yc = X - X.mean(axis=0), Y - Y.mean(axis=0)
    U, S, Vt = np.linalg.svd(Yc.T @ Xc)
    D = np.diag([1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    scale = float(np.trace(np.diag(S) @ D) / np.sum(Xc ** 2))
    resid = Yc - scale * Xc @ R.T
    size = max(other.width, other.height)
    rms = float(np.sqrt(np.mean(np.sum(resid ** 2, axis=1))) / size)
    return float(np.arctan2(R[1, 0], R[0, 0])), scale, rms, len(pairs)


def compare_jacobians(reference: ConstantJacobianStage,
                      other: ConstantJacobianStage) -> JacobianComparison:
    """Compare the central slices and workspaces of two Jacobians of one stage.

    Implements the comparison of the 3RRR workspace paper, section 5 and Fig 8.

    Parameters
    ----------
    reference, other : ConstantJacobianStage
        Same numbers of outputs and actuators (e.g. the theoretical and the
        experimental Jacobian of the 3RRR stage).

    Returns
    -------
    JacobianComparison
    """
    if reference.J.shape != other.J.shape:
        raise StagectlInputError(
            f"cannot compare Jacobians of shapes {reference.J.shape} and {other.J.shape}")
    a, b = central_slice(reference), central_slice(other)
    if a.area <= 0 or a.width <= 0 or a.height <= 0:
        raise StagectlInputError(f"{reference.name}: central slice has no interior")
    rot, scale, rms, n = slice_rotation(a, b)
    ra, rb = exact_workspace(reference).ranges, exact_workspace(other).ranges
    range_ratios = tuple(float(v) for v in np.ptp(rb, axis=1) / np.ptp(ra, axis=1))
    area_ratio = b.area / a.area
    return JacobianComparison(
        reference=reference.name, other=other.name,
        width_ratio=b.width / a.width, height_ratio=b.height / a.height, area_ratio=area_ratio,
        rotation=rot, scale=scale, fit_rms=rms, matched_vertices=n, range_ratios=range_ratios,
        stroke_factor_area=float(np.sqrt(area_ratio)),
        stroke_factor_width=b.width / a.width, stroke_factor_height=b.height / a.height,
        stroke_loss=float(1.0 - np.sqrt(area_ratio)))


def with_stroke_loss(stage: ConstantJacobianStage, loss: float) -> ConstantJacobianStage:
    """The stage when each actuator loses a fraction ``loss`` of its elongation.

    A preload block that gives way by ``loss · Δl`` while the PZT extends by ``Δl``
    (the 3RRR workspace paper, section 5: just over 3 µm per 10 µm, ``loss ≈ 0.3``) leaves the
    mechanism ``(1 - loss) Δl``: the effective Jacobian is ``(1 - loss) J``.

    Parameters
    ----------
    stage : ConstantJacobianStage
        The stage (Jacobian and stroke limits, SI).
    loss : float
        Fraction of each actuator's elongation lost, in [0, 1) [1].
    """
    if not 0 <= loss < 1:
        raise StagectlInputError(f"stroke loss must lie in [0, 1), got {loss}")
    return stage.with_jacobian((1.0 - loss) * stage.J, name=f"{stage.name} (loss {loss:.0%})")


def without_stroke_loss(stage: ConstantJacobianStage, loss: float) -> ConstantJacobianStage:
    """The stage as it would be without a measured stroke loss: Jacobian ``J / (1 - loss)``.

    The 3RRR workspace paper, section 5: were the preload block "fixed solidly the experimental
    workspace would be over 30 % larger".

    Parameters
    ----------
    stage : ConstantJacobianStage
        The stage (Jacobian and stroke limits, SI).
    loss : float
        Measured fraction of each actuator's elongation lost, in [0, 1) [1].
    """
    if not 0 <= loss < 1:
        raise StagectlInputError(f"stroke loss must lie in [0, 1), got {loss}")
    return stage.with_jacobian(stage.J / (1.0 - loss), name=f"{stage.name} (loss {loss:.0%} removed)")
