"""Finite-element check of the 4-PP flexure stage against the thesis's ANSYS figures
(Huang 2011, chapter 6) and the compliance-matrix model.

Every FEA value is computed in the run: gmsh meshes the P joint and the stage from the
model file's dimensions, scikit-fem solves plane stress with quadratic triangles.  The
thesis's figures are the reference column; the analytic (compliance-matrix) value is
in the note.  The stage layout beyond Table 8.1 (joint offsets, platform shape) is
assumed (Fig 5.1 was lost), so the rows that depend on it -- the rotational output
compliance and modes 3 and 4 -- say which dimension drives them.  :func:`run` (used by
``stagectl reproduce``) runs the coarse default mesh; :func:`run_study` (the benchmark)
adds the mesh-convergence study (three refinements; the table then shows the finest
mesh) and the sensitivity to the assumed dimensions.
"""

from __future__ import annotations

import time

from .params import load_flexure
from ...report import ExperimentContext, ExperimentResult, Row

__all__ = ["TITLE", "run", "run_study", "REFINEMENTS", "ASSUMPTIONS", "convergence",
           "sensitivity"]

TITLE = "Flexure stage finite-element check (Huang 2011 ch. 6: ANSYS figures)"

#: Element sizes of the convergence study [m] (notches get 1/8 of each).
REFINEMENTS = (2.0e-3, 1.4e-3, 1.0e-3)

#: (row label, key, unit, relative tolerance against the thesis FEA)
_ROWS = [("P-joint compliance (Fig 6.3)", "p_joint_compliance_um_per_N", "um/N", 0.10),
         ("input compliance (Fig 6.8)", "input_compliance_um_per_N", "um/N", 0.10),
         ("output compliance, y (Fig 6.11)", "output_compliance_um_per_N", "um/N", 0.10),
         ("rotational output compliance (Fig 6.11)", "rotational_compliance_mrad_per_Nm",
          "mrad/(N m)", 0.10),
         ("max von Mises at f = [100, 100] N (Fig 6.12)", "max_von_mises_MPa_at_100N", "MPa", 0.10)]

_NOTES = {
    "rotational_compliance_mrad_per_Nm":
        "set by the assumed stem joining E to the transverse joint (its width follows "
        "chain_offset); the analytic model takes it as rigid",
    "mode3": "set by the assumed platform shape (platform_wall)",
    "mode4": "in the assumed cross-shaped platform, its arms bend; the thesis's platform differs",
}

#: Headline figures followed in the convergence study.
CONVERGENCE_KEYS = ("p_joint_compliance_um_per_N", "input_compliance_um_per_N",
                    "output_compliance_um_per_N", "rotational_compliance_mrad_per_Nm",
                    "max_von_mises_MPa_at_100N", "mode_1_hz", "mode_3_hz")


def _flat(d: dict) -> dict:
    out = {k: d[k] for k in CONVERGENCE_KEYS if k in d}
    out["mode_1_hz"] = d["mode_frequencies_hz"][0]
    out["mode_3_hz"] = d["mode_frequencies_hz"][2]
    return out


def convergence(p, sizes=REFINEMENTS, progress=None, keep_last: bool = False):
    """Run the comparison at each element size.

    Parameters
    ----------
    p : FlexureStageParams
        Stage parameters.
    sizes : sequence of float
        Element sizes [m], coarse to fine.
    progress : callable, optional
        Called with progress messages.
    keep_last : bool
        Keep the finest run's fields (for plots).

    Returns
    -------
    rows : list of dict
        One row per size (size, elements, headline figures, time).
    finest : dict
        The full :func:`~stagectl.stages.flexure_xy.fea.compare.fea_comparison` result of the finest mesh.
    """
    from .fea.compare import fea_comparison

    rows, d = [], None
    for i, h in enumerate(sizes):
        t0 = time.perf_counter()
        d = fea_comparison(p, mesh_size=h, keep=keep_last and i == len(sizes) - 1,
                           progress=progress)
        rows.append(dict(mesh_size_mm=h * 1e3, notch_size_mm=d["notch_size_mm"],
                         n_elements=d["n_elements"], n_elements_p_joint=d["n_elements_p_joint"],
                         seconds=time.perf_counter() - t0, **_flat(d)))
    return rows, d


def _change(rows: list[dict]) -> dict:
    a, b = rows[-2], rows[-1]
    return {k: abs(b[k] - a[k]) / abs(b[k]) * 100.0 for k in CONVERGENCE_KEYS}


