"""Prandtl–Ishlinskii models: play operator, Kuhnen's analytic inverse (Kuhnen 2003,
Eur. J. Control 9(4), eq. for r'_j, w'_j), bisection inverse, identification, files."""

import json

import numpy as np
import pytest

from stagectl.errors import ModelFileError, StagectlInputError
from stagectl.nonlinear.prandtl_ishlinskii import (PrandtlIshlinskiiIdentifier,
                                                   PrandtlIshlinskiiInverse,
                                                   PrandtlIshlinskiiModel, load_model,
                                                   save_model)


def random_pi(seed, n=9, generalised=False):
    rng = np.random.default_rng(seed)
    r = np.sort(rng.uniform(0.0, 60.0, n))
    w = rng.uniform(0.0, 2.0, n)
    kw = {}
    if generalised:
        kw = dict(shape_knots=[-60.0, 0.0, 60.0], shape_up=rng.uniform(0, 1, 3),
                  shape_down=rng.uniform(0, 1, 3))
    return PrandtlIshlinskiiModel(-150.0, 150.0, r, w, linear_weight=rng.uniform(0.2, 1.0),
                                  offset=rng.normal(), **kw)


def random_input(seed, n=4000):
    rng = np.random.default_rng(seed)
    return np.clip(np.cumsum(rng.normal(0.0, 8.0, n)), -150.0, 150.0)


# play operator of threshold 1 from state 0 (Krasnosel'skii & Pokrovskii 1989, backlash):
# input 0.5 -> 0 (inside the band), 3 -> 2, 2.5 -> 2, 0 -> 1, -1 -> 0
def test_play_operator_table():
    m = PrandtlIshlinskiiModel(-10.0, 10.0, [1.0], [1.0], linear_weight=0.0)
    m.set_state(0.0, [0.0])
    np.testing.assert_allclose(m.run(np.array([0.5, 3.0, 2.5, 0.0, -1.0])),
                               [0.0, 2.0, 2.0, 1.0, 0.0])


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_kuhnen_inverse_operator_composed_with_forward_is_identity(seed):
    m = random_pi(seed)
    u = random_input(seed + 10)
    m.reset(u0=u[0])
    inv = m.inverse_operator()             # analytic inverse in the matching state
    y = m.run(u)
    u_back = inv.run(y, check=False)
    assert np.max(np.abs(u_back - u)) < 1e-9
    # and the other way round: forward of the inverse's output gives the target back
    f = random_pi(seed)
    f.reset(u0=u[0])
    g = f.inverse_operator()
    y_d = f.copy().run(u)
    np.testing.assert_allclose(f.run(g.run(y_d, check=False)), y_d, atol=1e-9)


def test_kuhnen_thresholds_and_weights_closed_form():
    # w0 = 1, plays (r, w) = (1, 1), (2, 2): W = 1, 2, 4; r'_1 = 1*(1-0) + 1*(1-1) = 1,
    # r'_2 = 1*2 + 1*(2-1) + 2*0 = 3; w'_1 = -1/(1*2), w'_2 = -2/(2*4)
    m = PrandtlIshlinskiiModel(0, 10, [1.0, 2.0], [1.0, 2.0], linear_weight=1.0)
    r_inv, w_inv, w0_inv = m.inverse_parameters()
    np.testing.assert_allclose(r_inv, [1.0, 3.0])
    np.testing.assert_allclose(w_inv, [-0.5, -0.25])
    assert w0_inv == 1.0


@pytest.mark.parametrize("generalised", [False, True])
def test_compensator_round_trip_and_methods_agree(generalised):
    m = random_pi(5, generalised=generalised)
    u = random_input(6)
    y = m.copy().run(u)
    inv = PrandtlIshlinskiiInverse(m)
    assert inv.method_ == ("bisection" if generalised else "analytic")
    u_back = inv.run(y)
    np.testing.assert_allclose(u_back, u, atol=1e-8)
    assert inv.clipped_ == 0
    if not generalised:
        bis = PrandtlIshlinskiiInverse(m, method="bisection").run(y)
        np.testing.assert_allclose(bis, u_back, atol=1e-8)


