"""Constant-Jacobian stage: forward/inverse kinematics, stroke limits, reachability.

A compliant stage whose actuator strokes are small against its link lengths is
configuration-invariant: its output displacements are a constant linear map of the
actuator elongations (the 3RRR workspace paper, eq 1),

.. math::

    \\Delta p = J \\, \\Delta l, \\qquad l_{\\min} \\le \\Delta l \\le l_{\\max},

with :math:`\\Delta p` the ``m`` output coordinates (the 3RRR stage: x, y in m and
gamma in rad; the 4-PP XY flexure stage: x, y with J close to the identity) and
:math:`\\Delta l` the ``n`` actuator elongations [m].  Everything here is SI; J's rows
are in (output SI unit) per metre of actuator elongation.

Examples
--------
An XY flexure stage with J = I and 20 µm strokes:

>>> import numpy as np
>>> st = ConstantJacobianStage(np.eye(2), [0, 0], [20e-6, 20e-6], outputs=["x", "y"])
>>> st.forward([5e-6, 10e-6]).tolist()
[5e-06, 1e-05]
>>> bool(st.reachable([5e-6, 21e-6]))
False
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import StagectlInputError

__all__ = ["ConstantJacobianStage", "InverseSolution", "ILL_CONDITIONED", "box_vertices"]

#: Condition number above which :meth:`ConstantJacobianStage.inverse` switches from
#: an exact solve to a least-squares (SVD) solution even for a square J.
ILL_CONDITIONED = 1e8

# Relative tolerance of the reachability tests (fraction of each actuator stroke,
# or of each output's workspace extent).
_REL_TOL = 1e-9


def box_vertices(lower, upper) -> np.ndarray:
    """The 2ⁿ vertices of the box ``lower <= l <= upper``, shape (2ⁿ, n).

    Parameters
    ----------
    lower, upper : array_like, shape (n,)
        Box limits [m].
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    bits = np.array(list(itertools.product((0, 1), repeat=lower.size)), dtype=float)
    return lower + bits * (upper - lower)


@dataclass(frozen=True)
class InverseSolution:
    """Result of :meth:`ConstantJacobianStage.inverse`.

    Attributes
    ----------
    actuators : ndarray, shape (n,) or (N, n)
        Actuator elongations [m]: exact for a square well-conditioned J, else the
        minimum-norm least-squares solution.
    residual : ndarray, shape (m,) or (N, m)
        ``J @ actuators - pose`` per output [output SI unit]; zero when the pose is
        in the range of J.
    condition_number : float
        2-norm condition number of J (largest / smallest singular value) [1].
    method : str
        ``"solve"`` (square, well-conditioned) or ``"lstsq"``.
    within_limits : ndarray of bool, shape () or (N,)
        Whether the actuator elongations respect the stroke limits.
    """

    actuators: np.ndarray
    residual: np.ndarray
    condition_number: float
    method: str
    within_limits: np.ndarray


