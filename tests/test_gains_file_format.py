"""The gains file's controller structures: the generic file format (stagectl.tuning.gains_file)
knows the PID; the VCM cascade's entries live in its stage package
(stagectl.stages.vcm_xy.gains_file) and a file ``stagectl tune`` wrote still reads identically."""

import dataclasses
import json
from pathlib import Path

import pytest

from stagectl.errors import ModelFileError, StagectlInputError
from stagectl.tuning import gains_file as core
from stagectl.stages.vcm_xy import gains as vcm_gains
from stagectl.stages.vcm_xy import gains_file as vcm

DATA = Path(__file__).parent / "data"
# written by `stagectl tune --stage vcm-x --scenarios 2 --select 3 --mc 2 --max-iter 3 --out ...`
# before the cascade's format moved into the stage package (its [meta] model path shortened);
# the .expected.json beside it is what read_gains_file and cascade_gains() gave then
TUNED = DATA / "gains_vcm_x_tuned.toml"
EXPECTED = json.loads((DATA / "gains_vcm_x_tuned.expected.json").read_text())


def test_tuned_file_reads_as_before_moving_the_cascade_format():
    gf = core.read_gains_file(TUNED, stage="vcm-x", controller="cascade")
    assert gf.gains == EXPECTED["gains"]
    assert (gf.meta, gf.tuning, gf.verified) == (EXPECTED["meta"], EXPECTED["tuning"],
                                                 EXPECTED["verified"])
    for g in (vcm_gains.cascade_gains(gf), gf.cascade_gains(), gf.gains_object("cascade")):
        d = dataclasses.asdict(g)
        assert d.pop("label") == f"gains from {TUNED}"
        assert d == EXPECTED["cascade_gains"]
    # the text round trip: writing what was read gives the file byte for byte
    src = "stagectl tune --stage vcm-x (start point (IPOPT not kept))"
    assert f'source = "{src}"' in TUNED.read_text()


def test_tuned_file_round_trips_byte_for_byte(tmp_path):
    gf = core.read_gains_file(TUNED)
    out = core.write_gains_file(tmp_path / "g.toml", gf,
                                source="stagectl tune --stage vcm-x (start point (IPOPT not kept))")
    assert out.read_text() == TUNED.read_text()
    # and through cascade_file (the path `stagectl tune` takes), with the same tables: the
    # same file, which now says its position loop (the last [meta] entry)
    out2 = core.write_gains_file(tmp_path / "g2.toml", vcm.cascade_file(
        gf.cascade_gains(), "vcm-x", meta=gf.meta, tuning=gf.tuning, verified=gf.verified),
        source="stagectl tune --stage vcm-x (start point (IPOPT not kept))")
    text = TUNED.read_text()
    end_meta = text.index("\n\n[tuning]")
    assert out2.read_text() == text[:end_meta] + '\nposition_loop = "cascade"' + text[end_meta:]


def test_core_names_no_cascade_field_and_old_imports_still_work():
    import inspect

    text = inspect.getsource(core)
    for field in ("Kcp", "stribeck_velocity", "friction_compensation", "CascadeGains", "vcm_xy.cascade"):
        assert field not in text, field
    # the names that moved stay importable from the core module
    from stagectl.tuning.gains_file import CASCADE_OPTIONAL, CASCADE_TEXT, CASCADE_UNITS, cascade_file
    assert (CASCADE_UNITS, CASCADE_OPTIONAL, CASCADE_TEXT, cascade_file) == (
        vcm.CASCADE_UNITS, vcm.CASCADE_OPTIONAL, vcm.CASCADE_TEXT, vcm.cascade_file)
    from stagectl.stages.vcm_xy.gains import CASCADE_FORMAT, cascade_gains

    assert core.gains_format("cascade") is CASCADE_FORMAT
    assert CASCADE_FORMAT.build is cascade_gains
    assert {"cascade", "pid"} <= set(core.CONTROLLERS)
    with pytest.raises(AttributeError, match="no attribute 'NOPE'"):
        core.NOPE


def test_wrong_structure_and_unknown_controller_errors(tmp_path):
    gf = core.read_gains_file(TUNED)
    with pytest.raises(StagectlInputError, match="a cascade gains file, not a PID one"):
        gf.pid_gains()
    pid = core.GainsFile("pid", "vcm-x", {"kp": 2e4, "ki": 1e5, "kd": 80.0, "tf": 2e-4, "dt": 1e-4})
    with pytest.raises(StagectlInputError, match="a pid gains file, not a cascade one"):
        pid.cascade_gains()
    with pytest.raises(StagectlInputError, match="a pid gains file, not a cascade one"):
        vcm_gains.cascade_gains(pid)
    assert pid.pid_gains().kp == 2e4
    # the integrator input limit a PID file may record reaches the gains (0: none, absent)
    assert pid.pid_gains().integral_error_limit == 0.0
    lim = core.GainsFile("pid", "pzt-xy", {**pid.gains, "integral_error_limit": 3e-7})
    assert lim.pid_gains().integral_error_limit == 3e-7
    bad = tmp_path / "bad.toml"
    bad.write_text(TUNED.read_text().replace('controller = "cascade"', 'controller = "lqr"'))
    with pytest.raises(ModelFileError, match=r"key 'meta.controller': 'lqr' is not one of cascade, pid"):
        core.read_gains_file(bad)
    with pytest.raises(StagectlInputError, match="controller 'lqr' unknown"):
        core.write_gains_file(tmp_path / "x.toml", core.GainsFile("lqr", "vcm-x", {}))


def test_gains_file_stages_are_the_registered_stages(tmp_path, monkeypatch):
    """The core names no stage: a gains file may be for any stage of the registry, and
    a stage the registry does not know is refused with the registered ones listed."""
    import ast
    import inspect

    from stagectl.stages import _registry

    tree = ast.parse(inspect.getsource(core))
    docs = {id(n.body[0].value) for n in ast.walk(tree)
            if isinstance(n, (ast.Module, ast.FunctionDef, ast.ClassDef)) and n.body
            and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
    code_strings = {n.value for n in ast.walk(tree)
                    if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs}
    assert not code_strings & {"vcm-x", "vcm-y", "pzt-xy", "flexure-xy", "rrr"}
    assert core.STAGES == tuple(_registry.stage_names())
    assert {"vcm-x", "vcm-y", "pzt-xy"} <= set(core.STAGES)
    pid = {"kp": 2e4, "ki": 1e5, "kd": 80.0, "tf": 2e-4, "dt": 1e-4}
    with pytest.raises(StagectlInputError, match=r"stage 'toy-z' unknown \(known stages: vcm-x, "):
        core.write_gains_file(tmp_path / "toy.toml", core.GainsFile("pid", "toy-z", pid))
    vcm_x = _registry.get_stage("vcm-x")
    monkeypatch.setitem(_registry._STAGES, "toy-z", dataclasses.replace(vcm_x, name="toy-z"))
    path = core.write_gains_file(tmp_path / "toy.toml", core.GainsFile("pid", "toy-z", pid))
    assert core.read_gains_file(path, stage="toy-z", controller="pid").pid_gains().kp == 2e4
    assert "toy-z" in core.STAGES
    monkeypatch.delitem(_registry._STAGES, "toy-z")
    with pytest.raises(ModelFileError, match=r"key 'meta.stage': 'toy-z' is not one of vcm-x, "):
        core.read_gains_file(path)
