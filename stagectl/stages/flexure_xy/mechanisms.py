"""Flexure P joints, the 4-PP limb and the symmetric XY stage (Huang 2011, section 3.2-3.3).

Geometry (an interpretation of Figs 2.2, 3.5, 3.6 and 5.1, which the text describes but
does not dimension; the model file states the same):

* A P joint's local frame has ``x`` along its working direction, the origin on its
  centre line.  Its chains are hinge-link-hinge, links normal to ``x``; a chain on
  side ``sy = +-1`` at ``x = sx d`` has its inner notch from ``|y| = a`` to ``a + 2r``,
  the rigid link (length ``l``) and its outer notch from ``a + 2r + l`` to ``a + 4r + l``.
  Hinge centres are therefore ``l + 2r`` apart.
* Double four-bar (Fig 2.2c, eqs 3-24..3-28): four chains ``(sx, sy) = (+-1, +-1)`` in
  parallel.  Conventional parallelogram (Fig 2.2a): the two chains with ``sy = +1``.
  Double parallelogram (Fig 2.2b): two parallelograms in series through a secondary
  stage, the outer pair at ``+-d``, the inner pair at ``+-d/2``, all on one side.
* Limb A (Fig 3.5) lies on the ``-y`` side of the platform: ground -> vertical P joint
  (working along ``y``, centre line at ``y = -vertical_joint_offset``) -> driving block
  E (where the Y PZT pushes) -> transverse P joint (working along ``x``, centre line at
  ``y = -transverse_joint_offset``) -> platform.  Limbs B, C, D are limb A rotated by
  90, 180, 270 degrees (eqs 3-33..3-35); the X PZT drives limb B's block F.
* l1 is the link length of the transverse P joints, l2 of the vertical ones.

All the compliance algebra (:func:`double_four_bar`, :func:`stage_core`) runs on numpy
numbers or CasADi symbols; :func:`stage_compliance` adds the numpy-only global
stiffness assembly used for the Jacobian, crosstalk and as a cross-check of the
thesis's spring model (Figs 3.7, 3.8).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import FlexureStageParams
from ...mechanics._backend import namespace
from ...mechanics.compliance import parallel, rotate, serial, transform
from ...mechanics.hinges import hinge_compliance

__all__ = ["chain", "parallelogram", "double_parallelogram", "double_four_bar",
           "stage_core", "StageCompliance", "stage_compliance", "assemble_stage",
           "P_JOINT_TYPES"]

#: P-joint types of Fig 2.2.
P_JOINT_TYPES = ("parallelogram", "double_parallelogram", "double_four_bar")


def _hinge_at(C_end, centre, axis_angle, r):
    """A hinge's end-frame compliance placed with its centre at ``centre``, its axis
    (fixed -> loaded end) at ``axis_angle``; the loaded end is ``r`` along the axis."""
    ns = namespace(C_end, r, *centre)
    end = (centre[0] + r * ns.cos(axis_angle), centre[1] + r * ns.sin(axis_angle))
    return transform(C_end, end, axis_angle)


def chain(C_hinge, l, r, x, y_inner, side):
    """Compliance at the joint frame of one hinge-link-hinge chain (eq 3-24).

    Parameters
    ----------
    C_hinge : 3x3
        Hinge compliance in its end frame (:func:`~stagectl.mechanics.hinges.hinge_compliance`).
    l, r : float
        Rigid link length and notch radius [m].
    x : float
        Position of the chain across the working direction [m].
    y_inner : float
        Distance from the joint's centre line to the inner notch [m].
    side : {+1, -1}
        Which side of the centre line the chain lies on.
    """
    # the loaded end of each hinge faces the joint's moving block (towards y = 0)
    angle = -side * math.pi / 2
    inner = _hinge_at(C_hinge, (x, side * (y_inner + r)), angle, r)
    outer = _hinge_at(C_hinge, (x, side * (y_inner + 3 * r + l)), angle, r)
    return serial(inner, outer)


def parallelogram(C_hinge, l, r, d, a=0.0):
    """Conventional four-hinge parallelogram (Fig 2.2a): two chains at ``x = +-d``."""
    return parallel(chain(C_hinge, l, r, d, a, +1), chain(C_hinge, l, r, -d, a, +1))


def double_parallelogram(C_hinge, l, r, d, a=0.0):
    """Double parallelogram (Fig 2.2b): two parallelograms in series.

    The inner parallelogram (chains at ``+-d/2``) joins the motion stage to the
    secondary stage, the outer one (``+-d``) the secondary stage to the base; both
    use the same hinges and links, so the secondary stage compensates the
    cross-axis error.
    """
    inner = parallel(chain(C_hinge, l, r, d / 2, a, -1), chain(C_hinge, l, r, -d / 2, a, -1))
    outer = parallel(chain(C_hinge, l, r, d, a, -1), chain(C_hinge, l, r, -d, a, -1))
    return serial(inner, outer)


def double_four_bar(C_hinge, l, r, d, a=0.0):
    """Double four-bar P joint (Fig 2.2c; eqs 3-24..3-28): four chains in parallel.

    Returns the 3x3 compliance at the joint frame (working direction ``x``).

    Examples
    --------
    The thesis's double four-bar at the prototype dimensions (section 6.1 gives
    0.818 um/N from the compliance-matrix method):

    >>> from stagectl.mechanics.hinges import hinge_compliance
    >>> C = double_four_bar(hinge_compliance(71.7e9, 0.01, 2e-3, 0.67e-3), 5e-3, 2e-3, 10e-3, 5e-3)
    >>> round(float(C[0, 0]) * 1e6, 3)
    0.818
    """
    return parallel(*(chain(C_hinge, l, r, sx * d, a, sy) for sx in (1, -1) for sy in (1, -1)))


def stage_core(C_hinge, r, l1, l2, *, chain_offset, chain_spacing, transverse_joint_offset,
               vertical_joint_offset):
    """Compliance model of the 4-PP stage (eqs 3-28, 3-29, 3-31..3-44, 3-51).

    Works on numpy numbers or CasADi symbols.  Frames: ``O`` at the platform
    centre; ``E`` at limb A's driving point ``(0, -vertical_joint_offset)``, axes
    parallel to ``O``'s.

    Returns
    -------
    dict
        ``transverse_local``, ``vertical_local`` (P joints in their own frames),
        ``transverse``, ``vertical``, ``limb`` (limb A at ``O``, eq 3-31, 3-32),
        ``limbs`` (A, B, C, D at ``O``), ``output`` (eq 3-36), ``tran_E``, ``vert_E``,
        ``bcd_E`` (eqs 3-38..3-40 in frame E), ``input_point`` (eq 3-42),
        ``input_compliance`` (scalar C_in(2,2), eq 3-44), ``input_stiffness``,
        ``jacobian_thesis`` (scalar d_oy/d_iy of eq 3-51).
    """
    a, d = chain_offset, chain_spacing
    yT, yV = transverse_joint_offset, vertical_joint_offset
    C_T = double_four_bar(C_hinge, l1, r, d, a)                     # eq 3-28
    C_V = double_four_bar(C_hinge, l2, r, d, a)                     # eq 3-29
    tran = transform(C_T, (0.0, -yT), 0.0)
    vert = transform(C_V, (0.0, -yV), math.pi / 2)
    limb = serial(tran, vert)                                       # eqs 3-31, 3-32
    limbs = [rotate(limb, k * math.pi / 2) for k in range(4)]       # eqs 3-33..3-35
    output = parallel(*limbs)                                       # eq 3-36

    def to_E(C):
        return transform(C, (0.0, yV), 0.0)

    tran_E, vert_E = to_E(tran), to_E(vert)                         # eq 3-38, 3-39
    bcd_E = to_E(parallel(*limbs[1:]))                              # eq 3-40
    input_point = parallel(vert_E, serial(tran_E, bcd_E))           # eqs 3-41, 3-42
    c_in = input_point[1, 1]                                        # eq 3-44
    jac = bcd_E[1, 1] / (tran_E[1, 1] + bcd_E[1, 1])                # eq 3-51
    return dict(transverse_local=C_T, vertical_local=C_V, transverse=tran, vertical=vert,
                limb=limb, limbs=limbs, output=output, tran_E=tran_E, vert_E=vert_E,
                bcd_E=bcd_E, input_point=input_point, input_compliance=c_in,
                input_stiffness=1.0 / c_in, jacobian_thesis=jac)


@dataclass(frozen=True)
class StageCompliance:
    """Static model of the 4-PP stage for one parameter set (numpy).

    Attributes
    ----------
    formula : str
        Hinge formula set.
    hinge : ndarray (3, 3)
        Hinge compliance, end frame [m/N, 1/N, rad/(N m)].
    transverse_joint, vertical_joint : ndarray (3, 3)
        P-joint compliances in their own frames (working direction x).
    limb : ndarray (3, 3)
        Limb A at the platform centre.
    output : ndarray (3, 3)
        Output compliance at the platform centre (eq 3-36), driving blocks free.
    input_point : ndarray (3, 3)
        Compliance of driving point E in frame E (eq 3-42).
    input_compliance : ndarray (2, 2)
        Input compliance ``C_in`` from the spring model (eq 3-44) [m/N].
    input_compliance_assembled : ndarray (2, 2)
        The same from the global stiffness assembly, with the x-y coupling [m/N].
    input_stiffness : float
        ``1 / C_in(2,2)`` [N/m].
    jacobian : ndarray (2, 2)
        Platform displacement per input displacement (assembly, eq 3-54 exact).
    jacobian_thesis : float
        The thesis's scalar d_oy/d_iy (eq 3-51).
    platform_rotation_per_input : ndarray (2,)
        Platform rotation per input displacement [rad/m].
    tran_E, vert_E, bcd_E : ndarray (3, 3)
        Transverse joint, vertical joint and limbs B, C, D in frame E (eqs 3-38..3-40).
    """

    formula: str
    hinge: np.ndarray
    transverse_joint: np.ndarray
    vertical_joint: np.ndarray
    limb: np.ndarray
    output: np.ndarray
    input_point: np.ndarray
    input_compliance: np.ndarray
    input_compliance_assembled: np.ndarray
    input_stiffness: float
    jacobian: np.ndarray
    jacobian_thesis: float
    platform_rotation_per_input: np.ndarray
    tran_E: np.ndarray
    vert_E: np.ndarray
    bcd_E: np.ndarray

    @property
    def crosstalk(self) -> float:
        """Largest off-diagonal Jacobian term relative to the diagonal [1]."""
        J = self.jacobian
        return float(max(abs(J[0, 1]) / abs(J[1, 1]), abs(J[1, 0]) / abs(J[0, 0])))

    @property
    def p_joint_compliance(self) -> float:
        """Working-direction compliance of the transverse double four-bar [m/N]."""
        return float(self.transverse_joint[0, 0])


def assemble_stage(limb_parts: dict, vertical_joint_offset: float):
    """Global stiffness of the stage: platform + four driving blocks (15 DOF).

    Each body's degrees of freedom are its small twist ``[ux, uy, theta]`` referred
    to the platform centre ``O``; each P joint contributes its stiffness (its
    compliance at ``O``, inverted) between its two bodies.  Independent of the
    spring model of Figs 3.7-3.8, it gives the full input compliance (with x-y
    coupling), the Jacobian and the output compliance.

    Returns
    -------
    K : ndarray (15, 15)
        Stiffness; body 0 is the platform, bodies 1..4 the blocks of limbs A..D.
    G : ndarray (15, 2)
        Input directions: columns x (limb B's block, along +x) and y (limb A's, +y).
    """
    K = np.zeros((15, 15))
    yV = vertical_joint_offset

    def add(Ke, i, j):
        # element between body i and body j (None = ground)
        for (bi, si) in ((i, 1.0), (j, -1.0)):
            for (bj, sj) in ((i, 1.0), (j, -1.0)):
                if bi is None or bj is None:
                    continue
                K[3 * bi:3 * bi + 3, 3 * bj:3 * bj + 3] += si * sj * Ke

    for k in range(4):
        ang = k * math.pi / 2
        Kv = np.linalg.inv(rotate(limb_parts["vertical"], ang))
        Kt = np.linalg.inv(rotate(limb_parts["transverse"], ang))
        add(Kv, 1 + k, None)
        add(Kt, 1 + k, 0)
    G = np.zeros((15, 2))
    # displacement of a block's point p along n is n . (u + theta x p), i.e.
    # [n_x, n_y, p_x n_y - p_y n_x] . [ux, uy, theta]; the same vector maps a force
    # along n at p to its wrench at O.
    pB, nB = (yV, 0.0), (1.0, 0.0)     # limb B's block F, X input along +x
    pA, nA = (0.0, -yV), (0.0, 1.0)    # limb A's block E, Y input along +y
    G[6:9, 0] = [nB[0], nB[1], pB[0] * nB[1] - pB[1] * nB[0]]
    G[3:6, 1] = [nA[0], nA[1], pA[0] * nA[1] - pA[1] * nA[0]]
    return K, G


def stage_compliance(p: FlexureStageParams, *, formula: str = "yong2008",
                     on_range: str = "raise") -> StageCompliance:
    """The 4-PP stage's static model at the parameters' dimensions (numpy).

    Parameters
    ----------
    p : FlexureStageParams
        Stage parameters (:func:`stagectl.stages.flexure_xy.params.load_flexure`).
    formula : {"yong2008", "exact", "paros_weisbord"}
        Hinge formula set (:mod:`stagectl.mechanics.hinges`).
    on_range : {"raise", "warn", "ignore"}
        Handling of t/r outside the formula set's validity range.

    Examples
    --------
    >>> from stagectl.stages.flexure_xy.params import load_flexure
    >>> s = stage_compliance(load_flexure()[0])
    >>> round(s.input_stiffness / 1e6, 2)          # thesis section 5.2: 4.85 N/um
    4.81
    >>> bool(np.allclose(s.jacobian, np.eye(2), atol=0.01))
    True
    """
    g, m = p.geometry, p.material
    _check_lengths(g)
    C_h = hinge_compliance(m.E, g.w, g.r, g.t, formula=formula, on_range=on_range)
    parts = stage_core(C_h, g.r, g.l1, g.l2, chain_offset=g.chain_offset,
                       chain_spacing=g.chain_spacing,
                       transverse_joint_offset=g.transverse_joint_offset,
                       vertical_joint_offset=g.vertical_joint_offset)
    K, G = assemble_stage(parts, g.vertical_joint_offset)
    U = np.linalg.solve(K, G)
    C_in_full = G.T @ U
    S = U[0:2, :]
    J = S @ np.linalg.inv(C_in_full)
    rot = U[2, :] @ np.linalg.inv(C_in_full)
    c_in = float(parts["input_compliance"])
    return StageCompliance(
        formula=formula, hinge=C_h, transverse_joint=parts["transverse_local"],
        vertical_joint=parts["vertical_local"], limb=parts["limb"], output=parts["output"],
        input_point=parts["input_point"], input_compliance=np.diag([c_in, c_in]),
        input_compliance_assembled=C_in_full, input_stiffness=1.0 / c_in, jacobian=J,
        jacobian_thesis=float(parts["jacobian_thesis"]), platform_rotation_per_input=rot,
        tran_E=parts["tran_E"], vert_E=parts["vert_E"], bcd_E=parts["bcd_E"])


def _check_lengths(g) -> None:
    from ...errors import StagectlInputError

    for name in ("l1", "l2", "chain_spacing", "transverse_joint_offset", "vertical_joint_offset"):
        v = getattr(g, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise StagectlInputError(f"{name} must be a positive finite length, got {v!r} m")
    if g.chain_offset < 0:
        raise StagectlInputError(f"chain_offset must be >= 0, got {g.chain_offset!r} m")
