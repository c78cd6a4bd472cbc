"""Design limits of the 4-PP stage: PZT output, workspace, stress, buckling
(Huang 2011, section 3.4, eqs 3-58..3-72).

* PZT output under load (eq 3-59): ``D = (D_nom k_p - f_pl) / (k_p + k_s)`` with the
  stage's input stiffness ``k_s``; the workspace is the square ``D x D``.
* Hinge bending stress (eq 3-60, Paros & Weisbord):
  ``sigma = E (1 + beta)^(9/20) theta / (beta^2 f(beta))``, ``beta = t/(2r)``, with
  ``theta = D / l1`` (transverse) and ``D / l2`` (vertical) as in eq 3-62 (the thesis
  divides by the link length ``l``, not the hinge-centre distance ``l + 2r``; kept).
* Axial load on the transverse joint's hinges (eqs 3-66, 3-70):
  ``F = f_max C_vert(2,2) / (4 (C_tran(2,2) + C_BCD(2,2) + C_vert(2,2)))``, tension
  ``F / (w t)`` on hinges 5-8, compression on hinges 1-4.
* Euler buckling (eq 3-69): ``P_cr = pi^2 E I / L_e^2`` with ``I = w t^3 / 12`` and
  the fixed-free length ``L_e = 2 (2r)``.
* All stresses and loads must stay below the allowable values divided by the
  safety factor ``n`` (eqs 3-64, 3-67, 3-71).

``f_max`` is the largest force the PZT applies to the stage: by default the force at
the end of its loaded stroke, ``k_s D`` (``force="operating"``); ``force="blocking"``
uses the PZT's blocking force at full voltage (Table 8.2), a stage jammed at zero
displacement.  The thesis does not say which it used.

The constraint functions accept numpy numbers or CasADi symbols.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ...errors import StagectlInputError
from .params import FlexureStageParams
from ...mechanics._backend import namespace

__all__ = ["pzt_output_displacement", "paros_weisbord_f", "hinge_bending_stress",
           "axial_load", "buckling_load", "DesignCheck", "design_check",
           "constraint_values", "CONSTRAINT_NAMES"]

#: Names of the normalised constraints ``g <= 0`` of :func:`constraint_values`.
CONSTRAINT_NAMES = ("input_stiffness", "bending_stress_transverse", "bending_stress_vertical",
                    "axial_stress", "buckling", "t_over_r_min", "t_over_r_max")


def pzt_output_displacement(D_nom, k_p, k_s, f_pl=0.0):
    """Actual maximum PZT stroke against a spring load (eq 3-59) [m].

    .. math:: D = \\frac{D_{nom} k_p - f_{pl}}{k_p + k_s}

    Examples
    --------
    >>> round(pzt_output_displacement(20e-6, 50e6, 4.85e6) * 1e6, 2)
    18.23
    """
    return (D_nom * k_p - f_pl) / (k_p + k_s)


def paros_weisbord_f(beta):
    """``f(beta)`` of eq 3-61 (Paros & Weisbord), ``beta = t/(2r)``.

    .. math:: f(\\beta) = \\frac{1}{2\\beta+\\beta^2}\\left[\\frac{3+4\\beta+2\\beta^2}
              {(1+\\beta)(2\\beta+\\beta^2)} + \\frac{6(1+\\beta)}{(2\\beta+\\beta^2)^{3/2}}
              \\arctan\\sqrt{\\frac{2+\\beta}{\\beta}}\\right]

    ``3 f(beta) / (2 E w r^2)`` is Paros & Weisbord's exact rotational compliance,
    the same Euler-Bernoulli integral as Wu & Zhou's closed form; eq 3-60 is then the
    nominal bending stress ``6 M / (w t^2)`` times the stress concentration
    ``(1 + beta)^(9/20)``.
    """
    ns = namespace(beta)
    q = 2 * beta + beta ** 2
    return 1.0 / q * ((3 + 4 * beta + 2 * beta ** 2) / ((1 + beta) * q)
                      + 6 * (1 + beta) / q ** 1.5 * ns.arctan(ns.sqrt((2 + beta) / beta)))


def hinge_bending_stress(E, r, t, theta):
    """Maximum bending stress of a hinge turned by ``theta`` (eq 3-60) [Pa].

    .. math:: \\sigma = \\frac{E (1+\\beta)^{9/20}\\,\\theta}{\\beta^2 f(\\beta)}

    Examples
    --------
    >>> round(float(hinge_bending_stress(71.7e9, 2e-3, 0.67e-3, 1e-3)) / 1e6, 1)
    19.7
    """
    beta = t / (2 * r)
    return E * (1 + beta) ** 0.45 * theta / (beta ** 2 * paros_weisbord_f(beta))


def axial_load(f_max, c_tran, c_bcd, c_vert):
    """Axial load on one chain of the transverse P joint (eqs 3-66, 3-70) [N].

    ``c_tran, c_bcd, c_vert`` are the (2,2) compliances of the transverse joint,
    limbs B-C-D and the vertical joint at the driving point [m/N].
    """
    return f_max * c_vert / (4 * (c_tran + c_bcd + c_vert))


def buckling_load(E, w, r, t):
    """Euler critical load of a hinge, fixed-free, ``L_e = 2 (2r)`` (eq 3-69) [N].

    Examples
    --------
    >>> round(buckling_load(71.7e9, 10e-3, 2e-3, 0.67e-3))
    2771
    """
    return math.pi ** 2 * E * (w * t ** 3 / 12) / (2 * 2 * r) ** 2


@dataclass(frozen=True)
class DesignCheck:
    """The section 3.4 limits evaluated for one design [SI].

    Attributes
    ----------
    input_stiffness : float
        ``k_s`` [N/m].
    stroke : float
        Loaded PZT stroke ``D`` at the drive voltage (eq 3-59) [m]; the workspace is
        ``stroke x stroke``.
    voltage : float
        Drive voltage the stroke is for [V].
    theta_transverse, theta_vertical : float
        Hinge rotations ``D/l1``, ``D/l2`` (eq 3-62) [rad].
    stress_transverse, stress_vertical : float
        Hinge bending stresses (eq 3-63) [Pa].
    allowable_stress : float
        ``sigma_y / n`` [Pa].
    max_force : float
        ``f_max`` used for the axial limits [N].
    axial_load : float
        Load per chain of the transverse joint [N].
    axial_stress : float
        Tensile stress in hinges 5-8 (eq 3-66) [Pa].
    critical_load : float
        Euler buckling load (eq 3-69) [N].
    constraints : dict
        Normalised constraint values ``g <= 0`` (:data:`CONSTRAINT_NAMES`).
    """

    input_stiffness: float
    stroke: float
    voltage: float
    theta_transverse: float
    theta_vertical: float
    stress_transverse: float
    stress_vertical: float
    allowable_stress: float
    max_force: float
    axial_load: float
    axial_stress: float
    critical_load: float
    constraints: dict = field(default_factory=dict)

    @property
    def max_stress(self) -> float:
        """Largest hinge stress (bending or axial) [Pa]."""
        return max(self.stress_transverse, self.stress_vertical, self.axial_stress)

    @property
    def active(self) -> list[str]:
        """Constraints within 1 % of their limit or violated."""
        return [k for k, g in self.constraints.items() if g > -0.01]

    @property
    def violated(self) -> list[str]:
        """Constraints that do not hold."""
        return [k for k, g in self.constraints.items() if g > 1e-9]

    @property
    def feasible(self) -> bool:
        return not self.violated


def constraint_values(p: FlexureStageParams, r, t, l1, l2, k_s, c_tran, c_bcd, c_vert, *,
                      force: str = "operating"):
    """Normalised design constraints ``g <= 0`` of section 5.2 (numbers or symbols).

    Returns a dict in :data:`CONSTRAINT_NAMES` order, each ``value / limit - 1``:
    input stiffness <= ratio * k_p (constraint b), bending stresses (eq 3-65), axial
    stress (eq 3-68), buckling (eq 3-72) and 0.05 <= t/r <= 0.65 (constraint a).
    """
    if force not in ("operating", "blocking"):
        raise StagectlInputError(f"force must be 'operating' or 'blocking', not {force!r}")
    m, pz, d, g = p.material, p.pzt, p.design, p.geometry
    D = pzt_output_displacement(pz.nominal_travel, pz.stiffness, k_s, pz.preload)
    allow = m.yield_strength / d.safety_factor
    s_t = hinge_bending_stress(m.E, r, t, D / l1)
    s_v = hinge_bending_stress(m.E, r, t, D / l2)
    f_max = k_s * D if force == "operating" else pz.blocking_force_full
    F = axial_load(f_max, c_tran, c_bcd, c_vert)
    P_cr = buckling_load(m.E, g.w, r, t)
    return {
        "input_stiffness": k_s / (d.stiffness_ratio * pz.stiffness) - 1.0,
        "bending_stress_transverse": s_t / allow - 1.0,
        "bending_stress_vertical": s_v / allow - 1.0,
        "axial_stress": F / (g.w * t) / allow - 1.0,
        "buckling": F / (P_cr / d.safety_factor) - 1.0,
        "t_over_r_min": 1.0 - (t / r) / d.t_over_r_min,
        "t_over_r_max": (t / r) / d.t_over_r_max - 1.0,
    }


def design_check(p: FlexureStageParams, stage=None, *, formula: str = "yong2008",
                 voltage: float | None = None, force: str = "operating") -> DesignCheck:
    """Evaluate the section 3.4 limits at ``p``'s dimensions.

    Parameters
    ----------
    p : FlexureStageParams
    stage : StageCompliance, optional
        A precomputed :func:`~.mechanisms.stage_compliance` result.
    formula : str
        Hinge formula set (when ``stage`` is not given).
    voltage : float, optional
        Drive voltage [V]; the PZT's rated maximum by default.  The stroke scales
        linearly with it (the nominal travel is for the rated voltage).
    force : {"operating", "blocking"}
        Which ``f_max`` the axial limits use (module docstring).

    Examples
    --------
    >>> from stagectl.stages.flexure_xy.params import load_flexure
    >>> c = design_check(load_flexure()[0])
    >>> c.feasible, round(c.stroke * 1e6, 2)
    (True, 18.25)
    """
    from .mechanisms import stage_compliance

    g, pz = p.geometry, p.pzt
    if stage is None:
        stage = stage_compliance(p, formula=formula)
    V = pz.max_voltage if voltage is None else float(voltage)
    if not (math.isfinite(V) and 0 < V <= pz.max_voltage):
        raise StagectlInputError(f"voltage must lie in (0, {pz.max_voltage:g}] V, got {voltage!r}")
    k_s = stage.input_stiffness
    c_tran, c_bcd, c_vert = (float(stage.tran_E[1, 1]), float(stage.bcd_E[1, 1]),
                             float(stage.vert_E[1, 1]))
    D = pzt_output_displacement(pz.nominal_travel * V / pz.max_voltage, pz.stiffness, k_s,
                                pz.preload)
    s_t = float(hinge_bending_stress(p.material.E, g.r, g.t, D / g.l1))
    s_v = float(hinge_bending_stress(p.material.E, g.r, g.t, D / g.l2))
    D_full = pzt_output_displacement(pz.nominal_travel, pz.stiffness, k_s, pz.preload)
    f_max = k_s * D_full if force == "operating" else pz.blocking_force_full
    F = axial_load(f_max, c_tran, c_bcd, c_vert)
    g_values = constraint_values(p, g.r, g.t, g.l1, g.l2, k_s, c_tran, c_bcd, c_vert, force=force)
    return DesignCheck(
        input_stiffness=k_s, stroke=D, voltage=V, theta_transverse=D / g.l1,
        theta_vertical=D / g.l2, stress_transverse=s_t, stress_vertical=s_v,
        allowable_stress=p.material.yield_strength / p.design.safety_factor, max_force=f_max,
        axial_load=F, axial_stress=F / (g.w * g.t), critical_load=buckling_load(
            p.material.E, g.w, g.r, g.t),
        constraints={k: float(v) for k, v in g_values.items()})
