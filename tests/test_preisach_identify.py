"""Preisach identification (Huang 2011, section 8.3, eq 7-7/7-8; NNLS density fit),
model files, and the real-data hold-out check on data/hysteresis_v_150_1hz.csv."""

import json
from pathlib import Path

import numpy as np
import pytest

from stagectl.stages.pzt_xy.experiments.hysteresis import measured_data_path
from stagectl.errors import ModelFileError, StagectlInputError
from stagectl.nonlinear.preisach import (PreisachIdentifier, PreisachModel,
                                         decaying_sine_voltage, density_to_everett,
                                         everett_to_density,
                                         forc_voltage, load_model, prediction_errors,
                                         save_model, straight_line_errors)

DATA = measured_data_path() or Path("hysteresis_v_150_1hz.csv (not found)")


def random_model(n=10, seed=0, offset=0.5):
    w = np.tril(np.random.default_rng(seed).random((n, n)))
    return PreisachModel(0.0, 75.0, density_to_everett(w), offset)


# (record, method, tolerance on Everett nodes relative to max): identification of a
# model from its own simulated experiment recovers it
@pytest.mark.parametrize("record,method,rtol", [
    ("decaying_sine", "mesh", 1e-9),   # thesis Fig 8.7: 10 loops of decaying amplitude
    ("forc", "mesh", 1e-12),           # first-order reversal curves on the mesh rows
    ("decaying_sine", "nnls", 1e-6),   # the same record through the density fit
])
def test_identification_recovers_the_generating_model(record, method, rtol):
    true = random_model()
    if record == "decaying_sine":
        _, u = decaying_sine_voltage(0.0, 75.0, n_loops=10, loop_period=12.0, dt=0.02)
    else:
        u = forc_voltage(0.0, 75.0, 10)
    y = true.copy().run(u)
    ident = PreisachIdentifier(10, method=method, smoothing=1e-8, u_range=(0, 75)).fit(u, y)
    assert ident.method_ == method
    scale = true.everett.max()
    np.testing.assert_allclose(ident.model_.everett, true.everett, atol=rtol * scale)
    assert ident.model_.offset == pytest.approx(true.offset, abs=rtol * scale)
    assert ident.n_forcs_ == 10


def test_mesh_identification_averages_sensor_noise():
    true = random_model(seed=3)
    _, u = decaying_sine_voltage(0.0, 75.0, dt=0.01)
    rng = np.random.default_rng(4)
    noise = 0.01 * true.everett.max()
    y = true.copy().run(u) + noise * rng.standard_normal(u.size)
    raw = PreisachIdentifier(10, method="mesh", branch_window=0).fit(u, y).model_
    avg = PreisachIdentifier(10, method="mesh", branch_window=0.25).fit(u, y).model_
    err_raw = np.abs(raw.everett - true.everett).max()
    err_avg = np.abs(avg.everett - true.everett).max()
    assert err_avg < 0.5 * err_raw
    assert err_avg < 3 * noise


def test_auto_falls_back_to_nnls_on_major_loops():
    true = PreisachModel.from_density(lambda a, b: np.exp(-(a - b) / 30.0), 0, 75, 40)
    t = np.arange(0, 4, 0.001)
    u = 37.5 - 37.5 * np.cos(2 * np.pi * t)
    y = true.copy().run(u)
    with pytest.raises(StagectlInputError, match="mesh identification impossible"):
        PreisachIdentifier(10, method="mesh").fit(u, y)
    ident = PreisachIdentifier(15, method="auto").fit(u[t < 2], y[t < 2])
    assert ident.method_ == "nnls"
    e = prediction_errors(ident.model_, u, y, mask=t >= 2)
    assert e["rms_error_pct_of_range"] < 0.5


@pytest.mark.parametrize("u,y,t,match", [
    (np.arange(5.0), np.arange(5.0), None, "too short"),
    (np.r_[np.linspace(0, 1, 30), np.nan], np.zeros(31), None, "NaN"),
    (np.linspace(0, 1, 30), np.zeros(29), None, "samples"),
    (np.ones(30), np.zeros(30), None, "constant"),
    (np.linspace(0, 1, 30), np.zeros(30), None, "no reversal"),
    (np.r_[np.linspace(0, 1, 15), np.linspace(1, 0, 15)], np.zeros(30),
     np.r_[np.arange(15), np.arange(15)], "not strictly increasing"),
])
def test_bad_records_raise(u, y, t, match):
    with pytest.raises(StagectlInputError, match=match):
        PreisachIdentifier(5).fit(u, y, t)


def test_record_outside_requested_range_raises():
    u = np.r_[np.linspace(0, 80, 30), np.linspace(80, 0, 30)]
    with pytest.raises(StagectlInputError, match="outside the requested range"):
        PreisachIdentifier(5, u_range=(0, 75)).fit(u, u)


def test_model_file_round_trip(tmp_path):
    m = random_model(seed=8)
    path = save_model(m, tmp_path / "m.json", info={"source": "test"})
    text = path.read_text()
    assert '"format": "stagectl-preisach"' in text          # human-readable text
    back = load_model(path)
    np.testing.assert_array_equal(back.everett, m.everett)
    assert (back.u_min, back.u_max, back.offset) == (m.u_min, m.u_max, m.offset)
    u = np.random.default_rng(1).uniform(0, 75, 500)
    np.testing.assert_array_equal(back.run(u), m.copy().run(u))


