"""Reference trajectories (stagectl.trajectories): shapes, limits, consistency of
position/velocity/acceleration, and bad input."""

import math

import numpy as np
import pytest

from stagectl.errors import DataFileError, StagectlInputError
from stagectl.trajectories import (Circle, ComplexTrajectory, Dwell, ModelStep, MoveSequence,
                                   ParabolicMove, SCurveMove, Step, TimeWarp, check_stroke,
                                   line45, load_trajectory_csv)

DT = 1e-5


def _derivative_mismatch(traj):
    """Largest gap between finite differences and the analytic derivatives."""
    s = traj.sample(DT)
    dv = np.diff(s.pos, axis=1) / DT - 0.5 * (s.vel[:, 1:] + s.vel[:, :-1])
    da = np.diff(s.vel, axis=1) / DT - 0.5 * (s.acc[:, 1:] + s.acc[:, :-1])
    return np.abs(dv).max(), np.abs(da).max()


# (case, trajectory, tol on d(pos)/dt [m/s], tol on d(vel)/dt [m/s^2])
# the acceleration tolerance allows the jumps of the parabolic profile (one sample)
CASES = [
    ("parabolic 2 mm / 50 ms", ParabolicMove(0.0, 2e-3, duration=0.05), 1e-7, 10.0),
    ("S-curve 10 mm", SCurveMove(0.0, 10e-3, v_max=0.2, a_max=5.0, j_max=500.0), 1e-7, 1e-2),
    ("S-curve short, v_max not reached", SCurveMove(1e-3, -1e-3, v_max=1.0, a_max=5.0, j_max=500.0), 1e-7, 1e-2),
    ("model step order 3", ModelStep(0.0, 2e-3, omega=190.0, order=3, duration=0.1), 1e-6, 1e-2),
    ("model step order 2, down", ModelStep(1e-3, -1e-3, omega=150.0, order=2, duration=0.1), 1e-6, 1e-2),
    ("circle 16 mm, 50 mm/s, ramped", TimeWarp(Circle(16e-3, 0.05), 0.1), 1e-6, 1e-3),
    ("eq 37", ComplexTrajectory(duration=1.0), 1e-6, 1e-3),
]


@pytest.mark.parametrize("case, traj, tol_v, tol_a", CASES, ids=[c[0] for c in CASES])
def test_derivatives_consistent(case, traj, tol_v, tol_a):
    dv, da = _derivative_mismatch(traj)
    assert dv < tol_v
    assert da < tol_a


def test_parabolic_profile_values():
    # v = 6D/T tau(1 - tau): peak 1.5 D/T at tau = 1/2; a(0) = 6D/T^2
    m = ParabolicMove(1e-3, 3e-3, duration=0.04)
    s = m.evaluate([0.0, 0.02, 0.04])
    assert s.pos[0] == pytest.approx([1e-3, 2e-3, 3e-3], abs=1e-15)
    assert s.vel[0, 1] == pytest.approx(1.5 * 2e-3 / 0.04)
    assert s.acc[0, 0] == pytest.approx(6 * 2e-3 / 0.04 ** 2)
    assert ParabolicMove(0, 2e-3, v_peak=0.075).duration == pytest.approx(0.04)


@pytest.mark.parametrize("dist, v, a, j", [(10e-3, 0.2, 5.0, 500.0), (0.5e-3, 0.2, 5.0, 500.0),
                                           (20e-3, 0.05, 50.0, 1e4), (2e-3, 0.1, 10.0, 1000.0)])
def test_scurve_respects_limits_and_lands(dist, v, a, j):
    m = SCurveMove(0.0, dist, v_max=v, a_max=a, j_max=j)
    s = m.sample(1e-6)
    assert s.pos[0, -1] == pytest.approx(dist, rel=1e-9, abs=0)
    assert np.abs(s.vel).max() <= v * (1 + 1e-9)
    assert np.abs(s.acc).max() <= a * (1 + 1e-9)
    end = m.evaluate([m.duration])
    assert abs(end.vel[0, 0]) < 1e-9 and abs(end.acc[0, 0]) < 1e-6
    jerk = np.diff(s.acc[0]) / 1e-6
    assert np.abs(jerk).max() <= j * (1 + 1e-3)


def test_scurve_known_case():
    # v_max reached, a_max reached: Tj = a/j = 0.01 s, Ta = v/a + Tj = 0.05 s,
    # cruise (D - v Ta)/v = (0.01 - 0.2*0.05)/0.2 = 0 -> duration 2 Ta = 0.1 s
    m = SCurveMove(0.0, 0.01, v_max=0.2, a_max=5.0, j_max=500.0)
    assert m.duration == pytest.approx(0.1, rel=1e-9)


def test_circle_geometry_and_speed():
    c = Circle(4e-3, 0.02, centre=(1e-3, -2e-3))
    s = c.sample(1e-4)
    r = np.hypot(s.pos[0] - 1e-3, s.pos[1] + 2e-3)
    assert np.allclose(r, 2e-3)
    assert np.allclose(np.hypot(*s.vel), 0.02)
    assert c.duration == pytest.approx(2 * math.pi * 2e-3 / 0.02)


def test_timewarp_keeps_path_starts_at_rest():
    base = Circle(16e-3, 0.05)
    w = TimeWarp(base, 0.1)
    s = w.sample(1e-4)
    assert np.allclose(np.hypot(*s.pos), 8e-3)
    assert np.abs(s.vel[:, 0]).max() == 0.0
    assert np.abs(s.vel[:, -1]).max() < 1e-6
    assert w.duration == pytest.approx(base.duration + 0.1)


