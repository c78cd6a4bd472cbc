"""Bad input at the command line: one row per fuzz case, each an in-process ``stagectl``
call that must end with exit status 2, a message naming the flag, file or key and the
limit, and no traceback -- before any long work starts.

The cases are those of a fuzzing pass over every sub-command and file format: sizes
that would run for hours or exhaust memory, numbers at the edges of floating point,
physically absurd model values, data in the wrong unit, too little data, interrupts.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from stagectl.cli import main
from stagectl.params import bundled_model_path


def run_cli(argv, capsys):
    """Exit status and stderr of ``stagectl ARGV`` (argparse errors exit via SystemExit)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err


def model_with(tmp, bundled, key, value, unit=None, name="model.toml"):
    """A copy of a bundled model file with entry ``key`` set to ``value`` (and ``unit``)."""
    text = bundled_model_path(bundled).read_text()
    pat = re.compile(rf"(\[{re.escape(key)}\]\nvalue = )[^\n]*(\nunit = )?(\"[^\"]*\")?")
    assert pat.search(text), key
    f = tmp / name
    f.write_text(pat.sub(lambda m: m.group(1) + value
                         + ((m.group(2) or "\nunit = ") + f'"{unit}"' if unit else
                            (m.group(2) or "") + (m.group(3) or "")), text, count=1))
    return f


def csv(tmp, name, header, rows):
    f = tmp / name
    f.write_text(",".join(header) + "\n" + "\n".join(",".join(f"{v:.9g}" for v in r)
                                                     for r in rows) + "\n")
    return f


def step_record_mm(tmp):
    # a 2 mm step written in mm: 2.0 where the reader expects 0.002 m
    t = np.arange(40) * 1e-3
    return csv(tmp, "step_mm.csv", ("t", "x"), zip(t, 2.0 * (1 - np.exp(-t / 5e-3))))


def step_record(tmp):
    t = np.arange(40) * 1e-3
    return csv(tmp, "step.csv", ("t", "x"), zip(t, 2e-3 * (1 - np.exp(-t / 5e-3))))


def track_record(tmp, n=50, meas_scale=1.0):
    t = np.linspace(0, 1, n)
    ref = np.c_[8e-3 * np.cos(t), 8e-3 * np.sin(t)]
    meas = (ref + 1e-6) * meas_scale
    return csv(tmp, "trk.csv", ("x_ref", "y_ref", "x", "y"), np.c_[ref, meas])


def iso_record_mm(tmp):
    # measured column in mm, target column in metres
    rows = [(tg, d, run, tg * 1e3 + 1e-4 * run) for run in range(5) for d in "+-"
            for tg in (0.0, 0.002, 0.004, 0.006)]
    f = tmp / "iso.csv"
    f.write_text("target,direction,run,measured\n"
                 + "\n".join(f"{a},{d},{r},{m}" for a, d, r, m in rows) + "\n")
    return f


def hysteresis_record(tmp):
    t = np.arange(0, 4, 0.01)
    u = 37.5 - 37.5 * np.cos(np.pi * t)
    y_um = 0.2 * u + 1.5 * np.sin(np.pi * t)            # displacement in µm
    return csv(tmp, "hys.csv", ("time", "volts", "disp_um"), zip(t, u, y_um))


def hysteresis_argv(tmp, action, *extra, model_text=None):
    if action == "identify":
        out = ["--out", tmp / "m.json"]
    elif model_text is not None:
        (tmp / "m.json").write_text(model_text)
        out = ["--model", tmp / "m.json"]
    else:
        from stagectl.nonlinear.preisach import PreisachModel, save_model

        model = PreisachModel.from_density(lambda a, b: 4e-9 * np.exp(-(a - b) / 25.0), 0, 75, 10)
        out = ["--model", save_model(model, tmp / "m.json")]
    return ["hysteresis", action, "--data", hysteresis_record(tmp), "--voltage-col", "volts",
            "--displacement-col", "disp_um", *out, *extra]


