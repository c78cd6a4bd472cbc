"""Finite-element check of the flexure stage (stagectl.stages.flexure_xy.fea): coarse meshes against beam
theory and the hinge formulas, matrix properties, and geometries that do not close."""

import dataclasses
import math
import re
from pathlib import Path

import pytest

from stagectl.cli import main
from stagectl.errors import StagectlInputError
from stagectl.stages.flexure_xy.fea.compare import p_joint_fea
from stagectl.stages.flexure_xy.fea.geometry import (cantilever_layout, mesh_layout, notch_hinge_layout,
                                   p_joint_layout, stage_layout)
from stagectl.stages.flexure_xy.fea.solve import build_model
from stagectl.mechanics.hinges import rotational_compliance_exact, rotational_compliance_yong
from stagectl.stages.flexure_xy.params import load_flexure

MODEL = Path(__file__).resolve().parents[1] / "models" / "flexure_xy.toml"
E, NU, RHO, W = 71.7e9, 0.33, 2810.0, 10e-3        # AL7075-T6 (Huang 2011, Table 8.1)


@pytest.fixture(scope="module")
def params():
    return load_flexure()[0]


def _model(layout, size, notch=None):
    return build_model(mesh_layout(layout, size, notch), E=E, nu=NU, rho=RHO, w=W)


# Cantilever, tip shear F spread over the end face: Timoshenko beam
# d = F L^3 / (3 E I) + F L / (k G A), k = 5/6 (Timoshenko & Gere, Mechanics of Materials,
# sections 9.3 and 10.11).  (L, h, mesh size, tolerance on the Timoshenko value)
CANTILEVERS = [(40e-3, 4e-3, 1e-3, 0.01), (20e-3, 4e-3, 1e-3, 0.02)]


@pytest.mark.parametrize("L, h, size, tol", CANTILEVERS)
def test_cantilever_against_timoshenko(L, h, size, tol):
    mo = _model(cantilever_layout(L, h), size, size)
    g = mo.edge_operator("tip")[:, 1]
    d = float(g @ mo.solve(g))
    inertia = W * h ** 3 / 12
    euler = L ** 3 / (3 * E * inertia)
    timo = euler + L / (5 / 6 * E / (2 * (1 + NU)) * W * h)
    assert d == pytest.approx(timo, rel=tol)
    assert d > euler                  # shear adds compliance: the FE answer is not Euler-Bernoulli


def test_notch_hinge_rotation_against_formulas(params):
    """Right-circular notch, r = 2 mm, t = 0.67 mm: moment on the free block.

    Yong, Lu & Handley 2008 (thesis eq 3-21) fitted their formula to plane-stress FEA;
    the Euler-Bernoulli integral (Wu & Zhou 2002) is about 11 % stiffer at t/r = 0.335.
    """
    g = params.geometry
    mo = _model(notch_hinge_layout(g), 0.5e-3, 0.125e-3)
    G = mo.region_operator("load")
    C = G.T @ mo.solve(G)
    yong = rotational_compliance_yong(E, W, g.r, g.t)
    exact = rotational_compliance_exact(E, W, g.r, g.t)
    assert C[2, 2] == pytest.approx(yong, rel=0.03)
    assert C[2, 2] > 1.05 * exact
    # a symmetric compliance (Maxwell-Betti) from a symmetric stiffness
    assert C[0, 2] == pytest.approx(C[2, 0], rel=1e-6, abs=1e-12)


def test_stiffness_and_mass_symmetric_and_frame_fixed(params):
    """Very coarse stage: K and M symmetric, M positive, and with the frame bars clamped
    the lowest mode is elastic (no rigid-body mode at 0 Hz)."""
    mo = _model(stage_layout(params.geometry), 8e-3, 1e-3)
    K, M = mo.K, mo.M
    assert abs(K - K.T).max() <= 1e-12 * abs(K).max()
    assert abs(M - M.T).max() <= 1e-12 * abs(M).max()
    assert mo.total_mass() == pytest.approx(float(M.sum()) / 2, rel=1e-9)   # x and y rows
    f, _ = mo.modes(3)
    assert f[0] > 300.0               # a free part would have three modes at 0 Hz


