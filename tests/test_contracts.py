"""Contracts checked where they are taken: parameter schemas and the controller protocol."""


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
    # 1e5 s at the 40 kHz current loop: 4e9 ticks, hundreds of GiB -- refused with the figure
    from stagectl.cli import main

    assert main(["step", "--axis", "x", "--duration", "1e5s"]) == 2
    err = capsys.readouterr().err
    assert "t_final = 100000 s" in err and "GiB of records" in err and "shorten the run" in err


def test_bare_length_refused_with_a_hint(capsys):
    import pytest

    from stagectl.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["step", "--axis", "x", "--height", "2"])
    assert exc.value.code == 2
    assert "'2' has no unit: give one, e.g. 2mm" in capsys.readouterr().err
