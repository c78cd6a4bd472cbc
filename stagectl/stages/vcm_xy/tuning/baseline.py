"""The derivative-free peer of :class:`stagectl.stages.vcm_xy.tuning.cascade.CascadeTuner`
and :class:`stagectl.stages.vcm_xy.tuning.link.LinkTuner`.

The same decision vector (the log-scaled tuned gains, with the observer's noise
intensities when the gains run it; the other gains and the step profile of the start
kept), scipy's Nelder-Mead, every evaluation one batched run of the full nonlinear
simulator over the same plants the CasADi tuner judges its candidates on; it starts
from the best of the same start profiles, scored the same way.  The cost is
:func:`simulator_cost`: :func:`stagectl.stages.vcm_xy.tuning.verify.settling_cost` of the
simulated settling times (nominal, mean and the slowest plants) plus a penalty on the
nominal overshoot beyond the limit and on the nominal ``Ms`` beyond its limit.  Both
optimisers' results are scored with it, so the comparison is like for like.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import numpy as np
import scipy.optimize

from .cascade import OBSERVER_FIELDS, TUNED_FIELDS, CascadeProblem, peak_sensitivity
from ....tuning.scenarios import batch_params
from .verify import settling_cost, step_run

__all__ = ["simulator_cost", "derivative_free_cascade"]


def simulator_cost(plants, axis: str, gains, problem: CascadeProblem, *, duration: float = 0.1,
                   penalty: float = 1.0) -> float:
    """Settling cost of ``gains`` on the full simulator over ``plants`` (nominal first) [s].

    Parameters
    ----------
    plants : sequence of VcmStageParams
        Scenario plants; the first is the nominal one.
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains
        Gains.
    problem : CascadeProblem
        Height, band, overshoot and Ms limits, nominal weight.
    duration : float
        Simulated time [s] (an unsettled plant counts ``2 duration``).
    penalty : float
        Seconds of cost per unit of relative constraint excess [s].
    """
    ms, _, _ = step_run(batch_params(list(plants)), axis, gains, height=problem.height,
                        band=problem.band, duration=duration, nominal=plants[0])
    ts = [m.settling_time_s for m in ms]
    cost = settling_cost(ts, duration, problem.nominal_weight)
    over = max(ms[0].overshoot_pct / 100 / max(problem.max_overshoot, 1e-4) - 1, 0.0)
    ms_ex = 0.0
    if math.isfinite(problem.ms_max):          # (no limit: the loop's Ms is not computed)
        ms_ex = max(peak_sensitivity(plants[0], axis, gains) / problem.ms_max - 1, 0.0)
    return cost + penalty * (over + ms_ex)


def derivative_free_cascade(plants, axis: str, start, problem: CascadeProblem, *,
                            max_evaluations: int = 200, duration: float = 0.1,
                            profiles: list | None = None, fields: tuple | None = None,
                            progress: Callable[[str], None] | None = None) -> dict:
    """Nelder-Mead on :func:`simulator_cost` from ``start`` (its step profile kept).

    Parameters
    ----------
    plants : sequence of VcmStageParams
        Scenario plants, nominal first.
    axis : {"x", "y"}
        Axis.
    start : CascadeGains
        Starting gains, with the step profile to use.
    problem : CascadeProblem
        The problem (its ``tuned`` fields move; ``gain_bounds`` and ``psd_bounds``
        bound them).
    max_evaluations : int
        Simulator evaluations of the search (the start scoring comes on top).
    duration : float
        Simulated time per evaluation [s].
    profiles : list of dict, optional
        Step profiles to start from (``CascadeGains`` fields, e.g. ``profile_voltage``):
        each is scored on the simulator with ``start``'s gains and the search starts
        from the best, as the CasADi tuner ranks its starts.
    fields : tuple of str, optional
        The gain fields that move (log-scaled by ``start``'s values; the observer's
        noise intensities within ``problem.psd_bounds``, the others within
        ``problem.gain_bounds``).  Default: those of :data:`TUNED_FIELDS` in
        ``problem.tuned`` (the observer's only when ``start`` runs it), the cascade
        tuner's decision vector; the Y link loop's is
        :data:`~stagectl.stages.vcm_xy.tuning.link.LINK_TUNED_FIELDS`.
    progress : callable, optional
        One line every 25 evaluations.

    Returns
    -------
    dict
        ``gains``, ``cost`` (simulator cost), ``evaluations``, ``seconds``, ``message``,
        ``converged`` (stopped at its tolerance, not at ``max_evaluations``), ``trace``
        (``(seconds, best cost)`` after each evaluation).
    """
    emit = progress or (lambda s: None)
    t0 = time.perf_counter()
    names = (list(fields) if fields is not None else
             [k for k in TUNED_FIELDS if k in problem.tuned
              and (start.uses_observer or k not in OBSERVER_FIELDS)])
    scale = np.array([getattr(start, k) or 1.0 for k in names])
    bounds = np.array([problem.psd_bounds if k in OBSERVER_FIELDS else problem.gain_bounds
                       for k in names], dtype=float)
    lo, hi = np.log(bounds[:, 0]), np.log(bounds[:, 1])
    count = [0]
    best = [math.inf, None]
    trace = []

    def cost_of(g):
        try:
            return simulator_cost(plants, axis, g, problem, duration=duration)
        except Exception:          # an unstable trial can break the simulation: a bad point
            return 1e3

    if profiles:
        scored = []
        for prof in profiles:
            c = cost_of(dataclasses.replace(start, **prof))
            scored.append((c, prof))
            emit(f"  Nelder-Mead start {prof}: simulator cost {c * 1e3:.2f} ms")
        c, prof = min(scored, key=lambda t: t[0])
        start = dataclasses.replace(start, **prof)
        best[:] = [c, np.zeros(len(names))]
        trace.append((time.perf_counter() - t0, c))

    def gains_of(x):
        return dataclasses.replace(start, **dict(zip(names, np.exp(np.clip(x, lo, hi)) * scale)))

    def f(x):
        count[0] += 1
        c = cost_of(gains_of(x))
        c += float(np.sum(np.maximum(x - hi, 0) + np.maximum(lo - x, 0)))
        if c < best[0]:
            best[:] = [c, x.copy()]
        trace.append((time.perf_counter() - t0, best[0]))
        if count[0] % 25 == 0:
            emit(f"  Nelder-Mead: evaluation {count[0]}, best simulator cost {best[0] * 1e3:.2f} ms")
        return c

    x0 = np.zeros(len(names))
    simplex = np.vstack([x0] + [x0 + 0.5 * np.eye(len(names))[i] for i in range(len(names))])
    r = scipy.optimize.minimize(f, x0, method="Nelder-Mead",
                                options={"maxfev": max_evaluations, "initial_simplex": simplex,
                                         "xatol": 1e-3, "fatol": 1e-5})
    g = gains_of(best[1])
    return {"gains": dataclasses.replace(g, label="tuned (Nelder-Mead on the simulator)"),
            "cost": float(best[0]), "evaluations": count[0], "seconds": time.perf_counter() - t0,
            "message": str(r.message), "converged": bool(r.success), "trace": trace}
