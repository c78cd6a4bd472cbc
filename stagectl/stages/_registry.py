"""The registry of stages: a name for each plant a user can ask for.

A stage package (``stagectl.stages.<package>``) defines its parameter schema, plant
factory, controller design and experiments, and announces them through a module
``stage.py`` holding ``STAGES`` (a sequence of :class:`Stage`) and ``EXPERIMENTS``
(a sequence of :class:`Experiment`).  The built-in packages are listed in
:data:`BUILTIN_STAGE_MODULES`; a stage of one's own is added with
:func:`register_stage` from a script, or, for the command line, by naming its module
in the environment variable ``STAGECTL_STAGES`` (comma-separated module names, each
with ``STAGES``/``EXPERIMENTS`` like a built-in ``stage.py``) or in the entry-point
group ``stagectl.stages`` of an installed package.
"""

from __future__ import annotations

import importlib
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from ..errors import StagectlInputError

__all__ = ["Stage", "StepRun", "Experiment", "register_stage", "register_experiment",
           "get_stage", "stage_names", "stages", "experiments", "get_experiment",
           "run_experiment", "sweep_adapters", "BUILTIN_STAGE_MODULES"]

#: Modules announcing the built-in stages, in help and report order.
BUILTIN_STAGE_MODULES = (
    "stagectl.stages.vcm_xy.stage",
    "stagectl.stages.rrr.stage",
    "stagectl.stages.flexure_xy.stage",
    "stagectl.stages.pzt_xy.stage",
)


@dataclass(frozen=True)
class StepRun:
    """A simulated step of a stage's position loop, as :attr:`Stage.step` returns it.

    Attributes
    ----------
    result : stagectl.sim.SimulationResult
        The simulated run.
    position : str
        Name of the measured position signal in ``result`` [m].
    initial, target : float
        Position before the step and commanded position [m].
    drive : str or None
        Name of the drive signal in ``result`` (for the peak drive), if any.
    drive_unit : str
        Unit of the drive signal (``"V"`` by default).
    drive_scale : float
        Factor from the recorded drive signal to ``drive_unit`` (1 by default)
        [``drive_unit`` per unit of the recorded signal].
    t_step : float
        Time of the step [s].
    info : dict
        Extra facts to print (controller, gains label, ...).
    """

    result: Any
    position: str
    initial: float
    target: float
    drive: str | None = None
    drive_unit: str = "V"
    drive_scale: float = 1.0
    t_step: float = 0.0
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Stage:
    """One plant a user can name, with how to load, build and step it.

    Attributes
    ----------
    name : str
        Name on the command line, e.g. ``"vcm-x"`` (lower case, ``-`` separated).
    title : str
        One line saying what it is.
    model : str
        File name of the bundled model file (under ``models/``), e.g. ``"vcm_xy.toml"``.
    load : callable
        ``load(path_or_None) -> (params, ModelFile)``; None loads the bundled file.
    plant : callable
        ``plant(params) -> control.StateSpace`` with named signals (SI units).
    step : callable, optional
        ``step(params, *, model, height, start, duration, gains) -> StepRun``: a step
        of the stage's position loop in the sampled-data simulator; None if the stage
        has no position loop (``stagectl step`` then refuses it).  It may also declare
        ``profile`` (the step command's form, ``stagectl step --profile``) and ``seed``
        (its random input, ``--seed``); ``stagectl step`` passes each only to a step
        that names it in its signature, and refuses the option for another.
    describe : callable, optional
        ``describe(sys) -> dict`` of extra facts for ``stagectl plant`` (e.g. DC gains
        of an integrating plant); the generic DC gain is used when None.
    default_height : float
        Step height used by ``stagectl step`` when none is given [m].
    default_duration : float
        Simulated time of a step when none is given [s].
    default_band : float
        Settling band half-width when none is given [m].
    """

    name: str
    title: str
    model: str
    load: Callable
    plant: Callable
    step: Callable | None = None
    describe: Callable | None = None
    default_height: float = 2e-3
    default_duration: float = 0.25
    default_band: float = 1.5e-6

    def __post_init__(self):
        if not self.name or self.name != self.name.lower() or " " in self.name:
            raise ValueError(f"stage name {self.name!r}: use lower case without spaces")
        for attr in ("load", "plant"):
            if not callable(getattr(self, attr)):
                raise TypeError(f"stage {self.name}: {attr} must be callable")
        if self.step is not None and not callable(self.step):
            raise TypeError(f"stage {self.name}: step must be callable or None")