@pytest.mark.parametrize("edit,match", [
    (lambda d: d.update(format="other"), "not a stagectl-preisach"),
    (lambda d: d.update(n_cells=3), "rows"),
    (lambda d: d["everett"][2].append(1.0), "row 2"),
    (lambda d: d.update(u_max="x"), "u_max"),
    (lambda d: d["everett"][1].__setitem__(1, 5.0), "diagonal"),
])
def test_corrupt_model_files_raise(tmp_path, edit, match):
    d = json.loads(save_model(random_model(), tmp_path / "m.json").read_text())
    edit(d)
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(ModelFileError, match=match):
        load_model(tmp_path / "bad.json")


def test_missing_and_invalid_model_file(tmp_path):
    with pytest.raises(ModelFileError, match="not found"):
        load_model(tmp_path / "none.json")
    (tmp_path / "x.json").write_text("{oops")
    with pytest.raises(ModelFileError, match="not valid JSON"):
        load_model(tmp_path / "x.json")


@pytest.mark.skipif(not DATA.is_file(), reason="measured hysteresis data file not available")
def test_real_data_held_out_cycles():
    """Identify on 3 measured cycles, predict the other 3 (issue 5: RMS <= 1.5 % of range;
    a straight line gives about 4.9 %)."""
    from stagectl.io import read_csv_columns

    v, x = read_csv_columns(DATA, [3, 2])
    a, split = 20529, 35529           # first -150 V minimum; the 4th minimum
    u, y = v[a:], x[a:] * 1e-6
    train = np.arange(u.size) < split - a
    ident = PreisachIdentifier(20, method="nnls", max_rows=5000).fit(u[train], y[train])
    e = prediction_errors(ident.model_, u, y, mask=~train)
    line = straight_line_errors(u, y, train_mask=train, test_mask=~train)
    assert e["rms_error_pct_of_range"] <= 1.5
    assert 4.0 < line["rms_error_pct_of_range"] < 6.0
    assert e["rms_error_pct_of_range"] < 0.25 * line["rms_error_pct_of_range"]


def test_pi_prior_pulls_to_the_pi_equivalent_density_and_reports_its_hold_out():
    """prior="pi": the prior mean is the Preisach density of a PI model identified on the
    record (plays = relay lines alpha - beta = 2r, Brokate & Sprekels 1996 sec. 2.3): a
    strong prior returns it, and that mesh model predicts like the PI model itself; with
    prior_weight="cv" the weight is one of PRIOR_WEIGHTS and the reported hold-out equals
    an independent re-scoring of the tail."""
    from stagectl.nonlinear.preisach import PRIOR_WEIGHTS
    from stagectl.nonlinear.prandtl_ishlinskii import PrandtlIshlinskiiIdentifier
    true = random_model(seed=5)
    t = np.arange(0, 4, 0.002)
    u = 37.5 - 37.5 * np.cos(2 * np.pi * t)
    y = true.copy().run(u)
    strong = PreisachIdentifier(10, method="nnls", prior="pi", prior_weight=1e5).fit(u, y)
    ci, cj = np.tril_indices(10)
    w = everett_to_density(strong.model_.everett)[ci, cj]
    np.testing.assert_allclose(w, strong.prior_density_, atol=1e-3 * w.max())
    pim = PrandtlIshlinskiiIdentifier(10, holdout_fraction=0).fit(u, y).model_
    ramp = np.r_[np.linspace(0, 75, 300), np.linspace(75, 0, 300)]     # nodes every 7.5 V
    ramp = np.round(ramp / 7.5) * 7.5
    a = strong.model_.copy()
    a.reset()
    b = pim.copy()
    b.reset()
    pa, pb = a.run(ramp), b.run(ramp)
    assert np.max(np.abs((pa - pa[0]) - (pb - pb[0]))) < 2e-3 * np.ptp(y)
    cv = PreisachIdentifier(10, method="nnls", prior="pi").fit(u, y)
    assert cv.prior_weight_ in PRIOR_WEIGHTS
    a, b = cv.holdout_["rows"]
    assert b == u.size and abs(a - 0.8 * u.size) <= 1
    assert 0 <= cv.holdout_["rms_error"] < 0.05 * np.ptp(y)
    part = PreisachIdentifier(10, method="nnls", prior="pi", prior_weight=cv.prior_weight_,
                              holdout_fraction=0, u_range=(u.min(), u.max())).fit(u[:a], y[:a])
    again = prediction_errors(part.model_, u, y, mask=np.arange(u.size) >= a)
    assert again["rms_error"] == pytest.approx(cv.holdout_["rms_error"], rel=1e-6)
    with pytest.raises(StagectlInputError, match="unknown prior"):
        PreisachIdentifier(10, method="nnls", prior="flat").fit(u, y)
    with pytest.raises(StagectlInputError, match="prior_weight"):
        PreisachIdentifier(10, method="nnls", prior="pi", prior_weight=-1).fit(u, y)
