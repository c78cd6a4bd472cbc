"""Sampled-data simulator: cross-checks against python-control and internal consistency."""

import dataclasses
import math
from pathlib import Path

import control as ct
import numpy as np
import pytest

from stagectl.control.pid import DiscretePID, PIDController
from stagectl.errors import StagectlInputError
from stagectl.nonlinear.friction import StribeckFriction
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.plants import vcm_axis_with_drive, vcm_sampled_plant
from stagectl.sim import SampledPlant, simulate

P, _ = load_vcm()
TC = 1e-4          # 10 kHz position loop (benchmarks/speed_sim.py uses the same loop)


def position_pid(**kw):
    kw = {"kp": 4000.0, "ki": 4e4, "kd": 40.0, "dt": TC, "tf": 2e-4, **kw}
    kp, ki, kd = kw.pop("kp"), kw.pop("ki"), kw.pop("kd")
    return DiscretePID(kp, ki, kd, **kw)


def pid_loop(ref=2e-3, **kw):
    return PIDController(position_pid(**kw), measure="pos_table", drive="u_cmd", reference=ref)


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("substeps", [1, 4, 7])
def test_linear_loop_matches_python_control_exactly(axis, substeps):
    # no friction, no quantisation, no saturation: the closed loop is LTI and
    # python-control's forced_response of (c2d(plant, zoh) + PID) is the exact answer
    plant = vcm_sampled_plant(P, axis, friction=False, quantize=False)
    plant.input_limits.clear()
    ctrl = pid_loop()
    res = simulate(plant, ctrl, 0.05, substeps=substeps)

    sys = vcm_axis_with_drive(P, axis)[["pos_table"], ["u_cmd"]]
    sys.set_inputs(["u"])
    sys.set_outputs(["y"])
    Pd = ct.c2d(sys, TC, "zoh")
    Cd = ctrl.pid.to_statespace()
    cl = ct.interconnect([Pd, Cd], inputs=["r"], outputs=["y"])
    ref = ct.forced_response(cl, res.t, np.full(res.t.shape, 2e-3))
    err = np.max(np.abs(res["pos_table"] - ref.outputs))
    assert err / np.max(np.abs(ref.outputs)) < 1e-9