def test_compensator_clips_to_limits_and_stays_consistent():
    m = random_pi(7)
    inv = PrandtlIshlinskiiInverse(m, u_limits=(-100.0, 100.0))
    lo, hi = m.output_range
    yd = np.array([lo, hi, 0.5 * (lo + hi), hi, lo])
    u, clipped = inv.run(yd, return_clipped=True)
    assert u.min() >= -100.0 and u.max() <= 100.0
    assert clipped[1] and clipped[3] and not clipped[2]
    assert inv.clipped_ == int(clipped.sum())
    # after clipping, a reachable target is still met exactly
    np.testing.assert_allclose(m.copy().run(u)[2], yd[2], atol=1e-9 * (hi - lo))
    with pytest.raises(StagectlInputError, match="must lie inside"):
        PrandtlIshlinskiiInverse(m, u_limits=(-200.0, 100.0))
    with pytest.raises(StagectlInputError, match="classical"):
        PrandtlIshlinskiiInverse(random_pi(1, generalised=True), method="analytic")


@pytest.mark.parametrize("knots", [0, 3])
def test_identification_recovers_the_generating_model(knots):
    span = 300.0
    r = np.linspace(0, 0.45, 6)[1:] * span
    rng = np.random.default_rng(8)
    kw = {}
    if knots:
        kw = dict(shape_knots=-150 + span * np.arange(1, 4) / 4, shape_up=[0.0, 0.2, 0.5],
                  shape_down=[0.3, 0.0, 0.1])
    true = PrandtlIshlinskiiModel(-150, 150, r, rng.uniform(0.1, 1, r.size),
                                  linear_weight=0.7, offset=2.0, **kw)
    t = np.linspace(0, 6, 6000)
    u = 150 * np.sin(2 * np.pi * t) * np.exp(-t / 4)
    u[0] = 0.0
    ident = PrandtlIshlinskiiIdentifier(6, u_range=(-150, 150), shape_knots=knots).fit(
        u, _run_from_start(true, u))
    np.testing.assert_allclose(ident.model_.weights, true.weights, rtol=1e-6, atol=1e-8)
    if not knots:
        assert ident.model_.linear_weight == pytest.approx(0.7, rel=1e-6)
    # (with ramps, w0 and a ramp pair share the linear part: compare outputs instead)
    u2 = random_input(4, 2000)
    np.testing.assert_allclose(_run_from_start(ident.model_, u2), _run_from_start(true, u2),
                               atol=1e-7)
    assert ident.residual_rms_ < 1e-8
    assert ident.holdout_["rms_error"] < 1e-6


def _run_from_start(model, u):
    m = model.copy()
    m.reset(u0=u[0])
    return m.run(u)


def test_file_round_trip_and_errors(tmp_path):
    m = random_pi(9, generalised=True)
    path = save_model(m, tmp_path / "pi.json", {"note": "x"})
    back = load_model(path)
    u = random_input(3, 500)
    np.testing.assert_array_equal(back.copy().run(u), m.copy().run(u))
    data = json.loads(path.read_text())
    data["weights"] = data["weights"][:-1]
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(ModelFileError, match="weights"):
        load_model(tmp_path / "bad.json")
    data["format"] = "stagectl-preisach"
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(ModelFileError, match="not a stagectl-prandtl-ishlinskii file"):
        load_model(tmp_path / "bad.json")


def test_bad_parameters_raise():
    with pytest.raises(StagectlInputError, match="non-decreasing"):
        PrandtlIshlinskiiModel(0, 1, [0.5, 0.2], [1, 1])
    with pytest.raises(StagectlInputError, match="monotone"):
        PrandtlIshlinskiiModel(0, 1, [0.5], [1], shape_knots=[0.5], shape_up=[-1.0])
    with pytest.raises(StagectlInputError, match="outside the model's range"):
        PrandtlIshlinskiiModel(0, 1, [0.5], [1]).run([2.0])
    with pytest.raises(StagectlInputError, match="n_operators"):
        PrandtlIshlinskiiIdentifier(1).fit(np.sin(np.arange(100.0)), np.arange(100.0))
