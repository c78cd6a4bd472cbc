"""Monte Carlo sweep throughput: local threads against a 2-worker Dask LocalCluster.

The study: the bundled ``vcm_x_step`` (X axis of the VCM stage, Wang et al. 2014,
2 mm step under the 10 kHz position PID of ``benchmarks/speed_sim.py``; masses,
coupling and friction drawn per sample), 20 000 samples by default (``--samples N``;
``--quick``: 1000).  Both backends run the same study into their own folder; the two
tables must be identical bit for bit (each sample draws from
``default_rng([seed, i])``).

Samples per second are counted from the first task to the last written chunk, after a
warm-up that compiles the simulation kernels in this process and in each Dask worker
(reported separately: ``local_warmup_s``, ``dask_startup_s`` = cluster start plus the
workers' warm-up).  The machine may be shared: ``*_cpu_per_wall`` is the number of
cores this process (local) obtained during the timed run.

Run ``python benchmarks/sweep.py`` for a table, ``--json`` for one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from stagectl.report import ExperimentContext, ExperimentResult, Row, benchmark_main  # noqa: E402
from stagectl.sweep import load_study, read_results, run_study, same_rows  # noqa: E402
from stagectl.sweep.runner import evaluate_chunk  # noqa: E402

SAMPLES = 20_000
WORKERS = 2


def _warm(study):
    return evaluate_chunk(dataclasses.replace(study, samples=2), 0, 2)["status"]


def run(ctx: ExperimentContext, samples: int | None = None) -> ExperimentResult:
    from distributed import Client, LocalCluster

    n = samples or (1000 if ctx.quick else SAMPLES)
    study = dataclasses.replace(load_study("vcm_x_step"), samples=n)
    tmp = Path(tempfile.mkdtemp(prefix="stagectl-sweep-bench-"))
    try:
        t0 = time.perf_counter()
        _warm(study)
        warm_local = time.perf_counter() - t0
        ctx.progress(f"local warm-up (kernel compilation) {warm_local:.1f} s; {n} samples ...")
        c0, t0 = time.process_time(), time.perf_counter()
        loc = run_study(study, tmp / "local", workers=WORKERS)
        local_s = time.perf_counter() - t0
        local_cpu = (time.process_time() - c0) / local_s
        ctx.progress(f"local x{WORKERS}: {n / local_s:.0f} samples/s ({loc.failed} failed)")

        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=WORKERS, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.CRITICAL)
        client = Client(cluster)
        try:
            client.run(_warm, study)
            startup = time.perf_counter() - t0
            ctx.progress(f"Dask LocalCluster x{WORKERS} up and warm in {startup:.1f} s")
            t0 = time.perf_counter()
            dsk = run_study(study, tmp / "dask", client=client)
            dask_s = time.perf_counter() - t0
        finally:
            client.close()
            cluster.close()
        ctx.progress(f"dask x{WORKERS}: {n / dask_s:.0f} samples/s")
        a, b = read_results(tmp / "local")[0], read_results(tmp / "dask")[0]
        identical = same_rows(a, b)
        complete = a.column("index").to_pylist() == list(range(n))
        ok = [v == "ok" for v in a.column("status").to_pylist()]
        settled = a.column("settled").to_numpy(zero_copy_only=False)
        settled_frac = float(sum(s for s, o in zip(settled, ok) if o) / max(1, sum(ok)))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    st = loc.metrics
    rows = [
        Row("samples (X-axis 2 mm step, Monte Carlo)", None, n, ""),
        Row(f"local, {WORKERS} threads: samples per second", None, n / local_s, "1/s"),
        Row(f"Dask LocalCluster, {WORKERS} workers: samples per second", None, n / dask_s, "1/s"),
        Row("Dask / local", None, (n / dask_s) / (n / local_s), "x"),
        Row("cores obtained by the local run (CPU time / wall)", None, local_cpu, ""),
        Row("local warm-up (kernel compilation)", None, warm_local, "s"),
        Row("Dask cluster start and worker warm-up", None, startup, "s"),
        Row("tables identical (local vs Dask, bit for bit)", None, float(identical), "", "== 1",
            identical),
        Row("every sample exactly once", None, float(complete), "", "== 1", complete),
        Row("failed or unstable samples", None, loc.failed, ""),
        Row("overshoot p50 / p95 / max", None,
            f"{st['overshoot_pct']['p50']:.3g} / {st['overshoot_pct']['p95']:.3g} / "
            f"{st['overshoot_pct']['max']:.3g}", "%"),
        Row("settled within +-1.5 um by 0.2 s (fraction of ok samples)", None, settled_frac, ""),
    ]
    values = {"samples": n, "local_samples_per_s": n / local_s, "dask_samples_per_s": n / dask_s,
              "identical": identical, "complete": complete, "local_s": local_s, "dask_s": dask_s,
              "workers": WORKERS, "local_cpu_per_wall": local_cpu,
              "local_warmup_s": warm_local, "dask_startup_s": startup,
              "failed": loc.failed, "dask_failed": dsk.failed, "settled_fraction": settled_frac,
              "metrics": st}
    return ExperimentResult("sweep", f"Monte Carlo sweep, {n} samples: local threads vs "
                            f"Dask LocalCluster ({WORKERS} workers)", rows, values)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--samples", type=int)
    known, rest = ap.parse_known_args()
    if known.samples is not None and known.samples < 1:
        sys.exit("--samples must be >= 1")
    sys.exit(benchmark_main(lambda ctx: run(ctx, known.samples), rest,
                            description=__doc__.splitlines()[0]))