def test_compiled_and_python_paths_agree_with_friction():
    plant = vcm_sampled_plant(P, "x")
    a = simulate(plant, pid_loop(), 0.1)
    b = simulate(plant, pid_loop(), 0.1, compiled=False)
    np.testing.assert_allclose(a["pos_table"], b["pos_table"], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(a["u_cmd"], b["u_cmd"])


def test_halving_substep_changes_nonlinear_run_little():
    # Stribeck friction + quantisation + saturation; the friction force is held per
    # substep, so the substep matters only through friction.  Stated tolerance: 0.05 µm
    # on position (a tenth of an encoder count), 1 % of the peak voltage.
    plant = vcm_sampled_plant(P, "x")
    a = simulate(plant, pid_loop(), 0.1, substeps=4)
    b = simulate(plant, pid_loop(), 0.1, substeps=8)
    assert np.max(np.abs(a["pos_table"] - b["pos_table"])) < 0.05e-6
    assert np.max(np.abs(a["u_cmd"] - b["u_cmd"])) < 0.01 * np.max(np.abs(a["u_cmd"]))


def test_batch_equals_single_runs():
    rng = np.random.default_rng(7)
    M3 = P.M3 * (1 + 0.1 * rng.standard_normal(5))
    Fc = P.Fc * (1 + 0.2 * rng.standard_normal(5))
    pb = dataclasses.replace(P, M3=M3, Fc=Fc)
    batch = simulate(vcm_sampled_plant(pb, "x"), pid_loop(), 0.05)
    assert batch["pos_table"].shape == (5, batch.t.size)
    for i in (0, 3):
        pi = dataclasses.replace(P, M3=float(M3[i]), Fc=float(Fc[i]))
        single = simulate(vcm_sampled_plant(pi, "x"), pid_loop(), 0.05)
        np.testing.assert_allclose(batch["pos_table"][i], single["pos_table"], atol=1e-15)


def one_mass(mass=1.0):
    # a free mass with a force input and a friction input: x' = v, m v' = F + Ff
    sys = ct.ss([[0, 1], [0, 0]], [[0, 0], [1 / mass, 1 / mass]], np.eye(2), np.zeros((2, 2)),
                inputs=["F", "F_fric"], outputs=["pos", "vel"], states=["pos", "vel"])
    fr = StribeckFriction("vel", "F_fric", Fc=2.0, Fst=3.0, vs=0.01)
    return SampledPlant(sys, frictions=[fr])


class ConstantForce:
    dt = 1e-3
    inputs = ["vel"]
    outputs = ["F"]

    def __init__(self, force):
        self.force = force

    def reset(self):
        pass

    def step(self, t, y):
        return np.array([self.force])


@pytest.mark.parametrize("force, moves", [(2.9, False), (-2.9, False), (3.1, True), (-3.1, True),
                                          (2.1, False), (-2.1, False)])
def test_friction_sticks_below_breakaway(force, moves):
    # Fst = 3 N holds the mass against any force below it in either direction (also
    # above Fc = 2 N); above it the mass slides the way it is pushed
    res = simulate(one_mass(), ConstantForce(force), 0.2)
    assert (np.max(np.abs(res["pos"])) > 1e-4) == moves
    if moves:
        assert np.sign(res["pos"][-1]) == np.sign(force)
        assert np.all(np.sign(force) * res["vel"] >= -1e-12)      # never pushed backwards
    else:
        assert np.max(np.abs(res["pos"])) == 0.0


def _stribeck(v, Fc=2.0, Fst=3.0, vs=0.01):
    # eq 5 of Wang et al. 2014 without the viscous term, written out independently
    return Fc + (Fst - Fc) * math.exp(-((v / vs) ** 2))


@pytest.mark.parametrize("v", [0.25e-2, 0.5e-2, 1.5e-2, 2.5e-2, -0.5e-2, -1.5e-2])
def test_stribeck_law_away_from_vs(v):
    fr = StribeckFriction("vel", "F_fric", Fc=2.0, Fst=3.0, vs=0.01)
    assert float(fr.force(v)) == pytest.approx(-math.copysign(_stribeck(abs(v)), v), rel=1e-12)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_simulated_friction_follows_stribeck_law_while_sliding(sign):
    # a unit mass pushed by 3.5 N (> Fst) accelerates at F - F_f(v): the acceleration
    # seen in the record at speeds from 0.2 vs to 4 vs is the Stribeck law's
    F = 3.5 * sign
    res = simulate(one_mass(), ConstantForce(F), 0.08, substeps=20)
    v = res["vel"]
    acc = np.diff(v) / np.diff(res.t)
    vm = 0.5 * (v[1:] + v[:-1])
    sel = (np.abs(vm) > 0.2e-2) & (np.abs(vm) < 4e-2)
    assert np.count_nonzero(sel) > 20
    want = np.array([sign * (3.5 - _stribeck(abs(w))) for w in vm[sel]])
    np.testing.assert_allclose(acc[sel], want, rtol=0, atol=0.01)


def test_measurement_rounds_to_nearest_count():
    # the encoder reading is the position rounded to the nearest count (not truncated)
    plant = vcm_sampled_plant(P, "x")
    res = simulate(plant, pid_loop(), 0.02)
    q = P.encoder_resolution
    np.testing.assert_allclose(res["pos_table_meas"], np.round(res["pos_table"] / q) * q,
                               rtol=0, atol=1e-3 * q)
    assert np.max(np.abs(res["pos_table_meas"] - res["pos_table"])) <= 0.5 * q * (1 + 1e-9)


def test_friction_slides_with_coulomb_force():
    # sliding fast (v >> vs) the net force is F - Fc: v(t) = (F - Fc) t / m after break-away
    res = simulate(one_mass(), ConstantForce(5.0), 0.5, substeps=10)
    slope = np.polyfit(res.t[100:], res["vel"][100:], 1)[0]
    assert slope == pytest.approx(3.0, rel=1e-3)


def test_noise_is_reproducible_and_seeded():
    plant = vcm_sampled_plant(P, "x", noise_std=0.2e-6)
    a = simulate(plant, pid_loop(), 0.02, rng=np.random.default_rng(1))
    b = simulate(plant, pid_loop(), 0.02, rng=np.random.default_rng(1))
    c = simulate(plant, pid_loop(), 0.02, rng=np.random.default_rng(2))
    np.testing.assert_array_equal(a["pos_table_meas"], b["pos_table_meas"])
    assert np.any(a["pos_table_meas"] != c["pos_table_meas"])
    with pytest.raises(StagectlInputError, match="rng"):
        simulate(plant, pid_loop(), 0.02)


def test_noise_is_white_with_the_given_std():
    # no quantisation: the reading minus the true position is the noise itself, a fresh
    # N(0, sigma^2) draw at every sample (not one draw held for the whole run)
    sigma = 0.2e-6
    plant = vcm_sampled_plant(P, "x", quantize=False, noise_std=sigma)
    res = simulate(plant, pid_loop(), 0.05, rng=np.random.default_rng(4))
    e = res["pos_table_meas"] - res["pos_table"]
    assert np.std(e) == pytest.approx(sigma, rel=0.15)          # 500 samples: std within ~3 sigma
    assert abs(np.mean(e)) < 4 * sigma / math.sqrt(e.size)
    lag1 = np.corrcoef(e[:-1], e[1:])[0, 1]
    assert abs(lag1) < 4 / math.sqrt(e.size)                     # successive draws independent


class TwoSensorForce(ConstantForce):
    inputs = ["pos", "vel"]


def test_noise_goes_to_its_own_sensor():
    # noise on the velocity sensor only: the position reading is exact, the velocity
    # reading carries N(0, sigma^2) draws (each sensor its own column of the noise)
    sigma = 1e-3
    sys = one_mass().sys
    plant = SampledPlant(sys, noise_std={"vel": sigma})
    res = simulate(plant, TwoSensorForce(1.0), 0.5, rng=np.random.default_rng(3))
    np.testing.assert_array_equal(res["pos_meas"], res["pos"])
    assert np.std(res["vel_meas"] - res["vel"]) == pytest.approx(sigma, rel=0.15)


def test_quantisation_and_saturation():
    plant = vcm_sampled_plant(P, "x")
    res = simulate(plant, pid_loop(kp=1e6, ki=0.0, kd=0.0), 0.02)
    q = P.encoder_resolution
    counts = res["pos_table_meas"] / q
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)
    assert np.max(np.abs(res["u_cmd"])) == pytest.approx(P.U_max)
    # and the lower limit: a step down saturates at -U_max
    res = simulate(plant, pid_loop(ref=-2e-3, kp=1e6, ki=0.0, kd=0.0), 0.02)
    assert np.min(res["u_cmd"]) == pytest.approx(-P.U_max)
    assert np.max(res["u_cmd"]) <= P.U_max


