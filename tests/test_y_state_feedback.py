"""The Y state feedback on the full coil/fin/table observer (``position_loop = "state"``).

Sources: the Y axis model of Wang et al. 2014 (eqs 15-17: coil Mr, connection K1/C1, fin
M1, link Keq/C2, table M2) and its coil lead (eq 32); the 2 mm step and its +-1.5 um
band (section 3); the robust target of 75 ms / 1.5 % overshoot is this library's.  Pole
placement by Ackermann's formula (Franklin, Powell & Workman 1998, ch. 8).
"""

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from stagectl.cli import main
from stagectl.cli._vcm_args import DEFAULT_FRICTION
from stagectl.errors import StagectlInputError
from stagectl.stages.vcm_xy.cascade import CascadeController, CascadeGains, CoilProfile, step_reference
from stagectl.stages.vcm_xy.cascade_observer import (AxisObserver, _model, link_frequency,
                                                     state_feedback_gain)
from stagectl.stages.vcm_xy.experiments import robust as vr
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.plants import vcm_axis_matrices

P, _ = load_vcm()


def test_full_observer_model_has_the_plants_mechanical_modes():
    # independent path: the bond-graph Y model (plants.py) without its electrical state
    A, *_ = _model(P, "y", "full")
    Ap, _, _ = vcm_axis_matrices(P, "y")
    mech = [1, 2, 3, 4, 5, 6]                    # p6, q9, p12, q15, p18, position
    ev = np.sort_complex(np.linalg.eigvals(A))
    evp = np.sort_complex(np.linalg.eigvals(Ap[np.ix_(mech, mech)]))
    np.testing.assert_allclose(ev, evp, rtol=1e-7, atol=1e-6)
    # the two modes: the fin-table link (67 Hz, section 2.2 values) and the coil connection
    f = np.abs(ev[np.abs(ev.imag) > 1].imag) / (2 * np.pi)
    assert 60 < f.min() < 70 and 1500 < f.max() < 1800
    assert 67.0 < link_frequency(P) / (2 * np.pi) < 68.0


def _closed_loop_poles(g):
    A, B, *_ = _model(P, "y", "model")
    dt = 1.0 / g.position_rate
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n], Aa[n, 0] = A, 1.0
    M = np.zeros((n + 2, n + 2))
    M[:n + 1, :n + 1], M[:n + 1, n + 1:] = Aa, np.vstack([B, [[0.0]]])
    E = scipy.linalg.expm(M * dt)
    F, G = E[:n + 1, :n + 1], E[:n + 1, n + 1:]
    k = state_feedback_gain(P, g)
    w, zl, wl = g.state_bandwidth, g.state_link_damping, link_frequency(P)
    want = np.array([-w, -w, -g.state_integral_ratio * w,
                     wl * (-zl + 1j * np.sqrt(1 - zl * zl)), wl * (-zl - 1j * np.sqrt(1 - zl * zl))])
    return F - G @ k[None, :], want, dt


def test_pole_placement_puts_the_closed_loop_poles_where_asked():
    g = CascadeGains.state_design(P)
    # the design's triple pole (integrator at the table's pair): compare characteristic
    # polynomials, whose coefficients are well conditioned where repeated roots are not
    Acl, want, dt = _closed_loop_poles(g)
    np.testing.assert_allclose(np.poly(Acl), np.real(np.poly(np.exp(want * dt))), atol=1e-9)
    # distinct integrator pole: the eigenvalues themselves
    Acl, want, dt = _closed_loop_poles(dataclasses.replace(g, state_integral_ratio=0.35))
    s = np.log(np.linalg.eigvals(Acl).astype(complex)) / dt
    np.testing.assert_allclose(np.sort_complex(s), np.sort_complex(want), rtol=2e-3)
    # without the integrator the last gain is zero and the four poles still land
    g0 = dataclasses.replace(g, state_integral_ratio=0.0)
    assert state_feedback_gain(P, g0)[4] == 0.0


