"""The 4-PP flexure stage: thesis numbers, spring model vs global assembly, Lagrange
model, limits, plant, model file, CLI and experiment."""

import dataclasses
import json
import math

import control as ct
import numpy as np
import pytest

from stagectl.cli import main
from stagectl.errors import ModelFileError, StagectlInputError
from stagectl.stages.flexure_xy.dynamics import (calibrate_platform_mass, consistent_mass_matrix,
                                        lagrange_model)
from stagectl.mechanics.hinges import FORMULA_SETS
from stagectl.stages.flexure_xy.limits import (buckling_load, design_check, paros_weisbord_f,
                                       pzt_output_displacement)
from stagectl.stages.flexure_xy.mechanisms import assemble_stage, stage_compliance, stage_core
from stagectl.stages.flexure_xy.params import load_flexure
from stagectl.stages.flexure_xy.plants import flexure_xy_stage
from stagectl.report import ExperimentContext


@pytest.fixture(scope="module")
def params():
    return load_flexure()[0]


@pytest.fixture(scope="module")
def stage(params):
    return stage_compliance(params)


def _rel(a, b):
    return abs(a - b) / abs(b)


# (quantity, thesis value, tolerance) - Huang 2011 sections 5.2, 6.1, 6.2 (compliance-model
# values).  Predicted, not calibrated: they follow from the geometry and the hinge formulas
# (the platform mass, the one calibrated quantity, does not enter).  Measured differences:
# -0.89 %, +0.99 %, +0.90 %, -0.04 %; the tolerances stay close to them
THESIS_ROWS = [
    ("input_stiffness_N_per_um", 4.85, 0.015),          # section 5.2 / 8.1
    ("input_compliance_um_per_N", 0.206, 0.015),         # section 6.2
    ("output_compliance_um_per_N", 0.205, 0.015),        # section 6.2
    ("p_joint_compliance_um_per_N", 0.818, 0.002),       # section 6.1
]


@pytest.mark.parametrize("name,ref,tol", THESIS_ROWS)
def test_thesis_compliance_values(stage, name, ref, tol):
    got = {"input_stiffness_N_per_um": stage.input_stiffness / 1e6,
           "input_compliance_um_per_N": stage.input_compliance[1, 1] * 1e6,
           "output_compliance_um_per_N": stage.output[1, 1] * 1e6,
           "p_joint_compliance_um_per_N": stage.p_joint_compliance * 1e6}[name]
    assert _rel(got, ref) <= tol


def test_jacobian_within_one_percent_of_identity(stage):
    # thesis eq 3-57: J ~ I
    assert np.max(np.abs(stage.jacobian - np.eye(2))) <= 0.01
    assert stage.jacobian[1, 1] == pytest.approx(stage.jacobian_thesis, rel=1e-9)   # eq 3-51


def test_platform_mass_calibration_round_trip(params):
    # a calibration, not a prediction: the platform mass is chosen so that the model gives
    # the thesis's 719.49 Hz (section 5.2).  Round trip: the mass that calibrates to the
    # model's own frequency is the stored mass
    f = lagrange_model(params).frequencies_hz
    assert f[0] == pytest.approx(f[1], rel=1e-9)             # symmetric stage: X = Y
    assert calibrate_platform_mass(params, f[0]) == pytest.approx(
        params.geometry.platform_mass, rel=1e-6)
    # and the stored mass is the calibration to 719.49 Hz rounded to 4 digits (0.2152 kg;
    # measured 0.215219), so the frequency is 719.49 Hz within that rounding (f ~ m^-1/2)
    assert calibrate_platform_mass(params, 719.49) == pytest.approx(
        params.geometry.platform_mass, abs=0.5e-4)
    assert f[0] == pytest.approx(719.49, rel=0.5 * 0.5e-4 / params.geometry.platform_mass)


