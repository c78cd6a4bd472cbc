"""One-call summary of the 4-PP stage model, in the units of the CLI and reports.

:func:`flexure_summary` evaluates the compliance model (chapter 3), the limits
(section 3.4) and the Lagrange model (chapter 4) for one parameter set and returns a
flat dict (um/N, N/um, mrad/(N m), Hz, MPa, um) used by ``stagectl flexure`` and the
``flexure`` experiment.
"""

from __future__ import annotations

import math

import numpy as np

from .params import FlexureStageParams
from .dynamics import consistent_mass_matrix, lagrange_model
from .limits import design_check, hinge_bending_stress
from .mechanisms import double_parallelogram, stage_compliance

__all__ = ["flexure_summary", "geometry_sensitivity", "ASSUMED_GROUPS"]


def flexure_summary(p: FlexureStageParams, *, formula: str = "yong2008",
                    voltage: float | None = None, force: str = "operating",
                    on_range: str = "raise") -> dict:
    """Every headline number of the stage model (numbers in CLI units).

    Parameters
    ----------
    p : FlexureStageParams
    formula : str
        Hinge formula set (:mod:`stagectl.mechanics.hinges`).
    voltage : float, optional
        PZT drive voltage for the workspace and stresses [V] (rated maximum default).
    force : {"operating", "blocking"}
        ``f_max`` of the axial limits (:mod:`.limits`).
    on_range : {"raise", "warn", "ignore"}
        Handling of t/r outside the formula set's validity range.

    Examples
    --------
    >>> from stagectl.stages.flexure_xy.params import load_flexure
    >>> s = flexure_summary(load_flexure()[0])
    >>> round(s["input_stiffness_N_per_um"], 2), round(s["p_joint_compliance_um_per_N"], 3)
    (4.81, 0.818)
    """
    g, m = p.geometry, p.material
    st = stage_compliance(p, formula=formula, on_range=on_range)
    lm = lagrange_model(p, formula=formula, on_range=on_range)
    chk = design_check(p, st, voltage=voltage, force=force)
    chk_reach = design_check(p, st, voltage=min(p.pzt.reachable_voltage, p.pzt.max_voltage),
                             force=force)
    dp = double_parallelogram(st.hinge, g.l1, g.r, g.chain_spacing, g.chain_offset)
    c_dfb = st.p_joint_compliance
    # PZT-loaded first mode: the PZT stiffness in parallel with the stage's
    k_loaded = st.input_stiffness + p.pzt.stiffness
    f_loaded = math.sqrt(k_loaded / lm.M[0, 0]) / (2 * math.pi)
    # hinge stress at the FEA load case of section 6.2 (f = [100, 100] N)
    d100 = 100.0 * float(st.input_compliance[1, 1])
    s100 = float(hinge_bending_stress(m.E, g.r, g.t, d100 / min(g.l1, g.l2))) / 1e6
    s100c = float(hinge_bending_stress(m.E, g.r, g.t, d100 / (min(g.l1, g.l2) + 2 * g.r))) / 1e6
    Mc = consistent_mass_matrix(p, formula=formula)
    lam_c = np.real(np.linalg.eigvals(np.linalg.solve(Mc, lm.K)))
    h = st.hinge
    return {
        "formula": formula,
        "hinge": {"C_x_Fx_m_per_N": float(h[0, 0]), "C_y_Fy_m_per_N": float(h[1, 1]),
                  "C_y_Mz_per_N": float(h[1, 2]), "C_theta_Mz_rad_per_Nm": float(h[2, 2]),
                  "t_over_r": g.t / g.r},
        "input_stiffness_N_per_um": st.input_stiffness / 1e6,
        "input_compliance_um_per_N": float(st.input_compliance[1, 1]) * 1e6,
        "input_compliance_matrix_um_per_N": (st.input_compliance_assembled * 1e6).tolist(),
        "output_compliance_um_per_N": float(st.output[1, 1]) * 1e6,
        "output_compliance_matrix": {"x_um_per_N": float(st.output[0, 0]) * 1e6,
                                     "y_um_per_N": float(st.output[1, 1]) * 1e6,
                                     "theta_mrad_per_Nm": float(st.output[2, 2]) * 1e3},
        "rotational_compliance_mrad_per_Nm": float(st.output[2, 2]) * 1e3,
        "p_joint_compliance_um_per_N": c_dfb * 1e6,
        "double_parallelogram_compliance_um_per_N": float(dp[0, 0]) * 1e6,
        "double_four_bar_stiffness_ratio": float(dp[0, 0]) / c_dfb,
        "jacobian": st.jacobian.tolist(),
        "jacobian_thesis_eq_3_51": st.jacobian_thesis,
        "crosstalk": st.crosstalk,
        "natural_frequencies_hz": lm.frequencies_hz.tolist(),
        "natural_frequencies_consistent_mass_hz": sorted((np.sqrt(lam_c) / (2 * math.pi)).tolist()),
        "pzt_loaded_frequency_hz": f_loaded,
        "equivalent_mass_g": float(lm.M[0, 0]) * 1e3,
        "masses_g": {"transverse_links": float(lm.masses.link_transverse) * 1e3,
                     "vertical_links": float(lm.masses.link_vertical) * 1e3,
                     "driving_block": float(lm.masses.driving_block) * 1e3,
                     "platform": float(lm.masses.platform) * 1e3},
        "max_stress_MPa": chk.max_stress / 1e6,
        "stress_MPa": {"bending_transverse": chk.stress_transverse / 1e6,
                       "bending_vertical": chk.stress_vertical / 1e6,
                       "axial": chk.axial_stress / 1e6,
                       "allowable": chk.allowable_stress / 1e6},
        "stress_at_100N_MPa": s100,
        "stress_at_100N_centre_arm_MPa": s100c,
        "axial_load_N": chk.axial_load,
        "max_force_N": chk.max_force,
        "critical_load_N": chk.critical_load,
        "workspace_um": [chk.stroke * 1e6, chk.stroke * 1e6],
        "workspace_voltage_V": chk.voltage,
        "workspace_at_reachable_voltage_um": [chk_reach.stroke * 1e6, chk_reach.stroke * 1e6],
        "reachable_voltage_V": chk_reach.voltage,
        "constraints": chk.constraints,
        "active_constraints": chk.active,
        "feasible": chk.feasible,
        "hinge_matrix_positive_definite": bool(np.all(np.linalg.eigvalsh(h) > 0)),
    }


