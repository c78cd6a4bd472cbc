"""Sweeps: study validation, determinism over workers/chunks/backends, resume, lost workers.

The tables are compared bit for bit (:func:`stagectl.sweep.same_rows`): each sample
draws from ``default_rng([seed, i])``, so neither the chunking nor the worker count
nor the backend may change a single value.  Cross-checks between independent paths:
the sweep's metrics against a direct :func:`stagectl.sim.simulate` +
:func:`step_metrics` of the same sample, and the flexure grid against
:func:`stagectl.stages.flexure_xy.design.evaluate_design` at a grid point.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal

import numpy as np
import pytest

from stagectl.cli import main
from stagectl.errors import StagectlInputError
from stagectl.sweep import (bundled_studies, load_study, parse_study, read_results, run_study,
                            same_rows, summarize)

pytest.importorskip("pyarrow")

VCM_STUDY = """
[study]
name = "t_vcm"
samples = 12
seed = 7
chunk = 5

[stage]
name = "vcm_xy"

[controller]
type = "pid"
kp = 1e4
ki = 5e4
kd = 30.0
tf = "200us"

[experiment]
height = "2mm"
duration = "60ms"

[parameters.M3]
distribution = "normal"
std = "10%"

[parameters.Fc]
distribution = "uniform"
spread = "30%"

[parameters.mu]
distribution = "lognormal"
std = "20%"

[metrics]
collect = ["overshoot_pct", "rise_time_s", "steady_state_error_m", "peak_voltage_V"]
"""

GRID_STUDY = """
[study]
name = "t_grid"
kind = "grid"
chunk = 7

[stage]
name = "flexure_xy"

[grid.r]
start = "1mm"
stop = "3mm"
num = 5

[grid.t]
values = ["0.3mm", "0.5mm", "0.7mm", "0.9mm"]

