"""The papers' experiments, each a module with ``TITLE`` and ``run(ctx)``.

``run`` takes an :class:`~stagectl.report.ExperimentContext` and returns an
:class:`~stagectl.report.ExperimentResult` whose rows put the paper's value beside
the value measured in that run.  ``stagectl reproduce`` runs every module listed in
:data:`EXPERIMENTS`; the ``benchmarks/*_paper.py`` scripts run one each.
"""

from __future__ import annotations

import importlib
import time

from ..report import ExperimentContext, ExperimentResult

__all__ = ["EXPERIMENTS", "run_experiment"]

#: Experiment modules run by ``stagectl reproduce``, in report order.
EXPERIMENTS = [
    "stagectl.experiments.vcm_plants",
    "stagectl.experiments.vcm_paper",
    "stagectl.experiments.vcm_robust",
    "stagectl.experiments.rrr_workspace",
    "stagectl.experiments.flexure",
    "stagectl.experiments.pzt_hysteresis",
    "stagectl.experiments.pzt_control",
]


def run_experiment(module: str, ctx: ExperimentContext) -> ExperimentResult:
    """Import ``module`` and run its experiment, timing it."""
    mod = importlib.import_module(module)
    ctx.progress(f"{mod.TITLE}: start")
    t0 = time.perf_counter()
    res = mod.run(ctx)
    res.seconds = time.perf_counter() - t0
    ctx.progress(f"{mod.TITLE}: done in {res.seconds:.1f} s")
    return res
