"""Robust cascade tuning: the CasADi rollout against the simulator, a known optimum,
infeasibility reports, the gains file and its use by the CLIs."""

import dataclasses
import json
import math
import os
import shutil

import control as ct
import numpy as np
import pytest

from stagectl import cli
from stagectl.stages.vcm_xy.cascade import CascadeGains, resolve_gains
from stagectl.errors import StagectlInputError
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.tuning.cascade import (OBSERVER_FIELDS, TUNED_FIELDS, CascadeProblem,
                                     CascadeTuner,
                                     InfeasibleTuningError, ObserverModel,
                                     observer_gain_function, peak_sensitivity,
                                     simulator_line_search)
from stagectl.tuning.gains_file import GainsFile, cascade_file, read_gains_file, write_gains_file
from stagectl.tuning.pid import PidTuner
from stagectl.stages.vcm_xy.tuning.scenarios import MASS_FIELDS, scenario_spec
from stagectl.tuning.scenarios import ScenarioSpec, monte_carlo_scenarios, tuning_scenarios

SPEC = scenario_spec()
from stagectl.stages.vcm_xy.tuning.verify import step_run, verify_step

P, MODEL = load_vcm()


def tuned_like(axis="x", **kw):
    """Design-rule gains with the 24 V supply and the voltage-limited step profile."""
    g = CascadeGains.design_rule(P, axis)
    return dataclasses.replace(g, U_supply=24.0, profile_voltage=0.8 * 24.0, **kw)


def run(monkeypatch, capsys, *args):
    try:
        rc = cli.main(list(args))
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


# -- a known optimum ------------------------------------------------------------------
def test_pid_tuner_finds_the_deadbeat_optimum_of_an_integrator():
    # y' = c u sampled with ZOH: y[k+1] = y[k] + c h u[k].  With P control the error
    # obeys e[k+1] = (1 - c h kp) e[k], so the (time-weighted) squared error is least
    # for the deadbeat gain kp = 1/(c h) with ki = kd = 0: the error is 0 from the first
    # sample on, and no other gains reach it (the k = 0 term cannot change).
    c, h = 50.0, 1e-3
    plant = ct.ss([[0.0]], [[c]], [[1.0]], [[0.0]])
    # starts: multiples of the tuner's nominal gains (half the actuator range on the
    # step, kp = 500) that lie on the stable side (c h kp < 2)
    tu = PidTuner(dt=h, horizon=0.05, step=1.0, u_max=1e3, overshoot=0.01, starts=(0.02, 0.06))
    tu.tune(plant)
    kp, ki, kd = tu.gains_
    assert kp == pytest.approx(1 / (c * h), rel=1e-5)
    # integral and derivative action negligible against P over the horizon
    assert ki * 0.05 < 1e-3 * kp and kd < 1e-3 * kp * h
    # the analytic minimum: only the k = 0 sample (error = step) is left, J = 1/N
    assert tu.result_.cost == pytest.approx(1 / 50, rel=1e-6)


# -- the rollout is the simulator's loop --------------------------------------------
def _rollout(axis, g, N=400, rq=0.0):
    from stagectl.stages.vcm_xy.plants import vcm_axis_matrices

    tu = CascadeTuner(CascadeProblem(horizon=0.04))
    n = vcm_axis_matrices(P, axis, drive=True)[0].shape[0]
    om = ObserverModel.from_gains(P, axis, g) if g.uses_observer else None
    f, _ = tu._step_function(axis, g, n, om, quantum=P.encoder_resolution)
    ref, _, _ = tu._reference(P, axis, g, N)
    th = np.array([getattr(g, k) for k in TUNED_FIELDS])
    K = (np.asarray(observer_gain_function(om)(g.force_psd, g.disturbance_psd)).ravel()
         if om is not None else np.zeros(3))
    pp = tu._scenario_vector(P, axis, 1 / g.current_rate)
    z0 = np.zeros(n + 6 + (5 if om is not None else 0))
    _, out = f.mapaccum("r", N)(z0, ref.T, np.tile(th[:, None], (1, N)),
                               np.tile(pp[:, None], (1, N)), np.tile(K[:, None], (1, N)),
                               [rq, 0.0], np.zeros((1, N)))
    return out


@pytest.mark.parametrize("qf, qd", [(1e-2, 1e5), (1e-1, 1e3), (1e-3, 1e7), (1.0, 1e4)])
def test_observer_gain_by_doubling_matches_scipy_riccati(qf, qd):
    # the CasADi doubling iteration against scipy's solve_discrete_are (through the
    # observer design the simulator runs), over four decades of both intensities
    from stagectl.stages.vcm_xy.cascade_observer import AxisObserver

    g = dataclasses.replace(CascadeGains.observer_design(P, "x"), force_psd=qf, disturbance_psd=qd)
    K = AxisObserver.design(P, "x", g).obs.K[:, 0]
    Kc = np.asarray(observer_gain_function(ObserverModel.from_gains(P, "x", g))(qf, qd)).ravel()
    assert Kc == pytest.approx(K, rel=1e-6)


def test_rollout_with_observer_matches_nonlinear_simulator():
    # the X default loop (disturbance observer in the force compensation), 0.7 x 24 V
    # profile: the surrogate follows the simulator to 3 um during the move and both
    # settle (quantisation and the stick/slip rule only in the simulator)
    g = dataclasses.replace(CascadeGains.observer_design(P, "x"), U_supply=24.0,
                            profile_voltage=0.7 * 24.0)
    out = _rollout("x", g)
    (m,), r, _ = step_run(P, "x", g, duration=0.0399)
    pos_sim = r["pos_table"][::4][:400]
    pos_sur = np.asarray(out[0, :]).ravel()
    assert np.max(np.abs(pos_sur - pos_sim)) < 3e-6
    assert abs(pos_sur[-1] - 2e-3) < 1.5e-6 and abs(pos_sim[-1] - 2e-3) < 1.5e-6
    # without the observer's compensation the same rollout differs (the test can fail)
    out_fixed = _rollout("x", g.with_estimators("diff", "fixed"))
    assert np.max(np.abs(np.asarray(out_fixed[0, :]).ravel() - pos_sur)) > 3e-7


