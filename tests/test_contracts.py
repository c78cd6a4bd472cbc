"""Contracts checked where they are taken: parameter schemas and the controller protocol."""
import pytest


def test_parameters_validate_however_built():
    import dataclasses

    import numpy as np
    import pytest

    from stagectl.errors import StagectlInputError
    from stagectl.stages.vcm_xy.params import load_vcm

    p, _ = load_vcm()
    with pytest.raises(StagectlInputError, match=r"VcmStageParams.M3 = -1 kg must be > 0"):
        dataclasses.replace(p, M3=-1.0)
    with pytest.raises(StagectlInputError, match=r"VcmStageParams.Fc = -2 N must be >= 0"):
        dataclasses.replace(p, Fc=np.array([1.0, -2.0]))       # one bad draw of a batch
    with pytest.raises(StagectlInputError, match="Rm: nan is not finite"):
        dataclasses.replace(p, Rm=float("nan"))
    assert dataclasses.replace(p, M3=np.array([3.0, 4.0])).batched


def test_controller_contract_checked_with_clear_errors():
    import pytest

    from stagectl.control.pid import DiscretePID, PIDController
    from stagectl.control.protocol import Controller, check_controller
    from stagectl.errors import StagectlInputError
    from stagectl.stages.vcm_xy.params import load_vcm
    from stagectl.stages.vcm_xy.plants import vcm_sampled_plant

    plant = vcm_sampled_plant(load_vcm()[0], "x")
    good = PIDController(DiscretePID(1.0, dt=1e-4), measure="pos_table", drive="u_cmd",
                         reference=1e-3)
    assert isinstance(good, Controller)
    check_controller(good, plant)

    class NoStep:
        dt, inputs, outputs = 1e-4, ["pos_table"], ["u_cmd"]

        def reset(self):
            pass

    with pytest.raises(StagectlInputError, match=r"NoStep: missing method 'step\(\)'"):
        check_controller(NoStep())
    bad_dt = NoStep()
    bad_dt.dt, bad_dt.step = -1.0, lambda t, y: y
    with pytest.raises(StagectlInputError, match="dt = -1.0 s must be > 0"):
        check_controller(bad_dt)
    wrong = PIDController(DiscretePID(1.0, dt=1e-4), measure="pos", drive="u_cmd", reference=0.0)
    with pytest.raises(StagectlInputError, match="measures 'pos', which is not an output"):
        check_controller(wrong, plant)


def test_oversized_runs_refused_before_any_work(capsys):
    # 1e5 s at the 40 kHz current loop: 4e9 ticks, hundreds of GiB -- the flag's limit
    # refuses it at the command line, the simulator's size check in the library
    import pytest

    from stagectl.cli import main
    from stagectl.errors import StagectlInputError
    from stagectl.sim import check_run_size

    with pytest.raises(SystemExit) as exc:
        main(["step", "--axis", "x", "--duration", "1e5s"])
    assert exc.value.code == 2
    assert "--duration: '1e5s' = 100000 s is above the limit 10 s" in capsys.readouterr().err
    with pytest.raises(StagectlInputError, match=r"t_final = 100000 s .*GiB of records.*shorten"):
        check_run_size(1e5, 2.5e-5)


def test_bare_length_refused_with_a_hint(capsys):
    import pytest

    from stagectl.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["step", "--axis", "x", "--height", "2"])
    assert exc.value.code == 2
    assert "'2' has no unit: give one, e.g. 2mm" in capsys.readouterr().err


def test_pipes_and_devices_are_not_read_or_replaced(tmp_path, capsys):
    # a FIFO would be read forever; a device node must not be renamed over
    import os

    import pytest

    from stagectl.cli import main
    from stagectl.errors import DataFileError
    from stagectl.io import write_atomic

    fifo = tmp_path / "record.csv"
    os.mkfifo(fifo)
    assert main(["step", "--data", str(fifo), "--initial", "0mm", "--target", "2mm"]) == 2
    assert "not a regular file" in capsys.readouterr().err
    assert main(["plant", "vcm-x", "--model", str(fifo)]) == 2
    assert "not a regular file" in capsys.readouterr().err
    with pytest.raises(DataFileError, match="not a regular file"):
        write_atomic(fifo, "x")
    with pytest.raises(DataFileError, match="not a regular file"):
        write_atomic("/dev/null", "x")


def test_an_output_never_overwrites_an_input(tmp_path, capsys):
    import shutil

    from stagectl.cli import main
    from stagectl.params import bundled_model_path

    model = tmp_path / "m.toml"
    shutil.copy(bundled_model_path("vcm_xy.toml"), model)
    before = model.read_bytes()
    assert main(["tune", "--axis", "x", "--model", str(model), "--out", str(model)]) == 2
    assert "--out" in capsys.readouterr().err
    assert model.read_bytes() == before