def test_result_access():
    res = simulate(vcm_sampled_plant(P, "x"), pid_loop(), 0.01)
    d = res.to_dict()
    assert {"t", "pos_table", "pos_table_meas", "u_cmd", "U", "p2_flux"} <= set(d)
    with pytest.raises(KeyError, match="no signal"):
        res["nope"]


def test_bad_arguments():
    plant = vcm_sampled_plant(P, "x")
    with pytest.raises(StagectlInputError, match="substeps"):
        simulate(plant, pid_loop(), 0.01, substeps=0)
    with pytest.raises(StagectlInputError, match="unknown plant output"):
        simulate(plant, PIDController(position_pid(), measure="nope", drive="u_cmd"), 0.01)
    with pytest.raises(StagectlInputError, match="disturbance"):
        simulate(plant, pid_loop(), 0.01, disturbances={"u_cmd": 1.0})


class ConstantVoltage(ConstantForce):
    dt = 1e-4
    inputs = ["pos_table"]
    outputs = ["U"]


@pytest.mark.parametrize("factor, moves", [(0.9, False), (1.1, True)])
def test_vcm_breakaway_voltage(factor, moves):
    # at standstill the coil current settles to U/Rm, the motor force to KF U/Rm; the
    # axis breaks away when that exceeds the total static friction Fst (eq 5), split
    # between coil and table: U_break = Fst Rm / KF
    u_break = P.Fst * P.Rm / P.KF
    plant = vcm_sampled_plant(P, "x", drive=False, quantize=False)
    res = simulate(plant, ConstantVoltage(factor * u_break), 0.05)
    assert (np.max(np.abs(res["pos_table"])) > 1e-7) == moves


def test_the_benchmarks_c_reference_is_the_compiled_loop_bit_for_bit():
    # benchmarks/speed_sim.py times the simulator against a plain C loop of the same
    # maths (speed_sim_ref.c); its speed ratio means something only if the C loop
    # computes the same run: position, drive and states equal to the last bit (a PID
    # parameter layout the C file misread once gave a 66 mm difference on the 2 mm step)
    import importlib.util
    import shutil

    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler")
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "speed_sim.py"
    spec = importlib.util.spec_from_file_location("speed_sim_bench", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)

    class Ctx:
        progress = staticmethod(lambda msg: None)

    plant = vcm_sampled_plant(P, "x")
    res = simulate(plant, bench.make_loop(), 0.03, substeps=bench.SUBSTEPS)
    cref = bench.c_reference(plant, bench.make_loop(), res.t.size, 1, Ctx())
    assert cref is not None
    assert np.array_equal(cref["pos"], res["pos_table"])
    assert np.array_equal(cref["u"], res["u_cmd"])
    assert np.array_equal(cref["x"], np.column_stack([res.states[k] for k in plant.state_names]))
    assert np.max(np.abs(res["pos_table"])) > 1e-4          # the step has moved the table


def test_to_pandas_without_pandas_says_what_to_install(monkeypatch):
    # pandas is optional (not a dependency): without it the error says so, not a bare
    # ModuleNotFoundError from inside the library
    import builtins

    real = builtins.__import__

    def no_pandas(name, *a, **k):
        if name == "pandas" or name.startswith("pandas."):
            raise ModuleNotFoundError("No module named 'pandas'")
        return real(name, *a, **k)

    plant = vcm_sampled_plant(P, "x")
    res = simulate(plant, PIDController(DiscretePID(1e4, 5e4, 30.0, dt=TC, tf=2e-4, u_min=-48,
                                                    u_max=48), measure="pos_table",
                                        drive="u_cmd", reference=2e-3), 0.002, substeps=4)
    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match=r"to_pandas\(\) needs pandas.*pip install pandas"):
        res.to_pandas()