def unstable_gains(tmp):
    # the design-rule gains with Kv x100 and Kp x10^4: a linearised cascade with a
    # closed-loop pole outside the unit circle
    from stagectl.stages.vcm_xy.cascade import resolve_gains
    from stagectl.stages.vcm_xy.params import load_vcm

    p, _ = load_vcm()
    g = resolve_gains("design-rule", p, "x", p.design)
    entries = {"Ka": (g.Ka, "V/(m/s^2)"), "KF": (g.KF, "V"), "Kv": (100 * g.Kv, "V*s/m"),
               "Kp": (1e4 * g.Kp, "V/m"), "Kv0": (g.Kv0, "1"), "Kv1": (g.Kv1, "1"),
               "KI": (g.KI, "V/(m*s)")}
    f = tmp / "hot_gains.toml"
    f.write_text("".join(f'[{k}]\nvalue = {v!r}\nunit = "{u}"\nsource = "test: too hot"\n\n'
                         for k, (v, u) in entries.items()))
    return f


# (case, argv builder, fragments the message must contain)
CASES = [
    # --- sizes: work that would run for hours or exhaust memory -----------------------
    ("pzt frequency 1e-6 Hz (a 1e6 s run)",
     lambda d: ["pzt", "track", "--controller", "pid", "--frequency", "1e-6Hz"],
     ["--frequency", "below the limit 0.005 Hz"]),
    ("iso230 100 000 targets (hang)",
     lambda d: ["iso230", "--axis", "x", "--targets", "100000"],
     ["--targets", "above the limit 50"]),
    ("iso230 cycles x targets",
     lambda d: ["iso230", "--axis", "x", "--targets", "40", "--cycles", "20"],
     ["--targets 40 x --cycles 20", "above the limit 250"]),
    ("iso230 range beyond the stroke",
     lambda d: ["iso230", "--axis", "x", "--range", "60mm"], ["--range 60 mm", "stroke 50 mm"]),
    ("step duration 1e5 s (killed after minutes)",
     lambda d: ["step", "--axis", "x", "--duration", "1e5s"], ["--duration", "above the limit 10 s"]),
    ("circle 1e6 turns (75 GiB)",
     lambda d: ["track", "--trajectory", "circle", "--turns", "1e6"], ["--turns", "above the limit 100"]),
    ("circle 1e300 turns (ValueError)",
     lambda d: ["track", "--trajectory", "circle", "--turns", "1e300"], ["--turns", "limit 100"]),
    ("circle at 1e-300 mm/s (ValueError)",
     lambda d: ["track", "--trajectory", "circle", "--speed", "1e-300mm/s"],
     ["--speed", "below the limit 0.1 mm/s"]),
    ("slow circle lasting 4524 s",
     lambda d: ["track", "--trajectory", "circle", "--turns", "90", "--speed", "1mm/s"],
     ["lasts 4524 s", "--turns", "above the limit 30 s"]),
    ("estimate 1e8 Monte Carlo runs (298 GiB)",
     lambda d: ["estimate", "--axis", "x", "--runs", "100000000"], ["--runs", "above the limit 5000"]),
    ("loops delay 1e8 samples (71 PiB)",
     lambda d: ["loops", "--stage", "vcm-x", "--delay", "100000000"],
     ["--delay", "above the limit 100"]),
    ("Preisach cells on the command line",
     lambda d: hysteresis_argv(d, "identify", "--cells", "100000"), ["--cells", "above the limit 400"]),
    ("Preisach cells in the stage model",
     lambda d: ["pzt", "track", "--controller", "pid",
                "--model", model_with(d, "pzt_stage.toml", "hysteresis.mesh_cells", "100000")],
     ["hysteresis.mesh_cells", "value 100000 count", "plausible range 1 to 400"]),
    ("PSO particles (CasADi bad_alloc after 32 s)",
     lambda d: ["design", "flexure", "--method", "pso",
                "--model", model_with(d, "flexure_xy.toml", "pso.particles", "10000000")],
     ["pso.particles", "plausible range 2 to 1000"]),
    ("tune scenarios", lambda d: ["tune", "--scenarios", "100000"],
     ["--scenarios", "above the limit 256"]),
    ("tune Monte Carlo plants", lambda d: ["tune", "--mc", "1000000"], ["--mc", "above the limit 10000"]),
    ("tune servo rate", lambda d: ["tune", "--controller", "pid", "--rate", "1e9Hz"],
     ["--rate", "above the limit 200 kHz"]),
    ("FEA mesh of 1 nm", lambda d: ["flexure", "fea", "--mesh-size", "1nm"],
     ["--mesh-size", "below the limit 200 µm"]),
    ("frf periods", lambda d: ["frf", "--stage", "vcm-x", "--periods", "100000"],
     ["--periods", "above the limit 100"]),
    ("sweep workers", lambda d: ["sweep", "run", "x", "--out", d / "o", "--workers", "1000000"],
     ["--workers", "above the limit 1024"]),
    ("workspace slices of 1e300 rad", lambda d: ["workspace", "--slices=1e300rad"],
     ["--slices", "above the limit 0.1 rad"]),
    # --- numbers at the edges of floating point ---------------------------------------
    ("integer beyond float range in a model (OverflowError)",
     lambda d: ["plant", "vcm-x", "--model", model_with(d, "vcm_xy.toml", "Rm", "1" + "0" * 400)],
     ["key 'Rm'", "401 digits", "beyond the range of a float"]),
    ("value that overflows in SI units",
     lambda d: ["flexure", "--model", model_with(d, "flexure_xy.toml", "material.E", "1e300")],
     ["key 'material.E'", "beyond the range of a float in SI"]),
    ("extreme modulus (singular stiffness, LinAlgError)",
     lambda d: ["flexure", "--model", model_with(d, "flexure_xy.toml", "material.E", "1e-300")],
     ["key 'material.E'", "plausible range 1e+08 to 1.2e+12 Pa", "Young's moduli"]),
    ("deeply nested JSON model (RecursionError)",
     lambda d: hysteresis_argv(d, "validate", model_text="[" * 100000 + "]" * 100000),
     ["m.json", "nested too deeply"]),
    ("integer beyond float range in a JSON model (OverflowError)",
     lambda d: hysteresis_argv(d, "validate", model_text='{"format": "stagectl-preisach", '
                               '"version": 1, "u_min": 1' + "0" * 400 + "}"),
     ["m.json", "of 401 digits is beyond the range of a float"]),
    ("frf period 1e-9 s (ZeroDivisionError)",
     lambda d: ["frf", "--stage", "vcm-x", "--period", "1e-9s"], ["--period", "below the limit 10 ms"]),
    ("step height 1e-300 m (ZeroDivisionError)",
     lambda d: ["step", "--axis", "x", "--height", "1e-300m"], ["--height", "below the limit 10 nm"]),
    ("tune band 1e300 m (OverflowError)", lambda d: ["tune", "--band", "1e300m"],
     ["--band", "above the limit 1 mm"]),
    ("tune step 1e-300 m (CasADi assertion)", lambda d: ["tune", "--height", "1e-300m"],
     ["--height", "below the limit 1 µm"]),
    ("plant scaled to 4e-300 kg (LinAlgError)",
     lambda d: ["step", "--axis", "x", "--plant-scale", "M3=1e-300"],
     ["--plant-scale M3=1e-300", "M3 = 4.006e-300 kg", "plausible range"]),
    ("friction scaled by 1e300 (LinAlgError)",
     lambda d: ["step", "--axis", "x", "--plant-scale", "friction=1e300"],
     ["--plant-scale friction=1e300", "Fc =", "plausible range 0 to 1000 N"]),
    ("notch at 1e-300 Hz", lambda d: ["loops", "--stage", "pzt-xy", "--notch", "1e-300Hz"],
     ["--notch", "below the limit 1 Hz"]),
    ("observer noise 1e300 (Riccati)", lambda d: ["estimate", "--axis", "x", "--force-psd", "1e300"],
     ["--force-psd", "outside the limits 1e-12 to 1e12"]),
    # --- physically absurd model values -----------------------------------------------
    ("a 1e300 kg table", lambda d: ["plant", "vcm-x", "--model", model_with(d, "vcm_xy.toml", "M3", "1e300")],
     ["model.toml: key 'M3'", "value 1e+300 kg", "plausible range 0.001 to 100 kg",
      "moving masses"]),
    ("a 1e6 kg table", lambda d: ["step", "--axis", "x", "--model", model_with(d, "vcm_xy.toml", "M3", "1e6")],
     ["key 'M3'", "value 1e+06 kg", "0.001 to 100 kg"]),
    ("a 1e-9 ohm coil", lambda d: ["plant", "vcm-x", "--model", model_with(d, "vcm_xy.toml", "Rm", "1e-9")],
     ["key 'Rm'", "value 1e-09 ohm", "plausible range 0.1 to 1000 ohm", "coil resistances"]),
    ("a 10 Hz servo rate (1504 % overshoot, 32 mm out)",
     lambda d: ["step", "--axis", "x", "--model", model_with(d, "vcm_xy.toml", "position_rate", "0.01")],
     ["key 'position_rate'", "value 0.01 kHz", "plausible range 500 to 2e+05 Hz"]),
    ("a 1 km piezo stroke",
     lambda d: ["flexure", "--model", model_with(d, "flexure_xy.toml", "pzt.nominal_travel", "1000", "m")],
     ["pzt.nominal_travel", "value 1000 m", "plausible range 1e-07 to 0.001 m", "piezo"]),
    ("an unstable closed loop (gains file)",
     lambda d: ["step", "--axis", "x", "--gains", unstable_gains(d)],
     ["the closed loop is unstable", "hot_gains.toml", "closed-loop pole at |z| = 1.9"]),
    ("an unstable closed loop in the ISO test",
     lambda d: ["iso230", "--axis", "x", "--gains", unstable_gains(d)],
     ["the closed loop is unstable", "position loop (axis x, 10000 Hz)"]),
    # --- units ------------------------------------------------------------------------
    ("measured step in mm read as metres (99 900 % overshoot)",
     lambda d: ["step", "--data", step_record_mm(d), "--initial", "0mm", "--target", "2mm"],
     ["step_mm.csv", "column 'x'", "positions up to 1.9", "seems to be in mm or µm"]),
    ("ISO runs measured in mm, targets in m (A 1000x too large)",
     lambda d: ["iso230", "--data", iso_record_mm(d)],
     ["iso.csv", "column 'measured'", "different units"]),
    ("tracking record with the measured columns in mm",
     lambda d: ["track", "--data", track_record(d, meas_scale=1e3)],
     ["trk.csv", "column 'x'", "seems to be in mm or µm"]),
    ("displacements in µm read as metres",
     lambda d: hysteresis_argv(d, "identify", "--displacement-unit", "m"),
     ["hys.csv", "column 'disp_um'", "beyond the 0.01 m"]),
    ("desired displacements in µm read as metres (invert)",
     lambda d: ["hysteresis", "invert", "--data", hysteresis_record(d), "--displacement-col",
                "disp_um", "--displacement-unit", "m", "--out", d / "v.csv",
                "--model", hysteresis_argv(d, "validate")[-1]],
     ["hys.csv", "column 'disp_um'", "beyond the 0.01 m"]),
    # --- too little data --------------------------------------------------------------
    ("one-sample tracking record reporting 0 % error",
     lambda d: ["track", "--data", track_record(d, n=1)], ["trk.csv", "record too short: 1 rows"]),
    ("--t-step before the record (10 s settling)",
     lambda d: ["step", "--data", step_record(d), "--initial", "0mm", "--target", "2mm",
                "--t-step=-10s"], ["--t-step -10 s is outside the record", "0 to 0.039 s"]),
    ("validate --rows 0:1 (null percentages)",
     lambda d: hysteresis_argv(d, "validate", "--rows", "0:1"), ["hys.csv", "record too short: 1 rows"]),
]


