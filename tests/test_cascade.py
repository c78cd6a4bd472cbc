"""Cascaded force-compensation controller (stagectl.stages.vcm_xy.cascade): design rules
(27)-(30), compiled vs Python path, the issue-3 step targets, force compensation vs
PID only, the Y-axis velocity feedback choice, and bad input."""

import dataclasses
import math

import numpy as np
import pytest

from stagectl.stages.vcm_xy.cascade import (CascadeController, CascadeDesign, CascadeGains,
                                      CoilProfile, check_trajectory, loop_frequency,
                                      moving_mass, resolve_gains, simulate_axis, step_reference)
from stagectl.errors import ModelFileError, StagectlInputError
from stagectl.metrics.step import step_metrics
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.plants import vcm_sampled_plant
from stagectl.sim import simulate
from stagectl.trajectories import Circle, ParabolicMove, SCurveMove, TimeWarp

P, _ = load_vcm()
D = CascadeDesign.from_model()


@pytest.mark.parametrize("axis, mass", [("x", 0.3 + 4.006), ("y", 0.3 + 1.205 + 1.2)])
def test_design_rules_27_to_30(axis, mass):
    g = CascadeGains.design_rule(P, axis)
    f = P.KF * g.Ki                                    # N per control volt, eq 23
    w = loop_frequency(D.settling_time, D.band, D.step_height)
    assert moving_mass(P, axis) == pytest.approx(mass)
    assert g.Ka * f == pytest.approx(mass)             # (27) Ka = M/(Ki Kf)
    assert g.KF * f == pytest.approx(P.Fc)             # (28) KF = Fc/(Ki Kf)
    assert g.Kv * g.Kv0 * f == pytest.approx(2 * D.zeta * mass * w)   # (29) C = 2 zeta M w
    assert g.Kp * f == pytest.approx(mass * w * w)    # (30) K = M w^2
    assert g.Kv * (g.Kv1 - g.Kv0) * f == pytest.approx(P.mu)          # viscous feed-forward
    # Y coil-position term (an option, off by default): the coil (Mr + M1) critically
    # damped by C; none on X
    C = 2 * D.zeta * mass * w
    assert g.Kpc == 0.0
    kpc = g.with_coil_position_term(P, axis).Kpc
    assert kpc * f == pytest.approx(C * C / (4 * (P.Mr + P.M1)) if axis == "y" else 0.0,
                                 rel=1e-6, abs=0)


def test_ki_calibration_round_trip():
    # a calibration, not a prediction: the model file's Ki (0.1 A/V) is derived from the
    # paper's X gain Ka = 0.5 (Wang et al. 2014, section 3) through rule 27, Ki KF = M / Ka.
    # Round trip: the Ki that Ka = 0.5 gives, fed back through rule 27, returns Ka = 0.5
    ki = moving_mass(P, "x") / (0.5 * P.KF)
    assert ki == pytest.approx(D.Ki, rel=2e-3)            # the stored, rounded value
    g = CascadeGains.design_rule(P, "x", dataclasses.replace(D, Ki=ki))
    assert g.Ka == pytest.approx(0.5, rel=1e-6)


# z from scipy.optimize.brentq on the same equations (independent solver)
@pytest.mark.parametrize("order, z", [(2, 9.55173), (3, 11.57146)])
def test_loop_frequency(order, z):
    w = loop_frequency(0.06, 1.5e-6, 2e-3, order=order)
    zz = w * 0.06
    poly = 1 + zz + (zz * zz / 2 if order == 3 else 0)
    assert poly * math.exp(-zz) == pytest.approx(1.5e-6 / 2e-3, rel=1e-9, abs=0)
    assert zz == pytest.approx(z, abs=1e-4)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_compiled_and_python_paths_agree(axis):
    # Y: with the coil profile (smoothed friction lead, coil friction on the coil
    # velocity) and the optional coil-position term Kpc
    g = CascadeGains.design_rule(P, axis).with_coil_position_term(P, axis)
    traj = SCurveMove(0.0, 1e-3, v_max=0.1, a_max=10.0, j_max=2000.0, axis=axis)
    plant = vcm_sampled_plant(P, axis)
    cp = CoilProfile.from_params(P, axis, g.friction_linear_zone)
    assert (cp is None) == (axis == "x") and (g.Kpc > 0) == (axis == "y")
    from stagectl.stages.vcm_xy._kernel import _cascade_kernel

    before = set(_cascade_kernel.signatures)
    a = simulate(plant, CascadeController(g, traj, coil_profile=cp), 0.01, compiled=True)
    b = simulate(plant, CascadeController(g, traj, coil_profile=cp), 0.01, compiled=False)
    for name in ("pos_table", "u_cmd", "i_ref", "U_c"):
        assert np.allclose(a[name], b[name], rtol=1e-9, atol=1e-12), name
    # both paths call the kernel with the same argument types: it compiles once, not once
    # for each (the compiled loop hands it the reference row as the Python path does).
    # With a warm cache the compiled loop is loaded, not compiled, and adds no signature
    # to the dispatcher; the Python path then adds the one: at most one either way
    new = set(_cascade_kernel.signatures) - before
    assert len(new) <= 1, new


