"""Paper-vs-stagectl results: rows, tables, Markdown reports and benchmark CLIs.

Every experiment (each stage's ``experiments``) returns an :class:`ExperimentResult`;
``stagectl reproduce`` collects them into one table and a Markdown report, and each
``benchmarks/*.py`` script prints one with :func:`benchmark_main` (a readable table
by default, one JSON object of its ``values`` with ``--json``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

__all__ = ["Row", "ExperimentResult", "ExperimentContext", "format_table",
           "markdown_report", "benchmark_main", "to_jsonable", "mark_quick", "QUICK_NOTE",
           "progress_line"]

#: What a row of a quick run says instead of a verdict.
QUICK_NOTE = "quick mode (reduced problem size): not comparable with the paper"


@dataclass
class Row:
    """One line of a paper-vs-stagectl table.

    Attributes
    ----------
    quantity : str
        What is compared (with the condition, e.g. "X 2 mm step settling (±1.5 µm)").
    paper : float, str or None
        The paper's (or baseline's) value, in ``unit``; None when there is none.
    stagectl : float or str
        The value measured in this run, in ``unit``.
    unit : str
        Display unit.
    target : str
        The acceptance criterion in words ("<= 75", "within 5 %"), or "".
    met : bool or None
        Whether ``stagectl`` meets ``target`` (None: no target).
    note : str
        Anything a reader needs (which assumption drives a miss, ...).
    """

    quantity: str
    paper: Any
    stagectl: Any
    unit: str = ""
    target: str = ""
    met: bool | None = None
    note: str = ""


@dataclass
class ExperimentResult:
    """What one experiment produced: table rows, machine-readable values, plots."""

    name: str
    title: str
    rows: list[Row] = field(default_factory=list)
    values: dict[str, Any] = field(default_factory=dict)
    plots: list[Path] = field(default_factory=list)
    notes: str = ""
    seconds: float = 0.0
    quick: bool = False


@dataclass
class ExperimentContext:
    """Where an experiment writes and how it reports progress.

    Attributes
    ----------
    out_dir : Path or None
        Folder for figures; None means do not write figures.
    seed : int
        Seed for every ``numpy.random.Generator`` the experiment creates.
    quick : bool
        Smaller problem sizes (used by tests).
    verbose : bool
        Print progress lines to stderr.
    """

    out_dir: Path | None = None
    seed: int = 20141
    quick: bool = False
    verbose: bool = True
    _t0: float = field(default_factory=time.perf_counter)

    def progress(self, message: str) -> None:
        """Report a progress line with the elapsed time (:func:`progress_line`).

        Parameters
        ----------
        message : str
            What is being done.
        """
        if self.verbose:
            progress_line(f"[{time.perf_counter() - self._t0:7.1f} s] {message}")

    def plot_path(self, name: str) -> Path | None:
        """Path for a figure named ``name`` (PNG), or None if figures are off."""
        if self.out_dir is None:
            return None
        self.out_dir.mkdir(parents=True, exist_ok=True)
        return self.out_dir / name


def progress_line(message: str) -> None:
    """One progress line: through the ``stagectl`` logger (level INFO) when the
    application configured it (the command line does: ``-q`` silences it, ``-v``
    adds debug detail), else on stderr.

    Parameters
    ----------
    message : str
        The line.
    """
    import logging

    log = logging.getLogger("stagectl.progress")
    if log.hasHandlers():
        log.info(message)
    else:
        print(message, file=sys.stderr, flush=True)


def mark_quick(res: "ExperimentResult") -> "ExperimentResult":
    """Mark every row of a quick run that has a paper value as not comparable.

    The verdict (``met``) is dropped and the note says why; the measured value stays.

    Parameters
    ----------
    res : ExperimentResult
        The result of an experiment run with ``quick=True``; changed in place.

    Returns
    -------
    ExperimentResult
        ``res``.
    """
    for r in res.rows:
        if r.paper is not None and QUICK_NOTE not in r.note:
            r.met = None
            r.note = QUICK_NOTE + (f"; {r.note}" if r.note else "")
    res.quick = True
    return res


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "no value (see note)" if math.isnan(v) else str(v)
        if v != 0 and (abs(v) >= 1e5 or abs(v) < 1e-3):
            return f"{v:.4g}"
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def format_table(rows: list[Row]) -> str:
    """A fixed-width text table of rows."""
    head = ("quantity", "paper", "stagectl", "unit", "target", "met", "note")
    cells = [head] + [(r.quantity, _fmt(r.paper), _fmt(r.stagectl), r.unit, r.target,
                       "" if r.met is None else ("yes" if r.met else "NO"), r.note) for r in rows]
    widths = [max(len(c[i]) for c in cells) for i in range(len(head) - 1)]
    lines = []
    for k, c in enumerate(cells):
        lines.append("  ".join(s.ljust(w) for s, w in zip(c[:-1], widths)) + ("  " + c[-1] if c[-1] else ""))
        if k == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _md_escape(s: str) -> str:
    return s.replace("|", "\\|")


def markdown_report(results: list[ExperimentResult], *, out_dir: Path | None = None,
                    header: str = "") -> str:
    """A Markdown report: one section per experiment with its table and plots."""
    lines = ["# stagectl reproduce report", ""]
    if header:
        lines += [header, ""]
    quick = [(res.title, r.quantity) for res in results if res.quick for r in res.rows
             if r.paper is not None]
    if quick:
        lines += [f"**Quick mode**: {len(quick)} rows ran with reduced problem sizes and are "
                  "not comparable with the papers (marked in their notes).", ""]
    for res in results:
        lines += [f"## {res.title}", "", f"Run time: {res.seconds:.1f} s", ""]
        lines += ["| quantity | paper | stagectl | unit | target | met | note |",
                  "|---|---|---|---|---|---|---|"]
        for r in res.rows:
            met = "" if r.met is None else ("yes" if r.met else "**no**")
            lines.append("| " + " | ".join(_md_escape(x) for x in (
                r.quantity, _fmt(r.paper), _fmt(r.stagectl), r.unit, r.target, met, r.note)) + " |")
        lines.append("")
        if res.notes:
            lines += [res.notes, ""]
        for p in res.plots:
            rel = p.relative_to(out_dir) if out_dir is not None and p.is_relative_to(out_dir) else p
            lines += [f"![{p.stem}]({rel.as_posix()})", ""]
    return "\n".join(lines)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays and paths for ``json.dumps``."""
    import numpy as np

    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def benchmark_main(run: Callable[[ExperimentContext], ExperimentResult],
                   argv: list[str] | None = None, *, description: str = "") -> int:
    """Command line of a ``benchmarks/*.py`` script.

    Prints the result table (default) or one JSON object of ``values`` (``--json``);
    ``--plots DIR`` writes the figures, ``--quick`` runs the smaller version.
    """
    import os

    os.environ.setdefault("MPLBACKEND", "Agg")          # a script's figures go to files
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--json", action="store_true", help="print one JSON object of the figures")
    ap.add_argument("--plots", metavar="DIR", help="write the figures (PNG) into DIR")
    ap.add_argument("--quick", action="store_true", help="smaller problem sizes")
    ap.add_argument("--seed", type=int, default=20141, help="random seed (default 20141)")
    args = ap.parse_args(argv)
    if args.seed < 0:
        ap.error(f"--seed {args.seed} must be >= 0")
    ctx = ExperimentContext(out_dir=Path(args.plots) if args.plots else None, seed=args.seed,
                            quick=args.quick, verbose=not args.json)
    t0 = time.perf_counter()
    res = run(ctx)
    res.seconds = time.perf_counter() - t0
    if args.quick:
        mark_quick(res)
    if args.json:
        print(json.dumps(to_jsonable(res.values)))
    else:
        print(f"{res.title}\n")
        print(format_table(res.rows))
        if res.notes:
            print("\n" + res.notes)
        print(f"\n({res.seconds:.1f} s)")
    return 0
