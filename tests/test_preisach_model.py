"""Staircase/Everett Preisach operator (Huang 2011, eq 7-5 to 7-8) against its defining
properties and against the brute-force relay grid (tests/relay_grid.py)."""

import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from relay_grid import RelayGrid  # noqa: E402

from stagectl.errors import StagectlInputError  # noqa: E402
from stagectl.nonlinear.preisach import (HysteresisClipWarning, PreisachModel,  # noqa: E402
                                         density_to_everett, everett_to_density)


def random_model(n=12, seed=0, u_min=0.0, u_max=75.0, offset=0.3):
    rng = np.random.default_rng(seed)
    return PreisachModel(u_min, u_max, density_to_everett(np.tril(rng.random((n, n)))), offset)


# (gamma [output/V^2], u_min, u_max, n_cells): constant density -> Y = gamma (a - b)^2 / 2,
# the closed form of the Everett integral over the triangle (eq 7-4 with constant weight).
@pytest.mark.parametrize("gamma,u_min,u_max,n", [
    (1.0, 0.0, 1.0, 10), (2.5e-9, 0.0, 75.0, 15), (0.3, -150.0, 150.0, 24)])
def test_constant_density_everett_closed_form(gamma, u_min, u_max, n):
    m = PreisachModel.from_density(lambda a, b: gamma + 0.0 * a, u_min, u_max, n, subdivisions=6)
    lv = m.levels
    i, j = np.tril_indices(n + 1)
    exact = gamma * (lv[i] - lv[j]) ** 2 / 2
    np.testing.assert_allclose(m.everett[i, j], exact, rtol=1e-12, atol=1e-15 * exact.max())
    # between nodes the bilinear/linear interpolation (eq 7-8) is within gamma h^2 / 2
    rng = np.random.default_rng(1)
    a = rng.uniform(u_min, u_max, 200)
    b = u_min + (a - u_min) * rng.random(200)
    err = np.abs(m.everett_at(a, b) - gamma * (a - b) ** 2 / 2)
    assert err.max() <= gamma * m.h ** 2 / 2
    # the output on the ascending branch from negative saturation is Y(u, u_min)
    u = np.linspace(u_min, u_max, n + 1)
    np.testing.assert_allclose(m.run(u), gamma * (u - u_min) ** 2 / 2, rtol=1e-12,
                               atol=1e-15 * exact.max())


def test_density_everett_round_trip():
    w = np.tril(np.random.default_rng(3).random((9, 9)))
    np.testing.assert_allclose(everett_to_density(density_to_everett(w)), w, atol=1e-13)


# (history, expected memory): dominant extrema with wiping-out
@pytest.mark.parametrize("history,memory", [
    ([60, 20, 50, 30, 55], [0, 60, 20, 55]),          # 55 > 50 wipes (50, 30)
    ([60, 20, 50, 30, 10], [0, 60, 10]),               # 10 < 20 wipes (20, 50, 30)
    ([60, 20, 50, 30, 70], [0, 70]),                   # a new maximum wipes everything
    ([60, 20, 50, 30, 0], [0]),                        # back to negative saturation
    ([60, 20, 50, 30, 40], [0, 60, 20, 50, 30, 40]),  # inner move: nothing wiped
])
def test_wiping_out_memory_and_output(history, memory):
    m = random_model()
    m.run(np.array(history, dtype=float))
    np.testing.assert_allclose(m.memory, memory)
    # the output depends on the memory only: the reduced history gives the same output
    ref = random_model()
    ref.run(np.array(memory[1:] or [0.0], dtype=float))
    assert m.output == pytest.approx(ref.output, abs=1e-12)


