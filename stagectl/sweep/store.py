"""Result folders of a sweep: one Parquet file per chunk, keyed by its sample range.

Layout of ``DIR``::

    DIR/study.toml                  the study as run (its text)
    DIR/meta.json                   study name, kind, samples, parameters, metrics, hash
    DIR/chunks/part-000000000-000000250.parquet   samples [0, 250)

Each chunk file holds one row per sample: ``index``, the varied parameters [SI], the
metrics, ``status`` (``ok``, ``failed``, ``unstable``) and ``reason``.  A chunk file is
written atomically (temporary file and rename) under its range, so a chunk computed
twice (a task rerun after a lost worker) replaces itself with the same rows, and a run
that stops leaves only complete chunks: resuming computes the ranges not yet on disk.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np

from ..errors import StagectlInputError
from ..io import write_atomic

__all__ = ["ResultStore", "read_results", "study_hash", "same_rows"]

_PART = re.compile(r"^part-(\d{9})-(\d{9})\.parquet$")


def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise StagectlInputError("sweep results need pyarrow: pip install 'stagectl[sweep]'") from None
    return pa, pq


def study_hash(study) -> str:
    """SHA-256 of what determines a study's rows: its text, sample count and model file.

    Parameters
    ----------
    study : Study
        The study.
    """
    h = hashlib.sha256(study.source.encode("utf-8"))
    h.update(f"\nsamples={study.samples}\n".encode())
    model = study.stage.get("model")
    if model:
        h.update(Path(model).read_bytes())
    return h.hexdigest()


class ResultStore:
    """The result folder of one study.

    Parameters
    ----------
    folder : str or Path
        Output folder (created).
    study : Study
        The study whose results live there; a folder holding another study's results
        is refused.
    """

    def __init__(self, folder, study):
        self.folder = Path(folder)
        self.study = study
        self.chunks = self.folder / "chunks"
        from .stages import get_stage

        units = get_stage(study.stage["name"]).units
        meta = {"name": study.name, "kind": study.kind, "samples": study.samples,
                "parameters": study.parameter_names,
                "units": {p: units.get(p, "") for p in study.parameter_names},
                "metrics": list(study.metrics),
                "worst": study.worst, "grid_shape": list(study.grid_shape),
                "study_sha256": study_hash(study)}
        mpath = self.folder / "meta.json"
        if mpath.is_file():
            try:
                old = json.loads(mpath.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise StagectlInputError(f"{mpath}: unreadable ({exc})") from None
            if old.get("study_sha256") != meta["study_sha256"]:
                raise StagectlInputError(f"--out {self.folder}: holds the results of another study "
                                         f"('{old.get('name')}'); choose an empty folder")
        else:
            write_atomic(self.folder / "study.toml", study.source)
            write_atomic(mpath, json.dumps(meta, indent=2) + "\n")
        self.chunks.mkdir(parents=True, exist_ok=True)

    def done_ranges(self) -> list[tuple[int, int]]:
        """Sample ranges ``[start, stop)`` already on disk, sorted."""
        return _ranges(self.chunks)

    def pending(self, chunk: int) -> list[tuple[int, int]]:
        """Ranges still to compute, cut into pieces of at most ``chunk`` samples.

        Parameters
        ----------
        chunk : int
            Samples per task.
        """
        todo, pos = [], 0
        for a, b in self.done_ranges() + [(self.study.samples, self.study.samples)]:
            while pos < a:
                stop = min(a, pos + chunk)
                todo.append((pos, stop))
                pos = stop
            pos = max(pos, b)
        return todo

    def write(self, start: int, stop: int, columns: dict) -> Path:
        """Write the rows of samples ``[start, stop)`` atomically.

        Parameters
        ----------
        start, stop : int
            The chunk's sample range.
        columns : dict
            ``index``, parameters, metrics, ``status``, ``reason`` (equal lengths).
        """
        pa, pq = _pa()
        idx = np.asarray(columns["index"])
        if idx.size != stop - start or np.any(idx != np.arange(start, stop)):
            raise ValueError(f"chunk [{start}, {stop}) holds indices {idx[:3]}...")
        table = pa.table({k: (pa.array(v, type=pa.string()) if k in ("status", "reason")
                              else pa.array(np.asarray(v)))
                          for k, v in columns.items()})
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink)
        return write_atomic(self.chunks / f"part-{start:09d}-{stop:09d}.parquet",
                            sink.getvalue().to_pybytes())


def _ranges(chunks: Path) -> list[tuple[int, int]]:
    out = []
    if chunks.is_dir():
        for p in chunks.iterdir():
            m = _PART.match(p.name)
            if m:
                out.append((int(m.group(1)), int(m.group(2))))
    return sorted(out)


def read_results(folder):
    """All rows on disk of a (finished or partial) result folder, sorted by index.

    Parameters
    ----------
    folder : str or Path
        A folder written by :func:`stagectl.sweep.run_study`.

    Returns
    -------
    (pyarrow.Table, dict)
        The rows and the folder's ``meta.json``.
    """
    pa, pq = _pa()
    folder = Path(folder)
    mpath = folder / "meta.json"
    if not mpath.is_file():
        raise StagectlInputError(f"'{folder}' is not a sweep result folder (no meta.json)")
    try:
        meta = json.loads(mpath.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise StagectlInputError(f"{mpath}: unreadable ({exc})") from None
    ranges = _ranges(folder / "chunks")
    for (a0, b0), (a1, b1) in zip(ranges, ranges[1:]):
        if a1 < b0:
            raise StagectlInputError(f"{folder}: chunks [{a0}, {b0}) and [{a1}, {b1}) overlap")
    tables = [pq.read_table(folder / "chunks" / f"part-{a:09d}-{b:09d}.parquet") for a, b in ranges]
    if not tables:
        cols = ["index", *meta["parameters"], *meta["metrics"], "status", "reason"]
        types = [pa.int64()] + [pa.float64()] * (len(cols) - 3) + [pa.string(), pa.string()]
        return pa.table({c: pa.array([], type=t) for c, t in zip(cols, types)}), meta
    return pa.concat_tables(tables), meta


def same_rows(a, b) -> bool:
    """Whether two result tables hold the same rows, bit for bit (NaN equal to NaN).

    Parameters
    ----------
    a, b : pyarrow.Table
        Tables from :func:`read_results`.
    """
    if a.schema != b.schema or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        x = a.column(name).to_numpy(zero_copy_only=False)
        y = b.column(name).to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":
            # same bits: NaN matches NaN, and -0.0 differs from 0.0
            if not np.array_equal(x.view(np.int64), y.view(np.int64)):
                return False
        elif not np.array_equal(x, y):
            return False
    return True
