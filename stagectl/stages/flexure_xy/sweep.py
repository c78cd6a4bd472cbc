"""The flexure stage's sweep adapter: the analytic design model over the notch-hinge
dimensions (see :mod:`stagectl.sweep.stages`)."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np

from ...errors import StagectlInputError
from ...sweep.stages import (STATUS_FAILED, _check_values, _checks, _err,
                             _model_path, _only, _Result)

__all__ = ["FlexureStage"]


@functools.lru_cache(maxsize=8)
def _flexure(model: str | None):
    from .params import load_flexure

    return load_flexure(model)[0]


class FlexureStage:
    """Adapter of the 4-PP flexure stage: the analytic design model at each sample.

    Varied parameters: the hinge and link dimensions ``r, t, w, l1, l2``, the platform
    mass and the material's ``E``, ``density``, ``yield_strength``.
    """

    name = "flexure_xy"
    fixed_parameters: dict[str, str] = {}
    default_worst = {"frequency_hz": "min", "feasible": "min"}
    _GEOMETRY = ("r", "t", "w", "l1", "l2", "platform_mass")
    _MATERIAL = ("E", "density", "yield_strength")

    @property
    def units(self) -> dict[str, str]:
        from .params import FlexureGeometry, Material

        u = {f.name: f.metadata["unit"] for f in dataclasses.fields(FlexureGeometry)}
        u.update({f.name: f.metadata["unit"] for f in dataclasses.fields(Material)})
        return {k: u[k] for k in self._GEOMETRY + self._MATERIAL}

    def check_stage(self, tab: dict, where: str, base) -> dict:
        _only(tab, {"name", "model"}, "stage", where)
        model = _model_path(tab, where, base)
        try:
            _flexure(model)
        except StagectlInputError as exc:
            raise StagectlInputError(f"{where}: stage.model: {exc}") from None
        return {"name": self.name, "model": model}

    def nominal(self, stage: dict) -> dict[str, float]:
        p = _flexure(stage["model"])
        out = {k: float(getattr(p.geometry, k)) for k in self._GEOMETRY}
        out.update({k: float(getattr(p.material, k)) for k in self._MATERIAL})
        return out

    def check_controller(self, tab: dict, where: str, base, stage: dict) -> dict:
        if tab:
            raise _err(where, "[controller]", "stage flexure_xy has no controller")
        return {}

    def check_experiment(self, tab: dict, where: str) -> dict:
        kind = tab.get("type", "design")
        if kind != "design":
            raise _err(where, "experiment.type", f"{kind!r}: stage flexure_xy runs \"design\"")
        _only(tab, {"type", "formula", "force"}, "experiment", where)
        from ...mechanics.hinges import formula_set

        try:
            formula = formula_set(tab.get("formula", "yong2008"))
        except StagectlInputError as exc:
            raise _err(where, "experiment.formula", str(exc)) from None
        force = tab.get("force", "operating")
        if not isinstance(force, str):
            raise _err(where, "experiment.force", "must be a string")
        return {"type": "design", "formula": formula, "force": force}

    def metrics(self, experiment: dict) -> tuple[str, ...]:
        from .limits import CONSTRAINT_NAMES

        return ("frequency_hz", "input_stiffness_N_per_m", "max_constraint", "feasible") + \
            tuple(f"g_{c}" for c in CONSTRAINT_NAMES)

    def evaluate(self, study, indices, values: dict[str, np.ndarray]) -> dict[str, Any]:
        from .design import evaluate_design
        from .params import FlexureGeometry, Material

        n = len(indices)
        res = _Result(n, study.metrics)
        p0 = _flexure(study.stage["model"])
        ex = study.experiment
        for k in _check_values(values, {**_checks(FlexureGeometry), **_checks(Material)}, res):
            v = {name: float(values[name][k]) for name in values}
            geo = dataclasses.replace(p0.geometry, **{a: b for a, b in v.items() if a in self._GEOMETRY})
            mat = dataclasses.replace(p0.material, **{a: b for a, b in v.items() if a in self._MATERIAL})
            p = dataclasses.replace(p0, geometry=geo, material=mat)
            try:
                f, ks, cons = evaluate_design(p, [geo.r, geo.t, geo.l1, geo.l2],
                                              formula=ex["formula"], force=ex["force"])
            except Exception as exc:          # noqa: BLE001 - recorded, not raised
                res.fail(k, STATUS_FAILED, f"{type(exc).__name__}: {exc}")
                continue
            if not (math.isfinite(f) and math.isfinite(ks)):
                res.fail(k, STATUS_FAILED, "non-finite frequency or stiffness")
                continue
            g = max(cons.values())
            m = {"frequency_hz": f, "input_stiffness_N_per_m": ks, "max_constraint": g,
                 "feasible": float(g <= 0.0), **{f"g_{c}": x for c, x in cons.items()}}
            for name in study.metrics:
                res.metrics[name][k] = m[name]
        return res.columns()
