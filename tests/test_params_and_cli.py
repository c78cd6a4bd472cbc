"""Model files: validation errors name file, key and problem; CLI exit status 2."""

import json
import re
import subprocess
import sys

import pytest

from stagectl.cli import main
from stagectl.errors import ModelFileError
from stagectl.params import bundled_model_path
from stagectl.stages.vcm_xy.params import load_vcm

BUNDLED = bundled_model_path("vcm_xy.toml")
TEXT = BUNDLED.read_text()


def replace_entry(key, new_value):
    """The bundled file with entry ``key``'s value line replaced."""
    pat = re.compile(rf"(\[{re.escape(key)}\]\nvalue = )[^\n]*")
    assert pat.search(TEXT), key
    return pat.sub(lambda m: m.group(1) + new_value, TEXT, count=1)


def drop_entry(key):
    return re.sub(rf"\[{re.escape(key)}\]\n(?:[^\[\n][^\n]*\n)*", "", TEXT, count=1)


@pytest.mark.parametrize("text, key, problem", [
    (drop_entry("M3"), "M3", "missing"),
    (replace_entry("Rm", '"sixteen"'), "Rm", "not a number"),
    (replace_entry("Lm", "nan"), "Lm", "not finite"),
    (replace_entry("M1", "-1.205"), "M1", "must be > 0"),
    (replace_entry("Rm", "0.0"), "Rm", "must be > 0"),
    (replace_entry("friction_coil_share", "1.5"), "friction_coil_share", r"\[0, 1\]"),
    (TEXT.replace('unit = "kg"', 'unit = "V"', 1), "Mr", "not a kg quantity"),
    (TEXT.replace('unit = "ohm"', 'unit = "furlong"', 1), "Rm", "unknown unit"),
    (TEXT.replace('source = "Wang et al. 2014, section 2.2 parameter list"\n', "", 1), "Rm", "source"),
])
def test_bad_model_file(tmp_path, text, key, problem):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ModelFileError, match=problem) as exc:
        load_vcm(f)
    assert exc.value.key == key
    assert str(f) in str(exc.value)


def test_not_toml(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[Rm\nvalue = ")
    with pytest.raises(ModelFileError, match="not valid TOML"):
        load_vcm(f)


def test_every_entry_has_unit_and_source():
    _, mf = load_vcm()
    for key in ("Rm", "Lm", "KF", "KB", "M1", "M2", "M3", "C1", "C2", "K1", "Keq",
                "Fc", "Fst", "vs", "mu"):
        assert not mf.entry(key).assumed, key                 # the paper's own symbols
    for key in ("Mr", "Ks", "Ts", "Kcp", "Kci", "U_max", "I_max", "position_rate"):
        assert mf.entry(key).assumed, key                     # not in the paper


def test_every_design_choice_is_in_the_model_file_with_a_source():
    # no design choice hides as a code default: the bundled [control] group holds every
    # CascadeDesign field, each with a unit and a source, and reads back the defaults
    import dataclasses

    from stagectl.stages.vcm_xy.params import CascadeDesign

    _, mf = load_vcm()
    for f in dataclasses.fields(CascadeDesign):
        e = mf.entry(f"control.{f.name}")
        assert e.unit and e.source, f.name
    assert CascadeDesign.from_model() == CascadeDesign()


@pytest.mark.parametrize("name, nstates", [("vcm-x", 5), ("vcm-y", 7)])
def test_cli_plant_json(capsys, name, nstates):
    assert main(["plant", name, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d["states"]) == nstates and len(d["poles"]) == nstates
    assert d["dc_gain"]["vel_table/U"] == pytest.approx(1 / (116.6 + 16 * 120 / 86))
    assert "Wang" in d["model_source"]


def test_cli_bad_model_exit_2(capsys, tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(replace_entry("M3", "-4.0"))
    assert main(["plant", "vcm-x", "--model", str(f)]) == 2
    err = capsys.readouterr().err
    assert "M3" in err and str(f) in err and "Traceback" not in err


def test_cli_bad_argument_exit_2():
    # the one entry-point smoke test through ``python -m stagectl`` (the others call main())
    proc = subprocess.run([sys.executable, "-m", "stagectl", "plant", "vcm-z"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "unknown stage 'vcm-z' (known stages: vcm-x" in proc.stderr