@dataclass(frozen=True)
class Experiment:
    """One of a paper's experiments: a module with ``TITLE`` and ``run(ctx)``.

    Attributes
    ----------
    name : str
        Short name, the key of ``values.json`` and of ``stagectl reproduce --only``.
    module : str
        Module path; its ``run(ctx)`` returns an :class:`~stagectl.report.ExperimentResult`.
    """

    name: str
    module: str


_STAGES: dict[str, Stage] = {}
_EXPERIMENTS: dict[str, Experiment] = {}
_SWEEP: dict[str, str] = {}
_loaded = False


def register_stage(stage: Stage, *, replace: bool = False) -> Stage:
    """Add ``stage`` to the registry (``replace=True`` to redefine a name).

    Parameters
    ----------
    stage : Stage
        The stage entry.
    replace : bool
        Redefine an existing name.
    """
    if not isinstance(stage, Stage):
        raise TypeError(f"register_stage needs a Stage, got {type(stage).__name__}")
    if stage.name in _STAGES and not replace and _STAGES[stage.name] is not stage:
        raise ValueError(f"stage {stage.name!r} is already registered")
    _STAGES[stage.name] = stage
    return stage


def register_experiment(experiment: Experiment) -> Experiment:
    """Add ``experiment`` to the experiments ``stagectl reproduce`` runs.

    Parameters
    ----------
    experiment : Experiment
        The experiment entry.
    """
    _EXPERIMENTS[experiment.name] = experiment
    return experiment


def _load_module(name: str, where: str) -> None:
    try:
        mod = importlib.import_module(name)
    except ImportError as e:
        raise StagectlInputError(f"{where}: cannot import stage module '{name}': {e}") from None
    for st in getattr(mod, "STAGES", ()):
        register_stage(st, replace=True)
    for ex in getattr(mod, "EXPERIMENTS", ()):
        register_experiment(ex)
    _SWEEP.update(getattr(mod, "SWEEP_ADAPTERS", {}))


def _ensure_loaded() -> None:
    global _loaded
    if _loaded:
        return
    _loaded = True
    for name in BUILTIN_STAGE_MODULES:
        _load_module(name, "stagectl")
    from importlib.metadata import entry_points

    for ep in entry_points(group="stagectl.stages"):
        _load_module(ep.value, f"entry point {ep.name}")
    for name in filter(None, (s.strip() for s in os.environ.get("STAGECTL_STAGES", "").split(","))):
        _load_module(name, "STAGECTL_STAGES")


def stages() -> dict[str, Stage]:
    """All registered stages by name (built-in ones first)."""
    _ensure_loaded()
    return dict(_STAGES)


def stage_names() -> list[str]:
    """Names of the registered stages."""
    return list(stages())


def get_stage(name: str) -> Stage:
    """The stage called ``name``; a clear error listing the known ones otherwise.

    Parameters
    ----------
    name : str
        Stage name (``"vcm-x"``, ``"flexure-xy"``, ...).
    """
    known = stages()
    if name not in known:
        raise StagectlInputError(f"unknown stage '{name}' (known stages: {', '.join(known)})")
    return known[name]


def experiments() -> list[Experiment]:
    """The registered experiments, in report order."""
    _ensure_loaded()
    return list(_EXPERIMENTS.values())


def sweep_adapters() -> dict:
    """The sweep adapters by stage-package name (``stage.py``'s ``SWEEP_ADAPTERS``:
    ``{name: "module:Class"}``), instantiated.

    Returns
    -------
    dict
    """
    _ensure_loaded()
    out = {}
    for name, target in _SWEEP.items():
        mod, cls = target.split(":")
        out[name] = getattr(importlib.import_module(mod), cls)()
    return out


def get_experiment(name: str) -> Experiment:
    """The experiment called ``name``.

    Parameters
    ----------
    name : str
        Experiment name.
    """
    for ex in experiments():
        if ex.name == name:
            return ex
    raise StagectlInputError(f"unknown experiment '{name}' "
                             f"(have: {', '.join(e.name for e in experiments())})")


def run_experiment(experiment: Experiment | str, ctx):
    """Run one experiment (an :class:`Experiment` or its name) in ``ctx``, timing it.

    Parameters
    ----------
    experiment : Experiment or str
        The experiment or its name.
    ctx : stagectl.report.ExperimentContext
        Output folder, seed and problem size.

    Returns
    -------
    stagectl.report.ExperimentResult
    """
    ex = get_experiment(experiment) if isinstance(experiment, str) else experiment
    mod = importlib.import_module(ex.module)
    ctx.progress(f"{mod.TITLE}: start")
    t0 = time.perf_counter()
    res = mod.run(ctx)
    res.seconds = time.perf_counter() - t0
    if ctx.quick:
        from ..report import mark_quick

        mark_quick(res)
    ctx.progress(f"{mod.TITLE}: done in {res.seconds:.1f} s")
    return res
