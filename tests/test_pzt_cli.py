"""``stagectl hysteresis identify|validate`` and ``stagectl pzt track``."""

import json

import numpy as np
import pytest

from stagectl.cli import main
from stagectl.nonlinear.preisach import PreisachModel, decaying_sine_voltage, load_model


@pytest.fixture()
def record(tmp_path):
    true = PreisachModel.from_density(lambda a, b: 4e-9 * np.exp(-(a - b) / 25.0), 0, 75, 30)
    t, u = decaying_sine_voltage(0, 75, dt=0.02)
    y = true.run(u) * 1e6                                   # um, as a sensor writes it
    path = tmp_path / "rec.csv"
    lines = ["time,volts,disp_um"] + [f"{a:.4f},{b:.6f},{c:.6f}" for a, b, c in zip(t, u, y)]
    path.write_text("\n".join(lines) + "\n")
    return path, u.size


def run_json(capsys, argv):
    code = main(argv)
    out = capsys.readouterr().out
    return code, (json.loads(out) if code == 0 and "--json" in argv else out)


def test_identify_then_validate(tmp_path, capsys, record):
    path, n = record
    model = tmp_path / "m.json"
    code, out = run_json(capsys, ["hysteresis", "identify", "--data", str(path), "--voltage-col",
                                  "volts", "--displacement-col", "2", "--out", str(model),
                                  "--cells", "10", "--time-col", "time", "--json"])
    assert code == 0 and out["method"] == "mesh" and out["n_forcs"] == 10
    assert load_model(model).n_cells == 10
    code, out = run_json(capsys, ["hysteresis", "validate", "--model", str(model), "--data",
                                  str(path), "--voltage-col", "1", "--displacement-col",
                                  "disp_um", "--rows", f"0:{n // 2}", "--json"])
    assert code == 0
    assert out["n_samples"] == n // 2
    assert 0 <= out["rms_error_pct_of_range"] < 1.0
    assert out["max_error_pct_of_range"] >= out["rms_error_pct_of_range"]


@pytest.mark.parametrize("edit,args,match", [
    (None, ["--voltage-col", "nope"], "no column 'nope'"),
    (None, ["--rows", "5:10"], "too short"),
    (lambda lines: lines.insert(40, "0.5,,1.0"), [], "missing or non-finite"),
    (lambda lines: lines.__setitem__(41, "0.0,10.0,1.0"), ["--time-col", "time"],
     "not strictly increasing"),
])
def test_identify_bad_input_exit_2(tmp_path, capsys, record, edit, args, match):
    path, _ = record
    if edit is not None:
        lines = path.read_text().splitlines()
        edit(lines)
        path.write_text("\n".join(lines) + "\n")
    argv = ["hysteresis", "identify", "--data", str(path), "--voltage-col", "volts",
            "--displacement-col", "disp_um", "--out", str(tmp_path / "m.json")]
    for k in range(0, len(args), 2):
        if args[k] in argv:
            argv[argv.index(args[k]) + 1] = args[k + 1]
        else:
            argv += args[k:k + 2]
    assert main(argv) == 2
    assert match in capsys.readouterr().err


def test_validate_out_of_range_voltages(tmp_path, capsys, record):
    path, _ = record
    model = tmp_path / "m.json"
    assert main(["hysteresis", "identify", "--data", str(path), "--voltage-col", "volts",
                 "--displacement-col", "disp_um", "--out", str(model)]) == 0
    lines = path.read_text().splitlines()
    lines[10] = "0.18,90.0,1.0"
    path.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    base = ["hysteresis", "validate", "--model", str(model), "--data", str(path),
            "--voltage-col", "volts", "--displacement-col", "disp_um", "--json"]
    assert main(base) == 2
    assert "outside the model's range" in capsys.readouterr().err
    code, out = run_json(capsys, base + ["--clip"])
    assert code == 0 and out["clipped_samples"] == 1


def test_pzt_track_json(capsys):
    code, out = run_json(capsys, ["pzt", "track", "--controller", "pid+ff", "--duration", "5s",
                                  "--json"])
    assert code == 0
    assert {"max_error_pct_of_range", "rms_error_um"} <= set(out)
    assert out["max_error_pct_of_range"] < 3.0
    with pytest.raises(SystemExit, match="^2$") as exc:  # argparse rejects the choice
        main(["pzt", "track", "--controller", "magic"])
    assert exc.value.code == 2
    assert "invalid choice: 'magic'" in capsys.readouterr().err
