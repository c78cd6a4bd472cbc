"""Hysteresis models side by side: Preisach, Prandtl–Ishlinskii (PI), generalised PI and a
straight line on held-out data, identification time, forward and inverse speed.

Splits, every figure measured in this run (errors in % of the held-out displacement range,
the memory carried through the training rows into the held-out ones):

- ``cycles``: the bundled record ``data/hysteresis_v_150_1hz.csv`` (SmartHysteresis data,
  doi:10.1063/5.0146134) from its first -150 V minimum; identified on cycles 1-3, validated
  on the rest (target: Preisach RMS <= 0.5 %).
- ``halves``: the same record from the start of the drive; identified on the first half,
  validated on the second (target: Preisach at least as good as PI).
- ``sine_to_minor_loops`` (simulated): the record's fitted stack model (rate-dependent PI
  with an asymmetric static part, :class:`stagectl.stages.pzt_xy.plants.StackHysteresis`, not of
  either identified class) plus 0.05 um sensor noise; identified on four full-range 1 Hz
  sine cycles, validated on a 1 Hz sine whose amplitude decays from full range to 10 %
  (nested minor loops).  The repository holds no measured minor-loop record, so this
  split is simulated (target: Preisach at least as good as PI).

Speeds: forward and inverse samples per second of the models identified on ``cycles``
(Preisach 20 cells, PI 10 thresholds), on a random-walk sinusoid.
``--json`` prints one object: ``splits`` (per split and model: ``rms_pct``, ``max_pct``,
``identify_s``; Preisach also ``own_holdout_rms_pct`` and ``prior_weight``), ``speed``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from stagectl.stages.pzt_xy.experiments.hysteresis import (load_measured_loops,  # noqa: E402
                                                 measured_data_path)
from stagectl.nonlinear.hysteresis import hysteresis_inverse, identify_hysteresis  # noqa: E402
from stagectl.nonlinear.preisach import prediction_errors, straight_line_errors  # noqa: E402
from stagectl.stages.pzt_xy.params import load_pzt  # noqa: E402
from stagectl.stages.pzt_xy.plants import StackHysteresis  # noqa: E402
from stagectl.report import ExperimentContext, ExperimentResult, Row, benchmark_main  # noqa: E402

MODELS = ("preisach", "pi", "gpi")


def _splits(ctx):
    out = {}
    path = measured_data_path()
    if path is not None:
        v, x, mins = load_measured_loops(path)
        a, split = int(mins[0]), int(mins[3])
        u, y = v[a:], x[a:]
        out["cycles"] = (u, y, np.arange(u.size) < split - a,
                         f"rows {a}:{split} -> {split}:{v.size}")
        s = int(np.flatnonzero(np.abs(v) > 1.0)[0])
        half = s + (v.size - s) // 2
        u, y = v[s:], x[s:]
        out["halves"] = (u, y, np.arange(u.size) < half - s,
                         f"rows {s}:{half} -> {half}:{v.size}")
    p = load_pzt()[0]
    dt = 1e-3
    rng = np.random.default_rng(ctx.seed)
    t1 = np.arange(0, 4.0, dt)
    sine = -150.0 * np.cos(2 * np.pi * t1)
    t2 = np.arange(0, 8.0, dt)
    amp = 150.0 * (1.0 - 0.9 * t2 / t2[-1])
    decay = -amp * np.cos(2 * np.pi * t2)
    u = np.r_[sine, decay]
    m = StackHysteresis(p.stack, -150.0, 150.0, 39.2e-6, dt)
    y = m.run(u) + 0.05e-6 * rng.standard_normal(u.size)
    out["sine_to_minor_loops"] = (u, y, np.arange(u.size) < sine.size,
                                  "simulated stack: 4 full sine cycles -> 8 decaying cycles")
    return out


def _rate(fn, n, repeats=3):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return n / best


def run(ctx: ExperimentContext) -> ExperimentResult:
    rows, res = [], {}
    max_rows = 2000 if ctx.quick else 5000
    fitted = {}
    for name, (u, y, train, desc) in _splits(ctx).items():
        ctx.progress(f"hysteresis: split {name}")
        r = {"description": desc}
        for kind in MODELS:
            t0 = time.perf_counter()
            ident = identify_hysteresis(kind, u[train], y[train], max_rows=max_rows)
            dt_id = time.perf_counter() - t0
            e = prediction_errors(ident.model_, u, y, mask=~train, clip=True)
            r[kind] = {"rms_pct": e["rms_error_pct_of_range"],
                       "max_pct": e["max_error_pct_of_range"], "identify_s": dt_id,
                       "own_holdout_rms_pct": (ident.holdout_ or {}).get(
                           "rms_error_pct_of_range")}
            if kind == "preisach":
                r[kind]["prior_weight"] = ident.prior_weight_
            if name == "cycles":
                fitted[kind] = ident.model_
        line = straight_line_errors(u, y, train_mask=train, test_mask=~train)
        r["linear"] = {"rms_pct": line["rms_error_pct_of_range"],
                       "max_pct": line["max_error_pct_of_range"]}
        res[name] = r
        pr, pi = r["preisach"], r["pi"]
        ratio = pr["rms_pct"] / pi["rms_pct"]
        target, met = ("<= 0.5", pr["rms_pct"] <= 0.5) if name == "cycles" else (
            "<= PI", pr["rms_pct"] <= pi["rms_pct"])
        rows += [
            Row(f"{name}: held-out RMS, Preisach", None, pr["rms_pct"], "% of range", target,
                met, f"{desc}; own hold-out {pr['own_holdout_rms_pct']:.3f} %, prior weight "
                     f"{pr['prior_weight']}"),
            Row(f"{name}: held-out RMS, PI (10 thresholds)", None, pi["rms_pct"], "% of range",
                "", None, f"Preisach / PI = {ratio:.3f}"),
            Row(f"{name}: held-out RMS, generalised PI", None, r["gpi"]["rms_pct"],
                "% of range"),
            Row(f"{name}: held-out RMS, straight line", None, r["linear"]["rms_pct"],
                "% of range"),
            Row(f"{name}: held-out max, Preisach / PI / gPI / line", None,
                " / ".join(f"{r[k]['max_pct']:.3f}" for k in (*MODELS, "linear")),
                "% of range"),
            Row(f"{name}: identification time, Preisach / PI / gPI", None,
                " / ".join(f"{r[k]['identify_s']:.2f}" for k in MODELS), "s"),
        ]
        r["preisach_over_pi_rms"] = ratio
    speed = {}
    if fitted:
        rng = np.random.default_rng(ctx.seed + 1)
        n = 100_000 if ctx.quick else 1_000_000
        walk = np.cumsum(rng.standard_normal(n))
        for kind, m in fitted.items():
            u = m.u_min + (m.u_max - m.u_min) * (0.5 + 0.49 * np.sin(walk / 40.0))
            fm = m.copy()
            fm.reset()
            y = fm.run(u)
            inv = hysteresis_inverse(m)
            fm.run(u[:10])
            inv.run(y[:10])

            def fwd(fm=fm, u=u):
                fm.reset()
                fm.run(u)

            def bwd(inv=inv, y=y):
                inv.reset()
                inv.run(y)

            f_rate = _rate(fwd, n)
            i_rate = _rate(bwd, n)
            fm.reset()
            inv.reset()
            back = fm.run(inv.run(y[:20000]))
            speed[kind] = {"forward_samples_per_s": f_rate, "inverse_samples_per_s": i_rate,
                           "inverse_round_trip_max_error_m":
                               float(np.max(np.abs(back - y[:20000])))}
            rows.append(Row(f"speed {kind}: forward / inverse", None,
                            f"{f_rate:.3g} / {i_rate:.3g}", "samples/s", "", None,
                            f"round trip max error "
                            f"{speed[kind]['inverse_round_trip_max_error_m']:.2e} m"))
    return ExperimentResult("hysteresis", "Hysteresis models: Preisach vs Prandtl-Ishlinskii",
                            rows, {"splits": res, "speed": speed},
                            notes="Errors in % of the held-out displacement range; PI and "
                                  "generalised PI measured in the same run.")


if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
