"""The one Stribeck law (Wang et al. 2014, eq 5): ``stribeck_force`` on numpy arrays and
CasADi symbols against the compiled ``stribeck_magnitude`` and the plant's friction
element, and its switching functions (sign, linear zone, tanh surrogate)."""

import casadi as ca
import numpy as np
import pytest

from stagectl.nonlinear.friction import StribeckFriction, stribeck_force, stribeck_magnitude
from stagectl.stages.vcm_xy.params import load_vcm

P, _ = load_vcm()
V = np.linspace(-0.03, 0.03, 601)


def _casadi(v, *args, **kw):
    x = ca.SX.sym("v")
    f = ca.Function("f", [x], [stribeck_force(x, *args, **kw)])
    return np.array([float(f(w)) for w in v])


def test_law_against_the_plant_element_and_the_compiled_magnitude():
    # eq 5 with the model file's Fc, Fst, vs: the friction element opposes the motion
    fr = StribeckFriction("v", "F", Fc=P.Fc, Fst=P.Fst, vs=P.vs)
    np.testing.assert_allclose(stribeck_force(V, P.Fc, P.Fst, P.vs), -fr.force(V), rtol=1e-14)
    # the scalar compiled form (the one the simulator and the cascade kernel compile in)
    for v in (-0.02, -1e-3, 1e-4, 4e-3, 0.02):
        assert float(stribeck_force(v, P.Fc, P.Fst, P.vs)) == pytest.approx(
            np.sign(v) * stribeck_magnitude(abs(v), P.Fc, P.Fst, P.vs), rel=1e-14)
    # at v = vs the magnitude is Fc + (Fst - Fc)/e; viscous term added on top
    assert float(stribeck_force(P.vs, P.Fc, P.Fst, P.vs, mu=2.0)) == pytest.approx(
        P.Fc + (P.Fst - P.Fc) / np.e + 2.0 * P.vs, rel=1e-14)


@pytest.mark.parametrize("kw", [{}, {"v_lin": 4e-4}, {"smooth": 1e-4}, {"mu": 3.0}])
def test_casadi_branch_equals_the_numpy_branch(kw):
    num = stribeck_force(V, P.Fc, P.Fst, P.vs, **kw)
    np.testing.assert_allclose(_casadi(V, P.Fc, P.Fst, P.vs, **kw), num, rtol=1e-13, atol=1e-13)


def test_switching_functions():
    # linear zone: half the Coulomb+static level at v_lin / 2; tanh: tanh(1) at v = smooth
    v_lin, eps = 4e-4, 1e-4
    assert float(stribeck_force(v_lin / 2, 1.0, 1.0, P.vs, v_lin=v_lin)) == pytest.approx(0.5)
    assert float(stribeck_force(eps, 2.0, 2.0, P.vs, smooth=eps)) == pytest.approx(2 * np.tanh(1.0))
    assert float(stribeck_force(0.0, P.Fc, P.Fst, P.vs)) == 0.0
    # vs <= 0 is the limit vs -> 0: the Coulomb level at every speed
    np.testing.assert_array_equal(stribeck_force(V, P.Fc, P.Fst, 0.0), P.Fc * np.sign(V))
    # the smooth surrogate differs from the switched law only near rest
    d = np.abs(stribeck_force(V, P.Fc, P.Fst, P.vs, smooth=eps) - stribeck_force(V, P.Fc, P.Fst, P.vs))
    assert d[np.abs(V) > 20 * eps].max() < 1e-12 and d.max() > 0.1 * P.Fc
