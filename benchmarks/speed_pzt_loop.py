"""Speed of the PZT stage's PID + feed-forward loop: compiled against the Python loop.

One loop, measured both ways in this run: the X axis of the PZT flexure stage with its
actuator in the plant (``pzt_xy_plant``: amplifier, rate-dependent stack hysteresis,
creep, sensor noise) under the thesis's ``pid+ff`` controller (PID + inverse Preisach
feed-forward, ``make_pzt_controller``) on the 0.04 Hz sinusoid of Figs 8.15-8.18:

- Python loop: ``simulate(..., compiled=False)``, the controller's ``step`` every tick;
- compiled loop: ``simulate(...)``, the controller's ``compile`` (feed-forward over the
  ticks up front, PID in the compiled loop).

Each is timed warm (best of three; the first compiled run, which compiles the loop for
this plant in this process, is reported apart), and the two runs are compared sample
by sample.  Target: the paths agree to 1e-12 relative.  ``--json`` prints
``python_s``, ``compiled_s``, ``ratio``, ``first_compiled_s``, ``max_rel_difference``,
``ticks``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from stagectl.report import ExperimentContext, ExperimentResult, Row, benchmark_main  # noqa: E402
from stagectl.sim import simulate  # noqa: E402
from stagectl.stages.pzt_xy.experiments.control import sinusoid_reference  # noqa: E402
from stagectl.stages.pzt_xy.feedforward import make_pzt_controller  # noqa: E402
from stagectl.stages.pzt_xy.params import load_pzt  # noqa: E402
from stagectl.stages.pzt_xy.plants import pzt_xy_plant, smooth_preisach_model  # noqa: E402


def run(ctx: ExperimentContext) -> ExperimentResult:
    p, _ = load_pzt()
    c = p.control
    dt = 1.0 / c.sample_rate
    t_final = 5.0 if ctx.quick else 25.0
    model = smooth_preisach_model(p.hysteresis, n_cells=10)
    plant = pzt_xy_plant(pzt_params=p, axes=("x",), dt=dt)

    def once(compiled):
        ctrl = make_pzt_controller("pid+ff", lambda t: np.array([sinusoid_reference(t)]),
                                   dt=dt, model=model, measure=["x"], drive=["u_x"], kp=c.kp,
                                   ki=c.ki, kd=c.kd, tf=c.tf, u_limits=(0.0, c.voltage_limit))
        t0 = time.perf_counter()
        res = simulate(plant, ctrl, t_final, rng=np.random.default_rng(ctx.seed),
                       record_states=False, compiled=compiled)
        return res, time.perf_counter() - t0

    ctx.progress("pzt loop: first compiled run (compiles the loop)")
    _, first = once(True)
    once(False)                                   # the Python path's kernels, untimed
    ctx.progress("pzt loop: timing")
    py = min((once(False) for _ in range(3)), key=lambda r: r[1])
    cc = min((once(True) for _ in range(3)), key=lambda r: r[1])
    names = ["x", "u_x", "ref_x", "u_ff_u_x", "u_pid_u_x"]
    diff = max(float(np.max(np.abs(cc[0][k] - py[0][k])) / np.max(np.abs(py[0][k])))
               for k in names)
    ratio = py[1] / cc[1]
    ticks = py[0].t.size
    rows = [
        Row(f"Python loop, {t_final:g} s of pid+ff ({ticks} ticks)", None, py[1], "s"),
        Row("compiled loop, same run", None, cc[1], "s"),
        Row("Python / compiled", None, round(ratio, 1), "x"),
        Row("first compiled run (compiles the loop for this plant)", None, first, "s"),
        Row("max relative difference between the paths (x, u, signals)", None, diff, "",
            "<= 1e-12", diff <= 1e-12),
    ]
    values = {"python_s": py[1], "compiled_s": cc[1], "ratio": ratio, "first_compiled_s": first,
              "max_rel_difference": diff, "ticks": ticks}
    return ExperimentResult("speed_pzt_loop", "PZT PID + feed-forward loop: compiled vs Python",
                            rows, values)


if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
