#!/usr/bin/env python3
"""Finite-element check of the 4-PP flexure stage (gmsh + scikit-fem) against the thesis's
ANSYS figures (Huang 2011, ch. 6) and the compliance-matrix model.

Prints the comparison table at the finest of three meshes and the mesh-convergence
table (element size, elements, each figure, time), then how the figures move with the
assumed dimensions (coarse mesh); ``--json`` prints one JSON object,
``--quick`` runs only the coarse default mesh, ``--plots DIR`` writes the deformed
shapes, the stress map and the mode shapes.  Needs ``pip install 'stagectl[fea]'``.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.stages.flexure_xy.fea_experiment import TITLE, run_study  # noqa: E402
from stagectl.report import benchmark_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(benchmark_main(run_study, description=TITLE))
