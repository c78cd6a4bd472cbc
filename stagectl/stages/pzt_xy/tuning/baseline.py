"""The derivative-free peer of the PZT tuner: Nelder-Mead on the simulator cost."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .problem import PztGains, PztTuningProblem
from .verify import simulator_cost, simulator_pid_only_limit

def derivative_free_pzt(p, model, problem: PztTuningProblem, scenarios, *, start: PztGains,
                        seed: int, max_evaluations: int = 60, flexure=None,
                        progress=None) -> dict:
    """The peer: Nelder-Mead on :func:`simulator_cost` (each evaluation full simulator runs),
    the PID-alone limit the problem poses (:func:`simulator_pid_only_limit`, from
    ``start``) scored with the rest.

    Parameters
    ----------
    p : PztStageParams
        Nominal stage.
    model : PreisachModel
        The compensator's model.
    problem : PztTuningProblem
        Objective and constraints.
    scenarios : sequence of PztScenario
        The same scenarios as the CasADi problem.
    start : PztGains
        Starting gains.
    seed : int
        Seed of the sensor noise of every evaluation.
    max_evaluations : int
        Most cost evaluations.
    flexure : FlexureStageParams, optional
        Nominal flexure stage.
    progress : callable, optional
        ``progress(line)``.

    Returns
    -------
    dict
        ``gains`` (PztGains), ``cost``, ``evaluations``, ``seconds``, ``pid_only_limit``
        (score other gains with it to compare them).
    """
    import scipy.optimize

    emit = progress or (lambda line: None)
    t0 = time.perf_counter()
    # the integrator input limit held as the CasADi tuner holds it
    E = problem.held_integral_error_limit(p)
    start = dataclasses.replace(start, integral_error_limit=E)
    pid_limit = simulator_pid_only_limit(p, model, problem, start, seed=seed, flexure=flexure)
    scale = np.where(start.as_array() > 0, start.as_array(), 1.0)
    lo = np.array([b[0] for b in problem.bounds])
    hi = np.array([b[1] for b in problem.bounds])
    count = [0]

    def f(x):
        count[0] += 1
        g = x * scale
        if np.any(g < lo) or np.any(g > hi):
            return 1e3
        c, _ = simulator_cost(p, model, PztGains(*g, E), problem, scenarios, seed=seed,
                              flexure=flexure, pid_only_limit=pid_limit)
        if count[0] % 10 == 0:
            emit(f"  Nelder-Mead: {count[0]} evaluations, cost {c:.4f}")
        return c

    r = scipy.optimize.minimize(f, np.ones(4), method="Nelder-Mead",
                                options={"maxfev": int(max_evaluations), "xatol": 1e-3,
                                         "fatol": 1e-4})
    return {"gains": PztGains(*(r.x * scale), E), "cost": float(r.fun),
            "evaluations": count[0], "seconds": time.perf_counter() - t0,
            "message": str(r.message), "pid_only_limit": pid_limit}