def test_peak_sensitivity_with_observer_cross_checked_with_python_control():
    # L = Ki (C_fb P_pos + (1/g) T_obs [P_pos; P_imean]): the observer as its own
    # python-control state-space (prediction state xi_k = A_o x_hat_{k-1} + B_o KF i_{k-1})
    from stagectl.stages.vcm_xy.cascade_observer import AxisObserver
    from stagectl.stages.vcm_xy.tuning.cascade import lifted_loop

    g = CascadeGains.observer_design(P, "x")
    A4, B4, C2 = lifted_loop(P, "x", g)
    Tp = 1 / g.position_rate
    ndiv = int(round(g.current_rate / g.position_rate))
    # mean coil current over a period: the lifted state propagated tick by tick
    from stagectl.stages.vcm_xy.plants import vcm_axis_matrices
    import scipy.linalg
    A, B, C = vcm_axis_matrices(P, "x", drive=True)
    n, dt = A.shape[0], 1 / g.current_rate
    E = scipy.linalg.expm(np.block([[A, B[:, :1]], [np.zeros((1, n + 1))]]) * dt)
    Ad, bd = E[:n, :n], E[:n, n]
    Cm, Dm = np.zeros(n + 1), 0.0
    X, u = np.eye(n + 1), np.zeros(n + 1)          # state at tick j: X s_0 + u i_ref
    for _ in range(ndiv):
        Cm, Dm = Cm + X[:n].T @ C[2] / ndiv, Dm + u[:n] @ C[2] / ndiv
        i_now = C[2] @ X[:n], C[2] @ u[:n]
        # current PI: v = Kcp (i_ref - i) + I; I += dt Kci (i_ref - i)
        vX = -g.Kcp * i_now[0] + X[n]
        vu = g.Kcp * (1 - i_now[1]) + u[n]
        X = np.vstack([Ad @ X[:n] + np.outer(bd, vX), X[n] - dt * g.Kci * i_now[0]])
        u = np.concatenate([Ad @ u[:n] + bd * vu, [u[n] + dt * g.Kci * (1 - i_now[1])]])
    plant = ct.ss(A4, B4[:, None], np.vstack([C2[:1], Cm]), [[0.0], [Dm]], Tp)
    ob = AxisObserver.design(P, "x", g)
    K, F, G = ob.obs.K, ob.obs.F, ob.obs.G
    IKH = np.eye(3) - K @ ob.obs.H
    Ao, Bo = IKH @ F, IKH @ G
    obs = ct.ss(Ao, np.hstack([Ao @ K, Bo * ob.KF]), [[0, 0, 1.0]], [[K[2, 0], 0.0]], Tp)
    z = ct.tf([1, 0], [1], Tp)
    a = Tp / (g.velocity_filter + Tp)
    Fv = a / (1 - (1 - a) / z)
    Cfb = g.Ki * (g.Kp + Tp * g.KI / (z - 1) + g.Kv * g.Kv0 * Fv * (1 - 1 / z) / Tp)
    w = np.logspace(0, np.log10(0.999 * np.pi / Tp), 400)
    L = ((Cfb * plant[0, 0]).frequency_response(w).complex.ravel()
         + g.Ki / ob.g * (obs * plant).frequency_response(w).complex.ravel())
    Ms = np.max(1 / np.abs(1 + L))
    assert peak_sensitivity(P, "x", g) == pytest.approx(Ms, rel=1e-6)
    # the observer changes the loop: without it the figure differs
    assert abs(peak_sensitivity(P, "x", g.with_estimators("diff", "fixed")) - Ms) > 1e-3

@pytest.mark.parametrize("axis, tol", [("x", 5e-6), ("y", 2e-5)])
def test_rollout_matches_nonlinear_simulator(axis, tol):
    from stagectl.stages.vcm_xy.plants import vcm_axis_matrices

    g = tuned_like(axis) if axis == "x" else dataclasses.replace(
        CascadeGains.design_rule(P, axis), U_supply=24.0, move_time=0.045)
    out = _rollout(axis, g)
    N = 400
    (m,), r, _ = step_run(P, axis, g, duration=0.0399)
    pos_sim = r["pos_table"][::4][:N]
    pos_sur = np.asarray(out[0, :]).ravel()
    # the move (2 mm) agrees to 0.25 % (X) / 1 % (Y); the friction differs near rest
    # (tanh surrogate against the simulator's stick/slip rule; Y: table behind the
    # compliant link sticks and slips during the move)
    assert np.max(np.abs(pos_sur - pos_sim)) < tol
    assert abs(pos_sur[-1] - 2e-3) < 2e-5


def test_peak_sensitivity_cross_checked_with_python_control():
    # the same lifted loop through python-control's frequency response
    from stagectl.stages.vcm_xy.tuning.cascade import lifted_loop

    g = CascadeGains.design_rule(P, "x")
    A4, B4, C2 = lifted_loop(P, "x", g)
    Tp = 1 / g.position_rate
    plant = ct.ss(A4, B4[:, None], C2[:1], 0, Tp)
    z = ct.tf([1, 0], [1], Tp)
    a = Tp / (g.velocity_filter + Tp)
    F = a / (1 - (1 - a) / z)
    C = g.Ki * (g.Kp + Tp * g.KI / (z - 1) + g.Kv * g.Kv0 * F * (1 - 1 / z) / Tp)
    w = np.logspace(0, np.log10(0.999 * np.pi / Tp), 400)
    L = (C * plant).frequency_response(w).complex.ravel()
    assert peak_sensitivity(P, "x", g) == pytest.approx(np.max(1 / np.abs(1 + L)), rel=1e-6)


# -- infeasible constraints ---------------------------------------------------------
def test_infeasible_constraint_is_named():
    pr = CascadeProblem(horizon=0.03, ms_max=1.0, max_iter=2, profile_fractions=(0.8,))
    with pytest.raises(InfeasibleTuningError, match="binding: .*Ms") as exc:
        CascadeTuner(pr).tune([P], "x", CascadeGains.design_rule(P, "x"))
    assert exc.value.report["starts"][0]["binding"][0] == "Ms"


@pytest.mark.parametrize("objective", ["itae", "track"])
def test_other_objectives_run_and_keep_constraints(objective):
    from stagectl.trajectories import Circle, TimeWarp

    traj = TimeWarp(Circle(16e-3, 0.05), 0.1) if objective == "track" else None
    pr = CascadeProblem(objective=objective, horizon=0.03, max_iter=3, trajectory=traj,
                        profile_fractions=(0.8,), gain_starts=((),))
    res = CascadeTuner(pr).tune([P], "x", CascadeGains.design_rule(P, "x"))
    assert math.isfinite(res.cost) and res.cost > 0 and res.ms <= 2.0 + 1e-6
    assert all(lo * 0.999 <= getattr(res.gains, k) / getattr(CascadeGains.design_rule(P, "x"), k)
               <= hi * 1.001 for k in pr.tuned if k not in OBSERVER_FIELDS
               for lo, hi in [pr.gain_bounds])
    # without the observer its noise intensities are not decision variables
    assert res.gains.force_psd == 0.0 and res.gains.disturbance_psd == 0.0


@pytest.mark.parametrize("kw, match", [
    ({"objective": "fastest"}, "objective"), ({"max_overshoot": 1.5}, "overshoot"),
    ({"profile_fractions": (1.2,)}, "profile fractions"), ({"objective": "track"}, "trajectory"),
    ({"line_search": (1.0,)}, "line-search"), ({"line_search": (-0.5,)}, "line-search"),
    ({"start_ranking": "best"}, "start ranking"),
])
def test_bad_problem(kw, match):
    with pytest.raises(StagectlInputError, match=match):
        CascadeProblem(**kw)


# a stub true cost along the direction x0 = 0 -> x1 = 1 (one log-gain), the steps
# (0.5, 1.5, 2, 3) as the tune CLI tries them: (cost, admissible steps, kept step, its
# cost, evaluations); by hand from the quadratics
@pytest.mark.parametrize("cost, ok, step, f, evals", [
    (lambda x: (x - 2) ** 2, None, 2.0, 0.0, 3),          # expands while the cost falls
    (lambda x: (x - 1) ** 2, None, 1.0, 0.0, 1),          # 1.5 is worse: IPOPT's step kept
    (lambda x: (x - 0.4) ** 2, None, 0.5, 0.01, 1),       # IPOPT's step worse: backtracks
    (lambda x: x ** 2, None, 0.0, 0.0, 1),                # no step helps: the start kept
    (lambda x: (x - 2) ** 2, lambda x: x < 1.6, 1.5, 0.25, 1),   # inadmissible 2 ends it
])
def test_line_search_keeps_a_step_only_when_the_true_cost_falls(cost, ok, step, f, evals):
    calls = []

    def score(x):
        calls.append(float(x[0]))
        return cost(float(x[0]))

    x, fx, a, n = simulator_line_search(score, np.zeros(1), np.ones(1), cost(0.0), cost(1.0),
                                        (0.5, 1.5, 2.0, 3.0), ok)
    assert a == step and fx == pytest.approx(f) and x[0] == pytest.approx(step)
    assert n == evals == len(calls)
    assert fx <= min(cost(0.0), cost(1.0))


