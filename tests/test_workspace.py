"""Workspace: exact slices vs dense-grid estimates, paper figures, inscribed shapes (seed 002)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from stagectl.errors import StagectlInputError
from stagectl.kinematics import ConstantJacobianStage, actuator_grid, central_slice, centre_pose, compare_jacobians, constant_slice, exact_workspace, grid_slice, grid_workspace, largest_circle, largest_square, max_area_level, projection_outline, slice_rotation, with_stroke_loss, without_stroke_loss
from stagectl.stages.rrr.stage import rrr_stages
from stagectl.stages.rrr.params import load_rrr

UM, URAD = 1e-6, 1e-6


@pytest.fixture(scope="module")
def stages():
    return rrr_stages(load_rrr()[0])


def _redundant_stage():
    # 3 outputs, 4 actuators: the slice code cuts a 4-D box, reachability uses facets
    rng = np.random.default_rng(11)
    J = rng.normal(size=(3, 4)) * [[1], [1], [40]]
    return ConstantJacobianStage(J, [0] * 4, [10 * UM] * 4, outputs=["x", "y", "gamma"],
                                 output_units=["m", "m", "rad"], name="redundant")


def _raster_estimate(stage, level, n=220):
    """Area and extents of a slice from an n x n raster of reachability tests."""
    ws = exact_workspace(stage)
    (x0, x1), (y0, y1) = ws.ranges[0], ws.ranges[1]
    xs = x0 + (np.arange(n) + 0.5) * (x1 - x0) / n
    ys = y0 + (np.arange(n) + 0.5) * (y1 - y0) / n
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    poses = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, level)])
    inside = stage.reachable(poses)
    cell = (x1 - x0) / n * (y1 - y0) / n
    pts = poses[inside, :2]
    return inside.sum() * cell, np.ptp(pts[:, 0]), np.ptp(pts[:, 1]), (x1 - x0) / n, (y1 - y0) / n


# (stage, slice rotation [µrad]): the paper's slices, seed 002 Figs 5 and 7, plus a
# redundant 3x4 stage at a third and at the middle of its rotation range
SLICE_CASES = [("theoretical", -450.0), ("theoretical", -900.0), ("theoretical", -1350.0),
               ("experimental", -192.0), ("experimental", -382.0), ("experimental", -572.0),
               ("redundant", 1 / 3), ("redundant", 1 / 2)]


@pytest.mark.parametrize("name, level", SLICE_CASES)
def test_exact_slice_agrees_with_dense_raster(stages, name, level):
    st = stages[name] if name in stages else _redundant_stage()
    if name == "redundant":
        lo, hi = exact_workspace(st).ranges[2]
        g = lo + level * (hi - lo)
    else:
        g = level * URAD
    sl = constant_slice(st, g)
    area, w, h, dx, dy = _raster_estimate(st, g)
    # raster area error ~ perimeter x cell / 2; 220 x 220 cells give < 2 %; an extreme
    # vertex can fall up to a few cells from the nearest raster point inside
    assert sl.area == pytest.approx(area, rel=0.02)
    assert 0 <= sl.width - w <= 3 * dx and 0 <= sl.height - h <= 3 * dy
    # every exact vertex is reachable, and 1e-6 beyond it (from the centroid) is not
    c = sl.centroid
    for v in sl.vertices:
        assert st.reachable([*v, g])
        assert not st.reachable([*(c + (1 + 1e-6) * (v - c)), g])


@pytest.mark.parametrize("name", ["theoretical", "experimental"])
def test_exact_slice_bounds_paper_style_grid_band(stages, name):
    # the 0.25 µm actuator grid within half a step of the central rotation (the paper's
    # way of drawing a slice): its hull approaches the exact slice, an independent path
    st = stages[name]
    step = 0.25 * UM
    g = centre_pose(st)[2]
    band = 0.5 * step * np.abs(st.J[2]).max()
    sl = central_slice(st)
    pts = grid_slice(st, g, step, band)
    hull = ConvexHull(pts / UM)
    assert hull.volume * UM ** 2 == pytest.approx(sl.area, rel=0.05)
    assert np.ptp(pts[:, 0]) == pytest.approx(sl.width, rel=0.03)
    assert np.ptp(pts[:, 1]) == pytest.approx(sl.height, rel=0.03)


# ---------------------------------------------------------------- paper figures
# (case, reference, tolerance) — seed 002, section 5 comparison: "the height and width of
# the experimental workspace are 46 % and 40 % of the theoretical"; the paper rounds to
# the per cent and reads them off a grid plot, so ±1 %-point.
COMPARISON_CASES = [("height_ratio", 0.46, 0.01), ("width_ratio", 0.40, 0.01)]


@pytest.mark.parametrize("field, ref, tol", COMPARISON_CASES)
def test_central_slice_ratios_match_paper(stages, field, ref, tol):
    cmp = compare_jacobians(stages["theoretical"], stages["experimental"])
    assert getattr(cmp, field) == pytest.approx(ref, abs=tol)


# seed 002 section 5: the largest constant-rotation slice is the one through the centre;
# the polytope is centrally symmetric, so the bounded search must land on J·(5, 5, 5) µm
# to 1e-4 of the rotation range.  (The paper's -900 / -382 µrad are that same product of
# its own Jacobians, an echo of the input, so they are not compared here.)
@pytest.mark.parametrize("name", ["theoretical", "experimental"])
def test_largest_slice_is_central(stages, name):
    st = stages[name]
    g, area = max_area_level(st)
    span = np.ptp(exact_workspace(st).ranges[2])
    assert abs(g - centre_pose(st)[2]) <= 1e-4 * span
    assert area >= constant_slice(st, centre_pose(st)[2]).area * (1 - 1e-9)
    for f in (0.9, 1.1):
        assert constant_slice(st, f * g).area < area


@pytest.mark.parametrize("name", ["theoretical", "experimental"])
def test_grid_reaches_exact_ranges_and_views(stages, name):
    st = stages[name]
    p = load_rrr()[0]
    grid = grid_workspace(st, p.grid_step)
    assert len(grid) == 21 ** 3  # 0-10 µm in 0.5 µm steps (seed 002, section 5)
    ws = exact_workspace(st)
    np.testing.assert_allclose(grid.min(axis=0), ws.ranges[:, 0], atol=1e-15)
    np.testing.assert_allclose(grid.max(axis=0), ws.ranges[:, 1], atol=1e-15)
    # each view outline contains every grid point (outward normals from the hull)
    for i, j in [(0, 1), (0, 2), (1, 2)]:
        out = projection_outline(ws, i, j)
        scale = np.ptp(grid[:, [i, j]], axis=0)
        h = ConvexHull(out / scale)
        z = grid[:, [i, j]] / scale
        assert np.all(z @ h.equations[:, :2].T + h.equations[:, 2] <= 1e-9)


# ---------------------------------------------------------------- XY flexure (2x2)
def test_two_output_stage_slice_is_the_whole_workspace():
    st = ConstantJacobianStage(np.eye(2), [0, 0], [19.2 * UM, 18.8 * UM], outputs=["x", "y"])
    sl = constant_slice(st)
    assert sl.width == pytest.approx(19.2 * UM) and sl.height == pytest.approx(18.8 * UM)
    assert sl.area == pytest.approx(19.2 * 18.8 * UM ** 2, abs=0)
    assert largest_square(sl)[1] == pytest.approx(18.8 * UM, rel=1e-9, abs=0)
    assert largest_circle(sl)[1] == pytest.approx(9.4 * UM, rel=1e-9, abs=0)
    with pytest.raises(StagectlInputError, match="fixes 0 output"):
        constant_slice(st, 0.0)


@pytest.mark.parametrize("lower, upper", [([-5 * UM, -2 * UM, 1 * UM], [5 * UM, 14 * UM, 9 * UM]),
                                          ([0, 0, 0], [10 * UM, 12 * UM, 8 * UM])])
def test_centre_pose_is_the_middle_of_the_output_ranges(lower, upper):
    # a linear map sends the stroke box to a centrally symmetric polytope whose centre is
    # the image of the box centre: the midpoints of the exact output ranges (computed from
    # the per-actuator extremes) are the centre pose, also for strokes not starting at 0
    rng = np.random.default_rng(5)
    st = ConstantJacobianStage(rng.normal(size=(3, 3)) * [[1], [1], [40]], lower, upper,
                               outputs=["x", "y", "gamma"])
    ranges = exact_workspace(st).ranges
    np.testing.assert_allclose(centre_pose(st), ranges.mean(axis=1), rtol=1e-12,
                               atol=1e-12 * np.max(np.abs(ranges)))


# (stroke [um], grid step [um], grid levels [um]): steps of the stroke, the upper end added
# when the step does not divide it
GRID_LEVELS = [(10.0, 2.5, [0, 2.5, 5, 7.5, 10]), (10.0, 3.0, [0, 3, 6, 9, 10]),
               (10.0, 4.0, [0, 4, 8, 10]), (10.0, 20.0, [0, 10])]


@pytest.mark.parametrize("stroke, step, levels", GRID_LEVELS)
def test_actuator_grid_levels(stroke, step, levels):
    st = ConstantJacobianStage(np.eye(2), [0, 0], [stroke * UM, 6 * UM], outputs=["x", "y"])
    g = actuator_grid(st, [step * UM, 6 * UM])
    np.testing.assert_allclose(np.unique(g[:, 0]), np.array(levels) * UM, rtol=0, atol=1e-18)
    assert len(g) == 2 * len(levels)


@pytest.mark.parametrize("theta", [0.3, -0.5])
def test_largest_square_at_an_angle_is_the_rotated_problem(theta):
    # a square at angle theta inside a slice is an axis-aligned square inside the slice
    # turned by -theta: the stage with J' = R(-theta) J (a sheared, not mirror-symmetric
    # parallelogram, so +theta and -theta differ)
    J = np.array([[1.0, 0.6], [0.1, 1.0]])
    c, s = np.cos(-theta), np.sin(-theta)
    st = ConstantJacobianStage(J, [0, 0], [10 * UM, 10 * UM], outputs=["x", "y"])
    turned = ConstantJacobianStage(np.array([[c, -s], [s, c]]) @ J, [0, 0], [10 * UM, 10 * UM],
                                   outputs=["x", "y"])
    side = largest_square(constant_slice(st), theta)[1]
    assert side == pytest.approx(largest_square(constant_slice(turned))[1], rel=1e-7)
    assert abs(side - largest_square(constant_slice(st), -theta)[1]) > 1e-3 * side


# ---------------------------------------------------------------- inscribed shapes
def _brute_inscribed(sl, n=400):
    A, b = sl.halfspaces()
    v = sl.vertices
    xs = np.linspace(v[:, 0].min(), v[:, 0].max(), n)
    ys = np.linspace(v[:, 1].min(), v[:, 1].max(), n)
    X, Y = np.meshgrid(xs, ys)
    C = np.column_stack([X.ravel(), Y.ravel()])
    slack = b - C @ A.T                                  # distance to each edge (unit normals)
    r = slack.min(axis=1)
    h = (slack / np.abs(A).sum(axis=1)).min(axis=1)      # half-side of an axis-aligned square
    return r.max(), 2 * h.max(), (xs[1] - xs[0])


@pytest.mark.parametrize("name", ["theoretical", "experimental"])
def test_largest_circle_and_square_match_brute_force(stages, name):
    sl = central_slice(stages[name])
    (cc, r), (sc, side) = largest_circle(sl), largest_square(sl)
    r_bf, side_bf, dx = _brute_inscribed(sl)
    assert r_bf <= r * (1 + 1e-9) and r - r_bf <= dx
    assert side_bf <= side * (1 + 1e-9) and side - side_bf <= 2 * dx
    # the LP shapes are inside the slice
    corners = sc + side / 2 * np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]])
    assert np.all(sl.contains(corners))
    A, b = sl.halfspaces()
    assert np.all(b - A @ cc >= r * (1 - 1e-9))


def test_empty_and_bad_levels(stages):
    st = stages["theoretical"]
    sl = constant_slice(st, +10 * URAD)  # γ > 0 is outside (γ = -59.96 Σl ≤ 0)
    assert sl.empty and sl.area == 0 and sl.width == 0
    assert largest_circle(sl)[1] == 0.0
    with pytest.raises(StagectlInputError, match="fixes 1 output"):
        constant_slice(st, [1.0, 2.0])
    with pytest.raises(StagectlInputError, match="step must be > 0"):
        actuator_grid(st, 0.0)


# ---------------------------------------------------------------- comparison
@pytest.mark.parametrize("loss", [0.1, 0.3, 0.57])
def test_stroke_loss_recovered(stages, loss):
    # a stage losing `loss` of its stroke: every central dimension scales by (1 - loss)
    ref = stages["theoretical"]
    cmp = compare_jacobians(ref, with_stroke_loss(ref, loss))
    assert cmp.area_ratio == pytest.approx((1 - loss) ** 2, rel=1e-9)
    assert cmp.stroke_loss == pytest.approx(loss, rel=1e-9)
    assert cmp.width_ratio == pytest.approx(1 - loss, rel=1e-9)
    assert cmp.rotation == pytest.approx(0.0, abs=1e-9)
    back = compare_jacobians(ref, without_stroke_loss(with_stroke_loss(ref, loss), loss))
    assert back.area_ratio == pytest.approx(1.0, rel=1e-9)


@pytest.mark.parametrize("theta_deg", [-20.0, 5.0, 35.0])
def test_slice_rotation_recovers_a_rotated_jacobian(stages, theta_deg):
    ref = stages["experimental"]
    t = np.radians(theta_deg)
    R = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    rot, scale, rms, pairs = slice_rotation(central_slice(ref), central_slice(ref.with_jacobian(R @ ref.J)))
    assert pairs == 6
    assert rot == pytest.approx(t, abs=1e-9) and scale == pytest.approx(1.0, rel=1e-9)
    assert rms < 1e-9


def test_paper_comparison_is_rotated_and_preload_explains_part(stages):
    # seed 002 section 5: "similar shape though rotated"; preload block 3 µm / 10 µm
    cmp = compare_jacobians(stages["theoretical"], stages["experimental"])
    assert cmp.matched_vertices == 6 and cmp.fit_rms < 0.1
    assert abs(np.degrees(cmp.rotation)) > 1.0
    assert cmp.stroke_loss > 0.3  # the preload give alone does not close the gap
    fixed = compare_jacobians(stages["theoretical"], without_stroke_loss(stages["experimental"], 0.3))
    # a round trip of the input loss 0.3: strokes / 0.7 scale the slice by 1 / 0.7 in
    # x and y, its area by 1 / (1 - 0.3)^2 = 1 / 0.49 exactly
    assert fixed.area_ratio == pytest.approx(cmp.area_ratio / 0.49, rel=1e-9)
    with pytest.raises(StagectlInputError, match="shapes"):
        compare_jacobians(stages["theoretical"],
                          ConstantJacobianStage(np.eye(2), [0, 0], [1, 1]))


def test_grid_slice_holds_every_fixed_output():
    # a 4-output stage (J = I, strokes 0..1): a slice fixes outputs 3 and 4, and a grid
    # pose belongs to it only if both lie in their bands: 3 x 3 of the 3^4 grid poses
    st = ConstantJacobianStage(np.eye(4), [0.0] * 4, [1.0] * 4)
    xy = grid_slice(st, [0.5, 0.5], 0.5, 0.1)
    assert len(xy) == 9
    assert sorted(map(tuple, np.round(xy, 12))) == [(a, b) for a in (0.0, 0.5, 1.0)
                                                    for b in (0.0, 0.5, 1.0)]
    assert len(grid_slice(st, [0.5, 1.0], 0.5, 0.1)) == 9
    assert len(grid_slice(st, [0.5, 0.75], 0.5, 0.1)) == 0
