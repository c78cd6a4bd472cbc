"""Save and load identified Preisach models as human-readable JSON files.

Format (``"format": "stagectl-preisach"``, ``"version": 1``)::

    {
      "format": "stagectl-preisach", "version": 1,
      "input_unit": "V", "output_unit": "m",
      "u_min": 0.0, "u_max": 75.0, "n_cells": 10, "offset": 0.0,
      "everett": [[0.0], [Y10, 0.0], [Y20, Y21, 0.0], ...],   # lower triangle rows
      "info": {...}                                           # free-form provenance
    }
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ModelFileError, StagectlInputError
from ...io import read_json_model, write_atomic
from ._model import PreisachModel

__all__ = ["save_model", "load_model", "model_to_dict", "model_from_dict"]

_FORMAT = "stagectl-preisach"
_VERSION = 1


def model_to_dict(model: PreisachModel, info: dict[str, Any] | None = None) -> dict:
    """The JSON-ready description of ``model`` (SI units: V in, m out)."""
    E = model.everett
    return {"format": _FORMAT, "version": _VERSION, "input_unit": "V", "output_unit": "m",
            "u_min": model.u_min, "u_max": model.u_max, "n_cells": model.n_cells,
            "offset": model.offset,
            "everett": [[float(v) for v in E[i, : i + 1]] for i in range(E.shape[0])],
            "info": dict(info or {})}


def model_from_dict(data: dict, source: str = "<dict>") -> PreisachModel:
    """Build a model from :func:`model_to_dict` output; raises :class:`ModelFileError`."""
    if not isinstance(data, dict) or data.get("format") != _FORMAT:
        raise ModelFileError(source, "format", f"not a {_FORMAT} file")
    if data.get("version") != _VERSION:
        raise ModelFileError(source, "version", f"unsupported version {data.get('version')!r}")
    for key in ("u_min", "u_max", "offset", "n_cells"):
        v = data.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ModelFileError(source, key, f"missing or not a finite number ({v!r})")
    n = data["n_cells"]
    if int(n) != n or n < 1:
        raise ModelFileError(source, "n_cells", "must be a whole number >= 1")
    n = int(n)
    rows = data.get("everett")
    if not isinstance(rows, list) or len(rows) != n + 1:
        raise ModelFileError(source, "everett", f"must be a list of {n + 1} rows")
    E = np.zeros((n + 1, n + 1))
    for i, row in enumerate(rows):
        if not isinstance(row, list) or len(row) != i + 1:
            raise ModelFileError(source, "everett", f"row {i} must hold {i + 1} numbers")
        try:
            E[i, : i + 1] = np.array(row, dtype=float)
        except (TypeError, ValueError):
            raise ModelFileError(source, "everett", f"row {i} holds a non-number") from None
    try:
        return PreisachModel(float(data["u_min"]), float(data["u_max"]), E, float(data["offset"]))
    except StagectlInputError as exc:
        raise ModelFileError(source, "everett", str(exc)) from None


def save_model(model: PreisachModel, path: str | Path, info: dict[str, Any] | None = None) -> Path:
    """Write ``model`` to ``path`` as JSON (atomically); return the path.

    Parameters
    ----------
    model : PreisachModel
        The model.
    path : str or Path
        Output file (JSON).
    info : dict, optional
        Free-form information stored beside the model (units, source).
    """
    text = json.dumps(model_to_dict(model, info), indent=1)
    return write_atomic(path, text + "\n")


def load_model(path: str | Path) -> PreisachModel:
    """Read a model written by :func:`save_model`.

    Parameters
    ----------
    path : str or Path
        A JSON file written by :func:`save_model`.
    """
    path = Path(path)
    data = read_json_model(path)
    return model_from_dict(data, str(path))
