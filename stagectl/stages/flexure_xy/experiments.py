"""Compliant 4-PP XY flexure stage: compliance model, Lagrange dynamics and PSO design
(Huang 2011, chapters 3-6), compared with the thesis's numbers.

Every stagectl value is computed in the run from the geometry and material through
the compliance-matrix method.  One quantity is calibrated: the platform mass (the
thesis does not give the platform's size), set so that the prototype's first
natural frequency is the thesis's 719.49 Hz; that row therefore checks the
calibration, not a prediction.  The PSO optimum (its t and frequency) is a
prediction: the same fixed platform mass, new dimensions.
"""

from __future__ import annotations

import numpy as np

from ...io import save_figure
from .design import optimize_ipopt, optimize_pso
from .dynamics import consistent_mass_matrix, lagrange_model
from ...mechanics.hinges import hinge_compliance
from .summary import flexure_summary, geometry_sensitivity
from .params import load_flexure
from ...report import ExperimentContext, ExperimentResult, Row

__all__ = ["TITLE", "run"]

TITLE = "Compliant 4-PP XY flexure stage: compliance, dynamics, PSO design (Huang 2011 ch. 3-6)"


def _within(value: float, ref: float, rel: float) -> bool:
    return abs(value - ref) <= rel * abs(ref)


