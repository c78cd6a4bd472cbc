"""Read model files (TOML) into validated, frozen parameter dataclasses.

A model file is TOML.  Every parameter is a table with ``value``, ``unit`` and
``source``; tables may nest to group parameters (their keys are then dotted, e.g.
``x_axis.Ks``).  The reserved table ``[meta]`` holds free-form information (title,
reference) and is not a parameter::

    [meta]
    title = "VCM direct-drive XY stage"

    [Rm]
    value = 16.0
    unit = "ohm"
    source = "Wang et al. 2014, section 2.2"

A schema is a frozen dataclass whose fields are declared with :func:`param`; the
field metadata gives the SI unit the value must convert to and the check it must
pass.  :func:`build` converts each file entry to SI (see :mod:`stagectl.units`) and
raises :class:`~stagectl.errors.ModelFileError` naming the file, key and problem.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from ..errors import ModelFileError, StagectlInputError
from ..units import to_si

__all__ = ["Entry", "ModelFile", "param", "build", "read_model_file",
           "bundled_model_path", "resolve_model_path", "Validated", "validate_fields",
           "Plausible", "plausible_ranges", "check_plausible", "check_plausible_fields"]

_CHECKS = {
    "positive": (lambda v: v > 0, "must be > 0"),
    "nonnegative": (lambda v: v >= 0, "must be >= 0"),
    "finite": (lambda v: True, ""),
    "fraction": (lambda v: 0 <= v <= 1, "must lie in [0, 1]"),
    "count": (lambda v: v >= 1 and float(v).is_integer(), "must be a whole number >= 1"),
}


@dataclass(frozen=True)
class Entry:
    """One model-file parameter.

    Attributes
    ----------
    value : float
        The value as written in the file [``unit``].
    unit : str
        The unit as written in the file.
    source : str
        Where the value comes from (paper + equation/table, or ``assumed: why``).
    si_value : float
        ``value`` converted to SI [SI unit of ``unit``].
    """

    value: float
    unit: str
    source: str
    si_value: float

    @property
    def assumed(self) -> bool:
        """True when the source marks the value as an assumption."""
        return self.source.strip().lower().startswith("assumed")


@dataclass(frozen=True)
class ModelFile:
    """A parsed model file: its path, ``[meta]`` table, flattened entries and the
    top-level tables asked for as ``raw_tables`` (non-scalar data such as matrices,
    which their own schema reads and validates).

    Parameters
    ----------
    path : Path
        The file.
    meta : mapping
        Its ``[meta]`` table (title, reference).
    entries : mapping of str to Entry
        Parameters by dotted key.
    raw : mapping
        The top-level tables read as ``raw_tables``, untouched.
    used : set of str
        The keys a schema has read (:func:`build` records them), for
        :meth:`check_no_unknown_keys`.
    """

    path: Path
    meta: Mapping[str, Any]
    entries: Mapping[str, Entry]
    raw: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    used: set = dataclasses.field(default_factory=set, repr=False, compare=False)

    def check_no_unknown_keys(self) -> None:
        """Refuse entries that no schema read (a misspelt key would else be silently
        replaced by its default), naming the key and the closest known one.

        Raises
        ------
        ModelFileError
        """
        import difflib

        unknown = sorted(set(self.entries) - self.used)
        if unknown:
            key = unknown[0]
            close = difflib.get_close_matches(key, sorted(self.used), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            more = f"; also {', '.join(unknown[1:4])}" if len(unknown) > 1 else ""
            raise ModelFileError(self.path, key, f"unknown key{hint}{more}")

    def entry(self, key: str) -> Entry:
        """The entry ``key``; raises :class:`ModelFileError` if it is missing.

        Parameters
        ----------
        key : str
            Dotted key of the entry (e.g. ``x_axis.Ks``).
        """
        try:
            return self.entries[key]
        except KeyError:
            raise ModelFileError(self.path, key, "missing") from None

    def sources(self, prefix: str = "") -> dict[str, dict[str, Any]]:
        """``{key: {value, unit, source}}`` for reports and ``--json`` output.

        Parameters
        ----------
        prefix : str
            Only the keys starting with it.
        """
        return {k: {"value": e.value, "unit": e.unit, "source": e.source}
                for k, e in self.entries.items() if k.startswith(prefix)}

    def __repr__(self) -> str:
        title = self.meta.get("title") if isinstance(self.meta, Mapping) else None
        n_assumed = sum(1 for e in self.entries.values() if e.assumed)
        text = f"ModelFile('{self.path}'"
        if title:
            text += f", title={str(title)!r}"
        text += f", {len(self.entries)} entries, {n_assumed} assumed"
        if self.raw:
            text += f", raw tables: {', '.join(sorted(self.raw))}"
        return text + ")"

    def _repr_html_(self) -> str:
        from .._repr import html_table

        title = self.meta.get("title") if isinstance(self.meta, Mapping) else None
        rows = [(k, f"{e.value:g}", e.unit, e.source) for k, e in self.entries.items()]
        return html_table(rows, header=("key", "value", "unit", "source"),
                          caption=f"{title or 'model file'}: {self.path}")


def param(unit: str, *, check: str = "positive", key: str | None = None,
          default: Any = dataclasses.MISSING, doc: str = "") -> Any:
    """Declare a schema field: SI ``unit``, validity ``check`` and the file ``key``.

    ``check`` is one of ``positive``, ``nonnegative``, ``finite``, ``fraction``,
    ``count``.  ``key`` defaults to the field name.

    Parameters
    ----------
    unit : str
        SI unit the file value must convert to (``"m"``, ``"V/(m*s)"``, ``"1"``).
    check : {"positive", "nonnegative", "finite", "fraction", "count"}
        The check the SI value must pass.
    key : str, optional
        Key in the model file (default: the field name).
    default : optional
        Value when the file has no entry (default: the entry is required).
    doc : str
        Meaning of the field.
    """
    if check not in _CHECKS:
        raise ValueError(f"unknown check {check!r}")
    return dataclasses.field(default=default, metadata={
        "unit": unit, "check": check, "key": key, "doc": doc})


def validate_fields(obj) -> None:
    """Check every :func:`param` field of the dataclass instance ``obj`` against its check.

    Scalars and arrays (a batch of parameter draws) are checked element by element, so
    a schema object is valid however it was built: by the loader, by hand, or by
    :func:`dataclasses.replace`.

    Parameters
    ----------
    obj : dataclass instance
        A schema object whose fields were declared with :func:`param`.

    Raises
    ------
    StagectlInputError
        Naming the class, the field, the value and the rule it breaks.
    """
    import numpy as np

    for f in dataclasses.fields(obj):
        meta = f.metadata
        if "unit" not in meta:
            continue
        v = getattr(obj, f.name)
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise StagectlInputError(f"{type(obj).__name__}.{f.name}: {v!r} is not a number "
                                     f"[{meta['unit']}]") from None
        if not np.all(np.isfinite(a)):
            raise StagectlInputError(f"{type(obj).__name__}.{f.name}: {v!r} is not finite")
        ok, why = _CHECKS[meta["check"]]
        bad = [x for x in a.ravel() if not ok(float(x))]
        if bad:
            raise StagectlInputError(f"{type(obj).__name__}.{f.name} = {bad[0]:g} "
                                     f"{meta['unit']} {why}")


class Validated:
    """Mixin of the parameter schemas: fields are checked on every construction."""

    def __post_init__(self):
        validate_fields(self)


@dataclass(frozen=True)
class Plausible:
    """The range a model-file value of one schema field is plausible in.

    Parameters
    ----------
    low, high : float
        The range [SI unit of the field].
    why : str
        What the range rests on (the physics of such a stage), for the message.
    refuse : bool
        True: a value outside is an error; False: a loud warning (a user may mean it).
    """

    low: float
    high: float
    why: str
    refuse: bool = True


#: Plausibility ranges by schema class and field name (see :func:`plausible_ranges`).
_PLAUSIBLE: dict[type, dict[str, Plausible]] = {}


def plausible_ranges(cls, ranges: Mapping[str, tuple]) -> None:
    """Declare the plausible range of model-file fields of the schema ``cls``.

    :func:`build` checks every value it reads against its field's range: a value
    outside is refused (or, for a range declared with ``"warn"``, logged as a
    warning) naming the file, key, value, the range and why.

    Parameters
    ----------
    cls : type
        A schema dataclass (fields declared with :func:`param`).
    ranges : mapping of str to tuple
        ``{field: (low, high, why)}`` or ``(low, high, why, "warn")`` [SI units of
        the field].
    """
    names = {f.name for f in dataclasses.fields(cls)}
    table = _PLAUSIBLE.setdefault(cls, {})
    for name, spec in ranges.items():
        if name not in names:
            raise ValueError(f"{cls.__name__} has no field {name!r}")
        low, high, why, *mode = spec
        if not low < high or mode not in ([], ["warn"]):
            raise ValueError(f"bad plausibility range for {cls.__name__}.{name}: {spec!r}")
        table[name] = Plausible(float(low), float(high), why, refuse=not mode)


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def check_plausible(cls, field: str, value: float, *, path, key: str, shown: str) -> None:
    """Check one model-file value against the plausibility range of ``cls.field``.

    Parameters
    ----------
    cls : type
        The schema.
    field : str
        The field name.
    value : float
        The value [SI unit of the field].
    path : str or Path
        The model file (for the message).
    key : str
        The file's key (for the message).
    shown : str
        The value as the file writes it (value and unit).

    Raises
    ------
    ModelFileError
        If the value is outside a refusing range.
    """
    r = _PLAUSIBLE.get(cls, {}).get(field)
    if r is None or r.low <= value <= r.high:
        return
    unit = next(f.metadata["unit"] for f in dataclasses.fields(cls) if f.name == field)
    u = "" if unit == "1" else f" {unit}"
    problem = (f"value {shown} is outside the plausible range {_fmt(r.low)} to "
               f"{_fmt(r.high)}{u} ({r.why})")
    if r.refuse:
        raise ModelFileError(path, key, problem + "; check the value and its unit")
    if (str(path), key, shown) not in _WARNED:       # once per file, key and value
        import logging

        _WARNED.add((str(path), key, shown))
        logging.getLogger("stagectl").warning("warning: %s: key '%s': %s", path, key, problem)


_WARNED: set = set()


def check_plausible_fields(obj, where: str) -> None:
    """Check every field of the schema object ``obj`` against its plausibility range.

    For parameters derived from a model file (scaled, perturbed): the same ranges as
    :func:`build` applies to the file.

    Parameters
    ----------
    obj : dataclass instance
        A schema object (scalar or batched fields).
    where : str
        Where the values come from, for the message (``"--plant-scale M3=1e6"``).

    Raises
    ------
    StagectlInputError
        Naming the field, the value, the range and why.
    """
    import numpy as np

    for name, r in _PLAUSIBLE.get(type(obj), {}).items():
        a = np.asarray(getattr(obj, name), dtype=float).ravel()
        bad = a[~((a >= r.low) & (a <= r.high))]
        if bad.size and r.refuse:
            unit = next(f.metadata["unit"] for f in dataclasses.fields(obj) if f.name == name)
            u = "" if unit == "1" else f" {unit}"
            raise StagectlInputError(
                f"{where}: {name} = {float(bad[0]):.4g}{u} is outside the plausible range "
                f"{_fmt(r.low)} to {_fmt(r.high)}{u} ({r.why})")


def _flatten(path: Path, table: Mapping[str, Any], prefix: str, out: dict[str, Entry]):
    for name, item in table.items():
        key = f"{prefix}{name}"
        if not isinstance(item, dict):
            raise ModelFileError(path, key, "must be a table with value, unit and source")
        if "value" not in item:
            if any(k in item for k in ("unit", "source")):
                raise ModelFileError(path, key, "missing 'value'")
            _flatten(path, item, key + ".", out)
            continue
        value = item["value"]
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ModelFileError(path, key, f"value {value!r} is not a number")
        try:
            value = float(value)
        except OverflowError:
            raise ModelFileError(path, key, f"value {str(value)[:12]}... has {len(str(value))} "
                                            "digits: beyond the range of a float") from None
        if not math.isfinite(value):
            raise ModelFileError(path, key, f"value {value} is not finite")
        unit = item.get("unit")
        if not isinstance(unit, str) or not unit.strip():
            raise ModelFileError(path, key, "missing 'unit'")
        source = item.get("source")
        if not isinstance(source, str) or not source.strip():
            raise ModelFileError(path, key, "missing 'source' (paper + equation/table, or 'assumed: why')")
        extra = set(item) - {"value", "unit", "source"}
        if extra:
            raise ModelFileError(path, key, f"unknown field(s) {sorted(extra)}")
        try:
            si_value, _ = to_si(value, unit)
        except StagectlInputError as exc:
            raise ModelFileError(path, key, str(exc)) from None
        if not math.isfinite(si_value):
            raise ModelFileError(path, key, f"value {value:g} {unit} is beyond the range of a "
                                            "float in SI units")
        out[key] = Entry(value, unit, source, si_value)


def read_model_file(path: str | Path, *, raw_tables: tuple[str, ...] = ()) -> ModelFile:
    """Parse and check the structure of a model file (no schema yet).

    Top-level tables named in ``raw_tables`` are not parameters: they are handed
    back untouched in :attr:`ModelFile.raw` (a missing one is absent there).

    Parameters
    ----------
    path : str or Path
        The model file (TOML).
    raw_tables : tuple of str
        Top-level tables to hand back unparsed.
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        raise ModelFileError(path, None, "not a regular file (a folder, device or pipe)")
    if path.is_file() and path.stat().st_size > 16 * 2**20:
        raise ModelFileError(path, None, "larger than 16 MiB: not a model file")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ModelFileError(path, None, "file not found") from None
    except OSError as exc:
        raise ModelFileError(path, None, f"cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise ModelFileError(path, None, "not a UTF-8 text file") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ModelFileError(path, None, f"not valid TOML: {exc}") from None
    meta = data.pop("meta", {})
    raw = {name: data.pop(name) for name in raw_tables if name in data}
    entries: dict[str, Entry] = {}
    _flatten(path, data, "", entries)
    return ModelFile(path, meta, entries, raw)


def build(cls, model: ModelFile, prefix: str = ""):
    """Build the frozen dataclass ``cls`` from ``model``'s entries under ``prefix``.

    Each field declared with :func:`param` is read from key ``prefix + key``,
    converted to SI, checked against the field's unit and check.  Fields without
    :func:`param` metadata are left to their defaults.

    Parameters
    ----------
    cls : type
        The frozen dataclass schema.
    model : ModelFile
        The parsed file (:func:`read_model_file`).
    prefix : str
        Key prefix of the schema's entries (``"x_axis."``).
    """
    kwargs = {}
    for f in dataclasses.fields(cls):
        meta = f.metadata
        if "unit" not in meta:
            continue
        key = prefix + (meta["key"] or f.name)
        model.used.add(key)
        if key not in model.entries:
            if f.default is not dataclasses.MISSING:
                continue
            import difflib

            close = difflib.get_close_matches(key, list(model.entries), n=1, cutoff=0.75)
            hint = f" (the file has '{close[0]}': misspelt?)" if close else ""
            raise ModelFileError(model.path, key, f"missing{hint}")
        e = model.entries[key]
        si_unit = to_si(1.0, e.unit)[1]
        if si_unit != meta["unit"]:
            raise ModelFileError(model.path, key,
                                 f"unit '{e.unit}' is not a {meta['unit']} quantity")
        ok, why = _CHECKS[meta["check"]]
        if not ok(e.si_value):
            raise ModelFileError(model.path, key, f"value {e.value} {e.unit} {why}")
        check_plausible(cls, f.name, e.si_value, path=model.path, key=key,
                        shown=f"{e.value:g}" + ("" if e.unit in ("1", "-") else f" {e.unit}"))
        kwargs[f.name] = int(e.si_value) if meta["check"] == "count" else e.si_value
    return cls(**kwargs)


def bundled_model_path(name: str) -> Path:
    """Path of a model file shipped with stagectl (``models/NAME``).

    Works for an editable install (the repository's ``models/``) and a wheel
    (copied into ``stagectl/_bundled_models``).

    Parameters
    ----------
    name : str
        File name in ``models/`` (``"vcm_xy.toml"``).
    """
    packaged = resources.files("stagectl") / "_bundled_models" / name
    if packaged.is_file():
        return Path(str(packaged))
    repo = Path(__file__).resolve().parents[2] / "models" / name
    if repo.is_file():
        return repo
    raise ModelFileError(name, None, "bundled model file not found (broken install?)")


def resolve_model_path(path: str | Path | None, default_name: str) -> Path:
    """``path`` if given, else the bundled model ``default_name``.

    Parameters
    ----------
    path : str or Path or None
        A user's model file, or None.
    default_name : str
        The bundled model's file name.
    """
    return Path(path) if path is not None else bundled_model_path(default_name)
