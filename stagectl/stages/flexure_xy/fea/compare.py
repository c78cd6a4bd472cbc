"""Finite-element check of the 4-PP flexure stage against its compliance-matrix model.

:func:`p_joint_fea` loads one double four-bar P joint (Fig 6.1 of the thesis);
:func:`stage_fea` loads the whole stage at its driving points and on its platform,
computes the von Mises stress at ``f = [100, 100] N`` and the first modes;
:func:`fea_comparison` puts both beside the analytic model
(:func:`stagectl.stages.flexure_xy.summary.flexure_summary`) in the CLI's units.

Sign conventions: the Y PZT pushes limb A's driving face along ``+y``, the X PZT
limb B's along ``-x`` (both towards the platform); input displacements are measured
along those pushes.  The Jacobian is given in the analytic model's axes (``+x``,
``+y``), so its off-diagonal ratio (the crosstalk) compares directly.

References
----------
.. [1] J. Huang, "Design, Modeling and Control of a Compliant Parallel XY Micro-motion
   Stage with Complete Decoupling Property", MSc thesis, University of Macau, 2011,
   chapter 6 (ANSYS PLANE82 plane-stress analysis).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ..params import FlexureStageParams
from .geometry import (FeaMesh, double_parallelogram_layout, mesh_layout, p_joint_layout,
                       stage_layout)
from .solve import PlaneStressModel, build_model

__all__ = ["THESIS_FEA", "p_joint_fea", "stage_fea", "fea_comparison", "with_geometry",
           "analytic_with_stem",
           "DEFAULT_MESH_SIZE",
           "DEFAULT_PLATFORM_WALL", "HEADLINE_KEYS"]

#: Coarse default element size (away from the notches; notches get 1/8 of it) [m].
DEFAULT_MESH_SIZE = 2e-3
#: Assumed width of the platform walls beside each transverse-joint pocket [m].
DEFAULT_PLATFORM_WALL = 10e-3

#: The thesis's ANSYS figures (Huang 2011, sections 6.1-6.3, Figs 6.3-6.13).
THESIS_FEA = {
    "p_joint_compliance_um_per_N": 0.808,
    "p_joint_cross_axis_pct": 0.27,
    "double_parallelogram_cross_axis_pct": 0.73,
    "double_four_bar_stiffness_ratio": 4.0,     # "about four times as high"
    "input_compliance_um_per_N": 0.225,
    "displacement_loss_pct": 5.28,
    "output_compliance_um_per_N": 0.218,
    "rotational_compliance_mrad_per_Nm": 0.038,
    "crosstalk_pct": 1.0,                 # "less than 1 %"
    "max_von_mises_MPa_at_100N": 48.2,
    "mode_frequencies_hz": [720.52, 721.02, 1509.0, 5028.2],
}

#: Keys the CLI prints for both models.
HEADLINE_KEYS = ("p_joint_compliance_um_per_N", "input_compliance_um_per_N",
                 "output_compliance_um_per_N", "rotational_compliance_mrad_per_Nm",
                 "crosstalk_pct", "max_von_mises_MPa_at_100N", "mode_frequencies_hz")


def _quiet(msg):
    return None


def _model(mesh: FeaMesh, p: FlexureStageParams, progress, densities=None) -> PlaneStressModel:
    m = p.material
    return build_model(mesh, E=m.E, nu=m.poisson, rho=m.density, w=p.geometry.w,
                       densities=densities, progress=progress)


def p_joint_fea(p: FlexureStageParams, *, mesh_size: float = DEFAULT_MESH_SIZE,
                notch_size: float | None = None, which: str = "transverse",
                progress=None) -> dict:
    """Working compliance and cross-axis error of one double four-bar P joint.

    The outer chains' frame bars are clamped and a force along the working direction
    acts on the moving block's side face (Fig 6.1).

    Parameters
    ----------
    p : FlexureStageParams
        Stage parameters.
    mesh_size, notch_size : float
        Element sizes [m] (:func:`~.geometry.mesh_layout`).
    which : {"transverse", "vertical", "double_parallelogram"}
        The transverse (``l1``) or vertical (``l2``) double four-bar, or a double
        parallelogram with the transverse joint's chains (Fig 6.4).
    progress : callable, optional
        Called with progress messages.

    Returns
    -------
    dict
        ``compliance_um_per_N``, ``cross_axis_pct`` (largest transverse displacement of
        the block's points over the working displacement), ``rotation_mrad_per_N``,
        ``max_von_mises_MPa_at_100N``, ``n_elements``, ``seconds``.
    """
    say = progress or _quiet
    t0 = time.perf_counter()
    lay = (double_parallelogram_layout(p.geometry) if which == "double_parallelogram"
           else p_joint_layout(p.geometry, which=which))
    mesh = mesh_layout(lay, mesh_size, notch_size,
                       progress=lambda s: say("P joint " + s))
    mo = _model(mesh, p, say)
    g_edge = mo.edge_operator("drive")[:, 0]
    u = mo.solve(g_edge)
    blk = mo.region_operator("block")
    ux, uy, th = blk.T @ u
    idx = mo.elements_in("block")
    nd = mo.basis.nodal_dofs
    verts = np.unique(mo.skmesh.t[:, idx])
    cross = float(np.max(np.abs(u[nd[1, verts]]))) / abs(ux)
    vm = mo.von_mises(100.0 * u)
    return {"compliance_um_per_N": ux * 1e6, "cross_axis_pct": 100.0 * cross,
            "mean_transverse_pct": 100.0 * abs(uy) / abs(ux), "rotation_mrad_per_N": th * 1e3,
            "max_von_mises_MPa_at_100N": float(vm.max()) / 1e6, "n_elements": mesh.n_elements,
            "n_dofs": mo.n_dofs, "seconds": time.perf_counter() - t0}


def _classify(P: np.ndarray, shape: np.ndarray, core_half: float) -> str:
    ux, uy, th = P.T @ shape
    rot = abs(th) * core_half
    big = max(abs(ux), abs(uy), rot)
    if big < 0.05 * float(np.max(np.abs(shape))):
        return "limbs (platform at rest)"
    if rot == big:
        return "platform rotation"
    return "platform x" if abs(ux) == big else "platform y"


def stage_fea(p: FlexureStageParams, *, mesh_size: float = DEFAULT_MESH_SIZE,
              notch_size: float | None = None, platform_wall: float = DEFAULT_PLATFORM_WALL,
              n_modes: int = 4, keep: bool = False, progress=None) -> dict:
    """Static load cases, stress and modes of the whole stage.

    Parameters
    ----------
    p : FlexureStageParams
        Stage parameters.
    mesh_size, notch_size : float
        Element sizes [m].
    platform_wall : float
        Assumed platform wall width [m] (:func:`~.geometry.stage_layout`).
    n_modes : int
        Number of modes.
    keep : bool
        Also return the model, the displacement fields and mode shapes (for plots)
        under ``"_fields"``.
    progress : callable, optional
        Called with progress messages.

    Returns
    -------
    dict
        Compliances [um/N, mrad/(N m)], Jacobian, crosstalk and decoupling [%], the
        displacement loss [%], stress [MPa], frequencies [Hz] without and with the
        PZT stacks as springs, the bodies' masses [g], element counts and timings.
    """
    say = progress or _quiet
    t0 = time.perf_counter()
    lay = stage_layout(p.geometry, platform_wall=platform_wall)
    mesh = mesh_layout(lay, mesh_size, notch_size, progress=lambda s: say("stage " + s))
    mo = _model(mesh, p, say)
    gA = mo.edge_operator("drive_A")[:, 1]          # +y push of the Y PZT
    gB = -mo.edge_operator("drive_B")[:, 0]         # -x push of the X PZT
    P = mo.region_operator("core")
    EB = mo.region_operator("E_B")
    say(f"stage: solving 5 load cases ({mo.n_dofs} unknowns)")
    t1 = time.perf_counter()
    U = mo.solve(np.column_stack([gA, gB, P[:, 0], P[:, 1], P[:, 2]]))
    t_static = time.perf_counter() - t1
    uA, uB, uPx, uPy, uPm = U.T
    # input compliance along the pushes; Jacobian in +x, +y axes (flip the X column/row)
    S = np.diag([-1.0, 1.0])
    C_push = np.array([[gB @ uB, gB @ uA], [gA @ uB, gA @ uA]])     # rows: x, y inputs
    C_in = S @ C_push @ S
    out_push = np.array([[P[:, 0] @ uB, P[:, 0] @ uA], [P[:, 1] @ uB, P[:, 1] @ uA]])
    out_xy = out_push @ S
    J = out_xy @ np.linalg.inv(C_in)
    crosstalk = max(abs(J[0, 1]) / abs(J[1, 1]), abs(J[1, 0]) / abs(J[0, 0]))
    d_iy, d_oy = gA @ uA, P[:, 1] @ uA
    e_b = EB.T @ uA
    u100 = 100.0 * (uA + uB)
    vm = mo.von_mises(u100)
    hinge = mo.hinge_elements()
    vm_h = float(vm[hinge].max())
    k_max = int(np.argmax(np.where(hinge, vm.max(axis=1), -1.0)))
    where = mo.skmesh.p[:, mo.skmesh.t[:, k_max]].mean(axis=1) * 1e3
    vm_all = float(vm.max())
    # worst of the four sign combinations of +-100 N, for reference
    vm_any = max(float(mo.von_mises(100.0 * (sa * uA + sb * uB))[hinge].max())
                 for sa in (1, -1) for sb in (1, -1))
    say(f"stage: static cases {t_static:.1f} s; modes ...")
    t2 = time.perf_counter()
    freqs, shapes = mo.modes(n_modes)
    kp = p.pzt.stiffness
    freqs_pzt, _ = mo.modes(n_modes, springs=[(gA, kp), (gB, kp)])
    t_modes = time.perf_counter() - t2
    core_half = lay.info["platform_core_half_mm"] * 1e-3
    labels = [_classify(P, shapes[:, k], core_half) for k in range(n_modes)]
    masses = {"platform": mo.mass_of("platform"),
              "driving_side": mo.mass_of("E_A") + mo.mass_of("stem_A") + mo.mass_of("tj_block_A"),
              "total": mo.total_mass()}
    out = {
        "input_compliance_um_per_N": float(d_iy) * 1e6,
        "input_compliance_matrix_um_per_N": (C_in * 1e6).tolist(),
        "displacement_loss_pct": 100.0 * (1.0 - float(d_oy) / float(d_iy)),
        "output_compliance_um_per_N": float(P[:, 1] @ uPy) * 1e6,
        "output_compliance_x_um_per_N": float(P[:, 0] @ uPx) * 1e6,
        "rotational_compliance_mrad_per_Nm": float(P[:, 2] @ uPm) * 1e3,
        "jacobian": J.tolist(),
        "crosstalk_pct": 100.0 * float(crosstalk),
        "input_decoupling": {"x_pct": 100.0 * abs(float(e_b[0])) / float(d_oy),
                             "y_pct": 100.0 * abs(float(e_b[1])) / float(d_oy),
                             "rotation_mrad_per_um": abs(float(e_b[2])) * 1e3 / (float(d_oy) * 1e6)},
        "max_von_mises_MPa_at_100N": vm_h / 1e6,
        "max_von_mises_MPa_at_100N_anywhere": vm_all / 1e6,
        "max_von_mises_location_mm": where.tolist(),
        "max_von_mises_MPa_at_100N_worst_signs": vm_any / 1e6,
        "mode_frequencies_hz": freqs.tolist(),
        "mode_shapes": labels,
        "mode_frequencies_with_pzt_hz": freqs_pzt.tolist(),
        "masses_g": {k: v * 1e3 for k, v in masses.items()},
        "geometry_mm": {k: v for k, v in lay.info.items() if k != "kind"},
        "n_elements": mesh.n_elements,
        "n_dofs": mo.n_dofs,
        "seconds": {"mesh": mesh.seconds, "assembly": mo.seconds_assembly, "static": t_static,
                    "modes": t_modes, "total": time.perf_counter() - t0},
    }
    if keep:
        out["_fields"] = dict(model=mo, u_input_y=uA, u_100=u100, von_mises=vm, shapes=shapes,
                              u_platform_moment=uPm, freqs=freqs.tolist(), labels=labels)
    return out


def analytic_with_stem(p: FlexureStageParams, stem_width: float, *,
                       formula: str = "yong2008") -> dict:
    """The compliance-matrix output compliance with a flexible stem in every limb.

    The finite-element layout joins the driving block to the transverse joint's moving
    block through a stem ``vertical_joint_offset - transverse_joint_offset`` long; the
    analytic model of :mod:`stagectl.stages.flexure_xy.mechanisms` takes that body as rigid.
    Here it is an Euler-Bernoulli beam (end-loaded cantilever compliance, thesis eq
    3-16 form) in series between the two P joints.

    Parameters
    ----------
    p : FlexureStageParams
    stem_width : float
        In-plane width of the stem [m].
    formula : str
        Hinge formula set.

    Returns
    -------
    dict
        ``output_compliance_um_per_N``, ``rotational_compliance_mrad_per_Nm``.
    """
    from ....mechanics.compliance import parallel, rotate, serial, transform
    from ....mechanics.hinges import hinge_compliance
    from ..mechanisms import double_four_bar

    g, E = p.geometry, p.material.E
    Ch = hinge_compliance(E, g.w, g.r, g.t, formula=formula)
    yT, yV = g.transverse_joint_offset, g.vertical_joint_offset
    L, A, I = yV - yT, stem_width * g.w, g.w * stem_width ** 3 / 12.0
    beam = np.array([[L / (E * A), 0.0, 0.0],
                     [0.0, L ** 3 / (3 * E * I), L ** 2 / (2 * E * I)],
                     [0.0, L ** 2 / (2 * E * I), L / (E * I)]])
    limb = serial(transform(double_four_bar(Ch, g.l1, g.r, g.chain_spacing, g.chain_offset),
                            (0.0, -yT), 0.0),
                  transform(double_four_bar(Ch, g.l2, g.r, g.chain_spacing, g.chain_offset),
                            (0.0, -yV), math.pi / 2),
                  transform(beam, (0.0, -yT), math.pi / 2))     # beam along +y, end at the TJ
    out = parallel(*(rotate(limb, k * math.pi / 2) for k in range(4)))
    return {"output_compliance_um_per_N": float(out[1, 1]) * 1e6,
            "rotational_compliance_mrad_per_Nm": float(out[2, 2]) * 1e3}


def _analytic(p: FlexureStageParams, formula: str, fea_masses_g: dict | None,
              stem_width: float | None = None) -> dict:
    from ..dynamics import lagrange_model
    from ..summary import flexure_summary

    s = flexure_summary(p, formula=formula)
    out = {
        "p_joint_compliance_um_per_N": s["p_joint_compliance_um_per_N"],
        "double_parallelogram_compliance_um_per_N": s["double_parallelogram_compliance_um_per_N"],
        "double_four_bar_stiffness_ratio": s["double_four_bar_stiffness_ratio"],
        "input_compliance_um_per_N": s["input_compliance_um_per_N"],
        "output_compliance_um_per_N": s["output_compliance_um_per_N"],
        "rotational_compliance_mrad_per_Nm": s["rotational_compliance_mrad_per_Nm"],
        "crosstalk_pct": 100.0 * s["crosstalk"],
        "max_von_mises_MPa_at_100N": s["stress_at_100N_MPa"],
        "max_von_mises_MPa_at_100N_centre_arm": s["stress_at_100N_centre_arm_MPa"],
        "mode_frequencies_hz": s["natural_frequencies_hz"],
        "equivalent_mass_g": s["equivalent_mass_g"],
    }
    if stem_width is not None:
        out["with_stem"] = analytic_with_stem(p, stem_width, formula=formula)
    if fea_masses_g is not None:
        # the Lagrange model (eq 4-12) with the finite-element geometry's bodies
        lm = lagrange_model(p, formula=formula)
        ms = lm.masses
        M = (8.0 / 3.0 * ms.link_transverse + 2.0 * fea_masses_g["driving_side"] * 1e-3
             + 2.0 / 3.0 * ms.link_vertical + fea_masses_g["platform"] * 1e-3)
        k = float(lm.K[1, 1])
        out["mode_frequency_fea_masses_hz"] = math.sqrt(k / M) / (2 * math.pi)
        out["equivalent_mass_fea_geometry_g"] = M * 1e3
    return out


def fea_comparison(p: FlexureStageParams, *, mesh_size: float = DEFAULT_MESH_SIZE,
                   notch_size: float | None = None,
                   platform_wall: float = DEFAULT_PLATFORM_WALL, formula: str = "yong2008",
                   keep: bool = False, progress=None) -> dict:
    """Finite-element and analytic figures of the stage side by side (CLI units).

    Parameters
    ----------
    p : FlexureStageParams
        Stage parameters.
    mesh_size, notch_size : float
        Element sizes [m].
    platform_wall : float
        Assumed platform wall width [m].
    formula : str
        Hinge formula set of the analytic model.
    keep : bool
        Keep the fields for plots (``"_fields"``).
    progress : callable, optional
        Called with progress messages.

    Returns
    -------
    dict
        The FEA figures at the top level (:data:`HEADLINE_KEYS` and more), ``analytic``
        (the compliance-matrix model), ``thesis_fea`` (the thesis's ANSYS figures) and
        ``p_joint``/``stage`` details.
    """
    pj = p_joint_fea(p, mesh_size=mesh_size, notch_size=notch_size, progress=progress)
    dp = p_joint_fea(p, mesh_size=mesh_size, notch_size=notch_size, which="double_parallelogram",
                     progress=progress)
    st = stage_fea(p, mesh_size=mesh_size, notch_size=notch_size, platform_wall=platform_wall,
                   keep=keep, progress=progress)
    out = {
        "p_joint_compliance_um_per_N": pj["compliance_um_per_N"],
        "p_joint_cross_axis_pct": pj["cross_axis_pct"],
        "double_parallelogram_compliance_um_per_N": dp["compliance_um_per_N"],
        "double_parallelogram_cross_axis_pct": dp["cross_axis_pct"],
        "double_four_bar_stiffness_ratio": dp["compliance_um_per_N"] / pj["compliance_um_per_N"],
    }
    for k in ("input_compliance_um_per_N", "displacement_loss_pct", "output_compliance_um_per_N",
              "rotational_compliance_mrad_per_Nm", "crosstalk_pct", "max_von_mises_MPa_at_100N",
              "mode_frequencies_hz", "mode_shapes", "mode_frequencies_with_pzt_hz",
              "input_decoupling", "jacobian", "n_elements"):
        out[k] = st[k]
    out["n_elements_p_joint"] = pj["n_elements"]
    out["mesh_size_mm"] = mesh_size * 1e3
    out["notch_size_mm"] = (mesh_size / 8.0 if notch_size is None else notch_size) * 1e3
    out["analytic"] = _analytic(p, formula, st["masses_g"],
                                stem_width=st["geometry_mm"]["stem_width_mm"] * 1e-3)
    out["thesis_fea"] = dict(THESIS_FEA)
    out["p_joint"] = pj
    out["double_parallelogram"] = dp
    out["stage"] = {k: v for k, v in st.items() if k not in out or k == "n_elements"}
    out["seconds"] = pj["seconds"] + dp["seconds"] + st["seconds"]["total"]
    if keep:
        out["_fields"] = st.pop("_fields")
        out["stage"].pop("_fields", None)
    return out


def with_geometry(p: FlexureStageParams, **changes: float) -> FlexureStageParams:
    """A copy of ``p`` with some geometry fields replaced.

    Parameters
    ----------
    p : FlexureStageParams
    **changes : float
        Geometry field -> new value (SI).
    """
    return dataclasses.replace(p, geometry=dataclasses.replace(p.geometry, **changes))
