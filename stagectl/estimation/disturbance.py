r"""Disturbance-force observers: a plant model augmented with an unknown force state.

An axis driven by a known force :math:`F` (motor constant times the measured coil
current) and an unknown force :math:`d` (friction the compensator does not know,
a load, the error of the inertia feed-forward) is modelled with :math:`d` as a
random walk:

.. math::
    \dot x = A x + B F + B_d d + B_w w, \qquad \dot d = w_d, \qquad z = H x + v

with white force noise :math:`w` of spectral density :math:`S_F` [N^2/Hz, one-sided
/2: N^2*s], disturbance-rate noise :math:`w_d` of density :math:`S_d` [N^2/s] and
measurement noise of variance :math:`R` (encoder quantisation :math:`q^2/12` plus
Gaussian noise).  :func:`augment` builds the continuous augmented model,
:func:`discretize` its zero-order-hold discretisation with the process-noise
covariance of Van Loan's method, and :class:`StationaryObserver` the stationary
Kalman filter (the gain of the discrete algebraic Riccati equation), the form a
compiled control loop runs.  :meth:`StationaryObserver.filterpy` returns the same
model as a :class:`filterpy.kalman.KalmanFilter` whose recursion converges to that
gain; :meth:`StationaryObserver.dlqe_gain` is python-control's ``dlqe`` on it.

:func:`nees` and :func:`nis` give the normalised estimation error squared and
innovation squared of a run, with their two-sided chi-square bounds
(:func:`chi2_bounds`).

References
----------
.. [1] C. D. Johnson, "Accommodation of external disturbances in linear regulator and
   servomechanism problems", IEEE Trans. Automatic Control 16(6), 1971.
.. [2] C. F. Van Loan, "Computing integrals involving the matrix exponential",
   IEEE Trans. Automatic Control 23(3), 1978.
.. [3] Y. Bar-Shalom, X. R. Li, T. Kirubarajan, *Estimation with Applications to
   Tracking and Navigation*, Wiley 2001, section 5.4 (NEES, NIS, chi-square tests).

Examples
--------
>>> import numpy as np
>>> A = np.array([[0.0, 1.0], [0.0, 0.0]]); B = np.array([[0.0], [1 / 4.3]])
>>> H = np.array([[1.0, 0.0]])
>>> obs = StationaryObserver.design(A, B, H, dt=1e-4, force_psd=1.0, disturbance_psd=1e4,
...                                 meas_var=0.5e-6**2 / 12)
>>> obs.F.shape, obs.K.shape
((3, 3), (3, 1))
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.stats

from ..errors import StagectlInputError

__all__ = ["augment", "discretize", "StationaryObserver", "nees", "nis", "chi2_bounds", "monte_carlo_nees",
           "check_matrix", "check_variance"]


def check_matrix(name: str, M, shape: tuple[int, int]) -> np.ndarray:
    """``M`` as a finite float matrix of ``shape``, else :class:`StagectlInputError`.

    Parameters
    ----------
    name : str
        Name used in the message.
    M : array_like
        The matrix.
    shape : tuple of int
        Expected shape.

    Examples
    --------
    >>> check_matrix("H", [[1.0, 0.0]], (1, 2)).shape
    (1, 2)
    """
    a = np.atleast_2d(np.asarray(M, dtype=float))
    if a.shape != tuple(shape):
        raise StagectlInputError(f"{name} has shape {a.shape}, expected {tuple(shape)}")
    if not np.all(np.isfinite(a)):
        raise StagectlInputError(f"{name} holds NaN or infinite entries")
    return a


def check_variance(name: str, v) -> float:
    """``v`` as a float >= 0, else :class:`StagectlInputError` naming ``name``.

    Parameters
    ----------
    name : str
        Name used in the message.
    v : float
        A variance or spectral density.
    """
    v = float(v)
    if not (np.isfinite(v) and v >= 0):
        raise StagectlInputError(f"{name} = {v!r} must be a finite variance >= 0")
    return v


def augment(A, B, H, Bd=None):
    """Continuous model augmented with a random-walk disturbance force.

    Parameters
    ----------
    A : array_like, (n, n)
        Plant dynamics.
    B : array_like, (n, 1)
        Input matrix of the known force [per N].
    H : array_like, (p, n)
        Measured outputs.
    Bd : array_like, (n, nd), optional
        Where the disturbance forces act, one column each (default: one force where
        the known force acts, ``B``).

    Returns
    -------
    Aa, Ba, Ha : ndarray
        ``(n+nd, n+nd)``, ``(n+nd, 1)``, ``(p, n+nd)``; the last ``nd`` states are
        the disturbance forces [N].
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    A = check_matrix("A", A, (n, n))
    B = check_matrix("B", np.reshape(B, (-1, 1)) if np.ndim(B) == 1 else B, (n, 1))
    H = np.atleast_2d(np.asarray(H, dtype=float))
    H = check_matrix("H", H, (H.shape[0], n))
    if Bd is None:
        Bd = B
    Bd = np.reshape(np.asarray(Bd, dtype=float), (-1, 1)) if np.ndim(Bd) == 1 else np.asarray(Bd, float)
    nd = Bd.shape[1] if Bd.ndim == 2 else 0
    Bd = check_matrix("Bd", Bd, (n, max(nd, 1)))
    nd = Bd.shape[1]
    Aa = np.zeros((n + nd, n + nd))
    Aa[:n, :n] = A
    Aa[:n, n:] = Bd
    Ba = np.vstack([B, np.zeros((nd, 1))])
    Ha = np.hstack([H, np.zeros((H.shape[0], nd))])
    return Aa, Ba, Ha


