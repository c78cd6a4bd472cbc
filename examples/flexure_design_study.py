"""Flexure XY stage design study: stiffness, first resonance, stroke and stress over the
hinge thickness.

The 4-PP compliant stage is driven by a PZT stack per axis.  Thinner right-circular
hinges make the stage softer: the PZT loses less of its stroke against the
stage's spring (``D = (D_nom k_p - f_pl) / (k_p + k_s)``) but the first resonance
falls and the hinge stress per micrometre of stroke changes.  This script sweeps the
minimum hinge thickness ``t`` about the model file's design (the other dimensions
held) and tabulates, for each design,

- the input stiffness ``k_s`` from the compliance-matrix model (``sc.stage_compliance``),
- the two natural frequencies of the Lagrange model (``sc.natural_frequencies``),
- the loaded PZT stroke, the largest hinge stress against the allowable stress and
  whether every design limit holds (``sc.design_check``).

Run ``python examples/flexure_design_study.py`` (``--help`` for options).
"""

from __future__ import annotations

import argparse

import numpy as np

import stagectl as sc


def study(p, thicknesses) -> list[dict]:
    """One row per hinge thickness [m]."""
    rows = []
    for t in thicknesses:
        q = p.with_dimensions(t=float(t))
        stage = sc.stage_compliance(q)
        f = sc.natural_frequencies(q)
        check = sc.design_check(q, stage)
        rows.append({"t_m": float(t), "input_stiffness_Npm": float(stage.input_stiffness),
                     "first_frequency_hz": float(f[0]), "stroke_m": float(check.stroke),
                     "stress_ratio": float(check.max_stress / check.allowable_stress),
                     "feasible": bool(check.feasible),
                     "violated": list(check.violated)})
    return rows


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lo", type=float, default=0.7, help="smallest t, relative to the design")
    ap.add_argument("--hi", type=float, default=1.5, help="largest t, relative to the design")
    ap.add_argument("--points", type=int, default=9, help="number of designs")
    ap.add_argument("--quick", action="store_true", help="5 designs")
    ap.add_argument("--plot", help="save stiffness/frequency/stroke against t to this file")
    args = ap.parse_args(argv)
    if args.quick:
        args.points = 5

    p, model = sc.load_flexure()
    t0 = p.geometry.t
    rows = study(p, np.linspace(args.lo, args.hi, args.points) * t0)
    print(f"{model}\nhinge radius r = {p.geometry.r * 1e3:.2f} mm, design t = {t0 * 1e3:.3f} mm, "
          f"l1 = {p.geometry.l1 * 1e3:.1f} mm, l2 = {p.geometry.l2 * 1e3:.1f} mm (held)")
    print(f"{'t [mm]':>7s} {'k_s [N/um]':>11s} {'f1 [Hz]':>8s} {'stroke [um]':>12s} "
          f"{'stress/allow':>13s}  limits")
    for r in rows:
        print(f"{r['t_m'] * 1e3:7.3f} {r['input_stiffness_Npm'] / 1e6:11.3f} "
              f"{r['first_frequency_hz']:8.1f} {r['stroke_m'] * 1e6:12.2f} "
              f"{r['stress_ratio']:13.3f}  "
              f"{'ok' if r['feasible'] else 'violated: ' + ', '.join(r['violated'])}")
    k = np.array([r["input_stiffness_Npm"] for r in rows])
    f = np.array([r["first_frequency_hz"] for r in rows])
    ok = [r for r in rows if r["feasible"]]
    best = max(ok, key=lambda r: r["first_frequency_hz"]) if ok else None
    print(f"stiffness grows {k[-1] / k[0]:.2f}x and f1 {f[-1] / f[0]:.2f}x over the sweep "
          f"(f ~ sqrt(k/m): {np.sqrt(k[-1] / k[0]):.2f}x at an unchanged mass)")
    if best:
        print(f"stiffest design meeting every limit: t = {best['t_m'] * 1e3:.3f} mm, "
              f"f1 = {best['first_frequency_hz']:.1f} Hz, stroke {best['stroke_m'] * 1e6:.2f} um")
    else:
        print("no design of the sweep meets every limit")

    if args.plot:
        import matplotlib.pyplot as plt

        tt = [r["t_m"] * 1e3 for r in rows]
        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(6, 6))
        axes[0].plot(tt, k / 1e6, "o-")
        axes[0].set_ylabel("k_s [N/µm]")
        axes[1].plot(tt, f, "o-")
        axes[1].set_ylabel("f1 [Hz]")
        axes[2].plot(tt, [r["stroke_m"] * 1e6 for r in rows], "o-")
        axes[2].set_ylabel("stroke [µm]")
        axes[2].set_xlabel(f"hinge thickness t [mm] (r = {p.geometry.r * 1e3:.2f} mm held)")
        for a in axes:
            a.grid(True, alpha=0.3)
        fig.savefig(args.plot, dpi=120)
        plt.close(fig)
    return {"rows": rows, "design_t_m": t0}


if __name__ == "__main__":
    results = main()