def test_eq_4_12_mass_against_consistent_mass(params, stage):
    # cross-path: the mass from the assembly's static mode shapes (every body and link
    # moving as the compliance model says) vs eq 4-12's velocity factors (1 or 1/3).
    # They differ by the Jacobian's 0.9 % shortfall (platform term ~ J^2).
    M = lagrange_model(params).M
    Mc = consistent_mass_matrix(params)
    assert np.allclose(Mc, np.diag(np.diag(Mc)), atol=1e-9 * Mc[0, 0])
    assert Mc[0, 0] < M[0, 0]
    assert _rel(Mc[0, 0], M[0, 0]) < 0.02
    m_p = params.geometry.platform_mass
    # measured 4.3 % apart (the links' share of the difference)
    assert M[0, 0] - Mc[0, 0] == pytest.approx(m_p * (1 - stage.jacobian[1, 1] ** 2), rel=0.06)


@pytest.mark.parametrize("formula", FORMULA_SETS)
def test_spring_model_equals_global_assembly(params, formula):
    s = stage_compliance(params, formula=formula)
    # input compliance: thesis spring model (Figs 3.7, 3.8; eq 3-42) vs 15-DOF assembly
    assert np.allclose(s.input_compliance_assembled, s.input_compliance, rtol=1e-8,
                       atol=1e-9 * s.input_compliance[0, 0])
    # output compliance: eq 3-36 vs the assembly's platform block
    g = params.geometry
    from stagectl.mechanics.hinges import hinge_compliance
    parts = stage_core(hinge_compliance(params.material.E, g.w, g.r, g.t, formula=formula),
                       g.r, g.l1, g.l2, chain_offset=g.chain_offset, chain_spacing=g.chain_spacing,
                       transverse_joint_offset=g.transverse_joint_offset,
                       vertical_joint_offset=g.vertical_joint_offset)
    K, _ = assemble_stage(parts, g.vertical_joint_offset)
    # off-diagonal terms are round-off (1e-22): a floor 1e-9 of the diagonal, not numpy's 1e-8
    assert np.allclose(np.linalg.inv(K)[:3, :3], s.output, rtol=1e-7, atol=1e-9 * s.output[0, 0])


@pytest.mark.parametrize("formula", FORMULA_SETS)
def test_stage_matrices_symmetric_positive_definite(params, formula):
    s = stage_compliance(params, formula=formula)
    for C in (s.transverse_joint, s.vertical_joint, s.limb, s.output, s.input_point):
        assert np.allclose(C, C.T, rtol=1e-8, atol=1e-10 * abs(C).max())
        assert np.all(np.linalg.eigvalsh(0.5 * (C + C.T)) > 0)


def test_symmetric_stage_has_no_crosstalk_and_no_rotation(stage):
    assert stage.crosstalk < 1e-9
    assert np.all(np.abs(stage.platform_rotation_per_input) < 1e-9)


def test_exact_hinges_make_the_stage_stiffer(params, stage):
    s = stage_compliance(params, formula="exact")
    assert s.input_stiffness > stage.input_stiffness * 1.05


# eq 3-59 / 3-69 / 3-61 reference values
def test_limit_formulas():
    assert pzt_output_displacement(20e-6, 50e6, 0.0) == pytest.approx(20e-6)
    assert pzt_output_displacement(20e-6, 50e6, 50e6) == pytest.approx(10e-6)
    assert pzt_output_displacement(20e-6, 50e6, 0.0, 50.0) == pytest.approx(19e-6)
    # P_cr = pi^2 E w t^3 / (192 r^2) (DESIGN.md)
    assert buckling_load(71.7e9, 0.01, 2e-3, 0.67e-3) == pytest.approx(
        math.pi ** 2 * 71.7e9 * 0.01 * 0.67e-3 ** 3 / (192 * 4e-6), rel=1e-12)
    b = np.array([0.05, 0.1, 0.2, 0.5])
    assert np.all(np.diff(paros_weisbord_f(b)) < 0)


