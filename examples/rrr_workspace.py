"""Workspace of a 3RRR compliant stage from your own Jacobian.

A compliant 3RRR stage whose PZT strokes are small against its links is
configuration-invariant: its pose ``(x, y, gamma)`` is a constant linear map of the
three actuator elongations, ``pose = J l`` with ``lower <= l <= upper``
(``sc.ConstantJacobianStage``).  Give it the Jacobian you measured or computed for
your own design (here: a made-up, slightly asymmetric design, in um/um and urad/um,
which are m/m and rad/m) and the stroke of your stacks, and read off

- the output ranges of the exact workspace (``sc.exact_workspace``: the image of the
  stroke box, a zonotope),
- the constant-rotation slice through the workspace centre (``sc.central_slice``)
  and the rotation of the largest slice (``sc.max_area_level``),
- the largest square and circle a tool point can follow at that rotation
  (``sc.largest_square``, ``sc.largest_circle``),

and compare them with the stage's bundled experimental Jacobian.  A cross-check
solves the inverse kinematics on the circle and just outside it.  (The workspace is
centrally symmetric, so its largest constant-rotation slice is the central one:
Brunn-Minkowski.)

Run ``python examples/rrr_workspace.py`` (``--help`` for options).
"""

from __future__ import annotations

import argparse

import numpy as np

import stagectl as sc

#: Your Jacobian: rows x [um/um], y [um/um], gamma [urad/um]; columns the three stacks.
MY_JACOBIAN = [[1.60, -2.90, 1.25],
               [-2.40, -0.10, 2.55],
               [-45.0, -47.0, -44.0]]


def summarise(stage) -> dict:
    """Workspace figures of one stage [SI]."""
    ws = sc.exact_workspace(stage)
    centre = sc.central_slice(stage)
    level, area = sc.max_area_level(stage)
    best = sc.constant_slice(stage, level)
    circle_c, radius = sc.largest_circle(best)
    square_c, side = sc.largest_square(best)
    return {"ranges": ws.ranges, "central_area_m2": centre.area,
            "central_width_m": centre.width, "central_height_m": centre.height,
            "best_level_rad": level, "best_area_m2": area, "circle_centre_m": circle_c,
            "circle_radius_m": radius, "square_side_m": side, "best_slice": best}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stroke", type=float, default=15e-6, help="PZT stroke of each stack [m]")
    ap.add_argument("--quick", action="store_true", help="(already fast)")
    args = ap.parse_args(argv)

    mine = sc.ConstantJacobianStage(np.array(MY_JACOBIAN), [0.0] * 3, [args.stroke] * 3,
                                    outputs=["x", "y", "gamma"], output_units=["m", "m", "rad"],
                                    inputs=["l1", "l2", "l3"], name="my 3RRR")
    p, _ = sc.load_rrr()
    J_exp = {j.name: j.value for j in p.jacobians}["experimental"]
    lower = [a.min for a in p.actuators]
    upper = [a.max for a in p.actuators]
    bundled = sc.ConstantJacobianStage(J_exp, lower, upper, outputs=["x", "y", "gamma"],
                                       output_units=["m", "m", "rad"], name="bundled experimental")
    stages = {"my design": mine, "bundled (measured J)": bundled}
    out = {name: summarise(st) for name, st in stages.items()}

    print(f"{'stage':22s} {'stroke':>7s} {'x range':>9s} {'y range':>9s} {'gamma range':>12s} "
          f"{'centre slice':>13s} {'best slice':>22s} {'circle d':>9s} {'square':>8s}")
    for name, o in out.items():
        st = stages[name]
        span = np.diff(o["ranges"], axis=1)[:, 0]
        print(f"{name:22s} {st.stroke[0] * 1e6:5.1f}um {span[0] * 1e6:7.2f}um {span[1] * 1e6:7.2f}um "
              f"{span[2] * 1e6:8.1f}urad {o['central_area_m2'] * 1e12:9.1f}um2 "
              f"{o['best_area_m2'] * 1e12:7.1f}um2 @ {o['best_level_rad'] * 1e6:6.1f}urad "
              f"{2 * o['circle_radius_m'] * 1e6:7.2f}um {o['square_side_m'] * 1e6:6.2f}um")

    # cross-check: the largest circle is reachable at its rotation, 2 % beyond it is not
    o = out["my design"]
    th = np.linspace(0, 2 * np.pi, 72, endpoint=False)
    ring = np.column_stack([np.cos(th), np.sin(th)])

    def poses(scale):
        xy = o["circle_centre_m"] + scale * o["circle_radius_m"] * ring
        return np.column_stack([xy, np.full(len(th), o["best_level_rad"])])

    inside = mine.reachable(poses(0.999))
    outside = mine.reachable(poses(1.02))
    sol = mine.inverse(poses(0.999))
    print(f"cross-check on my design: {int(np.sum(inside))}/{len(th)} points of the circle reachable "
          f"(inverse within limits: {int(np.sum(sol.within_limits))}), "
          f"{len(th) - int(np.sum(outside))}/{len(th)} leave the workspace at 1.02 x its radius")
    o["circle_points_reachable"] = int(np.sum(inside))
    o["beyond_points_reachable"] = int(np.sum(outside))
    return out


if __name__ == "__main__":
    results = main()