class ConstantJacobianStage:
    """A stage whose outputs are a constant linear map of its actuator elongations.

    Implements the 3RRR workspace paper, eq (1): ``pose = J @ l`` with ``lower <= l <= upper``.

    Parameters
    ----------
    J : array_like, shape (m, n)
        Constant Jacobian, SI: output unit per metre of actuator elongation
        (1 for x, y [m/m]; rad/m for a rotation).
    lower, upper : array_like, shape (n,)
        Actuator stroke limits [m], ``lower < upper``.
    outputs : sequence of str, optional
        Names of the m outputs (default ``q0, q1, ...``).
    output_units : sequence of str, optional
        SI unit of each output (default ``"m"``).
    inputs : sequence of str, optional
        Names of the n actuators (default ``l1, l2, ...``).
    name : str
        Label used in reports and plots.

    Raises
    ------
    StagectlInputError
        J is not a finite 2-D matrix, its shape does not match the limits or names,
        it is singular (rank < min(m, n)), or a lower limit is not below its upper.
    """

    def __init__(self, J, lower, upper, *, outputs: Sequence[str] | None = None,
                 output_units: Sequence[str] | None = None,
                 inputs: Sequence[str] | None = None, name: str = "stage"):
        try:
            J = np.array(J, dtype=float)
        except (TypeError, ValueError):
            raise StagectlInputError(f"{name}: Jacobian is not a numeric matrix") from None
        if J.ndim != 2 or J.shape[0] < 1 or J.shape[1] < 1:
            raise StagectlInputError(
                f"{name}: Jacobian must be a 2-D matrix (outputs x actuators), got shape {J.shape}")
        if not np.all(np.isfinite(J)):
            raise StagectlInputError(f"{name}: Jacobian has non-finite entries")
        m, n = J.shape
        lower = np.array(lower, dtype=float).reshape(-1)
        upper = np.array(upper, dtype=float).reshape(-1)
        if lower.shape != (n,) or upper.shape != (n,):
            raise StagectlInputError(
                f"{name}: Jacobian has {n} columns (actuators) but the stroke limits have "
                f"{lower.size} lower and {upper.size} upper values")
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper))):
            raise StagectlInputError(f"{name}: stroke limits must be finite")
        if np.any(lower >= upper):
            bad = int(np.argmax(lower >= upper))
            raise StagectlInputError(
                f"{name}: actuator {bad + 1} lower stroke limit {lower[bad]:g} m is not below "
                f"its upper limit {upper[bad]:g} m")
        s = np.linalg.svd(J, compute_uv=False)
        rank = int(np.sum(s > s[0] * max(m, n) * np.finfo(float).eps)) if s[0] > 0 else 0
        if rank < min(m, n):
            raise StagectlInputError(
                f"{name}: Jacobian {m}x{n} is singular (rank {rank} < {min(m, n)}; singular "
                f"values {', '.join(f'{v:.3g}' for v in s)}): some outputs cannot be "
                "commanded independently")
        self.outputs = tuple(outputs) if outputs is not None else tuple(f"q{i}" for i in range(m))
        self.output_units = (tuple(output_units) if output_units is not None
                             else ("m",) * m)
        self.inputs = tuple(inputs) if inputs is not None else tuple(f"l{i + 1}" for i in range(n))
        for what, names, size in (("outputs", self.outputs, m), ("output_units", self.output_units, m),
                                  ("inputs", self.inputs, n)):
            if len(names) != size:
                raise StagectlInputError(
                    f"{name}: Jacobian is {m}x{n} but {len(names)} {what} were given (need {size})")
        J.setflags(write=False)
        lower.setflags(write=False)
        upper.setflags(write=False)
        self.J = J
        self.lower = lower
        self.upper = upper
        self.name = name
        self.rank = rank
        self.singular_values = s
        self.condition_number = float(s[0] / s[-1])
        self._hull = None

    # ------------------------------------------------------------------ basics
    @property
    def n_outputs(self) -> int:
        """Number of output coordinates m."""
        return self.J.shape[0]

    @property
    def n_actuators(self) -> int:
        """Number of actuators n."""
        return self.J.shape[1]

    @property
    def stroke(self) -> np.ndarray:
        """Actuator strokes ``upper - lower`` [m]."""
        return self.upper - self.lower

    def __repr__(self) -> str:
        return (f"ConstantJacobianStage(name={self.name!r}, {self.n_outputs}x{self.n_actuators}, "
                f"outputs={list(self.outputs)}, cond={self.condition_number:.3g})")

    def with_jacobian(self, J, *, name: str | None = None) -> "ConstantJacobianStage":
        """The same stage (limits, names) with another Jacobian ``J``.

        Parameters
        ----------
        J : array_like, shape (m, n)
            The new Jacobian [output SI unit per m].
        name : str, optional
            Label of the new stage (default: this stage's).
        """
        return ConstantJacobianStage(J, self.lower, self.upper, outputs=self.outputs,
                                     output_units=self.output_units, inputs=self.inputs,
                                     name=name or self.name)

    def with_strokes(self, lower, upper, *, name: str | None = None) -> "ConstantJacobianStage":
        """The same stage with other stroke limits [m].

        Parameters
        ----------
        lower, upper : array_like, shape (n,)
            New actuator stroke limits [m].
        name : str, optional
            Label of the new stage (default: this stage's).
        """
        return ConstantJacobianStage(self.J, lower, upper, outputs=self.outputs,
                                     output_units=self.output_units, inputs=self.inputs,
                                     name=name or self.name)

    def _as_points(self, a, size: int, what: str) -> tuple[np.ndarray, bool]:
        arr = np.asarray(a, dtype=float)
        single = arr.ndim == 1
        arr = np.atleast_2d(arr)
        if arr.ndim != 2 or arr.shape[1] != size:
            raise StagectlInputError(
                f"{self.name}: {what} must have {size} components (shape ({size},) or (N, {size})), "
                f"got shape {np.shape(a)}")
        if not np.all(np.isfinite(arr)):
            raise StagectlInputError(f"{self.name}: {what} has non-finite values")
        return arr, single

    # -------------------------------------------------------------- kinematics
    def forward(self, actuators) -> np.ndarray:
        """Output pose of actuator elongations (the 3RRR workspace paper, eq 1: ``p = J l``).

        Parameters
        ----------
        actuators : array_like, shape (n,) or (N, n)
            Actuator elongations [m].

        Returns
        -------
        ndarray, shape (m,) or (N, m)
            Output pose [SI: m, rad].
        """
        l, single = self._as_points(actuators, self.n_actuators, "actuator elongations")
        p = l @ self.J.T
        return p[0] if single else p

    def inverse(self, poses) -> InverseSolution:
        """Actuator elongations giving ``poses`` (inverse of the 3RRR workspace paper, eq 1).

        A square J whose condition number is below :data:`ILL_CONDITIONED` is solved
        exactly (``l = J⁻¹ p``); a non-square or ill-conditioned J gets the
        minimum-norm least-squares solution ``l = (W J)⁺ W p`` (SVD) and its residual,
        with ``W = diag(1 / extent_i)`` weighting each output by its workspace extent
        (so that metres and radians are comparable).
        The stroke limits are checked, not imposed: for a redundant stage (m < n)
        the minimum-norm solution may leave them while another solution does not;
        :meth:`reachable` answers that question exactly.

        Parameters
        ----------
        poses : array_like, shape (m,) or (N, m)
            Output poses [SI].

        Returns
        -------
        InverseSolution
        """
        p, single = self._as_points(poses, self.n_outputs, "pose")
        m, n = self.J.shape
        if m == n and self.condition_number < ILL_CONDITIONED:
            l = np.linalg.solve(self.J, p.T).T
            method = "solve"
        else:
            # rows weighted by 1 / output extent: the fit does not depend on the output
            # units (m vs rad); the minimum-norm solution of a consistent system is unchanged
            w = 1.0 / np.where(self.output_extent() > 0, self.output_extent(), 1.0)
            l = np.linalg.lstsq(self.J * w[:, None], (p * w).T, rcond=None)[0].T
            method = "lstsq"
        residual = l @ self.J.T - p
        ok = self.within_limits(l)
        if single:
            return InverseSolution(l[0], residual[0], self.condition_number, method, ok[0])
        return InverseSolution(l, residual, self.condition_number, method, ok)

    def within_limits(self, actuators) -> np.ndarray:
        """Whether each actuator vector respects the stroke limits (tolerance 1e-9 of the stroke).

        Parameters
        ----------
        actuators : array_like, shape (n,) or (N, n)
            Actuator elongations [m].
        """
        l, single = self._as_points(actuators, self.n_actuators, "actuator elongations")
        tol = _REL_TOL * self.stroke
        ok = np.all((l >= self.lower - tol) & (l <= self.upper + tol), axis=1)
        return ok[0] if single else ok

    # ------------------------------------------------------------ reachability
    def output_extent(self) -> np.ndarray:
        """Span of each output over the stroke box, ``sum_j |J_ij| (u_j - l_j)`` [SI]."""
        return np.abs(self.J) @ self.stroke

    def reachable(self, poses) -> np.ndarray:
        """Whether each pose lies in the workspace (the image of the stroke box under J).

        Exact tests, by the rank of J:

        - rank n (injective J, m >= n): the unique ``l = J⁺ p`` must reproduce the
          pose (residual below 1e-9 of each output's extent) and respect the limits;
        - rank m < n (redundant actuators): the pose must satisfy every facet
          inequality of the workspace polytope (convex hull of the images of the box
          vertices), with a tolerance of 1e-9 of the extents.

        Parameters
        ----------
        poses : array_like, shape (m,) or (N, m)
            Output poses [SI].

        Returns
        -------
        bool or ndarray of bool, shape (N,)
        """
        p, single = self._as_points(poses, self.n_outputs, "pose")
        extent = self.output_extent()
        if self.rank == self.n_actuators:
            sol = self.inverse(p)
            ok = sol.within_limits & np.all(np.abs(sol.residual) <= _REL_TOL * extent + 1e-300,
                                            axis=1)
        else:
            A, b, centre, scale = self._facets()
            z = (p - centre) / scale
            ok = np.all(z @ A.T <= b + 1e-9, axis=1)
        return ok[0] if single else ok

    def _facets(self):
        """Facet inequalities ``A z <= b`` of the workspace in scaled coordinates."""
        if self._hull is None:
            from scipy.spatial import ConvexHull

            pts = box_vertices(self.lower, self.upper) @ self.J.T
            centre = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
            scale = np.where(self.output_extent() > 0, self.output_extent(), 1.0)
            z = (pts - centre) / scale
            if self.n_outputs == 1:
                A = np.array([[1.0], [-1.0]])
                b = np.array([z.max(), -z.min()])
            else:
                hull = ConvexHull(z)
                A = hull.equations[:, :-1]
                b = -hull.equations[:, -1]
            self._hull = (A, b, centre, scale)
        return self._hull
