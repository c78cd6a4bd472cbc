"""Sampled-data closed-loop simulation: continuous plant, discrete controllers."""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from ..control.protocol import check_controller
from ..errors import StagectlInputError
from ._kernel import advance, kernels, measure
from ._plant import SampledPlant
from ._result import SimulationResult

__all__ = ["CompiledController", "simulate", "check_run_size"]


@dataclass
class CompiledController:
    """A controller in the form the compiled simulation loop runs.

    Attributes
    ----------
    kernel : numba dispatcher
        ``kernel(k, t, y, ref_row, state, params, u)``: tick ``k`` at time ``t``,
        measured outputs ``y``, this tick's reference row; updates ``state`` and
        writes the plant inputs (first ``len(outputs)`` entries of ``u``) and any
        extra reported signals (the rest of ``u``).
    params : ndarray
        ``(np,)`` or batched ``(nb, np)`` parameters [SI, the kernel's layout].
    state : ndarray
        ``(ns,)`` or ``(nb, ns)`` initial state [SI, the kernel's layout].
    ref : ndarray
        ``(nt, nr)`` or ``(nb, nt, nr)`` reference samples at the ticks [SI].
    """

    kernel: Callable
    params: np.ndarray
    state: np.ndarray
    ref: np.ndarray


#: Largest simulation accepted: recorded floats and plant substeps (about 4 GiB of
#: records, or an hour of compiled run time at ~0.2 us per substep).
MAX_RECORDED_FLOATS = 5e8
MAX_SUBSTEPS = 2e10


def check_run_size(t_final: float, dt: float, substeps: int = 4, nb: int = 1, n: int = 8,
                   record_states: bool = True) -> None:
    """Refuse, before any work, a run that cannot fit in memory or time.

    Parameters
    ----------
    t_final : float
        Simulated time [s].
    dt : float
        Controller tick [s].
    substeps : int
        Plant substeps per tick.
    nb : int
        Runs in the batch.
    n : int
        Plant states.
    record_states : bool
        Whether the state trajectory is kept.

    Raises
    ------
    StagectlInputError
        With the size of the work and the limits.
    """
    ticks = t_final / dt + 1
    floats = nb * ticks * (n * record_states + 16)
    if floats > MAX_RECORDED_FLOATS or ticks * substeps * nb > MAX_SUBSTEPS:
        raise StagectlInputError(
            f"t_final = {t_final:g} s at dt = {dt:g} s is {ticks:.3g} ticks x {nb} runs: "
            f"about {floats * 8 / 2**30:.3g} GiB of records and {ticks * substeps * nb:.3g} "
            f"substeps, beyond the limits ({MAX_RECORDED_FLOATS * 8 / 2**30:.3g} GiB, "
            f"{MAX_SUBSTEPS:.3g} substeps); shorten the run")


def _threads(threads: int | None) -> int:
    if threads is None:
        try:
            return len(os.sched_getaffinity(0))
        except AttributeError:                      # not on Linux
            return os.cpu_count() or 1
    if not (isinstance(threads, (int, np.integer)) and threads >= 1):
        raise StagectlInputError(f"threads={threads} must be a whole number >= 1")
    return int(threads)


def _batch3(a):
    a = np.ascontiguousarray(a, dtype=float)
    return a[None] if a.ndim == 2 else a