# -- scenarios ---------------------------------------------------------------------
def test_scenarios_ranges_and_determinism():
    sc = tuning_scenarios(P, 16, SPEC)
    assert sc[0][0] == P and len(sc) == 16
    f = np.array([d["friction"] for _, d in sc])
    assert f.min() == 0.5 and f.max() == 2.0
    mc1 = monte_carlo_scenarios(P, 50, SPEC, seed=7)
    mc2 = monte_carlo_scenarios(P, 50, SPEC, seed=7)
    assert [d for _, d in mc1] == [d for _, d in mc2]
    m = np.array([d["M3"] for _, d in mc1])
    assert 0.8 <= m.min() and m.max() <= 1.2
    q, d = mc1[3]
    assert q.Fc == pytest.approx(P.Fc * d["friction"]) and q.M3 == pytest.approx(P.M3 * d["M3"])
    assert set(MASS_FIELDS) <= set(d)
    with pytest.raises(StagectlInputError, match="'Kq' is not a plant parameter"):
        tuning_scenarios(P, 4, scenario_spec(extra={"Kq": (0.9, 1.1)}))
    with pytest.raises(StagectlInputError, match="scenario field 'Mq' is not a plant parameter"):
        tuning_scenarios(P, 4, ScenarioSpec(mass_fields=("Mq",)))
    # the generic core names no fields: without the stage's spec the nominal plant repeats
    assert all(q == P for q, _ in tuning_scenarios(P, 3))


# -- gains file ----------------------------------------------------------------------
def test_gains_file_round_trip(tmp_path):
    g = tuned_like("x", Kp=3.1e4, KI=4.2e5)
    f = write_gains_file(tmp_path / "g.toml", cascade_file(
        g, "vcm-x", meta={"model_sha256": "abc"}, tuning={"objective": "settle", "scenarios": 16},
        verified={"settling_time_s": 0.025, "settling_time_p95_s": None}))
    gf = read_gains_file(f, stage="vcm-x", controller="cascade")
    assert dataclasses.replace(gf.cascade_gains(), label="") == dataclasses.replace(g, label="")
    assert gf.tuning == {"objective": "settle", "scenarios": 16}
    assert gf.verified == {"settling_time_s": 0.025} and gf.meta["model_sha256"] == "abc"
    assert resolve_gains(str(f), P, "x").Kp == 3.1e4


def test_gains_file_records_the_observer(tmp_path):
    # the estimators and the observer's noise intensities are written and read back; a
    # file without the observer entries (written before they were tunable) still reads
    g = dataclasses.replace(CascadeGains.observer_design(P, "x"), U_supply=24.0,
                            profile_voltage=16.8, force_psd=0.37, disturbance_psd=2.1e5)
    f = write_gains_file(tmp_path / "g.toml", cascade_file(g, "vcm-x"))
    gf = read_gains_file(f, stage="vcm-x", controller="cascade")
    back = gf.cascade_gains()
    assert dataclasses.replace(back, label="") == dataclasses.replace(g, label="")
    assert back.friction_compensation == "observer" and back.uses_observer
    assert gf.meta["friction_compensation"] == "observer"
    text = f.read_text()
    old = text.replace('friction_compensation = "observer"', "")
    cut = old.index("[force_psd]")
    old = old[:cut]
    (tmp_path / "old.toml").write_text(old)
    g_old = read_gains_file(tmp_path / "old.toml").cascade_gains()
    assert g_old.friction_compensation == "fixed" and g_old.force_psd == 0.0
    (tmp_path / "bad.toml").write_text(text.replace('friction_compensation = "observer"',
                                                    "friction_compensation = 3"))
    with pytest.raises(StagectlInputError, match="friction_compensation"):
        read_gains_file(tmp_path / "bad.toml")


def test_selection_scenarios_extend_the_design_set_with_independent_draws():
    from stagectl.tuning.scenarios import selection_scenarios

    sel = selection_scenarios(P, 4, 12, SPEC, seed=3)
    design = tuning_scenarios(P, 4, SPEC, seed=3)
    assert len(sel) == 12 and [d for _, d in sel[:4]] == [d for _, d in design]
    extra = [d["friction"] for _, d in sel[4:]]
    assert extra != [d["friction"] for _, d in tuning_scenarios(P, 12, SPEC, seed=3)[4:]]
    assert extra != [d["friction"] for _, d in monte_carlo_scenarios(P, 8, SPEC, seed=3)]
    assert all(0.5 <= f <= 2.0 for f in extra)
    with pytest.raises(StagectlInputError, match="smaller than the 4 tuning scenarios"):
        selection_scenarios(P, 4, 3)


def test_wrong_stage_or_controller_gains_file(tmp_path, monkeypatch, capsys):
    fx = write_gains_file(tmp_path / "x.toml", cascade_file(tuned_like("x"), "vcm-x"))
    fp = write_gains_file(tmp_path / "p.toml", GainsFile("pid", "vcm-x", {
        "kp": 2e4, "ki": 1e5, "kd": 80.0, "tf": 2e-4, "dt": 1e-4}))
    rc, _, err = run(monkeypatch, capsys, "step", "--axis", "y", "--gains", str(fx))
    assert rc == 2 and "is for stage vcm-x" in err and "not for vcm-y" in err
    rc, _, err = run(monkeypatch, capsys, "iso230", "--axis", "x", "--gains", str(fp))
    assert rc == 2 and "holds a pid controller" in err
    with pytest.raises(StagectlInputError, match="for stage vcm-x"):
        read_gains_file(fx, stage="pzt-xy")


def test_step_cli_gives_the_verified_settling_time(tmp_path, monkeypatch, capsys):
    # feedback gains of one `stagectl tune --stage vcm-x` run (they settle on the nominal plant)
    g = tuned_like("x", Kv=167.3, Kp=3.666e4, KI=4.834e5, velocity_filter=2.4e-5)
    ver = verify_step(P, "x", g, n_mc=0)
    f = write_gains_file(tmp_path / "g.toml", cascade_file(g, "vcm-x", verified=ver))
    rc, out, _ = run(monkeypatch, capsys, "step", "--axis", "x", "--gains", str(f), "--json")
    assert rc == 0
    d = json.loads(out)
    assert ver["settling_time_s"] is not None
    assert d["settling_time_s"] == read_gains_file(f).verified["settling_time_s"]
    assert d["peak_voltage_V"] <= 24.0 + 1e-9


def test_tune_cli_bad_input(monkeypatch, capsys):
    rc, _, err = run(monkeypatch, capsys, "tune", "--stage", "vcm-x", "--axis", "y")
    assert rc == 2 and "disagree" in err
    rc, _, err = run(monkeypatch, capsys, "tune", "--stage", "vcm-x", "--umax", "60V")
    assert rc == 2 and "above the model's supply" in err
    rc, _, err = run(monkeypatch, capsys, "tune", "--perturb", "Keq")
    assert rc == 2 and "NAME=LO:HI" in err
    monkeypatch.setenv("STAGECTL_NLP_LIBRARY", "sometimes")       # said before any work
    rc, out, err = run(monkeypatch, capsys, "tune", "--stage", "vcm-x", "--json")
    assert rc == 2 and "STAGECTL_NLP_LIBRARY='sometimes'" in err and "Traceback" not in err
    assert not out


