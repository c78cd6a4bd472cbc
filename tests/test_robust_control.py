"""The in-loop disturbance observer of the VCM cascade, its stationary gain, robustness
rows and the robustness CLI options.

Sources: the plant and its 2 mm step target from Wang et al. 2014 (section 3: +-1.5 um
band; the robust target of 75 ms / 1.5 % overshoot is this library's); the Kalman
gain cross-checks (filterpy recursion, python-control dlqe); NEES/NIS chi-square
intervals from Bar-Shalom, Li & Kirubarajan 2001, section 5.4.
"""

import dataclasses

import numpy as np
import pytest

from stagectl.cli import main
from stagectl.stages.vcm_xy.cascade import CascadeGains
from stagectl.stages.vcm_xy.cascade_observer import AxisObserver
from stagectl.errors import StagectlInputError
from stagectl.estimation.disturbance import (StationaryObserver, augment, chi2_bounds,
                                             monte_carlo_nees)
from stagectl.stages.vcm_xy.experiments import robust as vr
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.scale import parse_scales, scale_vcm_params
from stagectl.trajectories import Dwell

P, _ = load_vcm()
DT = 1e-4
Q = 0.5e-6


def _rigid(M=4.306, mu=120.0):
    A = np.array([[0.0, 1.0], [0.0, -mu / M]])
    B = np.array([[0.0], [1.0 / M]])
    H = np.array([[1.0, 0.0]])
    return A, B, H


def test_stationary_gain_matches_filterpy_recursion_and_dlqe():
    obs = StationaryObserver.design(*_rigid(), dt=DT, force_psd=1e-2, disturbance_psd=1e5,
                                    meas_var=Q**2 / 12)
    # python-control's dlqe is the predictor form: L = F K
    np.testing.assert_allclose(obs.dlqe_gain(), obs.F @ obs.K, rtol=1e-6)
    # filterpy's recursion from a wide prior converges to the same gain
    kf = obs.filterpy(P0=np.diag([1e-10, 1e-2, 1e2]))
    for _ in range(5000):
        kf.predict(u=np.array([[0.0]]))
        kf.update(np.array([[0.0]]))
    np.testing.assert_allclose(kf.K, obs.K, rtol=1e-5)
    # and the a-priori covariance to the Riccati solution
    np.testing.assert_allclose(kf.P_prior, obs.P, rtol=1e-5)


def test_disturbance_estimate_converges_to_a_constant_load_offline():
    # the discrete model itself, a constant 3 N load, no known force: d_hat -> 3 N
    obs = StationaryObserver.design(*_rigid(), dt=DT, force_psd=1e-2, disturbance_psd=1e5,
                                    meas_var=Q**2 / 12)
    x = np.array([0.0, 0.0, 3.0])
    z = []
    for _ in range(3000):
        z.append(np.rint(x[0] / Q) * Q)                   # 0.5 um encoder
        x = obs.F @ x
    xs, _ = obs.run(np.array(z), np.zeros(3000))
    assert xs[-1, 2] == pytest.approx(3.0, abs=0.05)
    assert xs[-1, 1] == pytest.approx(x[1], rel=0.01)


def test_in_loop_observer_estimates_and_rejects_a_constant_load():
    # X holding position, friction off, a 3 N load on the table: the kernel's d_hat
    # converges to it and the table returns to the target (within one count)
    g = CascadeGains.observer_design(P, "x")
    from stagectl.stages.vcm_xy.cascade import CascadeController
    from stagectl.stages.vcm_xy.plants import vcm_sampled_plant
    from stagectl.sim import simulate

    ctrl = CascadeController(g, Dwell(0.0, 0.1, axis="x"), observer=AxisObserver.design(P, "x", g))
    plant = vcm_sampled_plant(P, "x", friction=False)
    r = simulate(plant, ctrl, 0.1, disturbances={"F_table": lambda t: 3.0 * (t >= 0.01)})
    late = r.t > 0.07
    assert np.mean(r["d_hat"][late]) == pytest.approx(3.0, abs=0.1)
    assert np.max(np.abs(r["pos_table"][late])) <= Q
    # with the fixed compensation alone the estimate is not fed back: the integral is
    # slower, the table is still off by more than a count at the same time
    g0 = CascadeGains.design_rule(P, "x")
    r0 = simulate(plant, CascadeController(g0, Dwell(0.0, 0.1, axis="x")), 0.1,
                  disturbances={"F_table": lambda t: 3.0 * (t >= 0.01)})
    assert np.max(np.abs(r0["pos_table"][late])) > Q


