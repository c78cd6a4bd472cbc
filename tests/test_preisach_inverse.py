"""Inverse Preisach compensator: bisection on the current branch and the thesis's table
search (Huang 2011, Fig 7.12)."""

import numpy as np
import pytest

from stagectl.errors import StagectlInputError
from stagectl.nonlinear.preisach import (PreisachInverse, PreisachModel, density_to_everett,
                                         table_search_inverse)


def smooth_model(n=20):
    return PreisachModel.from_density(lambda a, b: 1e-9 * (1 + 0.02 * (a - b)), 0, 75, n)


def random_model(n=15, seed=0):
    w = np.tril(np.random.default_rng(seed).random((n, n))) * 1e-8
    return PreisachModel(0.0, 75.0, density_to_everett(w), 1e-7)


@pytest.mark.parametrize("make", [smooth_model, random_model])
def test_round_trip_random_targets(make):
    m = make()
    lo, hi = m.output_range
    rng = np.random.default_rng(5)
    yd = lo + (hi - lo) * (0.5 + 0.45 * np.sin(np.cumsum(rng.normal(size=5000)) / 20))
    inv = PreisachInverse(m)
    u, clipped = inv.run(yd, return_clipped=True)
    assert not clipped.any()
    fwd = m.copy()
    fwd.reset()
    # P(P^-1(y)) = y: bisection to 1e-9 of the input range, far inside the mesh resolution
    np.testing.assert_allclose(fwd.run(u), yd, atol=1e-6 * (hi - lo))
    # the compensator's memory followed its own voltages
    np.testing.assert_allclose(inv.model.memory, fwd.memory)


def test_unreachable_targets_are_clipped_and_counted():
    m = smooth_model()
    lo, hi = m.output_range
    inv = PreisachInverse(m, u_limits=(0.0, 71.7))
    top = inv.reachable[1]
    assert top < hi
    u, clipped = inv.run(np.array([0.5 * hi, 1.2 * hi, 0.5 * hi, -0.1 * hi]), return_clipped=True)
    assert clipped.tolist() == [False, True, False, True]
    assert u[1] == pytest.approx(71.7) and u[3] == pytest.approx(0.0, abs=0)   # the limits exactly
    assert inv.clipped_ == 2


def test_reachable_range_is_the_forward_model_at_the_limits_and_not_clipped():
    # reachable = (output at u_lo, output at u_hi) from the present memory, as the
    # forward model gives them (an independent path: the model's run, not the inverse's
    # trial); a target exactly at either end is met by the limit itself, not clipped
    m = smooth_model()
    lims = (5.0, 71.7)
    inv = PreisachInverse(m, u_limits=lims)
    inv.run(np.array([0.6, 0.3, 0.5]) * m.output_range[1])         # some history
    for end in (0, 1, 1, 0):
        fwd = [inv.model.copy().step(x) for x in lims]
        assert inv.reachable == pytest.approx(tuple(fwd), rel=1e-12, abs=0)
        u, clipped = inv.run(np.array([fwd[end]]), return_clipped=True)
        assert u[0] == pytest.approx(lims[end], rel=1e-7) and not clipped[0]
    assert inv.clipped_ == 0


def test_inverse_rejects_nan_and_bad_limits():
    m = smooth_model()
    with pytest.raises(StagectlInputError, match="NaN"):
        PreisachInverse(m).run(np.array([1e-6, np.nan]))
    with pytest.raises(StagectlInputError, match="inside the model range"):
        PreisachInverse(m, u_limits=(0.0, 80.0))


def _table_walk(yd, u_r, y_r):
    # the thesis's table search (Fig 7.12) written out again: from m = k, step to the
    # neighbour (m + 1 first) while it is strictly nearer to y_d(k)
    out = np.empty(len(yd))
    for k in range(len(yd)):
        m = k
        while True:
            best = abs(yd[k] - y_r[m])
            if m + 1 < len(yd) and abs(yd[k] - y_r[m + 1]) < best:
                m += 1
            elif m >= 1 and abs(yd[k] - y_r[m - 1]) < best:
                m -= 1
            else:
                break
        out[k] = u_r[m]
    return out


def test_table_search_is_the_thesis_walk():
    m = random_model()
    lo, hi = m.output_range
    rng = np.random.default_rng(2)
    yd = lo + (hi - lo) * np.clip(0.5 + 0.3 * np.sin(np.linspace(0, 9, 400))
                                  + 0.05 * rng.standard_normal(400), 0, 1)
    gain = (hi - lo) / 75.0
    u_r = np.clip(yd / gain, 0.0, 75.0)
    fwd = m.copy()
    fwd.reset()
    y_r = fwd.run(u_r)
    np.testing.assert_array_equal(table_search_inverse(m, yd, nominal_gain=gain),
                                  _table_walk(yd, u_r, y_r))


def test_table_search_walks_back_to_the_first_entry():
    # a slow rising ramp with the nominal gain a fifth of the model's: every table output
    # overshoots its target, so the walk steps back, down to entry 0 for the first targets
    # (the thesis walk, Fig 7.12, may end on any entry, the first included)
    m = random_model()
    lo, hi = m.output_range
    yd = lo + (hi - lo) * np.linspace(0.0, 0.2, 200)
    gain = 0.2 * (hi - lo) / 75.0
    u_r = np.clip(yd / gain, 0.0, 75.0)
    fwd = m.copy()
    fwd.reset()
    y_r = fwd.run(u_r)
    out = table_search_inverse(m, yd, nominal_gain=gain)
    walk = _table_walk(yd, u_r, y_r)
    np.testing.assert_array_equal(out, walk)
    assert np.count_nonzero(walk[1:] == u_r[0]) >= 1


def test_table_search_agrees_with_bisection_on_a_slow_sinusoid():
    """Two independent inverses of one PZT-like model (the smooth density of
    models/pzt_stage.toml): the thesis's table search is limited by its table (the
    nominal linear voltages of Fig 7.12(b)); the bisection is exact."""
    from stagectl.stages.pzt_xy.feedforward import nominal_gain
    from stagectl.stages.pzt_xy.params import load_pzt
    from stagectl.stages.pzt_xy.plants import smooth_preisach_model

    m = smooth_preisach_model(load_pzt()[0].hysteresis, n_cells=30)
    lo, hi = m.output_range
    t = np.arange(0, 25, 0.002)
    yd = lo + (hi - lo) * (0.45 - 0.35 * np.cos(2 * np.pi * 0.04 * t))
    u_tab = table_search_inverse(m, yd, nominal_gain=nominal_gain(m, 75.0))
    u_bis = PreisachInverse(m).run(yd)
    fwd = m.copy()
    e_tab = np.abs(fwd.run(u_tab) - yd) / (hi - lo)
    fwd.reset()
    e_bis = np.abs(fwd.run(u_bis) - yd) / (hi - lo)
    assert e_bis.max() < 1e-6
    # the table search removes the hysteresis error of the nominal voltages except near
    # the peaks, where the desired output lies beyond the table (the nominal voltage at
    # the peak is too low): a limit of the thesis's algorithm that the bisection lacks
    fwd.reset()
    e_lin = np.abs(fwd.run(yd / nominal_gain(m, 75.0)) - yd) / (hi - lo)
    assert e_tab.max() < e_lin.max()
    assert np.median(e_tab) < 0.01 * np.median(e_lin)
    assert np.mean(e_tab < 1e-3) > 0.7
