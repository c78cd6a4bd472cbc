"""Study files: what a sweep varies, what it runs and what it collects.

A study is a TOML file::

    [study]
    name = "vcm_x_step"
    kind = "monte_carlo"          # or "grid"
    samples = 2000                # monte_carlo only
    seed = 1
    chunk = 250                   # samples per task and per result file (optional)

    [stage]
    name = "vcm_xy"               # vcm_xy or flexure_xy (see stagectl.sweep.stages)
    model = "path/to/model.toml"  # optional: the bundled model file by default
    axis = "x"

    [controller]                  # stage-specific (vcm_xy: pid or cascade)
    type = "pid"
    kp = 1e4

    [experiment]
    type = "step"
    height = "2mm"

    [parameters.Mr]               # monte_carlo: one table per uncertain parameter
    distribution = "normal"       # normal, uniform or lognormal
    std = "10%"                   # relative ("10%") or absolute (a number in SI, or "2g")

    [grid.r]                      # grid: one table per dimension
    start = "1mm"
    stop = "3mm"
    num = 21                      # or values = [...]

    [metrics]
    collect = ["settling_time_s", "overshoot_pct"]
    worst = { frequency_hz = "min" }   # which end is worst (default "max")

Distributions, about the nominal value ``x0`` of the model (or ``mean``):

- ``normal``: ``x0 + s z`` with ``s`` = ``std`` (relative: ``std * |x0|``);
- ``uniform``: ``x0 + s (2 U - 1)`` with ``s`` = ``spread`` (half-width), or between
  ``low`` and ``high``;
- ``lognormal``: ``x0 exp(sigma z)``, ``sigma`` = the relative ``std`` (``"10%"`` gives
  0.1) or ``std / |x0|`` for an absolute one.

Sample ``i`` draws from its own generator ``numpy.random.default_rng([seed, i])``, one
variate per parameter in file order, so a sample's values do not depend on which
worker, chunk or run computes it.  A grid enumerates the points in row-major order of
the dimensions as written (the last dimension fastest).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import StagectlInputError
from ..units import canonical_unit, parse_quantity

__all__ = ["Study", "Distribution", "GridAxis", "load_study", "parse_study", "bundled_studies",
           "bundled_study_path", "DISTRIBUTIONS", "KINDS", "DEFAULT_CHUNK"]

DISTRIBUTIONS = ("normal", "uniform", "lognormal")
KINDS = ("monte_carlo", "grid")
DEFAULT_CHUNK = 250
_SECTIONS = ("study", "stage", "controller", "experiment", "parameters", "grid", "metrics")


@dataclass(frozen=True)
class Distribution:
    """How one uncertain parameter varies (see the module docstring).

    Attributes
    ----------
    name : str
        Parameter name of the stage.
    kind : {"normal", "uniform", "lognormal"}
        Distribution.
    center : float
        Nominal (or given mean) value [SI].
    scale : float
        Standard deviation (normal), half-width (uniform) [SI], or log-space sigma
        (lognormal) [1].
    """

    name: str
    kind: str
    center: float
    scale: float

    def draw(self, z: float) -> float:
        """The parameter value for a standard variate ``z`` (normal) or ``U`` in [0, 1)."""
        if self.kind == "normal":
            return self.center + self.scale * z
        if self.kind == "uniform":
            return self.center + self.scale * (2.0 * z - 1.0)
        return self.center * math.exp(self.scale * z)


@dataclass(frozen=True)
class GridAxis:
    """One dimension of a design grid: a parameter and its values [SI]."""

    name: str
    values: tuple[float, ...]


@dataclass(frozen=True)
class Study:
    """A validated study (see :func:`load_study`).

    Attributes
    ----------
    name, kind : str
        Study name and ``monte_carlo`` or ``grid``.
    seed : int
        Study seed (Monte Carlo draws).
    samples : int
        Number of samples (for a grid, the number of grid points).
    chunk : int
        Samples per task and per result file.
    stage : dict
        The ``[stage]`` table (``name``, optional ``model``, stage options).
    controller, experiment : dict
        The ``[controller]`` and ``[experiment]`` tables (stage-specific, validated by
        the stage).
    parameters : tuple of Distribution
        Uncertain parameters (Monte Carlo).
    grid : tuple of GridAxis
        Grid dimensions.
    metrics : tuple of str
        Metrics to collect.
    worst : dict
        ``{metric: "max" | "min"}``: which end of a metric is worst.
    source : str
        The study file's text (kept with the results).
    """

    name: str
    kind: str
    seed: int
    samples: int
    chunk: int
    stage: dict
    controller: dict
    experiment: dict
    parameters: tuple[Distribution, ...]
    grid: tuple[GridAxis, ...]
    metrics: tuple[str, ...]
    worst: dict = field(default_factory=dict)
    source: str = ""

    @property
    def parameter_names(self) -> list[str]:
        """The varied parameters, in file order."""
        return [d.name for d in self.parameters] if self.kind == "monte_carlo" \
            else [g.name for g in self.grid]

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(len(g.values) for g in self.grid)

    def sample_values(self, indices) -> dict[str, np.ndarray]:
        """Parameter values of samples ``indices``: ``{name: array}`` [SI].

        Sample ``i`` depends only on ``(seed, i)`` (Monte Carlo) or on ``i`` (grid).

        Parameters
        ----------
        indices : array_like of int
            Sample indices in ``[0, samples)``.
        """
        idx = np.asarray(indices, dtype=np.int64).ravel()
        if idx.size and (idx.min() < 0 or idx.max() >= self.samples):
            raise StagectlInputError(f"sample indices must lie in [0, {self.samples})")
        out = {name: np.empty(idx.size) for name in self.parameter_names}
        if self.kind == "grid":
            coords = np.unravel_index(idx, self.grid_shape)
            for g, c in zip(self.grid, coords):
                out[g.name][:] = np.asarray(g.values)[c]
            return out
        for k, i in enumerate(idx):
            rng = np.random.default_rng([self.seed, int(i)])
            for d in self.parameters:
                z = rng.standard_normal() if d.kind != "uniform" else rng.random()
                out[d.name][k] = d.draw(z)
        return out


def bundled_study_path(name: str) -> Path:
    """Path of a study shipped with the package (``name`` with or without ``.toml``).

    Parameters
    ----------
    name : str
        File name in :mod:`stagectl.sweep.studies`.
    """
    fname = name if name.endswith(".toml") else f"{name}.toml"
    path = Path(str(resources.files("stagectl.sweep") / "studies" / fname))
    if not path.is_file():
        raise StagectlInputError(f"no bundled study '{name}' (have: {', '.join(bundled_studies())})")
    return path


def bundled_studies() -> list[str]:
    """Names of the studies shipped with the package."""
    folder = Path(str(resources.files("stagectl.sweep") / "studies"))
    return sorted(p.stem for p in folder.glob("*.toml"))


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Parameters
    ----------
    path : str or Path
        The TOML file; a bare name such as ``vcm_x_step`` that is not a file picks a
        bundled study.

    Returns
    -------
    Study

    Raises
    ------
    StagectlInputError
        Naming the file and the entry (``parameters.Mr.std``, ``grid.r``, ...) that is
        wrong.
    """
    p = Path(path)
    if not p.is_file():
        if p.suffix not in ("", ".toml") or p.parent != Path("."):
            raise StagectlInputError(f"study file '{path}' does not exist")
        try:
            p = bundled_study_path(p.name)
        except StagectlInputError:
            if not p.suffix:                    # a bare name: only a bundled study
                raise
            raise StagectlInputError(f"study file '{path}' does not exist (nor is it a "
                                     f"bundled study: {', '.join(bundled_studies())})") from None
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise StagectlInputError(f"study file '{p}': cannot read ({exc})") from None
    return parse_study(text, where=str(p), base=p.parent)


