"""Command line: ``stagectl step``, ``track``, ``iso230`` and
``reproduce --only vcm_paper --quick``; JSON keys, files written, bad input -> exit 2."""

import json

import numpy as np
import pytest

from stagectl.cli import main
from stagectl.metrics.iso230 import SCALAR_KEYS, iso230_2


def run_json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_step_json(capsys, tmp_path):
    png = tmp_path / "step.png"
    out = run_json(capsys, ["step", "--axis", "x", "--height", "2mm", "--json", "--plot", str(png)])
    for key in ("settling_time_s", "overshoot_pct", "overshoot_m", "steady_state_error_m",
                "peak_voltage_V"):
        assert key in out
    assert 0.05 <= out["settling_time_s"] <= 0.075         # issue 3 target (design rule)
    assert out["overshoot_pct"] <= 1.5
    assert png.stat().st_size > 1000


def test_step_down_from_offset(capsys):
    out = run_json(capsys, ["step", "--axis", "y", "--height=-1mm", "--start", "3mm", "--json"])
    assert out["initial_m"] == pytest.approx(3e-3, rel=1e-12, abs=0)
    assert out["target_m"] == pytest.approx(2e-3, rel=1e-12, abs=0)
    # the design-rule gains meet the design targets going down as well (measured: 56 ms,
    # 0 % overshoot, 0.56 um steady-state error, 43.6 V peak)
    assert out["settled"] is True
    assert 0.05 <= out["settling_time_s"] <= 0.075
    assert out["overshoot_pct"] <= 1.5
    assert abs(out["steady_state_error_m"]) <= 1.5e-6
    assert out["steady_state_max_error_m"] <= 1.5e-6
    assert out["peak_voltage_V"] <= 48.0


def test_step_with_paper_gains_reports_what_happens(capsys):
    # the paper's simulation gains (units assumed) are not tuned for this model: the Y step
    # overshoots (measured 26.6 % on this 1 mm step) and does not settle; the CLI must say
    # so rather than print the design-rule run
    out = run_json(capsys, ["step", "--axis", "y", "--height=-1mm", "--start", "3mm",
                            "--gains", "paper-sim", "--json"])
    assert out["gains"] == "paper-sim"
    assert out["overshoot_pct"] == pytest.approx(100 * out["overshoot_m"] / 1e-3, rel=1e-9)
    assert out["settled"] is (out["settling_time_s"] is not None)
    assert out["overshoot_pct"] > 1.5 and out["settled"] is False
    assert out["peak_voltage_V"] <= 48.0 + 1e-9


def test_track_circle_json(capsys):
    out = run_json(capsys, ["track", "--axis", "xy", "--trajectory", "circle", "--diameter", "4mm",
                            "--speed", "12mm/s", "--turns", "0.5", "--json"])
    for key in ("max_error_x_m", "max_error_y_m", "rms_error_x_m", "rms_error_y_m",
                "max_contour_error_m"):
        assert key in out and out[key] > 0
    # the path distance is at most the distance to the same-time reference point, whose
    # largest value is bounded by the per-axis maxima combined
    assert out["max_contour_error_m"] <= np.hypot(out["max_error_x_m"], out["max_error_y_m"]) * 1.0001


def test_track_csv(capsys, tmp_path):
    t = np.linspace(0, 0.3, 301)
    x = 1e-3 * (1 - np.cos(2 * np.pi * t / 0.3)) / 2
    f = tmp_path / "traj.csv"
    f.write_text("t,x\n" + "\n".join(f"{a:.6f},{b:.9e}" for a, b in zip(t, x)) + "\n")
    out = run_json(capsys, ["track", "--axis", "x", "--trajectory", "csv", "--file", str(f), "--json"])
    assert 0 < out["max_error_x_m"] < 50e-6


def _iso_csv(path, runs=3):
    rng = np.random.default_rng(3)
    lines = ["target,direction,run,measured"]
    for P in (0.0, 2e-3, 4e-3):
        for d in "+-":
            for j in range(1, runs + 1):
                lines.append(f"{P},{d},{j},{P + rng.normal(0, 1e-6)!r}")
    path.write_text("\n".join(lines) + "\n")
    return lines