# Issue 3 targets for the design-rule gains on the 2 mm step (Wang et al. 2014, section 3:
# X 63 ms / 1.1 %, Y 65 ms / 0.5 %, +-1.5 um steady state).  Design targets, predicted:
# the gains are computed for a 60 ms settling time (the model's [control] group), nothing
# is calibrated to the simulated step
@pytest.mark.parametrize("axis", ["x", "y"])
def test_step_meets_issue_targets(axis):
    g = CascadeGains.design_rule(P, axis)
    r = simulate_axis(P, axis, g, step_reference(0.0, 2e-3, axis=axis, duration=0.2))
    m = step_metrics(r.t, r["pos_table"], initial=0.0, target=2e-3, band=1.5e-6)
    assert 0.050 <= m.settling_time_s <= 0.075
    assert m.overshoot_pct <= 1.5
    assert m.steady_state_max_error_m <= 1.5e-6
    assert np.max(np.abs(r["u_cmd"])) * P.Ks <= P.U_max + 1e-9


def test_current_limit_acts_the_same_both_ways():
    # the X plant, its friction and the cascade are odd-symmetric, so a step down is the
    # mirror of the step up, also while the current limit holds (0.3 A here; the unlimited
    # 2 mm step peaks at 0.41 A) and the anti-windup freezes the position integral there
    g = dataclasses.replace(CascadeGains.design_rule(P, "x"), I_max=0.3)
    up, down = (simulate_axis(P, "x", g, step_reference(0.0, h, axis="x", duration=0.2))
                for h in (2e-3, -2e-3))
    assert np.max(up["i_ref"]) == pytest.approx(0.3, rel=1e-12, abs=0)
    assert np.min(down["i_ref"]) == pytest.approx(-0.3, rel=1e-12, abs=0)
    for name in ("pos_table", "i_ref", "u_cmd"):
        np.testing.assert_allclose(down[name], -up[name], rtol=0,
                                   atol=1e-12 * np.max(np.abs(up[name])), err_msg=name)
    m = step_metrics(up.t, up["pos_table"], initial=0.0, target=2e-3, band=1.5e-6)
    assert m.overshoot_pct <= 1.5                      # no wind-up overshoot (measured 0 %)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_force_compensation_beats_pid_only(axis):
    g = CascadeGains.design_rule(P, axis)
    traj = ParabolicMove(-5e-3, 5e-3, duration=0.25, axis=axis)
    errs = []
    for gains, profile in ((g, True), (g.without_compensation(), False)):
        r = simulate_axis(P, axis, gains, traj, coil_profile=profile)
        errs.append(np.max(np.abs(r["pos_table"] - r["x_ref"])))
    assert errs[0] < 0.25 * errs[1]
    assert errs[1] > 50e-6                    # the PID-only loop lags by tens of um


