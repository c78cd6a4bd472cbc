"""Readable reprs: model files, results, metrics, controllers, gains."""

from __future__ import annotations

import math

import numpy as np
import pytest

import stagectl as sc
from stagectl._repr import format_quantity


@pytest.mark.parametrize("value, unit, text", [
    (2e-3, "m", "2 mm"), (1.5e-6, "m", "1.5 µm"), (1e-4, "s", "100 µs"),
    (0.05, "s", "50 ms"), (4e4, "Hz", "40 kHz"), (-2.5e-6, "m", "-2.5 µm"),
    (0.0, "m", "0 m"), (math.nan, "s", "nan s"), (9.99996e-4, "s", "1 ms"),
])
def test_format_quantity(value, unit, text):
    assert format_quantity(value, unit) == text


def test_model_file_repr_is_a_summary():
    p, model = sc.load_vcm()
    text = repr(model)
    n_assumed = sum(e.assumed for e in model.entries.values())
    assert text.startswith("ModelFile('") and str(model.path) in text
    assert repr(model.meta["title"]) in text
    assert f"{len(model.entries)} entries, {n_assumed} assumed" in text
    assert 0 < n_assumed < len(model.entries)
    # a summary, not the file: no entry sources in it
    assert "source" not in text and len(text) < 200


def test_model_file_repr_without_title(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text('[a]\nvalue = 1.0\nunit = "m"\nsource = "assumed: test"\n'
                 '[b]\nvalue = 2.0\nunit = "s"\nsource = "a book, eq 3"\n', encoding="utf-8")
    assert repr(sc.read_model_file(f)) == f"ModelFile('{f}', 2 entries, 1 assumed)"


@pytest.fixture(scope="module")
def pid_run():
    p, _ = sc.load_vcm()
    plant = sc.vcm_sampled_plant(p, "x")
    loop = sc.PIDController(sc.DiscretePID(1e4, 0.0, 30.0, dt=1e-4), measure="pos_table",
                            drive="u_cmd", reference=2e-3)
    return sc.simulate(plant, loop, 0.02)


def test_simulation_result_repr(pid_run):
    text = repr(pid_run)
    first = text.splitlines()[0]
    assert first == "SimulationResult(20 ms, 201 samples (dt 100 µs), single run"
    assert "outputs:  pos_table, vel_table" in text
    assert "measured: pos_table" in text and "inputs:   u_cmd" in text
    assert "signals:  -" in text


def test_simulation_result_html(pid_run):
    h = pid_run._repr_html_()
    assert h.startswith("<table>") and h.endswith("</table>")
    assert "<td>pos_table_meas</td><td>measured</td>" in h
    final = pid_run["pos_table"][-1]
    assert f"<td>{final:.4g}</td></tr>" in h
    assert h.count("<tr>") == 1 + len(pid_run.names) - len(pid_run.states)


def test_simulation_result_repr_batch():
    t = np.arange(5) * 0.1
    res = sc.SimulationResult(t, {"y": np.zeros((3, 5))}, {}, {"u": np.zeros((3, 5))}, {}, {},
                              batch=True)
    assert repr(res).splitlines()[0] == "SimulationResult(400 ms, 5 samples (dt 100 ms), batch of 3 runs"
    assert "per run" in res._repr_html_()


def test_step_metrics_repr_settled_and_not():
    t = np.linspace(0, 0.1, 1001)
    y = 2e-3 * (1 - np.exp(-t / 0.005))
    m = sc.step_metrics(t, y, initial=0.0, target=2e-3, band=1.5e-6)
    assert m.settled
    text = repr(m)
    assert text.startswith("StepMetrics(0 m -> 2 mm, settling ")
    assert f"settling {m.settling_time_s * 1e3:.4g} ms (band ±1.5 µm)" in text
    assert "overshoot 0 %" in text
    short = sc.step_metrics(t[:200], y[:200], initial=0.0, target=2e-3, band=1.5e-6)
    assert not short.settled
    assert "not settled within 19.9 ms" in repr(short)
    h = short._repr_html_()
    assert "<td>settling time</td><td>not settled within 19.9 ms</td>" in h
    assert "nan" not in h


def test_pid_reprs_carry_gains_and_units():
    pid = sc.DiscretePID(2.0, 10.0, 0.5, dt=1e-3, tf=2e-3, u_min=-5, u_max=5,
                         anti_windup="backcalc")
    assert repr(pid) == ("DiscretePID(kp=2 u/y, ki=10 u/(y*s), kd=0.5 u*s/y, dt=1 ms, tf=2 ms, "
                         "u in [-5, 5], anti_windup='backcalc')")
    # no limits, no derivative: neither limits nor filter shown
    assert repr(sc.DiscretePID(3.0, dt=1e-4)) == "DiscretePID(kp=3 u/y, ki=0 u/(y*s), kd=0 u*s/y, dt=100 µs)"

    def ramp(t):
        return t

    loop = sc.PIDController(pid, measure="x", drive="u_x", reference=ramp)
    assert repr(loop).startswith("PIDController(y=x -> u=u_x, reference=ramp(t), kp=2 u/y")
    loop2 = sc.PIDController(pid, measure="x", drive="u_x", reference=1e-5)
    assert "reference=1e-05," in repr(loop2)


def test_cascade_gains_repr():
    p, _ = sc.load_vcm()
    g = sc.CascadeGains.design_rule(p, "x")
    text = repr(g)
    assert text.startswith(f"CascadeGains({g.label!r}: Ka={g.Ka:.4g} V/(m/s^2)")
    assert f"Kp={g.Kp:.4g} V/m" in text and f"Kcp={g.Kcp:.4g} V/A" in text
    assert f"{p.position_rate / 1e3:g} kHz / {p.current_rate / 1e3:g} kHz" in text
    assert "Kpc" not in text
    gy = sc.CascadeGains.design_rule(p, "y").with_coil_position_term(p, "y")
    assert f"Kpc={gy.Kpc:.4g} V/m" in repr(gy)


def test_tracking_metrics_repr():
    th = np.linspace(0, 2 * np.pi, 2001)
    ref = np.vstack([np.cos(th), np.sin(th)]) * 8e-3
    meas = ref * (1 + 1e-4)                     # 0.8 um outside the circle
    m = sc.tracking_errors(ref, meas)
    assert repr(m) == (f"TrackingMetrics(x: max 800 nm, rms {m.axes['x'].rms * 1e9:.4g} nm; "
                       f"y: max 800 nm, rms {m.axes['y'].rms * 1e9:.4g} nm; "
                       f"contour: max 800 nm, rms {m.rms_contour_error * 1e9:.4g} nm)")
    one = sc.tracking_errors(ref[:1], meas[:1], axes=("x",))
    assert "contour" not in repr(one) and "contour" not in one._repr_html_()
    assert "<td>contour error</td><td>800 nm</td>" in m._repr_html_()


def test_model_file_html_lists_every_entry_with_its_source():
    _, model = sc.load_vcm()
    h = model._repr_html_()
    assert h.count("<tr>") == 1 + len(model.entries)
    e = model.entry("Rm")
    assert f"<td>Rm</td><td>{e.value:g}</td><td>{e.unit}</td>" in h