@pytest.mark.parametrize("r,t", [(2e-3, 0.67e-3), (2e-3, 0.2e-3), (5e-3, 2e-3), (3e-3, 0.3e-3)])
def test_stress_formula_consistent_with_exact_compliance(r, t):
    # eq 3-61: 3 f(beta) / (2 E w r^2) equals the Wu & Zhou exact rotational compliance
    # (two independent closed forms of one integral); eq 3-60 is then the nominal
    # bending stress 6 M / (w t^2) times (1 + beta)^(9/20)
    from stagectl.mechanics.hinges import rotational_compliance_exact
    from stagectl.stages.flexure_xy.limits import hinge_bending_stress
    E, w, theta = 71.7e9, 0.01, 2e-3
    beta = t / (2 * r)
    c = rotational_compliance_exact(E, w, r, t)
    assert 3 * paros_weisbord_f(beta) / (2 * E * w * r ** 2) == pytest.approx(c, rel=1e-12, abs=0)
    M = theta / c
    assert hinge_bending_stress(E, r, t, theta) == pytest.approx(
        (1 + beta) ** 0.45 * 6 * M / (w * t ** 2), rel=1e-12)


def test_prototype_limits(params, stage):
    c = design_check(params, stage)
    assert c.feasible
    assert c.stroke == pytest.approx(20e-6 * 50e6 / (50e6 + stage.input_stiffness), rel=1e-12, abs=0)
    assert c.stress_transverse < c.allowable_stress
    cb = design_check(params, stage, force="blocking")
    assert cb.max_force == 1500.0 and cb.axial_load > c.axial_load
    with pytest.raises(StagectlInputError, match="voltage"):
        design_check(params, stage, voltage=80.0)


def test_plant_signals_and_static_gain(params, stage):
    sys = flexure_xy_stage(params)
    assert sys.input_labels == ["d_x", "d_y"]
    assert sys.output_labels == ["x", "y", "v_x", "v_y"]
    assert sys.state_labels == ["d_ix", "d_iy", "v_ix", "v_iy"]
    assert sys.isctime()
    kp, kin = params.pzt.stiffness, stage.input_stiffness
    g = ct.dcgain(sys)
    assert g[1, 1] == pytest.approx(stage.jacobian[1, 1] * kp / (kp + kin), rel=1e-9)
    assert abs(g[0, 1]) < 1e-9
    M = lagrange_model(params).M[0, 0]
    wn = np.abs(sys.poles())
    assert np.allclose(wn, math.sqrt((kin + kp) / M), rtol=1e-9)
    zeta = -sys.poles().real / wn
    assert np.allclose(zeta, params.damping_ratio, rtol=1e-9)


def test_plant_force_drive_and_damping(params, stage):
    sys = flexure_xy_stage(params, drive="force", damping_ratio=0.05)
    assert sys.input_labels == ["f_x", "f_y"]
    g = ct.dcgain(sys)
    assert g[1, 1] == pytest.approx(stage.jacobian[1, 1] * stage.input_compliance[1, 1], rel=1e-9, abs=0)
    assert np.allclose(np.abs(sys.poles()) / (2 * math.pi), lagrange_model(params).frequencies_hz[0])
    assert np.allclose(-sys.poles().real / np.abs(sys.poles()), 0.05)
    for bad in (-0.1, 1.0, float("nan")):
        with pytest.raises(StagectlInputError, match="damping_ratio"):
            flexure_xy_stage(params, damping_ratio=bad)


@pytest.mark.parametrize("field,value,match", [
    ("t", 5e-3, "exceeds 2r"),
    ("t", 0.05e-3, "t/r = 0.025"),
])
def test_bad_dimensions(params, field, value, match):
    q = dataclasses.replace(params, geometry=dataclasses.replace(params.geometry, **{field: value}))
    with pytest.raises(StagectlInputError, match=match):
        stage_compliance(q)


@pytest.mark.parametrize("field,value,match", [
    ("l1", 0.0, r"FlexureGeometry.l1 = 0 m must be > 0"),
    ("l2", -1e-3, r"FlexureGeometry.l2 = -0.001 m must be > 0"),
    ("r", 0.0, r"FlexureGeometry.r = 0 m must be > 0"),
])
def test_non_positive_dimension_refused_when_built(params, field, value, match):
    # the schema validates on every construction path, not only in the model loader
    with pytest.raises(StagectlInputError, match=match):
        dataclasses.replace(params.geometry, **{field: value})


