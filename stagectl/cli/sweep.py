"""``stagectl sweep``: Monte Carlo robustness studies and design sweeps.

- ``stagectl sweep run STUDY.toml --out DIR [--backend local|dask] [--workers N]
  [--scheduler tcp://HOST:PORT] [--chunk N] [--json]``: runs (or resumes) the study
  into ``DIR`` (Parquet, one row per sample) and prints samples, completed, failed,
  elapsed time and per metric p50 / p95 / max.  ``STUDY`` may name a bundled study
  (``vcm_x_step``, ``flexure_grid``).
- ``stagectl sweep summary DIR [--json] [--plot DIR]``: percentiles, worst samples,
  sensitivities (and plots) of a finished or partial result.
- ``stagectl sweep list``: the bundled studies.
"""

from __future__ import annotations

import argparse

from ._common import count_type, print_json

__all__ = ["register"]


def register(sub) -> None:
    p = sub.add_parser("sweep", help="Monte Carlo robustness studies and design sweeps",
                       description="Run a study file (TOML) over many samples, locally on "
                                   "every core or on Dask, and summarise the results.")
    s = p.add_subparsers(dest="sweep_command", metavar="ACTION")
    s.required = True
    r = s.add_parser("run", help="run or resume a study into a result folder")
    r.add_argument("study", metavar="STUDY.toml", help="study file, or a bundled study's name")
    r.add_argument("--out", required=True, metavar="DIR", help="result folder (resumed if present)")
    r.add_argument("--backend", choices=("local", "dask"), default="local",
                   help="threads on this machine (default) or Dask distributed")
    r.add_argument("--workers", type=count_type(1024, "threads or processes of one run"),
                   metavar="N",
                   help="threads or LocalCluster workers (default: every core)")
    r.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler, e.g. tcp://host:8786 (implies --backend dask)")
    r.add_argument("--chunk", type=count_type(100000, "samples held in memory per task"),
                   metavar="N",
                   help="samples per task and result file (default: the study's)")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=run)
    m = s.add_parser("summary", help="statistics of a result folder")
    m.add_argument("dir", metavar="DIR", help="result folder of 'sweep run'")
    m.add_argument("--json", action="store_true", help="print one JSON object")
    m.add_argument("--plot", metavar="DIR", help="write histograms, sensitivities, grid maps")
    m.add_argument("--worst", type=count_type(1000, "rows printed per metric"), default=5, help="worst samples per metric")
    m.set_defaults(func=summary)
    ls = s.add_parser("list", help="the bundled example studies")
    ls.set_defaults(func=list_studies)


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.5g}"


def run(args: argparse.Namespace) -> int:
    from ..io import check_writable_dir
    from ..sweep import load_study, run_study

    study = load_study(args.study)
    check_writable_dir(args.out)
    res = run_study(study, args.out, backend=args.backend, workers=args.workers,
                    scheduler=args.scheduler, chunk=args.chunk, progress=True)
    out = {"study": study.name, **res.to_dict(), "out": args.out}
    if args.json:
        print_json(out)
        return 0
    print(f"study {study.name} ({study.kind}): {res.samples} samples, {res.completed} completed "
          f"({res.computed} this run), {res.failed} failed, {res.elapsed_s:.1f} s "
          f"on {res.backend} x{res.workers}")
    # percentiles over the samples with a value (a step that never settled has no
    # settling time): the last column says how many
    print(f"  {'metric':32s} {'p50':>12s} {'p95':>12s} {'max':>12s} {'of samples':>11s}")
    for name, st in res.metrics.items():
        print(f"  {name:32s} {_fmt(st['p50']):>12s} {_fmt(st['p95']):>12s} {_fmt(st['max']):>12s} "
              f"{st['n']:>11d}")
    print(f"  results: {args.out}")
    return 0


def summary(args: argparse.Namespace) -> int:
    from ..sweep import plot_summary, summarize

    s = summarize(args.dir, worst=args.worst)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        s["plots"] = [str(p) for p in plot_summary(args.dir, args.plot)]
    if args.json:
        print_json(s)
        return 0
    print(f"study {s['study']} ({s['kind']}): {s['completed']} of {s['samples']} samples, "
          f"{s['ok']} ok, {s['failed']} failed")
    for reason, n in sorted(s["reasons"].items(), key=lambda kv: -kv[1])[:5]:
        print(f"  {n:6d} x {reason}")
    print(f"  {'metric':32s} {'p5':>11s} {'p50':>11s} {'p95':>11s} {'max':>11s} {'missing':>8s}")
    for name, st in s["metrics"].items():
        print(f"  {name:32s} {_fmt(st.get('p5')):>11s} {_fmt(st['p50']):>11s} "
              f"{_fmt(st['p95']):>11s} {_fmt(st['max']):>11s} {st['missing']:8d}")
    for name, rows in s["worst"].items():
        if rows:
            w = rows[0]
            pars = ", ".join(f"{k}={v:.4g}" for k, v in w["parameters"].items())
            print(f"  worst {name}: {w['value']:.5g} at sample {w['index']} ({pars})")
    for name, sens in s["sensitivity"].items():
        ranked = sorted(((abs(v["spearman"]), k, v["spearman"]) for k, v in sens.items()
                         if v["spearman"] == v["spearman"]), reverse=True)[:3]
        if ranked:
            print(f"  sensitivity of {name}: " +
                  ", ".join(f"{k} {rho:+.2f}" for _, k, rho in ranked) + " (Spearman)")
    for p in s.get("plots", []):
        print(f"  plot: {p}")
    return 0


def list_studies(args: argparse.Namespace) -> int:
    from ..sweep import bundled_studies, bundled_study_path

    for name in bundled_studies():
        print(f"{name:20s} {bundled_study_path(name)}")
    return 0