def test_tune_cli_cascade_end_to_end(tmp_path, monkeypatch, capsys):
    # the whole command as a user runs it (a short problem): tune writes a gains file
    # whose verified settling time `stagectl step --gains` reproduces
    f = tmp_path / "g.toml"
    rc, out, err = run(monkeypatch, capsys, "tune", "--stage", "vcm-x", "--scenarios", "2",
                       "--select", "3", "--mc", "2", "--max-iter", "1", "--out", str(f), "--json",
                       "--compare", "--baseline-evaluations", "2")
    assert rc == 0, err
    d = json.loads(out)
    assert d["controller"] == "cascade" and f.is_file()
    assert "IPOPT" in err and "verify nominal" in err             # progress lines
    # X tunes its default controller, the one with the disturbance observer
    assert d["friction_compensation"] == "observer" and d["selection_plants"] == 3
    # IPOPT from the profile of the lowest surrogate cost; the peer stopped by its cap
    assert d["constraints"]["start_ranking"] == "surrogate"
    assert d["baseline_converged"] is False and d["baseline_evaluations"] >= 2
    assert set(d["baseline_gains"]) == set(d["gains"]) and d["nlp_library_compiled"] is False
    assert d["ms_nominal"] <= 2.0 + 1e-9 and d["ms"] >= d["ms_nominal"]
    # every simulator score the tuner asked for is counted (at least the start's)
    assert d["casadi_simulator_evals"] >= 1
    # the figure the tuner kept the gains by is the compared cost, the surrogate's apart
    assert d["selection_cost"] == pytest.approx(d["casadi_cost"], rel=1e-12)
    assert math.isfinite(d["surrogate_cost"]) and d["surrogate_cost"] > 0
    assert read_gains_file(f).cascade_gains().friction_compensation == "observer"
    # the compared cost on the verification's plants (nominal first), which neither
    # optimiser saw: the simulator cost of the written gains recomputed on them
    from stagectl.stages.vcm_xy.tuning.baseline import simulator_cost

    held = [P] + [q for q, _ in monte_carlo_scenarios(P, 2, scenario_spec(), seed=2014)]
    c = simulator_cost(held, "x", read_gains_file(f).cascade_gains(), CascadeProblem())
    assert d["casadi_cost_heldout"] == pytest.approx(c, rel=1e-12)
    assert d["cost_ratio_heldout_baseline_over_casadi"] == pytest.approx(
        d["baseline_cost_heldout"] / c, rel=1e-12)
    # the file says which stage it is for: no --stage needed
    rc, out, _ = run(monkeypatch, capsys, "step", "--gains", str(f), "--json")
    assert rc == 0
    s = json.loads(out)
    assert s["stage"] == "vcm-x"
    assert s["settling_time_s"] == d["settling_time_s"] and s["friction"] == "observer"
    rc, _, err = run(monkeypatch, capsys, "step", "--axis", "y", "--gains", str(f))
    assert rc == 2 and "is for stage vcm-x" in err
    # the VCM steps draw no noise: a --seed there is refused, not ignored
    rc, _, err = run(monkeypatch, capsys, "step", "--gains", str(f), "--seed", "3")
    assert rc == 2 and "--seed: the vcm-x step has no random input" in err


def test_tune_cli_link_loop_compare_end_to_end(tmp_path, monkeypatch, capsys):
    # --compare on Y (a short problem): the peer tunes the link loop too, its cost and
    # CasADi's on the verification plants are the simulator cost of each side's gains
    f = tmp_path / "y.toml"
    rc, out, err = run(monkeypatch, capsys, "tune", "--stage", "vcm-y", "--scenarios", "2",
                       "--select", "3", "--mc", "2", "--max-iter", "1", "--out", str(f), "--json",
                       "--compare", "--baseline-evaluations", "2")
    assert rc == 0, err
    d = json.loads(out)
    assert d["position_loop"] == "link" and "Nelder-Mead" in err
    assert d["constraints"]["start_ranking"] == "simulator" and d["baseline_converged"] is False
    for k in ("casadi_s", "baseline_s", "casadi_cost", "baseline_cost"):
        assert math.isfinite(d[k]) and d[k] > 0, k
    assert d["selection_cost"] == pytest.approx(d["casadi_cost"], rel=1e-12)
    assert math.isfinite(d["surrogate_cost"]) and d["surrogate_cost"] > 0
    from stagectl.stages.vcm_xy.tuning.baseline import simulator_cost

    held = [P] + [q for q, _ in monte_carlo_scenarios(P, 2, scenario_spec(), seed=2014)]
    g = read_gains_file(f).cascade_gains()
    assert g.position_loop == "link"
    c = simulator_cost(held, "y", g, CascadeProblem(ms_max=math.inf))
    assert d["casadi_cost_heldout"] == pytest.approx(c, rel=1e-12)
    assert d["cost_ratio_heldout_baseline_over_casadi"] == pytest.approx(
        d["baseline_cost_heldout"] / c, rel=1e-12)
    # step runs the file's link loop and says so in --friction's terms
    rc, out, _ = run(monkeypatch, capsys, "step", "--gains", str(f), "--json")
    s = json.loads(out)
    assert rc == 0 and s["friction"] == "link" and s["position_loop"] == "link"


# -- the settle surrogate and the encoder ------------------------------------------
def test_smooth_quantiser_limits_against_numpy_rounding():
    from stagectl.stages.vcm_xy.tuning.cascade import smooth_quantiser

    q = P.encoder_resolution                       # 0.5 um (model file, Wang et al. 2014 s. 4)
    x = np.linspace(-3e-6, 2e-3 + 3e-6, 2001)
    frac = np.abs(x / q - np.floor(x / q) - 0.5)     # distance of x/q from a rounding step
    away = frac > 0.05
    exact = np.rint(x / q) * q                      # what the simulator's encoder reads
    sharp = np.array([float(smooth_quantiser(v, q, 0.999)) for v in x])
    assert np.max(np.abs(sharp - exact)[away]) < 0.02 * q
    assert np.array([float(smooth_quantiser(v, q, 0.0)) for v in x]) == pytest.approx(x, abs=1e-15)
    soft = np.array([float(smooth_quantiser(v, q, 0.8)) for v in x])
    assert np.all(np.diff(soft) > 0)                # smooth and increasing for r < 1
    assert np.max(np.abs(soft - x)) < 0.5 * q and np.max(np.abs(soft - exact)[away]) < 0.5 * q
    assert smooth_quantiser(1e-6, 0.0, 0.9) == 1e-6


def test_last_exit_surrogate_is_the_verified_settling_time():
    # a decaying oscillation through the band, then at rest inside it: the smoothed
    # last-exit time against step_metrics (the verifier's settling time)
    import casadi as ca
    from stagectl.metrics.step import step_metrics
    from stagectl.stages.vcm_xy.tuning.cascade.surrogates import _last_exit_time

    b, H, Tp = 1.5e-6, 2e-3, 1e-4
    t = np.arange(400) * Tp
    e = -50e-6 * np.exp(-t / 4e-3) * np.cos(2 * np.pi * 300 * t)
    e = np.where(t > 0.02, np.clip(e, -0.8 * b, 0.8 * b), e)
    m = step_metrics(t, H + e, initial=0.0, target=H, band=b)
    T = float(_last_exit_time(ca.DM(e).T, b, 0.05, Tp, 0.0))
    assert m.settled and T == pytest.approx(m.settling_time_s, abs=3 * Tp)
    # resting anywhere inside the band costs nothing; resting outside it, the whole record
    assert float(_last_exit_time(ca.DM(np.full((1, 400), 0.8 * b)), b, 0.15, Tp, 0.0)) == 0.0
    assert float(_last_exit_time(ca.DM(np.full((1, 400), 1.2 * b)), b, 0.15, Tp, 0.0)) == \
        pytest.approx(400 * Tp, rel=0.01)


