"""``stagectl reproduce``: run every paper experiment, print and write the report."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from ..stages import experiments, run_experiment
from ..errors import StagectlInputError
from ..io import check_writable_dir, write_atomic
from ..report import ExperimentContext, format_table, markdown_report, to_jsonable
from ._common import seed_int

__all__ = ["register", "run"]


def register(sub) -> None:
    p = sub.add_parser("reproduce", help="run the papers' experiments; write figures and a report",
                       description="Run every paper experiment, print paper vs stagectl "
                                   "values and write PNG figures and report.md into --out.")
    p.add_argument("--out", default="stagectl-output", help="output folder (default: stagectl-output)")
    p.add_argument("--only", action="append", metavar="NAME",
                   help="run only experiments whose name contains NAME (repeatable; e.g. vcm_paper)")
    p.add_argument("--quick", action="store_true", help="smaller problem sizes")
    p.add_argument("--seed", type=seed_int, default=20141, help="random seed (default 20141)")
    p.add_argument("--json", action="store_true", help="print the values as one JSON object")
    p.set_defaults(func=run)


MANIFEST = "manifest.json"
LOCK = ".stagectl-reproduce.lock"


def _lock(out: Path) -> Path:
    """Take the output folder for this run; a second run into it is refused."""
    lock = out / LOCK
    out.mkdir(parents=True, exist_ok=True)
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        try:
            pid = int(lock.read_text().strip() or 0)
            os.kill(pid, 0)                   # still running
        except (ValueError, ProcessLookupError, PermissionError):
            lock.unlink(missing_ok=True)      # left by a run that died: take it over
            return _lock(out)
        raise StagectlInputError(f"--out {out}: another stagectl reproduce (pid {pid}) is "
                                 "writing there; wait for it or choose another folder") from None
    with os.fdopen(fd, "w") as fh:
        fh.write(str(os.getpid()))
    return lock


def _manifest(out: Path, args, names, files, complete: bool) -> None:
    from .. import __version__

    write_atomic(out / MANIFEST, json.dumps({
        "stagectl_version": __version__, "seed": args.seed, "quick": args.quick,
        "experiments": names, "complete": complete,
        "files": sorted(str(Path(f).relative_to(out)) if Path(f).is_relative_to(out) else str(f)
                        for f in files)}, indent=2))


def console_text(results) -> str:
    """The experiments' tables as ``reproduce`` prints them; an experiment with no rows
    (skipped: an optional extra missing) prints its notes, which say why."""
    lines = []
    for r in results:
        lines += [f"\n== {r.title} ({r.seconds:.1f} s)", format_table(r.rows)]
        if not r.rows and r.notes:
            lines.append(r.notes)
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    out = check_writable_dir(Path(args.out))
    known = experiments()
    modules = [e for e in known if not args.only or any(s in e.name for s in args.only)]
    if not modules:
        names = ", ".join(e.name for e in known)
        raise StagectlInputError(f"--only {' '.join(args.only)} matches no experiment (have: {names})")
    lock = _lock(out)
    try:
        names = [m.name for m in modules]
        # the old report and values go first: a folder never shows a report of another run
        for stale in ("report.md", "values.json"):
            (out / stale).unlink(missing_ok=True)
        _manifest(out, args, names, [], complete=False)
        ctx = ExperimentContext(out_dir=out, seed=args.seed, quick=args.quick)
        results = [run_experiment(m, ctx) for m in modules]
        report = markdown_report(results, out_dir=out,
                                 header=f"Seed {args.seed}; quick={args.quick}. Every stagectl "
                                        "value was measured in this run.")
        write_atomic(out / "report.md", report)
        values = {r.name: r.values for r in results}
        write_atomic(out / "values.json", json.dumps(to_jsonable(values), indent=2))
        files = [out / "report.md", out / "values.json"] + [p for r in results for p in r.plots]
        _manifest(out, args, names, files, complete=True)
    finally:
        lock.unlink(missing_ok=True)
    if args.json:
        print(json.dumps(to_jsonable(values)))
    else:
        print(console_text(results))
        print(f"\nreport: {out / 'report.md'}")
    return 0