def format_convergence(rows: list[dict]) -> str:
    """The mesh-convergence table as text.

    Parameters
    ----------
    rows : list of dict
        :func:`convergence` rows.
    """
    names = ("size mm", "elements", "P joint", "input", "output", "rot.", "vM MPa", "mode1", "mode3",
             "time s")
    lines = ["mesh convergence (um/N, mrad/(N m), MPa, Hz):",
             "  " + " ".join(f"{n:>9s}" for n in names)]
    for r in rows:
        vals = [f"{r['mesh_size_mm']:9.2f}", f"{r['n_elements']:9d}"]
        vals += [f"{r[k]:9.4g}" for k in CONVERGENCE_KEYS] + [f"{r['seconds']:9.1f}"]
        lines.append("  " + " ".join(vals))
    if len(rows) >= 2:
        ch = _change(rows)
        lines.append("  change between the two finest meshes [%]: "
                     + ", ".join(f"{k} {v:.2f}" for k, v in ch.items()))
    return "\n".join(lines)


#: Assumed dimensions varied by :func:`sensitivity`: (label, geometry changes [m],
#: platform wall [m]).
ASSUMPTIONS = [("as in the model file", {}, 10e-3),
               ("platform_wall 5 mm", {}, 5e-3),
               ("platform_wall 20 mm", {}, 20e-3),
               ("chain_offset 7 mm (stem 14 mm)", {"chain_offset": 7e-3}, 10e-3),
               ("chain_spacing 8 mm", {"chain_spacing": 8e-3}, 10e-3),
               ("chain_spacing 12 mm", {"chain_spacing": 12e-3}, 10e-3)]


def sensitivity(p, mesh_size: float = 3e-3, progress=None) -> list[dict]:
    """FEA and analytic figures with each assumed dimension of :data:`ASSUMPTIONS` changed.

    Parameters
    ----------
    p : FlexureStageParams
        Stage parameters.
    mesh_size : float
        Element size [m] (coarse: the trends matter here).
    progress : callable, optional
        Called with progress messages.
    """
    from .fea.compare import analytic_with_stem, stage_fea, with_geometry
    from .summary import flexure_summary

    rows = []
    for label, changes, wall in ASSUMPTIONS:
        q = with_geometry(p, **changes)
        d = stage_fea(q, mesh_size=mesh_size, platform_wall=wall, progress=progress)
        s = flexure_summary(q)
        ws = analytic_with_stem(q, d["geometry_mm"]["stem_width_mm"] * 1e-3)
        rows.append(dict(case=label, output_compliance_um_per_N=d["output_compliance_um_per_N"],
                         rotational_compliance_mrad_per_Nm=d["rotational_compliance_mrad_per_Nm"],
                         rotational_compliance_analytic=s["rotational_compliance_mrad_per_Nm"],
                         rotational_compliance_analytic_stem=ws["rotational_compliance_mrad_per_Nm"],
                         mode_frequencies_hz=d["mode_frequencies_hz"],
                         platform_mass_g=d["masses_g"]["platform"]))
    return rows


def format_sensitivity(rows: list[dict], mesh_size_mm: float) -> str:
    """The assumed-dimension table as text.

    Parameters
    ----------
    rows : list of dict
        :func:`sensitivity` rows.
    mesh_size_mm : float
        Element size used [mm].
    """
    lines = [f"assumed dimensions (mesh {mesh_size_mm:g} mm): output um/N, rotational "
             "mrad/(N m) FEA | analytic | analytic with stem beam, modes 1-4 Hz, platform g",
             f"  {'case':32s} {'output':>7s} {'rot FEA':>8s} {'rot an.':>8s} {'rot stem':>8s} "
             f"{'mode 1':>7s} {'mode 2':>7s} {'mode 3':>7s} {'mode 4':>7s} {'m_p':>6s}"]
    for r in rows:
        f = r["mode_frequencies_hz"]
        lines.append(f"  {r['case']:32s} {r['output_compliance_um_per_N']:7.4f} "
                     f"{r['rotational_compliance_mrad_per_Nm']:8.4f} "
                     f"{r['rotational_compliance_analytic']:8.4f} "
                     f"{r['rotational_compliance_analytic_stem']:8.4f} "
                     + " ".join(f"{x:7.0f}" for x in f[:4]) + f" {r['platform_mass_g']:6.1f}")
    return "\n".join(lines)


def run(ctx: ExperimentContext) -> ExperimentResult:
    """The comparison at the coarse default mesh (``stagectl reproduce``).

    Parameters
    ----------
    ctx : ExperimentContext
    """
    return _run(ctx, study=False)


