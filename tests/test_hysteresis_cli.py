"""``stagectl hysteresis`` data handling: delimiters, warm-up rows, input range, lag,
start-up transients, CLI-worded errors with file rows, ``invert`` and ``validate --inverse``,
``--model-type pi``."""

import json

import numpy as np
import pytest

from stagectl.cli import main
from stagectl.io import read_csv_columns
from stagectl.nonlinear.hysteresis import load_hysteresis_model
from stagectl.nonlinear.preisach import PreisachModel, prediction_errors


def true_model():
    return PreisachModel.from_density(lambda a, b: 4e-9 * np.exp(-(a - b) / 25.0), 0, 75, 30)


def write(path, cols, header=("time", "volts", "disp_um"), sep=","):
    lines = [sep.join(header)] + [sep.join(f"{v:.9g}" for v in row) for row in zip(*cols)]
    path.write_text("\n".join(lines) + "\n")
    return path


def sine_record(path):
    """Three 0-75 V loops then two loops of 10-65 V, 'measured' through the true model,
    written to ``path`` (comma-separated)."""
    t = np.arange(0, 10, 0.005)
    u = np.where(t < 6, 37.5 - 37.5 * np.cos(2 * np.pi * t / 2),
                 37.5 - 27.5 * np.cos(2 * np.pi * t / 2))
    y = true_model().run(u) * 1e6
    return write(path, [t, u, y]), t, u, y


@pytest.fixture()
def sine(tmp_path):
    """:func:`sine_record` in the test's folder."""
    return sine_record(tmp_path / "rec.csv")


def run(capsys, argv):
    code = main(argv)
    cap = capsys.readouterr()
    return code, (json.loads(cap.out) if code == 0 and "--json" in argv else cap.out), cap.err


def ident_argv(path, out, *extra):
    return ["hysteresis", "identify", "--data", str(path), "--voltage-col", "volts",
            "--displacement-col", "disp_um", "--out", str(out), "--json", *extra]


@pytest.fixture(scope="module")
def comma_fit(tmp_path_factory):
    """``hysteresis identify --json`` on rows 0:1200 of the comma-separated record: the
    figure each delimited copy must give (identified once, not once per delimiter).  The
    Prandtl-Ishlinskii fit (a tenth of the Preisach fit's time): the test is about the
    file reading, and any change of a value read changes the fit's exact figure."""
    import contextlib
    import io

    d = tmp_path_factory.mktemp("comma")
    path = sine_record(d / "rec.csv")[0]
    with contextlib.redirect_stdout(io.StringIO()) as out, \
            contextlib.redirect_stderr(io.StringIO()):
        assert main(ident_argv(path, d / "a.json", "--rows", "0:1200", "--model-type", "pi")) == 0
    return json.loads(out.getvalue())


@pytest.mark.parametrize("sep,name", [("\t", "tab"), ("  ", "whitespace"), (";", "semicolon")])
def test_delimited_file_reads_the_same_as_its_comma_copy(tmp_path, capsys, sine, comma_fit,
                                                         sep, name):
    path, t, u, y = sine
    other = write(tmp_path / "rec.dat", [t, u, y], sep=sep)
    a = read_csv_columns(path, ["volts", 2], delimiter="auto")
    b = read_csv_columns(other, ["volts", 2], delimiter="auto")
    c = read_csv_columns(other, ["volts", 2], delimiter=name)
    for x, z, w in zip(a, b, c):
        np.testing.assert_array_equal(x, z)
        np.testing.assert_array_equal(x, w)
    _, jb, _ = run(capsys, ident_argv(other, tmp_path / "b.json", "--rows", "0:1200",
                                      "--model-type", "pi"))
    assert comma_fit["rms_error_pct_of_range"] == jb["rms_error_pct_of_range"]
    # the comma reader of the old behaviour would see one column: now named
    assert main(ident_argv(other, tmp_path / "c.json", "--delimiter", "comma")) == 2
    assert "no column 'volts'" in capsys.readouterr().err


def test_warmup_rows_score_equals_whole_record_scored_on_later_rows(tmp_path, capsys, sine):
    path, t, u, y = sine
    model = tmp_path / "m.json"
    assert run(capsys, ident_argv(path, model, "--rows", "0:1200", "--model-type", "pi"))[0] == 0
    a, b = 300, 1500                         # warm up on rows 300:1500, score 1500:
    base = ["hysteresis", "validate", "--model", str(model), "--data", str(path),
            "--voltage-col", "volts", "--displacement-col", "disp_um", "--json"]
    _, warm, _ = run(capsys, base + ["--rows", f"{b}:", "--warmup-rows", f"{a}:{b}"])
    m = load_hysteresis_model(model)
    u, y = read_csv_columns(path, ["volts", "disp_um"])       # the values as written
    ref = prediction_errors(m, u[a:], y[a:] * 1e-6, mask=np.arange(u.size - a) >= b - a)
    assert warm["rms_error_pct_of_range"] == pytest.approx(ref["rms_error_pct_of_range"],
                                                           rel=1e-12, abs=0)
    assert warm["max_error_pct_of_range"] == pytest.approx(ref["max_error_pct_of_range"],
                                                           rel=1e-12, abs=0)
    # without the warm-up the memory starts wrongly (rising from 0 V at row 1500's voltage)
    _, cold, _ = run(capsys, base + ["--rows", f"{b}:"])
    assert cold["n_samples"] == warm["n_samples"] == u.size - b
    assert cold["rms_error_pct_of_range"] > 2 * warm["rms_error_pct_of_range"]


