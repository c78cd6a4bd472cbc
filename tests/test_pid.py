"""Discrete PID: the step() arithmetic equals its linear state-space form; limits and modes."""

import control as ct
import numpy as np
import pytest

from stagectl.control.pid import S_D, DiscretePID
from stagectl.errors import StagectlInputError


@pytest.mark.parametrize("kp, ki, kd, tf, b, c", [
    (2.0, 10.0, 0.1, 0.01, 1.0, 0.0),
    (1.0, 0.0, 0.5, 0.0, 0.5, 1.0),
    (0.0, 3.0, 0.0, 0.02, 1.0, 0.0),
])
def test_step_equals_statespace(kp, ki, kd, tf, b, c):
    rng = np.random.default_rng(3)
    r, y = rng.standard_normal(200), rng.standard_normal(200)
    pid = DiscretePID(kp, ki, kd, dt=0.01, tf=tf, b=b, c=c)
    u = np.array([pid.step(ri, yi) for ri, yi in zip(r, y)])
    ss = DiscretePID(kp, ki, kd, dt=0.01, tf=tf, b=b, c=c).to_statespace()
    ref = ct.forced_response(ss, np.arange(200) * 0.01, np.vstack([r, y]),
                             X0=[0.0, 0.0, c * r[0] - y[0]])
    np.testing.assert_allclose(u, np.ravel(ref.outputs), rtol=1e-12, atol=1e-12)


def test_output_limits():
    pid = DiscretePID(10.0, 1.0, dt=0.1, u_min=-1.0, u_max=2.0)
    assert pid.step(1.0, 0.0) == 2.0
    assert pid.step(-1.0, 0.0) == -1.0


def test_bumpless_enable():
    pid = DiscretePID(2.0, 5.0, dt=0.01)
    pid.disable(3.0)
    for _ in range(10):
        assert pid.step(1.0, 0.2) == 3.0
    pid.enable()
    u = pid.step(1.0, 0.2)
    assert u == pytest.approx(3.0)                  # no bump at the transfer
    assert pid.step(1.0, 0.2) == pytest.approx(3.0 + 0.01 * 5.0 * 0.8)


def test_bumpless_enable_with_moving_measurement_and_derivative():
    # the measurement ramps while the controller is in manual: at the transfer the
    # filtered derivative is not zero, and the integrator must absorb it as well as P
    pid = DiscretePID(2.0, 5.0, 0.5, dt=0.01, tf=0.02)
    pid.disable(3.0)
    y = 0.0
    for _ in range(10):
        y += 0.01
        assert pid.step(1.0, y) == 3.0
    pid.enable()
    y += 0.01
    assert pid.step(1.0, y) == pytest.approx(3.0, abs=1e-12)
    d = pid.state[S_D]
    assert abs(d) > 0.1                       # the derivative term did act at the transfer
    # the integrator took up the rest: I = u - P - D (then advanced by h ki e)
    assert pid.integral == pytest.approx(3.0 - 2.0 * (1.0 - y) - d + 0.01 * 5.0 * (1.0 - y),
                                         rel=1e-12)


def test_manual_mode_integrator_tracks_output_minus_p_and_d():
    # in manual the integrator tracks u_manual - P - D (Astrom & Hagglund 2006, sec 3.5),
    # so the integral read during manual already is the value a transfer would start from
    kp, b = 2.0, 1.0
    pid = DiscretePID(kp, 5.0, 0.5, dt=0.01, tf=0.02, b=b)
    pid.disable(3.0)
    y = 0.0
    pid.step(1.0, y)                  # the first sample has no derivative
    for _ in range(5):
        y += 0.01
        assert pid.step(1.0, y) == 3.0
        d = pid.state[S_D]
        assert abs(d) > 0.1
        assert pid.integral == pytest.approx(3.0 - kp * (b * 1.0 - y) - d, rel=1e-12)


def test_default_derivative_filter_is_one_sample():
    # the documented default tf = dt: the same outputs as tf given explicitly, and not those
    # of another filter constant
    rng = np.random.default_rng(8)
    r, y = rng.standard_normal(50), rng.standard_normal(50)

    def run(**kw):
        pid = DiscretePID(1.0, 2.0, 0.05, dt=0.01, **kw)
        return [pid.step(a, b) for a, b in zip(r, y)]

    assert run() == run(tf=0.01)
    assert run() != run(tf=0.02)


@pytest.mark.parametrize("kw, match", [
    ({"kp": -1.0}, "kp"), ({"dt": 0.0}, "dt"), ({"u_min": 1.0, "u_max": 0.0}, "limits"),
    ({"anti_windup": "magic"}, "anti_windup"),
    ({"integral_error_limit": 0.0}, "integral_error_limit"),
    ({"integral_error_limit": float("nan")}, "integral_error_limit"),
])
def test_bad_parameters(kw, match):
    args = {"kp": 1.0, "dt": 0.01, **kw}
    kp = args.pop("kp")
    with pytest.raises(StagectlInputError, match=match):
        DiscretePID(kp, **args)
