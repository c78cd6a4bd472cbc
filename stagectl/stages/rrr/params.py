"""Parameter schema and loader of the 3RRR compliant micro-motion stage (3RRR workspace paper).

The model file (``models/rrr_3dof.toml``) holds

- ``[matrices.NAME]``: constant Jacobians (the 3RRR workspace paper, eq 1-2), each with ``value``
  (rows of numbers: x, y, gamma), ``unit`` (one unit per row, e.g.
  ``["um/um", "um/um", "urad/um"]``) and ``source``.  The first matrix is the
  reference of comparisons (the theoretical one in the bundled file);
- ``[actuators.NAME]``: per actuator, in Jacobian column order, ``min``, ``max``
  (stroke limits) and ``step`` (workspace grid increment);
- ``[pzt]`` and ``[preload]``: scalar facts of the actuators.

The shared loader (:mod:`stagectl.params._loader`) accepts scalar entries only, so
:func:`load_rrr` takes the ``[matrices]`` table out of the file, checks it with the
same rules (value, unit, source; known units; finite numbers) and hands the rest to
the shared entry checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...errors import ModelFileError, StagectlInputError
from ...units import to_si
from ...params._loader import Validated, ModelFile, build, param, read_model_file, resolve_model_path

__all__ = ["ActuatorRange", "PztParams", "PreloadParams", "JacobianMatrix", "RrrStageParams", "load_rrr",
           "DEFAULT_RRR_MODEL", "RRR_OUTPUTS", "RRR_OUTPUT_UNITS"]

DEFAULT_RRR_MODEL = "rrr_3dof.toml"

#: Output coordinates of the 3RRR stage and their SI units (the 3RRR workspace paper, eq 1).
RRR_OUTPUTS = ("x", "y", "gamma")
RRR_OUTPUT_UNITS = ("m", "m", "rad")
# SI unit of each Jacobian row: output unit per metre of actuator elongation.
_ROW_SI = ("1", "1", "rad/m")


@dataclass(frozen=True)
class ActuatorRange(Validated):
    """Stroke limits and workspace grid step of one actuator.

    Attributes
    ----------
    min : float
        Lower stroke limit [m].
    max : float
        Upper stroke limit [m].
    step : float
        Increment of the workspace grid [m] (the 3RRR workspace paper, section 5: 0.5 µm).
    """

    min: float = param("m", check="finite")
    max: float = param("m", check="finite")
    step: float = param("m")


@dataclass(frozen=True)
class PztParams(Validated):
    """Facts of the PZT stack actuators (the 3RRR workspace paper, section 4).

    Attributes
    ----------
    unloaded_stroke : float
        Unloaded maximum displacement [m] (Tokin AE0505D16: about 15 µm); not a
        workspace limit, the workspace uses the ``[actuators]`` ranges.
    """

    unloaded_stroke: float = param("m")


@dataclass(frozen=True)
class PreloadParams(Validated):
    """The PZT preload block's give (the 3RRR workspace paper, section 5, comparison).

    Attributes
    ----------
    block_displacement : float
        Displacement of the preload block [m] ...
    reference_stroke : float
        ... when the PZT extends by this much [m].
    """

    block_displacement: float = param("m", check="nonnegative")
    reference_stroke: float = param("m")

    @property
    def loss_fraction(self) -> float:
        """Share of the PZT elongation lost to the block [1] (3/10 in the paper)."""
        return self.block_displacement / self.reference_stroke


@dataclass(frozen=True)
class JacobianMatrix:
    """One constant Jacobian from the model file.

    Attributes
    ----------
    name : str
        Its key in ``[matrices]``.
    value : ndarray, shape (3, n)
        In SI: rows x, y [m/m] and gamma [rad/m].
    file_value : tuple of tuple of float
        As written in the file, in ``unit``.
    unit : tuple of str
        Unit of each row as written.
    source : str
        Where it comes from.
    """

    name: str
    value: np.ndarray
    file_value: tuple
    unit: tuple
    source: str


@dataclass(frozen=True)
class RrrStageParams:
    """Everything the model file says about the 3RRR stage, in SI.

    Attributes
    ----------
    jacobians : tuple of JacobianMatrix
        In file order; the first is the reference of comparisons.
    actuator_names : tuple of str
        Actuator names, in Jacobian column order.
    actuators : tuple of ActuatorRange
        Stroke limits and grid step of each actuator.
    pzt : PztParams
        PZT actuator facts.
    preload : PreloadParams
        The preload block's measured give.
    """

    jacobians: tuple
    actuator_names: tuple
    actuators: tuple
    pzt: PztParams
    preload: PreloadParams

    @property
    def names(self) -> tuple:
        """Names of the Jacobians, in file order."""
        return tuple(j.name for j in self.jacobians)

    def jacobian(self, name: str) -> JacobianMatrix:
        """The Jacobian called ``name``.

        Parameters
        ----------
        name : str
            Jacobian name (``"theoretical"``, ``"experimental"``).
        """
        for j in self.jacobians:
            if j.name == name:
                return j
        raise StagectlInputError(f"no Jacobian '{name}' (model has: {', '.join(self.names)})")

    @property
    def lower(self) -> np.ndarray:
        """Lower stroke limits [m]."""
        return np.array([a.min for a in self.actuators])

    @property
    def upper(self) -> np.ndarray:
        """Upper stroke limits [m]."""
        return np.array([a.max for a in self.actuators])

    @property
    def grid_step(self) -> np.ndarray:
        """Workspace grid steps [m]."""
        return np.array([a.step for a in self.actuators])


def _read_matrix(path: Path, name: str, item) -> JacobianMatrix:
    key = f"matrices.{name}"
    if not isinstance(item, dict):
        raise ModelFileError(path, key, "must be a table with value, unit and source")
    extra = set(item) - {"value", "unit", "source"}
    if extra:
        raise ModelFileError(path, key, f"unknown field(s) {sorted(extra)}")
    if "value" not in item:
        raise ModelFileError(path, key, "missing 'value'")
    rows = item["value"]
    if (not isinstance(rows, list) or not rows
            or not all(isinstance(r, list) and r for r in rows)):
        raise ModelFileError(path, key, "value must be a matrix: a list of rows of numbers")
    width = len(rows[0])
    if any(len(r) != width for r in rows):
        raise ModelFileError(path, key, f"rows have different lengths {[len(r) for r in rows]}")
    for i, r in enumerate(rows):
        for j, v in enumerate(r):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ModelFileError(path, key, f"entry ({i + 1}, {j + 1}) = {v!r} is not a finite number")
    if len(rows) != len(RRR_OUTPUTS):
        raise ModelFileError(path, key, f"has {len(rows)} rows; the 3RRR stage needs 3 (x, y, gamma)")
    unit = item.get("unit")
    if isinstance(unit, str):
        unit = [unit] * len(rows)
    if (not isinstance(unit, list) or len(unit) != len(rows)
            or not all(isinstance(u, str) and u.strip() for u in unit)):
        raise ModelFileError(path, key, "missing 'unit': one unit per row (x, y, gamma), "
                             "e.g. [\"um/um\", \"um/um\", \"urad/um\"]")
    source = item.get("source")
    if not isinstance(source, str) or not source.strip():
        raise ModelFileError(path, key, "missing 'source' (paper + equation/table, or 'assumed: why')")
    si = np.empty((len(rows), width))
    for i, (r, u, want) in enumerate(zip(rows, unit, _ROW_SI)):
        try:
            factor, si_unit = to_si(1.0, u)
        except StagectlInputError as exc:
            raise ModelFileError(path, key, str(exc)) from None
        if si_unit != want:
            raise ModelFileError(path, key, f"row {i + 1} ({RRR_OUTPUTS[i]}) unit '{u}' is not a "
                                            f"{want} quantity (output per actuator metre)")
        si[i] = np.asarray(r, dtype=float) * factor
    si.setflags(write=False)
    return JacobianMatrix(name, si, tuple(tuple(float(v) for v in r) for r in rows),
                          tuple(unit), source)


def load_rrr(path: str | Path | None = None) -> tuple[RrrStageParams, ModelFile]:
    """Load a 3RRR model file (the bundled ``models/rrr_3dof.toml`` by default).

    Returns the validated parameters and the parsed scalar entries (for sources).

    Parameters
    ----------
    path : str or Path, optional
        A model file of the same schema; None: the bundled one.

    Examples
    --------
    >>> p, f = load_rrr()
    >>> p.names
    ('theoretical', 'experimental')
    >>> p.jacobian("theoretical").value[2].tolist()  # rad/m = µrad/µm
    [-59.96, -59.96, -59.96]
    >>> [round(a.max * 1e6, 9) for a in p.actuators], round(p.preload.loss_fraction, 9)  # µm, 1
    ([10.0, 10.0, 10.0], 0.3)
    """
    path = resolve_model_path(path, DEFAULT_RRR_MODEL)
    model = read_model_file(path, raw_tables=("matrices",))
    matrices = model.raw.get("matrices")
    if not isinstance(matrices, dict) or not matrices:
        raise ModelFileError(path, "matrices", "missing: at least one [matrices.NAME] Jacobian")
    jacobians = tuple(_read_matrix(path, name, item) for name, item in matrices.items())
    # actuator names in file order: the second part of "actuators.NAME.min"
    act_tables = dict.fromkeys(k.split(".")[1] for k in model.entries if k.startswith("actuators."))
    if not act_tables:
        raise ModelFileError(path, "actuators", "missing: one [actuators.NAME] table per actuator")
    names = tuple(act_tables)
    ranges = tuple(build(ActuatorRange, model, prefix=f"actuators.{n}.") for n in names)
    for n, r in zip(names, ranges):
        if r.min >= r.max:
            raise ModelFileError(path, f"actuators.{n}", f"min {r.min:g} m is not below max {r.max:g} m")
    for j in jacobians:
        if j.value.shape[1] != len(names):
            raise ModelFileError(path, f"matrices.{j.name}",
                                 f"has {j.value.shape[1]} columns but the file lists "
                                 f"{len(names)} actuators ({', '.join(names)})")
    pzt = build(PztParams, model, prefix="pzt.")
    preload = build(PreloadParams, model, prefix="preload.")
    model.check_no_unknown_keys()
    return RrrStageParams(jacobians, names, ranges, pzt, preload), model


# Plausible ranges of the model-file values (SI): a value outside is refused with the
# file, key and range, so a slip of unit or exponent cannot pass as a stage.
from ...params._loader import plausible_ranges  # noqa: E402

plausible_ranges(ActuatorRange, {
    "min": (-1e-3, 1e-3, "strokes of piezo stack actuators: up to 1 mm"),
    "max": (-1e-3, 1e-3, "strokes of piezo stack actuators: up to 1 mm"),
    "step": (1e-10, 1e-4, "a workspace grid step below the stroke"),
})
plausible_ranges(PztParams, {
    "unloaded_stroke": (1e-7, 1e-3, "strokes of piezo stack actuators: 0.1 um to 1 mm"),
})
plausible_ranges(PreloadParams, {
    "reference_stroke": (1e-7, 1e-3, "strokes of piezo stack actuators: 0.1 um to 1 mm"),
})