def test_surrogate_settles_as_the_simulator_without_quantisation(monkeypatch):
    # the rollout has exact friction shape but no encoder rounding: against the
    # simulator with the encoder's quantisation off it settles within 1 ms, nominal and
    # off-nominal (friction 0.5x, masses 1.2x); with the 0.5 um encoder the simulator
    # departs from it (the rounding drives the command near rest)
    import functools

    import stagectl.stages.vcm_xy.controller as controller
    from stagectl.tuning.scenarios import batch_params

    g = dataclasses.replace(CascadeGains.observer_design(P, "x"), U_supply=24.0,
                            profile_voltage=0.7 * 24.0)
    heavy = dataclasses.replace(P, Fc=0.5 * P.Fc, Fst=0.5 * P.Fst,
                                **{k: 1.2 * getattr(P, k) for k in MASS_FIELDS})
    plants = [P, heavy]
    t = np.arange(1000) * 1e-4

    def settle(pos):
        out = np.nonzero(np.abs(pos - 2e-3) > 1.5e-6)[0]
        return t[out[-1] + 1]

    from stagectl.stages.vcm_xy.plants import vcm_axis_matrices

    tu = CascadeTuner(CascadeProblem(horizon=0.1))
    n = vcm_axis_matrices(P, "x", drive=True)[0].shape[0]
    om = ObserverModel.from_gains(P, "x", g)
    f, _ = tu._step_function("x", g, n, om, quantum=P.encoder_resolution)
    ref, _, _ = tu._reference(P, "x", g, 1000)
    th = np.array([getattr(g, k) for k in TUNED_FIELDS])
    K = np.asarray(observer_gain_function(om)(g.force_psd, g.disturbance_psd)).ravel()
    sur = []
    for q in plants:
        pp = tu._scenario_vector(q, "x", 1 / g.current_rate)
        _, out = f.mapaccum("r", 1000)(np.zeros(n + 11), ref.T, np.tile(th[:, None], (1, 1000)),
                                       np.tile(pp[:, None], (1, 1000)),
                                       np.tile(K[:, None], (1, 1000)), [0.0, 0.0],
                                       np.zeros((1, 1000)))
        sur.append(settle(np.asarray(out[0, :]).ravel()))
    ms_q, _, _ = step_run(batch_params(plants), "x", g, duration=0.1, nominal=P)
    monkeypatch.setattr(controller, "vcm_sampled_plant",
                        functools.partial(controller.vcm_sampled_plant, quantize=False))
    ms_x, _, _ = step_run(batch_params(plants), "x", g, duration=0.1, nominal=P)
    for s_, m in zip(sur, ms_x):
        assert abs(s_ - m.settling_time_s) < 1e-3
    assert max(abs(s_ - m.settling_time_s) for s_, m in zip(sur, ms_q)) > 3e-3


# -- the Y link loop: gains file and rollout ---------------------------------------
def test_gains_file_round_trip_of_the_link_loop(tmp_path, monkeypatch, capsys):
    # the link-force loop's structure and its bandwidths, dampings and observer are
    # written and read back; step --gains runs it; a cascade file asked to run the link
    # structure (or a link file another structure) stops with exit 2
    g = dataclasses.replace(CascadeGains.link_design(P, "y"), U_supply=24.0,
                            profile_voltage=15.6, state_bandwidth=380.0,
                            link_table_damping=0.85, link_coil_bandwidth=910.0,
                            link_coil_damping=0.62, link_slip_band=7.5e-7,
                            disturbance_psd=2.3e4)
    ver = verify_step(P, "y", g, n_mc=0)
    f = write_gains_file(tmp_path / "y.toml", cascade_file(g, "vcm-y", verified=ver))
    gf = read_gains_file(f, stage="vcm-y", controller="cascade")
    assert gf.meta["position_loop"] == "link"
    back = gf.cascade_gains()
    assert dataclasses.replace(back, label="") == dataclasses.replace(g, label="")
    rc, out, err = run(monkeypatch, capsys, "step", "--gains", str(f), "--json")
    assert rc == 0, err
    assert json.loads(out)["settling_time_s"] == ver["settling_time_s"]
    rc, _, err = run(monkeypatch, capsys, "step", "--gains", str(f), "--friction", "observer")
    assert rc == 2 and "holds the link position loop" in err
    rc, out, _ = run(monkeypatch, capsys, "step", "--gains", str(f), "--friction", "link", "--json")
    assert rc == 0 and json.loads(out)["settling_time_s"] == ver["settling_time_s"]
    fc = write_gains_file(tmp_path / "c.toml", cascade_file(
        dataclasses.replace(CascadeGains.design_rule(P, "y"), U_supply=24.0, move_time=0.045),
        "vcm-y"))
    assert read_gains_file(fc).meta["position_loop"] == "cascade"
    rc, _, err = run(monkeypatch, capsys, "step", "--gains", str(fc), "--friction", "link")
    assert rc == 2 and "link" in err
    # a file written before the position loop was recorded reads as the cascade
    text = fc.read_text().replace('position_loop = "cascade"\n', "")
    (tmp_path / "old.toml").write_text(text)
    assert read_gains_file(tmp_path / "old.toml").cascade_gains().position_loop == "cascade"


def test_link_rollout_follows_the_simulator():
    # the link loop without its at-rest logic (stiction none), S-curve step under 24 V:
    # the rollout's table follows the simulator's to 5 um over the 2 mm move (the
    # encoder's rounding and the stick/slip rule only in the simulator), and a change
    # of the coil loop's damping changes it (the test can fail)
    from stagectl.stages.vcm_xy.plants import vcm_axis_matrices
    from stagectl.stages.vcm_xy.tuning.link import (LINK_TUNED_FIELDS, LinkTuner,
                                                    table_observer_model)

    g = dataclasses.replace(CascadeGains.link_design(P, "y", stiction="none"), U_supply=24.0,
                            move_time=0.06)
    N = 600
    tu = LinkTuner(CascadeProblem(horizon=0.06))
    n = vcm_axis_matrices(P, "y", drive=True)[0].shape[0]
    tu._om = table_observer_model(P, g)
    f, nz = tu._link_step_function(P, g, n)
    ref = tu._link_reference(P, g, N)
    from stagectl.stages.vcm_xy.cascade_observer import AxisObserver

    K = np.asarray(observer_gain_function(tu._om)(g.force_psd, g.disturbance_psd)).ravel()
    assert K == pytest.approx(AxisObserver.design(P, "y", g).obs.K[:, 0], rel=1e-6)
    pp = tu._scenario_vector(P, "y", 1 / g.current_rate)

    def roll(gg):
        th = np.array([getattr(gg, k) for k in LINK_TUNED_FIELDS])
        _, out = f.mapaccum("r", N)(np.zeros(nz), ref.T, np.tile(th[:, None], (1, N)),
                                   np.tile(pp[:, None], (1, N)), np.tile(K[:, None], (1, N)),
                                   np.zeros((1, N)))
        return np.asarray(out[0, :]).ravel()

    pos_sur = roll(g)
    (m,), r, _ = step_run(P, "y", g, duration=0.0599)
    pos_sim = r["pos_table"][::4][:N]
    assert np.max(np.abs(pos_sur - pos_sim)) < 5e-6
    other = roll(dataclasses.replace(g, link_coil_damping=0.3, state_bandwidth=300.0))
    assert np.max(np.abs(other - pos_sur)) > 5e-6