def discretize(A, B, Qc, dt: float):
    """Zero-order-hold discretisation with the process-noise covariance (Van Loan).

    Parameters
    ----------
    A, B : array_like
        Continuous ``(n, n)``, ``(n, m)``.
    Qc : array_like, (n, n)
        Continuous process-noise intensity [state units^2 / s].
    dt : float
        Sample period [s].

    Returns
    -------
    F, G, Q : ndarray
        ``x[k+1] = F x[k] + G u[k] + w[k]``, ``cov(w) = Q``.
    """
    if not dt > 0:
        raise StagectlInputError(f"dt = {dt} must be > 0")
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = scipy.linalg.expm(M * dt)
    F, G = E[:n, :n], E[:n, n:]
    V = np.zeros((2 * n, 2 * n))
    V[:n, :n], V[:n, n:], V[n:, n:] = -A, Qc, A.T
    EV = scipy.linalg.expm(V * dt)
    Q = F @ EV[:n, n:]
    return F, G, 0.5 * (Q + Q.T)


def _riccati_iteration(F, H, Q, R, *, tol: float = 1e-12, max_iter: int = 200000):
    """The stationary a-priori covariance by iterating the Riccati recursion (for
    models where the symplectic-pencil solver reports eigenvalues near the unit circle)."""
    P = Q.copy()
    for _ in range(max_iter):
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        Pn = F @ (P - K @ H @ P) @ F.T + Q
        Pn = 0.5 * (Pn + Pn.T)
        if np.max(np.abs(Pn - P)) <= tol * max(np.max(np.abs(Pn)), 1e-300):
            return Pn
        P = Pn
    raise StagectlInputError("the observer's Riccati recursion did not converge: check the "
                             "noise intensities (force_psd, disturbance_psd, meas_var)")


