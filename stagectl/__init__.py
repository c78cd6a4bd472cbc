"""stagectl: design, simulate, tune and benchmark the control of precision XY stages.

Built on python-control.  Units are SI everywhere inside the package (m, s, V, A, N,
kg, rad); µm, ms and mm appear only at the edges (CLI, plots, reports).

The names a design script needs are here, imported on first use (so that
``import stagectl`` and ``stagectl --version`` stay fast)::

    import stagectl as sc

    p, _ = sc.load_vcm()                         # a stage's parameters (model file)
    plant = sc.vcm_sampled_plant(p, "x")         # friction, limits, encoder
    loop = sc.PIDController(sc.DiscretePID(1e4, 0.0, 30.0, dt=1e-4), measure="pos_table",
                            drive="u_cmd", reference=2e-3)
    res = sc.simulate(plant, loop, 0.1)
    sc.step_metrics(res.t, res["pos_table"], initial=0.0, target=2e-3, band=1.5e-6)

Layout: the generic core (:mod:`~stagectl.params`, :mod:`~stagectl.plants`,
:mod:`~stagectl.nonlinear`, :mod:`~stagectl.control`, :mod:`~stagectl.sim`,
:mod:`~stagectl.trajectories`, :mod:`~stagectl.metrics`, :mod:`~stagectl.mechanics`,
:mod:`~stagectl.kinematics`, :mod:`~stagectl.estimation`, :mod:`~stagectl.tuning`,
:mod:`~stagectl.report`) knows no particular stage; each stage is one package under
:mod:`stagectl.stages`, registered by name (:func:`get_stage`).
"""

from __future__ import annotations

import importlib

__version__ = "0.2.0"

#: public name -> module that defines it
_LAZY = {
    # stages
    "Stage": "stagectl.stages", "StepRun": "stagectl.stages",
    "get_stage": "stagectl.stages", "stage_names": "stagectl.stages",
    "register_stage": "stagectl.stages",
    "load_vcm": "stagectl.stages.vcm_xy.params", "VcmStageParams": "stagectl.stages.vcm_xy.params",
    "vcm_x_axis": "stagectl.stages.vcm_xy.plants", "vcm_y_axis": "stagectl.stages.vcm_xy.plants",
    "vcm_axis_with_drive": "stagectl.stages.vcm_xy.plants",
    "vcm_sampled_plant": "stagectl.stages.vcm_xy.plants",
    "CascadeGains": "stagectl.stages.vcm_xy.cascade",
    "CascadeController": "stagectl.stages.vcm_xy.cascade",
    "simulate_axis": "stagectl.stages.vcm_xy.cascade",
    "step_reference": "stagectl.stages.vcm_xy.cascade",
    "load_flexure": "stagectl.stages.flexure_xy.params",
    "flexure_xy_stage": "stagectl.stages.flexure_xy.plants",
    "load_pzt": "stagectl.stages.pzt_xy.params",
    "pzt_flexure_plant": "stagectl.stages.pzt_xy.plants",
    "pzt_actuator": "stagectl.stages.pzt_xy.plants",
    "make_pzt_controller": "stagectl.stages.pzt_xy.feedforward",
    "VoltagePlayback": "stagectl.stages.pzt_xy.feedforward",
    "PztDrivenController": "stagectl.stages.pzt_xy.plants",
    "pzt_xy_plant": "stagectl.stages.pzt_xy.plants",
    "stage_compliance": "stagectl.stages.flexure_xy.mechanisms",
    "natural_frequencies": "stagectl.stages.flexure_xy.dynamics",
    "design_check": "stagectl.stages.flexure_xy.limits",
    "load_rrr": "stagectl.stages.rrr.params",
    # core
    "read_model_file": "stagectl.params", "param": "stagectl.params", "build": "stagectl.params",
    "plant_summary": "stagectl.plants",
    "StribeckFriction": "stagectl.nonlinear.friction",
    "PreisachModel": "stagectl.nonlinear.preisach",
    "PreisachIdentifier": "stagectl.nonlinear.preisach",
    "PreisachInverse": "stagectl.nonlinear.preisach",
    "decaying_sine_voltage": "stagectl.nonlinear.preisach",
    "DiscretePID": "stagectl.control.pid", "PIDController": "stagectl.control.pid",
    "PlantElement": "stagectl.plants.elements", "check_element": "stagectl.plants.elements",
    "SampledPlant": "stagectl.sim", "SimulationResult": "stagectl.sim", "simulate": "stagectl.sim",
    "Trajectory": "stagectl.trajectories", "Step": "stagectl.trajectories",
    "SCurveMove": "stagectl.trajectories", "ParabolicMove": "stagectl.trajectories",
    "Circle": "stagectl.trajectories", "MoveSequence": "stagectl.trajectories",
    "Dwell": "stagectl.trajectories", "line45": "stagectl.trajectories",
    "TimeWarp": "stagectl.trajectories",
    "load_trajectory_csv": "stagectl.trajectories",
    "step_metrics": "stagectl.metrics.step", "StepMetrics": "stagectl.metrics.step",
    "tracking_errors": "stagectl.metrics.tracking",
    "circle_contour_error": "stagectl.metrics.tracking",
    "iso230_2": "stagectl.metrics.iso230",
    "ConstantJacobianStage": "stagectl.kinematics",
    "exact_workspace": "stagectl.kinematics", "central_slice": "stagectl.kinematics",
    "constant_slice": "stagectl.kinematics", "max_area_level": "stagectl.kinematics",
    "largest_circle": "stagectl.kinematics", "largest_square": "stagectl.kinematics",
    "hinge_compliance": "stagectl.mechanics.hinges",
    "encoder_kalman": "stagectl.estimation.kalman", "model_kalman": "stagectl.estimation.kalman",
    "PidTuner": "stagectl.tuning.pid",
    "StagectlInputError": "stagectl.errors",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'stagectl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