@pytest.mark.parametrize("build, fragments", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_refused_with_a_clear_message(tmp_path, capsys, build, fragments):
    code, err = run_cli(build(tmp_path), capsys)
    assert code == 2, err
    assert "Traceback" not in err
    for frag in fragments:
        assert frag in err, f"{frag!r} not in {err!r}"
    assert err.count("\n") == 1, "one line"


def test_the_unstable_gains_are_unstable_by_the_loops_command(tmp_path, capsys):
    # cross-check by the independent path: ``stagectl loops`` finds the same loop unstable
    import json

    assert main(["loops", "--stage", "vcm-x", "--gains", str(unstable_gains(tmp_path)),
                 "--json"]) == 0
    loops = json.loads(capsys.readouterr().out)["loops"]
    assert not loops["position"]["stable"]
    assert loops["position"]["pole_growth"] == pytest.approx(0.901, abs=0.01)   # |z| = 1.901


def test_a_diverging_run_is_reported_as_unstable():
    from stagectl.cli._stability import check_bounded
    from stagectl.errors import StagectlInputError

    t = np.arange(100) * 1e-3
    check_bounded(t, 0.02 * np.sin(t), travel=0.025, what="the x table")        # bounded: quiet
    # 1 mm e^(t / 2 ms) passes 25 mm at 6.4 ms: the 7 ms sample, 33.12 mm, is the first out
    with pytest.raises(StagectlInputError,
                       match=r"unstable .* reaches 33\.12 mm at t = 7 ms, outside ±25 mm"):
        check_bounded(t, 1e-3 * np.exp(t / 2e-3), travel=0.025, what="the x table")
    with pytest.raises(StagectlInputError, match="a non-finite value"):
        check_bounded(t, np.where(t > 0.05, np.nan, 0.0), travel=0.025, what="the x table")


def test_a_numerical_failure_is_exit_2_naming_the_flags(capsys, monkeypatch):
    import stagectl.cli.plant as plant_cmd

    monkeypatch.setattr(plant_cmd, "run", lambda args: 1.0 / 0.0)
    code, err = run_cli(["plant", "vcm-x", "--drive"], capsys)
    assert code == 2
    assert "numerical failure (ZeroDivisionError: float division by zero)" in err
    assert "check --drive" in err and "Traceback" not in err


def test_a_swallowed_interrupt_ends_with_130_and_writes_nothing(tmp_path, capsys, monkeypatch):
    # compiled code (an IPOPT callback, numba's compiler) may swallow the KeyboardInterrupt:
    # the command then carries on, but its result is not written and the status is 130
    import signal

    import stagectl.cli.plant as plant_cmd
    from stagectl.io import write_atomic

    out = tmp_path / "result.txt"

    def command(args):
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            pass                                        # swallowed, as a C callback does
        write_atomic(out, "half a result")
        return 0

    monkeypatch.setattr(plant_cmd, "run", command)
    before = signal.getsignal(signal.SIGINT)    # (SIG_IGN under nohup, else Python's own)
    code, err = run_cli(["plant", "vcm-x"], capsys)
    assert code == 130
    assert err.strip() == "stagectl: interrupted"
    assert not out.exists() and not list(tmp_path.iterdir())     # no temporary file left
    assert signal.getsignal(signal.SIGINT) is before              # handler restored


def test_plausibility_warning_ranges_warn_and_go_on(tmp_path, caplog):
    # a range declared "warn" logs the file, key, value and range, and the value is kept
    from dataclasses import dataclass

    from stagectl.params._loader import Validated, build, param, plausible_ranges, read_model_file

    @dataclass(frozen=True)
    class Toy(Validated):
        gap: float = param("m")

    plausible_ranges(Toy, {"gap": (1e-6, 1e-3, "air gaps of such motors", "warn")})
    f = tmp_path / "toy.toml"
    f.write_text('[gap]\nvalue = 5\nunit = "mm"\nsource = "test"\n')
    with caplog.at_level("WARNING", logger="stagectl"):
        toy = build(Toy, read_model_file(f))
    assert toy.gap == 5e-3
    assert "toy.toml: key 'gap': value 5 mm is outside the plausible range 1e-06 to 0.001 m " \
           "(air gaps of such motors)" in caplog.text
    with pytest.raises(ValueError, match="no field"):
        plausible_ranges(Toy, {"gapp": (0, 1, "x")})


def test_every_bundled_model_is_inside_its_plausible_ranges():
    # the ranges must hold the papers' stages (else they would refuse the bundled models)
    from stagectl.params._loader import _PLAUSIBLE, check_plausible_fields
    from stagectl.stages.flexure_xy.params import load_flexure
    from stagectl.stages.pzt_xy.params import load_pzt
    from stagectl.stages.rrr.params import load_rrr
    from stagectl.stages.vcm_xy.params import load_vcm

    vcm = load_vcm()[0]
    check_plausible_fields(vcm, "bundled")
    check_plausible_fields(vcm.design, "bundled")
    fl, pz, rr = load_flexure()[0], load_pzt()[0], load_rrr()[0]
    for part in (fl.material, fl.geometry, fl.pzt, fl.pso, pz.hysteresis, pz.control, rr.pzt):
        check_plausible_fields(part, "bundled")
    assert len(_PLAUSIBLE) >= 12
