"""``stagectl plant NAME``: state names, poles, DC gains and model source of any stage."""

from __future__ import annotations

import argparse

import numpy as np

from ..errors import StagectlInputError
from ._common import print_json

__all__ = ["register", "describe"]


def register(sub) -> None:
    p = sub.add_parser("plant", help="describe a stage's plant model (states, poles, DC gain, source)",
                       description="Describe a stage's plant: signal names, poles, DC gains, "
                                   "model source.  Stages: vcm-x, vcm-y, rrr, flexure-xy, "
                                   "pzt-xy and any registered with STAGECTL_STAGES.")
    p.add_argument("name", metavar="STAGE", help="which stage, e.g. vcm-x")
    p.add_argument("--model", metavar="FILE", help="model file instead of the stage's bundled one")
    p.add_argument("--drive", action="store_true",
                   help="VCM stages: include the PWM driver (eq 20): input u_cmd")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def describe(name: str, model: str | None = None, drive: bool = False) -> dict:
    """The facts ``stagectl plant`` prints, as a dict (SI units).

    Parameters
    ----------
    name : str
        Registered stage name (``vcm-x``, ``rrr``, ...).
    model : str, optional
        Model file; the stage's bundled one when None.
    drive : bool
        VCM stages only: the axis behind the PWM driver.

    Returns
    -------
    dict
    """
    from ..plants import dc_gains, plant_summary
    from ..stages import get_stage

    stage = get_stage(name)
    params, mf = stage.load(model)
    if drive:
        if not name.startswith("vcm-"):
            raise StagectlInputError(f"--drive applies to the VCM stages only, not '{name}'")
        from ..stages.vcm_xy.plants import vcm_axis_with_drive

        sys = vcm_axis_with_drive(params, name[-1])
    else:
        sys = stage.plant(params)
    extra = stage.describe(sys) if stage.describe else {"dc_gain": dc_gains(sys)}
    return {
        "plant": name,
        "title": stage.title,
        **plant_summary(sys),
        **extra,
        "model_file": str(mf.path),
        "model_source": mf.meta.get("reference", ""),
        "assumed_parameters": sorted(k for k, e in mf.entries.items() if e.assumed),
    }


def run(args: argparse.Namespace) -> int:
    d = describe(args.name, args.model, args.drive)
    if args.json:
        print_json(d)
        return 0
    print(f"{d['plant']}: {d['title']}  ({d['system']}; {d['model_file']})")
    print(f"source: {d['model_source']}")
    print(f"states:  {', '.join(d['states']) or '(none: static)'}")
    print(f"inputs:  {', '.join(d['inputs'])}")
    print(f"outputs: {', '.join(d['outputs'])}")
    if d["poles"]:
        print("poles [1/s]:")
    for re, im in d["poles"]:
        print(f"  {re:12.3f} {'+' if im >= 0 else '-'} {abs(im):10.3f}j   ({np.hypot(re, im) / (2 * np.pi):9.2f} Hz)")
    print("DC gains:")
    for k, v in d["dc_gain"].items():
        print(f"  {k:16s} {v:.6g}")
    print(f"assumed (not in the paper): {', '.join(d['assumed_parameters']) or 'none'}")
    return 0
