"""The compliant 4-PP XY flexure stage (Huang 2011): mechanism, limits, dynamics, design.

- :mod:`.params`: :class:`FlexureStageParams`, :func:`load_flexure` (``models/flexure_xy.toml``);
- :mod:`.mechanisms`: double four-bar P joint, limbs and stage compliance;
- :mod:`.limits`: stress, buckling and workspace limits;
- :mod:`.dynamics`: the Lagrange second-order model;
- :mod:`.design`: PSO and IPOPT dimension optimisation;
- :mod:`.plants`: the stage as a python-control system;
- :mod:`.summary`, :mod:`.plots`, :mod:`.experiments`: the thesis's figures.
"""

from .params import FlexureStageParams, load_flexure
from .plants import flexure_xy_stage

__all__ = ["FlexureStageParams", "load_flexure", "flexure_xy_stage"]