[metrics]
collect = ["frequency_hz", "max_constraint", "feasible"]
worst = { frequency_hz = "min" }
"""


@pytest.fixture(scope="module")
def vcm():
    return parse_study(VCM_STUDY, where="t_vcm.toml")


@pytest.fixture(scope="module")
def grid():
    return parse_study(GRID_STUDY, where="t_grid.toml")


@pytest.fixture(scope="module")
def vcm_reference(vcm, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    run_study(vcm, out, workers=1)
    return read_results(out)[0]


def test_draws_depend_only_on_seed_and_index(vcm):
    a = vcm.sample_values([3, 4, 5])
    b = vcm.sample_values([5, 3])
    assert a["M3"][2] == b["M3"][0] and a["Fc"][0] == b["Fc"][1]
    # sample 4 by hand: one variate per parameter in file order
    rng = np.random.default_rng([7, 4])
    z1, u2, z3 = rng.standard_normal(), rng.random(), rng.standard_normal()
    from stagectl.stages.vcm_xy.params import load_vcm
    P, _ = load_vcm()
    assert a["M3"][1] == P.M3 + 0.1 * P.M3 * z1
    assert a["Fc"][1] == P.Fc + 0.3 * P.Fc * (2 * u2 - 1)
    assert a["mu"][1] == P.mu * np.exp(0.2 * z3)


def test_same_table_for_workers_and_chunks(vcm, vcm_reference, tmp_path):
    for k, (workers, chunk) in enumerate([(2, 5), (2, 3), (1, 12)]):
        out = tmp_path / f"r{k}"
        res = run_study(vcm, out, workers=workers, chunk=chunk)
        assert res.completed == 12 and res.computed == 12
        table = read_results(out)[0]
        assert same_rows(table, vcm_reference), (workers, chunk)
    assert table.column("index").to_pylist() == list(range(12))


def test_sweep_matches_a_direct_simulation(vcm, vcm_reference):
    # independent path: build the i-th plant by hand, simulate, take the metrics
    from stagectl.control.pid import DiscretePID, PIDController
    from stagectl.metrics.step import step_metrics
    from stagectl.stages.vcm_xy.params import load_vcm
    from stagectl.stages.vcm_xy.plants import vcm_sampled_plant
    from stagectl.sim import simulate

    P, _ = load_vcm()
    i = 9
    v = vcm.sample_values([i])
    p = dataclasses.replace(P, **{k: float(x[0]) for k, x in v.items()})
    lim = P.U_max / P.Ks
    loop = PIDController(DiscretePID(1e4, 5e4, 30.0, dt=1e-4, tf=2e-4, u_min=-lim, u_max=lim),
                         measure="pos_table", drive="u_cmd", reference=2e-3)
    r = simulate(vcm_sampled_plant(p, "x"), loop, 0.06)
    m = step_metrics(r.t, r["pos_table"], initial=0.0, target=2e-3, band=1.5e-6)
    row = {c: vcm_reference.column(c)[i].as_py() for c in vcm_reference.column_names}
    # a single plant's matrices come from another code path than a batch's (last-ulp
    # differences), so this cross-check is close, not bit-identical
    assert row["status"] == "ok"
    assert row["overshoot_pct"] == pytest.approx(m.overshoot_pct, rel=1e-9, abs=1e-12)  # 0 % here
    assert row["rise_time_s"] == pytest.approx(m.rise_time_s, rel=1e-9)
    assert row["steady_state_error_m"] == pytest.approx(m.steady_state_error_m, rel=1e-9, abs=0)
    assert row["peak_voltage_V"] == pytest.approx(float(np.max(np.abs(r["u_cmd"])) * P.Ks),
                                                  rel=1e-9)


def test_tracking_study_matches_a_direct_simulation(tmp_path):
    # an S-curve move of 1 mm in 40 ms under the PID; one sample recomputed by hand
    from stagectl.control.pid import DiscretePID, PIDController
    from stagectl.metrics.tracking import tracking_errors
    from stagectl.stages.vcm_xy.params import load_vcm
    from stagectl.stages.vcm_xy.plants import vcm_sampled_plant
    from stagectl.sim import simulate
    from stagectl.trajectories import SCurveMove

    text = (VCM_STUDY.replace('height = "2mm"', 'type = "track"\ndistance = "1mm"\n'
                              'move_time = "40ms"')
            .replace('collect = ["overshoot_pct", "rise_time_s", "steady_state_error_m", '
                     '"peak_voltage_V"]', 'collect = ["tracking_max_abs_m", "tracking_rms_m", '
                     '"final_error_m"]')
            .replace("samples = 12", "samples = 4"))
    study = parse_study(text, where="t_track.toml")
    run_study(study, tmp_path / "a", workers=1)
    run_study(study, tmp_path / "b", workers=2, chunk=1)
    t = read_results(tmp_path / "a")[0]
    assert same_rows(t, read_results(tmp_path / "b")[0])
    assert t.column("status").to_pylist() == ["ok"] * 4
    P, _ = load_vcm()
    v = study.sample_values([2])
    p = dataclasses.replace(P, **{k: float(x[0]) for k, x in v.items()})
    move = SCurveMove.with_duration(0.0, 1e-3, 0.04)
    lim = P.U_max / P.Ks
    loop = PIDController(DiscretePID(1e4, 5e4, 30.0, dt=1e-4, tf=2e-4, u_min=-lim, u_max=lim),
                         measure="pos_table", drive="u_cmd",
                         reference=lambda tt: move.evaluate(np.atleast_1d(tt)).pos[0])
    r = simulate(vcm_sampled_plant(p, "x"), loop, 0.06)
    e = tracking_errors(move.evaluate(r.t).pos, r["pos_table"][None], axes=("x",))
    assert t.column("tracking_max_abs_m")[2].as_py() == pytest.approx(e.axes["x"].max_abs,
                                                                       rel=1e-9, abs=0)
    assert t.column("tracking_rms_m")[2].as_py() == pytest.approx(e.axes["x"].rms, rel=1e-9, abs=0)


def test_interrupted_study_resumes_to_the_same_table(vcm, vcm_reference, tmp_path):
    class Stop(Exception):
        pass

    seen = []

    def stop_half_way(a, b):
        seen.append((a, b))
        if len(seen) == 2:            # 10 of 12 samples would be next; stop after 2 chunks
            raise Stop

    with pytest.raises(Stop):
        run_study(vcm, tmp_path, workers=1, chunk=3, on_chunk=stop_half_way)
    partial = read_results(tmp_path)[0]
    assert partial.num_rows == 6
    assert summarize(tmp_path)["completed"] == 6          # a partial result reads fine
    res = run_study(vcm, tmp_path, workers=2, chunk=4)     # another chunk size on resume
    assert res.computed == 6 and res.completed == 12
    assert same_rows(read_results(tmp_path)[0], vcm_reference)
    again = run_study(vcm, tmp_path, workers=2)
    assert again.computed == 0


def test_failed_samples_are_recorded_not_dropped(tmp_path):
    # a 60 % normal spread on the table mass draws negative masses for some samples
    study = parse_study(VCM_STUDY.replace('std = "10%"', 'std = "60%"')
                        .replace("samples = 12", "samples = 30"), where="t_bad.toml")
    res = run_study(study, tmp_path, workers=2)
    t = read_results(tmp_path)[0]
    status = t.column("status").to_pylist()
    m3 = t.column("M3").to_numpy()
    assert t.num_rows == 30 and res.completed == 30
    assert [s == "failed" for s in status] == list(m3 <= 0)
    assert res.failed == int(np.sum(m3 <= 0)) > 0
    bad = status.index("failed")
    assert "must be > 0" in t.column("reason")[bad].as_py()
    assert np.isnan(t.column("overshoot_pct")[bad].as_py())


def test_grid_matches_the_analytic_model(grid, tmp_path):
    from stagectl.stages.flexure_xy.design import evaluate_design
    from stagectl.stages.flexure_xy.params import load_flexure

    run_study(grid, tmp_path, workers=2)
    t = read_results(tmp_path)[0]
    assert t.num_rows == 20
    # row-major: index 6 is r[1] = 1.5 mm, t[2] = 0.7 mm
    assert t.column("r")[6].as_py() == pytest.approx(1.5e-3, rel=1e-12, abs=0)
    assert t.column("t")[6].as_py() == pytest.approx(0.7e-3, rel=1e-12, abs=0)
    p, _ = load_flexure()
    g = p.geometry
    f, k, cons = evaluate_design(dataclasses.replace(
        p, geometry=dataclasses.replace(g, r=t.column("r")[6].as_py(), t=t.column("t")[6].as_py())),
        [t.column("r")[6].as_py(), t.column("t")[6].as_py(), g.l1, g.l2])
    assert t.column("frequency_hz")[6].as_py() == f
    assert t.column("max_constraint")[6].as_py() == max(cons.values())
    s = summarize(tmp_path)
    # thinner hinges and larger notches are more compliant: frequency rises with t
    assert s["sensitivity"]["frequency_hz"]["t"]["spearman"] > 0.5
    assert s["worst"]["frequency_hz"][0]["value"] == s["metrics"]["frequency_hz"]["min"]


@pytest.mark.parametrize("edit, entry", [
    (("[parameters.M3]", "[parameters.M9]"), "parameters.M9"),
    (('std = "10%"', 'std = "-10%"'), "parameters.M3.std"),
    (('std = "20%"', "std = -0.1"), "parameters.mu.std"),
    (('distribution = "normal"', 'distribution = "cauchy"'), "parameters.M3.distribution"),
    (('[parameters.M3]', '[parameters.Ks]'), "parameters.Ks"),
    (('overshoot_pct', 'overshot'), "metrics.collect"),
    (('name = "vcm_xy"', 'name = "vcm"'), "stage.name"),
    (("kp = 1e4\n", ""), "controller.kp"),
])
def test_invalid_study_names_the_entry(tmp_path, capsys, edit, entry):
    bad = VCM_STUDY.replace(*edit)
    assert bad != VCM_STUDY
    path = tmp_path / "bad.toml"
    path.write_text(bad)
    with pytest.raises(StagectlInputError, match=entry.replace(".", r"\.")):
        load_study(path)
    assert main(["sweep", "run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert entry in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("edit, entry, what", [
    (('num = 5', 'num = 0'), "grid.r", "empty grid"),
    (('values = ["0.3mm", "0.5mm", "0.7mm", "0.9mm"]', "values = []"), "grid.t", "empty grid"),
    (("[grid.r]", "[grid.q]"), "grid.q", "unknown parameter"),
])
def test_invalid_grid_names_the_entry(tmp_path, capsys, edit, entry, what):
    path = tmp_path / "bad.toml"
    path.write_text(GRID_STUDY.replace(*edit))
    assert main(["sweep", "run", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert entry in err and what in err


def test_cli_run_and_summary(tmp_path, capsys):
    path = tmp_path / "grid.toml"
    path.write_text(GRID_STUDY)
    assert main(["sweep", "run", str(path), "--out", str(tmp_path / "o"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["samples"], out["completed"], out["failed"]) == (20, 20, 0)
    assert out["elapsed_s"] > 0
    f = out["metrics"]["frequency_hz"]
    assert f["p50"] <= f["p95"] <= f["max"]
    assert main(["sweep", "summary", str(tmp_path / "o"), "--json", "--plot",
                 str(tmp_path / "plots")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["metrics"]["frequency_hz"]["max"] == f["max"]
    assert (tmp_path / "plots" / "map_frequency_hz.png").is_file()
    assert (tmp_path / "plots" / "histograms.png").is_file()
    # the text table says over how many samples each metric's percentiles are (resumed:
    # the folder's samples, none computed again)
    assert main(["sweep", "run", str(path), "--out", str(tmp_path / "o")]) == 0
    text = capsys.readouterr().out
    assert "(0 this run)" in text and "of samples" in text.splitlines()[1]
    row = next(r for r in text.splitlines() if r.split()[0] == "frequency_hz")
    assert row.split()[-1] == str(f["n"]) == "20"
    # another study into the same folder is refused
    path.write_text(GRID_STUDY.replace("num = 5", "num = 6"))
    assert main(["sweep", "run", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "another study" in capsys.readouterr().err


def test_bundled_studies_load():
    assert {"vcm_x_step", "flexure_grid"} <= set(bundled_studies())
    for name in bundled_studies():
        s = load_study(name)
        assert s.samples >= 1 and s.metrics


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    import logging

    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0", silence_logs=logging.ERROR)
    client = distributed.Client(cluster)
    yield cluster, client
    client.close()
    cluster.close()


def test_dask_gives_the_local_table(grid, dask_cluster, tmp_path):
    _, client = dask_cluster
    run_study(grid, tmp_path / "local", workers=1)
    res = run_study(grid, tmp_path / "dask", client=client, chunk=3)
    assert res.backend == "dask" and res.completed == 20
    assert same_rows(read_results(tmp_path / "dask")[0], read_results(tmp_path / "local")[0])


def test_killed_dask_worker_still_yields_every_sample_once(dask_cluster, tmp_path):
    # many small chunks so that tasks are queued on both workers when one dies
    _, client = dask_cluster
    study = parse_study(GRID_STUDY.replace("num = 5", "num = 30"), where="t_kill.toml")
    pids = client.run(os.getpid)
    killed = []

    def kill_one(a, b):
        if not killed:
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    res = run_study(study, tmp_path / "kill", client=client, chunk=2, on_chunk=kill_one)
    assert killed
    t = read_results(tmp_path / "kill")[0]
    assert t.column("index").to_pylist() == list(range(120))
    assert res.completed == 120 and res.failed == 0
    run_study(study, tmp_path / "ref", workers=1)
    assert same_rows(t, read_results(tmp_path / "ref")[0])
    client.wait_for_workers(2, timeout=60)     # the nanny restarts the worker


# Last in the module: it runs the X cascade loop the VCM-loop tests compile on the other
# worker at the start of a cold run; by now that worker has written it to the shared
# cache, so it is loaded here instead of compiled a second time.
def test_cascade_study_matches_simulate_axis(tmp_path):
    # the adapter designs the cascade on the nominal model; simulate_axis with the same
    # nominal gains on the sample's plant is the independent path (X: no coil profile)
    from stagectl.stages.vcm_xy.cascade import CascadeGains, simulate_axis, step_reference
    from stagectl.metrics.step import step_metrics
    from stagectl.stages.vcm_xy.params import load_vcm

    text = """
