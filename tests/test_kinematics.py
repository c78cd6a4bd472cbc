"""Constant-Jacobian stage: kinematics, reachability, errors, 3RRR model file (seed 002)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from stagectl.errors import ModelFileError, StagectlInputError
from stagectl.kinematics import ConstantJacobianStage, central_slice
from stagectl.stages.rrr.stage import rrr_stages
from stagectl.stages.rrr.params import load_rrr
from stagectl.params._loader import bundled_model_path

UM = 1e-6


@pytest.fixture(scope="module")
def stages():
    return rrr_stages(load_rrr()[0])


# ---------------------------------------------------------------- paper values
# (case, actuator elongations [µm], expected pose (x µm, y µm, γ µrad), tolerance)
# Seed 002, eq (1)-(2) and section 5: Δl = (5, 5, 5) µm is the centre of the workspace,
# γ = -900 µrad (theoretical), -382 µrad (experimental); the paper rounds, the exact
# products are 15·(-59.96) = -899.4 and 5·(-25.433 - 24.975 - 26.073) = -382.405.
# These are round trips of the input (the model file's Jacobians are the paper's), not
# predictions: the paper's γ values are the same products, so they are checked exactly.
FORWARD_CASES = [
    ("theoretical", (5, 5, 5), (0.0, 0.0, -899.4), 1e-9),
    ("experimental", (5, 5, 5), (0.52, 0.8815, -382.405), 1e-9),
    # one actuator at a time: the columns of J (eq 2) times 10 µm
    ("theoretical", (10, 0, 0), (19.05, -26.18, -599.6), 1e-9),
    ("experimental", (0, 0, 10), (7.34, 13.61, -260.73), 1e-9),
]


@pytest.mark.parametrize("name, l_um, pose, tol", FORWARD_CASES)
def test_forward_paper_jacobians(stages, name, l_um, pose, tol):
    p = stages[name].forward(np.array(l_um) * UM) * 1e6
    np.testing.assert_allclose(p, pose, atol=tol)


# ---------------------------------------------------------------- round trips
def _stage_cases():
    rng = np.random.default_rng(6)
    p, _ = load_rrr()
    out = [(j.name, j.value, p.lower, p.upper) for j in p.jacobians]
    # XY flexure stage (seed 000: J ≈ I, 2x2, < 5 % crosstalk), 20 µm strokes
    out.append(("xy_flexure", [[1.0, 0.03], [-0.02, 0.98]], [0, 0], [20 * UM, 20 * UM]))
    out.append(("random_3x3", rng.normal(size=(3, 3)), [-5 * UM] * 3, [5 * UM] * 3))
    return out


@pytest.mark.parametrize("name, J, lo, hi", _stage_cases(), ids=lambda v: v if isinstance(v, str) else "")
def test_forward_inverse_round_trip(name, J, lo, hi):
    st = ConstantJacobianStage(J, lo, hi, name=name)
    rng = np.random.default_rng(20141)
    l = st.lower + rng.random((200, st.n_actuators)) * st.stroke
    sol = st.inverse(st.forward(l))
    assert sol.method == "solve"
    np.testing.assert_allclose(sol.actuators, l, rtol=0, atol=1e-12 * st.stroke.max() * st.condition_number)
    assert np.all(sol.within_limits)
    assert np.all(st.reachable(st.forward(l)))
    # single-pose call returns single-pose shapes
    one = st.inverse(st.forward(l[0]))
    assert one.actuators.shape == (st.n_actuators,) and bool(one.within_limits)


def test_xy_identity_stage_is_its_own_inverse():
    st = ConstantJacobianStage(np.eye(2), [0, 0], [20 * UM, 20 * UM], outputs=["x", "y"])
    assert st.condition_number == pytest.approx(1.0)
    sol = st.inverse([3 * UM, 7 * UM])
    np.testing.assert_allclose(sol.actuators, [3 * UM, 7 * UM])
    assert not st.reachable([3 * UM, 20.01 * UM])


def test_redundant_stage_least_squares_minimum_norm():
    # 2 outputs, 3 actuators: minimum-norm l reproduces the pose exactly
    J = np.array([[1.0, 0.5, -0.2], [0.1, 1.0, 0.7]])
    st = ConstantJacobianStage(J, [-10 * UM] * 3, [10 * UM] * 3)
    p = np.array([2 * UM, -3 * UM])
    sol = st.inverse(p)
    assert sol.method == "lstsq"
    np.testing.assert_allclose(J @ sol.actuators, p, atol=1e-18)
    np.testing.assert_allclose(sol.actuators, np.linalg.pinv(J) @ p, atol=1e-18)


def test_overdetermined_stage_reports_residual():
    # 3 outputs, 2 actuators: a pose off the range of J has a residual and is unreachable
    J = np.array([[1.0, 0.0], [0.0, 1.0], [20.0, -20.0]])
    st = ConstantJacobianStage(J, [0, 0], [10 * UM] * 2, output_units=["m", "m", "rad"])
    on = st.forward([4 * UM, 6 * UM])
    sol = st.inverse(on)
    assert sol.method == "lstsq" and np.allclose(sol.residual, 0, atol=1e-18)
    assert st.reachable(on)
    off = on + np.array([0, 0, 1e-6])
    sol = st.inverse(off)
    # extent-weighted least squares: the 1 µrad misfit is spread over x, y and gamma
    ext = st.output_extent()
    assert np.abs(sol.residual / ext).max() > 1e-6
    w = 1 / ext
    np.testing.assert_allclose(sol.actuators, np.linalg.lstsq(J * w[:, None], off * w, rcond=None)[0])
    assert not st.reachable(off)


def test_ill_conditioned_square_uses_least_squares_and_reports_condition():
    J = np.diag([1.0, 1e-10])
    st = ConstantJacobianStage(J, [0, 0], [1.0, 1.0])
    assert st.condition_number == pytest.approx(1e10)
    sol = st.inverse([0.5, 0.5e-10])
    assert sol.method == "lstsq"
    assert sol.condition_number == pytest.approx(1e10)
    np.testing.assert_allclose(sol.actuators, [0.5, 0.5], rtol=1e-6)


# ---------------------------------------------------------------- reachability
@pytest.mark.parametrize("name", ["theoretical", "experimental"])
@pytest.mark.parametrize("factor, expected", [(1 + 1e-6, False), (1 - 1e-6, True)])
def test_pose_just_outside_polytope_is_unreachable(stages, name, factor, expected):
    st = stages[name]
    sl = central_slice(st)
    c = sl.centroid
    for v in sl.vertices:
        pose = np.array([*(c + factor * (v - c)), sl.level[0]])
        assert bool(st.reachable(pose)) is expected


@pytest.mark.parametrize("name", ["theoretical", "experimental"])
def test_rotation_just_beyond_range_is_unreachable(stages, name):
    # γ range of eq (1) over the 0-10 µm box: [10 µm·ΣJ_γ, 0]; the extreme vertices are
    # l = 0 (pose 0) and l = 10 µm (pose J·10 µm); 1e-6 of the span beyond them is out
    st = stages[name]
    lo_pose, hi_pose = st.forward(st.lower), st.forward(st.upper)
    span = abs(hi_pose[2] - lo_pose[2])
    assert st.reachable(lo_pose) and st.reachable(hi_pose)
    assert not st.reachable(lo_pose + [0, 0, 1e-6 * span])     # γ above 0
    assert not st.reachable(hi_pose - [0, 0, 1e-6 * span])     # γ below the minimum


def _lp_feasible(J, lo, hi, p):
    res = linprog(np.zeros(J.shape[1]), A_eq=J, b_eq=p, bounds=list(zip(lo, hi)), method="highs")
    return res.status == 0


def test_redundant_reachability_matches_linear_programme():
    # 2 outputs, 4 actuators: facet test of the zonotope vs LP feasibility (independent path)
    rng = np.random.default_rng(7)
    J = rng.normal(size=(2, 4))
    lo, hi = np.zeros(4), np.full(4, 10 * UM)
    st = ConstantJacobianStage(J, lo, hi)
    ext = st.output_extent()
    c = st.forward(0.5 * (lo + hi))
    poses = c + (rng.random((300, 2)) - 0.5) * 1.2 * ext
    got = st.reachable(poses)
    want = np.array([_lp_feasible(J, lo / UM, hi / UM, p / UM) for p in poses])  # in µm
    # skip poses within 1e-6 of the boundary, where LP and facets may round differently
    assert np.sum(got != want) == 0
    assert 0 < got.sum() < len(got)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize("J, lo, hi, match", [
    ([[1, 2, 3], [2, 4, 6], [0, 0, 1]], [0] * 3, [1] * 3, "singular"),
    ([[1, 1], [1, 1]], [0, 0], [1, 1], "singular"),
    (np.zeros((3, 3)), [0] * 3, [1] * 3, "singular"),
    ([1, 2, 3], [0] * 3, [1] * 3, "2-D matrix"),
    (np.ones((2, 2, 2)), [0, 0], [1, 1], "2-D matrix"),
    (np.eye(3), [0, 0], [1, 1], "3 columns"),
    ([[1, np.nan], [0, 1]], [0, 0], [1, 1], "non-finite"),
    (np.eye(2), [0, 1], [1, 1], "not below"),
    ([["a", "b"], ["c", "d"]], [0, 0], [1, 1], "not a numeric matrix"),
])
def test_bad_jacobian_clear_error(J, lo, hi, match):
    with pytest.raises(StagectlInputError, match=match):
        ConstantJacobianStage(J, lo, hi)


def test_wrong_pose_shape_and_names():
    st = ConstantJacobianStage(np.eye(2), [0, 0], [1, 1])
    with pytest.raises(StagectlInputError, match="2 components"):
        st.forward([1, 2, 3])
    with pytest.raises(StagectlInputError, match="2 components"):
        st.inverse(np.ones((4, 3)))
    with pytest.raises(StagectlInputError, match="outputs"):
        ConstantJacobianStage(np.eye(2), [0, 0], [1, 1], outputs=["x", "y", "z"])


# ---------------------------------------------------------------- model file
def test_model_file_values_and_sources():
    p, model = load_rrr()
    assert p.names == ("theoretical", "experimental")
    # seed 002 eq (2): J_exp[1][1] = -0.0017 µm/µm, J_exp[2][2] = -26.073 µrad/µm
    je = p.jacobian("experimental")
    assert je.value[1, 1] == pytest.approx(-0.0017) and je.value[2, 2] == pytest.approx(-26.073)
    assert je.unit == ("um/um", "um/um", "urad/um") and "eq (2)" in je.source
    np.testing.assert_allclose(p.upper, [10 * UM] * 3)
    np.testing.assert_allclose(p.grid_step, [0.5 * UM] * 3)
    assert p.preload.loss_fraction == pytest.approx(0.3)
    assert p.pzt.unloaded_stroke == pytest.approx(15 * UM)
    assert all(e.source for e in model.entries.values())



def _write_variant(tmp_path, old, new):
    text = bundled_model_path("rrr_3dof.toml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "m.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


@pytest.mark.parametrize("old, new, match", [
    ('[-59.960, -59.960, -59.960]]', '[-59.960, -59.960, "x"]]', r"entry \(3, 3\)"),
    ('         [-59.960, -59.960, -59.960]]', '         [-59.960, -59.960]]', "different lengths"),
    ('unit = ["um/um", "um/um", "urad/um"]\nsource = "3RRR workspace paper, eq (1)-(2)',
     'unit = ["um/um", "um/um", "um/um"]\nsource = "3RRR workspace paper, eq (1)-(2)', "not a rad/m quantity"),
    ('unit = ["um/um", "um/um", "urad/um"]\nsource = "3RRR workspace paper, eq (1)-(2)',
     'unit = ["um/um", "um/um", "furlong"]\nsource = "3RRR workspace paper, eq (1)-(2)', "unknown unit"),
    ('source = "3RRR workspace paper, eq (1)-(2), J_theoretical', 'sauce = "seed 002, eq (1)-(2), J_theoretical',
     "unknown field"),
    ('max = { value = 10.0, unit = "um"', 'max = { value = 10.0, unit = "V"', "not a m quantity"),
    ('[preload.block_displacement]\nvalue = 3.0', '[preload.block_displacement]\nvalue = "3"',
     "not a number"),
    ('[actuators.l3]', '[actuators.l3_extra]\nmin = { value = 0.0, unit = "um", source = "x" }\n'
     'max = { value = 1.0, unit = "um", source = "x" }\nstep = { value = 0.5, unit = "um", source = "x" }\n'
     '[actuators.l3]', "4 actuators"),
])
def test_model_file_errors_name_the_key(tmp_path, old, new, match):
    with pytest.raises(ModelFileError, match=match):
        load_rrr(_write_variant(tmp_path, old, new))


def test_model_file_without_matrices(tmp_path):
    path = tmp_path / "m.toml"
    path.write_text('[actuators.l1]\nmin = { value = 0.0, unit = "um", source = "x" }\n', encoding="utf-8")
    with pytest.raises(ModelFileError, match="matrices"):
        load_rrr(path)
