"""Right-circular hinge compliance formula sets against the Euler-Bernoulli beam
integrals (numerical quadrature), validity checks and the CasADi path."""

import warnings

import numpy as np
import pytest

from stagectl.errors import StagectlInputError
from stagectl.mechanics.hinges import (FORMULA_SETS, hinge_compliance, hinge_compliance_quad,
                                       hinge_factors, rotational_compliance_exact,
                                       rotational_compliance_yong, transverse_compliance_lobontiu)

E, W, R = 71.7e9, 10e-3, 2e-3           # AL7075-T6, Table 8.1
RATIOS = [0.05, 0.1, 0.2, 0.335, 0.5, 0.65]
# index of (component) in the end-frame matrix
COMP = {"C_x_Fx": (0, 0), "C_y_Fy": (1, 1), "C_y_Mz": (1, 2), "C_th_Mz": (2, 2)}


@pytest.fixture(scope="module")
def quad():
    return {q: hinge_compliance_quad(E, W, R, q * R) for q in RATIOS + [0.01]}


# (formula, t/r, component, relative tolerance against the quadrature)
# exact closed forms: Wu & Zhou 2002 (C_th, C_x), Lobontiu 2003 (C_y, thesis eq 3-18)
EXACT_ROWS = [("exact", q, c, 1e-7) for q in RATIOS for c in COMP]
# thesis set: eq 3-18 and eq 3-20 are exact for the beam; eq 3-21 (Yong et al. 2008) is
# an FEA fit, checked separately below
THESIS_ROWS = [("yong2008", q, c, 1e-7) for q in RATIOS for c in ("C_x_Fx", "C_y_Fy")]
# Paros & Weisbord thin-hinge forms: accurate for small t/r, degrading as t/r grows
# (tolerances = the approximation error of the leading-order expansion, checked here)
PW_ROWS = [("paros_weisbord", 0.01, "C_x_Fx", 0.005), ("paros_weisbord", 0.01, "C_y_Fy", 0.002),
           ("paros_weisbord", 0.01, "C_th_Mz", 0.002),
           ("paros_weisbord", 0.05, "C_x_Fx", 0.025), ("paros_weisbord", 0.05, "C_y_Fy", 0.01),
           ("paros_weisbord", 0.05, "C_th_Mz", 0.01),
           ("paros_weisbord", 0.2, "C_x_Fx", 0.11), ("paros_weisbord", 0.2, "C_y_Fy", 0.045),
           ("paros_weisbord", 0.2, "C_th_Mz", 0.03),
           ("paros_weisbord", 0.65, "C_x_Fx", 0.40), ("paros_weisbord", 0.65, "C_y_Fy", 0.20),
           ("paros_weisbord", 0.65, "C_th_Mz", 0.10)]


@pytest.mark.parametrize("formula,ratio,comp,tol", EXACT_ROWS + THESIS_ROWS + PW_ROWS)
def test_formula_vs_quadrature(quad, formula, ratio, comp, tol):
    C = hinge_compliance(E, W, R, ratio * R, formula=formula, on_range="ignore")
    ref = quad[ratio][COMP[comp]]
    assert C[COMP[comp]] == pytest.approx(ref, rel=tol, abs=0)


def test_paros_weisbord_converges_as_hinge_thins(quad):
    errs = [abs(hinge_compliance(E, W, R, q * R, formula="paros_weisbord", on_range="ignore")[2, 2]
                / quad[q][2, 2] - 1) for q in (0.01, 0.05, 0.2, 0.65)]
    assert errs == sorted(errs) and errs[0] < 0.002


def test_empirical_rotational_compliance_vs_beam(quad):
    # Yong et al. 2008 fit FEA: close to Euler-Bernoulli for thin hinges, more compliant
    # for thick ones; DESIGN.md: the exact value is about 11 % stiffer at t/r = 0.335
    ratio = [rotational_compliance_yong(E, W, R, q * R) / quad[q][2, 2] for q in RATIOS]
    assert abs(ratio[0] - 1) < 0.01 and abs(ratio[1] - 1) < 0.02
    assert np.all(np.diff(ratio[1:]) > 0)
    assert ratio[RATIOS.index(0.335)] == pytest.approx(1.12, abs=0.01)


