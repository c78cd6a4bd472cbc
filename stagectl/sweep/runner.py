"""Running a study: chunks of samples on local cores or on a Dask cluster.

A task evaluates one chunk ``[start, stop)``: it draws the chunk's samples
(:meth:`Study.sample_values`, each from its own seeded generator), evaluates them with
the stage adapter and returns the rows; the caller writes them
(:class:`~stagectl.sweep.store.ResultStore`).  Tasks are pure functions of the study
and the range, so the table does not depend on the backend, the number of workers or
the chunk size, and a task the scheduler reruns (its worker died) returns the same rows,
written once under the same range.

Backends:

- ``local``: a pool of threads in this process, one per core by default.  The
  simulations release the GIL (:func:`stagectl.sim.simulate`), BLAS is held to one
  thread per task.
- ``dask``: ``distributed.Client`` on a new ``LocalCluster`` of ``workers`` processes,
  or on an existing scheduler (``scheduler="tcp://host:port"``); the results come back
  to this process, so workers need no shared file system.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import StagectlInputError
from .stages import STATUS_OK, get_stage
from .store import ResultStore, read_results, study_hash

__all__ = ["evaluate_chunk", "run_study", "RunSummary", "BACKENDS", "metric_stats"]

BACKENDS = ("local", "dask")


def evaluate_chunk(study, start: int, stop: int) -> dict:
    """Rows of samples ``[start, stop)``: ``index``, parameters, metrics, status, reason.

    Parameters
    ----------
    study : Study
        The study.
    start, stop : int
        Sample range.
    """
    idx = np.arange(start, stop, dtype=np.int64)
    values = study.sample_values(idx)
    cols = get_stage(study.stage["name"]).evaluate(study, idx, values)
    return {"index": idx, **values, **cols}


@contextlib.contextmanager
def _one_blas_thread():
    # tiny matrices: BLAS threads only cost (and stall badly on a loaded machine)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        yield
        return
    with threadpool_limits(1, user_api="blas"):
        yield


def _dask_task(study, start, stop):
    return start, stop, evaluate_chunk(study, start, stop)


def metric_stats(values) -> dict:
    """``p50``, ``p95``, ``max`` (and ``min``, ``n``) of the finite values of a metric.

    Parameters
    ----------
    values : array_like
        One metric over the samples.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return {"n": 0, "p50": None, "p95": None, "max": None, "min": None}
    return {"n": int(v.size), "p50": float(np.percentile(v, 50)),
            "p95": float(np.percentile(v, 95)), "max": float(v.max()), "min": float(v.min())}