[study]
samples = 2
seed = 5
[stage]
name = "vcm_xy"
[controller]
type = "cascade"
gains = "design-rule"
[experiment]
height = "2mm"
duration = "100ms"
[parameters.M3]
distribution = "normal"
std = "10%"
[metrics]
collect = ["settling_time_s", "overshoot_pct", "steady_state_error_m"]
"""
    study = parse_study(text, where="t_cascade.toml")
    run_study(study, tmp_path, workers=1)
    t = read_results(tmp_path)[0]
    P, _ = load_vcm()
    gains = CascadeGains.design_rule(P, "x")
    for i in range(2):
        p = dataclasses.replace(P, M3=float(study.sample_values([i])["M3"][0]))
        r = simulate_axis(p, "x", gains, step_reference(0.0, 2e-3, axis="x", duration=0.1),
                          t_final=0.1)
        m = step_metrics(r.t, r["pos_table"], initial=0.0, target=2e-3, band=1.5e-6)
        assert t.column("status")[i].as_py() == "ok"
        assert t.column("steady_state_error_m")[i].as_py() == pytest.approx(
            m.steady_state_error_m, rel=1e-9, abs=1e-15)
        assert t.column("overshoot_pct")[i].as_py() == pytest.approx(m.overshoot_pct,
                                                                      rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("name, match", [
    ("my_study.toml", r"study file 'my_study.toml' does not exist \(nor is it a bundled study"),
    ("nosuch", r"no bundled study 'nosuch' \(have: .*vcm_x_step"),
    ("sub/my_study.toml", r"study file 'sub/my_study.toml' does not exist$"),
])
def test_a_missing_study_file_is_named_as_missing(name, match, monkeypatch, tmp_path):
    # a file name that is not there is a missing file, a bare name a bundled study
    monkeypatch.chdir(tmp_path)
    with pytest.raises(StagectlInputError, match=match):
        load_study(name)