def test_nees_and_nis_inside_their_chi_square_intervals_on_a_linear_gaussian_case():
    obs = StationaryObserver.design(*_rigid(), dt=DT, force_psd=1e-2, disturbance_psd=1e5,
                                    meas_var=Q**2 / 12)
    mc = monte_carlo_nees(obs, runs=30, steps=300, rng=np.random.default_rng(7))
    lo, hi = mc["nees_bounds"]
    assert lo < mc["nees_mean"] < hi
    assert mc["nis_bounds"][0] < mc["nis_mean"] < mc["nis_bounds"][1]
    assert mc["nees_inside"] > 0.85
    # a filter that believes its encoder 100x better than it is fails the NIS test on
    # data drawn from the true model
    from stagectl.estimation.disturbance import nis
    bad = StationaryObserver.design(*_rigid(), dt=DT, force_psd=1e-2, disturbance_psd=1e5,
                                    meas_var=Q**2 / 1200)
    rng = np.random.default_rng(3)
    x, z = np.zeros(3), []
    Lq = np.linalg.cholesky(obs.Q + 1e-30 * np.eye(3))
    for _ in range(2000):
        z.append(x[0] + rng.normal(0.0, np.sqrt(obs.R[0, 0])))
        x = obs.F @ x + Lq @ rng.standard_normal(3)
    _, innov = bad.run(np.array(z), np.zeros(2000))
    assert np.mean(nis(innov[100:], bad.innovation_covariance())) > chi2_bounds(1, 1900)[1]
    _, innov = obs.run(np.array(z), np.zeros(2000))
    lo, hi = chi2_bounds(1, 1900)
    assert np.mean(nis(innov[100:], obs.innovation_covariance())) < hi * 1.1


def test_chi2_bounds_table():
    # chi-square(2000) 2.5 % / 97.5 % quantiles 1878.1 / 2126.0 (standard tables), / 1000
    lo, hi = chi2_bounds(2, 1000)
    assert lo == pytest.approx(1.8781, abs=2e-3) and hi == pytest.approx(2.1260, abs=2e-3)


@pytest.mark.parametrize("friction", [0.0, 2.0])
def test_observer_step_holds_where_the_fixed_compensation_fails(friction):
    # measured: fixed compensation at friction 0x / 2x ends 4.2 / 2.3 um off (not settled)
    g_obs = vr.controller(P, "x", "observer")
    g_fix = vr.controller(P, "x", "fixed")
    row = vr.step_case(P, "x", g_obs, {"friction": friction})
    assert row["settling_time_s"] is not None and row["settling_time_s"] <= 0.075
    assert row["overshoot_pct"] <= 1.5 and row["meets_target"]
    fixed = vr.step_case(P, "x", g_fix, {"friction": friction})
    assert not fixed["meets_target"]
    assert fixed["settling_time_s"] is None and "not settled within 250 ms" in fixed["not_settled"]


def test_observer_step_holds_with_heavier_masses():
    row = vr.step_case(P, "x", vr.controller(P, "x", "observer"), {"mass": 1.2})
    assert row["meets_target"] and abs(row["steady_state_error_m"]) < 1.5e-6


def test_nominal_design_rule_is_unchanged_by_the_new_fields():
    g = CascadeGains.design_rule(P, "x")
    assert g.velocity_estimator == "diff" and g.friction_compensation == "fixed"
    assert not g.uses_observer


