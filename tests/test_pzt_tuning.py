"""Tuning of the PZT stage's PID + inverse feed-forward (Huang 2011, eq 7-9/7-10; the
0.04 Hz sinusoid of section 8.4): the CasADi rollout against the simulator, the PID
arithmetic against the numba controller, the gains file, bad input."""

import dataclasses
import json
import math
import os
import shutil

import casadi as ca
import numpy as np
import pytest

from stagectl.cli import main
from stagectl.control.pid import DiscretePID
from stagectl.errors import StagectlInputError
from stagectl.nonlinear.preisach import PreisachModel
from stagectl.stages.flexure_xy.params import load_flexure
from stagectl.stages.pzt_xy import tuning as T
from stagectl.stages.pzt_xy.tuning import rollout as R, verify as V
from stagectl.stages.pzt_xy.feedforward import InverseFeedforward
from stagectl.stages.pzt_xy.params import load_pzt
from stagectl.stages.pzt_xy.plants import pzt_xy_plant
from stagectl.sim import simulate
from stagectl.tuning.gains_file import GainsFile, write_gains_file
from stagectl.tuning.pid import casadi_pid_step


def compensator():
    """A Preisach model of about the simulated stage's reach (17.5 um at 71.7 V)."""
    return PreisachModel.from_density(lambda a, b: 1.45e-8 * np.exp(-(a - b) / 25.0), 0, 75, 15)


@pytest.mark.parametrize("anti_windup, e_lim", [("clamp", np.inf), ("none", np.inf),
                                                ("clamp", 0.05), ("none", 0.05)])
def test_casadi_pid_step_is_the_numba_pid(anti_windup, e_lim):
    """Two implementations of one recursion (stagectl.control.pid.pid_step): the same
    outputs, with the limits (and the integrator input limit, when given) binding part
    of the time."""
    rng = np.random.default_rng(5)
    n = 400
    r = np.cumsum(rng.normal(0, 0.02, n))
    y = np.cumsum(rng.normal(0, 0.02, n))
    lo = -0.5 + 0.1 * rng.random(n)
    hi = 0.5 + 0.1 * rng.random(n)
    g = np.array([3.0, 40.0, 0.05, 0.004])
    dt = 1e-3
    pid = DiscretePID(*g[:3], dt=dt, tf=g[3], anti_windup=anti_windup, integral_error_limit=e_lim)
    ref = []
    for k in range(n):
        pid.params[6], pid.params[7] = lo[k], hi[k]          # P_UMIN, P_UMAX per sample
        ref.append(pid.step(r[k], y[k]))
    st = ca.SX.sym("s", 4)
    gs = ca.SX.sym("g", 4)
    inp = ca.SX.sym("i", 4)
    u, _, st_n = casadi_pid_step(st, gs, inp[0], inp[1], dt=dt, u_min=inp[2], u_max=inp[3],
                                 anti_windup=anti_windup, integral_error_limit=e_lim)
    f = ca.Function("f", [st, gs, inp], [st_n, u])
    s = np.array([0.0, 0.0, 0.0, 1.0])
    got = []
    for k in range(n):
        s_dm, uk = f(s, g, [r[k], y[k], lo[k], hi[k]])
        s = np.asarray(s_dm).ravel()
        got.append(float(uk))
    assert np.mean(np.isclose(np.abs(ref), 0.5, atol=0.1)) > 0.05       # limits do bind
    assert np.mean(np.abs(r - y) > e_lim) > (0.2 if np.isfinite(e_lim) else -1)  # the clip binds
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
    with pytest.raises(StagectlInputError, match="anti_windup='backcalc'"):
        casadi_pid_step(st, gs, 0, 0, dt=dt, u_min=-1, u_max=1, anti_windup="backcalc")


@pytest.mark.parametrize("limited", [False, True], ids=["plain_integrator",
                                                        "integral_error_limit"])
def test_rollout_is_the_simulator_on_a_perturbed_plant(limited):
    """The CasADi tick (amplifier, rails, rate-dependent plays, creep, stage, PID+FF,
    and the PID's integrator input limit of the model file) and stagectl.sim.simulate
    with the same actuator classes: the same positions."""
    p, _ = load_pzt()
    fp = load_flexure()[0]
    sc = T.PztScenario({"stroke": 1.05, "rate_time": 1.6, "creep": 2.0,
                        "amplifier_frequency": 0.9, "density": 1.1, "pzt_stiffness": 0.85})
    ps, fs = sc.apply(p, fp)
    assert ps.stack.rate_time == pytest.approx(1.6 * p.stack.rate_time)
    assert fs.material.density == pytest.approx(1.1 * fp.material.density)
    model = compensator()
    pr = T.PztTuningProblem(frequency=0.5, hi=12e-6)
    dt = 1.0 / p.control.sample_rate
    ts = np.arange(2001) * dt
    rs = pr.reference(ts)
    us = T.feedforward_voltages(model, rs, u_limits=(0, p.control.voltage_limit))
    ff = InverseFeedforward(model, u_limits=(0, p.control.voltage_limit))
    np.testing.assert_array_equal(us, [ff.step(v) for v in rs])      # run == tick by tick
    e_lim = p.control.integral_error_limit if limited else 0.0
    assert e_lim > 0 or not limited                        # 0.3 um in the model file
    g = T.PztGains(12e6, 30e6, 0.2e6, 0.008, e_lim)
    m = R._scenario_matrices(ps, fs, dt)
    f, nx = R._tick_function(m["As"].shape[0], m["r"].size, m["ca"].size, dt,
                             (0, p.control.voltage_limit),
                             integral_error_limit=g.pid_integral_error_limit)
    roll, n_pad = R._rollout(f, ts.size)
    z0 = np.concatenate([R._initial_state(m, nx), g.as_array(), R._theta(m)])
    _, out = roll(z0, R._padded(np.vstack([rs, us, 0 * rs]), n_pad))
    out = np.asarray(out)[:, :ts.size]
    ref = lambda t: np.array([pr.reference(t)])  # noqa: E731
    res = simulate(pzt_xy_plant(fs, ps, axes=("x",), noise=False, dt=dt),
                   V._controller("pid+ff", ref, model, ps, g, dt), ts[-1], record_states=False)
    assert np.ptp(res["x"]) > 10e-6
    np.testing.assert_allclose(out[0], res["x"], rtol=0, atol=1e-15)
    np.testing.assert_allclose(out[2], res["u_x"], rtol=0, atol=1e-9)
    if limited:
        # the limit binds here (errors above 0.3 um), so it changes the run
        assert np.max(np.abs(res["x"] - res["ref_x"])) > 1.2 * e_lim
        plain = simulate(pzt_xy_plant(fs, ps, axes=("x",), noise=False, dt=dt),
                         V._controller("pid+ff", ref, model, ps,
                                       dataclasses.replace(g, integral_error_limit=0.0), dt),
                         ts[-1], record_states=False)
        assert np.max(np.abs(plain["x"] - res["x"])) > 1e-9


