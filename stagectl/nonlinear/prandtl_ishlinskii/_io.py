"""Save and load Prandtl–Ishlinskii models as human-readable JSON files.

Format (``"format": "stagectl-prandtl-ishlinskii"``, ``"version": 1``), SI units::

    {
      "format": "stagectl-prandtl-ishlinskii", "version": 1,
      "input_unit": "V", "output_unit": "m",
      "u_min": -150.0, "u_max": 150.0, "offset": 0.0, "linear_weight": 1e-7,
      "thresholds": [...], "weights": [...],                  # play operators
      "shape_knots": [], "shape_up": [], "shape_down": [],    # generalised variant
      "info": {...}                                           # free-form provenance
    }
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ...errors import ModelFileError, StagectlInputError
from ...io import read_json_model, write_atomic
from ._model import PrandtlIshlinskiiModel

__all__ = ["save_model", "load_model", "model_to_dict", "model_from_dict", "FORMAT"]

FORMAT = "stagectl-prandtl-ishlinskii"
_VERSION = 1
_ARRAYS = ("thresholds", "weights", "shape_knots", "shape_up", "shape_down")


def model_to_dict(model: PrandtlIshlinskiiModel, info: dict[str, Any] | None = None) -> dict:
    """The JSON-ready description of ``model``.

    Parameters
    ----------
    model : PrandtlIshlinskiiModel
        The model.
    info : dict or None
        Free-form provenance stored under ``"info"``.
    """
    return {"format": FORMAT, "version": _VERSION, "input_unit": "V", "output_unit": "m",
            "u_min": model.u_min, "u_max": model.u_max, "offset": model.offset,
            "linear_weight": model.linear_weight,
            **{k: [float(v) for v in getattr(model, k)] for k in _ARRAYS},
            "info": dict(info or {})}


def model_from_dict(data: dict, source: str = "<dict>") -> PrandtlIshlinskiiModel:
    """Build a model from :func:`model_to_dict` output; raises :class:`ModelFileError`.

    Parameters
    ----------
    data : dict
        The parsed file.
    source : str
        The file name for the messages.
    """
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ModelFileError(source, "format", f"not a {FORMAT} file")
    if data.get("version") != _VERSION:
        raise ModelFileError(source, "version", f"unsupported version {data.get('version')!r}")
    for key in ("u_min", "u_max", "offset", "linear_weight"):
        v = data.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ModelFileError(source, key, f"missing or not a finite number ({v!r})")
    arrays = {}
    for key in _ARRAYS:
        v = data.get(key, [] if key.startswith("shape") else None)
        if not isinstance(v, list) or not all(isinstance(x, (int, float))
                                               and not isinstance(x, bool) for x in v):
            raise ModelFileError(source, key, "must be a list of numbers")
        arrays[key] = v
    try:
        return PrandtlIshlinskiiModel(float(data["u_min"]), float(data["u_max"]),
                                      arrays["thresholds"], arrays["weights"],
                                      linear_weight=float(data["linear_weight"]),
                                      offset=float(data["offset"]),
                                      shape_knots=arrays["shape_knots"],
                                      shape_up=arrays["shape_up"] or None,
                                      shape_down=arrays["shape_down"] or None)
    except StagectlInputError as exc:
        raise ModelFileError(source, None, str(exc)) from None


def save_model(model: PrandtlIshlinskiiModel, path: str | Path,
               info: dict[str, Any] | None = None) -> Path:
    """Write ``model`` to ``path`` as JSON (atomically); return the path.

    Parameters
    ----------
    model : PrandtlIshlinskiiModel
        The model.
    path : str or Path
        Output file.
    info : dict or None
        Provenance.
    """
    return write_atomic(path, json.dumps(model_to_dict(model, info), indent=1) + "\n")


def load_model(path: str | Path) -> PrandtlIshlinskiiModel:
    """Read a model written by :func:`save_model`.

    Parameters
    ----------
    path : str or Path
        The JSON file.
    """
    path = Path(path)
    data = read_json_model(path)
    return model_from_dict(data, str(path))