def test_complex_trajectory_eq37_values():
    # eq 37 at t = 0: x = 4 sin(-pi/2) + 2 sin(-pi/2) = -6 mm, y = 0; at t = 0.5 s: x = 4*0 + 2 sin(3.5 pi) = -2 mm
    s = ComplexTrajectory().evaluate([0.0, 0.5])
    assert s.pos[:, 0] == pytest.approx([-6e-3, 0.0], abs=1e-15)
    assert s.pos[0, 1] == pytest.approx(-2e-3, abs=1e-12)
    assert s.vel[1, 0] == pytest.approx((4 * math.pi + 2 * 8 * math.pi) * 1e-3)


def test_line45_moves_both_axes_together_and_returns():
    tr = line45(10e-3, duration=0.1, dwell=0.02)
    s = tr.sample(1e-4)
    assert np.allclose(s.pos[0], s.pos[1])
    assert s.pos[0].max() == pytest.approx(10e-3 / math.sqrt(2))
    assert abs(s.pos[0, -1]) < 1e-12


def test_step_and_sequence():
    st = Step(1e-3, -1e-3)
    assert st.evaluate([-1e-3, 0.0, 1e-3]).pos[0].tolist() == [1e-3, 1e-3, -1e-3]
    seq = MoveSequence([ParabolicMove(0, 2e-3, duration=0.05), Dwell(2e-3, 0.1),
                        ParabolicMove(2e-3, 0, duration=0.05)])
    assert seq.duration == pytest.approx(0.2)
    assert seq.evaluate([0.1]).pos[0, 0] == pytest.approx(2e-3)
    with pytest.raises(StagectlInputError, match="starts at"):
        MoveSequence([ParabolicMove(0, 2e-3, duration=0.05), Dwell(1e-3, 0.1)])


def test_outside_duration_rests():
    m = ParabolicMove(0.0, 2e-3, duration=0.05)
    s = m.evaluate([-0.1, 0.2])
    assert s.pos[0].tolist() == [0.0, pytest.approx(2e-3)]
    assert s.vel.tolist() == [[0.0, 0.0]] and s.acc.tolist() == [[0.0, 0.0]]


# (duration [s], dt [s], samples): t = 0, dt, ..., up to and including the end when the
# duration is a whole number of steps (round-off of T / dt must not drop it)
SAMPLE_COUNTS = [(0.05, 1e-3, 51), (0.05, 1e-4, 501), (0.3, 0.1, 4), (0.05, 0.03, 2)]


@pytest.mark.parametrize("T, dt, n", SAMPLE_COUNTS)
def test_sample_grid_includes_the_end(T, dt, n):
    m = ParabolicMove(0.0, 2e-3, duration=T)
    s = m.sample(dt)
    assert s.t.size == n
    np.testing.assert_allclose(s.t, np.arange(n) * dt, rtol=0, atol=1e-15)
    if (n - 1) * dt == pytest.approx(T):
        assert s.pos[0, -1] == pytest.approx(2e-3, rel=1e-12)


def test_stroke_check():
    check_stroke(Circle(16e-3, 0.05), 50e-3)
    with pytest.raises(StagectlInputError, match="beyond the 50 mm stroke"):
        check_stroke(ParabolicMove(0.0, 30e-3, duration=0.5), 50e-3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(duration=0.0), "duration must be > 0"),
    (dict(duration=float("nan")), "duration must be finite"),
    (dict(duration=0.1, v_peak=0.1), "exactly one"),
])
def test_bad_parabolic_input(kwargs, match):
    with pytest.raises(StagectlInputError, match=match):
        ParabolicMove(0.0, 1e-3, **kwargs)


def test_csv_trajectory_roundtrip_and_spline(tmp_path):
    t = np.linspace(0, 1, 201)
    x = 1e-3 * np.sin(2 * np.pi * t)
    f = tmp_path / "traj.csv"
    f.write_text("t,x\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(t, x)) + "\n")
    tr = load_trajectory_csv(f)
    assert tr.axes == ("x",)
    s = tr.evaluate([0.25, 0.5])
    assert s.pos[0] == pytest.approx([1e-3, 0.0], abs=1e-9)
    assert s.vel[0, 1] == pytest.approx(-2e-3 * np.pi, rel=1e-3)   # spline derivative


def test_csv_trajectory_with_given_derivatives(tmp_path):
    f = tmp_path / "traj.csv"
    f.write_text("t,x,y,vx,vy,ax,ay\n0,0,0,0,0,1,2\n1,0.5,1,1,2,1,2\n")
    s = load_trajectory_csv(f).evaluate([0.5])
    assert s.vel[:, 0].tolist() == [0.5, 1.0] and s.acc[:, 0].tolist() == [1.0, 2.0]


@pytest.mark.parametrize("text, match", [
    ("t,x\n0,0\n0.1,nan\n0.2,0\n", "row 3, column 'x'.*non-finite"),
    ("t,x\n0,0\n0.1,\n0.2,0\n", "row 3, column 'x'"),
    ("t,x\n0,0\n0.1,abc\n", "'abc' is not a number"),
    ("t,x\n0,0\n0,1e-3\n", "not strictly increasing"),
    ("time,x\n0,0\n", "no 't' column"),
    ("t,z\n0,0\n1,0\n", "no position column"),
])
def test_csv_trajectory_bad_input(tmp_path, text, match):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(DataFileError, match=match):
        load_trajectory_csv(f)