@pytest.mark.parametrize("model, old, new, expected", [
    # a key with a default: the misspelt one is unknown, with the closest known key
    ("vcm_xy.toml", "[control.zeta]", "[control.zetta]",
     "key 'control.zetta': unknown key (did you mean 'control.zeta'?)"),
    # a required key: the error names the missing one
    ("flexure_xy.toml", "[geometry.r]", "[geometry.radius]", "key 'geometry.r': missing"),
    ("pzt_stage.toml", "[sensor.noise_std]", "[sensor.noise_sd]", "key 'sensor.noise_std': missing"),
    # an extra key nobody reads
    ("vcm_xy.toml", "[control.zeta]", "[control.bogus]\nvalue = 1.0\nunit = \"1\"\nsource = \"x\"\n\n[control.zeta]",
     "key 'control.bogus': unknown key"),
])
def test_misspelt_model_key_is_an_error(tmp_path, model, old, new, expected):
    # a misspelt key used to be ignored and the field's default used in its place
    from stagectl.errors import ModelFileError
    from stagectl.params import bundled_model_path
    from stagectl.stages import get_stage

    text = bundled_model_path(model).read_text(encoding="utf-8")
    assert old in text
    f = tmp_path / model
    f.write_text(text.replace(old, new), encoding="utf-8")
    stage = {"vcm_xy.toml": "vcm-x", "flexure_xy.toml": "flexure-xy", "pzt_stage.toml": "pzt-xy"}[model]
    with pytest.raises(ModelFileError) as exc:
        get_stage(stage).load(f)
    assert expected in str(exc.value)


@pytest.fixture(scope="module")
def rrr_runs(tmp_path_factory):
    """Two quick ``reproduce --only rrr_workspace`` runs into one folder, shared by the
    tests of the folder contract and of the progress lines (a run takes seconds): the
    first over an old report, the second with ``-q`` over a lock left by a dead
    process.  Each run's exit code and stderr, the files after the first run and the
    ``stagectl`` logger's handlers after the second."""
    import contextlib
    import io
    import json
    import logging
    from types import SimpleNamespace

    from stagectl.cli import main

    out = tmp_path_factory.mktemp("reproduce") / "out"
    out.mkdir()
    (out / "report.md").write_text("an old report")
    args = ["reproduce", "--only", "rrr_workspace", "--quick", "--out", str(out)]
    r = SimpleNamespace(out=out, args=args)
    with contextlib.redirect_stderr(io.StringIO()) as err:
        r.rc = main(args)
    r.err = err.getvalue()
    r.manifest = json.loads((out / "manifest.json").read_text())
    r.report = (out / "report.md").read_text()
    r.lock_left = (out / ".stagectl-reproduce.lock").exists()
    (out / ".stagectl-reproduce.lock").write_text("999999999")
    # the second run is about the lock, the log level and the handlers, not its output:
    # figures off (the context's own "no figures" answer), which is most of a quick run's
    # time; the first run writes them (test_cli_workspace checks the same five figures)
    from stagectl.report import ExperimentContext

    with pytest.MonkeyPatch.context() as mp, contextlib.redirect_stderr(io.StringIO()) as err:
        mp.setattr(ExperimentContext, "plot_path", lambda self, name: None)
        r.rc_quiet = main(["-q", *args])
    r.err_quiet = err.getvalue()
    r.handlers_after = list(logging.getLogger("stagectl").handlers)
    return r


def test_reproduce_folder_has_a_manifest_and_a_lock(rrr_runs, tmp_path, capsys):
    import os

    from stagectl.cli import main

    assert rrr_runs.rc == 0
    man = rrr_runs.manifest
    assert man["complete"] is True and man["experiments"] == ["rrr_workspace"]
    assert "report.md" in man["files"] and "values.json" in man["files"]
    assert sum(f.endswith(".png") for f in man["files"]) == 5     # the run's figures
    assert "an old report" not in rrr_runs.report
    assert not rrr_runs.lock_left
    # a live run holding the folder: a second run is refused before any work
    out = tmp_path / "out"
    out.mkdir()
    (out / ".stagectl-reproduce.lock").write_text(str(os.getpid()))
    capsys.readouterr()
    assert main(["reproduce", "--only", "rrr_workspace", "--quick", "--out", str(out)]) == 2
    assert "another stagectl reproduce" in capsys.readouterr().err
    assert not (out / "manifest.json").exists() and not (out / "report.md").exists()
    # a lock left by a dead process is taken over
    assert rrr_runs.rc_quiet == 0
    assert not (rrr_runs.out / ".stagectl-reproduce.lock").exists()


def test_progress_goes_through_the_stagectl_logger(rrr_runs):
    assert rrr_runs.rc == 0 and rrr_runs.rc_quiet == 0
    assert "rrr" in rrr_runs.err.lower()                        # progress lines on stderr
    assert rrr_runs.err_quiet == ""                             # -q: no progress
    assert not rrr_runs.handlers_after                          # released after the command


def test_hysteresis_model_file_that_is_a_device_is_refused(capsys):
    # /dev/zero used to be read until memory ran out (MemoryError traceback)
    from stagectl.cli import main
    from stagectl.datasets import HYSTERESIS_DATA, data_path

    assert main(["hysteresis", "validate", "--model", "/dev/zero", "--data",
                 str(data_path(HYSTERESIS_DATA)), "--voltage-col", "3",
                 "--displacement-col", "2"]) == 2
    assert "/dev/zero: not a regular model file" in capsys.readouterr().err