@pytest.mark.parametrize("source, unstable", [("coil", False), ("encoder", True), ("table", True)])
def test_y_table_velocity_feedback_is_unstable(source, unstable):
    # why the Y damping loop feeds back the coil velocity: with the table velocity the
    # 67 Hz fin-table mode (Keq = 1.2e5 N/m, C2 = 110 N*s/m) grows into a limit cycle
    # at the voltage limit.  Friction-free plant: stiction would hide the growth.
    p = dataclasses.replace(P, Fc=0.0, Fst=0.0)
    g = dataclasses.replace(CascadeGains.design_rule(p, "y"), velocity_feedback=source)
    r = simulate_axis(p, "y", g, step_reference(0.0, 2e-3, axis="y", duration=0.25),
                      friction=False)
    e = np.abs(r["pos_table"] - 2e-3)
    late = np.max(e[r.t > 0.2])
    if unstable:
        assert late > 100e-6 and late > 2 * np.max(e[(r.t > 0.08) & (r.t < 0.1)])
    else:
        assert late < 1e-6


def test_coil_profile_static_lead():
    # at constant acceleration and speed above vs the link carries M2 a + mu v + F2
    cp = CoilProfile.from_params(P, "y")
    t = np.arange(0, 0.05, 1e-5)
    a = np.full_like(t, 2.0)
    v = 0.05 + a * t
    d1, d2, dfric = cp.lead_derivatives(t, v, a)
    # d' -> (M2 a' + mu a)/Keq once the 0.9 ms link lag has passed (a' = 0); the
    # zero-order hold of the link force adds h/(2 tau) = 0.5 % with h = 10 us
    assert d1[-1] == pytest.approx(P.mu * 2.0 / P.Keq, rel=1e-2)
    assert abs(d2[-1]) < 1e-6
    assert np.max(np.abs(dfric[t > 0.01])) < 1e-9       # smoothing a constant friction: no change
    assert CoilProfile.from_params(P, "x") is None


def test_coil_profile_friction_smoothing_is_zero_phase():
    # a reversal v_r = a (t - t0): the switched table friction (eq 5 shape, linear zone)
    # and its smoothed form cross zero at the same time t0 (a centred window), keep the
    # end values, and the window spreads the 9 N step (0.3 ms) over about half its width
    cp = CoilProfile.from_params(P, "y", P.vs / 10, friction_smoothing=4e-3)
    assert cp.friction_smoothing == 4e-3
    t = np.arange(0, 0.04, 1e-5)
    v = 3.0 * (t - 0.02)
    a = np.full_like(t, 3.0)
    d1, d2, dfric = cp.lead_derivatives(t, v, a)
    sgn = np.clip(v / cp.v_lin, -1, 1)
    fric = sgn * (cp.F_table + (cp.F_table_static - cp.F_table) * np.exp(-(v / cp.vs) ** 2))
    smooth = fric + dfric
    k0 = int(np.argmin(np.abs(t - 0.02)))
    assert abs(smooth[k0]) < 1e-9 and abs(fric[k0]) < 1e-9
    assert smooth[0] == pytest.approx(fric[0]) and smooth[-1] == pytest.approx(fric[-1])
    for f, lo, hi in ((fric, 0.0, 0.5e-3), (smooth, 1e-3, 4e-3)):
        rising = t[np.abs(f) < 0.8 * cp.F_table_static]
        assert lo < rising[-1] - rising[0] < hi
    # without the window the lead is the switched friction (the behaviour before)
    d1_0, _, dfric_0 = dataclasses.replace(cp, friction_smoothing=0.0).lead_derivatives(t, v, a)
    assert np.all(dfric_0 == 0.0)
    late = t > 0.01                     # past the start transient of the link (d = 0 at t = 0)
    assert (np.max(np.abs(np.gradient(d1, t)[late]))            # coil acceleration of the lead
            < 0.2 * np.max(np.abs(np.gradient(d1_0, t)[late])))


def test_y_friction_lead_cuts_circle_error():
    # half a 4 mm circle at 12.6 mm/s (Wang et al. 2014 Fig 16: +-3 um; issue 3: +-5 um;
    # predicted: nothing in the model is calibrated to a circle);
    # the previous Y lead (switched friction, coil friction on v_r) misses it by a
    # factor two, measured 11.2 um on the full circle
    g = CascadeGains.design_rule(P, "y")
    traj = TimeWarp(Circle(4e-3, 4e-3 * math.pi, turns=0.5), 0.1)
    new = simulate_axis(P, "y", g, traj, traj_axis="y")
    old = simulate_axis(P, "y", g, traj, traj_axis="y", coil_friction=False,
                        friction_smoothing=0.0)
    e_new, e_old = (np.max(np.abs(r["pos_table"] - r["x_ref"])) for r in (new, old))
    assert e_new < 5e-6
    assert e_new < 0.4 * e_old


