"""VCM X/Y bond-graph plants against hand derivations (Wang et al. 2014, section 2.2)."""

import control as ct
import numpy as np
import pytest

from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.plants import (vcm_axis_with_drive, vcm_dc_gains, vcm_drive, vcm_x_axis,
                                 vcm_y_axis)

P, _ = load_vcm()


def rigid_body_poles(p, m):
    """Coil and load moving as one mass m: (Lm s + Rm)(m s + mu) + KF KB = 0."""
    return np.roots([p.Lm * m, p.Rm * m + p.Lm * p.mu, p.Rm * p.mu + p.KF * p.KB])


def test_dc_gain_velocity_matches_hand_derivation():
    # at constant speed every spring carries mu v and KF i = mu v, so U = (Rm mu/KF + KB) v
    expected_v = 1.0 / (P.KB + P.Rm * P.mu / P.KF)
    expected_i = P.mu * expected_v / P.KF
    for sys in (vcm_x_axis(P), vcm_y_axis(P)):
        g = vcm_dc_gains(sys)
        assert g["vel_table/U"] == pytest.approx(expected_v, rel=1e-12, abs=0)
        assert g["vel_coil/U"] == pytest.approx(expected_v, rel=1e-12, abs=0)
        assert g["i_coil/U"] == pytest.approx(expected_i, rel=1e-12, abs=0)
        assert g["pos_table/U"] == float("inf")


@pytest.mark.parametrize("axis, trace", [
    # trace(A) = sum of the diagonal: electrical, coil, (fin), table terms
    ("x", -P.Rm / P.Lm - P.C1 / P.Mr - (P.C1 + P.mu) / P.M3),
    ("y", -P.Rm / P.Lm - P.C1 / P.Mr - (P.C1 + P.C2) / P.M1 - (P.C2 + P.mu) / P.M2),
])
def test_pole_sum_is_trace(axis, trace):
    sys = vcm_x_axis(P) if axis == "x" else vcm_y_axis(P)
    assert np.sum(sys.poles()).real == pytest.approx(trace, rel=1e-10)
    assert np.sum(sys.poles()).imag == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("axis, m_other, c_other", [("x", P.M3, P.mu), ("y", P.M1, P.C2)])
def test_connection_spring_mode(axis, m_other, c_other):
    # K1 couples the coil to the next body (mass m, damped to ground by c): two-mass mode
    # w = sqrt(K1 / m_eff), m_eff = Mr m/(Mr + m); sigma = (C1 + c (Mr/(Mr+m))^2) / (2 m_eff)
    sys = vcm_x_axis(P) if axis == "x" else vcm_y_axis(P)
    fast = max(sys.poles(), key=lambda s: abs(s.imag))
    m_eff = P.Mr * m_other / (P.Mr + m_other)
    share = P.Mr / (P.Mr + m_other)
    assert abs(fast) == pytest.approx(np.sqrt(P.K1 / m_eff), rel=0.01)
    assert -fast.real == pytest.approx((P.C1 + c_other * share**2) / (2 * m_eff), rel=0.03)


def test_x_slow_poles_match_rigid_body():
    # with K1 = 2.6e7 N/m the slow pair is the rigid coil + table of mass Mr + M3
    sys = vcm_x_axis(P)
    slow = sorted([s for s in sys.poles() if 0 < abs(s) < 2000], key=lambda s: s.imag)
    rb = sorted(rigid_body_poles(P, P.Mr + P.M3), key=lambda s: s.imag)
    for s, r in zip(slow, rb):
        assert abs(s) == pytest.approx(abs(r), rel=0.02)
        assert s.real == pytest.approx(r.real, rel=0.03)
    assert np.min(np.abs(sys.poles())) == pytest.approx(0.0, abs=1e-9)   # position integrator


def test_signal_names():
    x, y = vcm_x_axis(P), vcm_y_axis(P)
    assert x.input_labels == ["U", "F_coil", "F_table"] == y.input_labels
    assert x.output_labels == ["pos_table", "vel_table", "i_coil", "vel_coil"] == y.output_labels
    assert x.nstates == 5 and y.nstates == 7       # 4 and 6 bond-graph states + position
    assert y.state_labels[:6] == ["p2_flux", "p6_coil", "q9_K1", "p12_fin", "q15_Keq", "p18_table"]


@pytest.mark.parametrize("axis", ["x", "y"])
def test_drive_equals_interconnect(axis):
    # the PWM driver of eq 20 in series, built by hand, equals python-control's interconnect
    axis_sys = vcm_x_axis(P) if axis == "x" else vcm_y_axis(P)
    ic = ct.interconnect([vcm_drive(P), axis_sys], inputs=["u_cmd", "F_coil", "F_table"],
                         outputs=axis_sys.output_labels + ["U"])
    mine = vcm_axis_with_drive(P, axis)
    w = np.logspace(0, 5, 40)
    for i in range(3):
        for o in range(5):
            np.testing.assert_allclose(mine[o, i].frequency_response(w).complex,
                                       ic[o, i].frequency_response(w).complex,
                                       rtol=1e-8, atol=1e-14)
