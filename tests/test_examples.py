"""Every script in examples/ runs (small settings) and reports real, bounded figures.

The scripts use only ``import stagectl as sc`` (checked below), so they double as
tests of the public API.  Each is run in-process with ``runpy`` as ``__main__`` and
leaves its results in the module global ``results``.
"""

from __future__ import annotations

import ast
import math
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ALLOWED_IMPORTS = {"stagectl", "control", "numpy", "matplotlib", "scipy", "argparse",
                   "dataclasses", "math", "warnings", "__future__"}


def run_example(name: str, *args: str) -> tuple[dict, dict]:
    """Run ``examples/NAME`` with ``args``; return (results, globals)."""
    path = EXAMPLES / name
    old = sys.argv
    sys.argv = [str(path), *args]
    try:
        g = runpy.run_path(str(path), run_name="__main__")
    finally:
        sys.argv = old
    return g["results"], g


def test_every_example_is_tested_and_uses_only_the_public_api():
    scripts = sorted(p.name for p in EXAMPLES.glob("*.py"))
    tested = {"vcm_pid_loop_shaping.py", "custom_controller.py", "vcm_cascade_circle.py",
              "flexure_design_study.py", "pzt_preisach_compensation.py", "rrr_workspace.py"}
    assert set(scripts) == tested
    for name in scripts:
        tree = ast.parse((EXAMPLES / name).read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                mods = [node.module or ""]
            elif isinstance(node, ast.Import):
                mods = [a.name for a in node.names]
            else:
                continue
            for m in mods:
                assert m.split(".")[0] in ALLOWED_IMPORTS, f"{name} imports {m}"
                assert not m.startswith("stagectl."), f"{name} imports the private path {m}"
        # and only names stagectl exports
        import stagectl
        used = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
                and isinstance(n.value, ast.Name) and n.value.id == "sc"}
        assert used <= set(stagectl.__all__), f"{name} uses {sorted(used - set(stagectl.__all__))}"


def test_vcm_pid_loop_shaping(tmp_path, capsys):
    fig = tmp_path / "pid.png"
    r, _ = run_example("vcm_pid_loop_shaping.py", "--crossover", "20", "--phase-margin", "55",
                       "--plot", str(fig))
    out = capsys.readouterr().out
    cont, disc = r["continuous"], r["discrete"]
    # the loop shape asked for, read back by python-control (an independent path)
    assert cont["crossover_hz"] == pytest.approx(20.0, rel=1e-3)
    assert cont["phase_margin_deg"] == pytest.approx(55.0, abs=0.05)
    # the sampled loop: same crossover, the zero-order hold costs phase and gain
    assert disc["crossover_hz"] == pytest.approx(20.0, rel=0.02)
    assert 50.0 < disc["phase_margin_deg"] < cont["phase_margin_deg"]
    assert 6.0 < disc["gain_margin_db"] < cont["gain_margin_db"]
    fr, nofr = r["steps"]["with friction"], r["steps"]["without friction"]
    assert nofr.settled and 0.03 < nofr.settling_time_s < 0.2
    # friction: the table rests outside the band, so settling takes far longer (or never)
    assert r["stuck_s"]["with friction"] > 0.1 > r["stuck_s"]["without friction"]
    assert (not fr.settled) or fr.settling_time_s > 3 * nofr.settling_time_s
    assert "phase margin" in out and "with friction" in out and "nan" not in out
    assert fig.stat().st_size > 10_000


def test_custom_controller(capsys):
    r, g = run_example("custom_controller.py")
    ff, alone = r["PID + feed-forward"], r["PID alone"]
    # the feed-forward carries the move: far smaller following error
    assert 1e-6 < ff["max_following_error_m"] < 0.2 * alone["max_following_error_m"]
    assert ff["metrics"].settled and ff["metrics"].settling_time_s < 0.15
    assert ff["peak_u_ff_V"] > 1.0 and alone["peak_u_ff_V"] == 0.0
    # the class follows the contract the simulator checks
    cls = g["FeedforwardPID"]
    assert cls.inputs == ["pos_table"] and cls.outputs == ["u_cmd"]
    assert "PID + feed-forward" in capsys.readouterr().out


