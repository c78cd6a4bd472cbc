"""Stages: one package per stage, each with fixed roles, registered by name.

Each stage package holds

- ``params.py``: its parameter schema (frozen dataclasses) and loader of its model file
  in ``models/``;
- ``plants.py``: plant factories returning python-control systems with named signals;
- its controller design (e.g. ``cascade.py`` of the VCM stage);
- ``experiments``: the paper's experiments (``TITLE``, ``run(ctx)``);
- ``stage.py``: ``STAGES`` and ``EXPERIMENTS``, its entries in the registry.

Axis names are checked by :func:`check_axis` / :func:`check_axes`, one message for
every stage.

The packages: :mod:`~stagectl.stages.vcm_xy` (``vcm-x``, ``vcm-y``),
:mod:`~stagectl.stages.rrr` (``rrr``), :mod:`~stagectl.stages.flexure_xy`
(``flexure-xy``) and :mod:`~stagectl.stages.pzt_xy` (``pzt-xy``).
"""

from ._axes import check_axes, check_axis
from ._registry import (BUILTIN_STAGE_MODULES, Experiment, Stage, StepRun, experiments,
                        get_experiment, get_stage, register_experiment, register_stage,
                        run_experiment, stage_names, stages, sweep_adapters)

__all__ = ["Stage", "StepRun", "Experiment", "register_stage", "register_experiment",
           "get_stage", "stage_names", "stages", "experiments", "get_experiment",
           "run_experiment", "sweep_adapters", "BUILTIN_STAGE_MODULES", "check_axis",
           "check_axes"]