def test_minor_loops_are_congruent():
    """Minor loops between the same two reversal values have the same shape whatever
    history led to the lower one (Mayergoyz congruency; the loop wipes out nothing)."""
    u_loop = np.r_[np.linspace(20, 50, 40), np.linspace(50, 20, 40)]
    shapes = []
    for history in ([70, 20], [60, 10, 55, 20], [55, 5, 52, 15, 51, 20]):
        m = random_model(seed=5)
        m.run(np.array(history, dtype=float))
        y = m.run(u_loop)
        shapes.append(y - y[0])
    for s in shapes[1:]:
        np.testing.assert_allclose(s, shapes[0], atol=1e-12)
    # ...but the histories do move the loops (the test could fail)
    starts = []
    for history in ([70, 20], [60, 10, 55, 20]):
        m = random_model(seed=5)
        starts.append(m.run(np.array(history, dtype=float))[-1])
    assert abs(starts[0] - starts[1]) > 1e-3


def test_closed_minor_loop_returns_to_its_start():
    m = random_model(seed=7)
    y = m.run(np.array([65.0, 25.0, 50.0, 35.0, 50.0, 25.0]))
    # return-point memory: back at 25 V the output is the one of the first 25 V
    assert y[-1] == pytest.approx(y[1], abs=1e-12)
    assert y[4] == pytest.approx(y[2], abs=1e-12)


def test_rate_independence():
    m1, m2 = random_model(seed=9), random_model(seed=9)
    k = np.arange(0, 401)
    u_slow = 37.5 + 30 * np.sin(2 * np.pi * k / 400) * np.exp(-k / 400)
    kk = np.arange(0, 4001) / 10
    u_fast = 37.5 + 30 * np.sin(2 * np.pi * kk / 400) * np.exp(-kk / 400)
    y1 = m1.run(u_slow)
    y2 = m2.run(u_fast)
    # same path sampled 10x finer: identical outputs at the common samples (the turning
    # points of the coarse path are samples of the fine one)
    np.testing.assert_allclose(y2[::10], y1, atol=1e-12)


@pytest.mark.parametrize("seed,n", [(0, 5), (1, 12), (2, 30)])
def test_staircase_equals_relay_grid_at_node_inputs(seed, n):
    m = random_model(n=n, seed=seed)
    rng = np.random.default_rng(100 + seed)
    u = m.u_min + m.h * rng.integers(0, n + 1, 3000)
    for sub in (1, 3):
        m.reset()
        grid = RelayGrid(m, subdivisions=sub)
        np.testing.assert_allclose(m.run(u), grid.run(u), atol=1e-11)


def test_relay_grid_converges_to_staircase_between_nodes():
    m = random_model(n=8, seed=4)
    u = np.random.default_rng(8).uniform(0, 75, 2000)
    errs = []
    for sub in (2, 8, 32):
        m.reset()
        errs.append(np.abs(m.run(u) - RelayGrid(m, sub).run(u)).max())
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.05 * np.ptp(m.output_range)


