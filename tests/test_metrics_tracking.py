"""Tracking and contouring errors (stagectl.metrics.tracking)."""

import numpy as np
import pytest

from stagectl.errors import StagectlInputError
from stagectl.metrics.tracking import circle_contour_error, contour_error, tracking_errors


def test_following_error_statistics():
    # e_x = 1 um sin: max 1 um, RMS 1/sqrt(2) um; e_y = constant -2 um
    t = np.linspace(0, 1, 10001)[:-1]
    ref = np.vstack([t * 1e-3, t * 2e-3])
    meas = ref + np.vstack([1e-6 * np.sin(2 * np.pi * 5 * t), np.full_like(t, -2e-6)])
    m = tracking_errors(ref, meas)
    assert m.axes["x"].max_abs == pytest.approx(1e-6, rel=1e-6)
    assert m.axes["x"].rms == pytest.approx(1e-6 / np.sqrt(2), rel=1e-6, abs=0)
    assert m.axes["y"].max_neg == pytest.approx(-2e-6) and m.axes["y"].max_pos == pytest.approx(-2e-6)
    d = m.to_dict()
    assert set(d) >= {"max_error_x_m", "max_error_y_m", "rms_error_x_m", "rms_error_y_m",
                      "max_contour_error_m"}


@pytest.mark.parametrize("offset_um", [0.5, 2.0, -3.0])
def test_contour_error_circle_matches_closed_form(offset_um):
    th = np.linspace(0, 2 * np.pi, 20001)
    R = 8e-3
    ref = R * np.vstack([np.cos(th), np.sin(th)])
    rng = np.random.default_rng(1)
    phase = rng.uniform(0, 2 * np.pi, 500)
    rr = R + offset_um * 1e-6 * np.cos(3 * phase)
    pts = np.vstack([rr * np.cos(phase), rr * np.sin(phase)])
    d_poly = contour_error(ref, pts)
    d_exact = circle_contour_error((0, 0), R, pts)
    # polyline chord sag R (1 - cos(dth/2)) = 8e-3 * (pi/20000)^2 / 2 ~ 1e-10 m
    assert np.abs(d_poly - d_exact).max() < 2e-10


def test_timing_error_is_not_contour_error():
    # a delayed measurement on a straight line: big following error, zero contour error
    s = np.linspace(0, 1, 1001)
    ref = np.vstack([s, s]) * 1e-2
    meas = np.vstack([np.clip(s - 0.01, 0, 1), np.clip(s - 0.01, 0, 1)]) * 1e-2
    m = tracking_errors(ref, meas)
    assert m.axes["x"].max_abs == pytest.approx(1e-4, rel=1e-6)
    assert m.max_contour_error < 1e-15


def test_contour_error_line_offset():
    ref = np.vstack([np.linspace(0, 1e-2, 101), np.zeros(101)])
    pts = np.array([[5e-3, 2e-3], [3e-6, -1e-6]])          # (5 mm, 3 um), (2 mm, -1 um)
    assert contour_error(ref, pts) == pytest.approx([3e-6, 1e-6], rel=1e-9, abs=0)


def test_contour_error_statistics():
    # points alternately 3 um and 1 um beside a straight path: max 3 um, RMS sqrt(5) um
    # (the mean would be 2 um)
    s = np.linspace(0, 1, 1000)
    ref = np.vstack([s * 1e-2, np.zeros_like(s)])
    off = np.where(np.arange(s.size) % 2 == 0, 3e-6, -1e-6)
    m = tracking_errors(ref, ref + np.vstack([np.zeros_like(s), off]))
    assert m.max_contour_error == pytest.approx(3e-6, rel=1e-9)
    assert m.rms_contour_error == pytest.approx(np.sqrt(5) * 1e-6, rel=1e-9)


# an L-shaped path (0, 0) -> (10, 0) -> (10, 10) mm sampled at its corners only:
# (point [mm], distance to the path [mm]); the last two points lie beside the last segment
L_PATH_CASES = [((5.0, 0.003), 0.003), ((10.002, 9.0), 0.002), ((9.999, 10.0), 0.001),
                ((10.0, 10.004), 0.004), ((10.003, -0.004), 0.005)]


@pytest.mark.parametrize("point, dist", L_PATH_CASES)
def test_contour_error_every_segment_of_a_corner_path(point, dist):
    path = np.array([[0.0, 10.0, 10.0], [0.0, 0.0, 10.0]]) * 1e-3
    pt = np.array(point)[:, None] * 1e-3
    assert contour_error(path, pt)[0] == pytest.approx(dist * 1e-3, rel=1e-9, abs=0)


@pytest.mark.parametrize("ref, meas, match", [
    (np.zeros((2, 10)), np.zeros((2, 9)), "differ in shape"),
    (np.zeros((2, 10)), np.full((2, 10), np.nan), "NaN"),
])
def test_bad_input(ref, meas, match):
    with pytest.raises(StagectlInputError, match=match):
        tracking_errors(ref, meas)


@pytest.mark.parametrize("centre", [(0.01, -0.02), (-3e-3, 5e-3)])
def test_circle_contour_error_off_centre(centre):
    # points at radius R + d around a centre away from the origin: the distance is |d|
    R = 4e-3
    th = np.linspace(0, 2 * np.pi, 37)
    d = 1e-6 * np.sin(3 * th)
    pts = np.vstack([centre[0] + (R + d) * np.cos(th), centre[1] + (R + d) * np.sin(th)])
    np.testing.assert_allclose(circle_contour_error(centre, R, pts), np.abs(d), rtol=0, atol=1e-15)
