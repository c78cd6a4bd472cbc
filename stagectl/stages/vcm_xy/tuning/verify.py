"""Verification of VCM cascade gains on the full nonlinear sampled-data simulator.

Every figure comes from :func:`stagectl.stages.vcm_xy.cascade.simulate_axis` (Stribeck
friction with stiction on coil and table, encoder quantisation, the drive and
supply limits, the current loop at its own rate): the step of ``height`` on the
nominal plant, run exactly as ``stagectl step --gains FILE`` runs it, and the same
step on a seeded Monte Carlo set of perturbed plants
(:func:`stagectl.tuning.scenarios.monte_carlo_scenarios`) in one batched run.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ....metrics.step import step_metrics
from ....tuning.scenarios import ScenarioSpec, batch_params, monte_carlo_scenarios

__all__ = ["step_run", "verify_step", "settling_cost"]


def step_run(p, axis: str, gains, *, height: float = 2e-3, start: float = 0.0,
             duration: float = 0.25, band: float = 1.5e-6, nominal=None):
    """The step ``stagectl step`` runs with ``gains``: its metrics and the record.

    Parameters
    ----------
    p : VcmStageParams
        Plant (fields may be arrays: a batch; the reference is computed for
        ``nominal``).
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains
        Gains (their step profile is used).
    height, start : float
        Step height and start position [m].
    duration : float
        Simulated time [s].
    band : float
        Settling band half-width [m].
    nominal : VcmStageParams, optional
        Parameters the controller's reference profile is computed for (default ``p``).

    Returns
    -------
    (list of StepMetrics, SimulationResult, peak voltages [V])
    """
    from ..cascade import simulate_axis, step_reference

    nominal = p if nominal is None else nominal
    traj = step_reference(start, start + height, axis=axis, duration=duration, gains=gains,
                          params=nominal)
    r = simulate_axis(p, axis, gains, traj, t_final=duration,
                      check=gains.profile_voltage == 0)
    pos, u = np.atleast_2d(r["pos_table"]), np.atleast_2d(r["u_cmd"])
    ms = [step_metrics(r.t, row, initial=start, target=start + height, band=band) for row in pos]
    Ks = float(np.ravel(nominal.Ks)[0])
    return ms, r, np.max(np.abs(u), axis=1) * Ks


def _ts(m, horizon):
    return m.settling_time_s if math.isfinite(m.settling_time_s) else math.inf


def settling_cost(times, horizon: float, nominal_weight: float = 0.5,
                  tail_fraction: float = 0.2) -> float:
    """``w ts_0 + (1 - w) (mean(ts) + tail(ts)) / 2`` with an unsettled run counted as
    ``2 horizon`` [s]; ``tail`` is the mean of the slowest ``tail_fraction`` of the plants
    (at least one; the conditional value at risk), so that the slow plants of a
    perturbed set, not only the average, weigh.

    Parameters
    ----------
    times : sequence of float
        Settling times, nominal first (``inf``/``nan``: not settled).
    horizon : float
        The simulated time [s].
    nominal_weight : float
        ``w`` [1].
    tail_fraction : float
        Share of the plants in the tail term [1].
    """
    ts = np.array([t if np.isfinite(t) else 2 * horizon for t in times], dtype=float)
    if len(ts) == 1:
        return float(ts[0])
    w = nominal_weight
    k = max(1, int(round(tail_fraction * len(ts))))
    tail = float(np.mean(np.sort(ts)[-k:]))
    return float(w * ts[0] + (1 - w) * 0.5 * (ts.mean() + tail))


def verify_step(p, axis: str, gains, *, height: float = 2e-3, band: float = 1.5e-6,
                duration: float = 0.25, n_mc: int = 200, spec: ScenarioSpec | None = None,
                seed: int = 2014, progress: Callable[[str], None] | None = None) -> dict:
    """Verified metrics: nominal step, and the step over ``n_mc`` perturbed plants.

    Parameters
    ----------
    p : VcmStageParams
        Nominal plant.
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains
        Gains to verify.
    height, band, duration : float
        Step height [m], band [m], simulated time [s].
    n_mc : int
        Monte Carlo plants (0: nominal only).
    spec : ScenarioSpec, optional
        Perturbation ranges (default: friction 0.5-2x, masses +-20 %,
        :func:`stagectl.stages.vcm_xy.tuning.scenarios.scenario_spec`).
    seed : int
        Monte Carlo study seed.
    progress : callable, optional
        One line per verification run.

    Returns
    -------
    dict
        ``settling_time_s``, ``overshoot_pct``, ``peak_voltage_V``, ``steady_state_error_m``
        (nominal) and ``settling_time_p95_s``, ``settling_time_median_s``,
        ``settling_time_max_s``, ``settled_fraction``, ``overshoot_p95_pct`` (Monte Carlo;
        a percentile that falls on an unsettled plant is ``None``).
    """
    emit = progress or (lambda s: None)
    if spec is None:
        from .scenarios import scenario_spec

        spec = scenario_spec()
    (m,), _, peak = step_run(p, axis, gains, height=height, band=band, duration=duration)
    out = {"settling_time_s": m.settling_time_s if math.isfinite(m.settling_time_s) else None,
           "overshoot_pct": m.overshoot_pct, "peak_voltage_V": float(peak[0]),
           "steady_state_error_m": m.steady_state_error_m, "height_m": height, "band_m": band,
           "duration_s": duration}
    emit(f"  verify nominal: settling {_fmt_ms(m.settling_time_s)}, overshoot "
         f"{m.overshoot_pct:.3f} %, peak {peak[0]:.1f} V")
    if n_mc > 0:
        draws = monte_carlo_scenarios(p, n_mc, spec, seed=seed)
        batch = batch_params([p] + [q for q, _ in draws])   # nominal first: the controller's own
        ms, _, peaks = step_run(batch, axis, gains, height=height, band=band, duration=duration,
                                nominal=p)
        ms, peaks = ms[1:], peaks[1:]
        ts = np.array([_ts(x, duration) for x in ms])
        os_ = np.array([x.overshoot_pct for x in ms])
        # percentiles as sample values (an unsettled plant is +inf, no interpolation)
        q95, q50 = (float(np.quantile(ts, q, method="inverted_cdf")) for q in (0.95, 0.5))
        p95 = q95 if math.isfinite(q95) else None
        med = q50 if math.isfinite(q50) else None
        out.update({"monte_carlo_plants": n_mc, "monte_carlo_seed": seed,
                    "settling_time_p95_s": p95, "settling_time_median_s": med,
                    "settling_time_max_s": float(ts.max()) if np.isfinite(ts.max()) else None,
                    "settled_fraction": float(np.mean(np.isfinite(ts))),
                    "overshoot_p95_pct": float(np.percentile(os_, 95)),
                    "peak_voltage_max_V": float(peaks.max())})
        emit(f"  verify {n_mc} perturbed plants: p95 settling {_fmt_ms(p95)}, "
             f"{100 * out['settled_fraction']:.0f} % settled within {duration * 1e3:.0f} ms")
    return out


def _fmt_ms(t):
    return "not settled" if t is None or not math.isfinite(t) else f"{t * 1e3:.2f} ms"
