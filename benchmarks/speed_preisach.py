"""Speed of the Preisach operator and its inverse against the brute-force relay grid.

All three run at the same discretisation, 100 levels (a 100-cell Everett mesh, i.e.
5050 relays for the grid), on the same kind of input, measured in this run:

- forward: :meth:`stagectl.nonlinear.preisach.PreisachModel.run` (staircase memory +
  Everett interpolation, numba), on a random-walk sinusoid with many reversals;
- inverse: :meth:`stagectl.nonlinear.preisach.PreisachInverse.run` (bisection on the
  current branch to 1e-9 of the input range) on desired outputs of the same shape;
- relay grid: ``tests/relay_grid.py`` (one numba loop over all 5050 relays per sample,
  the test reference).

Targets: forward >= 200 000 samples/s, inverse >= 50 000 samples/s, forward
>= 50x the relay grid.  ``--json`` prints ``forward_samples_per_s``,
``inverse_samples_per_s``, ``relay_grid_samples_per_s``, ``ratio``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import numpy as np  # noqa: E402

from relay_grid import RelayGrid  # noqa: E402
from stagectl.nonlinear.preisach import (PreisachInverse, PreisachModel,  # noqa: E402
                                         density_to_everett)
from stagectl.report import ExperimentContext, ExperimentResult, Row, benchmark_main  # noqa: E402

LEVELS = 100


def _best_rate(fn, n_samples, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n_samples / best


def run(ctx: ExperimentContext) -> ExperimentResult:
    rng = np.random.default_rng(ctx.seed)
    w = np.tril(rng.random((LEVELS, LEVELS))) * 1e-9
    model = PreisachModel(0.0, 75.0, density_to_everett(w), 0.0)
    n_fwd = 200_000 if ctx.quick else 2_000_000
    n_inv = 50_000 if ctx.quick else 500_000
    n_grid = 5_000 if ctx.quick else 50_000
    walk = np.cumsum(rng.standard_normal(max(n_fwd, n_inv)))
    u = 37.5 + 37.0 * np.sin(walk / 40.0)
    lo, hi = model.output_range
    yd = lo + (hi - lo) * (0.5 + 0.45 * np.sin(walk / 40.0))

    grid = RelayGrid(model)
    inverse = PreisachInverse(model)
    # compile (numba caches) outside the timed region
    model.run(u[:100])
    grid.run(u[:100])
    inverse.run(yd[:100])
    ctx.progress("timing the forward model")

    def fwd():
        model.reset()
        model.run(u[:n_fwd])

    def inv():
        inverse.reset()
        inverse.run(yd[:n_inv])

    def relay():
        grid.reset()
        grid.run(u[:n_grid])

    f_rate = _best_rate(fwd, n_fwd)
    ctx.progress("timing the inverse")
    i_rate = _best_rate(inv, n_inv)
    ctx.progress("timing the relay grid")
    g_rate = _best_rate(relay, n_grid)
    # cross-check: the grid and the model agree at mesh-node inputs
    nodes = model.u_min + model.h * rng.integers(0, LEVELS + 1, 2000)
    model.reset()
    grid.reset()
    agree = float(np.abs(model.run(nodes) - grid.run(nodes)).max())
    ratio = f_rate / g_rate
    rows = [
        Row("forward model (100 levels)", None, round(f_rate), "samples/s", ">= 200000",
            f_rate >= 2e5),
        Row("inverse (bisection, 100 levels)", None, round(i_rate), "samples/s", ">= 50000",
            i_rate >= 5e4),
        Row("relay grid (5050 relays)", None, round(g_rate), "samples/s"),
        Row("forward / relay grid", None, round(ratio, 1), "x", ">= 50", ratio >= 50),
        Row("max |staircase - relay grid| at node inputs", None, agree, "m", "< 1e-15",
            agree < 1e-15),
    ]
    values = {"forward_samples_per_s": f_rate, "inverse_samples_per_s": i_rate,
              "relay_grid_samples_per_s": g_rate, "ratio": ratio,
              "levels": LEVELS, "node_input_max_difference": agree}
    return ExperimentResult("speed_preisach", "Preisach model speed vs brute-force relay grid",
                            rows, values)


if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
