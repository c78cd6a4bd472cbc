"""Step metrics in absolute units (stagectl.metrics.step), checked on responses with
known answers and cross-checked against python-control's step_info."""

import math

import control as ct
import numpy as np
import pytest

from stagectl.errors import StagectlInputError
from stagectl.metrics.step import settling_time, step_metrics, within_band

T = np.linspace(0.0, 0.2, 20001)       # 10 us steps
TAU = 0.01


def first_order(initial, target):
    return initial + (target - initial) * (1 - np.exp(-T / TAU))


# (case, initial, target, band, expected settling time [s])
# first order: |y - target| = |H| e^{-t/tau} <= band  ->  t = tau ln(|H| / band)
FIRST_ORDER = [
    ("up from 0", 0.0, 2e-3, 1.5e-6, TAU * math.log(2e-3 / 1.5e-6)),
    ("down", 2e-3, 0.0, 1.5e-6, TAU * math.log(2e-3 / 1.5e-6)),
    ("up from non-zero start", 5e-3, 7e-3, 1.5e-6, TAU * math.log(2e-3 / 1.5e-6)),
    ("down from non-zero start, wide band", -1e-3, -4e-3, 10e-6, TAU * math.log(3e-3 / 10e-6)),
]


@pytest.mark.parametrize("case, initial, target, band, ts", FIRST_ORDER, ids=[c[0] for c in FIRST_ORDER])
def test_first_order_settling(case, initial, target, band, ts):
    m = step_metrics(T, first_order(initial, target), initial=initial, target=target, band=band)
    assert m.settling_time_s == pytest.approx(ts, abs=1e-5)        # one sample
    assert m.overshoot_m == 0.0 and m.overshoot_pct == 0.0
    assert m.settled
    # rise 10 -> 90 %: tau ln 9
    assert m.rise_time_s == pytest.approx(TAU * math.log(9), abs=2e-5)


# second order, zeta = 0.5: overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = 16.30 % of the move
@pytest.mark.parametrize("initial, target", [(0.0, 2e-3), (2e-3, 0.0), (1e-3, 3e-3), (4e-3, 1e-3)])
def test_second_order_overshoot_up_and_down(initial, target):
    zeta, wn = 0.5, 200.0
    sys = ct.tf([wn ** 2], [1, 2 * zeta * wn, wn ** 2])
    _, y = ct.step_response(sys, T)
    y = initial + (target - initial) * y
    m = step_metrics(T, y, initial=initial, target=target, band=1.5e-6)
    os_pct = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))
    assert m.overshoot_pct == pytest.approx(os_pct, rel=1e-3)
    assert m.overshoot_m == pytest.approx(os_pct / 100 * abs(target - initial), rel=1e-3)
    assert m.peak_time_s == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta ** 2)), abs=2e-5)


def test_cross_check_with_control_step_info():
    # python-control uses a band relative to the final value: |y/yf - 1| < 2 %
    sys = ct.tf([300.0 ** 2], [1, 2 * 0.7 * 300, 300.0 ** 2])
    _, y = ct.step_response(sys, T)
    H = 2e-3
    info = ct.step_info(y * H, T, SettlingTimeThreshold=0.02, yfinal=H)
    m = step_metrics(T, y * H, initial=0.0, target=H, band=0.02 * H)
    assert m.settling_time_s == pytest.approx(info["SettlingTime"], abs=2e-5)
    assert m.overshoot_pct == pytest.approx(info["Overshoot"], rel=1e-6)
    assert m.rise_time_s == pytest.approx(info["RiseTime"], abs=2e-5)


def test_quantised_signal_band_edge_on_count_level():
    # encoder counts of 0.5 um: the band edge target + 1.5 um is exactly 3 counts above
    q = 0.5e-6
    target = 2e-3
    t = np.arange(8) * 1e-3
    counts = np.array([0, 3000, 4006, 4003, 4004, 4003, 4003, 4003])    # 4003 = target + 1.5 um
    y = counts * q
    assert within_band(y, target, 1.5e-6).tolist() == [False, False, False, True, False, True, True, True]
    m = step_metrics(t, y, initial=0.0, target=target, band=1.5e-6)
    assert m.settling_time_s == pytest.approx(5e-3)      # last entry: sample 5 (sample 4 is 2 um off)
    assert m.overshoot_m == pytest.approx(3e-6, rel=1e-9, abs=0)
    assert m.steady_state_max_error_m == pytest.approx(1.5e-6, rel=1e-9, abs=0)


def test_not_settled_and_never_left():
    y = np.full_like(T, 1.9e-3)
    m = step_metrics(T, y, initial=0.0, target=2e-3, band=1.5e-6)
    assert math.isnan(m.settling_time_s) and not m.settled
    assert settling_time(T, np.full_like(T, 2e-3), target=2e-3, band=1e-6) == 0.0


def test_steady_state_error_and_t_step():
    y = np.where(T < 0.05, 0.0, 2e-3 + 1e-6)
    m = step_metrics(T, y, initial=0.0, target=2e-3, band=1.5e-6, t_step=0.05, tail=0.05)
    assert m.settling_time_s == pytest.approx(0.0, abs=1e-12)
    assert m.steady_state_error_m == pytest.approx(1e-6)