@pytest.mark.parametrize("traj, match", [
    (ParabolicMove(0.0, 30e-3, duration=1.0), "beyond the 50 mm stroke"),
    (ParabolicMove(0.0, 20e-3, duration=0.01), "V on axis x, beyond 90% of the 48 V supply"),
])
def test_infeasible_trajectories_rejected(traj, match):
    with pytest.raises(StagectlInputError, match=match):
        check_trajectory(traj, P, "x")
    with pytest.raises(StagectlInputError, match=match):
        simulate_axis(P, "x", CascadeGains.design_rule(P, "x"), traj)


def test_gain_sets_and_file(tmp_path):
    f = tmp_path / "gains.toml"
    f.write_text('[Ka]\nvalue = 0.5\nunit = "V/(m/s^2)"\nsource = "test"\n'
                 '[KF]\nvalue = 1.2\nunit = "V"\nsource = "test"\n'
                 '[Kv]\nvalue = 0.16\nunit = "V*s/m"\nsource = "test"\n'
                 '[Kp]\nvalue = 12.7\nunit = "V/mm"\nsource = "test"\n')
    g = resolve_gains(str(f), P, "x")
    assert (g.Ka, g.KF, g.Kv, g.Kp) == (0.5, 1.2, 0.16, pytest.approx(12700.0))
    for name in ("paper-sim", "paper-exp", "design-rule"):
        assert resolve_gains(name, P, "y").Ka > 0
    with pytest.raises(StagectlInputError, match="neither one of"):
        resolve_gains("fastest", P, "x")
    f.write_text('[Ka]\nvalue = 0.5\nunit = "V"\nsource = "test"\n')
    with pytest.raises(ModelFileError, match="not a V/\\(m/s\\^2\\) quantity"):
        resolve_gains(str(f), P, "x")
    # a misspelt optional gain is refused, naming the file, the key and the closest known key
    # (else the filter would silently stay at its default)
    good = ('[Ka]\nvalue = 0.5\nunit = "V/(m/s^2)"\nsource = "test"\n'
            '[KF]\nvalue = 1.2\nunit = "V"\nsource = "test"\n'
            '[Kv]\nvalue = 0.16\nunit = "V*s/m"\nsource = "test"\n'
            '[Kp]\nvalue = 12.7\nunit = "V/mm"\nsource = "test"\n')
    f.write_text(good + '[velocity_filtre]\nvalue = 1e-3\nunit = "s"\nsource = "test"\n')
    with pytest.raises(ModelFileError, match=r"gains\.toml: key 'velocity_filtre': unknown key "
                       r"\(did you mean 'velocity_filter'\?\)"):
        CascadeGains.from_file(f, P, "x")
    f.write_text(good + '[KI]\nvalue = 3.0\nunit = "V/(m*s)"\nsource = "test"\n')
    assert CascadeGains.from_file(f, P, "x").KI == 3.0


def test_one_axis_check():
    # every axis-taking entry point refuses an unknown axis with the same message
    from stagectl.stages.vcm_xy.cascade import moving_mass
    from stagectl.stages.vcm_xy.plants import check_axis, vcm_axis_matrices

    for call in (lambda: check_axis("z"), lambda: moving_mass(P, "z"),
                 lambda: CascadeGains.design_rule(P, "z"), lambda: CascadeGains.paper_sim(P, "z"),
                 lambda: vcm_axis_matrices(P, "z")):
        with pytest.raises(StagectlInputError, match="axis must be 'x' or 'y', got 'z'"):
            call()
    assert check_axis("y") == "y"


def test_bad_gains_rejected():
    g = CascadeGains.design_rule(P, "x")
    with pytest.raises(StagectlInputError, match="whole multiple"):
        dataclasses.replace(g, current_rate=25e3)
    with pytest.raises(StagectlInputError, match="must be finite and >= 0"):
        dataclasses.replace(g, Kp=-1.0)
