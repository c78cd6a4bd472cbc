"""One gains file for every controller structure ``stagectl tune`` writes.

A TOML file in the model-file format (every gain an entry with ``value``, ``unit``
and ``source``) plus three tables that are not parameters:

``[meta]``
    ``format = "stagectl-gains"``, ``controller`` (a registered controller structure:
    ``"pid"`` here, others from their stage packages), ``stage``, the plant model file
    and its SHA-256, the solver and its status, when it was written, and the
    structure's text fields;
``[tuning]``
    the objective, the constraints and the scenario set it was tuned for;
``[verified]``
    the metrics measured on the full nonlinear simulator.

:func:`read_gains_file` checks the stage and the controller the caller runs and
names both when they differ.  :func:`write_gains_file` writes atomically.

The file format knows no controller structure of its own but the PID
(:class:`stagectl.params.pid.PidGains`): a structure's entries, units and text fields
are a :class:`GainsFormat` its stage package registers with
:func:`register_gains_format` (the VCM cascade's is in
:mod:`stagectl.stages.vcm_xy.gains_file`).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping
from datetime import datetime, timezone
from pathlib import Path

from ..errors import ModelFileError, StagectlInputError
from ..io import write_atomic
from ..params._loader import read_model_file
from ..units import to_si

__all__ = ["GainsFile", "GainsFormat", "register_gains_format", "gains_format",
           "write_gains_file", "read_gains_file", "is_gains_file", "file_sha256",
           "PID_UNITS", "FORMAT", "STAGES"]

FORMAT = "stagectl-gains"
# names that moved to the VCM stage package, still importable from here
_MOVED = {"CASCADE_UNITS": "stagectl.stages.vcm_xy.gains_file",
          "CASCADE_OPTIONAL": "stagectl.stages.vcm_xy.gains_file",
          "CASCADE_TEXT": "stagectl.stages.vcm_xy.gains_file",
          "cascade_file": "stagectl.stages.vcm_xy.gains_file"}


def __getattr__(name):
    if name == "CONTROLLERS":        # the registered controller structures
        return tuple(_known_controllers())
    if name == "STAGES":             # the registered stages
        return tuple(_known_stages())
    if name in _MOVED:
        import importlib

        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: unit of every PID gains field (:class:`stagectl.params.pid.PidGains`)
PID_UNITS = {"kp": "V/m", "ki": "V/(m*s)", "kd": "V*s/m", "tf": "s", "dt": "s"}


@dataclass(frozen=True)
class GainsFormat:
    """The entries of one controller structure in a gains file.

    Parameters
    ----------
    units : mapping of str to str
        Unit of every numeric gain, in the order the file lists them.
    optional : tuple of str
        Entries a file may lack (written before they existed); absent from the gains.
    text : tuple of str
        Text fields, written to ``[meta]``.
    text_defaults : mapping of str to str
        Text fields always written and read, with the value a file without them means
        (not type-checked when read, as the first gains files wrote them).
    build : callable, optional
        ``build(gains_file)`` -> the structure's gains object
        (:meth:`GainsFile.gains_object`).
    unit_of : callable, optional
        ``unit_of(key, text) -> str``: the unit of an entry whose unit depends on the
        text fields ``text`` (a mapping), e.g. a rate relative to a learnt level in
        one loop structure and a force rate in another; ``units`` when None.  A file
        that wrote ``units[key]`` for such an entry is still read (the value is the
        same number; files before the unit depended on the structure wrote that).
    """

    units: Mapping[str, str]
    optional: tuple = ()
    text: tuple = ()
    text_defaults: Mapping[str, str] = field(default_factory=dict)
    build: Callable[["GainsFile"], Any] | None = None
    unit_of: Callable[[str, Mapping[str, str]], str] | None = None

    def unit(self, key: str, text: Mapping[str, str]) -> str:
        """Unit of entry ``key`` of a file with the text fields ``text``.

        Parameters
        ----------
        key : str
            The entry.
        text : mapping of str to str
            The file's text fields.
        """
        return self.units[key] if self.unit_of is None else self.unit_of(key, text)


def _pid_build(gf: "GainsFile"):
    from ..params.pid import PidGains

    extra = {k: gf.gains[k] for k in ("integral_error_limit",) if k in gf.gains}
    return PidGains(**{k: gf.gains[k] for k in PID_UNITS}, **extra)


#: a PID file may also record the limit of the integrator's input
#: (``DiscretePID(integral_error_limit=)``, 0: none); files written before it lack it
_FORMATS: dict[str, GainsFormat] = {"pid": GainsFormat({**PID_UNITS, "integral_error_limit": "m"},
                                                       optional=("integral_error_limit",),
                                                       build=_pid_build)}


def register_gains_format(controller: str, fmt: GainsFormat) -> None:
    """Register the gains-file entries of the controller structure ``controller``.

    Parameters
    ----------
    controller : str
        The structure's name, as ``[meta] controller`` writes it (``"cascade"``).
    fmt : GainsFormat
        Its entries, units and text fields.
    """
    if not isinstance(fmt, GainsFormat):
        raise StagectlInputError(f"gains format of {controller!r}: not a GainsFormat")
    _FORMATS[controller] = fmt


def gains_format(controller: str) -> GainsFormat:
    """The registered :class:`GainsFormat` of ``controller``.

    The built-in stage packages register theirs when first asked for one.

    Parameters
    ----------
    controller : str
        The controller structure (``"pid"``, ``"cascade"``).

    Raises
    ------
    StagectlInputError
        No stage registers ``controller``.
    """
    if controller not in _FORMATS:
        from ..stages._registry import stages

        stages()                     # the built-in stage packages register their formats
    try:
        return _FORMATS[controller]
    except KeyError:
        raise StagectlInputError(f"gains file: controller {controller!r} unknown (known: "
                                 f"{', '.join(_known_controllers())})") from None


def _known_controllers() -> list[str]:
    from ..stages._registry import stages

    stages()
    return sorted(_FORMATS)


def _known_stages() -> list[str]:
    from ..stages._registry import stage_names

    return stage_names()


@dataclass
class GainsFile:
    """A gains file's content.

    Attributes
    ----------
    controller : str
        A registered controller structure (:func:`gains_format`): ``"pid"``, ``"cascade"``.
    stage : str
        A registered stage (:func:`stagectl.stages.stage_names`; the module's
        ``STAGES`` lists them).
    gains : dict
        ``{field: SI value}`` (plus the structure's text fields, :attr:`GainsFormat.text`).
    meta, tuning, verified : dict
        The non-parameter tables.
    path : Path or None
        Where it was read from.
    """

    controller: str
    stage: str
    gains: dict
    meta: dict = field(default_factory=dict)
    tuning: dict = field(default_factory=dict)
    verified: dict = field(default_factory=dict)
    path: Path | None = None

    def gains_object(self, controller: str | None = None):
        """The gains object of the file's controller structure (its format's ``build``).

        Parameters
        ----------
        controller : str, optional
            The structure the caller expects; a file of another one is an error.
        """
        if controller is not None and self.controller != controller:
            kind = "PID" if controller == "pid" else controller
            raise StagectlInputError(f"{self.path}: a {self.controller} gains file, not a {kind} one")
        fmt = gains_format(self.controller)
        if fmt.build is None:
            raise StagectlInputError(f"{self.path}: the {self.controller} gains format builds "
                                     "no gains object")
        return fmt.build(self)

    def cascade_gains(self):
        """The VCM cascade's gains of a cascade file (``gains_object("cascade")``;
        :func:`stagectl.stages.vcm_xy.gains.cascade_gains`)."""
        return self.gains_object("cascade")

    def pid_gains(self):
        """The :class:`~stagectl.params.pid.PidGains` of a PID file."""
        return self.gains_object("pid")


def file_sha256(path: str | Path) -> str:
    """SHA-256 of a file's bytes (hex).

    Parameters
    ----------
    path : str or Path
        The file.
    """
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        if isinstance(v, float) and not math.isfinite(v):
            return json.dumps(str(v))
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return json.dumps(str(v))            # a JSON string is a valid TOML basic string


def _table(name: str, d: dict) -> list[str]:
    lines = [f"[{name}]"]
    for k, v in d.items():
        if v is None or isinstance(v, dict):
            continue
        if hasattr(v, "item"):
            v = v.item()
        lines.append(f"{k} = {_toml_value(v)}")
    return lines + [""]


def write_gains_file(path: str | Path, gf: GainsFile, *, source: str = "stagectl tune") -> Path:
    """Write ``gf`` to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
        Output file.
    gf : GainsFile
        Content (``meta`` gets ``format``, ``controller``, ``stage`` and a time stamp).
    source : str
        The ``source`` text of every gain entry.
    """
    if gf.stage not in _known_stages():
        raise StagectlInputError(f"gains file: controller {gf.controller!r} / stage {gf.stage!r} "
                                 f"unknown (known stages: {', '.join(_known_stages())})")
    fmt = gains_format(gf.controller)
    meta = {"format": FORMAT, "version": 1, "controller": gf.controller, "stage": gf.stage,
            "written": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), **gf.meta}
    for k in fmt.text:
        if k in fmt.text_defaults:
            meta[k] = gf.gains.get(k, fmt.text_defaults[k])
        elif k in gf.gains:
            meta[k] = gf.gains[k]
    lines = [f"# stagectl gains file: {gf.controller} controller of stage {gf.stage}", ""]
    lines += _table("meta", meta) + _table("tuning", gf.tuning) + _table("verified", gf.verified)
    for k in fmt.units:
        if k not in gf.gains:
            continue
        unit = fmt.unit(k, meta)
        lines += [f"[{k}]", f"value = {float(gf.gains[k])!r}", f"unit = {json.dumps(unit)}",
                  f"source = {json.dumps(source)}", ""]
    return write_atomic(path, "\n".join(lines))


def is_gains_file(path: str | Path) -> bool:
    """Whether ``path`` is a TOML file whose ``[meta]`` says ``format = "stagectl-gains"``.

    Parameters
    ----------
    path : str or Path
        The file.
    """
    try:
        return read_model_file(path, raw_tables=("tuning", "verified")).meta.get("format") == FORMAT
    except StagectlInputError:
        return False


def read_gains_file(path: str | Path, *, stage: str | None = None,
                    controller: str | tuple[str, ...] | None = None) -> GainsFile:
    """Read a gains file; check it is for ``stage`` and (one of) ``controller``.

    Parameters
    ----------
    path : str or Path
        The file.
    stage : str, optional
        The stage the caller runs (``"vcm-x"``...); a file for another one is an error.
    controller : str or tuple of str, optional
        The controller structure(s) the caller can run.

    Raises
    ------
    StagectlInputError
        A missing or malformed file, a wrong stage or controller (the message names
        the file, what it holds and what was asked for).
    """
    model = read_model_file(path, raw_tables=("tuning", "verified"))
    meta = dict(model.meta)
    if meta.get("format") != FORMAT:
        raise ModelFileError(path, "meta.format", f"not a stagectl gains file (expected format = \"{FORMAT}\")")
    ctrl, stg = meta.get("controller"), meta.get("stage")
    try:
        fmt = gains_format(ctrl) if isinstance(ctrl, str) else None
    except StagectlInputError:
        fmt = None
    if fmt is None:
        raise ModelFileError(path, "meta.controller",
                             f"{ctrl!r} is not one of {', '.join(_known_controllers())}")
    if stg not in _known_stages():
        raise ModelFileError(path, "meta.stage",
                             f"{stg!r} is not one of {', '.join(_known_stages())}")
    if stage is not None and stg != stage:
        raise StagectlInputError(f"gains file {path} is for stage {stg} ({ctrl} controller), "
                                 f"not for {stage}: tune {stage} or pick its gains file")
    allowed = (controller,) if isinstance(controller, str) else controller
    if allowed is not None and ctrl not in allowed:
        raise StagectlInputError(f"gains file {path} holds a {ctrl} controller for {stg}; this "
                                 f"command runs the {' or '.join(allowed)} controller")
    gains = {}
    text = {k: meta.get(k, fmt.text_defaults.get(k)) for k in fmt.text}
    for k, listed in fmt.units.items():
        e = model.entries.get(k)
        if e is None and k in fmt.optional:
            continue
        if e is None:
            raise ModelFileError(path, k, "missing")
        unit = fmt.unit(k, text)
        if to_si(1.0, e.unit)[1] != to_si(1.0, unit)[1] and e.unit != listed:
            raise ModelFileError(path, k, f"unit '{e.unit}' is not a {unit} quantity")
        if not math.isfinite(e.si_value):
            raise ModelFileError(path, k, f"value {e.value} is not finite")
        gains[k] = e.si_value
    for k in fmt.text:
        if k in fmt.text_defaults:
            gains[k] = meta.get(k, fmt.text_defaults[k])
        elif k in meta:
            if not isinstance(meta[k], str):
                raise ModelFileError(path, f"meta.{k}", f"{meta[k]!r} is not a text value")
            gains[k] = meta[k]
    return GainsFile(ctrl, stg, gains, meta, dict(model.raw.get("tuning", {})),
                     dict(model.raw.get("verified", {})), Path(path))