def test_input_range_and_cli_worded_errors_with_file_rows(tmp_path, capsys, sine):
    path, t, u, y = sine
    model = tmp_path / "m.json"
    # rows 1200: are the 10-65 V loops: a model identified there does not cover 0-75 V
    assert run(capsys, ident_argv(path, model, "--rows", "1200:", "--model-type", "pi"))[0] == 0
    base = ["hysteresis", "validate", "--model", str(model), "--data", str(path),
            "--voltage-col", "volts", "--displacement-col", "disp_um", "--json"]
    code, _, err = run(capsys, base)
    assert code == 2
    assert "row 2:" in err and "--clip" in err and "--input-range" in err   # file line 2
    assert run(capsys, base + ["--clip"])[0] == 0
    code, out, _ = run(capsys, ident_argv(path, model, "--rows", "1200:", "--model-type", "pi",
                                          "--input-range", "0:75"))
    assert code == 0 and out["u_range_V"] == [0.0, 75.0]
    assert run(capsys, base)[0] == 0
    code, _, err = run(capsys, ident_argv(path, model, "--input-range", "0:50"))
    assert code == 2 and "outside --input-range 0:50" in err
    code, _, err = run(capsys, ident_argv(path, model, "--method", "mesh"))
    assert code == 2 and "--method nnls" in err and "method='nnls'" not in err


def test_time_errors_name_the_file_row(tmp_path, capsys, sine):
    path, t, u, y = sine
    t = t.copy()
    t[40] = t[39]
    bad = write(tmp_path / "bad.csv", [t, u, y])
    code, _, err = run(capsys, ident_argv(bad, tmp_path / "m.json", "--time-col", "time",
                                          "--rows", "10:"))
    assert code == 2 and "row 42:" in err and "not strictly increasing" in err


def test_lag_pairs_voltage_with_later_displacement(tmp_path, capsys, sine):
    path, t, u, y = sine
    lag = 8
    delayed = np.r_[np.full(lag, y[0]), y[:-lag]]          # the sensor reads lag rows late
    lagged = write(tmp_path / "lag.csv", [t, u, delayed])
    _, plain, _ = run(capsys, ident_argv(lagged, tmp_path / "a.json", "--model-type", "pi"))
    _, fixed, _ = run(capsys, ident_argv(lagged, tmp_path / "b.json", "--model-type", "pi",
                                         "--lag", str(lag)))
    assert fixed["n_samples"] == plain["n_samples"] - lag
    assert fixed["rms_error_pct_of_range"] < 0.2 * plain["rms_error_pct_of_range"]


def test_start_up_transient_is_flagged(tmp_path, capsys, sine):
    path, t, u, y = sine
    y2 = y + 0.5 * np.ptp(y) * np.exp(-t / 0.1)         # sensor settling at start-up
    bad = write(tmp_path / "tr.csv", [t, u, y2])
    code, out, err = run(capsys, ident_argv(bad, tmp_path / "m.json", "--model-type", "pi"))
    assert code == 0 and "start-up transient" in err and out["start_transient"]["stop"] > 0
    code, out, err = run(capsys, ident_argv(path, tmp_path / "m.json", "--model-type", "pi"))
    assert code == 0 and "transient" not in err and out["start_transient"] is None


@pytest.mark.parametrize("kind", ["preisach", "pi", "gpi"])
def test_invert_writes_voltages_that_reproduce_the_desired_output(tmp_path, capsys, sine, kind):
    path, t, u, y = sine
    model = tmp_path / "m.json"
    assert run(capsys, ident_argv(path, model, "--model-type", kind, "--cells", "15"))[0] == 0
    m = load_hysteresis_model(model)
    lo, hi = m.output_range
    yd = (lo + (hi - lo) * (0.5 - 0.45 * np.cos(np.linspace(0, 6 * np.pi, 400)))) * 1e6
    yd[200] = hi * 1e6 * 1.2                               # out of reach
    desired = write(tmp_path / "want.csv", [np.arange(yd.size) * 0.01, yd],
                    header=("time", "disp_um"))
    out_csv = tmp_path / "v.csv"
    code, out, _ = run(capsys, ["hysteresis", "invert", "--model", str(model), "--data",
                                str(desired), "--displacement-col", "disp_um", "--time-col",
                                "time", "--out", str(out_csv), "--json"])
    assert code == 0 and out["clipped_samples"] == 1 and out["first_clipped_row"] == 202
    v, = read_csv_columns(out_csv, ["voltage_V"])
    assert v.max() <= m.u_max and v.min() >= m.u_min
    mm = m.copy()
    mm.reset()
    back = mm.run(v) * 1e6
    ok = np.arange(yd.size) != 200
    assert np.max(np.abs(back[ok] - yd[ok])) < 1e-6 * np.ptp(yd)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_validate_inverse_through_an_independent_model(tmp_path, capsys, sine):
    path, t, u, y = sine
    a, b = tmp_path / "pre.json", tmp_path / "pi.json"
    assert run(capsys, ident_argv(path, a, "--rows", "0:1200", "--cells", "15"))[0] == 0
    assert run(capsys, ident_argv(path, b, "--rows", "0:1200", "--model-type", "pi"))[0] == 0
    base = ["hysteresis", "validate", "--model", str(a), "--data", str(path), "--voltage-col",
            "volts", "--displacement-col", "disp_um", "--json", "--rows", "0:1200"]
    code, _, err = run(capsys, base + ["--inverse"])
    assert code == 2 and "--check-model" in err
    code, out, _ = run(capsys, base + ["--inverse", "--check-model", str(b)])
    assert code == 0 and out["inverse"]["check_model_type"] == "pi"
    # the inverse's error through the peer model is of the order of the two models' misfit
    assert 0 < out["inverse"]["rms_error_pct_of_range"] < 3.0
    code, same, _ = run(capsys, base + ["--inverse", "--check-model", str(a)])
    assert same["inverse"]["rms_error_pct_of_range"] < 1e-4      # through itself: exact