def test_p_joint_compliance_and_mode(params):
    """The double four-bar alone: compliance near the compliance-matrix value (0.818 um/N,
    thesis 6.1), symmetric cross-axis response, and its first mode from two independent
    paths -- the eigenproblem vs sqrt(k / m) with k from the static solve and m the moving
    block, its four inner notches (which move with it) and a third of the rigid links
    (which swing about the outer notches, eq 4-1 of the thesis)."""
    d = p_joint_fea(params, mesh_size=2e-3)
    assert d["compliance_um_per_N"] == pytest.approx(0.818, rel=0.05)
    assert d["mean_transverse_pct"] < 1e-3          # top-down symmetric: no mean drift
    g = params.geometry
    mo = _model(p_joint_layout(g), 2e-3)
    f, shapes = mo.modes(1)
    k = 1.0 / (d["compliance_um_per_N"] * 1e-6)
    bw = 2 * g.r + g.t
    m_links = 4 * RHO * W * bw * g.l1
    m_notches = 4 * RHO * W * (2 * g.r * bw - math.pi * g.r ** 2)    # strip less two half disks
    m = mo.mass_of("block") + m_notches + m_links / 3
    assert f[0] == pytest.approx(math.sqrt(k / m) / (2 * math.pi), rel=0.03)


# geometries that do not close: (model-file key, value in mm, text in the message)
BAD = [("chain_spacing", 2.0, "geometry.chain_spacing"),
       ("vertical_joint_offset", 60.0, "geometry.vertical_joint_offset"),
       ("transverse_joint_offset", 20.0, "geometry.transverse_joint_offset"),
       ("chain_offset", 0.0, "geometry.chain_offset")]


@pytest.mark.parametrize("key, value, text", BAD)
def test_layout_that_does_not_close(params, key, value, text):
    g = dataclasses.replace(params.geometry, **{key: value * 1e-3})
    with pytest.raises(StagectlInputError, match=re.escape(text)):
        stage_layout(g)


def test_notch_thicker_than_link(params):
    g = dataclasses.replace(params.geometry, t=4.5e-3)          # t >= 2r = 4 mm
    with pytest.raises(StagectlInputError, match=r"geometry\.t = 4\.5 mm.*thinner than its link"):
        p_joint_layout(g)


def _model_with(tmp_path, key, value):
    text = MODEL.read_text()
    text, n = re.subn(rf"(\[geometry\.{key}\]\nvalue = )[^\n]+", rf"\g<1>{value}", text)
    assert n == 1
    f = tmp_path / "bad.toml"
    f.write_text(text)
    return f


@pytest.mark.parametrize("key, value, text", [
    ("l1", "-5.0", "geometry.l1"),                       # negative dimension (model-file check)
    ("t", "4.5", "geometry.t"),                          # notch thicker than 2r
    ("chain_spacing", "2.0", "geometry.chain_spacing"),  # links of a four-bar overlap
])
def test_cli_bad_geometry_exit_2(tmp_path, capsys, key, value, text):
    f = _model_with(tmp_path, key, value)
    assert main(["flexure", "fea", "--model", str(f), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert text in err and "Traceback" not in err


def test_cli_bad_mesh_size_exit_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["flexure", "fea", "--mesh-size", "-1mm"])
    assert exc.value.code == 2
    assert "--mesh-size" in capsys.readouterr().err


def test_analytic_with_stem_reduces_to_the_rigid_model(params):
    """A stiff stem (1 m wide) gives back stagectl.mechanics' output compliance (eq 3-36);
    the layout's 10 mm stem makes the platform rotation several times more compliant."""
    from stagectl.stages.flexure_xy.fea.compare import analytic_with_stem
    from stagectl.stages.flexure_xy.mechanisms import stage_compliance

    out = stage_compliance(params).output
    rigid = analytic_with_stem(params, 1.0)
    assert rigid["rotational_compliance_mrad_per_Nm"] == pytest.approx(out[2, 2] * 1e3, rel=1e-4)
    assert rigid["output_compliance_um_per_N"] == pytest.approx(out[1, 1] * 1e6, rel=1e-4)
    assert analytic_with_stem(params, 10e-3)["rotational_compliance_mrad_per_Nm"] > 3 * out[2, 2] * 1e3