@dataclass(frozen=True)
class StationaryObserver:
    """Stationary Kalman filter of a disturbance-augmented model, filter form:

    ``x⁻ = F x + G u``; ``x = x⁻ + K (z - H x⁻)``.

    Attributes
    ----------
    F, G, H : ndarray
        Discrete model ``(n, n)``, ``(n, 1)``, ``(p, n)``; the last state is the
        disturbance force [N].
    Q, R : ndarray
        Process ``(n, n)`` and measurement ``(p, p)`` noise covariances.
    K : ndarray
        Stationary filter gain ``(n, p)``.
    P : ndarray
        Stationary a-priori covariance ``(n, n)`` (the Riccati solution).
    dt : float
        Sample period [s].
    n_disturbances : int
        Number of disturbance states (the last ones).
    """

    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    P: np.ndarray
    dt: float
    n_disturbances: int = 1

    @classmethod
    def design(cls, A, B, H, *, dt: float, force_psd: float, disturbance_psd: float,
               meas_var, Bd=None) -> "StationaryObserver":
        """Design from the continuous model and noise intensities.

        Parameters
        ----------
        A, B, H : array_like
            Continuous plant ``(n, n)``, ``(n, 1)`` (per newton of the known force)
            and measured outputs ``(p, n)``.
        dt : float
            Sample period [s].
        force_psd : float
            Intensity of the white force noise acting with the known force [N^2*s].
        disturbance_psd : float
            Intensity of the white rate of each disturbance force [N^2/s] (its
            random-walk variance grows by this per second).
        meas_var : float or array_like
            Measurement noise variance per output (``q^2/12 + sigma^2`` for an encoder).
        Bd : array_like, optional
            Where the disturbance acts (default ``B``).
        """
        Aa, Ba, Ha = augment(A, B, H, Bd)
        n, p = Aa.shape[0], Ha.shape[0]
        nd = n - np.asarray(A).shape[0]
        check_variance("force_psd", force_psd)
        check_variance("disturbance_psd", disturbance_psd)
        mv = np.atleast_1d(np.asarray(meas_var, dtype=float)).ravel()
        if mv.size == 1 and p > 1:
            mv = np.full(p, mv[0])
        if mv.size != p:
            raise StagectlInputError(f"meas_var has {mv.size} entries, expected {p} (one per output)")
        for j, v in enumerate(mv):
            if check_variance(f"meas_var[{j}]", v) == 0:
                raise StagectlInputError(f"meas_var[{j}] must be > 0")
        Qc = force_psd * (Ba @ Ba.T)
        for j in range(n - nd, n):
            Qc[j, j] += disturbance_psd
        F, G, Q = discretize(Aa, Ba, Qc, dt)
        R = np.diag(mv)
        Qr = Q + 1e-30 * np.eye(n)       # numerically positive definite
        try:
            P = scipy.linalg.solve_discrete_are(F.T, Ha.T, Qr, R)
        except (np.linalg.LinAlgError, ValueError):
            P = _riccati_iteration(F, Ha, Qr, R)
        S = Ha @ P @ Ha.T + R
        K = P @ Ha.T @ np.linalg.inv(S)
        return cls(F=F, G=G, H=Ha, Q=Q, R=R, K=K, P=P, dt=float(dt), n_disturbances=nd)

    @property
    def n(self) -> int:
        """Number of states (the disturbance last)."""
        return self.F.shape[0]

    def dlqe_gain(self) -> np.ndarray:
        """Predictor gain of python-control's ``dlqe`` on this model (``= F K``)."""
        import control as ct

        L, _, _ = ct.dlqe(self.F, np.eye(self.n), self.H, self.Q + 1e-30 * np.eye(self.n), self.R)
        return np.asarray(L)

    def filterpy(self, x0=None, P0=None):
        """The same model as a :class:`filterpy.kalman.KalmanFilter` (recursive gain).

        Parameters
        ----------
        x0 : array_like, optional
            Initial state (default 0).
        P0 : array_like, optional
            Initial covariance (default: the stationary one).
        """
        from filterpy.kalman import KalmanFilter

        kf = KalmanFilter(dim_x=self.n, dim_z=self.H.shape[0], dim_u=1)
        kf.F, kf.B, kf.H, kf.Q, kf.R = (self.F.copy(), self.G.copy(), self.H.copy(),
                                       self.Q.copy(), self.R.copy())
        kf.x = np.zeros((self.n, 1)) if x0 is None else np.reshape(np.asarray(x0, float), (-1, 1))
        kf.P = self.P.copy() if P0 is None else np.asarray(P0, dtype=float)
        return kf

    def run(self, z, u, x0=None):
        """Filter a record with the stationary gain.

        Parameters
        ----------
        z : array_like, (N, p) or (N,)
            Measurements.
        u : array_like, (N,)
            Known force held over each sample (``u[k]`` acts from ``k`` to ``k+1``).
        x0 : array_like, optional
            Initial estimate (default 0).

        Returns
        -------
        xs : ndarray, (N, n)
            A-posteriori estimates.
        innov : ndarray, (N, p)
            Innovations ``z - H x⁻``.
        """
        z = np.asarray(z, dtype=float).reshape(len(z), -1)
        u = np.asarray(u, dtype=float).ravel()
        x = np.zeros(self.n) if x0 is None else np.asarray(x0, dtype=float).copy()
        xs = np.empty((len(z), self.n))
        innov = np.empty_like(z)
        G = self.G[:, 0]
        for k in range(len(z)):
            if k > 0:
                x = self.F @ x + G * u[k - 1]
            e = z[k] - self.H @ x
            x = x + self.K @ e
            xs[k], innov[k] = x, e
        return xs, innov

    def posterior_covariance(self) -> np.ndarray:
        """Stationary a-posteriori covariance ``(I - K H) P``."""
        return (np.eye(self.n) - self.K @ self.H) @ self.P

    def innovation_covariance(self) -> np.ndarray:
        """Stationary innovation covariance ``H P Hᵀ + R``."""
        return self.H @ self.P @ self.H.T + self.R


def nees(err, P) -> np.ndarray:
    """Normalised estimation error squared ``eᵀ P⁻¹ e`` per sample.

    Parameters
    ----------
    err : array_like, (N, n)
        Estimation errors (estimate minus truth).
    P : array_like, (n, n)
        Their covariance (stationary).
    """
    err = np.asarray(err, dtype=float)
    Pi = np.linalg.inv(np.asarray(P, dtype=float))
    return np.einsum("ki,ij,kj->k", err, Pi, err)


