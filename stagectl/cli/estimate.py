"""``stagectl estimate``: velocity and disturbance estimation on a simulated VCM axis.

The axis follows the 2 mm step profile or the 16 mm circle (50 mm/s) under the
cascade; the stationary Kalman filter of the in-loop observer (X: rigid body, Y: the
plant-model form with the coil and fin; a random-walk disturbance force) filters the
0.5 um encoder at the servo rate.  Prints the velocity RMS error of the filter and of
the backward difference (same run), the disturbance RMS error, the NIS of the record
and the NEES / NIS of a linear-Gaussian Monte Carlo check on the filter's own model,
each with its 95 % chi-square interval.
"""

from __future__ import annotations

import argparse

from ._common import count_type, print_json, seed_int, timed

__all__ = ["register", "run"]

#: Noise intensities of the estimation filter (tuned for the velocity estimate on X:
#: the loop's observer uses the faster [control] disturbance_psd)
DISTURBANCE_PSD = 1e3
FORCE_PSD = 1e-3


def _psd(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"'{text}' must be a finite variance >= 0")
    if v > 1e12 or 0 < v < 1e-12:
        raise argparse.ArgumentTypeError(f"'{text}' is outside the limits 1e-12 to 1e12 (or 0): "
                                         "the observer's Riccati equation is not solvable "
                                         "in floating point beyond them")
    return v


def register(sub) -> None:
    p = sub.add_parser("estimate", help="velocity / disturbance estimation errors and NEES/NIS "
                                        "of the VCM observer",
                       description=__doc__.split("\n\n")[1].replace("\n", " "))
    p.add_argument("--axis", choices=("x", "y"), required=True, help="axis to simulate")
    p.add_argument("--trajectory", choices=("step", "circle"), default="step",
                   help="2 mm step profile (default) or 16 mm circle at 50 mm/s")
    p.add_argument("--model", metavar="TOML", help="VCM model file (default: bundled vcm_xy.toml)")
    p.add_argument("--disturbance-psd", type=_psd, default=DISTURBANCE_PSD, metavar="N^2/s",
                   help=f"intensity of the disturbance force's rate (default {DISTURBANCE_PSD:g})")
    p.add_argument("--force-psd", type=_psd, default=FORCE_PSD, metavar="N^2*s",
                   help=f"intensity of the white force noise (default {FORCE_PSD:g})")
    p.add_argument("--runs", type=count_type(5000, "each run is a Monte Carlo record"),
                   default=40,
                   help="Monte Carlo runs of the linear-Gaussian check (default 40)")
    p.add_argument("--seed", type=seed_int, default=1, help="seed of the Monte Carlo check")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    p.set_defaults(func=run)


def _consistency(mean: float, lo: float, hi: float) -> str:
    """What a normalised squared error's mean outside its 95 % interval says (empty
    inside it)."""
    if mean < lo:
        return ("  below: the filter's covariance is larger than its errors (the noise "
                "it assumes exceeds the record's)")
    if mean > hi:
        return ("  above: the errors are larger than the filter's covariance (the record "
                "has noise or dynamics the filter's model lacks)")
    return ""


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from ..stages.vcm_xy.cascade import CascadeDesign, CascadeGains
    from ..errors import StagectlInputError
    from ..stages.vcm_xy.experiments.estimate import estimation_run
    from ..stages.vcm_xy.params import load_vcm

    if args.disturbance_psd == 0 and args.force_psd == 0:
        raise StagectlInputError("--disturbance-psd and --force-psd must not both be 0")
    params, _ = load_vcm(args.model)
    design = CascadeDesign.from_model(args.model)
    g = dataclasses.replace(CascadeGains.design_rule(params, args.axis, design),
                            velocity_estimator="kf", disturbance_psd=args.disturbance_psd,
                            force_psd=args.force_psd)
    with timed(f"simulating the {args.trajectory} and {args.runs} Monte Carlo runs"):
        out = estimation_run(params, args.axis, args.trajectory, gains=g, seed=args.seed,
                             mc_runs=args.runs)
    if args.json:
        print_json(out)
        return 0
    lo, hi = out["nees_bounds"]
    print(f"{args.axis.upper()} axis, {args.trajectory}: estimation at "
          f"{out['sample_rate_Hz'] / 1e3:g} kHz, {out['encoder_resolution_m'] * 1e6:g} um encoder "
          f"({out['observer']['form']} observer)")
    print(f"  velocity RMS error, Kalman filter     {out['velocity_rms_error_kf'] * 1e3:9.4f} mm/s")
    print(f"  velocity RMS error, backward diff.    {out['velocity_rms_error_diff'] * 1e3:9.4f} mm/s "
          f"(x{out['velocity_error_ratio_diff_over_kf']:.1f})")
    print(f"  disturbance RMS error                 {out['disturbance_rms_error_N']:9.3f} N")
    nlo, nhi = out["nis_bounds"]
    print(f"  NIS mean on the record                {out['nis_mean']:9.3f}   (95 % interval "
          f"{nlo:.3f}-{nhi:.3f}){_consistency(out['nis_mean'], nlo, nhi)}")
    print(f"  NEES mean, linear-Gaussian check      {out['nees_mean']:9.3f}   (95 % interval "
          f"{lo:.3f}-{hi:.3f}, {out['monte_carlo_runs']} runs)"
          f"{_consistency(out['nees_mean'], lo, hi)}")
    return 0
