"""Minimum-time moves (CasADi) against closed-form limits."""

import math

import numpy as np
import pytest

from stagectl.errors import StagectlInputError
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.time_optimal import minimum_time_move, vcm_minimum_time_move


@pytest.mark.parametrize("tau", [0.01, 0.02])
def test_approaches_bang_bang_of_double_integrator(tau):
    # M = KF = Rm = 1, no EMF/viscosity: force limit 1 N, a = 1 m/s^2, T -> 2 sqrt(d/a) = 2 s
    # as the electrical time constant tau = Lm/Rm -> 0; the current lag adds about 2 tau
    r = minimum_time_move(M=1.0, KF=1.0, KB=0.0, Rm=1.0, Lm=tau, mu=0.0, U_max=1.0,
                          distance=1.0, n_intervals=200)
    assert 2.0 < r.duration < 2.0 + 3 * tau
    assert np.max(np.abs(r.U)) == pytest.approx(1.0, rel=1e-6)      # bang-bang at the limit
    assert r.x[-1] == pytest.approx(1.0, abs=1e-9) and abs(r.v[-1]) < 1e-9


def test_vcm_limit_shrinks_with_voltage():
    p, _ = load_vcm()
    t24 = vcm_minimum_time_move(p, "x", U_max=24.0).duration
    t48 = vcm_minimum_time_move(p, "x", U_max=48.0).duration
    # back-EMF and viscosity make it slower than the pure force-limited move,
    # 2 sqrt(d M Rm / (KF U)), but doubling U helps by at most sqrt(2)... and at least
    M = p.Mr + p.M3
    for U, t in ((24.0, t24), (48.0, t48)):
        assert t > 2 * math.sqrt(2e-3 * M * p.Rm / (p.KF * U))
    assert t48 < t24 < math.sqrt(2) * t48 * 1.1


def test_cannot_move_against_friction():
    with pytest.raises(StagectlInputError, match="stall force"):
        minimum_time_move(M=1.0, KF=1.0, KB=0.0, Rm=1.0, Lm=0.01, mu=0.0, U_max=1.0,
                          distance=1.0, Fc=2.0)