def run(ctx: ExperimentContext) -> ExperimentResult:
    p, _ = load_flexure()
    ctx.progress("flexure: compliance model")
    s = flexure_summary(p)
    s_exact = flexure_summary(p, formula="exact")
    J = np.asarray(s["jacobian"])
    j_dev = float(np.max(np.abs(J - np.eye(2))))
    f1 = s["natural_frequencies_hz"][0]
    g = p.geometry
    Ct = hinge_compliance(p.material.E, g.w, g.r, g.t, formula="yong2008")
    Ce = hinge_compliance(p.material.E, g.w, g.r, g.t, formula="exact")

    lm = lagrange_model(p)
    Mc = consistent_mass_matrix(p)
    f1_consistent = float(np.sqrt(np.min(np.real(np.linalg.eigvals(np.linalg.solve(Mc, lm.K)))))
                          / (2 * np.pi))

    sens = geometry_sensitivity(p)["range"]
    k_lo, k_hi = sens["input_stiffness_N_per_um"]
    rc_lo, rc_hi = sens["rotational_compliance_mrad_per_Nm"]

    ctx.progress("flexure: PSO dimension optimisation")
    # the full section 5.2 swarm takes about a second, so quick runs use it too
    pso = optimize_pso(p, rng=np.random.default_rng(ctx.seed),
                       progress=lambda it, best: ctx.progress(f"  PSO {it}: {best:.3f} Hz"))
    ctx.progress("flexure: IPOPT check")
    ipopt = optimize_ipopt(p, pso.x)
    r_mm, t_mm, l1_mm, l2_mm = (float(v) * 1e3 for v in pso.x)

    rows = [
        Row("input stiffness (prototype)", 4.85, s["input_stiffness_N_per_um"], "N/um",
            "within 5 %", _within(s["input_stiffness_N_per_um"], 4.85, 0.05),
            "thesis section 5.2 (compliance model)"),
        Row("input compliance", 0.206, s["input_compliance_um_per_N"], "um/N", "within 5 %",
            _within(s["input_compliance_um_per_N"], 0.206, 0.05), "thesis 6.2 (FEA: 0.225)"),
        Row("first natural frequency", 719.49, f1, "Hz", "calibrated", None,
            "CALIBRATED: platform mass set to give 719.49 Hz (FEA 720.52); not a prediction"),
        Row("first natural frequency, consistent mass", 719.49, f1_consistent, "Hz", "within 3 %",
            _within(f1_consistent, 719.49, 0.03),
            "mass from the compliance model's mode shapes instead of eq 4-12's velocity factors"),
        Row("Jacobian max |J - I|", 0.0, j_dev, "1", "<= 0.01", j_dev <= 0.01,
            "thesis eq 3-57: J ~ I"),
        Row("double four-bar P joint compliance", 0.818, s["p_joint_compliance_um_per_N"], "um/N",
            "within 5 %", _within(s["p_joint_compliance_um_per_N"], 0.818, 0.05),
            "thesis 6.1 (FEA 0.808)"),
        Row("double four-bar / double parallelogram stiffness", 4.0,
            s["double_four_bar_stiffness_ratio"], "1", "3.5 .. 4.5",
            3.5 <= s["double_four_bar_stiffness_ratio"] <= 4.5, "thesis 6.1 FEA: about four times"),
        Row("output compliance (y)", 0.205, s["output_compliance_um_per_N"], "um/N", "within 5 %",
            _within(s["output_compliance_um_per_N"], 0.205, 0.05), "thesis 6.2 (FEA 0.218)"),
        Row("output rotational compliance", 0.0397, s["rotational_compliance_mrad_per_Nm"],
            "mrad/(N m)", "", None, "depends on the assumed chain spacing/offsets (Fig 5.1 lost)"),
        Row("input stiffness, assumed geometry x0.5..x1.5", 4.85, f"{k_lo:.3f} .. {k_hi:.3f}",
            "N/um", "all within 5 %", _within(k_lo, 4.85, 0.05) and _within(k_hi, 4.85, 0.05),
            "chain offset/spacing, joint offsets, block size each scaled"),
        Row("rotational compliance, assumed geometry x0.5..x1.5", 0.0397,
            f"{rc_lo:.4f} .. {rc_hi:.4f}", "mrad/(N m)", "", None,
            "mostly set by the chain spacing d (about 1/d^2)"),
        Row("max hinge stress at f = [100, 100] N", 48.2, s["stress_at_100N_MPa"], "MPa", "", None,
            f"thesis FEA; eq 3-60 with theta = D/l (eq 3-62); with D/(l+2r): "
            f"{s['stress_at_100N_centre_arm_MPa']:.1f} MPa"),
        Row("workspace at 71.7 V (eq 3-59)", "19.2 x 18.8", s["workspace_at_reachable_voltage_um"][0],
            "um", "", None, "thesis 8.2 measured open loop; stagectl: nominal PZT travel, linear"),
        Row("crosstalk (Jacobian off-diagonal)", "< 1 % (FEA)", s["crosstalk"], "1", "", None,
            "zero by the model's exact symmetry (FEA/experiment see machining asymmetry)"),
        Row("hinge C_th empirical / exact (t/r = 0.335)", 1.12, float(Ct[2, 2] / Ce[2, 2]), "1",
            "within 2 %", _within(float(Ct[2, 2] / Ce[2, 2]), 1.12, 0.02),
            "exact about 11 % stiffer"),
        Row("PSO optimum t", 0.678, t_mm, "mm", "within 2 %", _within(t_mm, 0.678, 0.02),
            "thesis 5.2; input-stiffness constraint active"),
        Row("PSO optimum r, l1, l2", "2, 5, 5", f"{r_mm:.3f}, {l1_mm:.3f}, {l2_mm:.3f}", "mm",
            "at the lower bounds", bool(np.allclose([r_mm, l1_mm, l2_mm], [2, 5, 5], atol=1e-3)),
            ""),
        Row("PSO optimum frequency", 730.27, pso.frequency_hz, "Hz", "within 3 %",
            _within(pso.frequency_hz, 730.27, 0.03), "prediction with the calibrated platform mass"),
        Row("IPOPT optimum frequency", None, ipopt.frequency_hz, "Hz", "PSO within 0.05 Hz",
            abs(ipopt.frequency_hz - pso.frequency_hz) <= 0.05, ipopt.message),
        Row("PSO iterations", 1598, pso.iterations, "", "", None, pso.message),
        Row("input stiffness, exact hinge formulas", None, s_exact["input_stiffness_N_per_um"],
            "N/um", "", None, "Euler-Bernoulli C_th (stiffer than eq 3-21)"),
    ]
    values = {
        "input_stiffness_N_per_um": s["input_stiffness_N_per_um"],
        "input_compliance_um_per_N": s["input_compliance_um_per_N"],
        "output_compliance_um_per_N": s["output_compliance_um_per_N"],
        "rotational_compliance_mrad_per_Nm": s["rotational_compliance_mrad_per_Nm"],
        "p_joint_compliance_um_per_N": s["p_joint_compliance_um_per_N"],
        "double_four_bar_stiffness_ratio": s["double_four_bar_stiffness_ratio"],
        "jacobian": s["jacobian"],
        "natural_frequencies_hz": s["natural_frequencies_hz"],
        "natural_frequency_consistent_mass_hz": f1_consistent,
        "equivalent_mass_g": float(lm.M[0, 0]) * 1e3,
        "consistent_mass_g": float(Mc[0, 0]) * 1e3,
        "max_stress_MPa": s["max_stress_MPa"],
        "stress_at_100N_MPa": s["stress_at_100N_MPa"],
        "workspace_um": s["workspace_um"],
        "workspace_at_reachable_voltage_um": s["workspace_at_reachable_voltage_um"],
        "platform_mass_g": g.platform_mass * 1e3,
        "calibrated": "geometry.platform_mass",
        "exact_input_stiffness_N_per_um": s_exact["input_stiffness_N_per_um"],
        "exact_natural_frequency_hz": s_exact["natural_frequencies_hz"][0],
        "assumed_geometry_ranges": sens,
        "pso": pso.as_dict(p),
        "ipopt": ipopt.as_dict(p),
    }
    res = ExperimentResult(name="flexure", title=TITLE, rows=rows, values=values,
                           notes="Calibrated: geometry.platform_mass (719.49 Hz row). Assumed "
                                 "geometry (model file): chain offset/spacing, joint offsets, "
                                 "driving block size, damping ratio.")
    if ctx.out_dir is not None:
        from .plots import (plot_frequency_maps, plot_hinge_formulas,
                                       plot_pso_convergence)

        ctx.progress("flexure: figures")
        n = 12 if ctx.quick else 30
        res.plots.append(save_figure(plot_frequency_maps(p, n=n), ctx.plot_path("flexure_fig5_2.png")))
        res.plots.append(save_figure(plot_pso_convergence(pso, reference=ipopt),
                                     ctx.plot_path("flexure_fig5_3.png")))
        res.plots.append(save_figure(plot_hinge_formulas(p.material.E, g.w, g.r, n=12 if ctx.quick else 30),
                                     ctx.plot_path("flexure_hinges.png")))
    return res