# thesis section 3.2 values at the prototype (predicted: the formulas evaluated at the
# prototype dimensions, nothing calibrated)
@pytest.mark.parametrize("func,ref,tol", [
    (rotational_compliance_yong, 0.0813, 0.001),       # rad/(N m), eq 3-21
    (rotational_compliance_exact, 0.0726, 0.001),      # Wu & Zhou
    (transverse_compliance_lobontiu, 3.14e-7, 0.003),  # m/N, eq 3-18
])
def test_prototype_values(func, ref, tol):
    assert float(func(E, W, R, 0.67e-3)) == pytest.approx(ref, rel=tol)


@pytest.mark.parametrize("formula", ["exact", "paros_weisbord"])
@pytest.mark.parametrize("ratio", RATIOS)
def test_positive_definite_and_symmetric(formula, ratio):
    C = hinge_compliance(E, W, R, ratio * R, formula=formula)
    assert np.allclose(C, C.T, rtol=0, atol=0)
    assert np.all(np.linalg.eigvalsh(C) > 0)


def test_thesis_set_is_indefinite_at_the_prototype():
    # documented property: Lobontiu's C_y,Fy (exact) < r^2 C_th (empirical, 12 % larger)
    f = hinge_factors(E, W, R, 0.67e-3, formula="yong2008")
    assert f.C_y_Fy < R ** 2 * f.C_th_Mz
    assert np.linalg.eigvalsh(f.matrix()).min() < 0


@pytest.mark.parametrize("r,t,w,match", [
    (0.0, 0.67e-3, W, "notch radius r"),
    (-2e-3, 0.67e-3, W, "notch radius r"),
    (R, 0.0, W, "hinge thickness t"),
    (R, -1e-3, W, "hinge thickness t"),
    (R, 0.67e-3, 0.0, "hinge width w"),
    (R, float("nan"), W, "hinge thickness t"),
    (R, 4.5e-3, W, "exceeds 2r"),
    (R, 0.05e-3, W, r"t/r = 0.025 is outside the validity range 0.05 <= t/r <= 0.65"),
    (R, 1.6e-3, W, r"t/r = 0.8 is outside"),
])
def test_bad_dimensions_name_the_quantity(r, t, w, match):
    with pytest.raises(StagectlInputError, match=match):
        hinge_compliance(E, w, r, t)


def test_range_warning_and_unknown_formula():
    with pytest.warns(UserWarning, match="outside the validity range"):
        hinge_compliance(E, W, R, 1.6e-3, on_range="warn")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        hinge_compliance(E, W, R, 1.6e-3, formula="exact")      # no range limit
    with pytest.raises(StagectlInputError, match="not one of"):
        hinge_compliance(E, W, R, 0.67e-3, formula="lobontiu")


@pytest.mark.parametrize("formula", FORMULA_SETS)
def test_casadi_symbols_give_the_same_numbers(formula):
    ca = pytest.importorskip("casadi")
    x = ca.SX.sym("x", 2)
    C = hinge_compliance(E, W, x[0], x[1], formula=formula)
    f = ca.Function("c", [x], [C])
    for r, t in ((2e-3, 0.67e-3), (4e-3, 0.5e-3)):
        assert np.allclose(np.asarray(f([r, t])), hinge_compliance(E, W, r, t, formula=formula),
                           rtol=1e-12, atol=0)


def test_earlier_formula_name_still_gives_the_same_matrix():
    # "thesis" was the earlier name of the Huang (2011) set, eqs 3-18..3-21
    with pytest.warns(DeprecationWarning, match="now called 'yong2008'"):
        old = hinge_compliance(E, W, R, 0.67e-3, formula="thesis")
    assert np.array_equal(old, hinge_compliance(E, W, R, 0.67e-3, formula="yong2008"))
    assert not np.array_equal(old, hinge_compliance(E, W, R, 0.67e-3, formula="exact"))
