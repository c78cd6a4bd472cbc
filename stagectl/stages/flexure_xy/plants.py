"""The compliant 4-PP XY flexure stage as a python-control system (Huang 2011, ch. 3-4).

The mechanics come from :mod:`stagectl.mechanics`: the input stiffness ``K`` and the
Jacobian ``J`` from the compliance-matrix model (eqs 3-44, 3-54), the equivalent mass
``M`` from the Lagrange model (eq 4-12).  The generalised coordinates are the
input-point displacements ``q = [d_ix, d_iy]``; the platform moves ``J q``.

PZT drive (default): each PZT is a displacement source ``d`` (its free, unloaded
stroke) behind its own stiffness ``k_p`` in series with the stage, so the force on
the input point is ``k_p (d - q)`` and

.. math:: M \\ddot q + C \\dot q + (K + k_p I) q = k_p d, \\qquad y = J q

with static gain ``J k_p / (k_p + K)``.  Force drive (``drive="force"``): inputs are
the forces ``f`` at the input points, ``M q'' + C q' + K q = f``.  The damping
``C = 2 zeta M omega`` uses an assumed modal damping ratio ``zeta`` (model file
``dynamics.damping_ratio``, 2 %, not identified by the thesis) on the driven
system's modes (PZT-loaded for the PZT drive).  The PZT's own mass is neglected
(not given in Table 8.2).
"""

from __future__ import annotations

import math

import control as ct
import numpy as np

from ...errors import StagectlInputError
from .dynamics import lagrange_model
from .mechanisms import stage_compliance
from .params import FlexureStageParams, load_flexure

__all__ = ["flexure_xy_stage", "flexure_stage_matrices"]


def flexure_stage_matrices(p: FlexureStageParams | None = None, *, formula: str = "yong2008"):
    """``(M, K, J)`` of the stage: mass [kg], input stiffness [N/m], Jacobian [1] (2x2)."""
    p = p if p is not None else load_flexure()[0]
    lm = lagrange_model(p, formula=formula)
    J = stage_compliance(p, formula=formula).jacobian
    return lm.M, lm.K, J


def flexure_xy_stage(p: FlexureStageParams | None = None, *, damping_ratio: float | None = None,
                     drive: str = "pzt", formula: str = "yong2008") -> ct.StateSpace:
    """Continuous-time model of the XY flexure stage with named signals.

    Parameters
    ----------
    p : FlexureStageParams, optional
        Stage parameters; the bundled ``models/flexure_xy.toml`` by default.
    damping_ratio : float, optional
        Modal damping ratio [1]; the model file's (assumed) value by default.
    drive : {"pzt", "force"}
        ``"pzt"``: inputs ``d_x, d_y`` = PZT free displacements [m] acting through
        the PZT stiffness; ``"force"``: inputs ``f_x, f_y`` = forces at the input
        points [N].
    formula : str
        Hinge formula set of the compliance model (:mod:`stagectl.mechanics.hinges`).

    Returns
    -------
    control.StateSpace
        States ``d_ix, d_iy`` (input-point displacements [m]) and ``v_ix, v_iy``
        [m/s]; outputs ``x, y`` (platform displacements [m]) and ``v_x, v_y`` [m/s].

    Examples
    --------
    >>> sys = flexure_xy_stage()
    >>> sys.input_labels, sys.output_labels
    (['d_x', 'd_y'], ['x', 'y', 'v_x', 'v_y'])
    >>> g = ct.dcgain(sys)
    >>> round(float(g[1, 1]), 3)        # J * k_p / (k_p + K_in)
    0.904
    """
    if p is None:
        p = load_flexure()[0]
    zeta = p.damping_ratio if damping_ratio is None else float(damping_ratio)
    if not (math.isfinite(zeta) and 0.0 <= zeta < 1.0):
        raise StagectlInputError(f"damping_ratio must lie in [0, 1), got {damping_ratio!r}")
    if drive not in ("pzt", "force"):
        raise StagectlInputError(f"drive must be 'pzt' or 'force', not {drive!r}")
    M, K, J = flexure_stage_matrices(p, formula=formula)
    if drive == "pzt":
        kp = p.pzt.stiffness
        K_tot = K + kp * np.eye(2)
        B_force = kp * np.eye(2)
        inputs = ["d_x", "d_y"]
    else:
        K_tot = K
        B_force = np.eye(2)
        inputs = ["f_x", "f_y"]
    # modal damping C = 2 zeta M^(1/2) sqrt(M^-1/2 K M^-1/2) M^(1/2)
    Mh = np.diag(np.sqrt(np.diag(M)))
    Mhi = np.linalg.inv(Mh)
    lam, V = np.linalg.eigh(Mhi @ K_tot @ Mhi)
    C = 2.0 * zeta * Mh @ V @ np.diag(np.sqrt(lam)) @ V.T @ Mh
    Minv = np.linalg.inv(M)
    Z = np.zeros((2, 2))
    A = np.block([[Z, np.eye(2)], [-Minv @ K_tot, -Minv @ C]])
    B = np.vstack([Z, Minv @ B_force])
    Cy = np.block([[J, Z], [Z, J]])
    D = np.zeros((4, 2))
    return ct.ss(A, B, Cy, D, inputs=inputs, outputs=["x", "y", "v_x", "v_y"],
                 states=["d_ix", "d_iy", "v_ix", "v_iy"], name="flexure_xy")