def _write_model(tmp_path, old, new):
    from stagectl.params._loader import bundled_model_path

    text = bundled_model_path("flexure_xy.toml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "m.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


@pytest.mark.parametrize("old,new,match", [
    ('[geometry.t]\nvalue = 0.67', '[geometry.t]\nvalue = 4.5', "geometry.t.*exceeds 2r"),
    ('[geometry.r]\nvalue = 2.0', '[geometry.r]\nvalue = -2.0', "geometry.r.*must be > 0"),
    ('[geometry.w]\nvalue = 10.0\nunit = "mm"', '[geometry.w]\nvalue = 10.0\nunit = "s"',
     "geometry.w.*not a m quantity"),
])
def test_bad_model_file(tmp_path, old, new, match):
    with pytest.raises(ModelFileError, match=match):
        load_flexure(_write_model(tmp_path, old, new))


def test_cli_flexure_json(capsys):
    assert main(["flexure", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("input_stiffness_N_per_um", "input_compliance_um_per_N", "output_compliance_um_per_N",
                "rotational_compliance_mrad_per_Nm", "p_joint_compliance_um_per_N", "jacobian",
                "natural_frequencies_hz", "max_stress_MPa", "workspace_um"):
        assert key in d
    assert _rel(d["input_stiffness_N_per_um"], 4.85) <= 0.05
    assert main(["flexure", "--json", "--hinge-formula", "exact"]) == 0
    e = json.loads(capsys.readouterr().out)
    assert e["formula"] == "exact" and e["input_stiffness_N_per_um"] > d["input_stiffness_N_per_um"]


def test_cli_errors(capsys, tmp_path):
    assert main(["flexure", "--voltage", "-3"]) == 2
    assert "voltage" in capsys.readouterr().err
    bad = _write_model(tmp_path, '[geometry.t]\nvalue = 0.67', '[geometry.t]\nvalue = 0.05')
    assert main(["flexure", "--model", str(bad)]) == 2
    assert "t/r" in capsys.readouterr().err
    with pytest.raises(SystemExit, match="^2$"):
        main(["flexure", "--hinge-formula", "nonsense"])
    assert "invalid choice: 'nonsense'" in capsys.readouterr().err


def test_cli_design_flexure(capsys):
    assert main(["design", "flexure", "--json", "--quiet"]) == 0
    d = json.loads(capsys.readouterr().out)
    for key in ("r_mm", "t_mm", "l1_mm", "l2_mm", "natural_frequency_hz", "input_stiffness_N_per_um",
                "active_constraints"):
        assert key in d
    assert "input_stiffness" in d["active_constraints"]
    # thesis section 5.2: 0.678 mm; predicted (the PSO optimum of the model; measured
    # 0.681 mm)
    assert d["t_mm"] == pytest.approx(0.678, rel=0.01)
    assert abs(d["pso_vs_ipopt_frequency_difference_hz"]) < 0.05


def test_cli_design_reports_infeasible(capsys, tmp_path):
    bad = _write_model(tmp_path, '[design.stiffness_ratio]\nvalue = 0.10',
                       '[design.stiffness_ratio]\nvalue = 0.0001')
    assert main(["design", "flexure", "--json", "--quiet", "--max-iterations", "100",
                 "--model", str(bad)]) == 1
    out = capsys.readouterr()
    d = json.loads(out.out)
    assert d["feasible"] is False
    assert "INFEASIBLE" in out.err and "input_stiffness" in out.err


def test_experiment_quick(tmp_path):
    from stagectl.stages.flexure_xy.experiments import run

    res = run(ExperimentContext(out_dir=tmp_path, quick=True, verbose=False))
    by_name = {r.quantity: r for r in res.rows}
    # the calibrated frequency row carries no verdict; the consistent-mass one is a prediction
    assert by_name["first natural frequency"].met is None
    for q in ("input stiffness (prototype)", "first natural frequency, consistent mass",
              "Jacobian max |J - I|",
              "double four-bar / double parallelogram stiffness", "PSO optimum t",
              "input stiffness, assumed geometry x0.5..x1.5", "PSO optimum frequency"):
        assert by_name[q].met, q
    assert len(res.plots) == 3 and all(p.exists() for p in res.plots)
    json.dumps(res.values)
