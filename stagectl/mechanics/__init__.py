"""Mechanics of compliant mechanisms: flexure hinge compliance
(:mod:`~stagectl.mechanics.hinges`), the compliance-matrix method
(:mod:`~stagectl.mechanics.compliance`) and particle-swarm optimisation
(:mod:`~stagectl.mechanics.pso`).  The 4-PP flexure stage built from them is
:mod:`stagectl.stages.flexure_xy`.  The names below are imported on first use.
"""

from .._lazy import attach

#: public name -> module that defines it
_LAZY = {
    "hinge_compliance": ".hinges",
    "hinge_factors": ".hinges",
    "HingeFactors": ".hinges",
    "hinge_compliance_quad": ".hinges",
    "check_hinge_dimensions": ".hinges",
    "formula_set": ".hinges",
    "FORMULA_SETS": ".hinges",
    "transformation": ".compliance",
    "transform": ".compliance",
    "rotate": ".compliance",
    "serial": ".compliance",
    "parallel": ".compliance",
    "stiffness": ".compliance",
    "ParticleSwarm": ".pso",
}

__all__ = list(_LAZY)
__getattr__, __dir__ = attach(__name__, _LAZY)
