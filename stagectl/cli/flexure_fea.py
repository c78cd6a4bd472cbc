"""``stagectl flexure fea``: finite-element check of the 4-PP flexure stage (gmsh + scikit-fem)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import StagectlInputError
from ..mechanics.hinges import FORMULA_SETS
from ..stages.flexure_xy.params import load_flexure
from ..report import progress_line
from ._common import print_json, quantity_type

__all__ = ["register_fea", "run_fea"]


#: Element sizes: a finer mesh than these does not fit in memory (and time), a coarser
#: one does not resolve the stage.
_MESH = quantity_type("m", minimum=2e-4, maximum=0.05, why="finer meshes outgrow memory, "
                                                             "coarser ones miss the stage")
_NOTCH = quantity_type("m", minimum=2.5e-5, maximum=0.01, why="finer notch meshes outgrow "
                                                                "memory")

def register_fea(sub) -> None:
    """Add ``fea`` to the ``stagectl flexure`` sub-commands.

    Parameters
    ----------
    sub : argparse subparsers action
    """
    p = sub.add_parser("fea", help="finite-element check (gmsh mesh, scikit-fem plane stress)",
                       description="Mesh the double four-bar P joint and the whole 4-PP stage from "
                                   "the model file's dimensions, solve plane-stress elasticity "
                                   "(quadratic triangles) for the driving and platform load cases, "
                                   "the stress at f = [100, 100] N and the first four modes, and "
                                   "print them beside the compliance-matrix model.")
    p.add_argument("--model", metavar="FILE", help="model file instead of the bundled "
                                                   "models/flexure_xy.toml")
    p.add_argument("--mesh-size", type=_MESH, default=None, metavar="SIZE",
                   help="element size away from the notches, e.g. 2mm (default 2 mm; the "
                        "notches get 1/8 of it)")
    p.add_argument("--notch-size", type=_NOTCH, default=None, metavar="SIZE",
                   help="element size on the notch arcs (default mesh size / 8)")
    p.add_argument("--platform-wall", type=quantity_type("m", minimum=1e-4, maximum=0.2,
                                                         why="a wall of a desk-size stage"),
                   default=None, metavar="SIZE",
                   help="assumed platform wall beside each joint pocket (default 10 mm)")
    p.add_argument("--hinge-formula", choices=FORMULA_SETS, default="yong2008",
                   help="hinge formula set of the analytic model (default: yong2008, the set Huang 2011 uses)")
    p.add_argument("--plot", metavar="DIR", help="write deformed shapes, stress map and mode shapes")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_fea)


def _need_fea() -> None:
    try:
        import gmsh  # noqa: F401  (availability check)
        import skfem  # noqa: F401  (availability check)
    except ImportError as exc:
        raise StagectlInputError(f"the finite-element check needs gmsh and scikit-fem "
                                 f"(pip install 'stagectl[fea]'): {exc}") from None
    except OSError as exc:          # the gmsh wheel loads X11/OpenGL client libraries
        raise StagectlInputError(f"gmsh cannot load a system library ({exc}); on Debian/Ubuntu "
                                 "install libglu1-mesa libxcursor1 libxft2 libxinerama1") from None


def run_fea(args: argparse.Namespace) -> int:
    """Run ``stagectl flexure fea``; returns the exit status.

    Parameters
    ----------
    args : argparse.Namespace
    """
    from ..stages.flexure_xy.fea.compare import DEFAULT_MESH_SIZE, DEFAULT_PLATFORM_WALL, fea_comparison

    _need_fea()
    p, mf = load_flexure(args.model)
    out_dir = None if args.plot is None else Path(args.plot)
    if out_dir is not None:
        from ..io import check_writable_dir
        out_dir = check_writable_dir(out_dir)

    def progress(msg):
        progress_line(f"  fea: {msg}")

    d = fea_comparison(p, mesh_size=args.mesh_size or DEFAULT_MESH_SIZE,
                       notch_size=args.notch_size,
                       platform_wall=args.platform_wall or DEFAULT_PLATFORM_WALL,
                       formula=args.hinge_formula, keep=out_dir is not None,
                       progress=None if args.quiet else progress)
    d["model_file"] = str(mf.path)
    fields = d.pop("_fields", None)
    if out_dir is not None:
        import matplotlib
        matplotlib.use("Agg")
        from ..stages.flexure_xy.fea.plots import write_plots

        d["plots"] = [str(x) for x in write_plots(fields, out_dir)]
    if args.json:
        print_json(d)
        return 0
    print(format_comparison(d))
    return 0


def format_comparison(d: dict) -> str:
    """The FEA / analytic / thesis-FEA table as text.

    Parameters
    ----------
    d : dict
        :func:`stagectl.stages.flexure_xy.fea.compare.fea_comparison` result with ``model_file``.
    """
    a, th = d["analytic"], d["thesis_fea"]
    rows = [("P-joint compliance [um/N]", "p_joint_compliance_um_per_N"),
            ("P-joint cross-axis error [%]", "p_joint_cross_axis_pct"),
            ("double parallelogram [um/N]", "double_parallelogram_compliance_um_per_N"),
            ("double parallelogram cross-axis [%]", "double_parallelogram_cross_axis_pct"),
            ("stiffness ratio DFB / DP", "double_four_bar_stiffness_ratio"),
            ("input compliance [um/N]", "input_compliance_um_per_N"),
            ("displacement loss [%]", "displacement_loss_pct"),
            ("output compliance [um/N]", "output_compliance_um_per_N"),
            ("rotational compliance [mrad/(N m)]", "rotational_compliance_mrad_per_Nm"),
            ("crosstalk [%]", "crosstalk_pct"),
            ("max von Mises at [100,100] N [MPa]", "max_von_mises_MPa_at_100N")]

    def fmt(v):
        return "-" if v is None else f"{v:.4g}"

    lines = [f"4-PP flexure stage, finite elements vs compliance matrix ({d['model_file']})",
             f"  mesh {d['mesh_size_mm']:g} mm (notches {d['notch_size_mm']:.3g} mm): "
             f"{d['n_elements']} triangles (P joint {d['n_elements_p_joint']}), "
             f"{d['seconds']:.1f} s",
             f"  {'':36s} {'FEA':>10s} {'analytic':>10s} {'thesis FEA':>10s}"]
    for label, key in rows:
        ref = "< 1" if key == "crosstalk_pct" else fmt(th.get(key))      # an upper bound
        lines.append(f"  {label:36s} {fmt(d[key]):>10s} {fmt(a.get(key)):>10s} {ref:>10s}")
    fa = a["mode_frequencies_hz"]
    for k, f in enumerate(d["mode_frequencies_hz"]):
        lines.append(f"  {'mode ' + str(k + 1) + ' [Hz] (' + d['mode_shapes'][k] + ')':36s} "
                     f"{f:>10.1f} {fmt(fa[k]) if k < len(fa) else '-':>10s} "
                     f"{th['mode_frequencies_hz'][k]:>10.1f}")
    lines.append("  with the PZT stacks as springs: "
                 + ", ".join(f"{f:.0f}" for f in d["mode_frequencies_with_pzt_hz"]) + " Hz")
    dec = d["input_decoupling"]
    lines.append(f"  input decoupling (X driving point per Y output): x {dec['x_pct']:.3g} %, "
                 f"y {dec['y_pct']:.3g} %, rotation {dec['rotation_mrad_per_um']:.3g} mrad/um")
    ws = a["with_stem"]
    lines.append(f"  analytic with the layout's stem as a beam: output {ws['output_compliance_um_per_N']:.4g}"
                 f" um/N, rotational {ws['rotational_compliance_mrad_per_Nm']:.4g} mrad/(N m)")
    lines.append(f"  analytic first mode with the FEA geometry's masses: "
                 f"{a['mode_frequency_fea_masses_hz']:.1f} Hz "
                 f"(equivalent mass {a['equivalent_mass_fea_geometry_g']:.1f} g vs "
                 f"{a['equivalent_mass_g']:.1f} g in the model file)")
    return "\n".join(lines)
