"""Kalman estimation from the simulated encoder (filterpy), cross-checked with python-control."""

import control as ct
import numpy as np
import pytest

from stagectl.control.pid import DiscretePID, PIDController
from stagectl.errors import StagectlInputError
from stagectl.estimation.kalman import encoder_kalman, model_kalman, run_filter, steady_state_gain
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.plants import vcm_axis_with_drive, vcm_sampled_plant
from stagectl.sim import simulate

P, _ = load_vcm()
DT = 1e-4


@pytest.fixture(scope="module")
def move():
    loop = PIDController(DiscretePID(1e4, 5e4, 30.0, dt=DT, tf=2e-4, u_min=-48, u_max=48),
                         measure="pos_table", drive="u_cmd", reference=1e-3)
    return simulate(vcm_sampled_plant(P, "x"), loop, 0.1)


def test_steady_state_gain_matches_python_control_dlqe():
    kf = encoder_kalman(DT, resolution=0.5e-6, accel_std=20.0, order=3)
    K = steady_state_gain(kf)
    L, _, _ = ct.dlqe(kf.F, np.eye(3), kf.H, kf.Q, kf.R)    # predictor form: L = F K
    np.testing.assert_allclose(kf.F @ K, L, rtol=1e-6)
    # filterpy's recursion converges to the same gain
    for _ in range(20000):
        kf.predict()
        kf.update(np.array([0.0]))
    np.testing.assert_allclose(kf.K, K, rtol=1e-6)


@pytest.mark.parametrize("order", [2, 3])
def test_kinematic_filter_beats_finite_difference(move, order):
    # velocity from a 0.5 µm encoder at 10 kHz: a finite difference jumps by 5 mm/s per count
    z, v_true = move["pos_table_meas"], move["vel_table"]
    # tuning: random acceleration 2 m/s^2 (order 2), acceleration change 0.05 m/s^2 per sample
    xs, _ = run_filter(encoder_kalman(DT, resolution=0.5e-6, accel_std=2.0 if order == 2 else 0.05,
                                      order=order), z)
    fd = np.gradient(z, DT)
    rms = lambda e: float(np.sqrt(np.mean(e[100:] ** 2)))  # noqa: E731
    assert rms(xs[:, 1] - v_true) < (0.4 if order == 2 else 0.2) * rms(fd - v_true)


def test_model_filter_tracks_velocity(move):
    sys = vcm_axis_with_drive(P, "x")
    kf = model_kalman(sys, DT, measure="pos_table", controls=["u_cmd"],
                      process_noise={"F_table": 5.0, "F_coil": 5.0}, resolution=0.5e-6)
    xs, _ = run_filter(kf, move["pos_table_meas"], move["u_cmd"])
    v_hat = xs @ sys.C[sys.output_labels.index("vel_table")]
    err = v_hat[100:] - move["vel_table"][100:]
    assert np.sqrt(np.mean(err**2)) < 0.05 * np.max(np.abs(move["vel_table"]))


def test_bad_input():
    with pytest.raises(StagectlInputError, match="order"):
        encoder_kalman(DT, resolution=1e-6, accel_std=1.0, order=4)
    with pytest.raises(StagectlInputError, match="unknown input"):
        model_kalman(vcm_axis_with_drive(P, "x"), DT, measure="pos_table", controls=["U"],
                     process_noise={}, resolution=1e-6)
    with pytest.raises(StagectlInputError, match="NaN"):
        run_filter(encoder_kalman(DT, resolution=1e-6, accel_std=1.0), np.array([0.0, np.nan]))


@pytest.mark.parametrize("order", [2, 3])
def test_kinematic_model_is_the_exact_discretisation(order):
    # x' = A x with A the chain of integrators: F = expm(A dt) (independent of the closed
    # form [1, dt, dt^2/2; 0, 1, dt; 0, 0, 1] written in the module)
    import scipy.linalg

    kf = encoder_kalman(DT, resolution=0.5e-6, accel_std=1.0, order=order)
    A = np.eye(order, k=1)
    np.testing.assert_allclose(kf.F, scipy.linalg.expm(A * DT), rtol=1e-12, atol=1e-20)
    np.testing.assert_array_equal(kf.H, np.eye(1, order))


