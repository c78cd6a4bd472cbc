"""In-plane compliance of a right-circular flexure hinge (Huang 2011, section 3.2).

A right-circular hinge is a plate of width ``w`` (out of plane) with two circular
notches of radius ``r`` leaving a minimum thickness ``t``; it is ``2r`` long.  Its
in-plane compliance relates the force and moment at its loaded end to the end's
deflection, in the *end frame*: origin at the loaded end, ``x`` along the hinge from
the fixed to the loaded end (thesis eq 3-17, Fig 3.4)::

    [dx, dy, theta_z]^T = [[C_x,Fx, 0,       0      ],
                           [0,      C_y,Fy,  C_y,Mz ],
                           [0,      C_y,Mz,  C_th,Mz]] [Fx, Fy, Mz]^T

Three formula sets are offered (``formula=``):

``"yong2008"``
    The set Huang (2011) uses (section 3.2, eqs 3-18..3-21), named for its empirical
    rotational term: transverse ``C_y,Fy`` from
    Lobontiu (2003) (eq 3-18), axial ``C_x,Fx`` from Wu & Zhou (2002) (eq 3-20),
    rotational ``C_th,Mz`` from the empirical equation of Yong, Lu & Handley (2008)
    (eq 3-21, valid for 0.05 <= t/r <= 0.65), coupling ``C_y,Mz = r C_th,Mz``
    (eq 3-19).  Lobontiu's ``C_y,Fy`` equals the exact Euler-Bernoulli value while
    the empirical ``C_th,Mz`` is about 12 % above it, so ``C_y,Fy < r^2 C_th,Mz``:
    the 2x2 bending block of this matrix is *indefinite* (a negative eigenvalue of
    order 1e-8 m/N at the prototype).  It is kept as the thesis used it (it
    reproduces the thesis's 0.818 um/N double four-bar compliance, section 6.1);
    the mechanism compliances built from it are positive definite.  The earlier
    name ``"thesis"`` is still accepted, with a :class:`DeprecationWarning`.
``"exact"``
    Closed-form Euler-Bernoulli integrals of the circular profile: ``C_th,Mz`` and
    ``C_x,Fx`` of Wu & Zhou (2002), ``C_y,Fy`` of Lobontiu (2003) (which is exact
    for this beam model), ``C_y,Mz = r C_th,Mz``.  Positive definite.
``"paros_weisbord"``
    The thin-hinge (t << r) approximations: Paros & Weisbord (1965)
    ``C_th,Mz = 9 pi sqrt(r) / (2 E w t^(5/2))`` and
    ``C_x,Fx = (pi sqrt(r/t) - 2.57) / (E w)``, with the matching leading-order
    ``C_y,Fy = r^2 C_th,Mz + 3 pi r^(3/2) / (2 E w t^(3/2))`` (derived here from the
    same parabolic approximation of the notch) and ``C_y,Mz = r C_th,Mz``.

The functions accept numpy numbers or CasADi symbols (:mod:`._backend`), so the
design optimiser can differentiate through them.  :func:`hinge_compliance_quad`
integrates the beam numerically (``scipy.integrate.quad``) as the independent
reference used by the tests.

References
----------
N. Lobontiu, *Compliant Mechanisms: Design of Flexure Hinges*, CRC Press, 2003.
Y. Wu, Z. Zhou, "Design calculations for flexure hinges", Rev. Sci. Instrum. 73, 2002.
Y. K. Yong, T.-F. Lu, D. C. Handley, "Review of circular flexure hinge design equations
and derivation of empirical formulations", Precis. Eng. 32, 2008.
J. M. Paros, L. Weisbord, "How to design flexure hinges", Machine Design 37, 1965.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import StagectlInputError
from ._backend import is_symbolic, namespace

__all__ = ["FORMULA_SETS", "VALIDITY", "HingeFactors", "formula_set", "check_hinge_dimensions",
           "rotational_compliance_yong", "rotational_compliance_exact",
           "rotational_compliance_paros_weisbord", "axial_compliance_exact",
           "axial_compliance_paros_weisbord", "transverse_compliance_lobontiu",
           "transverse_compliance_paros_weisbord", "hinge_factors", "hinge_compliance",
           "hinge_compliance_quad"]

#: Formula sets accepted by :func:`hinge_factors` (``formula=``).
FORMULA_SETS = ("yong2008", "exact", "paros_weisbord")

#: Validity range of t/r for each formula set (Yong et al. 2008 for the empirical
#: eq 3-21; the exact integrals hold for any notch, 0 < t/r; the thin-hinge
#: approximations are only meant for small t/r and are limited like eq 3-21).
VALIDITY = {"yong2008": (0.05, 0.65), "exact": (0.0, math.inf), "paros_weisbord": (0.0, 0.65)}


#: Earlier names of formula sets, still accepted with a DeprecationWarning.
_RENAMED = {"thesis": "yong2008"}


def formula_set(formula: str) -> str:
    """The canonical name of a hinge formula set; raise naming the accepted ones.

    Parameters
    ----------
    formula : str
        One of :data:`FORMULA_SETS` (or the earlier name ``"thesis"`` of ``"yong2008"``).

    Examples
    --------
    >>> formula_set("exact")
    'exact'
    >>> formula_set("ansys")
    Traceback (most recent call last):
    ...
    stagectl.errors.StagectlInputError: hinge formula 'ansys' is not one of yong2008, exact, paros_weisbord
    """
    if formula in _RENAMED:
        warnings.warn(f"hinge formula '{formula}' is now called '{_RENAMED[formula]}'",
                      DeprecationWarning, stacklevel=3)
        return _RENAMED[formula]
    if formula not in FORMULA_SETS:
        raise StagectlInputError(f"hinge formula '{formula}' is not one of {', '.join(FORMULA_SETS)}")
    return formula


@dataclass(frozen=True)
class HingeFactors:
    """The four compliance factors of one hinge in its end frame (thesis eq 3-17).

    Attributes
    ----------
    C_x_Fx : float
        Axial compliance [m/N].
    C_y_Fy : float
        Transverse compliance [m/N].
    C_y_Mz : float
        Coupling, ``= C_th_Fy`` [1/N] (m/(N m)).
    C_th_Mz : float
        Rotational compliance [rad/(N m)].
    """

    C_x_Fx: object
    C_y_Fy: object
    C_y_Mz: object
    C_th_Mz: object

    def matrix(self):
        """The 3x3 end-frame compliance matrix (numpy array or CasADi SX)."""
        ns = namespace(self.C_x_Fx, self.C_y_Fy, self.C_y_Mz, self.C_th_Mz)
        return ns.matrix([[self.C_x_Fx, 0.0, 0.0],
                          [0.0, self.C_y_Fy, self.C_y_Mz],
                          [0.0, self.C_y_Mz, self.C_th_Mz]])


def check_hinge_dimensions(r, t, w, *, formula: str = "yong2008", on_range: str = "raise") -> None:
    """Validate hinge dimensions; raise :class:`StagectlInputError` naming the quantity.

    Parameters
    ----------
    r, t, w : float
        Notch radius, minimum thickness and width [m].
    formula : str
        Formula set whose t/r validity range (:data:`VALIDITY`) applies.
    on_range : {"raise", "warn", "ignore"}
        What to do when t/r is outside the range.

    Examples
    --------
    >>> check_hinge_dimensions(2e-3, 0.67e-3, 10e-3)
    >>> check_hinge_dimensions(2e-3, 5e-3, 10e-3)
    Traceback (most recent call last):
    ...
    stagectl.errors.StagectlInputError: hinge thickness t = 5 mm exceeds 2r = 4 mm (the notches would not meet)
    """
    formula = formula_set(formula)
    if on_range not in ("raise", "warn", "ignore"):
        raise ValueError(f"on_range must be raise, warn or ignore, not {on_range!r}")
    if is_symbolic(r, t, w):
        return
    for name, v in (("notch radius r", r), ("hinge thickness t", t), ("hinge width w", w)):
        v = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise StagectlInputError(f"{name} must be a positive finite length, got {_mm(v)}")
    if np.any(np.asarray(t) > 2 * np.asarray(r)):
        raise StagectlInputError(f"hinge thickness t = {_mm(t)} exceeds 2r = {_mm(2 * np.asarray(r))} "
                                 "(the notches would not meet)")
    lo, hi = VALIDITY[formula]
    ratio = np.asarray(t, dtype=float) / np.asarray(r, dtype=float)
    if on_range != "ignore" and (np.any(ratio < lo) or np.any(ratio > hi)):
        msg = (f"hinge ratio t/r = {_fmt(ratio)} is outside the validity range "
               f"{lo:g} <= t/r <= {hi:g} of the '{formula}' formula set")
        if on_range == "raise":
            raise StagectlInputError(msg)
        warnings.warn(msg, stacklevel=3)


def _mm(v) -> str:
    v = np.asarray(v, dtype=float)
    return f"{float(v) * 1e3:g} mm" if v.ndim == 0 else f"{v * 1e3} mm"


def _fmt(v) -> str:
    v = np.asarray(v, dtype=float)
    return f"{float(v):.3g}" if v.ndim == 0 else f"[{v.min():.3g}, {v.max():.3g}]"


def rotational_compliance_yong(E, w, r, t):
    """Empirical rotational compliance (thesis eq 3-21; Yong, Lu & Handley 2008).

    .. math:: C_{\\theta z,Mz} = \\frac{12}{E w t^2 (-0.0089 + 1.3556\\sqrt{\\beta}
              - 0.5227\\beta)}, \\qquad \\beta = t/(2r)

    Valid for 0.05 <= t/r <= 0.65.  Units: E [Pa], w, r, t [m] -> [rad/(N m)].

    Examples
    --------
    >>> round(float(rotational_compliance_yong(71.7e9, 10e-3, 2e-3, 0.67e-3)), 4)
    0.0813
    """
    ns = namespace(E, w, r, t)
    beta = t / (2 * r)
    return 12.0 / (E * w * t ** 2 * (-0.0089 + 1.3556 * ns.sqrt(beta) - 0.5227 * beta))


def rotational_compliance_exact(E, w, r, t):
    """Exact Euler-Bernoulli rotational compliance (Wu & Zhou 2002), ``s = r/t``.

    .. math:: C_{\\theta z,Mz} = \\frac{12}{E w t^2}\\left[\\frac{2s(6s^2+4s+1)}
              {(2s+1)(4s+1)^2} + \\frac{12 s^2 (2s+1)}{(4s+1)^{5/2}}
              \\arctan\\sqrt{4s+1}\\right]

    Examples
    --------
    >>> round(float(rotational_compliance_exact(71.7e9, 10e-3, 2e-3, 0.67e-3)), 4)
    0.0726
    """
    ns = namespace(E, w, r, t)
    s = r / t
    return 12.0 / (E * w * t ** 2) * (
        2 * s * (6 * s ** 2 + 4 * s + 1) / ((2 * s + 1) * (4 * s + 1) ** 2)
        + 12 * s ** 2 * (2 * s + 1) / (4 * s + 1) ** 2.5 * ns.arctan(ns.sqrt(4 * s + 1)))


def rotational_compliance_paros_weisbord(E, w, r, t):
    """Thin-hinge rotational compliance of Paros & Weisbord (1965).

    .. math:: C_{\\theta z,Mz} = \\frac{9\\pi\\sqrt{r}}{2 E w t^{5/2}}
    """
    ns = namespace(E, w, r, t)
    return 9.0 * math.pi * ns.sqrt(r) / (2.0 * E * w * t ** 2.5)


def axial_compliance_exact(E, w, r, t):
    """Exact axial compliance (thesis eq 3-20; Wu & Zhou 2002), ``s = r/t``.

    .. math:: C_{x,Fx} = \\frac{1}{E w}\\left[\\frac{2(2s+1)}{\\sqrt{4s+1}}
              \\arctan\\sqrt{4s+1} - \\frac{\\pi}{2}\\right]

    Examples
    --------
    >>> round(float(axial_compliance_exact(71.7e9, 10e-3, 2e-3, 0.67e-3)) * 1e9, 3)
    4.834
    """
    ns = namespace(E, w, r, t)
    s = r / t
    return 1.0 / (E * w) * (2 * (2 * s + 1) / ns.sqrt(4 * s + 1) * ns.arctan(ns.sqrt(4 * s + 1))
                            - math.pi / 2)


def axial_compliance_paros_weisbord(E, w, r, t):
    """Thin-hinge axial compliance of Paros & Weisbord (1965).

    .. math:: C_{x,Fx} = \\frac{1}{E w}\\left[\\pi\\sqrt{r/t} - 2.57\\right]

    (2.57 is ``1 + pi/2``, the leading terms of the exact expression for large r/t.)
    """
    ns = namespace(E, w, r, t)
    return (math.pi * ns.sqrt(r / t) - (1.0 + math.pi / 2)) / (E * w)


def transverse_compliance_lobontiu(E, w, r, t):
    """Transverse end compliance ``C_y,Fy`` (thesis eq 3-18; Lobontiu 2003).

    .. math:: C_{y,Fy} = \\frac{3}{4Ew(2r+t)}\\Big[2(2+\\pi)r + \\pi t
              + \\frac{8r^3(44r^2+28rt+5t^2)}{t^2(4r+t)^2}
              + \\frac{(2r+t)\\sqrt{t(4r+t)}\\,(-80r^4+24r^3t+8(3+2\\pi)r^2t^2
              +4(1+2\\pi)rt^3+\\pi t^4)}{\\sqrt{t^5(4r+t)^5}}
              - \\frac{8(2r+t)^4(-6r^2+4rt+t^2)}{\\sqrt{t^5(4r+t)^5}}
              \\arctan\\sqrt{1+4r/t}\\Big]

    It equals the Euler-Bernoulli integral of the circular profile.

    Examples
    --------
    >>> round(float(transverse_compliance_lobontiu(71.7e9, 10e-3, 2e-3, 0.67e-3)) * 1e7, 3)
    3.135
    """
    ns = namespace(E, w, r, t)
    pi = math.pi
    root5 = ns.sqrt(t ** 5 * (4 * r + t) ** 5)
    return 3.0 / (4.0 * E * w * (2 * r + t)) * (
        2 * (2 + pi) * r + pi * t
        + 8 * r ** 3 * (44 * r ** 2 + 28 * r * t + 5 * t ** 2) / (t ** 2 * (4 * r + t) ** 2)
        + (2 * r + t) * ns.sqrt(t * (4 * r + t))
        * (-80 * r ** 4 + 24 * r ** 3 * t + 8 * (3 + 2 * pi) * r ** 2 * t ** 2
           + 4 * (1 + 2 * pi) * r * t ** 3 + pi * t ** 4) / root5
        - 8 * (2 * r + t) ** 4 * (-6 * r ** 2 + 4 * r * t + t ** 2) / root5
        * ns.arctan(ns.sqrt(1 + 4 * r / t)))


def transverse_compliance_paros_weisbord(E, w, r, t):
    """Thin-hinge transverse end compliance, consistent with Paros & Weisbord.

    .. math:: C_{y,Fy} = r^2 C_{\\theta z,Mz}^{PW} + \\frac{3\\pi r^{3/2}}{2 E w t^{3/2}}

    The first term is the end deflection due to the rotation concentrated at the
    hinge centre, the second the bending about the centre, both from the parabolic
    notch approximation ``t(x) = t + x^2/r`` (leading order in t/r).
    """
    ns = namespace(E, w, r, t)
    return (r ** 2 * rotational_compliance_paros_weisbord(E, w, r, t)
            + 3.0 * math.pi * r * ns.sqrt(r) / (2.0 * E * w * t * ns.sqrt(t)))


def hinge_factors(E, w, r, t, *, formula: str = "yong2008", on_range: str = "raise") -> HingeFactors:
    """Compliance factors of a right-circular hinge with the chosen formula set.

    Parameters
    ----------
    E : float
        Young's modulus [Pa].
    w, r, t : float or CasADi SX
        Width, notch radius, minimum thickness [m].
    formula : {"yong2008", "exact", "paros_weisbord"}
        Formula set (see the module docstring).
    on_range : {"raise", "warn", "ignore"}
        Handling of t/r outside the set's validity range (numbers only).

    Examples
    --------
    >>> f = hinge_factors(71.7e9, 10e-3, 2e-3, 0.67e-3)
    >>> round(float(f.C_th_Mz), 4), round(float(f.C_y_Mz / f.C_th_Mz) * 1e3, 3)
    (0.0813, 2.0)
    >>> hinge_factors(71.7e9, 10e-3, 2e-3, 0.05e-3)
    Traceback (most recent call last):
    ...
    stagectl.errors.StagectlInputError: hinge ratio t/r = 0.025 is outside the validity range 0.05 <= t/r <= 0.65 of the 'yong2008' formula set
    """
    formula = formula_set(formula)
    check_hinge_dimensions(r, t, w, formula=formula, on_range=on_range)
    if formula == "yong2008":
        c_th = rotational_compliance_yong(E, w, r, t)                    # eq 3-21
        c_y = transverse_compliance_lobontiu(E, w, r, t)                 # eq 3-18
        c_x = axial_compliance_exact(E, w, r, t)                         # eq 3-20
    elif formula == "exact":
        c_th = rotational_compliance_exact(E, w, r, t)
        c_y = transverse_compliance_lobontiu(E, w, r, t)
        c_x = axial_compliance_exact(E, w, r, t)
    else:
        c_th = rotational_compliance_paros_weisbord(E, w, r, t)
        c_y = transverse_compliance_paros_weisbord(E, w, r, t)
        c_x = axial_compliance_paros_weisbord(E, w, r, t)
    return HingeFactors(C_x_Fx=c_x, C_y_Fy=c_y, C_y_Mz=r * c_th, C_th_Mz=c_th)  # eq 3-19


def hinge_compliance(E, w, r, t, *, formula: str = "yong2008", on_range: str = "raise"):
    """The 3x3 end-frame compliance matrix (thesis eq 3-17) [m/N, 1/N, rad/(N m)].

    Parameters
    ----------
    E : float
        Young's modulus [Pa].
    w, r, t : float
        Width (plate thickness), notch radius, minimum thickness [m].
    formula : {"yong2008", "exact", "paros_weisbord"}
        Formula set (see the module docstring).
    on_range : {"raise", "warn", "ignore"}
        Handling of t/r outside the set's validity range.

    Examples
    --------
    >>> C = hinge_compliance(71.7e9, 10e-3, 2e-3, 0.67e-3, formula="exact")
    >>> bool(np.all(np.linalg.eigvalsh(C) > 0))
    True
    """
    return hinge_factors(E, w, r, t, formula=formula, on_range=on_range).matrix()


def hinge_compliance_quad(E, w, r, t) -> np.ndarray:
    """End-frame compliance by numerical quadrature of the Euler-Bernoulli beam.

    The thickness of the notch at distance ``s`` from the fixed end is
    ``t(s) = t + 2r - 2 sqrt(r^2 - (s - r)^2)``; with ``I(s) = w t(s)^3 / 12`` and the
    moment ``M(s) = Mz + Fy (2r - s)`` at a section,
    ``C_th,Mz = int ds/(E I)``, ``C_y,Mz = int (2r - s) ds/(E I)``,
    ``C_y,Fy = int (2r - s)^2 ds/(E I)``, ``C_x,Fx = int ds/(E w t(s))``.
    Independent of the closed forms; used as the reference in the tests.

    Parameters
    ----------
    E : float
        Young's modulus [Pa].
    w, r, t : float
        Width (plate thickness), notch radius, minimum thickness [m].

    Examples
    --------
    >>> C = hinge_compliance_quad(71.7e9, 10e-3, 2e-3, 0.67e-3)
    >>> round(float(C[2, 2]), 4)
    0.0726
    """
    from scipy.integrate import quad

    check_hinge_dimensions(r, t, w, formula="exact")
    L = 2.0 * r

    def thick(s):
        return t + 2 * r - 2 * math.sqrt(max(r * r - (s - r) ** 2, 0.0))

    def inv_ei(s):
        return 12.0 / (E * w * thick(s) ** 3)

    opts = dict(points=[r], limit=400, epsabs=0.0, epsrel=1e-11)
    c_th = quad(inv_ei, 0.0, L, **opts)[0]
    c_ym = quad(lambda s: (L - s) * inv_ei(s), 0.0, L, **opts)[0]
    c_yf = quad(lambda s: (L - s) ** 2 * inv_ei(s), 0.0, L, **opts)[0]
    c_x = quad(lambda s: 1.0 / (E * w * thick(s)), 0.0, L, **opts)[0]
    return np.array([[c_x, 0.0, 0.0], [0.0, c_yf, c_ym], [0.0, c_ym, c_th]])
