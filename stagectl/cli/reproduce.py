"""``stagectl reproduce``: run every paper experiment, print and write the report."""

from __future__ import annotations

import argparse
import json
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


def run(args: argparse.Namespace) -> int:
    out = check_writable_dir(Path(args.out))
    known = experiments()
    modules = [e for e in known if not args.only or any(s in e.name for s in args.only)]
    if not modules:
        names = ", ".join(e.name for e in known)
        raise StagectlInputError(f"--only {' '.join(args.only)} matches no experiment (have: {names})")
    ctx = ExperimentContext(out_dir=out, seed=args.seed, quick=args.quick)
    results = [run_experiment(m, ctx) for m in modules]
    report = markdown_report(results, out_dir=out,
                             header=f"Seed {args.seed}; quick={args.quick}. Every stagectl "
                                    "value was measured in this run.")
    write_atomic(out / "report.md", report)
    values = {r.name: r.values for r in results}
    write_atomic(out / "values.json", json.dumps(to_jsonable(values), indent=2))
    if args.json:
        print(json.dumps(to_jsonable(values)))
    else:
        for r in results:
            print(f"\n== {r.title} ({r.seconds:.1f} s)")
            print(format_table(r.rows))
        print(f"\nreport: {out / 'report.md'}")
    return 0
