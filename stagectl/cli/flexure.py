"""``stagectl flexure`` and ``stagectl design flexure``: the 4-PP flexure stage model
and its PSO dimension optimisation (Huang 2011, chapters 3-5)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..io import save_figure
from ..mechanics.hinges import FORMULA_SETS
from ..stages.flexure_xy.params import load_flexure
from ..report import progress_line
from ._common import count_type, print_json, seed_int

__all__ = ["register", "run_flexure", "run_design_flexure", "analyse", "design"]


def register(sub) -> None:
    p = sub.add_parser("flexure", help="compliance, Jacobian, frequencies and limits of the "
                                       "4-PP flexure XY stage",
                       description="Evaluate the compliant 4-PP XY stage (Huang 2011): input/output "
                                   "compliance, Jacobian, natural frequencies, stress and workspace.")
    p.add_argument("--model", metavar="FILE", help="model file instead of the bundled "
                                                   "models/flexure_xy.toml")
    p.add_argument("--hinge-formula", choices=FORMULA_SETS, default="yong2008",
                   help="hinge compliance formula set (default: yong2008, the set Huang 2011 uses)")
    p.add_argument("--voltage", type=float, default=None, metavar="V",
                   help="PZT drive voltage for workspace and stress (default: rated 75 V)")
    p.add_argument("--force", choices=("operating", "blocking"), default="operating",
                   help="maximum PZT force of the axial/buckling limits (default: operating)")
    p.add_argument("--plots", metavar="DIR", help="write the hinge-formula and Fig 5.2 figures")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_flexure)
    from .flexure_fea import register_fea
    register_fea(p.add_subparsers(dest="flexure_command", metavar="SUBCOMMAND"))

    d = sub.add_parser("design", help="design optimisation (target: flexure)",
                       description="Optimise a stage design.")
    dsub = d.add_subparsers(dest="target", metavar="TARGET")
    dsub.required = True
    df = dsub.add_parser("flexure", help="PSO of r, t, l1, l2 for the first natural frequency "
                                         "(Huang 2011 ch. 5), confirmed by CasADi/IPOPT",
                         description="Maximise the first natural frequency of the 4-PP stage over "
                                     "r, t, l1, l2 under the thesis's constraints with PSO "
                                     "(seeded), and confirm the optimum with IPOPT.")
    df.add_argument("--model", metavar="FILE", help="model file instead of the bundled one")
    df.add_argument("--hinge-formula", choices=FORMULA_SETS, default="yong2008",
                    help="hinge compliance formula set (default: yong2008, the set Huang 2011 uses)")
    df.add_argument("--seed", type=seed_int, default=20141, help="random seed (default 20141)")
    df.add_argument("--max-iterations", type=count_type(100000, "2000 iterations take "
                                                                 "seconds"), default=None,
                    help="PSO iteration limit (default: the model file's, 2000)")
    df.add_argument("--method", choices=("pso", "ipopt", "both"), default="both",
                    help="solver(s) to run (default both: PSO, confirmed by IPOPT)")
    df.add_argument("--force", choices=("operating", "blocking"), default="operating",
                    help="maximum PZT force of the axial/buckling limits (default: operating)")
    df.add_argument("--plots", metavar="DIR", help="write the PSO convergence figure (Fig 5.3)")
    df.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    df.add_argument("--json", action="store_true", help="print one JSON object")
    df.set_defaults(func=run_design_flexure)


def analyse(model: str | None = None, formula: str = "yong2008", voltage: float | None = None,
            force: str = "operating") -> dict:
    """What ``stagectl flexure`` prints, as a dict (CLI units)."""
    from ..stages.flexure_xy.summary import flexure_summary

    p, mf = load_flexure(model)
    out = flexure_summary(p, formula=formula, voltage=voltage, force=force)
    out["model_file"] = str(mf.path)
    out["assumed_parameters"] = sorted(k for k, e in mf.entries.items() if e.assumed)
    return out


def design(model: str | None = None, *, formula: str = "yong2008", seed: int = 20141,
           max_iterations: int | None = None, method: str = "both", force: str = "operating",
           progress=None):
    """Run the optimisation(s); returns ``(summary dict, pso result, ipopt result)``."""
    from ..stages.flexure_xy.design import optimize_ipopt, optimize_pso

    p, mf = load_flexure(model)
    pso = ipopt = None
    if method in ("pso", "both"):
        pso = optimize_pso(p, rng=np.random.default_rng(seed), formula=formula, force=force,
                           max_iterations=max_iterations, progress=progress)
    if method in ("ipopt", "both"):
        ipopt = optimize_ipopt(p, None if pso is None else pso.x, formula=formula, force=force)
    main = pso if pso is not None else ipopt
    out = main.as_dict(p)
    out.update(seed=seed, formula=formula, model_file=str(mf.path))
    if pso is not None and ipopt is not None:
        out["ipopt"] = ipopt.as_dict(p)
        out["pso_vs_ipopt_frequency_difference_hz"] = pso.frequency_hz - ipopt.frequency_hz
    return out, pso, ipopt


def _plots_dir(text: str | None) -> Path | None:
    return None if text is None else Path(text)


def run_flexure(args: argparse.Namespace) -> int:
    d = analyse(args.model, args.hinge_formula, args.voltage, args.force)
    out = _plots_dir(args.plots)
    if out is not None:
        from ..stages.flexure_xy.plots import plot_frequency_maps, plot_hinge_formulas

        p, _ = load_flexure(args.model)
        d["plots"] = [str(save_figure(plot_hinge_formulas(p.material.E, p.geometry.w, p.geometry.r),
                                      out / "flexure_hinge_formulas.png")),
                      str(save_figure(plot_frequency_maps(p, formula=args.hinge_formula),
                                      out / "flexure_frequency_maps.png"))]
    if args.json:
        print_json(d)
        return 0
    J = np.asarray(d["jacobian"])
    w = d["workspace_um"]
    lines = [
        f"4-PP flexure XY stage ({d['model_file']}; hinge formulas: {d['formula']})",
        f"  input stiffness        {d['input_stiffness_N_per_um']:.4g} N/um   "
        f"(input compliance {d['input_compliance_um_per_N']:.4g} um/N)",
        f"  output compliance      {d['output_compliance_um_per_N']:.4g} um/N, rotational "
        f"{d['rotational_compliance_mrad_per_Nm']:.4g} mrad/(N m)",
        f"  P joint (double four-bar) {d['p_joint_compliance_um_per_N']:.4g} um/N; double "
        f"parallelogram {d['double_parallelogram_compliance_um_per_N']:.4g} um/N "
        f"(ratio {d['double_four_bar_stiffness_ratio']:.3g})",
        f"  Jacobian               [[{J[0, 0]:.4f}, {J[0, 1]:.2e}], [{J[1, 0]:.2e}, {J[1, 1]:.4f}]]",
        f"  natural frequencies    {', '.join(f'{f:.2f}' for f in d['natural_frequencies_hz'])} Hz "
        f"(with the PZTs: {d['pzt_loaded_frequency_hz']:.0f} Hz)",
        f"  workspace              {w[0]:.3g} x {w[1]:.3g} um at {d['workspace_voltage_V']:g} V",
        f"  max hinge stress       {d['max_stress_MPa']:.4g} MPa (allowable "
        f"{d['stress_MPa']['allowable']:.4g} MPa)",
        "  limits                 "
        + ("all met" if d["feasible"] else "VIOLATED: " + ", ".join(
            k for k, v in d["constraints"].items() if v > 1e-9))
        + (f"; within 1 % or beyond: {', '.join(d['active_constraints'])}"
           if d["active_constraints"] else ""),
    ]
    if not d["hinge_matrix_positive_definite"]:
        lines.append("  note: this formula set's hinge matrix is indefinite (C_y,Fy < r^2 C_th,Mz); "
                     "see stagectl.mechanics.hinges")
    print("\n".join(lines))
    return 0


def run_design_flexure(args: argparse.Namespace) -> int:
    def progress(it, best):
        progress_line(f"  PSO iteration {it:5d}: best f = {best:.4f} Hz")

    d, pso, ipopt = design(args.model, formula=args.hinge_formula, seed=args.seed,
                           max_iterations=args.max_iterations, method=args.method,
                           force=args.force, progress=None if args.quiet else progress)
    out = _plots_dir(args.plots)
    if out is not None and pso is not None:
        from ..stages.flexure_xy.plots import plot_pso_convergence

        d["plots"] = [str(save_figure(plot_pso_convergence(pso, reference=ipopt),
                                      out / "flexure_pso_convergence.png"))]
    if args.json:
        print_json(d)
    else:
        print(f"flexure design ({d['method']}, seed {d['seed']}, hinge formulas {d['formula']})")
        print(f"  r = {d['r_mm']:.4f} mm, t = {d['t_mm']:.4f} mm, l1 = {d['l1_mm']:.4f} mm, "
              f"l2 = {d['l2_mm']:.4f} mm")
        print(f"  first natural frequency {d['natural_frequency_hz']:.2f} Hz, input stiffness "
              f"{d['input_stiffness_N_per_um']:.4g} N/um")
        print(f"  active constraints: {', '.join(d['active_constraints']) or 'none'}; bounds hit: "
              f"{', '.join(d.get('bounds_hit', [])) or 'none'}")
        print(f"  {d['message']}")
        if "ipopt" in d:
            q = d["ipopt"]
            print(f"  IPOPT check: r = {q['r_mm']:.4f}, t = {q['t_mm']:.4f}, l1 = {q['l1_mm']:.4f}, "
                  f"l2 = {q['l2_mm']:.4f} mm, f = {q['natural_frequency_hz']:.2f} Hz ({q['message']})")
    if not d["feasible"]:
        print(f"stagectl design flexure: {d['message']}", file=sys.stderr)
        return 1
    return 0

