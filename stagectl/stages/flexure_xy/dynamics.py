"""Lagrange model of the 4-PP stage (Huang 2011, chapter 4, eqs 4-1..4-17).

Generalised coordinates are the input displacements ``q = [d_ix, d_iy]``.  Kinetic
energy comes from the rigid links and blocks (eqs 4-1..4-8): a link hinged between a
body at rest and a body moving with ``q_k`` has its centre moving at ``q_k/2`` and
turns at ``q_k/L``, so contributes ``(1/4 + 1/12) m = m/3``; a body translating with
``q_k`` contributes all of its mass.  For the Y coordinate:

* limbs A and C: the vertical P joint's four links turn (``m_V/3`` each limb), the
  driving block and the transverse P joint's links translate (``m_E + m_T``);
* limbs B and D: the transverse P joint's links turn (``m_T/3`` each);
* the platform translates (``m_p``).

Summing gives eq 4-12, ``M = diag(8/3 m_T + 2 m_E + 2/3 m_V + m_p)`` per axis, where
``m_T`` and ``m_V`` are the masses of the four links of one transverse / vertical P
joint (eqs 4-2, 4-3).  The stiffness matrix is the input stiffness (eq 4-13) and the
natural frequencies follow from ``det(K - w^2 M) = 0`` (eqs 4-15..4-17).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ...errors import StagectlInputError
from .params import FlexureStageParams
from ...mechanics._backend import namespace
from .mechanisms import stage_compliance

__all__ = ["MassBreakdown", "mass_breakdown", "equivalent_mass", "LagrangeModel",
           "lagrange_model", "natural_frequencies", "natural_frequency_from",
           "calibrate_platform_mass", "consistent_mass_matrix"]


@dataclass(frozen=True)
class MassBreakdown:
    """Masses entering eq 4-12 [kg].

    Attributes
    ----------
    link_transverse : float
        ``m_T``: the four links of one transverse P joint (``4 rho w (2r+t) l1``).
    link_vertical : float
        ``m_V``: the four links of one vertical P joint (``4 rho w (2r+t) l2``).
    driving_block : float
        ``m_E``: one driving block.
    platform : float
        ``m_p``.
    equivalent : float
        ``8/3 m_T + 2 m_E + 2/3 m_V + m_p`` (eq 4-12).
    """

    link_transverse: object
    link_vertical: object
    driving_block: object
    platform: object
    equivalent: object


def mass_breakdown(rho, w, r, t, l1, l2, block_length, block_width, platform_mass) -> MassBreakdown:
    """Masses of eq 4-12 from the dimensions (numbers or CasADi symbols).

    Parameters
    ----------
    rho : float
        Density [kg/m^3].
    w, r, t, l1, l2 : float
        Plate thickness, notch radius, hinge thickness, link lengths [m].
    block_length, block_width : float
        In-plane size of a driving block [m].
    platform_mass : float
        Platform mass [kg].
    """
    namespace(r, t, l1, l2)  # accepts symbols
    width = 2 * r + t
    m_T = 4 * rho * w * width * l1
    m_V = 4 * rho * w * width * l2
    m_E = rho * w * block_length * block_width
    M = 8.0 / 3.0 * m_T + 2.0 * m_E + 2.0 / 3.0 * m_V + platform_mass   # eq 4-12
    return MassBreakdown(m_T, m_V, m_E, platform_mass, M)


def equivalent_mass(p: FlexureStageParams) -> float:
    """Equivalent mass per axis, eq 4-12 [kg].

    Examples
    --------
    >>> from stagectl.stages.flexure_xy.params import load_flexure
    >>> round(equivalent_mass(load_flexure()[0]) * 1e3, 1)
    235.2
    """
    return float(_masses(p).equivalent)


def _masses(p: FlexureStageParams) -> MassBreakdown:
    g = p.geometry
    return mass_breakdown(p.material.density, g.w, g.r, g.t, g.l1, g.l2,
                          g.driving_block_length, g.driving_block_width, g.platform_mass)


@dataclass(frozen=True)
class LagrangeModel:
    """``M q'' + K q = f`` of eq 4-11 for the input displacements ``q`` [m].

    Attributes
    ----------
    M : ndarray (2, 2)
        Equivalent mass matrix [kg] (eq 4-12).
    K : ndarray (2, 2)
        Stiffness matrix, the input stiffness [N/m] (eq 4-13).
    masses : MassBreakdown
    frequencies_hz : ndarray (2,)
        Natural frequencies, ascending [Hz] (eq 4-17).
    """

    M: np.ndarray
    K: np.ndarray
    masses: MassBreakdown
    frequencies_hz: np.ndarray


def natural_frequency_from(K, M):
    """``f = sqrt(K / M) / (2 pi)`` for one axis (eq 4-17) [Hz]; numbers or symbols."""
    ns = namespace(K, M)
    return ns.sqrt(K / M) / (2 * math.pi)


def lagrange_model(p: FlexureStageParams, *, formula: str = "yong2008",
                   on_range: str = "raise") -> LagrangeModel:
    """Mass and stiffness matrices and natural frequencies of the stage (chapter 4).

    The stiffness matrix is the inverse of the full 2x2 input compliance of the
    compliance model (diagonal by symmetry, so eq 4-13's ``K = C_in^-1``).

    Examples
    --------
    >>> from stagectl.stages.flexure_xy.params import load_flexure
    >>> m = lagrange_model(load_flexure()[0])
    >>> [round(float(f), 1) for f in m.frequencies_hz]   # calibrated to 719.49 Hz (thesis 5.2)
    [719.5, 719.5]
    """
    s = stage_compliance(p, formula=formula, on_range=on_range)
    masses = _masses(p)
    M = np.eye(2) * float(masses.equivalent)
    K = np.linalg.inv(s.input_compliance_assembled)
    K = 0.5 * (K + K.T)
    lam = np.sort(np.real(np.linalg.eigvals(np.linalg.solve(M, K))))   # eq 4-16
    return LagrangeModel(M=M, K=K, masses=masses, frequencies_hz=np.sqrt(lam) / (2 * math.pi))


def natural_frequencies(p: FlexureStageParams, *, formula: str = "yong2008",
                        on_range: str = "raise") -> np.ndarray:
    """The two natural frequencies of eq 4-17 [Hz], ascending.

    Parameters
    ----------
    p : FlexureStageParams
        Stage parameters.
    formula : {"yong2008", "exact", "paros_weisbord"}
        Hinge formula set.
    on_range : {"raise", "warn", "ignore"}
        Handling of t/r outside the formula set's validity range.
    """
    return lagrange_model(p, formula=formula, on_range=on_range).frequencies_hz


def calibrate_platform_mass(p: FlexureStageParams, target_hz: float, *,
                            formula: str = "yong2008") -> float:
    """The platform mass that puts the first natural frequency at ``target_hz`` [kg].

    ``m_p = K_in / (2 pi f)^2 - (8/3 m_T + 2 m_E + 2/3 m_V)``; this is how the model
    file's ``geometry.platform_mass`` was obtained from the thesis's 719.49 Hz.

    Examples
    --------
    >>> from stagectl.stages.flexure_xy.params import load_flexure
    >>> round(calibrate_platform_mass(load_flexure()[0], 719.49) * 1e3)
    215
    """
    if not (math.isfinite(target_hz) and target_hz > 0):
        raise StagectlInputError(f"target frequency must be > 0 Hz, got {target_hz!r}")
    k_in = stage_compliance(p, formula=formula).input_stiffness
    rest = float(_masses(dataclasses.replace(
        p, geometry=dataclasses.replace(p.geometry, platform_mass=0.0))).equivalent)
    m_p = k_in / (2 * math.pi * target_hz) ** 2 - rest
    if m_p <= 0:
        raise StagectlInputError(f"no positive platform mass gives {target_hz:g} Hz "
                                 f"(the links and blocks alone give a lower frequency)")
    return m_p


def consistent_mass_matrix(p: FlexureStageParams, *, formula: str = "yong2008") -> np.ndarray:
    """Equivalent mass from the compliance model's deformation field (check of eq 4-12).

    Independent of the velocity factors assumed in eqs 4-1..4-8: the static mode
    shapes ``Phi = U C_in^-1`` of the 15-DOF assembly (:func:`.mechanisms.assemble_stage`;
    unit input displacement, the other input held) give every body's displacement;
    a body contributes ``m |u|^2``, a rigid link between bodies moving ``u_i`` and
    ``u_j`` contributes ``m (|u_i|^2 + u_i.u_j + |u_j|^2) / 3`` (linear velocity along
    the bar).  Equal to eq 4-12 when the Jacobian is exactly the identity.

    Returns
    -------
    ndarray (2, 2)
        Mass matrix for ``q = [d_ix, d_iy]`` [kg].
    """
    from ...mechanics.hinges import hinge_compliance
    from .mechanisms import assemble_stage, stage_core

    g, m = p.geometry, p.material
    parts = stage_core(hinge_compliance(m.E, g.w, g.r, g.t, formula=formula), g.r, g.l1, g.l2,
                       chain_offset=g.chain_offset, chain_spacing=g.chain_spacing,
                       transverse_joint_offset=g.transverse_joint_offset,
                       vertical_joint_offset=g.vertical_joint_offset)
    K, G = assemble_stage(parts, g.vertical_joint_offset)
    U = np.linalg.solve(K, G)
    Phi = U @ np.linalg.inv(G.T @ U)                 # (15, 2): unit input displacements
    mb = _masses(p)
    link_T, link_V = float(mb.link_transverse), float(mb.link_vertical)   # four links each
    # body translations at O (rotations vanish by symmetry; included via the twist anyway)
    def trans(body, col):
        if body is None:
            return np.zeros(2)
        return Phi[3 * body:3 * body + 2, col]

    Mc = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            e = float(mb.platform) * trans(0, i) @ trans(0, j)
            for k in range(4):
                blk = 1 + k
                e += float(mb.driving_block) * trans(blk, i) @ trans(blk, j)
                for mass, (a, b) in ((link_V, (None, blk)), (link_T, (blk, 0))):
                    ua_i, ub_i, ua_j, ub_j = trans(a, i), trans(b, i), trans(a, j), trans(b, j)
                    e += mass / 3.0 * (ua_i @ ua_j + 0.5 * (ua_i @ ub_j + ub_i @ ua_j)
                                       + ub_i @ ub_j)
            Mc[i, j] = e
    return 0.5 * (Mc + Mc.T)