def test_vcm_cascade_circle(tmp_path, capsys):
    fig = tmp_path / "circle.png"
    r, _ = run_example("vcm_cascade_circle.py", "--quick", "--plot", str(fig))
    (nom_label, nom), (heavy_label, heavy) = r.items()
    assert "+20%" in heavy_label
    mn, mh = nom["metrics"], heavy["metrics"]
    # bounded, and the heavier X table costs contour accuracy
    assert 0.2e-6 < mn.max_contour_error < 5e-6
    assert mh.max_contour_error > 1.5 * mn.max_contour_error
    assert mh.axes["x"].max_abs > mn.axes["x"].max_abs
    # M3 is the X table only: Y is untouched
    assert mh.axes["y"].max_abs == pytest.approx(mn.axes["y"].max_abs, rel=1e-12, abs=0)
    # polyline contour error and the closed-form circle distance agree
    for o in (nom, heavy):
        assert o["metrics"].max_contour_error == pytest.approx(o["closed_form_max_contour_m"],
                                                               rel=0.01)
    assert "max contour" in capsys.readouterr().out
    assert fig.stat().st_size > 10_000


def test_flexure_design_study(tmp_path, capsys):
    fig = tmp_path / "flexure.png"
    r, g = run_example("flexure_design_study.py", "--quick", "--plot", str(fig))
    rows = r["rows"]
    k = np.array([x["input_stiffness_Npm"] for x in rows])
    f = np.array([x["first_frequency_hz"] for x in rows])
    D = np.array([x["stroke_m"] for x in rows])
    # thicker hinges: stiffer, higher resonance, less stroke
    assert np.all(np.diff(k) > 0) and np.all(np.diff(f) > 0) and np.all(np.diff(D) < 0)
    # f ~ sqrt(k / m): the mass changes only through the link width
    assert f[-1] / f[0] == pytest.approx(math.sqrt(k[-1] / k[0]), rel=0.02)
    # stroke cross-checked against eq 3-59 of Huang 2011 evaluated here from the PZT data
    import stagectl as sc

    p, _ = sc.load_flexure()
    pz = p.pzt
    for x in rows:
        expect = (pz.nominal_travel * pz.stiffness - pz.preload) / (pz.stiffness + x["input_stiffness_Npm"])
        assert x["stroke_m"] == pytest.approx(expect, rel=1e-9, abs=0)
    # the design point: the model file calibrates the platform mass to 719.49 Hz
    # (Huang 2011, section 5.2)
    (design,) = g["study"](p, [r["design_t_m"]])
    assert design["first_frequency_hz"] == pytest.approx(719.49, abs=0.1)
    assert design["feasible"]
    assert "stiffest design meeting every limit" in capsys.readouterr().out
    assert fig.stat().st_size > 10_000


def test_pzt_preisach_compensation(capsys):
    r, _ = run_example("pzt_preisach_compensation.py", "--quick")
    ident, trk = r["identification"], r["tracking"]
    assert ident["n_forcs"] == 10
    assert 0 < ident["residual_rms_m"] < 0.06 * ident["range_m"]
    err = {k: v["max_error_pct_of_range"] for k, v in trk.items()}
    assert all(0.1 < e < 100 for e in err.values())
    # the inverse Preisach feed-forward beats the straight line; with the PID it is best
    assert err["feedforward"] < err["open-loop"]
    assert err["pid+ff"] == min(err.values())
    assert "pid+ff" in capsys.readouterr().out


def test_rrr_workspace(capsys):
    r, g = run_example("rrr_workspace.py")
    mine = r["my design"]
    J = np.array(g["MY_JACOBIAN"])
    stroke = 15e-6
    # strokes from 0: each output spans sum_j |J_ij| * stroke (zonotope of a box)
    span = np.diff(mine["ranges"], axis=1)[:, 0]
    np.testing.assert_allclose(span, np.abs(J).sum(axis=1) * stroke, rtol=1e-12)
    # a square of side s holds a circle of diameter s: s <= the largest circle's diameter
    assert 0 < mine["square_side_m"] <= 2 * mine["circle_radius_m"] + 1e-12
    assert mine["circle_radius_m"] < min(mine["central_width_m"], mine["central_height_m"]) / 2
    # centrally symmetric workspace: the largest slice is the central one
    assert mine["best_area_m2"] == pytest.approx(mine["central_area_m2"], rel=1e-6, abs=0)
    # the circle is reachable, 2 % beyond it part of it is not
    assert mine["circle_points_reachable"] == 72
    assert mine["beyond_points_reachable"] < 72
    bundled = r["bundled (measured J)"]
    assert 0 < bundled["best_area_m2"] < mine["best_area_m2"]
    assert "my design" in capsys.readouterr().out