#: Assumed geometry varied by :func:`geometry_sensitivity` (groups scaled together).
ASSUMED_GROUPS = {
    "chain_offset": ("chain_offset",),
    "chain_spacing": ("chain_spacing",),
    "joint_offsets": ("transverse_joint_offset", "vertical_joint_offset"),
    "driving_block": ("driving_block_length", "driving_block_width"),
}


def geometry_sensitivity(p: FlexureStageParams, *, factors=(0.5, 1.5),
                         formula: str = "yong2008") -> dict:
    """How the headline numbers move when each assumed dimension is scaled.

    Each group of :data:`ASSUMED_GROUPS` is multiplied by each factor (the others
    and the platform mass fixed).  Returns ``{group: {factor: {input_stiffness_N_per_um,
    jacobian_yy, rotational_compliance_mrad_per_Nm, natural_frequency_hz}}}`` plus
    ``"range"``: the min and max of each quantity over all variations.
    """
    import dataclasses

    out: dict = {}
    seen: dict[str, list[float]] = {}
    for group, fields in ASSUMED_GROUPS.items():
        out[group] = {}
        for fac in factors:
            g = dataclasses.replace(p.geometry, **{f: getattr(p.geometry, f) * fac for f in fields})
            q = dataclasses.replace(p, geometry=g)
            st = stage_compliance(q, formula=formula)
            f1 = float(lagrange_model(q, formula=formula).frequencies_hz[0])
            row = {"input_stiffness_N_per_um": st.input_stiffness / 1e6,
                   "jacobian_yy": float(st.jacobian[1, 1]),
                   "rotational_compliance_mrad_per_Nm": float(st.output[2, 2]) * 1e3,
                   "natural_frequency_hz": f1}
            out[group][f"x{fac:g}"] = row
            for k, v in row.items():
                seen.setdefault(k, []).append(v)
    out["range"] = {k: [min(v), max(v)] for k, v in seen.items()}
    return out
