"""Speed of the sampled-data simulator against python-control, measured in one run.

The loop: the VCM X axis behind its PWM driver (Wang et al. 2014), Stribeck friction
on coil and table, 0.5 µm encoder quantisation, a discrete PID position loop at
10 kHz with output limits, a 2 mm step over 0.2 s.

- stagectl: :func:`stagectl.sim.simulate` (compiled loop, 4 exact substeps per tick).
- python-control: the same loop as one discrete-time ``control.nlsys`` at the same
  fixed step (10 kHz), written as a python-control user would, in numpy: its update
  function propagates the same exact substep matrices, applies the same stick/slip
  friction rule (an independent numpy implementation, below), the quantiser and the
  PID law, and ``control.input_output_response`` simulates it.  The largest
  difference between the two trajectories cross-checks the compiled kernel.
- batch: 1000 Monte Carlo draws of the plant parameters (masses, stiffness, damping,
  friction ±10 % (1 sigma), seeded), one ``simulate`` call.

Run ``python benchmarks/speed_sim.py`` for a table, ``--json`` for one JSON object.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import control as ct  # noqa: E402
import numpy as np  # noqa: E402

from stagectl.control.pid import DiscretePID, PIDController  # noqa: E402
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.plants import vcm_sampled_plant  # noqa: E402
from stagectl.report import ExperimentContext, ExperimentResult, Row, benchmark_main  # noqa: E402
from stagectl.sim import simulate  # noqa: E402

TC = 1e-4          # 10 kHz position loop
T_FINAL = 0.2
SUBSTEPS = 4
STEP = 2e-3


def make_loop():
    # ~30 rad/s crossover on the back-EMF-damped axis; 0.9 % overshoot on the 2 mm step
    pid = DiscretePID(1e4, 5e4, 30.0, dt=TC, tf=2e-4, u_min=-48.0, u_max=48.0)
    return PIDController(pid, measure="pos_table", drive="u_cmd", reference=STEP)


def _friction_numpy(v0, vfree, W, fr):
    """Independent numpy version of the per-substep stick/slip friction rule."""
    Fc, Fst, vs = fr[:, 0], fr[:, 1], fr[:, 2]
    mag = lambda v: Fc + (Fst - Fc) * np.exp(-(v / vs) ** 2)  # noqa: E731
    moving = np.abs(v0) > 1e-9
    f = np.where(moving, -np.sign(v0) * mag(np.abs(v0)), 0.0)
    for _ in range(3):
        for j in range(len(f)):
            vw = vfree[j] + W[j] @ f - W[j, j] * f[j]
            if moving[j]:
                fs = -np.sign(v0[j]) * mag(abs(v0[j]))[j]
                if (vw + W[j, j] * fs) * v0[j] > 0:
                    f[j] = fs
                    continue
                fmax = max(Fst[j], mag(abs(v0[j]))[j])
            else:
                fmax = Fst[j]
            f0 = -vw / W[j, j]
            f[j] = f0 if abs(f0) <= fmax else -np.sign(vw) * fmax
    return f


def python_control_equivalent(plant, loop):
    """The same closed loop as a discrete-time python-control nonlinear system (numpy)."""
    Ad, Bd = (a[0] for a in plant.discretize(TC / SUBSTEPS))
    fr, fin, fvel = plant.friction_arrays()
    fr = fr[0]
    C = plant.C[0]
    ip = plant.output_index("pos_table")
    Cv, Bf, Bu = C[fvel], Bd[:, fin], Bd[:, plant.input_index("u_cmd")]
    W = Cv @ Bf
    lo, hi = plant.input_limits["u_cmd"]
    q = plant.quantization["pos_table"]
    n = plant.nstates
    kp, ki, kd, tf = (loop.pid.params[i] for i in range(4))

    def updfcn(t, x, u, params):
        xp, (integ, dfilt, ed_prev) = x[:n], x[n:]
        y = np.round((C[ip] @ xp) / q) * q
        e = u[0] - y
        d = (tf * dfilt + kd * (-y - ed_prev)) / (tf + TC)
        uu = kp * e + integ + d
        uc = min(max(uu, lo), hi)
        if not ((uu > hi and e > 0) or (uu < lo and e < 0)):        # clamping anti-windup
            integ = integ + TC * ki * e
        for _ in range(SUBSTEPS):
            xn = Ad @ xp + Bu * uc
            f = _friction_numpy(Cv @ xp, Cv @ xn, W, fr)
            xp = xn + Bf @ f
        return np.concatenate([xp, [integ, d, -y]])

    def outfcn(t, x, u, params):
        return C[ip] @ x[:n]

    sys = ct.nlsys(updfcn, outfcn, inputs=["r"], outputs=["pos_table"], states=n + 3,
                   dt=TC, name="vcm_x_pid")
    return sys, np.zeros(n + 3)


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def run(ctx: ExperimentContext) -> ExperimentResult:
    p, _ = load_vcm()
    plant = vcm_sampled_plant(p, "x")
    loop = make_loop()

    t0 = time.perf_counter()
    res = simulate(plant, loop, T_FINAL, substeps=SUBSTEPS)
    first_call_s = time.perf_counter() - t0          # includes numba compilation
    # best of repeated runs for both (the least disturbed by other load on the machine)
    stagectl_s = min(_timed(lambda: simulate(plant, loop, T_FINAL, substeps=SUBSTEPS))
                     for _ in range(20))
    ctx.progress(f"stagectl: {stagectl_s * 1e3:.2f} ms per run")

    sys, x0 = python_control_equivalent(plant, loop)
    T = res.t
    out = {}
    python_control_s = min(_timed(lambda: out.update(
        pc=ct.input_output_response(sys, T, np.full(T.shape, STEP), x0))) for _ in range(3))
    pc = out["pc"]
    ctx.progress(f"python-control: {python_control_s:.3f} s per run")
    max_diff = float(np.max(np.abs(np.ravel(pc.outputs) - res["pos_table"])))

    n_batch = 100 if ctx.quick else 1000
    rng = np.random.default_rng(ctx.seed)
    draws = {k: getattr(p, k) * (1 + 0.1 * rng.standard_normal(n_batch))
             for k in ("Mr", "M3", "C1", "K1", "mu", "Fc", "Fst")}
    pb = dataclasses.replace(p, **draws)
    t0 = time.perf_counter()
    batch = simulate(vcm_sampled_plant(pb, "x"), make_loop(), T_FINAL, substeps=SUBSTEPS,
                     record_states=False)
    batch_s = time.perf_counter() - t0
    final = batch["pos_table"][:, -1]
    ctx.progress(f"batch of {n_batch}: {batch_s:.2f} s")

    ratio = python_control_s / stagectl_s
    rows = [
        Row("stagectl, one 0.2 s run (after compilation, best of 20)", None, stagectl_s * 1e3, "ms"),
        Row("stagectl, first call (numba compilation included)", None, first_call_s, "s"),
        Row("python-control input_output_response, same loop (best of 3)", None,
            python_control_s * 1e3, "ms"),
        Row("speed ratio python-control / stagectl", None, ratio, "x", ">= 50", ratio >= 50),
        Row("largest trajectory difference", None, max_diff * 1e6, "µm", "<= 0.5", max_diff <= 0.5e-6),
        Row(f"batch of {n_batch} perturbed runs", None, batch_s, "s",
            "< 10" if n_batch == 1000 else "", (batch_s < 10) if n_batch == 1000 else None),
        Row("batch: spread of final position (max-min)", None, float(np.ptp(final)) * 1e6, "µm"),
    ]
    values = {"stagectl_s": stagectl_s, "stagectl_first_call_s": first_call_s,
              "python_control_s": python_control_s, "ratio": ratio,
              "max_difference_m": max_diff, f"batch_{n_batch}_s": batch_s,
              "batch_size": n_batch, "ticks": int(T.size), "substeps": SUBSTEPS}
    if n_batch != 1000:
        values["batch_1000_s"] = None
    return ExperimentResult("speed_sim", "Simulator speed: stagectl vs python-control "
                            "(VCM X, PID 10 kHz, friction, quantisation, 0.2 s)", rows, values)


if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
