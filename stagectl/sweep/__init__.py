"""Monte Carlo robustness studies and design sweeps, on local cores or Dask.

- :func:`load_study`: a study file (TOML) - uncertain parameters and their
  distributions, or a design grid; the stage, controller and experiment; the metrics
  (:mod:`stagectl.sweep.study`).
- :func:`run_study`: runs (or resumes) it chunk by chunk into a folder of Parquet files,
  one row per sample (:mod:`stagectl.sweep.runner`, :mod:`stagectl.sweep.store`).
- :func:`read_results`, :func:`summarize`: the table, percentiles, worst samples,
  sensitivities and plots (:mod:`stagectl.sweep.summary`).

Example studies ship in ``stagectl/sweep/studies`` (:func:`bundled_studies`).
"""

from .runner import BACKENDS, RunSummary, evaluate_chunk, run_study
from .store import ResultStore, read_results, same_rows
from .study import Study, bundled_studies, bundled_study_path, load_study, parse_study
from .summary import plot_summary, summarize

__all__ = ["Study", "load_study", "parse_study", "bundled_studies", "bundled_study_path",
           "run_study", "evaluate_chunk", "RunSummary", "BACKENDS", "ResultStore",
           "read_results", "same_rows", "summarize", "plot_summary"]