def simulate(plant: SampledPlant, controller, t_final: float, *, substeps: int = 4,
             x0=None, rng: np.random.Generator | None = None,
             disturbances: Mapping[str, float | Callable | np.ndarray] | None = None,
             record_states: bool = True, compiled: bool | None = None,
             threads: int | None = None) -> SimulationResult:
    """Simulate a continuous plant under a discrete controller.

    The plant's linear part is discretised exactly (matrix exponential) over a
    substep ``h = controller.dt / substeps``; controller outputs are held (zero-order
    hold) over each controller period; friction is held over each substep with the
    stick/slip rule of :mod:`stagectl.sim._kernel`.  Multi-rate controllers tick at
    their fastest rate and run their slow loops every N ticks.

    Parameters
    ----------
    plant : SampledPlant
        The plant; a batched plant runs all its variants in one compiled loop.
    controller : object
        Follows the controller protocol: ``dt``, ``inputs`` (measured plant outputs),
        ``outputs`` (driven plant inputs), optional ``signals`` (extra reported
        names), ``reset()``, ``step(t, y) -> u``, optional ``compile(t_ticks)``.
    t_final : float
        Simulated time [s]; ticks at ``0, dt, ..., t_final``.
    substeps : int
        Plant substeps per controller tick.
    x0 : array or mapping, optional
        Initial plant state (``(n,)``, ``(nb, n)`` or ``{state_name: value}``) [SI units
        of the plant's states].
    rng : numpy.random.Generator, optional
        Source of the measurement noise (required when the plant has noise).
    disturbances : mapping, optional
        ``{plant_input: value | f(t) | array over ticks}`` for inputs that neither
        the controller nor friction drives (held per tick).
    record_states : bool
        Keep the state trajectory (memory: ``nb * nt * n`` floats).
    compiled : bool, optional
        Force (True) or avoid (False) the compiled path; default: compiled when the
        controller has ``compile``.
    threads : int, optional
        Threads the compiled path spreads a batch over (each run is independent, so
        the result does not depend on it); default: every core available to the
        process.  A single run uses one.

    Returns
    -------
    SimulationResult
    """
    if not isinstance(plant, SampledPlant):
        raise StagectlInputError("plant must be a stagectl.sim.SampledPlant")
    if not (isinstance(substeps, (int, np.integer)) and substeps >= 1):
        raise StagectlInputError(f"substeps={substeps} must be a whole number >= 1")
    check_controller(controller)            # the documented contract, with clear errors
    Tc = float(controller.dt)
    if not (math.isfinite(t_final) and t_final > 0):
        raise StagectlInputError(f"t_final={t_final} must be > 0")
    n = plant.nstates
    nb = plant.batch_size
    check_run_size(t_final, Tc, substeps, nb, n, record_states)
    nt = int(round(t_final / Tc)) + 1
    t = np.arange(nt) * Tc

    u_idx = np.array([plant.input_index(s) for s in controller.outputs], dtype=np.int64)
    meas_idx = np.array([plant.output_index(s) for s in controller.inputs], dtype=np.int64)
    fr, f_in, f_vel = plant.friction_arrays()
    taken = set(u_idx.tolist()) | set(f_in.tolist())
    if len(taken) != len(u_idx) + len(f_in):
        raise StagectlInputError("a plant input is driven twice (controller and friction)")
    d_names = [s for i, s in enumerate(plant.input_names) if i not in taken]
    d_idx = np.array([plant.input_index(s) for s in d_names], dtype=np.int64)

    Ad, Bd = plant.discretize(Tc / substeps)
    Bu = np.ascontiguousarray(Bd[:, :, u_idx])
    Bf = np.ascontiguousarray(Bd[:, :, f_in])
    Bdist = np.ascontiguousarray(Bd[:, :, d_idx])
    C = np.ascontiguousarray(plant.C)

    dist = np.zeros((1, 1, len(d_idx)))
    disturbances = dict(disturbances or {})
    unknown = set(disturbances) - set(d_names)
    if unknown:
        raise StagectlInputError(f"disturbance on {sorted(unknown)}: not a free plant input "
                                 f"(free: {', '.join(d_names) or 'none'})")
    if disturbances:
        dist = np.zeros((1, nt, len(d_idx)))
        for j, name in enumerate(d_names):
            v = disturbances.get(name, 0.0)
            v = v(t) if callable(v) else v
            dist[0, :, j] = np.broadcast_to(np.asarray(v, dtype=float), (nt,))

    lo = np.array([plant.input_limits.get(s, (-np.inf, np.inf))[0] for s in controller.outputs])
    hi = np.array([plant.input_limits.get(s, (-np.inf, np.inf))[1] for s in controller.outputs])
    quant = np.array([plant.quantization.get(s, 0.0) for s in controller.inputs])
    std = np.array([plant.noise_std.get(s, 0.0) for s in controller.inputs])
    if np.any(std > 0):
        if rng is None:
            raise StagectlInputError("the plant has measurement noise: pass rng="
                                     "numpy.random.default_rng(seed)")
        noise = rng.standard_normal((nb, nt, len(std))) * std
    else:
        noise = np.zeros((1, 1, len(std)))

    if x0 is None:
        x0a = np.zeros((1, n))
    elif isinstance(x0, Mapping):
        x0a = np.zeros((1, n))
        for k, v in x0.items():
            try:
                x0a[0, plant.state_names.index(k)] = v
            except ValueError:
                raise StagectlInputError(f"x0: unknown state '{k}'") from None
    else:
        x0a = np.asarray(x0, dtype=float).reshape(-1, n)

    extra = list(getattr(controller, "signals", []))
    nu = len(u_idx)
    # every entry is written by the loop (compiled or not)
    out_y = np.empty((nb, nt, len(plant.output_names)))
    out_ym = np.empty((nb, nt, len(meas_idx)))
    out_u = np.empty((nb, nt, nu + len(extra)))
    out_x = np.empty((nb, nt if record_states else 0, n))

    use_compiled = hasattr(controller, "compile") if compiled is None else compiled
    if use_compiled:
        controller.reset()
        cc = controller.compile(t)
        cparams = np.ascontiguousarray(np.atleast_2d(cc.params), dtype=float)
        cstate = np.ascontiguousarray(np.atleast_2d(cc.state), dtype=float)
        ref = _batch3(cc.ref)
        if ref.shape[1] != nt:
            raise StagectlInputError(f"controller reference has {ref.shape[1]} ticks, need {nt}")
        run_batch = kernels(n, len(f_in), len(plant.output_names), nu, len(d_idx))
        def args(ref_rows):
            return (cc.kernel, Ad, Bu, Bf, Bdist, plant.C, meas_idx, quant, noise, lo, hi,
                    f_vel, fr, dist, x0a, cparams, cstate, ref_rows, int(substeps), Tc, nu,
                    out_y, out_ym, out_u, out_x)
        nthreads = min(nb, _threads(threads))
        if nthreads <= 1:
            run_batch(*args(ref), 0, nb)
        else:
            # each thread its own copy of the reference: the loop takes a view of it per
            # tick, and views of one shared array would bounce its reference count between
            # the cores
            edges = np.linspace(0, nb, nthreads + 1).astype(int)
            with ThreadPoolExecutor(nthreads) as pool:
                for fut in [pool.submit(run_batch, *args(ref.copy()), int(a), int(b))
                            for a, b in zip(edges[:-1], edges[1:])]:
                    fut.result()
    else:
        pick = lambda a, b: a[b] if a.shape[0] > 1 else a[0]  # noqa: E731
        f = np.zeros(len(f_in))
        work = np.empty(n + 3 * len(f_in))
        for b in range(nb):
            controller.reset()
            Adb, Bub, Bfb, Bdb, Cb, frb = (pick(a, b) for a in (Ad, Bu, Bf, Bdist, C, fr))
            Cv = np.ascontiguousarray(Cb[f_vel, :])
            W = Cv @ Bfb
            x = pick(x0a, b).copy()
            noiseb, distb = pick(noise, b), pick(dist, b)
            ym = np.zeros(len(meas_idx))
            for k in range(nt):
                y = Cb @ x
                measure(y, meas_idx, quant, noiseb, k, ym)
                u = np.asarray(controller.step(t[k], ym.copy()), dtype=float).ravel()
                if u.shape[0] != nu + len(extra):
                    raise StagectlInputError(f"controller.step returned {u.shape[0]} values, "
                                             f"expected {nu + len(extra)}")
                u[:nu] = np.clip(u[:nu], lo, hi)
                out_y[b, k], out_ym[b, k], out_u[b, k] = y, ym, u
                if record_states:
                    out_x[b, k] = x
                ud = Bub @ u[:nu] + Bdb @ distb[k if distb.shape[0] > 1 else 0]
                advance(x, ud, Adb, Bfb, Cv, W, frb, int(substeps), f, work)

    sq = (lambda a: a) if nb > 1 else (lambda a: a[0])
    outputs = {s: sq(out_y[:, :, i]) for i, s in enumerate(plant.output_names)}
    measured = {s: sq(out_ym[:, :, i]) for i, s in enumerate(controller.inputs)}
    inputs = {s: sq(out_u[:, :, i]) for i, s in enumerate(controller.outputs)}
    signals = {s: sq(out_u[:, :, nu + i]) for i, s in enumerate(extra)}
    states = ({s: sq(out_x[:, :, i]) for i, s in enumerate(plant.state_names)}
              if record_states else {})
    return SimulationResult(t, outputs, measured, inputs, signals, states, batch=nb > 1)
