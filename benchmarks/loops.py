"""Loop analysis: margins, Ms / Mt and bandwidths of the VCM cascade (design-rule and paper
gains, both axes) and the PZT PID, and the simulated FRF measurement against the linear loop.

Every figure is computed in the run: the linearised loops from the model files, the FRF
from the nonlinear sampled-data simulator (Stribeck friction, encoder quantisation).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.stages.vcm_xy.experiments.loop_analysis import run  # noqa: E402
from stagectl.report import benchmark_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