def test_pid_alone_problem_rolls_out_the_pid_without_feedforward():
    """PztTuningProblem(feedforward=False) (the thesis's PID experiment, Fig 8.17): the
    tuner's sequences carry no feed-forward voltage, and the rollout with them is the
    simulator running the "pid" controller; the simulator helpers follow the problem's
    structure."""
    p, _ = load_pzt()
    fp = load_flexure()[0]
    model = compensator()
    pr = small_problem(feedforward=False)
    assert pr.kind == "pid" and small_problem().kind == "pid+ff"
    tu = T.PztPidTuner(p, model, pr, T.pzt_scenarios(1), flexure=fp)
    ts, rs, us, _, tt, rt, ut, _ = tu._sequences()
    assert not us.any() and not ut.any() and np.ptp(rs) > 10e-6
    dt = 1.0 / p.control.sample_rate
    g = T.PztGains(12e6, 60e6, 0.2e6, 0.008)
    m = R._scenario_matrices(p, fp, dt)
    f, nx = R._tick_function(m["As"].shape[0], m["r"].size, m["ca"].size, dt,
                             (0, p.control.voltage_limit))
    n = 1001
    roll, n_pad = R._rollout(f, n)
    z0 = np.concatenate([R._initial_state(m, nx), g.as_array(), R._theta(m)])
    _, out = roll(z0, R._padded(np.vstack([rs[:n], us[:n], 0 * rs[:n]]), n_pad))
    ref = lambda t: np.array([pr.reference(t)])  # noqa: E731
    res = simulate(pzt_xy_plant(fp, p, axes=("x",), noise=False, dt=dt),
                   V._controller("pid", ref, model, p, g, dt), ts[n - 1], record_states=False)
    assert np.all(res["u_ff_u_x"] == 0.0)
    np.testing.assert_allclose(np.asarray(out)[0, :n], res["x"], rtol=0, atol=1e-15)
    alone = T.step_run(p, model, g, pr, seed=1, flexure=fp, kind="pid")
    with_ff = T.step_run(p, model, g, pr, seed=1, flexure=fp)
    assert alone["overshoot_pct"] != with_ff["overshoot_pct"]


def small_problem(**kw):
    base = dict(frequency=0.5, hi=12e-6, step_duration=0.4, step_time=0.05, settle_time=0.15,
                starts=((1.0, 1.0, 1.0, 1.0), (0.3, 0.3, 0.3, 1.0)), rounds=2, max_iter=4,
                jit=False, minimax_iter=4)
    base.update(kw)
    return T.PztTuningProblem(**base)


def test_tuner_improves_on_its_start_and_reports_the_surrogate():
    """From a poor start (every gain x0.3), an IPOPT round (``solver="ipopt"``) lowers the
    rolled-out cost;
    the figures of the result are those of the kept gains."""
    p, _ = load_pzt()
    pr = small_problem(starts=((0.3, 0.3, 0.3, 1.0),), max_overshoot=0.9, settle_band=0.9,
                       max_iter=4, rounds=1, pid_only=None, solver="ipopt")
    tu = T.PztPidTuner(p, compensator(), pr, T.pzt_scenarios(1))
    solver, diag, gfun = tu.build()
    start = tu._assess(diag, np.array([0.3, 0.3, 0.3, 1.0]))
    res = tu.tune()
    assert res.cost < start["cost"] - 0.01
    again = tu._surrogate(diag, res.gains.as_array())
    assert again["worst_max_error_pct"] == pytest.approx(res.surrogate["worst_max_error_pct"])
    assert res.iterations > 0 and res.starts[0]["rounds"]


def test_overshoot_limit_holds_for_the_spread_over_sensor_noise_draws():
    """The overshoot constraint posed is the mean plus z sample standard deviations of
    the step's overshoot over its sensor-noise draws (the controller feeds the noise
    back: gains exactly on the limit for one realisation exceed it for others), against
    the draws rolled out one by one; z = 0 poses the limit on each draw."""
    p, _ = load_pzt()
    fp = load_flexure()[0]
    model = compensator()
    pr = small_problem(step_noise_draws=5, overshoot_noise_z=2.0)
    tu = T.PztPidTuner(p, model, pr, T.pzt_scenarios(1), flexure=fp)
    solver, diag, gfun = tu.build()
    g = T.PztGains(14e6, 40e6, 0.3e6, 0.008)
    s = tu._surrogate(diag, g.as_array())
    _, _, _, _, tt, rt, ut, noises = tu._sequences()
    assert len(noises) == 5
    dt = 1.0 / p.control.sample_rate
    m = R._scenario_matrices(p, fp, dt)
    # the tuner rolls out the stage's integrator input limit (model file [control])
    f, nx = R._tick_function(m["As"].shape[0], m["r"].size, m["ca"].size, dt,
                             (0, p.control.voltage_limit),
                             integral_error_limit=p.control.pid_integral_error_limit)
    roll, n_pad = R._rollout(f, tt.size)
    z0 = np.concatenate([R._initial_state(m, nx), g.as_array(), R._theta(m)])
    os_ = np.array([100 * (np.max(np.asarray(roll(z0, R._padded(np.vstack([rt, ut, nk]),
                                                                 n_pad))[1])[0, :tt.size])
                           / pr.step_height - 1) for nk in noises])
    assert np.std(os_) > 1e-3                          # the noise moves the overshoot
    bound = np.mean(os_) + 2.0 * np.std(os_, ddof=1)
    assert s["step_overshoot_pct"] == pytest.approx(np.max(os_), rel=1e-9)
    assert s["step_overshoot_bound_pct"] == pytest.approx(bound, rel=1e-6)
    gv = np.asarray(gfun(np.concatenate([g.as_array() / tu._scale, [1.0], [1.0]]))).ravel()
    rows = [v for n, v in zip(tu._names, gv) if n == "step overshoot"]
    assert rows == [pytest.approx(bound, rel=1e-6)]
    each = T.PztPidTuner(p, model, small_problem(step_noise_draws=5, overshoot_noise_z=0.0),
                         T.pzt_scenarios(1), flexure=fp)
    each.build()
    assert each._names.count("step overshoot") == 5 * tt.size
    default = T.PztTuningProblem()                       # the tuner poses the spread
    assert default.step_noise_draws >= 5 and default.overshoot_noise_z >= 2.0