def nis(innov, S) -> np.ndarray:
    """Normalised innovation squared ``νᵀ S⁻¹ ν`` per sample.

    Parameters
    ----------
    innov : array_like, (N, p)
        Innovations.
    S : array_like, (p, p)
        Innovation covariance.
    """
    return nees(innov, S)


def chi2_bounds(dof: int, n_samples: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided interval of the mean of ``n_samples`` independent chi-square(``dof``) values.

    Parameters
    ----------
    dof : int
        Degrees of freedom of one value (state or measurement dimension).
    n_samples : int
        Number of values averaged.
    confidence : float
        Probability inside the interval.

    Examples
    --------
    >>> lo, hi = chi2_bounds(2, 1000)
    >>> round(lo, 3), round(hi, 3)
    (1.878, 2.126)
    """
    a = (1 - confidence) / 2
    k = dof * n_samples
    return (float(scipy.stats.chi2.ppf(a, k)) / n_samples,
            float(scipy.stats.chi2.ppf(1 - a, k)) / n_samples)


def monte_carlo_nees(obs: StationaryObserver, *, runs: int, steps: int,
                     rng: np.random.Generator, u=None) -> dict:
    """NEES and NIS of the stationary filter on its own linear-Gaussian model.

    ``runs`` independent records of ``steps`` samples are drawn from
    ``x[k+1] = F x[k] + G u[k] + w``, ``z = H x + v`` (``w ~ N(0, Q)``, ``v ~ N(0, R)``,
    ``x[0] ~ N(0, P)``) and filtered with the stationary gain; at each step the NEES
    (with the stationary a-posteriori covariance) and the NIS are averaged over the
    runs and compared with the two-sided 95 % chi-square interval of a ``runs``-run
    average (Bar-Shalom et al. 2001, section 5.4).

    Parameters
    ----------
    obs : StationaryObserver
        The filter (and the model that generates the data).
    runs, steps : int
        Monte Carlo runs and samples per run.
    rng : numpy.random.Generator
        Source of the noise.
    u : array_like, optional
        Known input per step (default 0).

    Returns
    -------
    dict
        ``nees_mean``, ``nis_mean`` (averaged over runs and steps), their per-step
        bounds ``nees_bounds``, ``nis_bounds``, and the fractions of steps whose
        run-average lies inside (``nees_inside``, ``nis_inside``; about 0.95 for a
        consistent filter).
    """
    if runs < 1 or steps < 2:
        raise StagectlInputError("monte_carlo_nees needs runs >= 1 and steps >= 2")
    n, p = obs.n, obs.H.shape[0]
    u = np.zeros(steps) if u is None else np.asarray(u, dtype=float).ravel()
    Lq = np.linalg.cholesky(obs.Q + 1e-30 * np.eye(n))
    Lr = np.linalg.cholesky(obs.R)
    Lp = np.linalg.cholesky(obs.posterior_covariance() + 1e-30 * np.eye(n))
    Pp = obs.posterior_covariance()
    S = obs.innovation_covariance()
    ne = np.zeros((runs, steps))
    ni = np.zeros((runs, steps))
    for r in range(runs):
        x = Lp @ rng.standard_normal(n)
        z = np.empty((steps, p))
        xs_true = np.empty((steps, n))
        for k in range(steps):
            if k > 0:
                x = obs.F @ x + obs.G[:, 0] * u[k - 1] + Lq @ rng.standard_normal(n)
            xs_true[k] = x
            z[k] = obs.H @ x + Lr @ rng.standard_normal(p)
        # start the filter at a draw consistent with the stationary a-posteriori covariance
        xs, innov = obs.run(z, u, x0=None)
        ne[r] = nees(xs - xs_true, Pp)
        ni[r] = nis(innov, S)
    skip = min(steps // 2, 50)               # the filter starts from 0: skip its transient
    ne_m, ni_m = ne[:, skip:].mean(axis=0), ni[:, skip:].mean(axis=0)
    nb, ib = chi2_bounds(n, runs), chi2_bounds(p, runs)
    return {"nees_mean": float(ne_m.mean()), "nis_mean": float(ni_m.mean()),
            "nees_bounds": nb, "nis_bounds": ib,
            "nees_inside": float(np.mean((ne_m >= nb[0]) & (ne_m <= nb[1]))),
            "nis_inside": float(np.mean((ni_m >= ib[0]) & (ni_m <= ib[1]))),
            "runs": int(runs), "steps": int(steps), "dof_state": n, "dof_meas": p}
