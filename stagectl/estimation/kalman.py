r"""Kalman filters for stage encoders, built on filterpy.

Two models:

- :func:`encoder_kalman`: kinematic (constant-velocity or constant-acceleration)
  model of one axis, driven by white acceleration/jerk noise; no plant knowledge.
- :func:`model_kalman`: the plant's own python-control model, discretised with a
  zero-order hold (known control input, process noise on chosen inputs).

Both return a configured :class:`filterpy.kalman.KalmanFilter` (textbook symbols
``x, P, F, H, Q, R``, ``predict()`` / ``update(z)``).  The encoder's quantisation
enters as white measurement noise of variance :math:`q^2/12` plus any Gaussian noise:

.. math::  R = q^2/12 + \sigma_n^2

:func:`run_filter` filters a whole record; :func:`steady_state_gain` gives the
stationary gain (the discrete algebraic Riccati solution), which a compiled
controller can embed.

Examples
--------
>>> kf = encoder_kalman(1e-4, resolution=0.5e-6, accel_std=2.0, order=2)
>>> kf.F.shape, kf.H.tolist()
((2, 2), [[1.0, 0.0]])
"""

from __future__ import annotations

from typing import Mapping, Sequence

import control as ct
import numpy as np
import scipy.linalg
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from ..errors import StagectlInputError

__all__ = ["encoder_kalman", "model_kalman", "run_filter", "steady_state_gain"]


def _meas_var(resolution: float, noise_std: float) -> float:
    if resolution < 0 or noise_std < 0 or (resolution == 0 and noise_std == 0):
        raise StagectlInputError("give a positive encoder resolution and/or noise_std [m]")
    return resolution**2 / 12.0 + noise_std**2


def encoder_kalman(dt: float, *, resolution: float, accel_std: float, order: int = 3,
                   noise_std: float = 0.0) -> KalmanFilter:
    """Kinematic Kalman filter of one encoder axis.

    Parameters
    ----------
    dt : float
        Sample period [s].
    resolution : float
        Encoder resolution [m] (quantisation noise variance ``resolution**2/12``).
    accel_std : float
        Standard deviation of the driving noise [m/s^2]: the piecewise-constant
        random acceleration for ``order=2`` (states position, velocity), the change
        of acceleration per sample for ``order=3`` (position, velocity,
        acceleration); filterpy's ``Q_discrete_white_noise`` with ``var = accel_std**2``.
    order : {2, 3}
        Number of states.
    noise_std : float
        Additional Gaussian encoder noise [m].
    """
    if order not in (2, 3):
        raise StagectlInputError(f"order must be 2 or 3, got {order}")
    if not (dt > 0 and accel_std > 0):
        raise StagectlInputError("dt and accel_std must be > 0")
    kf = KalmanFilter(dim_x=order, dim_z=1)
    F = np.eye(order)
    F[0, 1] = dt
    if order == 3:
        F[1, 2] = dt
        F[0, 2] = dt**2 / 2
    kf.F = F                                               # x_k+1 = F x_k (+ noise)
    kf.H = np.eye(1, order)                                # z = position
    kf.R = np.array([[_meas_var(resolution, noise_std)]])
    kf.Q = Q_discrete_white_noise(dim=order, dt=dt, var=accel_std**2)
    kf.P = np.diag([resolution**2 + noise_std**2 + 1e-18] + [1.0] * (order - 1))
    return kf


def model_kalman(sys: ct.StateSpace, dt: float, *, measure: str, controls: Sequence[str],
                 process_noise: Mapping[str, float], resolution: float,
                 noise_std: float = 0.0) -> KalmanFilter:
    """Kalman filter on a plant's ZOH-discretised model.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous plant with named signals.
    dt : float
        Sample period [s].
    measure : str
        The measured output (the encoder).
    controls : sequence of str
        Known inputs, passed to ``predict(u=...)`` in this order.
    process_noise : mapping
        ``{input: std}``: unknown inputs modelled as white noise held over a sample
        (e.g. ``{"F_table": 2.0}`` for friction/disturbance forces) [input units].
    resolution, noise_std : float
        Encoder resolution and extra noise [m].
    """
    if not ct.isctime(sys, strict=True):
        raise StagectlInputError("model_kalman needs a continuous-time system")
    names = list(sys.input_labels)
    for s in list(controls) + list(process_noise):
        if s not in names:
            raise StagectlInputError(f"unknown input '{s}' (have: {', '.join(names)})")
    if measure not in sys.output_labels:
        raise StagectlInputError(f"unknown output '{measure}'")
    sysd = ct.c2d(sys, dt, "zoh")
    iu = [names.index(s) for s in controls]
    iw = [names.index(s) for s in process_noise]
    G = sysd.B[:, iw]
    W = np.diag([float(process_noise[s]) ** 2 for s in process_noise])
    kf = KalmanFilter(dim_x=sys.nstates, dim_z=1, dim_u=len(iu))
    kf.F = sysd.A                                          # x_k+1 = F x_k + B u_k + G w_k
    kf.B = sysd.B[:, iu]
    kf.H = sysd.C[[sys.output_labels.index(measure)], :]
    kf.Q = G @ W @ G.T                                     # Q = G W Gᵀ
    kf.R = np.array([[_meas_var(resolution, noise_std)]])
    kf.P = np.eye(sys.nstates) * 1e-12
    return kf


def run_filter(kf: KalmanFilter, z: np.ndarray, u: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Filter a record: ``update(z_k)`` then ``predict(u_k)`` for each sample.

    Returns the filtered (a-posteriori) states ``(N, n)`` and their variances ``(N, n)``.

    Parameters
    ----------
    kf : filterpy.kalman.KalmanFilter
        The filter (state and covariance are advanced in place).
    z : array_like, shape (N,)
        Measurements [SI unit of the measured output].
    u : array_like, shape (N,) or (N, m), optional
        Known inputs for ``predict`` [SI units of the inputs].
    """
    z = np.asarray(z, dtype=float).ravel()
    if not np.all(np.isfinite(z)):
        raise StagectlInputError("measurement record holds NaN or infinite samples")
    n = kf.dim_x
    xs, ps = np.empty((z.size, n)), np.empty((z.size, n))
    if u is not None:
        u = np.asarray(u, dtype=float).reshape(z.size, -1)
    for k, zk in enumerate(z):
        kf.update(np.array([zk]))          # x = x + K (z - H x),  P = (I - K H) P
        xs[k], ps[k] = kf.x.ravel(), np.diag(kf.P)
        kf.predict(u=None if u is None else u[k][:, None])   # x = F x + B u,  P = F P Fᵀ + Q
    return xs, ps


def steady_state_gain(kf: KalmanFilter) -> np.ndarray:
    """Stationary Kalman gain ``K`` (filter form) from the discrete Riccati equation.

    ``P = F P Fᵀ - F P Hᵀ (H P Hᵀ + R)⁻¹ H P Fᵀ + Q``, ``K = P Hᵀ (H P Hᵀ + R)⁻¹``.

    Parameters
    ----------
    kf : filterpy.kalman.KalmanFilter
        The filter (``F``, ``H``, ``Q``, ``R``).
    """
    P = scipy.linalg.solve_discrete_are(kf.F.T, kf.H.T, kf.Q, kf.R)
    S = kf.H @ P @ kf.H.T + kf.R
    return P @ kf.H.T @ np.linalg.inv(S)
