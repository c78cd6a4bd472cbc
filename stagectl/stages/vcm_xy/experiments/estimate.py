"""Estimator consistency on the VCM stage: the in-loop observer's model run on a
simulated closed-loop record, against the backward difference of the encoder.

The axis follows a trajectory (the 2 mm step profile or the 16 mm circle of Wang
et al. 2014) under the cascade; the record holds the quantised encoder (0.5 um), the
measured coil current and the true table velocity.  The observer of
:class:`~stagectl.stages.vcm_xy.cascade_observer.AxisObserver` (kinematic form, the same
model, noise intensities and stationary gain as in the loop) filters the encoder at
the position rate with the known force ``KF i``; its velocity and disturbance
estimates are compared with the truth:

- velocity RMS error of the filter and of the raw backward difference ``dx / Tp``;
- disturbance RMS error against the force the rigid model needs,
  ``M a - KF i + mu v`` (``a`` from the true velocity), i.e. the friction and
  everything else the model does not hold (Y: the plant-model form, coil/fin and
  table, on the encoder and the coil velocity);
- NIS of the innovations on the record (the quantised, nonlinear plant), and NEES /
  NIS of the same filter on its own linear-Gaussian model (Monte Carlo,
  :func:`~stagectl.estimation.disturbance.monte_carlo_nees`), each with its 95 %
  chi-square interval.

References
----------
.. [1] Y. Bar-Shalom, X. R. Li, T. Kirubarajan, *Estimation with Applications to
   Tracking and Navigation*, Wiley 2001, section 5.4.
"""

from __future__ import annotations

import math

import numpy as np

from ..cascade import CascadeGains, moving_mass, simulate_axis, step_reference
from ..cascade_observer import AxisObserver
from ....errors import StagectlInputError
from ....estimation.disturbance import chi2_bounds, monte_carlo_nees, nis
from ..params import VcmStageParams
from ....trajectories import Circle, TimeWarp

__all__ = ["TRAJECTORIES", "estimation_run"]

TRAJECTORIES = ("step", "circle")


def _trajectory(kind: str, axis: str):
    if kind == "step":
        return step_reference(0.0, 2e-3, axis=axis, duration=0.15), 0.15
    if kind == "circle":
        tr = TimeWarp(Circle(16e-3, 0.05, turns=1.0), 0.1)
        return tr, tr.duration
    raise StagectlInputError(f"trajectory must be one of {', '.join(TRAJECTORIES)}, got {kind!r}")


def estimation_run(p: VcmStageParams, axis: str, trajectory: str = "step", *,
                   gains: CascadeGains | None = None, seed: int = 1, mc_runs: int = 40,
                   mc_steps: int = 400) -> dict:
    """Velocity and disturbance estimation errors and consistency on one axis.

    Parameters
    ----------
    p : VcmStageParams
        Model (and plant).
    axis : {"x", "y"}
        Axis.
    trajectory : {"step", "circle"}
        The 2 mm step profile or the 16 mm circle at 50 mm/s.
    gains : CascadeGains, optional
        The loop's controller (default: the design rule); its observer noise
        intensities, or the ``[control]`` defaults, set the filter.
    seed : int
        Seed of the Monte Carlo NEES runs.
    mc_runs, mc_steps : int
        Size of the linear-Gaussian Monte Carlo check.

    Returns
    -------
    dict
        ``velocity_rms_error_kf``, ``velocity_rms_error_diff`` [m/s], their ratio,
        ``disturbance_rms_error_N``, ``nis_mean`` (record) with ``nis_bounds``,
        ``nees_mean`` / ``nees_bounds`` and ``nis_mean_linear_gaussian`` (Monte Carlo).
    """
    traj, T = _trajectory(trajectory, axis)
    g = CascadeGains.design_rule(p, axis) if gains is None else gains
    if g.disturbance_psd == 0 and g.force_psd == 0:
        g = g.with_estimators("kf", "fixed")           # the [control] noise intensities
    r = simulate_axis(p, axis, g, traj, t_final=T, traj_axis=axis if axis in traj.axes else None)
    ndiv = int(round(g.current_rate / g.position_rate))
    Tp = 1.0 / g.position_rate
    form = "kinematic" if axis == "x" else "model"
    ao = AxisObserver.design(p, axis, g, form=form)
    obs = ao.obs
    z = r.measured["pos_table"][::ndiv]
    zm = z if obs.H.shape[0] == 1 else np.column_stack([z, r.measured["vel_coil"][::ndiv]])
    i = r["i_coil"]
    nk = len(z)
    # mean measured coil current over each position period (what the kernel uses)
    i_mean = np.array([i[k * ndiv:(k + 1) * ndiv].mean() for k in range(nk)])
    u = p.KF * i_mean
    xs, innov = obs.run(zm, u, x0=np.r_[z[0], np.zeros(obs.n - 1)])
    v_true_all = r["vel_table"]
    # mean true velocity over the period after each sample is what the ZOH model's state
    # at the sample means; compare the estimate with the velocity at the sample
    v_true = v_true_all[::ndiv]
    skip = 20
    v_kf = xs[:, 1]
    v_diff = np.r_[0.0, np.diff(z) / Tp]
    rms = lambda e: float(np.sqrt(np.mean(e[skip:] ** 2)))  # noqa: E731
    # external force the model does not hold: sum of m a over the bodies - KF i + mu v
    v_next = np.r_[v_true[1:], v_true[-1]]
    v_mid = 0.5 * (v_true + v_next)
    if axis == "x":
        mom = moving_mass(p, axis) * v_true
    else:
        mom = p.M2 * v_true + (p.Mr + p.M1) * r["vel_coil"][::ndiv]
    d_true = np.r_[np.diff(mom) / Tp, 0.0] - u + p.mu * v_mid
    d_hat = xs[:, obs.n - obs.n_disturbances:].sum(axis=1)
    d_err = d_hat[:-1] - d_true[:-1]
    S = obs.innovation_covariance()
    nis_rec = nis(innov[skip:], S)
    dof = obs.H.shape[0]
    mc = monte_carlo_nees(obs, runs=mc_runs, steps=mc_steps, rng=np.random.default_rng(seed))
    vk, vd = rms(v_kf - v_true), rms(v_diff - v_true)
    return {"axis": axis, "trajectory": trajectory, "duration_s": T,
            "sample_rate_Hz": g.position_rate, "encoder_resolution_m": p.encoder_resolution,
            "velocity_rms_error_kf": vk, "velocity_rms_error_diff": vd,
            "velocity_error_ratio_diff_over_kf": vd / vk if vk > 0 else math.inf,
            "disturbance_rms_error_N": rms(d_err),
            "nis_mean": float(nis_rec.mean()), "nis_bounds": chi2_bounds(dof, len(nis_rec)),
            "nees_mean": mc["nees_mean"], "nees_bounds": mc["nees_bounds"],
            "nees_inside_fraction": mc["nees_inside"],
            "nis_mean_linear_gaussian": mc["nis_mean"], "nis_bounds_linear_gaussian": mc["nis_bounds"],
            "monte_carlo_runs": mc["runs"], "monte_carlo_steps": mc["steps"],
            "observer": {"form": form, "states": ao.labels, "disturbance_psd": g.disturbance_psd,
                         "force_psd": g.force_psd, "gain": obs.K.ravel().tolist()}}
