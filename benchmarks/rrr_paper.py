#!/usr/bin/env python3
"""3RRR workspace, theoretical vs experimental Jacobian: paper (3RRR workspace paper) vs stagectl.

Prints the table of ``stagectl.stages.rrr.experiments`` (``--json`` for its
values, ``--plots DIR`` for Figs 4-8, ``--quick`` for a 1 µm grid).
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.stages.rrr.experiments import TITLE, run  # noqa: E402
from stagectl.report import benchmark_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=TITLE))
