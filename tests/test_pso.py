"""Generic PSO on known test functions, reproducibility, infeasibility reporting, and
the flexure design problem (thesis section 5.2) against CasADi/IPOPT."""

import dataclasses

import numpy as np
import pytest

from stagectl.errors import StagectlInputError
from stagectl.stages.flexure_xy.design import (design_function, evaluate_design, frequency_map,
                                       optimize_ipopt, optimize_pso)
from stagectl.mechanics.pso import ParticleSwarm
from stagectl.stages.flexure_xy.params import load_flexure


def sphere(x):
    return float(np.sum((np.asarray(x) - 1.0) ** 2))


def rosenbrock(x):
    return float(100.0 * (x[1] - x[0] ** 2) ** 2 + (1 - x[0]) ** 2)


def himmelblau_shifted(x):
    # single minimum in [0, 5]^2 at (3, 2)
    return float((x[0] ** 2 + x[1] - 11) ** 2 + (x[0] + x[1] ** 2 - 7) ** 2)


# (name, function, bounds, known optimum, tolerance on x)
CASES = [
    ("sphere", sphere, [(-5, 5)] * 3, [1.0, 1.0, 1.0], 1e-4),
    ("rosenbrock", rosenbrock, [(-2, 2), (-1, 3)], [1.0, 1.0], 2e-3),
    ("himmelblau", himmelblau_shifted, [(0, 5), (0, 5)], [3.0, 2.0], 1e-4),
]


@pytest.mark.parametrize("name,fun,bounds,xopt,tol", CASES, ids=[c[0] for c in CASES])
def test_pso_finds_known_optimum(name, fun, bounds, xopt, tol):
    pso = ParticleSwarm(max_iterations=2000, inertia_epochs=1000, stall_epochs=250,
                        tolerance=1e-12)
    res = pso.minimize(fun, bounds, rng=np.random.default_rng(7))
    assert np.allclose(res.x_, xopt, atol=tol), (name, res.x_)
    assert res.feasible_
    assert np.all(np.diff(res.history_) <= 0)       # global best never gets worse


def test_constrained_optimum_on_the_boundary():
    # min x^2 + y^2 s.t. x + y >= 1 -> (0.5, 0.5)
    pso = ParticleSwarm(max_iterations=1500, inertia_epochs=800)
    res = pso.minimize(lambda x: float(x @ x), [(-2, 2), (-2, 2)],
                       constraints=lambda x: [1.0 - x[0] - x[1]], rng=np.random.default_rng(3))
    assert np.allclose(res.x_, [0.5, 0.5], atol=2e-3)
    assert res.feasible_ and res.constraints_[0] <= 1e-4


def test_seeded_runs_are_reproducible():
    def run(seed):
        return ParticleSwarm(max_iterations=200).minimize(
            rosenbrock, [(-2, 2), (-1, 3)], rng=np.random.default_rng(seed))
    a, b, c = run(11), run(11), run(12)
    assert np.array_equal(a.x_, b.x_) and np.array_equal(a.history_, b.history_)
    assert not np.array_equal(a.history_, c.history_)


def test_batch_and_single_evaluation_agree():
    f_batch = lambda X: np.sum((X - 1.0) ** 2, axis=1)        # noqa: E731
    a = ParticleSwarm(max_iterations=100).minimize(sphere, [(-5, 5)] * 2,
                                                  rng=np.random.default_rng(2))
    b = ParticleSwarm(max_iterations=100).minimize(f_batch, [(-5, 5)] * 2,
                                                  rng=np.random.default_rng(2), batch=True)
    assert np.allclose(a.x_, b.x_, rtol=1e-12, atol=1e-12)


def test_infeasible_problem_is_reported():
    res = ParticleSwarm(max_iterations=200).minimize(
        sphere, [(-5, 5)], constraints=lambda x: [2.0 - x[0], x[0] - 1.0],
        rng=np.random.default_rng(0))
    assert not res.feasible_
    assert np.max(res.constraints_) > 0.1


@pytest.mark.parametrize("bounds,kwargs,exc,match", [
    ([(1, 0)], {}, StagectlInputError, "low < high"),
    ([(0, np.inf)], {}, StagectlInputError, "finite"),
    ([], {}, StagectlInputError, "bounds"),
    ([(0, 1)], {"particles": 1}, StagectlInputError, "particles"),
])
def test_bad_settings(bounds, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        ParticleSwarm(**kwargs).minimize(sphere, bounds, rng=np.random.default_rng(0))


def test_rng_must_be_a_generator():
    with pytest.raises(TypeError, match="numpy.random.Generator"):
        ParticleSwarm().minimize(sphere, [(0, 1)], rng=np.random.RandomState(0))


@pytest.fixture(scope="module")
def params():
    return load_flexure()[0]


def test_casadi_design_model_equals_numpy(params):
    F = design_function(params)
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = np.array([rng.uniform(2e-3, 6e-3), rng.uniform(0.3e-3, 1.5e-3),
                      rng.uniform(5e-3, 30e-3), rng.uniform(5e-3, 30e-3)])
        f, g, k = F(x)
        f_np, k_np, cons = evaluate_design(params, x)
        assert float(f) == pytest.approx(f_np, rel=1e-10)
        assert float(k) == pytest.approx(k_np, rel=1e-10)
        assert np.allclose(np.asarray(g).ravel(), list(cons.values()), rtol=1e-9, atol=1e-12)


def test_design_pso_matches_ipopt_and_thesis(params):
    pso = optimize_pso(params, rng=np.random.default_rng(20141))
    ipopt = optimize_ipopt(params)                     # from the centre of the box
    assert pso.feasible and ipopt.feasible
    assert np.allclose(pso.x, ipopt.x, rtol=1e-3)
    assert abs(pso.frequency_hz - ipopt.frequency_hz) < 0.05
    # thesis section 5.2: r = 2, t = 0.678, l1 = l2 = 5 mm, 730.27 Hz; stiffness limit active
    assert np.allclose(pso.x * 1e3, [2.0, 0.678, 5.0, 5.0], rtol=0.02)
    assert pso.frequency_hz == pytest.approx(730.27, rel=0.03)
    assert pso.active == ["input_stiffness"]
    assert pso.input_stiffness == pytest.approx(0.1 * params.pzt.stiffness, rel=1e-4)


def test_design_reports_infeasible(params):
    q = dataclasses.replace(params, design=dataclasses.replace(params.design, stiffness_ratio=1e-4))
    res = optimize_pso(q, rng=np.random.default_rng(1), max_iterations=200)
    assert not res.feasible
    assert "INFEASIBLE" in res.message and "input_stiffness" in res.message
    res = optimize_ipopt(q)
    assert not res.feasible and "INFEASIBLE" in res.message


def test_frequency_map_trends(params):
    # Fig 5.2: f rises with t, falls with r and with l1, l2
    a, b, f = frequency_map(params, "r-t", 6)
    assert np.all(np.diff(f, axis=0) > 0) and np.all(np.diff(f, axis=1) < 0)
    a, b, f = frequency_map(params, "l1-l2", 6)
    assert np.all(np.diff(f, axis=0) < 0) and np.all(np.diff(f, axis=1) < 0)
    with pytest.raises(StagectlInputError, match="pair"):
        frequency_map(params, "r-l1")
