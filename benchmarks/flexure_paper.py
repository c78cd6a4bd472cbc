#!/usr/bin/env python3
"""Compliant 4-PP XY flexure stage (Huang 2011, ch. 3-6): thesis vs stagectl.

Prints the table of ``stagectl.stages.flexure_xy.experiments`` (``--json`` for its values,
``--plots DIR`` for Figs 5.2, 5.3 and the hinge formula comparison, ``--quick`` for
coarser figure grids).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.stages.flexure_xy.experiments import TITLE, run  # noqa: E402
from stagectl.report import benchmark_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=TITLE))