def test_state_reference_columns_carry_the_coil_lead_of_eq_32():
    g = CascadeGains.state_design(P)
    traj = step_reference(0.0, 2e-3, axis="y", duration=0.25)
    prof = CoilProfile.from_params(P, "y", g.friction_linear_zone)
    c = CascadeController(g, traj, coil_profile=prof, observer=AxisObserver.design(P, "y", g))
    t = np.arange(0, 0.1, 1e-4)
    ref = c.reference(t)
    assert ref.shape == (len(t), 9)
    # the lead is the link deflection the table's force needs: C2 d' + Keq d = M2 a + mu v + F
    i = np.argmax(ref[:, 6])                                 # peak speed: a ~ 0, d' ~ 0
    F_table = P.Fc * (1 - P.friction_coil_share)
    assert ref[i, 5] == pytest.approx((P.mu * ref[i, 6] + F_table) / P.Keq, rel=0.03)
    # the table's nominal friction column at speed: its Coulomb share
    assert ref[i, 8] == pytest.approx(F_table, rel=1e-3)
    # the cascade keeps its five columns
    c5 = CascadeController(CascadeGains.design_rule(P, "y"), traj, coil_profile=prof)
    assert c5.reference(t).shape == (len(t), 5)


@pytest.mark.parametrize("scales", [{"friction": 1.0}, {"friction": 0.5}])
def test_y_state_loop_meets_the_robust_step_target(scales):
    row = vr.step_case(P, "y", vr.controller(P, "y", "state"), scales)
    assert row["settling_time_s"] is not None and row["settling_time_s"] <= 0.075
    assert row["overshoot_pct"] <= 1.5 and row["meets_target"]


def test_state_loop_needs_its_observer_and_the_y_axis():
    g = CascadeGains.design_rule(P, "y")
    with pytest.raises(StagectlInputError, match="position_loop 'state' needs"):
        dataclasses.replace(g, position_loop="state")
    with pytest.raises(StagectlInputError, match="position_loop must be one of"):
        dataclasses.replace(g, position_loop="lqr")
    with pytest.raises(StagectlInputError, match="Y axis"):
        CascadeGains.state_design(P, "x")
    with pytest.raises(StagectlInputError, match="Y axis"):
        vr.controller(P, "x", "state")


def test_cli_state_flag_errors_name_the_flag(capsys):
    assert main(["step", "--axis", "x", "--friction", "state"]) == 2
    err = capsys.readouterr().err
    assert "--friction state" in err and "Traceback" not in err
    assert main(["step", "--axis", "y", "--friction", "state", "--velocity", "kf"]) == 2
    assert "--velocity diff" in capsys.readouterr().err


def test_defaults_agree_between_cli_and_benchmark():
    assert DEFAULT_FRICTION == vr.DEFAULT_CONTROLLERS


def test_linearised_observer_attributes_a_force_on_a_still_table_to_the_disturbance():
    # the observer block of the loop analysis: a coil current with the table held still
    # is taken as a load of -KF i, compensated by U_d = KF i / g = i / Ki (steady state)
    import control as ct

    from stagectl.stages.vcm_xy.loops import _observer_block

    g = CascadeGains.observer_design(P, "x")
    blk = _observer_block(P, "x", g, 1.0 / g.position_rate)
    dc = ct.dcgain(blk[0, 1])
    assert dc == pytest.approx(1.0 / g.Ki, rel=1e-6)


def test_loops_cli_describes_the_x_default_with_its_observer(capsys):
    import json

    assert main(["loops", "--stage", "vcm-x", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert "friction observer" in out["label"]
    assert all(v["stable"] for v in out["loops"].values())
    assert main(["loops", "--stage", "pzt-xy", "--friction", "observer"]) == 2
    assert "VCM stages only" in capsys.readouterr().err
