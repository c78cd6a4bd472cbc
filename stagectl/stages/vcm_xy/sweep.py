"""The VCM stage's sweep adapter: steps and S-curve moves of one axis under a PID or the
cascade, a chunk of samples as one batched simulation (see :mod:`stagectl.sweep.stages`)."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import StagectlInputError
from .plants import check_axis
from ...sweep.stages import (STATUS_FAILED, STATUS_UNSTABLE, _check_values, _checks,
                             _err, _model_path, _only, _Result)

__all__ = ["VcmStage"]


_STEP_METRICS = ("settling_time_s", "overshoot_pct", "overshoot_m", "rise_time_s",
                 "undershoot_m", "steady_state_error_m", "steady_state_max_error_m", "settled",
                 "peak_voltage_V", "peak_current_A")
_STEP_FIELDS = _STEP_METRICS[:-3]
_TRACK_METRICS = ("tracking_max_abs_m", "tracking_rms_m", "final_error_m", "peak_voltage_V",
                  "peak_current_A")
#: a run whose position leaves this many step heights around the target diverged
_DIVERGED = 100.0


@functools.lru_cache(maxsize=8)
def _vcm(model: str | None):
    from .params import load_vcm

    return load_vcm(model)[0]


class VcmStage:
    """Adapter of the VCM XY stage: a step of one axis under a PID or the cascade.

    Varied parameters are fields of :class:`stagectl.stages.vcm_xy.params.VcmStageParams` (except
    those that set limits shared by a batch, :attr:`fixed_parameters`).
    """

    name = "vcm_xy"
    fixed_parameters = {
        "U_max": "it sets the drive limit shared by a batch",
        "Ks": "it sets the drive limit shared by a batch",
        "encoder_resolution": "it sets the quantiser shared by a batch",
    }
    default_worst = {"settled": "min"}

    @property
    def units(self) -> dict[str, str]:
        from .params import VcmStageParams

        return {f.name: f.metadata["unit"] for f in dataclasses.fields(VcmStageParams) if "unit" in f.metadata}

    def check_stage(self, tab: dict, where: str, base) -> dict:
        _only(tab, {"name", "model", "axis"}, "stage", where)
        axis = tab.get("axis", "x")
        check_axis(axis, f"{where}: stage.axis")
        model = _model_path(tab, where, base)
        try:
            _vcm(model)
        except StagectlInputError as exc:
            raise StagectlInputError(f"{where}: stage.model: {exc}") from None
        return {"name": self.name, "model": model, "axis": axis}

    def nominal(self, stage: dict) -> dict[str, float]:
        p = _vcm(stage["model"])
        return {n: float(getattr(p, n)) for n in p.physical_fields()}

    def check_controller(self, tab: dict, where: str, base, stage: dict) -> dict:
        from ...sweep.study import quantity

        kind = tab.get("type", "pid")
        p = _vcm(stage["model"])
        if kind == "pid":
            _only(tab, {"type", "kp", "ki", "kd", "tf", "dt", "anti_windup"}, "controller", where)
            if "kp" not in tab:
                raise _err(where, "controller.kp", "missing (position PID gain [V/m])")
            out = {"type": "pid"}
            for k, unit in (("kp", None), ("ki", None), ("kd", None)):
                v = quantity(tab.get(k, 0.0), unit, f"controller.{k}", where)
                if v < 0:
                    raise _err(where, f"controller.{k}", f"{v:g} must be >= 0")
                out[k] = v
            out["dt"] = quantity(tab.get("dt", 1.0 / p.position_rate), "s", "controller.dt", where)
            out["tf"] = quantity(tab.get("tf", out["dt"]), "s", "controller.tf", where)
            if out["dt"] <= 0 or out["tf"] < 0:
                raise _err(where, "controller.dt", "dt must be > 0 and tf >= 0")
            aw = tab.get("anti_windup", "clamp")
            if aw not in ("clamp", "backcalc", "none"):
                raise _err(where, "controller.anti_windup", f"{aw!r} is not clamp, backcalc or none")
            out["anti_windup"] = aw
            return out
        if kind == "cascade":
            _only(tab, {"type", "gains"}, "controller", where)
            gains = tab.get("gains", "design-rule")
            if not isinstance(gains, str):
                raise _err(where, "controller.gains", "must be a gain-set name or a file path")
            from .cascade import GAIN_SETS

            if gains not in GAIN_SETS:
                g = Path(gains)
                if not g.is_absolute() and base is not None:
                    g = base / g
                if not g.is_file():
                    raise _err(where, "controller.gains", f"'{gains}' is neither one of "
                                                          f"{', '.join(GAIN_SETS)} nor a file")
                gains = str(g.resolve())
            out = {"type": "cascade", "gains": gains}
            from .cascade import CascadeDesign, resolve_gains

            try:
                resolve_gains(gains, p, stage["axis"], CascadeDesign.from_model(stage["model"]))
            except StagectlInputError as exc:
                raise StagectlInputError(f"{where}: controller.gains: {exc}") from None
            return out
        raise _err(where, "controller.type", f"{kind!r} is not pid or cascade")

    def check_experiment(self, tab: dict, where: str) -> dict:
        from ...sweep.study import quantity

        kind = tab.get("type", "step")
        if kind not in ("step", "track"):
            raise _err(where, "experiment.type", f"{kind!r}: stage vcm_xy runs \"step\" or "
                                                  "\"track\"")
        common = {"type", "start", "duration", "substeps"}
        if kind == "step":
            _only(tab, common | {"height", "band"}, "experiment", where)
        else:
            _only(tab, common | {"distance", "move_time"}, "experiment", where)
        out = {"type": kind,
               "start": quantity(tab.get("start", 0.0), "m", "experiment.start", where),
               "duration": quantity(tab.get("duration", 0.2), "s", "experiment.duration", where)}
        if kind == "step":
            out["height"] = quantity(tab.get("height", 2e-3), "m", "experiment.height", where)
            out["band"] = quantity(tab.get("band", 1.5e-6), "m", "experiment.band", where)
            if out["band"] <= 0:
                raise _err(where, "experiment.band", "must be > 0")
        else:
            # a jerk-limited S-curve move of `distance` in `move_time`, then rest
            out["height"] = quantity(tab.get("distance", 5e-3), "m", "experiment.distance", where)
            out["move_time"] = quantity(tab.get("move_time", 0.1), "s", "experiment.move_time",
                                        where)
            if not 0 < out["move_time"] <= out["duration"]:
                raise _err(where, "experiment.move_time", "must be > 0 and <= duration")
        out["substeps"] = tab.get("substeps", 4)
        if isinstance(out["substeps"], bool) or not isinstance(out["substeps"], int) \
                or out["substeps"] < 1:
            raise _err(where, "experiment.substeps", f"{out['substeps']!r} must be a whole number >= 1")
        if out["height"] == 0:
            raise _err(where, "experiment.height" if kind == "step" else "experiment.distance",
                       "must not be 0")
        if out["duration"] <= 0:
            raise _err(where, "experiment.duration", "must be > 0")
        return out

    def metrics(self, experiment: dict) -> tuple[str, ...]:
        return _STEP_METRICS if experiment["type"] == "step" else _TRACK_METRICS

    def _trajectory(self, study):
        """The reference: the step command (cascade: its design motion profile) or the move."""
        from .cascade import CascadeDesign, step_reference
        from ...trajectories import SCurveMove

        ex, stage = study.experiment, study.stage
        x0, x1 = ex["start"], ex["start"] + ex["height"]
        if ex["type"] == "track":
            return SCurveMove.with_duration(x0, x1, ex["move_time"], axis=stage["axis"])
        if study.controller["type"] == "cascade":
            return step_reference(x0, x1, axis=stage["axis"], duration=ex["duration"],
                                  design=CascadeDesign.from_model(stage["model"]))
        return None                                  # the PID takes the ideal step

    def _controller(self, study, traj):
        from .cascade import CascadeController, CascadeDesign, resolve_gains
        from .coil_profile import CoilProfile
        from ...control.pid import DiscretePID, PIDController

        ctrl, stage = study.controller, study.stage
        p = _vcm(stage["model"])
        if ctrl["type"] == "cascade":
            gains = resolve_gains(ctrl["gains"], p, stage["axis"],
                                  CascadeDesign.from_model(stage["model"]))
            profile = CoilProfile.from_params(p, stage["axis"], gains.friction_linear_zone)
            return CascadeController(gains, traj, axis=stage["axis"], coil_profile=profile)
        lim = p.U_max / p.Ks
        pid = DiscretePID(ctrl["kp"], ctrl["ki"], ctrl["kd"], dt=ctrl["dt"], tf=ctrl["tf"],
                          u_min=-lim, u_max=lim, anti_windup=ctrl["anti_windup"])
        ref = (study.experiment["start"] + study.experiment["height"] if traj is None
               else (lambda t: traj.evaluate(np.atleast_1d(t)).pos[0]))
        return PIDController(pid, measure="pos_table", drive="u_cmd", reference=ref)

    def evaluate(self, study, indices, values: dict[str, np.ndarray]) -> dict[str, Any]:
        from ...metrics.step import step_metrics
        from ...metrics.tracking import tracking_errors
        from .params import VcmStageParams
        from .plants import vcm_sampled_plant
        from ...sim import simulate

        n = len(indices)
        res = _Result(n, study.metrics)
        p0 = _vcm(study.stage["model"])
        good = _check_values(values, _checks(VcmStageParams), res)
        ex = study.experiment
        x0, x1 = ex["start"], ex["start"] + ex["height"]
        traj = self._trajectory(study)

        def run(ks):
            pb = dataclasses.replace(p0, **{name: np.asarray(v)[ks] for name, v in values.items()})
            plant = vcm_sampled_plant(pb, study.stage["axis"])
            r = simulate(plant, self._controller(study, traj), ex["duration"],
                         substeps=ex["substeps"],
                         x0={"pos_table": x0}, record_states=False, threads=1)
            return r.t, np.atleast_2d(r["pos_table"]), np.atleast_2d(r["u_cmd"]), \
                np.atleast_2d(r["i_coil"])

        runs = []
        if good:
            try:
                runs.append((good, run(good)))
            except Exception:                 # isolate the sample(s) that break the batch
                for k in good:
                    try:
                        runs.append(([k], run([k])))
                    except Exception as exc:  # noqa: BLE001 - recorded, not raised
                        res.fail(k, STATUS_FAILED, f"{type(exc).__name__}: {exc}")
        ref = None
        for ks, (t, pos, u, cur) in runs:
            for j, k in enumerate(ks):
                y = pos[j]
                if not np.all(np.isfinite(y)) or \
                        np.max(np.abs(y - x1)) > _DIVERGED * abs(ex["height"]):
                    res.fail(k, STATUS_UNSTABLE, "position diverged (non-finite or beyond "
                                                 f"{_DIVERGED:g} step heights)")
                    continue
                if ex["type"] == "step":
                    sm = step_metrics(t, y, initial=x0, target=x1, band=ex["band"])
                    m = {f: getattr(sm, f) for f in _STEP_FIELDS}
                    m["settled"] = float(sm.settled)
                else:
                    if ref is None:
                        ref = traj.evaluate(t).pos[0]
                    e = tracking_errors(ref[None], y[None], axes=("pos",), contour=False)
                    m = {"tracking_max_abs_m": e.axes["pos"].max_abs,
                         "tracking_rms_m": e.axes["pos"].rms,
                         "final_error_m": float(abs(y[-1] - x1))}
                m["peak_voltage_V"] = float(np.max(np.abs(u[j])) * p0.Ks)
                m["peak_current_A"] = float(np.max(np.abs(cur[j])))
                for name in study.metrics:
                    res.metrics[name][k] = m[name]
        return res.columns()


# ---- flexure XY stage ------------------------------------------------------------------