def test_iso230_data(capsys, tmp_path):
    f = tmp_path / "runs.csv"
    lines = _iso_csv(f)
    png = tmp_path / "iso.png"
    out = run_json(capsys, ["iso230", "--data", str(f), "--json", "--plot", str(png)])
    rows = [r.split(",") for r in lines[1:]]
    ref = iso230_2([float(r[0]) for r in rows], [r[1] for r in rows], [int(r[2]) for r in rows],
                   [float(r[3]) for r in rows])
    for k in SCALAR_KEYS:
        assert out[k] == pytest.approx(getattr(ref, k), rel=1e-12, abs=0)
    assert png.stat().st_size > 1000
    assert main(["iso230", "--data", str(f)]) == 0
    assert "A " in capsys.readouterr().out


def test_iso230_simulated_small(capsys):
    # the fixed compensator: the servo these bounds were measured on (the Y default's
    # robustness rows are benchmarks/robustness.py's)
    out = run_json(capsys, ["iso230", "--axis", "y", "--targets", "3", "--cycles", "2",
                            "--range", "4mm", "--friction", "fixed", "--json"])
    assert out["error_sources"]["seed"] == 20141
    # the figures follow from the printed per-target table (ISO 230-2, the formulas of
    # stagectl.metrics.iso230 written out again; abs=0 because pytest.approx's default
    # absolute tolerance, 1e-12, is 1e-6 of these figures)
    t = {k: np.array(v) for k, v in out["per_target"].items()}
    assert t["target"].tolist() == pytest.approx([-2e-3, 0.0, 2e-3], abs=1e-12)
    assert t["B"] == pytest.approx(t["mean_up"] - t["mean_down"], rel=1e-9, abs=1e-15)
    R_i = np.maximum.reduce([2 * t["std_up"] + 2 * t["std_down"] + np.abs(t["B"]),
                             4 * t["std_up"], 4 * t["std_down"]])
    assert t["R"] == pytest.approx(R_i, rel=1e-9, abs=0)
    assert out["R"] == pytest.approx(R_i.max(), rel=1e-9, abs=0)
    assert out["R_up"] == pytest.approx(4 * t["std_up"].max(), rel=1e-9, abs=0)
    hi = max(np.max(t["mean_up"] + 2 * t["std_up"]), np.max(t["mean_down"] + 2 * t["std_down"]))
    lo = min(np.min(t["mean_up"] - 2 * t["std_up"]), np.min(t["mean_down"] - 2 * t["std_down"]))
    assert out["A"] == pytest.approx(hi - lo, rel=1e-9, abs=0)
    assert out["B"] == pytest.approx(np.max(np.abs(t["B"])), rel=1e-9, abs=0)
    # a servo that holds the +-1.5 um band with 0.5 um counts and the seeded error model:
    # measured A = 1.21 um, R = 0.92 um, B = 0.10 um, E = 0.50 um (Wang et al. 2014 Fig 16
    # measure Y: A = 1.5 um, R = 0.8 um; the error model's amplitudes are assumed, so this
    # is a regression bound on this seed, not a reproduction of the paper)
    assert 0.5e-6 <= out["A"] <= 1.5e-6
    assert 0.3e-6 <= out["R"] <= 1.2e-6
    assert out["B"] <= 0.3e-6
    assert out["E"] <= out["A"] and out["M"] <= out["E"]


