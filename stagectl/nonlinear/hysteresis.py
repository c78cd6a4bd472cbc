"""One interface over the hysteresis model classes (Preisach, Prandtl–Ishlinskii).

- :data:`MODEL_TYPES` and :func:`identify_hysteresis`: identify either class from a record.
- :func:`load_hysteresis_model` / :func:`save_hysteresis_model`: JSON files of either
  class, told apart by their ``"format"`` entry.
- :func:`hysteresis_inverse`: the inverse compensator matching a model.
- :func:`start_transient`: flags a start-up transient in a fit's residual.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ModelFileError, StagectlInputError
from . import prandtl_ishlinskii as pi
from . import preisach
from ..io import read_json_model

__all__ = ["MODEL_TYPES", "identify_hysteresis", "load_hysteresis_model",
           "save_hysteresis_model", "hysteresis_inverse", "model_type", "start_transient"]

#: Model classes: ``preisach``, ``pi`` (classical Prandtl–Ishlinskii), ``gpi`` (generalised
#: PI with a monotone static ramp term).
MODEL_TYPES = ("preisach", "pi", "gpi")


def model_type(model) -> str:
    """``"preisach"``, ``"pi"`` or ``"gpi"`` for a model object.

    Parameters
    ----------
    model : PreisachModel or PrandtlIshlinskiiModel
        The model.
    """
    if isinstance(model, preisach.PreisachModel):
        return "preisach"
    if isinstance(model, pi.PrandtlIshlinskiiModel):
        return "pi" if model.is_classical else "gpi"
    raise StagectlInputError(f"not a hysteresis model: {type(model).__name__}")


def identify_hysteresis(kind: str, u, y, t=None, *, u_range=None, n_cells: int = 20,
                        method: str = "auto", prior: str = "pi", n_operators: int = 10,
                        shape_knots: int = 4, max_rows: int = 5000):
    """Identify a model of class ``kind`` from input ``u`` [V] and output ``y`` [m].

    Parameters
    ----------
    kind : {"preisach", "pi", "gpi"}
        Model class.
    u, y : array_like
        The record.
    t : array_like or None
        Time [s] (checked to increase).
    u_range : (float, float) or None
        Model input range [V]; None: the record's.
    n_cells, method, prior : int, str, str
        Preisach mesh cells, estimator and NNLS prior
        (:class:`~stagectl.nonlinear.preisach.PreisachIdentifier`).
    n_operators, shape_knots : int
        PI thresholds (incl. the linear term) and, for ``gpi``, static ramp knots.
    max_rows : int
        Samples entering the least-squares problems.

    Returns
    -------
    PreisachIdentifier or PrandtlIshlinskiiIdentifier
        The fitted identifier (``model_``, ``method_``, ``residual_rms_``, ``holdout_``).
    """
    if kind == "preisach":
        ident = preisach.PreisachIdentifier(n_cells, method=method, u_range=u_range,
                                            prior=prior, max_rows=max_rows)
    elif kind in ("pi", "gpi"):
        ident = pi.PrandtlIshlinskiiIdentifier(n_operators, u_range=u_range,
                                               shape_knots=shape_knots if kind == "gpi" else 0,
                                               max_rows=max_rows)
    else:
        raise StagectlInputError(f"unknown model type '{kind}' ({', '.join(MODEL_TYPES)})")
    return ident.fit(u, y, t)


def save_hysteresis_model(model, path, info=None) -> Path:
    """Write a model of either class as JSON (atomically).

    Parameters
    ----------
    model : PreisachModel or PrandtlIshlinskiiModel
        The model.
    path : str or Path
        Output file.
    info : dict or None
        Provenance stored in the file.
    """
    if model_type(model) == "preisach":
        return preisach.save_model(model, path, info)
    return pi.save_model(model, path, info)


def load_hysteresis_model(path):
    """Read a Preisach or Prandtl–Ishlinskii model file (by its ``"format"`` entry).

    Parameters
    ----------
    path : str or Path
        The JSON file.
    """
    path = Path(path)
    data = read_json_model(path)
    fmt = data.get("format") if isinstance(data, dict) else None
    if fmt == pi.FORMAT:
        return pi.model_from_dict(data, str(path))
    if fmt == "stagectl-preisach":
        return preisach.model_from_dict(data, str(path))
    raise ModelFileError(path, "format", f"{fmt!r} is not a hysteresis model format "
                                         f"(stagectl-preisach, {pi.FORMAT})")


def hysteresis_inverse(model, *, u_limits=None):
    """The inverse compensator of a model (stateful, from negative saturation).

    Parameters
    ----------
    model : PreisachModel or PrandtlIshlinskiiModel
        The forward model.
    u_limits : (float, float) or None
        Drive limits [V]; None: the model range.
    """
    if model_type(model) == "preisach":
        return preisach.PreisachInverse(model, u_limits=u_limits)
    return pi.PrandtlIshlinskiiInverse(model, u_limits=u_limits)


def start_transient(error, y, *, window_fraction: float = 0.05, ratio: float = 3.0,
                    min_pct: float = 2.0):
    """A start-up transient in a fit's residual, or None.

    The residual is cut into windows of ``window_fraction`` of the record; when the
    first window's largest error exceeds ``ratio`` times the median of the windows'
    largest errors and ``min_pct`` % of the output range, the transient lasts until
    the first window back below ``ratio / 2`` times that median.

    Parameters
    ----------
    error : array_like
        Model minus measurement [output unit].
    y : array_like
        Measured output [output unit].
    window_fraction, ratio, min_pct : float
        Detection settings (see above).

    Returns
    -------
    dict or None
        ``stop`` (first sample after the transient), ``max_error_pct_of_range`` in the
        transient and ``later_max_error_pct_of_range`` after it.
    """
    e = np.abs(np.asarray(error, dtype=float))
    rng = float(np.ptp(y)) or 1.0
    nw = max(20, int(window_fraction * e.size))
    if e.size < 4 * nw:
        return None
    k = e.size // nw
    wmax = e[: k * nw].reshape(k, nw).max(axis=1)
    ref = float(np.median(wmax))
    if not (wmax[0] > ratio * ref and 100 * wmax[0] / rng > min_pct):
        return None
    stop_w = next((i for i in range(1, k) if wmax[i] <= 0.5 * ratio * ref), k)
    stop = stop_w * nw
    return {"stop": int(stop), "max_error_pct_of_range": float(100 * e[:stop].max() / rng),
            "later_max_error_pct_of_range": float(100 * e[stop:].max() / rng)
            if stop < e.size else float("nan")}
