"""Perturbed VCM plants: parameters scaled by factors, for robustness studies.

A controller is designed on one parameter set (the model) and run on another (the
plant).  :func:`scale_vcm_params` multiplies named fields of
:class:`~stagectl.stages.vcm_xy.params.VcmStageParams` by factors; two group keys scale
several fields together:

- ``friction``: ``Fc``, ``Fst`` and ``mu`` (eq 5 of Wang et al. 2014, Coulomb,
  static and viscous parts together);
- ``mass``: the moving masses ``Mr``, ``M1``, ``M2``, ``M3``.

Examples
--------
>>> from stagectl.stages.vcm_xy.params import load_vcm
>>> p, _ = load_vcm()
>>> q = scale_vcm_params(p, {"friction": 2.0, "M3": 1.2})
>>> q.Fc, q.Fst, q.mu, round(q.M3, 4)
(22.0, 18.0, 240.0, 4.8072)
"""

from __future__ import annotations

import dataclasses
import math
from typing import Iterable, Mapping

from ...errors import StagectlInputError
from .params import VcmStageParams

__all__ = ["SCALE_GROUPS", "scale_vcm_params", "parse_scales"]

#: Group keys and the fields each scales.
SCALE_GROUPS = {"friction": ("Fc", "Fst", "mu"), "mass": ("Mr", "M1", "M2", "M3")}


def _fields() -> list[str]:
    return [f.name for f in dataclasses.fields(VcmStageParams)]


def scale_vcm_params(p: VcmStageParams, scales: Mapping[str, float]) -> VcmStageParams:
    """``p`` with fields multiplied by factors.

    Parameters
    ----------
    p : VcmStageParams
        Parameters to perturb.
    scales : mapping
        ``{key: factor}``; a key is a field of :class:`VcmStageParams` or a group of
        :data:`SCALE_GROUPS`; a factor is finite and >= 0.  Factors of the same
        field multiply.

    Raises
    ------
    StagectlInputError
        For an unknown key or a negative / non-finite factor.
    """
    names = _fields()
    factor = {}
    for key, f in scales.items():
        try:
            f = float(f)
        except (TypeError, ValueError):
            raise StagectlInputError(f"plant scale {key}={f!r}: the factor is not a number") from None
        if not (math.isfinite(f) and f >= 0):
            raise StagectlInputError(f"plant scale {key}={f!r}: the factor must be finite and >= 0")
        targets = SCALE_GROUPS.get(key, (key,) if key in names else None)
        if targets is None:
            raise StagectlInputError(f"unknown plant scale key '{key}' (use a model parameter such "
                                     f"as Fc, Fst, mu, M3, or a group: {', '.join(SCALE_GROUPS)})")
        for t in targets:
            factor[t] = factor.get(t, 1.0) * f
    return dataclasses.replace(p, **{k: getattr(p, k) * f for k, f in factor.items()})


def parse_scales(items: Iterable[str] | None) -> dict[str, float]:
    """``["Fc=2", "mass=1.2"]`` -> ``{"Fc": 2.0, "mass": 1.2}`` (keys checked later).

    Parameters
    ----------
    items : iterable of str
        ``KEY=FACTOR`` texts.
    """
    out: dict[str, float] = {}
    for text in items or ():
        key, sep, val = text.partition("=")
        key = key.strip()
        if not sep or not key:
            raise StagectlInputError(f"--plant-scale '{text}': expected KEY=FACTOR, e.g. Fc=2")
        try:
            v = float(val)
        except ValueError:
            raise StagectlInputError(f"--plant-scale '{text}': '{val}' is not a number") from None
        if key not in _fields() and key not in SCALE_GROUPS:
            raise StagectlInputError(f"--plant-scale: unknown key '{key}' (use a model parameter "
                                     f"such as Fc, Fst, mu, M3, or a group: {', '.join(SCALE_GROUPS)})")
        if not (math.isfinite(v) and v >= 0):
            raise StagectlInputError(f"--plant-scale '{text}': the factor must be finite and >= 0")
        out[key] = out.get(key, 1.0) * v
    return out