@pytest.mark.parametrize("argv, match", [
    (["step", "--axis", "x", "--height", "40mm"], "beyond the 50 mm stroke"),
    (["step", "--axis", "x", "--height", "2mm", "--gains", "nope"], "neither one of"),
    (["track", "--trajectory", "parabolic", "--axis", "x", "--length", "20mm", "--move-time", "10ms"],
     "beyond 90% of the 48 V supply"),
    (["track", "--trajectory", "csv"], "needs --file"),
])
def test_bad_input_exit_2(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err


def test_bad_files_exit_2(capsys, tmp_path):
    f = tmp_path / "one_run.csv"
    _iso_csv(f, runs=1)
    assert main(["iso230", "--data", str(f)]) == 2
    assert "at least 2 runs per direction" in capsys.readouterr().err
    g = tmp_path / "nan.csv"
    g.write_text("t,x\n0,0\n0.1,nan\n0.2,0\n")
    assert main(["track", "--trajectory", "csv", "--axis", "x", "--file", str(g)]) == 2
    assert "row 3, column 'x'" in capsys.readouterr().err


def test_unit_suffix_errors_are_argparse_errors(capsys):
    with pytest.raises(SystemExit, match="^2$") as exc:
        main(["step", "--axis", "x", "--height", "2parsecs"])
    assert exc.value.code == 2
    assert "--height" in capsys.readouterr().err


def test_reproduce_vcm_paper_quick(capsys, tmp_path):
    out = tmp_path / "out"
    assert main(["reproduce", "--only", "vcm_paper", "--quick", "--out", str(out), "--json"]) == 0
    values = json.loads(capsys.readouterr().out)["vcm_paper"]
    assert 0.05 <= values["step_x_design-rule"]["settling_time_s"] <= 0.075
    assert "iso_x" in values and values["iso_x"]["A"] > 0
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert {"vcm_step_responses.png", "vcm_tracking.png", "vcm_iso_x.png", "vcm_iso_y.png"} <= set(pngs)
    assert "VCM XY stage" in (out / "report.md").read_text()


def test_step_metrics_from_measured_file(capsys, tmp_path):
    # quantised record: 2.0015 mm is exactly the +1.5 um band edge (inside)
    f = tmp_path / "step.csv"
    f.write_text("time,pos\n0,0\n0.01,0.0015\n0.02,0.0020035\n0.03,0.0020015\n0.04,0.0020005\n"
                 "0.05,0.002\n")
    out = run_json(capsys, ["step", "--data", str(f), "--time-col", "time", "--pos-col", "pos",
                            "--initial", "0", "--target", "2mm", "--json"])
    assert out["settling_time_s"] == pytest.approx(0.03)
    assert out["overshoot_m"] == pytest.approx(3.5e-6)
    assert main(["step", "--data", str(f), "--time-col", "time", "--pos-col", "pos"]) == 2
    assert "needs --initial and --target" in capsys.readouterr().err


def test_tracking_errors_from_measured_file(capsys, tmp_path):
    f = tmp_path / "trk.csv"
    f.write_text("t,x_ref,y_ref,x,y\n0,0,0,1e-6,0\n0.1,1e-3,1e-3,1.001e-3,0.998e-3\n"
                 "0.2,2e-3,2e-3,2e-3,2.0005e-3\n")
    out = run_json(capsys, ["track", "--data", str(f), "--json"])
    assert out["max_error_x_m"] == pytest.approx(1e-6) and out["max_error_y_m"] == pytest.approx(2e-6)
    # (1.001, 0.998) mm is 2.12 um from the diagonal x = y
    assert out["max_contour_error_m"] == pytest.approx(3e-6 / np.sqrt(2), rel=1e-6)


def _model_with(tmp_path, key, value):
    import re

    from stagectl.params import bundled_model_path

    text = bundled_model_path("vcm_xy.toml").read_text()
    pat = re.compile(rf"(\[{re.escape(key)}\]\nvalue = )[^\n]*")
    assert pat.search(text), key
    f = tmp_path / "model.toml"
    f.write_text(pat.sub(lambda m: m.group(1) + value, text, count=1))
    return f


def test_step_uses_the_models_control_group(capsys, tmp_path):
    # the [control] group of --model drives the design rule (settling time 70 ms vs 60 ms)
    base = run_json(capsys, ["step", "--axis", "x", "--height", "2mm", "--json"])
    f = _model_with(tmp_path, "control.settling_time", "70.0")
    slow = run_json(capsys, ["step", "--axis", "x", "--height", "2mm", "--model", str(f), "--json"])
    assert slow["settling_time_s"] > base["settling_time_s"] + 0.005


def test_bad_control_group_is_an_error(capsys, tmp_path):
    f = _model_with(tmp_path, "control.Ki", "0.0")
    assert main(["step", "--axis", "x", "--model", str(f)]) == 2
    err = capsys.readouterr().err
    assert "control.Ki" in err and "Traceback" not in err
