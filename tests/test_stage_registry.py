"""The stage registry: built-in stages by name, and a fourth stage added from a folder.

A toy stage (a mass on a damper driven by a force, position PID) lives in a temporary
folder with its own model file; the real ``stagectl`` command finds it through
``STAGECTL_STAGES`` and runs ``plant`` and ``step`` on it.
"""

import json
import os
import sys
import textwrap

import pytest

from stagectl.cli import main
from stagectl.errors import StagectlInputError
from stagectl.stages import Stage, get_stage, stage_names

TOY_MODEL = """\
[meta]
title = "toy stage"
reference = "textbook mass-damper"

[mass]
value = 2.0
unit = "kg"
source = "assumed: test stage"

[damping]
value = 40.0
unit = "N*s/m"
source = "assumed: test stage"
"""

TOY_MODULE = '''
"""A toy stage: a 2 kg mass on a 40 N s/m damper, force-driven, PD position loop
(kp = 4e4 N/m, kd + c = 600 N s/m: omega_n = 141 rad/s, zeta = 1.06)."""
from dataclasses import dataclass
from pathlib import Path

import control as ct
import numpy as np

from stagectl.control.pid import DiscretePID, PIDController
from stagectl.params import build, param, read_model_file
from stagectl.sim import SampledPlant, simulate
from stagectl.stages import Stage, StepRun

MODEL = Path(__file__).with_name("toy.toml")


@dataclass(frozen=True)
class ToyParams:
    mass: float = param("kg")
    damping: float = param("N*s/m")


def load(path=None):
    mf = read_model_file(path or MODEL)
    return build(ToyParams, mf), mf


def plant(p):
    A = [[0.0, 1.0], [0.0, -p.damping / p.mass]]
    return ct.ss(A, [[0.0], [1.0 / p.mass]], [[1.0, 0.0], [0.0, 1.0]], 0,
                 inputs=["f"], outputs=["pos", "vel"], states=["pos", "vel"], name="toy")


def step(p, *, model=None, height, start, duration, gains=None):
    loop = PIDController(DiscretePID(4e4, 0.0, 560.0, dt=1e-4, tf=2e-4, u_min=-50, u_max=50),
                         measure="pos", drive="f", reference=start + height)
    res = simulate(SampledPlant(plant(p)), loop, duration)
    return StepRun(res, "pos", start, start + height, drive="f", drive_unit="N")


STAGES = [Stage(name="toy", title="toy mass-damper stage", model="toy.toml", load=load,
                plant=plant, step=step, default_height=1e-3, default_duration=0.3,
                default_band=1e-6)]
'''


@pytest.fixture
def toy_env(tmp_path):
    (tmp_path / "toy.toml").write_text(TOY_MODEL)
    (tmp_path / "toy_stage.py").write_text(textwrap.dedent(TOY_MODULE))
    env = dict(os.environ, PYTHONPATH=str(tmp_path) + os.pathsep + os.environ.get("PYTHONPATH", ""),
               STAGECTL_STAGES="toy_stage")
    return env


def test_builtin_stages_registered():
    assert stage_names()[:5] == ["vcm-x", "vcm-y", "rrr", "flexure-xy", "pzt-xy"]
    assert isinstance(get_stage("vcm-x"), Stage)


def test_unknown_stage_lists_known(capsys):
    assert main(["plant", "vcm-z", "--json"]) == 2
    err = capsys.readouterr().err
    assert "unknown stage 'vcm-z'" in err and "vcm-x" in err and "pzt-xy" in err
    with pytest.raises(StagectlInputError, match="known stages: vcm-x"):
        get_stage("nope")


@pytest.mark.parametrize("name, states, inputs", [
    ("flexure-xy", 4, ["d_x", "d_y"]),
    ("pzt-xy", 4, ["d_x", "d_y"]),
    ("rrr", 0, ["d_1", "d_2", "d_3"]),
])
def test_plant_json_for_every_stage(capsys, name, states, inputs):
    assert main(["plant", name, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["plant"] == name and len(d["states"]) == states and d["inputs"] == inputs
    assert d["model_file"].endswith(".toml")


def test_rrr_plant_is_the_jacobian(capsys):
    # seed 002 eq 1: the theoretical Jacobian maps equal actuator strokes to pure x, y
    # motion plus a rotation; its feed-through is the Jacobian itself
    from stagectl.stages.rrr.params import load_rrr
    from stagectl.stages.rrr.stage import rrr_kinematics
    import numpy as np

    p, _ = load_rrr()
    sys_ = rrr_kinematics(p)
    np.testing.assert_array_equal(sys_.D, np.asarray(p.jacobian(p.names[0]).value))


def test_toy_fourth_stage_plant_and_step(toy_env, tmp_path, monkeypatch, capsys):
    # the commands through main() in this process, the registry loaded afresh from the
    # environment a new process would see (STAGECTL_STAGES and the module on the path);
    # the entry point itself has its one smoke test in test_params_and_cli.py
    from stagectl.stages import _registry

    monkeypatch.setenv("STAGECTL_STAGES", toy_env["STAGECTL_STAGES"])
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in ("_STAGES", "_EXPERIMENTS", "_SWEEP"):
        monkeypatch.setattr(_registry, name, dict(getattr(_registry, name)))
    monkeypatch.setattr(_registry, "_loaded", False)
    monkeypatch.delitem(sys.modules, "toy_stage", raising=False)
    try:
        assert main(["plant", "toy", "--json"]) == 0
        d = json.loads(capsys.readouterr().out)
        assert main(["step", "--stage", "toy", "--json"]) == 0
    finally:
        sys.modules.pop("toy_stage", None)
    assert d["states"] == ["pos", "vel"] and d["inputs"] == ["f"]
    # poles of m s^2 + c s: 0 and -c/m = -20 1/s
    assert sorted(p[0] for p in d["poles"]) == pytest.approx([-20.0, 0.0], abs=1e-9)
    s = json.loads(capsys.readouterr().out)
    assert "toy" in _registry._STAGES
    assert s["stage"] == "toy" and s["target_m"] == pytest.approx(1e-3, rel=1e-12, abs=0)
    assert s["settled"] and s["settling_time_s"] < 0.3
    assert abs(s["steady_state_error_m"]) < 1e-6
    # its drive is a force: the peak is named by its unit, not as a voltage
    assert s["peak_drive_N"] > 0 and not any(k.startswith("peak_voltage") for k in s)
    assert main(["step", "--stage", "flexure-xy"]) == 2
    assert "no position loop" in capsys.readouterr().err