def test_tune_cli_link_loop_end_to_end(tmp_path, monkeypatch, capsys):
    # Y tunes its default controller, the link-force loop; the file says so and
    # `stagectl step --gains` reproduces the verified settling time.  The simulator's
    # grid from the best candidate scales the table loop's frequency at the same damping
    # coefficient (frequency x damping ratio) by the coil loop's damping steps, and the
    # kept gains are the lowest simulator score of all the candidates scored
    from stagectl.cli.tune import LINK_COIL_DAMPING_STEPS, LINK_STIFFNESS_STEPS
    from stagectl.stages.vcm_xy.tuning import baseline

    scored, cost = [], baseline.simulator_cost

    def recording(plants, axis, gains, problem, **kw):
        c = cost(plants, axis, gains, problem, **kw)
        if kw.get("duration") is None:               # (not the kernel's warm-up)
            scored.append((c, gains))
        return c

    monkeypatch.setattr(baseline, "simulator_cost", recording)
    f = tmp_path / "y.toml"
    rc, out, err = run(monkeypatch, capsys, "tune", "--stage", "vcm-y", "--scenarios", "2",
                       "--select", "3", "--mc", "2", "--max-iter", "1", "--out", str(f), "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["position_loop"] == "link" and d["ms"] is None and "link NLP" in err
    grid = [(s_, c_) for c_ in LINK_COIL_DAMPING_STEPS for s_ in (1.0,) + LINK_STIFFNESS_STEPS
            if (s_, c_) != (1.0, 1.0)]
    before, line = scored[:-len(grid)], scored[-len(grid):]
    c0, g0 = min(before, key=lambda t: t[0])
    for (s_, c_), (_, g) in zip(grid, line):
        assert g.state_bandwidth == pytest.approx(s_ * g0.state_bandwidth, rel=1e-9)
        assert (g.state_bandwidth * g.link_table_damping
                == pytest.approx(g0.state_bandwidth * g0.link_table_damping, rel=1e-9))
        assert g.link_coil_damping == pytest.approx(c_ * g0.link_coil_damping, rel=1e-9)
        assert g.link_coil_bandwidth == g0.link_coil_bandwidth and g.move_time == g0.move_time
    best = min(scored, key=lambda t: t[0])[1]
    for k in ("state_bandwidth", "link_table_damping", "link_coil_damping"):
        assert d["gains"][k] == pytest.approx(getattr(best, k), rel=1e-12)
    assert read_gains_file(f).meta["position_loop"] == "link"
    rc, out, _ = run(monkeypatch, capsys, "step", "--gains", str(f), "--json")
    assert rc == 0
    s = json.loads(out)
    assert s["position_loop"] == "link" and s["settling_time_s"] == d["settling_time_s"]


def test_link_rollout_gradient_is_the_finite_difference():
    # CasADi's exact derivative of the link loop's settle surrogate (with the encoder's
    # reading error, the tanh friction of tune's link problem; on a plant with twice the
    # friction and 0.8 times the masses, a tuning corner) against central differences in
    # the log of three loop fields
    import casadi as ca
    from stagectl.cli.tune import LINK_FRICTION_EPS
    from stagectl.stages.vcm_xy.plants import vcm_axis_matrices
    from stagectl.stages.vcm_xy.tuning.cascade.surrogates import _last_exit_time
    from stagectl.stages.vcm_xy.tuning.link import (LINK_TUNED_FIELDS, LinkTuner,
                                                    table_observer_model)

    g = dataclasses.replace(CascadeGains.link_design(P, "y"), U_supply=24.0, move_time=0.036,
                            link_force_filter=1e-4)
    N = 600
    tu = LinkTuner(CascadeProblem(horizon=0.06, friction_eps=LINK_FRICTION_EPS))
    n = vcm_axis_matrices(P, "y", drive=True)[0].shape[0]
    tu._om = table_observer_model(P, dataclasses.replace(g, stiction="none"))
    f, nz = tu._link_step_function(P, g, n)
    ref = tu._link_reference(P, g, N)
    K = np.asarray(observer_gain_function(tu._om)(g.force_psd, g.disturbance_psd)).ravel()
    corner = dataclasses.replace(P, Fc=2 * P.Fc, Fst=2 * P.Fst,
                                 **{k: 0.8 * getattr(P, k) for k in MASS_FIELDS})
    pp = tu._scenario_vector(corner, "y", 1 / g.current_rate)
    w = np.random.default_rng(7).uniform(-0.25e-6, 0.25e-6, (1, N)) * (np.abs(ref[:, 6]) > 0)
    s = ca.MX.sym("s", 3)
    names = ("state_bandwidth", "link_coil_bandwidth", "link_coil_damping")
    th = [ca.MX(float(getattr(g, k))) for k in LINK_TUNED_FIELDS]
    for j, k in enumerate(names):
        th[LINK_TUNED_FIELDS.index(k)] = getattr(g, k) * ca.exp(s[j])
    _, out = f.mapaccum("r", N)(np.zeros(nz), ref.T, ca.repmat(ca.vertcat(*th), 1, N),
                               np.tile(pp[:, None], (1, N)), np.tile(K[:, None], (1, N)), w)
    J = _last_exit_time(out[0, :] - 2e-3, 1.5e-6, 0.3, 1e-4, 0.05)
    fJ = ca.Function("J", [s], [J, ca.gradient(J, s)])
    grad = np.asarray(fJ(np.zeros(3))[1]).ravel()
    # (the surrogate is rough on the scale of 1e-3 in the log: saturation and the band
    # edge; the differences converge to the derivative below it, to 2-16 % at 3e-4;
    # with the cascade's 2e-5 m/s tanh the derivative is about 1e6 times them: chaotic)
    h = 1e-4
    fd = [(float(fJ(h * e)[0]) - float(fJ(-h * e)[0])) / (2 * h) for e in np.eye(3)]
    assert grad == pytest.approx(fd, rel=0.2)
    assert np.min(np.abs(fd)) > 1e-3          # the cost does depend on the fields


def test_cascade_rollout_gradient_is_the_finite_difference():
    # CasADi's exact derivative of the X cascade's settle surrogate (disturbance observer,
    # the tanh friction of tune's X problem, the encoder's reading error while the
    # reference moves; on a plant with twice the friction and 0.8 times the masses, a
    # tuning corner) against central differences in the log of four gains
    import casadi as ca
    from stagectl.stages.vcm_xy.plants import vcm_axis_matrices
    from stagectl.stages.vcm_xy.tuning.cascade.surrogates import _last_exit_time

    g = dataclasses.replace(CascadeGains.observer_design(P, "x"), U_supply=24.0,
                            profile_voltage=0.7 * 24.0)
    N = 400
    tu = CascadeTuner(CascadeProblem(horizon=0.04), noise_counts=1.0)
    n = vcm_axis_matrices(P, "x", drive=True)[0].shape[0]
    om = ObserverModel.from_gains(P, "x", g)
    f, _ = tu._step_function("x", g, n, om, quantum=P.encoder_resolution)
    ref, _, _ = tu._reference(P, "x", g, N)
    corner = dataclasses.replace(P, Fc=2 * P.Fc, Fst=2 * P.Fst,
                                 **{k: 0.8 * getattr(P, k) for k in MASS_FIELDS})
    pp = tu._scenario_vector(corner, "x", 1 / g.current_rate)
    moving = ca.DM(np.abs(ref[:, 1]) > 0).T
    w = np.asarray(ca.DM(tu._reading_errors(P, 1, N)[0]).T * moving)
    assert np.max(np.abs(w)) <= 0.5 * P.encoder_resolution and np.all(w[0, moving.full()[0] == 0] == 0)
    names = ("Ka", "Kp", "KI", "disturbance_psd")
    s = ca.MX.sym("s", len(names))
    th = [ca.MX(float(getattr(g, k))) for k in TUNED_FIELDS]
    for j, k in enumerate(names):
        th[TUNED_FIELDS.index(k)] = getattr(g, k) * ca.exp(s[j])
    th = ca.vertcat(*th)
    K = observer_gain_function(om)(th[7], th[8])

    def cost(wq):
        _, out = f.mapaccum("r", N)(np.zeros(n + 11), ref.T, ca.repmat(th, 1, N),
                                   np.tile(pp[:, None], (1, N)), ca.repmat(K, 1, N),
                                   [0.0, 0.0], wq)
        J = _last_exit_time(out[0, :] - 2e-3, 1.5e-6, 0.3, 1e-4, 0.05)
        return ca.Function("J", [s], [J, ca.gradient(J, s)])

    fJ = cost(w)
    grad = np.asarray(fJ(np.zeros(len(names)))[1]).ravel()
    h = 1e-4
    fd = [(float(fJ(h * e)[0]) - float(fJ(-h * e)[0])) / (2 * h) for e in np.eye(len(names))]
    assert grad == pytest.approx(fd, rel=0.02)
    assert np.min(np.abs(fd)) > 1e-5          # the cost does depend on the gains
    # the reading error is in the rollout: without it the derivatives differ
    grad0 = np.asarray(cost(np.zeros((1, N)))(np.zeros(len(names)))[1]).ravel()
    assert np.max(np.abs(grad - grad0) / np.abs(grad)) > 0.5


@pytest.mark.parametrize("s, c, clipped", [
    (1.5, 1.0, ()),                                  # inside the bounds: on the line
    (1.5, 1.2, ("link_coil_damping",)),              # coil damping past its upper bound
    (4.0, 1.0, ("state_bandwidth", "link_table_damping")),   # both table fields out
])
def test_link_grid_point_keeps_the_damping_coefficient_or_says_it_clipped(s, c, clipped):
    # the link tuner's simulator grid: frequency x s, damping ratio / s (the damping
    # coefficient 2 zeta M w unchanged), coil damping x c; a point the bounds cut off
    # that line is labelled with the clipped fields, not passed off as on the line
    from stagectl.stages.vcm_xy.tuning.link import _grid_point

    names = ["link_coil_bandwidth", "state_bandwidth", "link_table_damping",
             "link_coil_damping"]
    xs = np.log([2000.0, 200.0, 0.7, 0.5])
    lbx = np.log([100.0, 50.0, 0.2, 0.1])
    ubx = np.log([1e4, 600.0, 2.0, 0.55])
    x, tag = _grid_point(xs, (1, 2, 3), s, c, lbx, ubx, names)
    w, z, cd = np.exp(x[1:])
    assert np.all(x >= lbx - 1e-15) and np.all(x <= ubx + 1e-15)
    assert np.exp(x[0]) == pytest.approx(2000.0, rel=1e-15)
    assert tag.startswith(f"table loop frequency x{s:g}, damping ratio /{s:g}, coil loop "
                          f"damping x{c:g}")
    if clipped:
        assert tag.endswith("clipped to the bounds of " + ", ".join(clipped))
    else:
        assert "clipped" not in tag
        assert w * z == pytest.approx(200.0 * 0.7, rel=1e-12)
        assert w == pytest.approx(s * 200.0, rel=1e-12)
        assert cd == pytest.approx(c * 0.5, rel=1e-12)


@pytest.mark.parametrize("design, loop, unit", [
    ("link", "link", "1/s"),           # relative to the learnt break-away level (gains.py)
    ("observer", "cascade", "N/s"),    # a force ramp [N/s]
])
def test_gains_file_writes_the_breakaway_rate_in_its_loop_unit(tmp_path, design, loop, unit):
    # the break-away ramp is a force rate in the cascade and a rate relative to the
    # learnt level in the link loop: the file says which, reads back the value, reads a
    # link file that wrote the cascade's label (older files) and refuses another quantity
    g = (CascadeGains.link_design(P, "y") if design == "link"
         else dataclasses.replace(CascadeGains.observer_design(P, "x"), stiction="breakaway",
                                  breakaway_rate=800.0))
    f = write_gains_file(tmp_path / "g.toml", cascade_file(g, "vcm-y"))
    text = f.read_text()
    entry = text[text.index("[breakaway_rate]"):].split("\n\n")[0]
    assert f'unit = "{unit}"' in entry
    gf = read_gains_file(f)
    assert gf.meta["position_loop"] == loop and gf.gains["breakaway_rate"] == g.breakaway_rate > 0
    other = "N/s" if unit == "1/s" else "1/s"
    (tmp_path / "o.toml").write_text(text.replace(entry, entry.replace(unit, other)))
    if loop == "link":
        assert read_gains_file(tmp_path / "o.toml").gains["breakaway_rate"] == g.breakaway_rate
    else:
        with pytest.raises(StagectlInputError, match="breakaway_rate.*not a N/s quantity"):
            read_gains_file(tmp_path / "o.toml")
    (tmp_path / "m.toml").write_text(text.replace(entry, entry.replace(unit, "m")))
    with pytest.raises(StagectlInputError, match=f"breakaway_rate.*'m' is not a {unit} quantity"):
        read_gains_file(tmp_path / "m.toml")


def _small_tuning_problem(link):
    """A small tuning problem of either tuner: start gains, problem, tuner class."""
    from stagectl.stages.vcm_xy.tuning.link import LinkTuner

    if link:
        return (CascadeGains.link_design(P, "y"),
                CascadeProblem(horizon=0.02, max_iter=2, move_times=(0.036,), ms_max=math.inf,
                               gain_starts=((),), band_widths=(0.3,)), LinkTuner)
    return (tuned_like(), CascadeProblem(horizon=0.02, max_iter=2, profile_fractions=(0.8,),
                                         gain_starts=((),), band_widths=(0.3,)), CascadeTuner)


@pytest.mark.parametrize("link", [False, True])
def test_the_compiled_nlp_library_solves_as_the_interpreted_nlp(link, tmp_path, monkeypatch):
    # the NLP's functions compiled into the disk cache (STAGECTL_NLP_LIBRARY=now: here and
    # now): the tuned gains, the surrogate cost and every start's figures equal those of
    # the NLP with its rollout step JIT-compiled alone (off) to the last bit; a tuner on
    # other scenarios of the same shape loads the library, compiling nothing; another
    # NLP (a constraint's bound) has a library of its own
    from stagectl.tuning import jit

    monkeypatch.setenv("STAGECTL_KERNEL_CACHE", str(tmp_path))
    axis = "y" if link else "x"
    start, pr, tuner = _small_tuning_problem(link)
    corner = dataclasses.replace(P, Fc=2 * P.Fc, Fst=2 * P.Fst)
    other = dataclasses.replace(P, Fc=0.5 * P.Fc, Fst=0.5 * P.Fst)

    def tune(plants, problem, mode):
        monkeypatch.setenv("STAGECTL_NLP_LIBRARY", mode)
        lines = []
        res = tuner(problem, progress=lines.append).tune(plants, axis, start)
        return res, lines

    compiles = []
    real = jit._compile_library
    monkeypatch.setattr(jit, "_compile_library",
                        lambda *a: compiles.append(a[2].name) or real(*a))
    tighter = dataclasses.replace(pr, max_overshoot=0.005)      # another NLP: its own library
    cases = [([P, corner], pr, 1), ([P, other], pr, 1)] + ([] if link else
                                                           [([P, corner], tighter, 2)])
    for plants, problem, made in cases:
        ref, _ = tune(plants, problem, "off")
        res, lines = tune(plants, problem, "now")
        assert res.gains == ref.gains and res.cost == ref.cost and res.starts == ref.starts
        assert len([c for c in compiles if "_tune-" in c]) == made
        assert sum("compiling the NLP" in s for s in lines) == (made > 1 or plants[1] is corner)


def test_a_missing_nlp_library_is_compiled_in_the_background(tmp_path, monkeypatch):
    # the default: a run that finds no library solves with the rollout step compiled alone
    # while a detached process compiles the library; the next run loads it and solves the
    # same to the last bit; a bad STAGECTL_NLP_LIBRARY is named
    import time

    import stagectl.stages.vcm_xy.tuning.cascade.tuner as T

    monkeypatch.setenv("STAGECTL_KERNEL_CACHE", str(tmp_path))
    monkeypatch.delenv("STAGECTL_NLP_LIBRARY")
    start, pr, tuner = _small_tuning_problem(False)
    compiled = []
    real = T.compiled_nlpsol
    monkeypatch.setattr(T, "compiled_nlpsol",
                        lambda *a, **k: (lambda r: compiled.append(r[2]) or r)(real(*a, **k)))

    def tune():
        lines = []
        return tuner(pr, progress=lines.append).tune([P], "x", start), lines

    first, lines = tune()
    assert compiled == [False] and any("in the background" in s for s in lines)
    if list(tmp_path.rglob(".build-*")):    # still compiling: a second run starts none
        lines = tune()[1]
        assert any("being compiled in the background" in s for s in lines)
        assert not any("compiling the NLP" in s for s in lines)
    deadline = time.monotonic() + 300       # the library, then its build folder removed
    while ((not list(tmp_path.rglob("cascade_tune-*.so")) or list(tmp_path.rglob(".build-*")))
           and time.monotonic() < deadline):
        time.sleep(0.5)
    assert not list(tmp_path.rglob(".build-*"))
    second, lines = tune()
    assert compiled[-1] is True and not any("compil" in s for s in lines)
    assert second.gains == first.gains and second.starts == first.starts
    monkeypatch.setenv("STAGECTL_NLP_LIBRARY", "sometimes")
    with pytest.raises(StagectlInputError, match="STAGECTL_NLP_LIBRARY='sometimes'"):
        tune()


@pytest.mark.parametrize("ranking", ["simulator", "surrogate"])
def test_ipopt_starts_from_the_profile_the_ranking_names(ranking):
    # two step profiles and a select score that prefers the one whose surrogate cost (the
    # NLP's cost at the start, in the progress lines) is the higher: IPOPT runs from that
    # one with "simulator", from the other with "surrogate"
    import re

    start = dataclasses.replace(CascadeGains.observer_design(P, "x"), U_supply=24.0)

    def run(rank, select):
        pr = CascadeProblem(horizon=0.02, max_iter=1, profile_fractions=(0.65, 0.8),
                            gain_starts=((),), band_widths=(0.3,), ipopt_starts=1,
                            start_points_compete=True, start_ranking=rank)
        lines = []
        res = CascadeTuner(pr, progress=lines.append, select=select).tune([P], "x", start)
        return res, lines

    _, lines = run("simulator", lambda g: 1.0)
    j0 = {m.group(1): float(m.group(2)) for m in
          (re.search(r"start \(profile ([\d.]+) V\): surrogate cost ([\d.e+-]+)", s)
           for s in lines) if m}
    assert len(j0) == 2 and len(set(j0.values())) == 2
    worse = max(j0, key=j0.get)
    res, _ = run(ranking, lambda g: 0.5 if f"{g.profile_voltage:.1f}" == worse else 1.0)
    ran = {e["profile"].split(",")[0] for e in res.starts if "status" in e}
    assert ran == {f"profile {worse if ranking == 'simulator' else min(j0, key=j0.get)} V"}


def test_a_failed_background_compile_is_not_retried(tmp_path, monkeypatch):
    # a C compiler that fails: the background compile leaves its marker, removes its build
    # folder, and later runs solve without a library saying why (no compile started again)
    import time

    bindir = tmp_path / "bin"
    bindir.mkdir()
    (bindir / "gcc").write_text("#!/bin/sh\nexit 1\n")
    (bindir / "gcc").chmod(0o755)
    monkeypatch.setenv("PATH", f"{bindir}:{os.environ['PATH']}")
    monkeypatch.setenv("STAGECTL_KERNEL_CACHE", str(tmp_path / "k"))
    monkeypatch.delenv("STAGECTL_NLP_LIBRARY")
    start, pr, tuner = _small_tuning_problem(False)

    def tune():
        lines = []
        return tuner(pr, progress=lines.append).tune([P], "x", start), lines

    first, lines = tune()
    assert any("in the background" in s for s in lines)
    deadline = time.monotonic() + 120
    while not list(tmp_path.rglob(".failed-*")) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert list(tmp_path.rglob(".failed-cascade_tune-*"))
    while list(tmp_path.rglob(".build-*")) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not list(tmp_path.rglob(".build-*")) and not list(tmp_path.rglob("*.so"))
    second, lines = tune()
    assert any("failed to compile before" in s for s in lines)
    assert not any("in the background (once" in s for s in lines)
    assert second.gains == first.gains


def test_scored_iterates_compete_and_the_best_scored_point_is_kept():
    # a select score that is rough in the gains (as the encoder's rounding makes the
    # simulator's): with score_iterates every feasible IPOPT iterate is scored once more
    # (the start and each round's solution are scored anyway), and the kept gains are the
    # lowest-scored point of all; without it only the start and the solutions are scored
    start, pr, _ = _small_tuning_problem(False)
    pr = dataclasses.replace(pr, max_iter=4, band_widths=(0.3, 0.2))

    def run(score_iterates):
        scored = []

        def select(g):
            s = 0.03 + 0.002 * math.sin(1e3 * math.log(g.Ka) + 7e2 * math.log(g.Kp))
            scored.append((s, g))
            return s

        tuner = CascadeTuner(dataclasses.replace(pr, score_iterates=score_iterates),
                             select=select)
        return tuner.tune([P], "x", start), scored

    (plain, s0), (rich, s1) = run(False), run(True)
    assert len(s1) > len(s0) and plain.simulator_evals == len(s0)
    assert rich.simulator_evals == len(s1)
    best, g_best = min(s1, key=lambda t: t[0])
    assert rich.simulator_cost == best
    assert rich.gains.Ka == pytest.approx(g_best.Ka, rel=1e-12)
    assert rich.gains.Kp == pytest.approx(g_best.Kp, rel=1e-12)
    # no point scored twice
    assert len({(g.Ka, g.Kp, g.Kv, g.KI) for _, g in s1}) == len(s1)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler: no NLP library")
def test_a_failed_tuning_starts_no_background_compile(tmp_path, monkeypatch):
    # STAGECTL_NLP_LIBRARY=background: the library compile a run needs starts only when
    # the run succeeds; an infeasible problem (Ms <= 1) leaves no compile behind
    monkeypatch.setenv("STAGECTL_KERNEL_CACHE", str(tmp_path))
    monkeypatch.delenv("STAGECTL_NLP_LIBRARY")
    pr = CascadeProblem(horizon=0.02, ms_max=1.0, max_iter=1, profile_fractions=(0.8,),
                        gain_starts=((),), band_widths=(0.3,))
    lines = []
    with pytest.raises(InfeasibleTuningError, match="binding: .*Ms"):
        CascadeTuner(pr, progress=lines.append).tune([P], "x", tuned_like())
    assert any("in the background when this run succeeds" in s for s in lines)
    assert not any("in the background (once" in s for s in lines)
    assert not list(tmp_path.rglob(".build-*")) and not list(tmp_path.rglob("*.so"))