def test_delayed_step_times_count_from_t_step():
    # the same second-order step (zeta = 0.5) started at t_step = 50 ms: every time metric
    # is measured from the step, so it equals the undelayed one (peak pi / (wn sqrt(1 - zeta^2)))
    zeta, wn, t_step = 0.5, 200.0, 0.05
    sys = ct.tf([wn ** 2], [1, 2 * zeta * wn, wn ** 2])
    _, y = ct.step_response(sys, T)
    H = 2e-3
    n0 = int(round(t_step / (T[1] - T[0])))
    y_late = np.concatenate([np.zeros(n0), H * y[:len(T) - n0]])
    m = step_metrics(T, H * y, initial=0.0, target=H, band=1.5e-6)
    late = step_metrics(T, y_late, initial=0.0, target=H, band=1.5e-6, t_step=T[n0])
    assert late.peak_time_s == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta ** 2)), abs=2e-5)
    for k in ("peak_time_s", "rise_time_s", "settling_time_s"):
        assert getattr(late, k) == pytest.approx(getattr(m, k), abs=1e-9), k


def test_default_tail_is_the_last_tenth_and_max_error_is_two_sided():
    # settled at the target, then +1 um over [182, 190) ms and -2 um over [190, 200] ms:
    # the default tail (10 % of the 200 ms record: t >= 180 ms) holds 800 samples at +1 um,
    # 1001 at -2 um and about 200 at 0 (one sample either way at its edge); the largest
    # |error| is the -2 um side
    err = np.where(T >= 0.19, -2e-6, np.where(T >= 0.182, 1e-6, 0.0))
    m = step_metrics(T, first_order(0.0, 2e-3) * (T < 0.1) + (2e-3 + err) * (T >= 0.1),
                     initial=0.0, target=2e-3, band=1.5e-6)
    assert m.tail_s == pytest.approx(0.02, rel=1e-12)
    assert m.steady_state_max_error_m == pytest.approx(2e-6, rel=1e-9)
    assert m.steady_state_error_m == pytest.approx((800 * 1e-6 - 1001 * 2e-6) / 2001, rel=1e-3)


@pytest.mark.parametrize("kwargs, match", [
    (dict(initial=1e-3, target=1e-3, band=1e-6), "zero-height"),
    (dict(initial=0.0, target=1e-3, band=0.0), "band must be > 0"),
    (dict(initial=float("nan"), target=1e-3, band=1e-6), "initial must be finite"),
])
def test_bad_input(kwargs, match):
    with pytest.raises(StagectlInputError, match=match):
        step_metrics(T, first_order(0.0, 1e-3), **kwargs)


def test_nan_samples_rejected():
    y = first_order(0.0, 1e-3)
    y[10] = np.nan
    with pytest.raises(StagectlInputError, match="NaN"):
        step_metrics(T, y, initial=0.0, target=1e-3, band=1e-6)


def test_steady_state_window_is_the_tail():
    # the error is +1 um over [0.8, 0.9) s and +3 um from 0.9 s: a 0.1 s tail (the default,
    # 10 % of the record, and given explicitly) sees only the +3 um
    t = np.linspace(0.0, 1.0, 1001)
    y = np.where(t < 0.5, 2e-3 * t / 0.5, 2e-3)
    y = y + np.where(t >= 0.8, 1e-6, 0.0) + np.where(t >= 0.9, 2e-6, 0.0)
    for tail in (None, 0.1):
        m = step_metrics(t, y, initial=0.0, target=2e-3, band=5e-6, tail=tail)
        assert m.tail_s == pytest.approx(0.1, rel=1e-12, abs=0)
        assert m.steady_state_error_m == pytest.approx(3e-6, rel=1e-9, abs=0)
        assert m.steady_state_max_error_m == pytest.approx(3e-6, rel=1e-9, abs=0)
    m = step_metrics(t, y, initial=0.0, target=2e-3, band=5e-6, tail=0.2)
    # 0.8 .. 1.0 s: 100 samples at +1 um, 101 at +3 um
    assert m.steady_state_error_m == pytest.approx((100 * 1e-6 + 101 * 3e-6) / 201, rel=1e-9, abs=0)


@pytest.mark.parametrize("initial, target", [(0.0, 2e-3), (3e-3, 1e-3)])
def test_undershoot_against_the_move(initial, target):
    # a record that first moves 2 um the wrong way (a non-minimum-phase start), then
    # steps: the undershoot is 2 um for steps up and down, and 0 without the dip
    sgn = math.copysign(1.0, target - initial)
    t = np.linspace(0.0, 0.1, 1001)
    rise = initial + (target - initial) * (1 - np.exp(-np.clip(t - 0.01, 0, None) / TAU))
    dip = np.where(t < 0.01, -sgn * 2e-6 * np.sin(np.pi * t / 0.01), 0.0)
    m = step_metrics(t, rise + dip, initial=initial, target=target, band=10e-6)
    assert m.undershoot_m == pytest.approx(2e-6, rel=1e-9, abs=0)
    m0 = step_metrics(t, rise, initial=initial, target=target, band=10e-6)
    assert m0.undershoot_m == 0.0
