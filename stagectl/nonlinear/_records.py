"""Checks and scores shared by the hysteresis identifications (Preisach, Prandtl-Ishlinskii):
the record's consistency, the identification's input range and the error figures."""

from __future__ import annotations

import numpy as np

from ..errors import StagectlInputError

__all__ = ["identification_range"]


def identification_range(u, u_range):
    """The input range of an identification and the inputs clipped to it.

    Parameters
    ----------
    u : ndarray
        Inputs of the record [input unit].
    u_range : (float, float) or None
        The range asked for; None: the record's own minimum and maximum.

    Returns
    -------
    (ndarray, float, float)
        ``u`` (clipped within round-off), ``u_min``, ``u_max``.
    """
    if u_range is None:
        return u, float(u.min()), float(u.max())
    u_min, u_max = (float(v) for v in u_range)
    tol = 1e-9 * (u_max - u_min)
    if u.min() < u_min - tol or u.max() > u_max + tol:
        raise StagectlInputError(
            f"identification record input spans [{u.min():.6g}, {u.max():.6g}], "
            f"outside the requested range [{u_min:.6g}, {u_max:.6g}]")
    return np.clip(u, u_min, u_max), u_min, u_max


def _check_record(u, y, t=None, *, min_samples: int = 20):
    u = np.asarray(u, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if u.size != y.size:
        raise StagectlInputError(f"identification record: input has {u.size} samples, "
                                 f"output {y.size}")
    if u.size < min_samples:
        raise StagectlInputError(f"identification record too short: {u.size} samples "
                                 f"(need at least {min_samples})")
    for name, a in (("input", u), ("output", y)):
        bad = ~np.isfinite(a)
        if bad.any():
            raise StagectlInputError(f"identification record: {name} sample "
                                     f"{int(np.flatnonzero(bad)[0])} is NaN or infinite "
                                     f"({int(bad.sum())} such samples)")
    if t is not None:
        t = np.asarray(t, dtype=float).ravel()
        if t.size != u.size:
            raise StagectlInputError("identification record: time and input lengths differ")
        dt = np.diff(t)
        if np.any(~np.isfinite(t)) or np.any(dt <= 0):
            k = int(np.flatnonzero(~(dt > 0))[0]) + 1 if np.any(~(dt > 0)) else 0
            raise StagectlInputError(f"identification record: time is not strictly "
                                     f"increasing (sample {k})")
    if np.ptp(u) <= 0:
        raise StagectlInputError("identification record: the input is constant")
    return u, y


def _score(pred, meas) -> dict:
    err = pred - meas
    rng = float(np.ptp(meas)) if meas.size else float("nan")
    rms = float(np.sqrt(np.mean(err ** 2)))
    mx = float(np.max(np.abs(err)))
    return {"rms_error": rms, "max_error": mx, "range": rng,
            "rms_error_pct_of_range": 100.0 * rms / rng if rng > 0 else float("nan"),
            "max_error_pct_of_range": 100.0 * mx / rng if rng > 0 else float("nan"),
            "n": int(meas.size)}