def test_rolled_out_problem_is_the_simulator_cost_with_the_same_noise():
    """The rolled-out loop draws the sensor noise simulate() draws with the problem's
    noise_seed, so its figures are simulator_cost's at seed = noise_seed (the peer's
    cost): per-scenario max and RMS errors, each step draw's overshoot and their bound,
    with the integrator input limit active; the surrogate and the simulator are
    independent implementations of one loop."""
    p, _ = load_pzt()
    fp = load_flexure()[0]
    model = compensator()
    pr = small_problem(step_noise_draws=3, noise_seed=5)
    scen = T.pzt_scenarios(2, seed=3)
    tu = T.PztPidTuner(p, model, pr, scen, flexure=fp)
    _, diag, _ = tu.build()
    g = T.PztGains(12e6, 40e6, 0.3e6, 0.008, p.control.integral_error_limit)
    s = tu._surrogate(diag, g.as_array())
    _, parts = T.simulator_cost(p, model, g, pr, scen, seed=5, flexure=fp)
    np.testing.assert_allclose(s["max_error_pct"], parts["max_error_pct"], rtol=1e-9)
    np.testing.assert_allclose(s["rms_error_pct"], parts["rms_error_pct"], rtol=1e-9)
    assert s["step_overshoot_pct"] == pytest.approx(max(parts["step_overshoot_pct_draws"]),
                                                    rel=1e-9)
    assert s["step_overshoot_bound_pct"] == pytest.approx(parts["step_overshoot_bound_pct"],
                                                          rel=1e-9)
    assert np.std(parts["step_overshoot_pct_draws"]) > 1e-3       # the draws differ


def test_simulator_cost_scores_the_pid_alone_limit():
    """The simulator cost the derivative-free peer minimises poses the rolled-out
    problem's PID-alone constraint: nothing at the start gains (the limit is their
    figure), 100 x the excess of the PID alone's max error otherwise."""
    p, _ = load_pzt()
    fp = load_flexure()[0]
    model = compensator()
    pr = small_problem(max_overshoot=0.9, settle_band=0.9)
    sc = T.pzt_scenarios(1)
    start = T.PztGains(12e6, 30e6, 0.2e6, 0.008)
    lim = T.simulator_pid_only_limit(p, model, pr, start, seed=3, flexure=fp)
    alone = T.sinusoid_run(p, model, start, pr, seed=3, flexure=fp, kind="pid")
    assert lim == alone["max_error_pct_of_range"]
    c0, parts0 = T.simulator_cost(p, model, start, pr, sc, seed=3, flexure=fp)
    c1, parts1 = T.simulator_cost(p, model, start, pr, sc, seed=3, flexure=fp,
                                  pid_only_limit=lim)
    assert parts0["pid_only_max_error_pct"] is None and c1 == c0
    c2, _ = T.simulator_cost(p, model, start, pr, sc, seed=3, flexure=fp,
                             pid_only_limit=lim - 0.5)
    assert c2 == pytest.approx(c0 + 50.0, rel=1e-12)
    assert T.simulator_pid_only_limit(p, model, small_problem(pid_only=None), start,
                                      seed=3) is None
    assert T.simulator_pid_only_limit(p, model, small_problem(pid_only=4.0), start,
                                      seed=3) == 4.0


@pytest.mark.parametrize("solver", ["minimax", "ipopt"])
@pytest.mark.parametrize("kw, binding", [
    (dict(settle_band=1e-4, settle_time=0.01), "step settling"),
    (dict(pid_only=0.01, max_overshoot=0.9, settle_band=0.9), "PID-only tracking error"),
])
def test_infeasible_constraints_name_the_binding_one(kw, binding, solver):
    p, _ = load_pzt()
    pr = small_problem(rounds=1, max_iter=2, starts=((1.0, 1.0, 1.0, 1.0),), minimax_iter=2,
                       solver=solver, **kw)
    with pytest.raises(StagectlInputError, match=f"binding: .*{binding}"):
        T.PztPidTuner(p, compensator(), pr, T.pzt_scenarios(1)).tune()


def test_scenarios_and_problem_validate():
    sc = T.pzt_scenarios(4, seed=1)
    assert sc[0].factors == {} and len(sc) == 4
    assert sc[1].factors == T.pzt_scenarios(4, seed=1)[1].factors        # seeded
    for f in sc[1:]:
        for k, v in f.factors.items():
            lo, hi = T.DEFAULT_SCENARIO_RANGES[k]
            assert lo <= v <= hi
    with pytest.raises(StagectlInputError, match="scenario factor 'mass'"):
        T.PztScenario({"mass": 1.1})
    with pytest.raises(StagectlInputError, match="max_overshoot=1.5"):
        T.PztTuningProblem(max_overshoot=1.5)
    for kw, match in (({"hessian": "bfgs"}, "hessian='bfgs'"),
                      ({"solver": "slp"}, "solver='slp'"),
                      ({"minimax_iter": 0}, "minimax_iter=0"),
                      ({"minimax_iter": True}, "minimax_iter=True"),
                      ({"minimax_starts": ((1.0, 1.0, 0.0, 1.0),)}, "minimax_starts"),
                      ({"minimax_starts": (1.0,)}, r"minimax_starts=\(1.0,\)"),
                      ({"minimax_starts": (("a", 1, 1, 1),)}, "minimax_starts"),
                      ({"minimax_starts": ((1.0, math.inf, 1.0, 1.0),)}, "finite")):
        with pytest.raises(StagectlInputError, match=match):
            T.PztTuningProblem(**kw)
    with pytest.raises(StagectlInputError, match="scenarios=0"):
        T.pzt_scenarios(0)
    p, _ = load_pzt()                  # the limit held: the stage's unless the problem gives one
    assert T.PztTuningProblem().held_integral_error_limit(p) == p.control.integral_error_limit
    assert T.PztTuningProblem(integral_error_limit=0.0).held_integral_error_limit(p) == 0.0
    with pytest.raises(StagectlInputError, match="integral_error_limit=-1"):
        T.PztTuningProblem(integral_error_limit=-1.0)


