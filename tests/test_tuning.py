"""CasADi PID tuning: the symbolic roll-out equals the simulator; optimum vs a peer."""

import numpy as np
import pytest

from stagectl.errors import StagectlInputError
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.params.pid import PidGains, load_pid_gains, pid_gains_toml
from stagectl.stages.vcm_xy.plants import vcm_axis_with_drive
from stagectl.tuning.pid import PidTuner

P, _ = load_vcm()
PLANT = vcm_axis_with_drive(P, "x")[["pos_table"], ["u_cmd", "F_table"]]


def small_tuner(**kw):
    # 5 kHz, 60 ms horizon: 300 samples keeps the tests fast
    args = dict(dt=2e-4, horizon=0.06, step=2e-3, u_max=P.U_max, overshoot=0.01,
                disturbance=-P.Fc)
    args.update(kw)
    return PidTuner(**args)


def test_casadi_rollout_equals_simulator():
    import casadi as ca

    tu = small_tuner()
    A, B, C, Wd = tu._loop_matrices(PLANT)
    N = int(round(tu.horizon / tu.dt))
    roll = tu._casadi_rollout(A, B, C, Wd, N)
    for gains in ([1e4, 5e4, 30.0], [2e4, 1e5, 80.0]):
        _, out = roll(ca.DM.zeros(A.shape[0] + 3), ca.repmat(ca.DM(gains), 1, N))
        ev = tu.evaluate(PLANT, gains)
        np.testing.assert_allclose(np.asarray(out[0, :]).ravel(), ev["y"], rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(np.asarray(out[1, :]).ravel(), ev["u"], rtol=1e-9, atol=1e-9)


def test_tuned_gains_feasible_and_not_worse_than_nelder_mead():
    tu = small_tuner(starts=(1.0,)).tune(PLANT)
    r = tu.result_
    assert r.feasible and r.spectral_radius < 1.0
    assert r.max_overshoot <= 0.01 + 1e-6 and r.max_u <= P.U_max * (1 + 1e-6)
    nm = tu.tune_derivative_free(PLANT, max_evaluations=300)
    assert r.cost <= nm.cost * 1.001


def test_infeasible_settling_is_reported():
    # a 2 mm step settled to 1.5 um from 4 ms on is out of reach under the supply whatever
    # the horizon past 4 ms: 20 ms (100 samples), IPOPT gives up in a third of the time
    tu = small_tuner(band=1.5e-6, settle_time=0.004, starts=(1.0,), horizon=0.02)
    with pytest.raises(StagectlInputError, match="no gains meet the constraints"):
        tu.tune(PLANT)


@pytest.mark.parametrize("kw, match", [
    ({"step": -1.0}, "step"), ({"overshoot": 1.5}, "overshoot"),
    ({"band": 1e-6}, "both band and settle_time"), ({"horizon": 10.0}, "horizon"),
])
def test_bad_settings(kw, match):
    with pytest.raises(StagectlInputError, match=match):
        small_tuner(**kw).tune(PLANT)


def test_gains_file_round_trip(tmp_path):
    g = PidGains(23951.1, 1.05e5, 80.4, 2e-4, 1e-4)
    f = tmp_path / "g.toml"
    f.write_text(pid_gains_toml(g, "test", {"title": "t"}))
    assert load_pid_gains(f) == g
    assert "integral_error_limit" not in f.read_text()        # 0: none, no entry
    g2 = PidGains(23951.1, 1.05e5, 80.4, 2e-4, 1e-4, integral_error_limit=3e-7)
    f.write_text(pid_gains_toml(g2, "test", {"title": "t"}))
    assert load_pid_gains(f) == g2
