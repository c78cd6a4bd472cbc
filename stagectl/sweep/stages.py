"""What a study can run: one adapter per stage package, and the helpers they share.

The adapters live with their stages (``stagectl.stages.<stage>.sweep``) and are found
through the stage registry; the built-in ones are:

- ``vcm_xy``: a step (``experiment.type = "step"``) or a jerk-limited S-curve move
  (``"track"``: ``distance`` in ``move_time``, then rest) of one VCM axis (Wang et al.
  2014) under a position PID (``controller.type = "pid"``) or the cascaded
  force-compensation controller (``"cascade"``, gains ``design-rule``, ``paper-sim``,
  ``paper-exp`` or a gains file written by ``stagectl tune``).  The controller is
  designed for the nominal model; each sample's plant takes its own parameter values (a
  chunk runs as one batched simulation).  Metrics: the step metrics of
  :func:`stagectl.metrics.step.step_metrics`, or the following error of
  :func:`stagectl.metrics.tracking.tracking_errors`; peak drive voltage and coil current.
- ``flexure_xy``: the analytic model of the 4-PP flexure stage (Huang 2011, chapters
  3-5): first natural frequency (eq 4-17), input stiffness and the design constraints
  (bending and axial stress, buckling, t/r) over the notch-hinge dimensions.

Every adapter validates its tables, gives the nominal values and units of its
parameters and evaluates a chunk of samples into columns.  A sample whose evaluation
fails is recorded with ``status = "failed"`` and the reason; a simulation that
diverges with ``status = "unstable"``.

References
----------
.. [1] F. Wang et al., "Dynamic modeling and control of a novel XY positioning stage for
   semiconductor packaging", Trans. Inst. Meas. Control 37(2), 2014.
.. [2] J. Huang, "Design, Modeling and Control of a Compliant Parallel XY Micro-motion
   Stage with Complete Decoupling Property", MSc thesis, University of Macau, 2011.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import StagectlInputError

__all__ = ["get_stage", "STATUS_OK", "STATUS_FAILED", "STATUS_UNSTABLE"]

STATUS_OK, STATUS_FAILED, STATUS_UNSTABLE = "ok", "failed", "unstable"


def _err(where: str, key: str, msg: str) -> StagectlInputError:
    return StagectlInputError(f"{where}: {key}: {msg}")


def _only(tab: dict, allowed: set, section: str, where: str) -> None:
    extra = sorted(set(tab) - allowed)
    if extra:
        raise _err(where, f"{section}.{extra[0]}",
                   f"unknown entry (known: {', '.join(sorted(allowed))})")


def _model_path(tab: dict, where: str, base: Path | None) -> str | None:
    m = tab.get("model")
    if m is None:
        return None
    if not isinstance(m, str):
        raise _err(where, "stage.model", "must be a path string")
    p = Path(m)
    if not p.is_absolute() and base is not None:
        p = base / p
    if not p.is_file():
        raise _err(where, "stage.model", f"model file '{m}' does not exist")
    return str(p.resolve())


def _checks(schema) -> dict[str, str]:
    return {f.name: f.metadata.get("check", "finite") for f in dataclasses.fields(schema)
            if "check" in f.metadata}


def _check_values(values: dict[str, np.ndarray], checks: dict[str, str], res: "_Result") -> list[int]:
    """Mark samples with a parameter outside its model-file check as failed; the rest."""
    from ..params._loader import _CHECKS

    n = len(res.status)
    good = np.ones(n, dtype=bool)
    for name, arr in values.items():
        ok, msg = _CHECKS[checks.get(name, "finite")]
        arr = np.asarray(arr, dtype=float)
        fine = np.isfinite(arr) & np.fromiter((bool(ok(x)) for x in arr.tolist()), bool, n)
        for k in np.nonzero(~fine & good)[0]:
            res.fail(int(k), STATUS_FAILED, f"{name} = {arr[k]:.6g} " +
                     (msg if np.isfinite(arr[k]) else "is not finite"))
        good &= fine
    return np.nonzero(good)[0].tolist()


class _Result:
    """Columns of one evaluated chunk: metrics (nan until set), status and reason."""

    def __init__(self, n: int, metrics):
        self.metrics = {m: np.full(n, np.nan) for m in metrics}
        self.status = [STATUS_OK] * n
        self.reason = [""] * n

    def fail(self, k: int, status: str, reason: str) -> None:
        self.status[k] = status
        self.reason[k] = reason
        for v in self.metrics.values():
            v[k] = np.nan

    def columns(self) -> dict[str, Any]:
        return {**self.metrics, "status": self.status, "reason": self.reason}


# ---- VCM XY stage ----------------------------------------------------------------------


def get_stage(name: Any, where: str = "<study>"):
    """The sweep adapter of stage package ``name`` (``vcm_xy``, ``flexure_xy``, ...).

    Each stage package announces its adapter in ``stage.py`` (``SWEEP_ADAPTERS``); the
    registry (:func:`stagectl.stages.sweep_adapters`) collects them.

    Parameters
    ----------
    name : str
        ``[stage] name`` of a study.
    where : str
        File name for error messages.
    """
    from ..stages import sweep_adapters

    known = sweep_adapters()
    if name not in known:
        raise _err(where, "stage.name", f"{name!r} is not one of {', '.join(known)}")
    return known[name]
