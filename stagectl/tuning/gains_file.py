"""One gains file for every controller structure ``stagectl tune`` writes.

A TOML file in the model-file format (every gain an entry with ``value``, ``unit``
and ``source``) plus three tables that are not parameters:

``[meta]``
    ``format = "stagectl-gains"``, ``controller`` (``"cascade"`` or ``"pid"``),
    ``stage`` (``"vcm-x"``, ``"vcm-y"``, ``"pzt-xy"``), the plant model file and its
    SHA-256, the solver and its status, when it was written;
``[tuning]``
    the objective, the constraints and the scenario set it was tuned for;
``[verified]``
    the metrics measured on the full nonlinear simulator.

:func:`read_gains_file` checks the stage and the controller the caller runs and
names both when they differ.  :func:`write_gains_file` writes atomically.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from ..errors import ModelFileError, StagectlInputError
from ..io import write_atomic
from ..params._loader import read_model_file
from ..units import to_si

__all__ = ["GainsFile", "write_gains_file", "read_gains_file", "is_gains_file", "file_sha256",
           "cascade_file",
           "CASCADE_UNITS", "CASCADE_OPTIONAL", "CASCADE_TEXT", "PID_UNITS", "FORMAT", "STAGES",
           "CONTROLLERS"]

FORMAT = "stagectl-gains"
STAGES = ("vcm-x", "vcm-y", "pzt-xy")
CONTROLLERS = ("cascade", "pid")

#: unit of every numeric :class:`~stagectl.stages.vcm_xy.cascade.CascadeGains` field
CASCADE_UNITS = {
    "Ka": "V/(m/s^2)", "KF": "V", "Kv": "V*s/m", "Kv0": "1", "Kv1": "1", "Kp": "V/m",
    "KI": "V/(m*s)", "Ki": "A/V", "Kcp": "V/A", "Kci": "V/(A*s)", "position_rate": "Hz",
    "current_rate": "Hz", "velocity_filter": "s", "I_max": "A", "u_max": "V",
    "friction_linear_zone": "m/s", "feedforward_lead": "s", "Kb_ff": "V*s/m",
    "stribeck_velocity": "m/s", "static_ratio": "1", "Kpc": "V/m", "move_time": "s",
    "profile_voltage": "V", "U_supply": "V",
    "force_psd": "N^2*s", "disturbance_psd": "N^2/s", "coil_velocity_var": "(m/s)^2",
    "breakaway_rate": "N/s", "stick_velocity": "m/s", "stick_band": "m",
}
#: the in-loop observer's entries: optional when reading (files written before the
#: observer was tunable run without it)
CASCADE_OPTIONAL = ("force_psd", "disturbance_psd", "coil_velocity_var", "breakaway_rate",
                    "stick_velocity", "stick_band")
#: text fields of the cascade, written to ``[meta]`` (estimators, observer form, stiction)
CASCADE_TEXT = ("velocity_feedback", "velocity_estimator", "friction_compensation",
                "observer_form", "disturbance_model", "stiction")
#: unit of every PID gains field (:class:`stagectl.params.pid.PidGains`)
PID_UNITS = {"kp": "V/m", "ki": "V/(m*s)", "kd": "V*s/m", "tf": "s", "dt": "s"}


@dataclass
class GainsFile:
    """A gains file's content.

    Attributes
    ----------
    controller : str
        ``"cascade"`` or ``"pid"``.
    stage : str
        ``"vcm-x"``, ``"vcm-y"`` or ``"pzt-xy"``.
    gains : dict
        ``{field: SI value}`` (plus the text fields :data:`CASCADE_TEXT` for the cascade).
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

    def cascade_gains(self):
        """The :class:`~stagectl.stages.vcm_xy.cascade.CascadeGains` of a cascade file."""
        from ..stages.vcm_xy.cascade import CascadeGains

        if self.controller != "cascade":
            raise StagectlInputError(f"{self.path}: a {self.controller} gains file, not a cascade one")
        return CascadeGains(**self.gains, label=f"gains from {self.path or 'gains file'}")

    def pid_gains(self):
        """The :class:`~stagectl.params.pid.PidGains` of a PID file."""
        from ..params.pid import PidGains

        if self.controller != "pid":
            raise StagectlInputError(f"{self.path}: a {self.controller} gains file, not a PID one")
        return PidGains(**{k: self.gains[k] for k in PID_UNITS})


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
    if gf.controller not in CONTROLLERS or gf.stage not in STAGES:
        raise StagectlInputError(f"gains file: controller {gf.controller!r} / stage {gf.stage!r} unknown")
    units = CASCADE_UNITS if gf.controller == "cascade" else PID_UNITS
    meta = {"format": FORMAT, "version": 1, "controller": gf.controller, "stage": gf.stage,
            "written": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), **gf.meta}
    if gf.controller == "cascade":
        meta["velocity_feedback"] = gf.gains.get("velocity_feedback", "encoder")
        meta.update({k: gf.gains[k] for k in CASCADE_TEXT[1:] if k in gf.gains})
    lines = [f"# stagectl gains file: {gf.controller} controller of stage {gf.stage}", ""]
    lines += _table("meta", meta) + _table("tuning", gf.tuning) + _table("verified", gf.verified)
    for k, unit in units.items():
        if k not in gf.gains:
            continue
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
    if ctrl not in CONTROLLERS:
        raise ModelFileError(path, "meta.controller", f"{ctrl!r} is not one of {', '.join(CONTROLLERS)}")
    if stg not in STAGES:
        raise ModelFileError(path, "meta.stage", f"{stg!r} is not one of {', '.join(STAGES)}")
    if stage is not None and stg != stage:
        raise StagectlInputError(f"gains file {path} is for stage {stg} ({ctrl} controller), "
                                 f"not for {stage}: tune {stage} or pick its gains file")
    allowed = (controller,) if isinstance(controller, str) else controller
    if allowed is not None and ctrl not in allowed:
        raise StagectlInputError(f"gains file {path} holds a {ctrl} controller for {stg}; this "
                                 f"command runs the {' or '.join(allowed)} controller")
    units = CASCADE_UNITS if ctrl == "cascade" else PID_UNITS
    gains = {}
    for k, unit in units.items():
        e = model.entries.get(k)
        if e is None and ctrl == "cascade" and k in CASCADE_OPTIONAL:
            continue
        if e is None:
            raise ModelFileError(path, k, "missing")
        if to_si(1.0, e.unit)[1] != to_si(1.0, unit)[1]:
            raise ModelFileError(path, k, f"unit '{e.unit}' is not a {unit} quantity")
        if not math.isfinite(e.si_value):
            raise ModelFileError(path, k, f"value {e.value} is not finite")
        gains[k] = e.si_value
    if ctrl == "cascade":
        gains["velocity_feedback"] = meta.get("velocity_feedback", "encoder")
        for k in CASCADE_TEXT[1:]:
            if k in meta:
                if not isinstance(meta[k], str):
                    raise ModelFileError(path, f"meta.{k}", f"{meta[k]!r} is not a text value")
                gains[k] = meta[k]
    return GainsFile(ctrl, stg, gains, meta, dict(model.raw.get("tuning", {})),
                     dict(model.raw.get("verified", {})), Path(path))


def cascade_file(gains, stage: str, *, meta=None, tuning=None, verified=None) -> GainsFile:
    """A :class:`GainsFile` of :class:`~stagectl.stages.vcm_xy.cascade.CascadeGains` ``gains``.

    Parameters
    ----------
    gains : CascadeGains
        The gains.
    stage : str
        ``"vcm-x"`` or ``"vcm-y"``.
    meta, tuning, verified : dict, optional
        The non-parameter tables.
    """
    d = {k: getattr(gains, k) for k in CASCADE_UNITS}
    d.update({k: getattr(gains, k) for k in CASCADE_TEXT})
    return GainsFile("cascade", stage, d, dict(meta or {}), dict(tuning or {}), dict(verified or {}))


