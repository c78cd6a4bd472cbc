"""Mechanics of compliant stages: hinge compliance, the compliance-matrix method, the
4-PP flexure stage (Huang 2011), its design limits, Lagrange dynamics and optimisation.

Import from the modules, e.g. ``from stagectl.stages.flexure_xy.mechanisms import stage_compliance``.
"""

__all__: list[str] = []
