"""Huang (2011) chapters 7-8: Preisach hysteresis identification and PZT stage control.

Runs :mod:`stagectl.stages.pzt_xy.experiments.hysteresis` (measured-data hold-out, the thesis's
identification experiment, Figs 8.8-8.11) and :mod:`stagectl.stages.pzt_xy.experiments.control`
(steps, 0.04 Hz sinusoid with four controllers, circles, repeated moves) and prints the
thesis's value beside the value measured in this run.  ``--plots DIR`` writes the
figures, ``--json`` prints one JSON object, ``--quick`` runs the smaller version.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.stages.pzt_xy.experiments import control as pzt_control  # noqa: E402
from stagectl.stages.pzt_xy.experiments import hysteresis as pzt_hysteresis  # noqa: E402
from stagectl.report import ExperimentContext, ExperimentResult, benchmark_main  # noqa: E402


def run(ctx: ExperimentContext) -> ExperimentResult:
    parts = [pzt_hysteresis.run(ctx), pzt_control.run(ctx)]
    return ExperimentResult(
        "pzt_paper", "PZT flexure stage: Preisach hysteresis and control (Huang 2011 ch. 7-8)",
        rows=[r for p in parts for r in p.rows],
        values={p.name: p.values for p in parts},
        plots=[f for p in parts for f in p.plots],
        notes="\n".join(p.notes for p in parts if p.notes))


if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
