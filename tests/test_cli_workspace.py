"""``stagectl workspace`` and the rrr_workspace experiment (seed 002)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import stagectl.cli as cli
from stagectl.stages import experiments, run_experiment
from stagectl.kinematics import central_slice, compare_jacobians
from stagectl.stages.rrr.stage import rrr_stages
from stagectl.params._loader import bundled_model_path
from stagectl.stages.rrr.params import load_rrr
from stagectl.report import ExperimentContext

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def run_cli(monkeypatch, capsys):
    """Run ``stagectl ARGS`` through the real :func:`stagectl.cli.main`.

    Only this command is registered, so the test does not depend on the other
    sub-command modules being importable.
    """
    monkeypatch.setattr(cli, "COMMAND_MODULES", ["stagectl.cli.workspace"])

    def run(*args):
        try:
            rc = cli.main(list(args))
        except SystemExit as exc:  # argparse errors
            rc = exc.code
        out, err = capsys.readouterr()
        return rc, out, err

    return run


def test_workspace_registered():
    assert "stagectl.cli.workspace" in cli.COMMAND_MODULES
    assert "stagectl.stages.rrr.experiments" in [e.module for e in experiments()]


# seed 002 section 5: centre of the workspace at Δl = (5, 5, 5) µm, γ = -900 µrad
# (theoretical) and -382 µrad (experimental).  Those are the paper's own Jacobians times
# 5 µm (an echo of the input), so the CLI is checked exactly against that product of the
# model file's Jacobian: 15·(-59.96) = -899.4 and 5·(-25.433 - 24.975 - 26.073) = -382.405
CENTRE_CASES = [("theoretical", -899.4), ("experimental", -382.405)]


@pytest.mark.parametrize("name, gamma_urad", CENTRE_CASES)
def test_json_centre_is_the_jacobian_product(run_cli, name, gamma_urad):
    rc, out, err = run_cli("workspace", "--model", str(bundled_model_path("rrr_3dof.toml")), "--json")
    assert rc == 0, err
    j = json.loads(out)["jacobians"][name]
    assert j["centre"]["gamma_urad"] == pytest.approx(gamma_urad, rel=1e-6)
    for key in ("x_range_um", "y_range_um", "gamma_range_urad"):
        assert len(j[key]) == 2 and j[key][0] < j[key][1]


def test_json_matches_library_and_paper_ratios(run_cli):
    rc, out, _ = run_cli("workspace", "--json")
    assert rc == 0
    data = json.loads(out)
    stages = rrr_stages(load_rrr()[0])
    for name, st in stages.items():
        sl = central_slice(st)
        j = data["jacobians"][name]
        assert j["width_um"] == pytest.approx(sl.width * 1e6, rel=1e-12)
        assert j["height_um"] == pytest.approx(sl.height * 1e6, rel=1e-12)
        assert j["area_um2"] == pytest.approx(sl.area * 1e12, rel=1e-12)
        # γ range of the box: [ΣJ_γ·10 µm, 0]
        assert j["gamma_range_urad"][0] == pytest.approx(st.J[2].sum() * 10, rel=1e-12)
    c = data["comparison"]
    lib = compare_jacobians(stages["theoretical"], stages["experimental"])
    assert c["reference"] == "theoretical" and c["other"] == "experimental"
    assert c["area_ratio"] == pytest.approx(lib.area_ratio, rel=1e-12, abs=0)
    # seed 002 section 5: height 46 %, width 40 % (rounded; ±1 %-point).  Reproduced, not
    # predicted: the paper's ratios come from the same two Jacobians, by its own grid
    assert c["height_ratio"] == pytest.approx(0.46, abs=0.01)
    assert c["width_ratio"] == pytest.approx(0.40, abs=0.01)
    assert c["area_ratio"] == pytest.approx(c["width_ratio"] * c["height_ratio"], rel=0.1)


def test_slices_option_with_units(run_cli):
    rc, out, err = run_cli("workspace", "--json", "--slices=-450urad,-0.9mrad", "--slices=-5000urad")
    assert rc == 0, err
    sl = json.loads(out)["jacobians"]["theoretical"]["slices"]
    assert [s["gamma_urad"] for s in sl] == pytest.approx([-450.0, -900.0, -5000.0])
    assert [s["reachable"] for s in sl] == [True, True, False]
    assert sl[2]["area_um2"] == 0.0
    # the slice at -900 µrad is 0.6 µrad from the centre: nearly the central slice
    central = json.loads(out)["jacobians"]["theoretical"]["area_um2"]
    assert sl[1]["area_um2"] == pytest.approx(central, rel=1e-3)
    assert sl[0]["area_um2"] < 0.5 * central
    assert 0 < sl[0]["largest_square_um"] ** 2 < sl[0]["area_um2"]
    assert sl[2]["largest_square_um"] == 0.0


def test_text_output(run_cli):
    rc, out, _ = run_cli("workspace")
    assert rc == 0
    assert "theoretical" in out and "experimental / theoretical" in out and "µrad" in out


@pytest.mark.parametrize("args, match", [
    (("--slices=-3m",), "not a rad quantity"),
    (("--slices=abc",), "cannot read"),
    (("--model", "/no/such/model.toml"), "file not found"),
])
def test_bad_input_exit_2_one_line(run_cli, args, match):
    rc, out, err = run_cli("workspace", *args)
    assert rc == 2
    assert match in err and "Traceback" not in err
    assert out == ""


def test_singular_jacobian_in_model_file_exit_2(run_cli, tmp_path):
    text = bundled_model_path("rrr_3dof.toml").read_text(encoding="utf-8")
    bad = text.replace("[-2.618, -0.341, 2.959]", "[3.810, -6.440, 2.630]", 1)  # row 2 = 2·row 1
    assert bad != text
    path = tmp_path / "singular.toml"
    path.write_text(bad, encoding="utf-8")
    rc, out, err = run_cli("workspace", "--model", str(path))
    assert rc == 2 and "singular" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_plot_writes_figures(run_cli, tmp_path):
    rc, out, err = run_cli("workspace", "--json", "--plot", str(tmp_path / "figs"))
    assert rc == 0, err
    plots = json.loads(out)["plots"]
    names = sorted(Path(p).name for p in plots)
    assert names == sorted(["rrr_workspace_theoretical.png", "rrr_slices_theoretical.png",
                            "rrr_workspace_experimental.png", "rrr_slices_experimental.png",
                            "rrr_central_slices.png"])
    for p in plots:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_experiment_quick_measures_the_paper_rows():
    from stagectl.stages.rrr.experiments import run

    # the module's own verdicts (run_experiment would mark quick rows "not comparable")
    res = run(ExperimentContext(out_dir=None, quick=True, verbose=False))
    assert res.rows and all(r.met is not False for r in res.rows), \
        [r.quantity for r in res.rows if r.met is False]
    v = res.values
    assert v["grid_step_um"] == pytest.approx(1.0)
    assert v["jacobians"]["theoretical"]["grid_points"] == 11 ** 3
    c = v["comparison"]["experimental"]
    marked = run_experiment("rrr_workspace", ExperimentContext(out_dir=None, quick=True,
                                                               verbose=False))
    assert marked.quick and all(r.met is None and "not comparable" in r.note
                                for r in marked.rows if r.paper is not None)
    assert c["height_ratio"] == pytest.approx(0.46, abs=0.01)
    assert c["width_ratio"] == pytest.approx(0.40, abs=0.01)
    # a round trip of the input preload loss 0.3: area gain 1 / (1 - 0.3)^2 - 1
    assert c["fixed_block_area_gain"] == pytest.approx(1 / 0.49 - 1, rel=1e-9)
    assert np.isfinite(c["rotation_deg"])


def test_benchmark_script_json(capsys, monkeypatch):
    # the benchmark script, run in-process as ``python benchmarks/rrr_paper.py --json --quick``
    import runpy

    monkeypatch.setattr(sys, "argv", ["rrr_paper.py", "--json", "--quick"])
    with pytest.raises(SystemExit, match="^0$"):
        runpy.run_path(str(REPO / "benchmarks" / "rrr_paper.py"), run_name="__main__")
    v = json.loads(capsys.readouterr().out)
    # a round trip of the input, not a prediction: the model file's experimental Jacobian
    # times (5, 5, 5) um, 5 (-25.433 - 24.975 - 26.073) = -382.405 urad (the paper's -382)
    assert v["jacobians"]["experimental"]["centre_um_urad"][2] == pytest.approx(-382.405, abs=1e-6)