def run_study(ctx: ExperimentContext) -> ExperimentResult:
    """The comparison at the finest of :data:`REFINEMENTS`, the convergence table and the
    sensitivity to the assumed dimensions (``ctx.quick``: the coarse mesh only).

    Parameters
    ----------
    ctx : ExperimentContext
    """
    return _run(ctx, study=not ctx.quick)


def _run(ctx: ExperimentContext, study: bool) -> ExperimentResult:
    res = ExperimentResult(name="flexure_fea", title=TITLE)
    try:
        import gmsh  # noqa: F401  (availability check)
        import skfem  # noqa: F401  (availability check)
    except (ImportError, OSError) as exc:
        res.notes = f"skipped: the finite-element check needs pip install 'stagectl[fea]' ({exc})"
        return res
    from .fea.compare import DEFAULT_MESH_SIZE

    p, _ = load_flexure()
    keep = ctx.out_dir is not None
    sizes = REFINEMENTS if study else (DEFAULT_MESH_SIZE,)
    rows, d = convergence(p, sizes, progress=lambda s: ctx.progress("fea: " + s), keep_last=keep)
    fields = d.pop("_fields", None)
    th, an = d["thesis_fea"], d["analytic"]
    for label, key, unit, tol in _ROWS:
        v, ref = d[key], th[key]
        res.rows.append(Row(f"{label}, FEA", ref, v, unit, f"within {tol:.0%}",
                            abs(v - ref) <= tol * abs(ref),
                            f"analytic {an[key]:.4g}"
                            + (f" ({an['with_stem'][key]:.4g} with the stem as a beam)"
                               if key in an["with_stem"] else "")
                            + (f"; {_NOTES[key]}" if key in _NOTES else "")))
    res.rows.append(Row("double four-bar / double parallelogram stiffness (Fig 6.5)",
                        "about 4", d["double_four_bar_stiffness_ratio"], "1", "", None,
                        f"analytic {an['double_four_bar_stiffness_ratio']:.3g}; DP "
                        f"{d['double_parallelogram_compliance_um_per_N']:.4g} um/N"))
    res.rows.append(Row("double parallelogram cross-axis error (Fig 6.5)",
                        th["double_parallelogram_cross_axis_pct"],
                        d["double_parallelogram_cross_axis_pct"], "%", "", None, ""))
    res.rows.append(Row("displacement loss d_iy -> d_oy (Fig 6.8)", th["displacement_loss_pct"],
                        d["displacement_loss_pct"], "%", "", None, ""))
    res.rows.append(Row("P-joint cross-axis error (Fig 6.3)", th["p_joint_cross_axis_pct"],
                        d["p_joint_cross_axis_pct"], "%", "", None,
                        "largest transverse motion of a block point"))
    res.rows.append(Row("output crosstalk (Fig 6.10)", "< 1", d["crosstalk_pct"], "%", "< 1",
                        d["crosstalk_pct"] < 1.0, f"analytic {an['crosstalk_pct']:.2g}"))
    for k, (f, ref) in enumerate(zip(d["mode_frequencies_hz"], th["mode_frequencies_hz"])):
        note = d["mode_shapes"][k]
        if k == 0:
            note += f"; analytic {an['mode_frequencies_hz'][0]:.1f} (calibrated m_p), " \
                    f"{an['mode_frequency_fea_masses_hz']:.1f} with the FEA geometry's masses"
        if k in (2, 3):
            note += "; " + _NOTES[f"mode{k + 1}"]
        res.rows.append(Row(f"mode {k + 1} (Fig 6.13)", ref, f, "Hz", "within 10%",
                            abs(f - ref) <= 0.10 * ref, note))
    res.values = {"fea": {k: v for k, v in d.items()
                          if k not in ("p_joint", "stage", "double_parallelogram")},
                  "stage": d["stage"], "p_joint": d["p_joint"],
                  "double_parallelogram": d["double_parallelogram"]}
    res.values["mesh_size_mm"] = d["mesh_size_mm"]
    res.values["convergence"] = rows
    if len(rows) >= 2:
        ch = _change(rows)
        res.values["convergence_change_pct"] = ch
        worst = max(ch, key=ch.get)
        res.rows.append(Row("largest change between the two finest meshes", None, ch[worst], "%",
                            "< 2", ch[worst] < 2.0, worst))
        res.notes = format_convergence(rows)
        sens = sensitivity(p, progress=lambda s: ctx.progress("fea: " + s))
        res.values["sensitivity"] = sens
        res.notes += "\n\n" + format_sensitivity(sens, 3.0)
    if keep:
        from .fea.plots import write_plots

        res.plots = write_plots(fields, ctx.out_dir)
    return res
