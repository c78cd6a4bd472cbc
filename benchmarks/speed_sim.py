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
- C reference: the same loop in plain C (``speed_sim_ref.c``, sizes as compile-time
  constants), compiled with ``gcc -O3`` (or ``cc``) in a temporary folder at benchmark
  time and fed the same matrices; its trajectory is compared with stagectl's sample by
  sample.  Skipped, with a message, when no C compiler is found.  ns per substep =
  best-of-N time of one 0.2 s run / (ticks x substeps), for the C loop, for
  ``simulate()`` (the whole call), for its compiled loop alone and per run of a batch
  of 8; timed on the calling thread's CPU clock on both sides (a shared machine
  preempts long calls; wall-clock figures are reported beside them).
- batch throughput: runs per second of a perturbed batch on one thread and on every
  core (``simulate(..., threads=)``), best of interleaved repeats; the tables must be
  identical.

The machine may be shared: every comparison is measured in this run, best of N.

Run ``python benchmarks/speed_sim.py`` for a table, ``--json`` for one JSON object.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import tempfile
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
from stagectl.sim import _simulate as _sim_module  # noqa: E402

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


def _timed_both(fn) -> tuple[float, float]:
    """Wall time and CPU time of this thread (which excludes the time the scheduler gives
    to other processes on a shared machine) of one call [s]."""
    t0, c0 = time.perf_counter(), time.thread_time()
    fn()
    return time.perf_counter() - t0, time.thread_time() - c0


C_SOURCE = Path(__file__).with_name("speed_sim_ref.c")