# the driving noise enters as G w with w ~ N(0, accel_std^2) held over one sample:
# G = [dt^2/2, dt] for the piecewise-constant acceleration (order 2), G = [dt^2/2, dt, 1]
# for the per-sample change of acceleration (order 3) (Bar-Shalom, Li & Kirubarajan 2001,
# Estimation with Applications to Tracking and Navigation, sec 6.3.2 and 6.3.3)
@pytest.mark.parametrize("order, accel_std", [(2, 20.0), (3, 20.0), (3, 0.3)])
def test_process_noise_is_the_discrete_white_noise_model(order, accel_std):
    kf = encoder_kalman(DT, resolution=0.5e-6, accel_std=accel_std, order=order)
    G = np.array([DT ** 2 / 2, DT, 1.0])[:order]
    np.testing.assert_allclose(kf.Q, accel_std ** 2 * np.outer(G, G), rtol=1e-12, atol=0)


def test_measurement_variance_is_the_quantisation_noise():
    # rounding to a count q adds an error uniform on +-q/2 (variance q^2/12) to any signal
    # that moves over many counts; the filter's R is that plus the white noise variance
    q, sigma = 0.5e-6, 0.2e-6
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.normal(0, 3e-6, 200_000))
    z = np.round((x + rng.normal(0, sigma, x.size)) / q) * q
    emp = np.var(z - x)
    kf = encoder_kalman(DT, resolution=q, accel_std=1.0, noise_std=sigma)
    # abs=0: pytest.approx's default absolute tolerance (1e-12) exceeds these variances
    assert kf.R[0, 0] == pytest.approx(q * q / 12 + sigma * sigma, rel=1e-12, abs=0)
    assert kf.R[0, 0] == pytest.approx(emp, rel=0.02, abs=0)


def test_model_filter_matrices_are_the_zoh_model():
    # F, B from the matrix exponential of [[A, B], [0, 0]] (independent of python-control's
    # c2d); H picks the measured output; Q = G W G^T with G the noise inputs' columns; the
    # steady-state gain equals python-control's dlqe with (G, W) given separately
    import scipy.linalg

    sys = vcm_axis_with_drive(P, "x")
    names = list(sys.input_labels)
    kf = model_kalman(sys, DT, measure="pos_table", controls=["u_cmd"],
                      process_noise={"F_table": 5.0, "F_coil": 2.0}, resolution=0.5e-6)
    n, m = sys.nstates, sys.ninputs
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = sys.A, sys.B
    E = scipy.linalg.expm(M * DT)
    F, Bd = E[:n, :n], E[:n, n:]
    np.testing.assert_allclose(kf.F, F, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(kf.B, Bd[:, [names.index("u_cmd")]], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(kf.H, sys.C[[sys.output_labels.index("pos_table")], :], rtol=0, atol=0)
    G = Bd[:, [names.index("F_table"), names.index("F_coil")]]
    W = np.diag([25.0, 4.0])
    np.testing.assert_allclose(kf.Q, G @ W @ G.T, rtol=1e-9, atol=1e-30)
    L, _, _ = ct.dlqe(F, G, kf.H, W, kf.R)
    np.testing.assert_allclose(kf.F @ steady_state_gain(kf), L, rtol=1e-5, atol=1e-12)


@pytest.mark.parametrize("mean, word", [(0.5, "below"), (1.0, ""), (1.5, "above")])
def test_estimate_says_what_a_mean_outside_its_interval_means(mean, word):
    # a normalised squared error's mean below the 95 % interval: the filter's covariance
    # is pessimistic; above: optimistic; inside: nothing said
    from stagectl.cli.estimate import _consistency

    text = _consistency(mean, 0.9, 1.1)
    assert (text.split(":")[0].strip() if text else "") == word
