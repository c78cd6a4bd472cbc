"""The 4-PP compliant XY flexure stage's entry in the stage registry: ``flexure-xy``."""

from __future__ import annotations

from .._registry import Experiment, Stage
from .params import load_flexure
from .plants import flexure_xy_stage

__all__ = ["STAGES", "EXPERIMENTS", "SWEEP_ADAPTERS"]

#: The adapter ``stagectl sweep`` runs for ``[stage] name = "flexure_xy"``.
SWEEP_ADAPTERS = {"flexure_xy": "stagectl.stages.flexure_xy.sweep:FlexureStage"}

STAGES = (Stage(name="flexure-xy", model="flexure_xy.toml", load=load_flexure,
                plant=flexure_xy_stage,
                title="Compliant 4-PP XY flexure stage, Lagrange model (Huang 2011)"),)

EXPERIMENTS = (Experiment("flexure", "stagectl.stages.flexure_xy.experiments"),
               Experiment("flexure_fea", "stagectl.stages.flexure_xy.fea_experiment"))