def test_plant_scaling():
    q = scale_vcm_params(P, {"friction": 0.5, "mass": 1.2, "Fc": 2.0})
    assert q.Fc == pytest.approx(11.0) and q.Fst == pytest.approx(4.5) and q.mu == pytest.approx(60.0)
    assert q.M3 == pytest.approx(P.M3 * 1.2) and q.Mr == pytest.approx(P.Mr * 1.2)
    with pytest.raises(StagectlInputError, match="unknown plant scale key 'Fq'"):
        scale_vcm_params(P, {"Fq": 2.0})
    with pytest.raises(StagectlInputError, match="Fc=-1"):
        scale_vcm_params(P, {"Fc": -1.0})
    assert parse_scales(["Fc=2", "Fc=1.5"]) == {"Fc": 3.0}
    with pytest.raises(StagectlInputError, match="KEY=FACTOR"):
        parse_scales(["Fc"])


def test_observer_input_errors():
    A, B, H = _rigid()
    with pytest.raises(StagectlInputError, match=r"B has shape \(3, 1\), expected \(2, 1\)"):
        augment(A, np.zeros((3, 1)), H)
    with pytest.raises(StagectlInputError, match=r"H has shape"):
        augment(A, B, np.zeros((1, 3)))
    with pytest.raises(StagectlInputError, match="force_psd = -1.0 must be a finite variance"):
        StationaryObserver.design(A, B, H, dt=DT, force_psd=-1.0, disturbance_psd=1.0, meas_var=1e-14)
    with pytest.raises(StagectlInputError, match=r"meas_var\[0\] = -1e-14"):
        StationaryObserver.design(A, B, H, dt=DT, force_psd=1.0, disturbance_psd=1.0, meas_var=-1e-14)
    with pytest.raises(StagectlInputError, match="friction_compensation must be one of"):
        dataclasses.replace(CascadeGains.design_rule(P, "x"), friction_compensation="magic")
    with pytest.raises(StagectlInputError, match="the observer needs force_psd > 0"):
        dataclasses.replace(CascadeGains.design_rule(P, "x"), velocity_estimator="kf")


def test_cli_unknown_plant_scale_key_exits_2(capsys):
    assert main(["step", "--axis", "x", "--plant-scale", "Fcc=2"]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'Fcc'" in err and "Traceback" not in err


def test_cli_negative_variance_exits_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["estimate", "--axis", "x", "--disturbance-psd", "-5"])
    assert e.value.code == 2
    assert "--disturbance-psd" in capsys.readouterr().err


def test_cli_plant_scale_runs_the_controller_on_the_perturbed_plant(capsys):
    import json

    assert main(["step", "--axis", "x", "--plant-scale", "friction=0", "--friction", "fixed",
                 "--json"]) == 0
    fixed = json.loads(capsys.readouterr().out)
    assert fixed["settling_time_s"] is None and fixed["not_settled"].startswith("not settled within")
    assert main(["step", "--axis", "x", "--plant-scale", "friction=0", "--json"]) == 0
    obs = json.loads(capsys.readouterr().out)
    assert obs["friction"] == "observer" and obs["settling_time_s"] <= 0.075


def test_estimate_velocity_beats_backward_difference_tenfold():
    # X, 0.5 um encoder at 10 kHz, the estimation tuning of `stagectl estimate`
    from stagectl.cli.estimate import DISTURBANCE_PSD, FORCE_PSD
    from stagectl.stages.vcm_xy.experiments.estimate import estimation_run

    g = dataclasses.replace(CascadeGains.design_rule(P, "x"), velocity_estimator="kf",
                            disturbance_psd=DISTURBANCE_PSD, force_psd=FORCE_PSD)
    r = estimation_run(P, "x", "step", gains=g, mc_runs=5, mc_steps=200)
    assert r["velocity_rms_error_diff"] >= 10 * r["velocity_rms_error_kf"]
    assert r["disturbance_rms_error_N"] < 2.0