@dataclass
class RunSummary:
    """What :func:`run_study` did.

    Attributes
    ----------
    samples : int
        Samples in the study.
    completed : int
        Samples on disk after the run (any status).
    failed : int
        Of those, samples that failed or went unstable.
    computed : int
        Samples computed by this run (the rest were on disk already).
    elapsed_s : float
        Wall time of the run [s].
    backend : str
        ``local`` or ``dask``.
    workers : int
        Threads (local) or Dask workers used.
    metrics : dict
        ``{metric: {"p50", "p95", "max", ...}}`` over the samples with status ``ok``.
    """

    samples: int
    completed: int
    failed: int
    computed: int
    elapsed_s: float
    backend: str
    workers: int
    metrics: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class _Progress:
    def __init__(self, total: int, done: int, enabled: bool):
        self.bar = None
        self.total, self.done, self.enabled = total, done, enabled
        self.t0 = time.perf_counter()
        self.last = 0.0
        if enabled:
            try:
                from tqdm import tqdm
                self.bar = tqdm(total=total, initial=done, unit="sample", file=sys.stderr,
                                dynamic_ncols=True)
            except ImportError:
                pass

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.enabled and (time.perf_counter() - self.last > 1.0 or self.done == self.total):
            self.last = time.perf_counter()
            print(f"\rsweep: {self.done}/{self.total} samples "
                  f"({time.perf_counter() - self.t0:.1f} s)", end="", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.enabled:
            print(file=sys.stderr)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def run_study(study, out, *, backend: str = "local", workers: int | None = None,
              scheduler: str | None = None, chunk: int | None = None, progress: bool = False,
              on_chunk: Callable[[int, int], None] | None = None, client=None) -> RunSummary:
    """Run (or resume) a study into a result folder.

    Parameters
    ----------
    study : Study
        From :func:`stagectl.sweep.load_study`.
    out : str or Path
        Result folder (:mod:`stagectl.sweep.store`); ranges already there are skipped.
    backend : {"local", "dask"}
        Threads in this process, or Dask distributed.
    workers : int, optional
        Threads or ``LocalCluster`` worker processes; default: every core.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``; implies ``dask``).
    chunk : int, optional
        Samples per task and result file (default: the study's ``chunk``).
    progress : bool
        Show a progress bar on stderr.
    on_chunk : callable, optional
        Called as ``on_chunk(start, stop)`` after each chunk is written.
    client : distributed.Client, optional
        An existing Dask client to use (implies ``dask``; left open).

    Returns
    -------
    RunSummary
    """
    if scheduler is not None or client is not None:
        backend = "dask"
    if backend not in BACKENDS:
        raise StagectlInputError(f"--backend {backend!r} is not one of {', '.join(BACKENDS)}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise StagectlInputError(f"--workers {workers!r} must be a whole number >= 1")
    chunk = study.chunk if chunk is None else chunk
    if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
        raise StagectlInputError(f"--chunk {chunk!r} must be a whole number >= 1")
    owned = []                                   # client and cluster this call starts
    if backend == "dask" and client is None and scheduler is not None:
        client, _ = _dask_client(workers, scheduler)          # unreachable: fail before output
        owned.append(client)
    try:
        store = ResultStore(out, study)
        tasks = store.pending(chunk)
        if backend == "dask" and client is None and tasks:
            client, cluster = _dask_client(workers, None)
            owned += [client, cluster]
        done_before = study.samples - sum(b - a for a, b in tasks)
        nworkers = workers or _cores()
        bar = _Progress(study.samples, done_before, progress)
        t0 = time.perf_counter()

        def finished(start, stop, cols):
            store.write(start, stop, cols)
            bar.update(stop - start)
            if on_chunk is not None:
                on_chunk(start, stop)

        try:
            if tasks and backend == "local":
                with _one_blas_thread():
                    _run_local(study, tasks, nworkers, finished)
            elif tasks:
                nworkers = _run_dask(study, tasks, client, finished)
        finally:
            bar.close()
    finally:
        for obj in owned:
            obj.close()
    elapsed = time.perf_counter() - t0
    table, _ = read_results(out)
    status = np.asarray(table.column("status").to_pylist(), dtype=object)
    ok = status == STATUS_OK
    stats = {m: metric_stats(np.asarray(table.column(m).to_numpy(zero_copy_only=False))[ok])
             for m in study.metrics}
    return RunSummary(samples=study.samples, completed=table.num_rows,
                      failed=int(np.count_nonzero(~ok)),
                      computed=sum(b - a for a, b in tasks), elapsed_s=elapsed,
                      backend=backend, workers=nworkers, metrics=stats)


def _run_local(study, tasks, nworkers, finished) -> None:
    # the first chunk alone: it compiles the simulation kernels once, not per thread
    first, rest = tasks[0], tasks[1:]
    finished(*first, evaluate_chunk(study, *first))
    if not rest:
        return
    if nworkers == 1:
        for a, b in rest:
            finished(a, b, evaluate_chunk(study, a, b))
        return
    with ThreadPoolExecutor(nworkers) as pool:
        futures = {pool.submit(evaluate_chunk, study, a, b): (a, b) for a, b in rest}
        try:
            for fut in as_completed(futures):
                a, b = futures[fut]
                finished(a, b, fut.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _dask_client(workers, scheduler):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise StagectlInputError("--backend dask needs dask.distributed: "
                                 "pip install 'stagectl[sweep]'") from None
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError) as exc:
            raise StagectlInputError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    # worker processes start with one BLAS/OpenMP thread (Dask's default environment);
    # their log stays quiet (task errors come back through the futures)
    cluster = LocalCluster(n_workers=workers or _cores(), threads_per_worker=1,
                           processes=True, dashboard_address=":0", silence_logs=logging.CRITICAL)
    return Client(cluster), cluster


def _run_dask(study, tasks, client, finished) -> int:
    from distributed import as_completed as dask_completed

    n = len(client.scheduler_info().get("workers", {}))
    key = study_hash(study)[:12]
    futures = [client.submit(_dask_task, study, a, b, key=f"stagectl-sweep-{key}-{a}-{b}",
                             pure=False) for a, b in tasks]
    try:
        for fut in dask_completed(futures):
            a, b, cols = fut.result()
            finished(a, b, cols)
            fut.release()
    except BaseException:
        client.cancel(futures)
        raise
    return n
