"""Wang et al. 2014 (VCM XY stage): 2 mm steps, parabolic moves, 45-degree line,
16 mm / 4 mm circles, the complex trajectory of eq 37 and the ISO 230-2 test,
paper vs stagectl.  ``--plots DIR`` writes the step responses, tracking errors,
X-Y paths and ISO deviation curves; ``--json`` prints the figures."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.stages.vcm_xy.experiments.paper import run  # noqa: E402
from stagectl.report import benchmark_main  # noqa: E402

if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__))