def test_long_memory_grows_beyond_initial_capacity():
    n = 200
    m = random_model(n=n, seed=11)
    k = np.arange(n // 2)
    u = m.u_min + m.h * np.ravel(np.column_stack([n - k, k]))   # 200, 0, 199, 1, ...
    u = np.r_[u, m.u_min + m.h * (n // 2)]
    y = m.run(u)
    assert m.memory.size > 64
    np.testing.assert_allclose(y, RelayGrid(m).run(u), atol=1e-9)


def test_copy_keeps_memory_independent():
    m = random_model()
    m.run(np.array([60.0, 20.0]))
    c = m.copy()
    c.run(np.array([70.0]))
    np.testing.assert_allclose(m.memory, [0, 60, 20])
    np.testing.assert_allclose(c.memory, [0, 70])


def test_bad_inputs_raise_or_clip_explicitly():
    m = random_model()
    with pytest.raises(StagectlInputError, match="NaN"):
        m.run(np.array([10.0, np.nan]))
    with pytest.raises(StagectlInputError, match="outside the model's range"):
        m.run(np.array([10.0, 80.0]))
    with pytest.warns(HysteresisClipWarning, match="1 input samples"):
        y = m.run(np.array([10.0, 80.0]), clip=True)
    assert m.clipped_ == 1
    assert y[1] == pytest.approx(m.output_range[1])
    with pytest.raises(StagectlInputError, match="diagonal"):
        PreisachModel(0, 1, np.eye(3))
    with pytest.raises(StagectlInputError, match="range"):
        PreisachModel(1, 0, np.zeros((3, 3)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m.run(np.array([75.0 + 1e-12]))    # within the 1e-9 tolerance: no clipping report


def _random_history(rng, n, lo=0.0, hi=75.0):
    return rng.uniform(lo, hi, n)


@pytest.mark.parametrize("seed", range(6))
def test_wiping_out_on_random_histories(seed):
    """Mayergoyz's wiping-out property: rising back to a maximum A erases every extremum
    that a history confined to (B, A) after A left; the state equals that right after A
    (I. D. Mayergoyz, "Mathematical models of hysteresis", IEEE Trans. Magn. 22(5), 1986)."""
    rng = np.random.default_rng(seed)
    m = random_model(n=10, seed=seed)
    h1 = _random_history(rng, 30)
    a = rng.uniform(h1[-1], 75.0)                    # a rise to a maximum a
    h3 = _random_history(rng, 50)
    m1 = m.copy()
    m1.reset()
    m1.run(np.r_[h1, a])
    # b above the minimum the rise to a started from, so b itself wipes nothing older
    b = rng.uniform(m1.memory[-2], a)
    h2 = rng.uniform(b, a, 40)                       # confined to (b, a)
    m2 = m.copy()
    m2.reset()
    m2.run(np.r_[h1, a, b, h2, a])
    np.testing.assert_array_equal(m2.memory, m1.memory)
    np.testing.assert_allclose(m2.run(h3), m1.run(h3), rtol=0, atol=1e-12 * m.everett.max())


@pytest.mark.parametrize("seed", range(6))
def test_congruency_on_random_histories(seed):
    """Congruency: minor loops between the same two consecutive extrema u1 < u2, after
    different histories, have the same shape y(u) - y(u1) (Mayergoyz 1986)."""
    rng = np.random.default_rng(100 + seed)
    m = random_model(n=10, seed=seed)
    u1, u2 = np.sort(rng.uniform(10.0, 60.0, 2))
    loop = np.r_[np.linspace(u1, u2, 40), np.linspace(u2, u1, 40)[1:]]
    shapes = []
    for _ in range(3):
        top = rng.uniform(u2 + 1.0, 75.0)            # a maximum above the loop stays in memory
        hist = np.r_[_random_history(rng, 25), top, u1]
        mm = m.copy()
        mm.reset()
        y0 = mm.run(hist)[-1]
        shapes.append(mm.run(loop) - y0)
    for s in shapes[1:]:
        np.testing.assert_allclose(s, shapes[0], rtol=0, atol=1e-12 * m.everett.max())
    # and the loop closes (return-point memory)
    assert abs(shapes[0][-1]) < 1e-12 * m.everett.max()


@pytest.mark.parametrize("frac", [0.3, 0.7])
def test_output_continuous_at_a_reversal_inside_a_cell(frac):
    # Y(a, a) = 0 (thesis eq 7-8): a reversal by a vanishing amount leaves the output where
    # it was, also inside a diagonal (triangular) cell of the Everett mesh, and a small
    # minor loop within one cell has an output change of the order of its size
    m = random_model()
    h = m.h
    a = m.u_min + (5 + frac) * h
    m.reset()
    y_a = m.run(np.array([a]))[-1]
    for delta in (1e-9 * h, 1e-6 * h):
        m2 = m.copy()
        y_b = m2.run(np.array([a - delta]))[-1]
        # the change must be of the order of delta / h times the Everett values
        assert abs(y_b - y_a) <= 10 * (delta / h) * np.abs(m.everett).max()