def c_reference(plant, loop, nt: int, reps: int, ctx) -> dict | None:
    """Compile and run the C loop; ``None`` (with a message) without a C compiler."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        ctx.progress("no C compiler (gcc/cc) found: C reference skipped")
        return None
    Ad, Bd = (a[0] for a in plant.discretize(TC / SUBSTEPS))
    fr, fin, fvel = plant.friction_arrays()
    C = plant.C[0]
    Cv, Bf, Bu = C[fvel], Bd[:, fin], Bd[:, plant.input_index("u_cmd")]
    W = Cv @ Bf
    lo, hi = plant.input_limits["u_cmd"]
    loop.reset()
    # the C file reads the PID's parameter and state arrays in their layout: a layout it
    # does not know would misread them (sizes as in speed_sim_ref.c)
    if (loop.pid.params.size, loop.pid.state.size) != (12, 6):
        raise RuntimeError(f"speed_sim_ref.c reads 12 PID parameters and 6 states; the PID "
                           f"has {loop.pid.params.size} and {loop.pid.state.size}: update it")
    n, nf, ny = Ad.shape[0], len(fin), C.shape[0]
    with tempfile.TemporaryDirectory(prefix="stagectl-cref-") as d:
        exe, fin_, fout = (os.path.join(d, f) for f in ("ref", "in.bin", "out.bin"))
        np.concatenate([[nt, SUBSTEPS, reps, 0], Ad.ravel(), Bu, Bf.ravel(), C.ravel(),
                        Cv.ravel(), W.ravel(), fr[0].ravel(), loop.pid.params, loop.pid.state,
                        [plant.quantization["pos_table"], lo, hi, STEP]]).astype(float).tofile(fin_)
        try:
            subprocess.run([cc, "-O3", f"-DN={n}", f"-DNF={nf}", f"-DNY={ny}",
                            f"-DIMEAS={plant.output_index('pos_table')}", "-o", exe, str(C_SOURCE),
                            "-lm"], check=True, capture_output=True, text=True)
        except (OSError, subprocess.CalledProcessError) as exc:
            ctx.progress(f"C reference skipped: {cc} failed ({getattr(exc, 'stderr', exc)})")
            return None
        best = best_cpu = np.inf
        for _ in range(3):                      # a few launches: the least disturbed one
            subprocess.run([exe, fin_, fout], check=True)
            o = np.fromfile(fout)
            best, best_cpu = min(best, o[0]), min(best_cpu, o[1])
            out = o[1:]
    y = out[1:1 + nt * ny].reshape(nt, ny)
    off = 1 + nt * ny
    return {"s": float(best), "cpu_s": float(best_cpu), "compiler": cc,
            "pos": y[:, plant.output_index("pos_table")],
            "u": out[off + nt:off + 2 * nt], "x": out[off + 2 * nt:].reshape(nt, n)}


def compiled_loop_call(plant, loop, t_final):
    """The compiled loop of one ``simulate`` call, as a function to time on its own."""
    captured = {}
    original = _sim_module.kernels

    def capture(*shape):
        run_batch = original(*shape)

        def call(*args):
            captured["args"] = args
            return run_batch(*args)
        captured["fn"] = run_batch
        return call
    _sim_module.kernels = capture
    try:
        simulate(plant, loop, t_final, substeps=SUBSTEPS)
    finally:
        _sim_module.kernels = original
    return lambda: captured["fn"](*captured["args"])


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

    # ---- ns per substep: C reference, simulate(), the compiled loop alone ------------------
    nsub = T.size * SUBSTEPS
    reps = 10 if ctx.quick else 30
    cref = c_reference(plant, make_loop(), T.size, reps, ctx)
    kernel_only = compiled_loop_call(plant, loop, T_FINAL)
    # per run inside a batch: 8 perturbed plants in one call, one thread
    small = vcm_sampled_plant(dataclasses.replace(p, **{k: v[:8] for k, v in draws.items()}), "x")
    simulate(small, make_loop(), T_FINAL, substeps=SUBSTEPS, record_states=False, threads=1)
    best = {k: [np.inf, np.inf] for k in ("stagectl", "kernel", "batch_run")}
    calls = {"stagectl": lambda: simulate(plant, loop, T_FINAL, substeps=SUBSTEPS),
             "kernel": kernel_only,
             "batch_run": lambda: simulate(small, make_loop(), T_FINAL, substeps=SUBSTEPS,
                                           record_states=False, threads=1)}
    for _ in range(reps):                        # interleaved, best of N
        for k, fn in calls.items():
            w, c = _timed_both(fn)
            per = 8 if k == "batch_run" else 1
            best[k] = [min(best[k][0], w / per), min(best[k][1], c / per)]
    if cref:                                     # the C loop again, after the stagectl timings
        again = c_reference(plant, make_loop(), T.size, reps, ctx)
        cref["s"], cref["cpu_s"] = min(cref["s"], again["s"]), min(cref["cpu_s"], again["cpu_s"])
    # headline figures from CPU time (both sides measured the same way); wall time beside
    ns = {k: v[1] / nsub * 1e9 for k, v in best.items()}
    ns_wall = {k: v[0] / nsub * 1e9 for k, v in best.items()}
    c_ns = cref["cpu_s"] / nsub * 1e9 if cref else None
    c_ns_wall = cref["s"] / nsub * 1e9 if cref else None
    if cref:
        c_same = bool(np.array_equal(cref["pos"], res["pos_table"])
                      and np.array_equal(cref["u"], res["u_cmd"])
                      and np.array_equal(cref["x"], np.column_stack(
                          [res.states[k] for k in plant.state_names])))
        c_diff = float(np.max(np.abs(cref["pos"] - res["pos_table"])))
        ctx.progress(f"C {c_ns:.1f} ns/substep, stagectl {ns['stagectl']:.1f} (loop alone "
                     f"{ns['kernel']:.1f}), per run in a batch {ns['batch_run']:.1f}")

    # ---- batch throughput on one thread and on every core -----------------------------------
    nthr = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    n_tp = 40 if ctx.quick else 200
    tp_plant = vcm_sampled_plant(dataclasses.replace(p, **{k: v[:n_tp] for k, v in draws.items()}), "x")
    tp_plant.discretize(TC / SUBSTEPS)
    best = {1: np.inf, nthr: np.inf}
    cpu = {1: np.inf, nthr: np.inf}          # CPU time of the process at the best wall time
    tables = {}
    for _ in range(3 if ctx.quick else 5):
        for th in (1, nthr):
            t0, c0 = time.perf_counter(), time.process_time()
            r = simulate(tp_plant, make_loop(), T_FINAL, substeps=SUBSTEPS, record_states=False,
                         threads=th)
            wall = time.perf_counter() - t0
            if wall < best[th]:
                best[th], cpu[th] = wall, time.process_time() - c0
            tables[th] = r["pos_table"]
    rps1, rpsn = n_tp / best[1], n_tp / best[nthr]
    batch_same = bool(np.array_equal(tables[1], tables[nthr]))
    ctx.progress(f"batch of {n_tp}: {rps1:.0f} runs/s on 1 thread, {rpsn:.0f} on {nthr} "
                 f"(CPU/wall {cpu[1] / best[1]:.2f} and {cpu[nthr] / best[nthr]:.2f})")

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
        Row("stagectl simulate(), ns per substep (whole call; CPU, best of N)", None,
            ns["stagectl"], "ns", note=f"wall {ns_wall['stagectl']:.1f}"),
        Row("stagectl compiled loop alone, ns per substep", None, ns["kernel"], "ns",
            note=f"wall {ns_wall['kernel']:.1f}"),
        Row("stagectl per run in a batch of 8, ns per substep", None, ns["batch_run"], "ns",
            note=f"wall {ns_wall['batch_run']:.1f}"),
    ]
    values = {"stagectl_s": stagectl_s, "stagectl_first_call_s": first_call_s,
              "python_control_s": python_control_s, "ratio": ratio,
              "max_difference_m": max_diff, f"batch_{n_batch}_s": batch_s,
              "batch_size": n_batch, "ticks": int(T.size), "substeps": SUBSTEPS,
              "stagectl_ns_per_substep": ns["stagectl"],
              "stagectl_loop_ns_per_substep": ns["kernel"],
              "stagectl_batch_run_ns_per_substep": ns["batch_run"],
              "c_ns_per_substep": c_ns, "c_compiler": cref["compiler"] if cref else None,
              "stagectl_ns_per_substep_wall": ns_wall["stagectl"],
              "stagectl_loop_ns_per_substep_wall": ns_wall["kernel"],
              "stagectl_batch_run_ns_per_substep_wall": ns_wall["batch_run"],
              "c_ns_per_substep_wall": c_ns_wall, "ns_per_substep_clock": "thread CPU time",
              "batch_runs_per_s_1core": rps1, "batch_runs_per_s_all": rpsn,
              "batch_threads_all": nthr, "batch_throughput_size": n_tp,
              "batch_all_over_1core": rpsn / rps1, "batch_threads_identical": batch_same,
              # cores this process actually got (CPU time / wall time): on a machine busy
              # with other work the all-core figure cannot exceed this share
              "batch_cpu_per_wall_1core": cpu[1] / best[1],
              "batch_cpu_per_wall_all": cpu[nthr] / best[nthr],
              "batch_cpu_ms_per_run_1core": cpu[1] / n_tp * 1e3,
              "batch_cpu_ms_per_run_all": cpu[nthr] / n_tp * 1e3}
    if cref:
        rs, rk, rb = ns["stagectl"] / c_ns, ns["kernel"] / c_ns, ns["batch_run"] / c_ns
        rows += [
            Row(f"C reference ({Path(cref['compiler']).name} -O3), ns per substep", None, c_ns, "ns",
                note=f"wall {c_ns_wall:.1f}"),
            Row("stagectl simulate() / C", None, rs, "x", "<= 1.5", rs <= 1.5),
            Row("stagectl compiled loop / C", None, rk, "x", "<= 1.5", rk <= 1.5),
            Row("stagectl per run in a batch / C", None, rb, "x", "<= 1.5", rb <= 1.5),
            Row("C and stagectl trajectories identical (position, drive, states)", None,
                float(c_same), "", "== 1", c_same),
        ]
        values.update({"stagectl_over_c": rs, "stagectl_loop_over_c": rk,
                       "stagectl_batch_run_over_c": rb, "c_trajectory_identical": c_same,
                       "c_max_difference_m": c_diff})
    else:
        values.update({"stagectl_over_c": None, "c_trajectory_identical": None})
    speedup = rpsn / rps1
    rows += [
        Row(f"batch of {n_tp}, runs per second on 1 thread (best of repeats)", None, rps1, "1/s"),
        Row(f"batch of {n_tp}, runs per second on {nthr} threads", None, rpsn, "1/s"),
        Row("all cores / one core (target on 2 cores)", None, speedup, "x",
            ">= 1.7" if nthr == 2 else "", (speedup >= 1.7) if nthr == 2 else None),
        Row("batch table identical on 1 and all threads", None, float(batch_same), "", "== 1",
            batch_same),
        Row(f"cores obtained (CPU time / wall) on 1 and on {nthr} threads", None,
            f"{cpu[1] / best[1]:.2f} / {cpu[nthr] / best[nthr]:.2f}", ""),
        Row(f"CPU time per run on 1 and on {nthr} threads", None,
            f"{cpu[1] / n_tp * 1e3:.3f} / {cpu[nthr] / n_tp * 1e3:.3f}", "ms"),
    ]
    if n_batch != 1000:
        values["batch_1000_s"] = None
    return ExperimentResult("speed_sim", "Simulator speed: stagectl vs python-control "
                            "(VCM X, PID 10 kHz, friction, quantisation, 0.2 s)", rows, values)


if __name__ == "__main__":
    sys.exit(benchmark_main(run, description=__doc__.splitlines()[0]))