def _gains_file(path, stage, controller="pid", dt=1e-3, gains=None, tuning=None):
    gains = gains or {"kp": 8.5e6, "ki": 6.4e6, "kd": 0.32e6, "tf": 0.0107, "dt": dt}
    write_gains_file(path, GainsFile(controller, stage, gains, {"title": "test"}, tuning or {},
                                     {}))
    return gains


def test_gains_file_round_trip_and_pzt_track_runs_it(tmp_path, capsys):
    p, _ = load_pzt()
    f = tmp_path / "g.toml"
    gains = _gains_file(f, "pzt-xy")
    g = T.gains_from_file(f, p)
    assert g == T.PztGains(gains["kp"], gains["ki"], gains["kd"], gains["tf"])
    code = main(["pzt", "track", "--controller", "pid+ff", "--duration", "2s", "--gains", str(f),
                 "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["kp_V_per_m"] == gains["kp"] and out["gains"] == str(f)
    # a file without integral_error_limit (written before the tuner modelled it): the
    # plain integrator
    assert g.integral_error_limit == 0.0 and out["integral_error_limit_m"] is None


def test_gains_file_integral_error_limit_is_what_step_runs():
    """A gains file recording the model file's [control] gains and integrator input limit
    runs the model file's step exactly; the same gains without the limit's entry (an
    older file) run the plain integrator, whose integral grows faster while the error
    of the 9.6 um step is above the limit (models/pzt_stage.toml
    control.integral_error_limit): the PID alone is nearer the target after 0.3 s."""
    import tempfile
    from pathlib import Path

    from stagectl.stages.pzt_xy.stage import pzt_step

    p, _ = load_pzt()
    c = p.control
    assert c.integral_error_limit > 0
    base = {"kp": c.kp, "ki": c.ki, "kd": c.kd, "tf": c.tf, "dt": 1.0 / c.sample_rate}
    with tempfile.TemporaryDirectory() as d:
        lim, old = Path(d) / "lim.toml", Path(d) / "old.toml"
        _gains_file(lim, "pzt-xy", gains=dict(base, integral_error_limit=c.integral_error_limit))
        _gains_file(old, "pzt-xy", gains=base)
        assert T.gains_from_file(lim, p) == T.PztGains.from_params(p)
        assert T.gains_from_file(old, p).integral_error_limit == 0.0
        runs = {k: pzt_step(p, gains=g, duration=0.3, seed=4)
                for k, g in (("model", "model"), ("lim", str(lim)), ("old", str(old)))}
    np.testing.assert_array_equal(runs["lim"].result["x"], runs["model"].result["x"])
    end = {k: float(np.mean(r.result["x"][-50:])) / r.target for k, r in runs.items()}
    assert end["old"] > end["lim"] + 0.01


def test_gains_file_for_another_stage_controller_or_rate_exits_2(tmp_path, capsys):
    p, _ = load_pzt()
    vcm = tmp_path / "vcm.toml"
    _gains_file(vcm, "vcm-x")
    with pytest.raises(StagectlInputError, match="for stage vcm-x .*not for pzt-xy"):
        T.gains_from_file(vcm, p)
    assert main(["pzt", "track", "--controller", "pid+ff", "--gains", str(vcm)]) == 2
    assert "for stage vcm-x" in capsys.readouterr().err
    slow = tmp_path / "slow.toml"
    _gains_file(slow, "pzt-xy", dt=2e-3)
    with pytest.raises(StagectlInputError, match="dt = 0.002 s"):
        T.gains_from_file(slow, p)


def test_tune_pzt_refuses_other_controllers_and_objectives(capsys):
    assert main(["tune", "--stage", "pzt-xy", "--controller", "cascade"]) == 2
    assert "give --controller pid" in capsys.readouterr().err
    assert main(["tune", "--stage", "pzt-xy", "--controller", "pid", "--objective", "settle"]) == 2
    assert "give --objective track" in capsys.readouterr().err
    assert main(["tune", "--stage", "pzt-xy", "--controller", "pid", "--objective", "track",
                 "--perturb", "Fc=0.5:2"]) == 2
    assert "pzt-xy scenarios vary stroke" in capsys.readouterr().err
    assert main(["tune", "--stage", "vcm-x", "--no-feedforward"]) == 2
    assert "--no-feedforward: only --stage pzt-xy" in capsys.readouterr().err


def test_step_runs_a_pzt_gains_file_and_refuses_another_stage(tmp_path, capsys):
    f = tmp_path / "g.toml"
    _gains_file(f, "pzt-xy")
    code = main(["step", "--stage", "pzt-xy", "--gains", str(f), "--duration", "0.3s", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["gains"] == str(f)
    other = tmp_path / "cascade.toml"
    _gains_file(other, "pzt-xy", controller="cascade")
    assert main(["step", "--stage", "pzt-xy", "--gains", str(other)]) == 2
    assert "holds a cascade controller" in capsys.readouterr().err


def test_tune_cli_writes_gains_that_pzt_track_reproduces(monkeypatch, tmp_path, capsys):
    """``tune --stage pzt-xy ... --compare --out g.toml`` then ``pzt track --gains g.toml``
    under the same conditions: the same verified max error (a small problem: 0.5 Hz
    sinusoid, a given compensator instead of the identification run)."""
    import functools
    from types import SimpleNamespace

    from stagectl.stages.pzt_xy.experiments import hysteresis as H

    model = compensator()
    draws = []                  # the first draw of each identification's generator
    monkeypatch.setattr(H, "identify_on_simulated_stage",
                        lambda p, rng: (draws.append(int(rng.integers(2**62))) or
                                        SimpleNamespace(model_=model), None, None, None))
    monkeypatch.setattr(T, "PztTuningProblem", functools.partial(
        T.PztTuningProblem, frequency=0.5, hi=12e-6, step_duration=0.4, step_time=0.05,
        settle_time=0.15, settle_band=0.9, starts=((1.0, 1.0, 1.0, 1.0),), rounds=1,
        max_iter=2, jit=False, pid_only=None, minimax_iter=2))
    monkeypatch.setattr(T, "derivative_free_pzt",
                        functools.partial(T.derivative_free_pzt, max_evaluations=3))
    out_file = tmp_path / "g.toml"
    code = main(["tune", "--stage", "pzt-xy", "--controller", "pid", "--objective", "track",
                 "--max-overshoot", "90%", "--scenarios", "2", "--mc", "1", "--seed", "11",
                 "--compare", "--out", str(out_file), "--json"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    out = json.loads(cap.out)
    assert code == 0
    assert {"settling_time_s", "overshoot_pct", "peak_voltage_V", "ms", "tuning_time_s",
            "solver_status", "casadi_s", "baseline_s", "casadi_cost", "baseline_cost"} <= set(out)
    assert out["scenarios"] == 2 and out["verified"]["monte_carlo_plants"] == 1
    # the comparison times the optimisers alone: the identification both need is its own
    assert 0 < out["identification_s"] and 0 < out["casadi_s"] < out["tuning_time_s"]
    # the verified figures are checked against the constraints posed, and said
    over = out["overshoot_pct"] > 90.0
    assert over == any("overshoot" in v for v in out["constraints_violated"])
    assert over == ("warning: verified on the full simulator: step overshoot" in cap.err)
    code = main(["pzt", "track", "--controller", "pid+ff", "--frequency", "0.5Hz", "--peak",
                 "12um", "--seed", "11", "--gains", str(out_file), "--json"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    track = json.loads(cap.out)
    assert track["max_error_pct_of_range"] == pytest.approx(out["max_error_pct_of_range"],
                                                            rel=1e-12)
    assert track["kp_V_per_m"] == pytest.approx(out["gains"]["kp_V_per_m"], rel=1e-12)
    # the tuner tuned, and the file records, the stage's integrator input limit
    e_lim = load_pzt()[0].control.integral_error_limit
    assert out["gains"]["integral_error_limit_m"] == e_lim > 0
    assert track["integral_error_limit_m"] == pytest.approx(e_lim, rel=1e-12)
    # ``step --gains`` runs the structure the file records (the feed-forward, its
    # compensator identified from the tuning's seed) and the step tune verified: with
    # tune's run length (2 s) and band, its figures
    ver = out["verified"]
    code = main(["step", "--stage", "pzt-xy", "--gains", str(out_file), "--duration", "2s",
                 "--band", f"{0.9 * 9.6}um", "--json"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    st = json.loads(cap.out)
    assert st["controller"] == "pid+ff" and st["tuning_seed"] == 11 and st["noise_seed"] == 21
    # its compensator identified from the tuning's seed, as tune's was
    assert draws[-1] == draws[0] == int(np.random.default_rng(11).integers(2**62))
    assert st["overshoot_pct"] == pytest.approx(ver["step_overshoot_pct"], rel=1e-12)
    assert (st["settling_time_s"] is None) == (not ver["step_settled"])
    if ver["step_settled"]:
        assert st["settling_time_s"] == pytest.approx(ver["step_settling_time_s"], rel=1e-12)


def test_tune_cli_pid_alone_writes_gains_that_pzt_track_pid_reproduces(monkeypatch, tmp_path,
                                                                       capsys):
    """``tune --stage pzt-xy ... --no-feedforward --settle`` tunes the PID alone: the JSON
    and the gains file say so, the settling time posed is --settle, and ``pzt track
    --controller pid --gains`` gives the verified figure (small problem as above)."""
    import functools
    from types import SimpleNamespace

    from stagectl.stages.pzt_xy.experiments import hysteresis as H
    from stagectl.tuning.gains_file import read_gains_file

    model = compensator()
    monkeypatch.setattr(H, "identify_on_simulated_stage",
                        lambda p, rng: (SimpleNamespace(model_=model), None, None, None))
    monkeypatch.setattr(T, "PztTuningProblem", functools.partial(
        T.PztTuningProblem, frequency=0.5, hi=12e-6, duration=1.0, step_duration=0.4,
        step_time=0.05, settle_band=0.9, rounds=1, max_iter=2, jit=False))
    monkeypatch.setattr(T.problem, "PID_ALONE_STARTS", ((1.0, 4.0, 1.0, 1.0), (0.5, 2.0, 1.0, 1.0)))
    out_file = tmp_path / "g.toml"
    code = main(["tune", "--stage", "pzt-xy", "--controller", "pid", "--objective", "track",
                 "--no-feedforward", "--settle", "0.3s", "--max-overshoot", "90%",
                 "--scenarios", "1", "--mc", "0", "--seed", "11", "--out", str(out_file),
                 "--json"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    out = json.loads(cap.out)
    assert out["feedforward"] is False and out["problem"]["feedforward"] is False
    assert out["problem"]["settle_time"] == pytest.approx(0.3)
    assert len(out["problem"]["starts"]) == len(T.problem.PID_ALONE_STARTS)
    assert out["max_error_pct_of_range"] == out["verified"]["pid_only_max_error_pct_of_range"]
    gf = read_gains_file(out_file, stage="pzt-xy", controller="pid")
    assert gf.tuning["structure"] == "pid" and "PID alone" in gf.meta["title"]
    # the PID alone is tuned with the plain integrator (as [tracking_pid]), and says so
    assert out["problem"]["integral_error_limit"] == 0.0
    assert gf.gains["integral_error_limit"] == 0.0 and out["gains"]["integral_error_limit_m"] is None
    code = main(["pzt", "track", "--controller", "pid", "--frequency", "0.5Hz", "--peak",
                 "12um", "--duration", "1s", "--seed", "11", "--gains", str(out_file),
                 "--json"])
    cap = capsys.readouterr()
    assert code == 0, cap.err
    track = json.loads(cap.out)
    assert track["max_error_pct_of_range"] == pytest.approx(out["max_error_pct_of_range"],
                                                            rel=1e-12)
    assert track["integral_error_limit_m"] is None
    steps = {}
    for seed in ((), ("--seed", "11"), ("--seed", "12")):
        code = main(["step", "--stage", "pzt-xy", "--gains", str(out_file), "--duration", "2s",
                     "--band", f"{0.9 * 9.6}um", *seed, "--json"])
        cap = capsys.readouterr()
        assert code == 0, cap.err
        steps[seed[1:]] = json.loads(cap.out)
    st = steps[()]
    assert st["controller"] == "pid" and st["noise_seed"] == 21
    assert st["overshoot_pct"] == pytest.approx(out["verified"]["step_overshoot_pct"], rel=1e-12)
    assert st["settling_time_s"] == out["verified"].get("step_settling_time_s")
    # --seed 11 is the tuning's seed itself; another draws other noise
    assert steps[("11",)] == st
    assert steps[("12",)]["noise_seed"] == 22 and steps[("12",)]["overshoot_pct"] != st["overshoot_pct"]


def test_step_runs_older_tune_files_as_pid_ff_and_checks_their_record(tmp_path, monkeypatch,
                                                                      capsys):
    """A file tune wrote before it recorded the structure (and the step time) was tuned for
    the PID + feed-forward, and runs it; a record that cannot be the step's says which
    key is wrong (exit 2)."""
    from types import SimpleNamespace

    from stagectl.stages.pzt_xy.experiments import hysteresis as H

    model = compensator()
    monkeypatch.setattr(H, "identify_on_simulated_stage",
                        lambda p, rng: (SimpleNamespace(model_=model), None, None, None))
    f = tmp_path / "old.toml"
    _gains_file(f, "pzt-xy", tuning={"objective": "worst max + RMS", "scenario_seed": 5})
    assert main(["step", "--stage", "pzt-xy", "--gains", str(f), "--duration", "0.3s",
                 "--json"]) == 0
    st = json.loads(capsys.readouterr().out)
    assert st["controller"] == "pid+ff" and st["noise_seed"] == 15
    for tuning, key in (({"scenario_seed": -1}, "scenario_seed"),
                        ({"scenario_seed": "7"}, "scenario_seed"),
                        ({"step_time_s": 0.3}, "step_time_s"),
                        ({"structure": "cascade"}, "structure")):
        _gains_file(f, "pzt-xy", tuning=tuning)
        assert main(["step", "--stage", "pzt-xy", "--gains", str(f), "--duration", "0.3s"]) == 2
        err = capsys.readouterr().err
        assert f"[tuning] {key}" in err and "Traceback" not in err


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler for CasADi's JIT")
def test_casadi_jit_leaves_no_files_in_the_working_directory(tmp_path, monkeypatch):
    """CasADi's JIT (the PZT and VCM tuners' options, stagectl.tuning.jit) writes its C
    source and objects in the system's temporary directory, not the working one, and
    removes them; the compiled function (and its interpreted derivative) is the
    interpreted one's."""
    from stagectl.tuning.jit import casadi_jit_options

    monkeypatch.chdir(tmp_path)
    x = ca.SX.sym("x", 3)
    expr = ca.sin(x) * x[0] + x ** 2
    plain = ca.Function("f", [x], [expr])
    fj = ca.Function("f_c", [x], [expr], casadi_jit_options("stagectl_test_jit"))
    jac = ca.Function("J", [x], [ca.jacobian(fj(x), x)])
    v = np.array([0.3, -1.2, 2.0])
    np.testing.assert_allclose(np.asarray(fj(v)), np.asarray(plain(v)), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(jac(v)),
                               np.asarray(ca.Function("J0", [x], [ca.jacobian(expr, x)])(v)),
                               rtol=1e-14)
    assert os.listdir(tmp_path) == []
    assert casadi_jit_options("a")["der_options"] == {"jit": False}
    assert casadi_jit_options("a", derivatives=True)["der_options"]["jit"] is True


def test_sensitivity_rollout_is_casadis_forward_mode_and_the_nlps_jacobian():
    """Two paths to d(position)/d(gains) of the rolled-out loop: the sensitivity tick
    carried through the rollout (what IPOPT's Jacobian comes from) and CasADi's own
    forward mode through the rollout of the plain tick; with the integrator input limit
    binding, the rails and the plays switching.  The NLP's constraint Jacobian is the
    chain rule on it (the max-error rows: 2 e de/dgains), and a finite difference of
    the rollout agrees to its truncation error."""
    p, _ = load_pzt()
    fp = load_flexure()[0]
    model = compensator()
    dt = 1.0 / p.control.sample_rate
    m = R._scenario_matrices(p, fp, dt)
    dims = (m["As"].shape[0], m["r"].size, m["ca"].size, dt, (0, p.control.voltage_limit))
    f, nx = R._tick_function(*dims, integral_error_limit=0.05e-6)
    fs, _ = R._tick_function(*dims, integral_error_limit=0.05e-6, sensitivities=True)
    n = 400
    ts = np.arange(n) * dt
    rs = 8e-6 * (1 - np.cos(2 * np.pi * 2.0 * ts))
    us = T.feedforward_voltages(model, rs, u_limits=(0, p.control.voltage_limit))
    inp = np.vstack([rs, us, np.random.default_rng(3).standard_normal(n) * 5e-9])
    roll, n_pad = R._rollout(f, n)
    rolls, _ = R._rollout(fs, n)
    g = ca.MX.sym("g", 4)
    g0 = np.array([12e6, 60e6, 0.3e6, 0.008])
    z0 = ca.vertcat(ca.DM(R._initial_state(m, nx)), g, ca.DM(R._theta(m)))
    y = roll(z0, R._padded(inp, n_pad))[1][0, :n].T
    ad = np.asarray(ca.Function("ad", [g], [ca.jacobian(y, g)])(g0))
    out = np.asarray(ca.Function("s", [g], [rolls(ca.vertcat(z0, ca.DM.zeros(4 * nx)),
                                                  R._padded(inp, n_pad))[1]])(g0))
    sens = out[3:15:3, :n].T                                # dy/d(kp, ki, kd, tf)
    np.testing.assert_allclose(out[0, :n], np.asarray(ca.Function("y", [g], [y])(g0)).ravel(),
                               rtol=0, atol=0)
    np.testing.assert_allclose(sens, ad, rtol=1e-12, atol=1e-12 * np.abs(ad).max())
    assert np.all(np.abs(sens).max(axis=0) > 0)              # every gain moves the position
    yf = ca.Function("y", [g], [y])
    h = 1e-6 * g0[1]
    fd = (np.asarray(yf(g0 + [0, h, 0, 0])) - np.asarray(yf(g0 - [0, h, 0, 0]))).ravel() / (2 * h)
    assert np.abs(fd - sens[:, 1]).max() < 1e-3 * np.abs(sens[:, 1]).max()
    # the NLP of the tuner: its constraint Jacobian comes from the sensitivity rollout
    pr = small_problem(step_noise_draws=2)
    tu = T.PztPidTuner(p, model, pr, T.pzt_scenarios(1), flexure=fp)
    solver, diag, gfun = tu.build()
    x = ca.MX.sym("x", gfun.size1_in(0))
    jg = ca.Function("jg", [x], [ca.jacobian(gfun(x), x)])
    xv = np.concatenate([np.array([1.1, 0.9, 1.0, 1.0]), [1.0], [1.0]])
    J = np.asarray(jg(xv))
    rows = [i for i, nm in enumerate(tu._names) if nm == "max tracking error"]
    assert J.shape == (len(tu._names), 6) and np.abs(J[rows, :4]).max() > 0
    for k in range(4):                     # central differences of the constraints
        d = np.zeros(6)
        d[k] = 1e-6
        fd = (np.asarray(gfun(xv + d)) - np.asarray(gfun(xv - d))).ravel()[rows] / 2e-6
        assert np.abs(fd - J[rows, k]).max() < 1e-3 * np.abs(J[rows, k]).max()


def _minimax_case(**kw):
    """A small tuner set up for the minimax solver, its PID-alone limit the start's."""
    p, _ = load_pzt()
    pr = small_problem(step_noise_draws=4, noise_seed=5, **kw)
    tu = T.PztPidTuner(p, compensator(), pr, T.pzt_scenarios(2, seed=3),
                       flexure=load_flexure()[0])
    tu._numeric_setup()
    tu._pid_limit = tu._figures(tu._roll(np.ones(4))[0])["pid_only_max_error_pct"]
    return p, pr, tu


def test_minimax_rollout_is_the_simulator_cost_and_its_jacobian_the_finite_difference():
    """The minimax solver's rollouts (blocks of ticks, numbers only): at gains off the
    start, their penalised cost on every tick is simulator_cost's (with the PID-alone
    limit the simulator poses from the start gains), and their Jacobian is a central
    difference of the positions."""
    p, pr, tu = _minimax_case(max_overshoot=0.002, settle_band=0.9)
    x = np.array([1.1, 0.9, 1.05, 0.95])
    y, J, _ = tu._roll(x, sensitivities=True)
    np.testing.assert_array_equal(y, tu._roll(x)[0])
    g = T.PztGains(*(x * tu._scale), pr.held_integral_error_limit(p))
    lim = T.simulator_pid_only_limit(p, tu.model, pr, T.PztGains.from_params(p), seed=5,
                                     flexure=tu.fp)
    assert lim == pytest.approx(tu._pid_limit, rel=1e-9)
    cost, parts = T.simulator_cost(p, tu.model, g, pr, tu.scenarios, seed=5, flexure=tu.fp,
                                   pid_only_limit=lim)
    assert parts["step_overshoot_bound_pct"] > 0.2 + 0.01      # the penalty counts
    assert tu._merit(y) == pytest.approx(cost, rel=1e-9)
    for k in range(4):
        h = np.zeros(4)
        h[k] = 1e-6
        fd = (tu._roll(x + h)[0] - tu._roll(x - h)[0]) / 2e-6
        assert np.abs(fd - J[:, k]).max() < 1e-3 * np.abs(J[:, k]).max()


@pytest.mark.parametrize("z", [0.0, 2.0])
def test_minimax_step_poses_every_tick_and_the_overshoot_bound(z):
    """The linear program of a minimax step (constraint generation over the ticks, cutting
    planes for the overshoot bound's standard deviation) against the same linearised
    cost evaluated on every tick at its step: the max of the linearised errors over all
    ticks, the linearised RMS, the overshoot bound of the linearised draws' peaks, the
    late error and the PID alone's max error, each excess x 100.  With the limit on each
    draw (z = 0) the two are equal: no tick above the bounds the program posed.  With
    the spread (z = 2) the program is never below it; above it by at most what a draw
    under the mean (a negative weight of its peak in the bound) gains from a tick other
    than its peak, where the program takes the peak tick's line."""
    p, pr, tu = _minimax_case(max_overshoot=0.002, overshoot_noise_z=z)
    x = np.ones(4)
    y, J, _ = tu._roll(x, sensitivities=True)
    phi, m = tu._merit(y, J)
    K = len(m["steps"])

    def linearised(d):
        e = m["e"] + m["A"] @ d
        o = np.array([np.max(v + A @ d) for v, A in m["steps"]])
        late = np.max(np.abs(m["late"] + m["Alate"] @ d))
        ep = np.max(np.abs(m["ep"] + m["Ap"] @ d))
        gain = sum(np.max(v + A @ d) - (v + A @ d)[np.argmax(v)] for v, A in m["steps"])
        return (np.max(np.abs(e)) + pr.rms_weight * (m["rms"] + m["drms"] @ d)
                + 100 * (max(tu._overshoot_of(o) - 100 * pr.max_overshoot, 0)
                         + max(late - 100 * pr.settle_band, 0)
                         + max(ep - tu._pid_limit, 0))), 100 * z / np.sqrt(K - 1) * gain

    for box in (1e-3, 0.1):
        d, pred = tu._lp_step(m, -box * x, box * x)
        assert np.all(np.abs(d) <= box * x + 1e-12)
        assert pred < phi                                 # the step lowers the model
        value, slack = linearised(d)
        if z == 0:
            assert pred == pytest.approx(value, rel=1e-9, abs=1e-9)
        else:
            assert value - 1e-6 <= pred <= value + slack + 1e-6
    # the overshoot bound is over its limit at the start: the program has to pose it
    assert tu._overshoot_of(np.array([v.max() for v, _ in m["steps"]])) > 0.2


def test_minimax_tuner_lowers_the_cost_and_reports_simulator_figures():
    """The minimax solver from a start whose overshoot bound is over its limit ends
    feasible, at a lower penalised cost than the start's, and the result's surrogate
    figures are the simulator's at the problem's noise seed."""
    p, pr, tu = _minimax_case(max_overshoot=0.02, settle_band=0.9, minimax_iter=10,
                              minimax_starts=((1.0, 1.0, 1.0, 1.0),))
    start = tu._figures(tu._roll(np.ones(4))[0])
    assert start["step_overshoot_bound_pct"] > 2.0 + 1.0          # the start is infeasible
    res = tu.tune()
    assert res.starts[0]["source"] == "minimax" and 1 <= res.iterations <= 10
    # lower than the start's tracking cost itself (not only its penalised cost)
    assert res.cost < start["worst_max_error_pct"] + pr.rms_weight * start["mean_rms_error_pct"]
    assert res.starts[0]["feasible"]
    _, parts = T.simulator_cost(p, tu.model, res.gains, pr, tu.scenarios, seed=5,
                                flexure=tu.fp)
    np.testing.assert_allclose(res.surrogate["max_error_pct"], parts["max_error_pct"],
                               rtol=1e-9)
    assert res.surrogate["step_overshoot_bound_pct"] == pytest.approx(
        parts["step_overshoot_bound_pct"], rel=1e-9)
    assert res.surrogate["step_overshoot_bound_pct"] <= 2.0 + 1e-4


def test_minimax_keeps_the_best_feasible_point_when_the_last_one_is_over_a_limit(monkeypatch):
    """The penalised cost lets the solver end a hair over a limit; then the feasible
    point of least cost it passed is the result, and the status says so."""
    p, pr, tu = _minimax_case(max_overshoot=0.08, settle_band=0.9, minimax_iter=3,
                              minimax_starts=((1.0, 1.0, 1.0, 1.0),))
    assert tu._figures(tu._roll(np.ones(4))[0])["step_overshoot_bound_pct"] < 8.0  # feasible
    real, seen = tu._minimax, {}

    def last_point_over(x0, lb, ub, t0, label=""):
        x, phi, it, status, best = real(x0, lb, ub, t0, label)
        seen["best"] = best
        return x * np.array([3.0, 1.0, 0.3, 1.0]), phi, it, status, best   # overshoots

    monkeypatch.setattr(tu, "_minimax", last_point_over)
    res = tu.tune()
    assert seen["best"]["feasible"]
    assert res.gains.kp == pytest.approx(seen["best"]["gains"][0], rel=1e-12)
    assert "kept the best feasible one" in res.solver_status


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler")
def test_compiled_external_is_the_function_and_is_compiled_once(tmp_path, monkeypatch):
    """The disk-cached compile of the minimax solver's ticks: the library gives the
    function's outputs, is written once per C source (a second call loads it), and
    another function gets a library of its own."""
    from stagectl.tuning.jit import compiled_external

    monkeypatch.setenv("STAGECTL_KERNEL_CACHE", str(tmp_path / "k"))
    p, _ = load_pzt()
    m = R._scenario_matrices(p, load_flexure()[0], 1e-3)
    dims = (m["As"].shape[0], m["r"].size, m["ca"].size, 1e-3, (0, p.control.voltage_limit))
    f, _ = R._tick_function(*dims, integral_error_limit=0.3e-6, sensitivities=True)
    lib = compiled_external(f)
    rng = np.random.default_rng(4)
    z, u = rng.random(f.size1_in(0)), rng.random(3)
    for a, b in zip(f(z, u), lib(z, u)):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-14, atol=1e-20)
    files = sorted((tmp_path / "k").rglob("*.so"))
    assert len(files) == 1
    stamp = files[0].stat().st_ino              # a compile renames a new file into place
    compiled_external(f)                                       # loaded, not compiled
    assert files[0].stat().st_ino == stamp
    g, _ = R._tick_function(*dims, integral_error_limit=0.2e-6, sensitivities=True)
    np.testing.assert_allclose(np.asarray(compiled_external(g)(z, u)[0]),
                               np.asarray(g(z, u)[0]), rtol=1e-14, atol=1e-20)
    assert len(list((tmp_path / "k").rglob("*.so"))) == 2


def test_compiled_external_replaces_a_library_that_does_not_load(tmp_path, monkeypatch):
    """A damaged file under the cached library's name (garbage, or another machine's
    build) is compiled again in its place, once, instead of failing every later tune;
    with no compiler or a compile that fails, None (the caller falls back to the JIT)."""
    import stagectl.tuning.jit as J

    monkeypatch.setenv("STAGECTL_KERNEL_CACHE", str(tmp_path / "k"))
    p, _ = load_pzt()
    m = R._scenario_matrices(p, load_flexure()[0], 1e-3)
    dims = (m["As"].shape[0], m["r"].size, m["ca"].size, 1e-3, (0, p.control.voltage_limit))
    f, _ = R._tick_function(*dims, integral_error_limit=0.25e-6, sensitivities=False)
    real, calls = J._compile_library, []

    def damaged_first(cc, source, lib, *parallel):
        calls.append(lib)
        if len(calls) == 1:                   # the cache holds a file that is no library
            lib.parent.mkdir(parents=True, exist_ok=True)
            lib.write_bytes(b"not a shared library")
            return True
        return real(cc, source, lib, *parallel)

    monkeypatch.setattr(J, "_compile_library", damaged_first)
    lib = J.compiled_external(f)
    assert len(calls) == 2 and calls[0] == calls[1]
    z, u = np.random.default_rng(5).random(f.size1_in(0)), np.random.default_rng(6).random(3)
    np.testing.assert_allclose(np.asarray(lib(z, u)[0]), np.asarray(f(z, u)[0]), rtol=1e-14,
                               atol=1e-20)
    # a new compile removes libraries no process loaded for the pruning age, and a load
    # marks its library as in use
    from stagectl._numba_cache import _PRUNE_AGE

    old, fresh = calls[0].parent / "old-0.so", calls[0].parent / "fresh-0.so"
    old.write_bytes(b"x")
    fresh.write_bytes(b"x")
    t_old = calls[0].stat().st_mtime - _PRUNE_AGE - 60
    os.utime(old, (t_old, t_old))
    os.utime(calls[0], (t_old, t_old))
    h, _ = R._tick_function(*dims, integral_error_limit=0.35e-6, sensitivities=False)
    assert J.compiled_external(h) is not None
    assert not old.exists() and fresh.exists() and not calls[0].exists()
    J.compiled_external(f)                            # compiled again, then loaded
    assert calls[0].exists() and calls[0].stat().st_mtime > t_old + _PRUNE_AGE
    monkeypatch.setattr(J, "_compile_library", lambda cc, source, lib, *parallel: False)
    g, _ = R._tick_function(*dims, integral_error_limit=0.15e-6, sensitivities=False)
    assert J.compiled_external(g) is None
    monkeypatch.setattr(J.shutil, "which", lambda name: None)
    assert J.compiled_external(f) is None