def _err(where: str, key: str, msg: str) -> StagectlInputError:
    return StagectlInputError(f"{where}: {key}: {msg}")


def _table(data: Mapping, key: str, where: str, *, required: bool = True) -> dict:
    v = data.get(key)
    if v is None:
        if required:
            raise _err(where, f"[{key}]", "missing table")
        return {}
    if not isinstance(v, dict):
        raise _err(where, key, "must be a table")
    return dict(v)


def _int(v: Any, key: str, where: str, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise _err(where, key, f"{v!r} must be a whole number >= {minimum}")
    return int(v)


def quantity(v: Any, si_unit: str | None, key: str, where: str) -> float:
    """A study value: a number (SI) or a string with a unit (``"2mm"``).

    Parameters
    ----------
    v : number or str
        The TOML value.
    si_unit : str or None
        SI unit the value must convert to (None: a plain number only).
    key, where : str
        Entry name and file, for error messages.
    """
    if isinstance(v, bool):
        raise _err(where, key, f"{v!r} is not a number")
    if isinstance(v, (int, float)):
        x = float(v)
    elif isinstance(v, str) and si_unit is not None:
        try:
            x = parse_quantity(v, si_unit, name=key)
        except StagectlInputError as exc:
            raise StagectlInputError(f"{where}: {exc}") from None
    else:
        raise _err(where, key, f"{v!r} is not a number" + ("" if si_unit is None
                                                             else f" or a {si_unit} quantity"))
    if not math.isfinite(x):
        raise _err(where, key, f"{v!r} is not finite")
    return x


def _spread(v: Any, nominal: float, si_unit: str | None, key: str, where: str):
    """``(value, relative)``: a spread written ``"10%"`` (relative) or absolute."""
    if isinstance(v, str) and v.strip().endswith("%"):
        try:
            frac = float(v.strip()[:-1]) / 100.0
        except ValueError:
            raise _err(where, key, f"cannot read {v!r} as a percentage") from None
        if not math.isfinite(frac):
            raise _err(where, key, f"{v!r} is not finite")
        return frac, True
    return quantity(v, si_unit, key, where), False


def _distribution(name: str, spec: Any, nominal: float, unit: str | None,
                  where: str) -> Distribution:
    key = f"parameters.{name}"
    if not isinstance(spec, dict):
        raise _err(where, key, "must be a table with 'distribution' and its spread")
    kind = spec.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise _err(where, f"{key}.distribution", f"{kind!r} is not one of {', '.join(DISTRIBUTIONS)}")
    allowed = {"normal": {"std", "mean"}, "uniform": {"spread", "low", "high", "mean"},
               "lognormal": {"std", "mean"}}[kind] | {"distribution"}
    extra = sorted(set(spec) - allowed)
    if extra:
        raise _err(where, f"{key}.{extra[0]}", f"unknown entry for a {kind} distribution "
                                                f"(use {', '.join(sorted(allowed - {'distribution'}))})")
    center = quantity(spec["mean"], unit, f"{key}.mean", where) if "mean" in spec else nominal
    if kind == "uniform" and ("low" in spec or "high" in spec):
        if "spread" in spec or "mean" in spec or not ("low" in spec and "high" in spec):
            raise _err(where, key, "give either low and high, or spread (and optional mean)")
        lo = quantity(spec["low"], unit, f"{key}.low", where)
        hi = quantity(spec["high"], unit, f"{key}.high", where)
        if not lo < hi:
            raise _err(where, f"{key}.low", f"low = {lo:g} must be < high = {hi:g}")
        return Distribution(name, kind, 0.5 * (lo + hi), 0.5 * (hi - lo))
    what = "spread" if kind == "uniform" else "std"
    if what not in spec:
        raise _err(where, f"{key}.{what}", "missing")
    s, rel = _spread(spec[what], center, unit, f"{key}.{what}", where)
    label = "standard deviation" if what == "std" else "spread"
    if s < 0:
        raise _err(where, f"{key}.{what}", f"negative {label} {spec[what]!r}")
    if kind == "lognormal":
        if center <= 0:
            raise _err(where, key, f"a lognormal parameter needs a positive centre, not {center:g}")
        scale = s if rel else s / abs(center)
    else:
        scale = s * abs(center) if rel else s
    return Distribution(name, kind, float(center), float(scale))


def _grid_axis(name: str, spec: Any, unit: str | None, where: str) -> GridAxis:
    key = f"grid.{name}"
    if not isinstance(spec, dict):
        raise _err(where, key, "must be a table with values, or start, stop and num")
    if "values" in spec:
        if set(spec) - {"values"}:
            raise _err(where, key, "give either values or start, stop and num")
        vals = spec["values"]
        if not isinstance(vals, list):
            raise _err(where, f"{key}.values", "must be a list")
        values = [quantity(v, unit, f"{key}.values[{i}]", where) for i, v in enumerate(vals)]
    else:
        missing = [k for k in ("start", "stop", "num") if k not in spec]
        if missing:
            raise _err(where, f"{key}.{missing[0]}", "missing (or give values = [...])")
        extra = sorted(set(spec) - {"start", "stop", "num"})
        if extra:
            raise _err(where, f"{key}.{extra[0]}", "unknown entry")
        num = spec["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 0:
            raise _err(where, f"{key}.num", f"{num!r} must be a whole number >= 1")
        a = quantity(spec["start"], unit, f"{key}.start", where)
        b = quantity(spec["stop"], unit, f"{key}.stop", where)
        values = np.linspace(a, b, num).tolist()
    if not values:
        raise _err(where, key, "empty grid (no values)")
    return GridAxis(name, tuple(float(v) for v in values))


def parse_study(text: str, *, where: str = "<study>", base: Path | None = None) -> Study:
    """Validate a study given as TOML text (see :func:`load_study`).

    Parameters
    ----------
    text : str
        TOML source.
    where : str
        Name used in error messages (the file).
    base : Path, optional
        Folder that relative ``stage.model`` and gains paths are resolved against.
    """
    from .stages import get_stage

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StagectlInputError(f"{where}: not valid TOML ({exc})") from None
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise _err(where, f"[{unknown[0]}]", f"unknown section (known: {', '.join(_SECTIONS)})")
    st = _table(data, "study", where)
    extra = sorted(set(st) - {"name", "kind", "samples", "seed", "chunk"})
    if extra:
        raise _err(where, f"study.{extra[0]}", "unknown entry")
    kind = st.get("kind", "monte_carlo")
    if kind not in KINDS:
        raise _err(where, "study.kind", f"{kind!r} is not one of {', '.join(KINDS)}")
    name = st.get("name", Path(where).stem)
    if not isinstance(name, str) or not name:
        raise _err(where, "study.name", "must be a non-empty string")
    seed = _int(st.get("seed", 0), "study.seed", where, 0)
    chunk = _int(st.get("chunk", DEFAULT_CHUNK), "study.chunk", where, 1)

    stage_tab = _table(data, "stage", where)
    stage = get_stage(stage_tab.get("name"), where)
    stage_tab = stage.check_stage(stage_tab, where, base)
    controller = stage.check_controller(_table(data, "controller", where, required=False),
                                        where, base, stage_tab)
    experiment = stage.check_experiment(_table(data, "experiment", where, required=False), where)
    nominal = stage.nominal(stage_tab)

    def known(section: str, pname: str):
        if pname not in nominal:
            raise _err(where, f"{section}.{pname}", f"unknown parameter of stage {stage.name} "
                                                     f"(have: {', '.join(sorted(nominal))})")
        reason = stage.fixed_parameters.get(pname)
        if reason:
            raise _err(where, f"{section}.{pname}", f"cannot vary per sample: {reason}")
        unit = stage.units.get(pname)
        try:
            return canonical_unit(unit) if unit else None
        except StagectlInputError:
            return None

    params: list[Distribution] = []
    grid: list[GridAxis] = []
    ptab = _table(data, "parameters", where, required=False)
    gtab = _table(data, "grid", where, required=False)
    if kind == "monte_carlo":
        if gtab:
            raise _err(where, "[grid]", "a monte_carlo study varies [parameters]; "
                                        "use kind = \"grid\" for a design grid")
        if not ptab:
            raise _err(where, "[parameters]", "a monte_carlo study needs at least one parameter")
        for pname, spec in ptab.items():
            params.append(_distribution(pname, spec, nominal.get(pname, math.nan),
                                        known("parameters", pname), where))
        samples = _int(st.get("samples"), "study.samples", where, 1) if "samples" in st \
            else None
        if samples is None:
            raise _err(where, "study.samples", "missing (number of Monte Carlo samples)")
    else:
        if ptab:
            raise _err(where, "[parameters]", "a grid study varies [grid]; "
                                              "use kind = \"monte_carlo\" for distributions")
        if not gtab:
            raise _err(where, "[grid]", "empty grid (no dimensions)")
        for pname, spec in gtab.items():
            grid.append(_grid_axis(pname, spec, known("grid", pname), where))
        samples = int(np.prod([len(g.values) for g in grid]))
        if "samples" in st and st["samples"] != samples:
            raise _err(where, "study.samples", f"{st['samples']!r} differs from the grid's "
                                               f"{samples} points (leave it out)")

    mt = _table(data, "metrics", where, required=False)
    extra = sorted(set(mt) - {"collect", "worst"})
    if extra:
        raise _err(where, f"metrics.{extra[0]}", "unknown entry (use collect, worst)")
    available = stage.metrics(experiment)
    collect = mt.get("collect", list(available))
    if not isinstance(collect, list) or not collect or not all(isinstance(m, str) for m in collect):
        raise _err(where, "metrics.collect", "must be a non-empty list of metric names")
    for m in collect:
        if m not in available:
            raise _err(where, f"metrics.collect: {m!r}",
                       f"unknown metric (have: {', '.join(available)})")
    if len(set(collect)) != len(collect):
        raise _err(where, "metrics.collect", "lists a metric twice")
    worst = mt.get("worst", {})
    if not isinstance(worst, dict):
        raise _err(where, "metrics.worst", "must be a table {metric = \"max\" | \"min\"}")
    for m, w in worst.items():
        if m not in collect:
            raise _err(where, f"metrics.worst.{m}", "not a collected metric")
        if w not in ("max", "min"):
            raise _err(where, f"metrics.worst.{m}", f"{w!r} must be \"max\" or \"min\"")
    worst = {m: worst.get(m, stage.default_worst.get(m, "max")) for m in collect}
    return Study(name=name, kind=kind, seed=seed, samples=samples, chunk=chunk,
                 stage=stage_tab, controller=controller, experiment=experiment,
                 parameters=tuple(params), grid=tuple(grid), metrics=tuple(collect),
                 worst=worst, source=text)
