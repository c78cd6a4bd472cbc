r"""The in-loop observer of a VCM axis for :class:`~stagectl.stages.vcm_xy.cascade.CascadeController`.

A stationary Kalman filter (:class:`stagectl.estimation.disturbance.StationaryObserver`)
runs at the position rate inside the compiled cascade kernel.  Its known input is
the motor force ``KF i`` (force constant times the mean measured coil current over
the last period) minus the friction force the compensation already applied; its
measurement is the table encoder (and, for the Y plant-model form, the coil
velocity the Y damping loop feeds back).  The model is augmented with a random-walk
disturbance forces:

- ``kinematic``: the axis as one rigid body of the moving mass ``M`` with the
  viscous friction ``mu`` of eq 5, states ``[x, v, d]``;
- ``model`` (Y): coil and guiding fin (``Mr + M1``) and table ``M2`` joined by the
  ``Keq``/``C2`` link (Wang et al. 2014, eqs 15-17 with the stiff coil connection
  K1 taken as rigid), states ``[x_t, v_t, x_c - x_t, v_c, d_t, d_c]``, one
  disturbance on the table (where its stiction waits behind the soft link) and one
  on the coil, measured table position and coil velocity.  X's plant-model form is the kinematic one (its coil
  connection, 1.5 kHz, is far above the loop).

The estimate ``d_hat`` (the sum of the disturbance states) is fed to the force compensation (``U_c -= d_hat / g``,
``g = Ki KF`` [N/V]) on top of the fixed ``KF sign(v_r)`` when the gains'
``friction_compensation`` is ``"observer"``; the velocity estimate replaces the
filtered backward difference when ``velocity_estimator`` is ``"kf"``.

Noise model: the encoder's quantisation as white noise of variance ``q^2/12`` plus
the Gaussian noise given; force noise of intensity ``force_psd`` [N^2*s] with the
motor force (unmodelled fast forces: cogging, current ripple); disturbance rate of
intensity ``disturbance_psd`` [N^2/s] (how fast friction and load may change).

References
----------
.. [1] F. Wang et al., "Dynamic modeling and control of a novel XY positioning stage for
   semiconductor packaging", Trans. Inst. Meas. Control 37(2), 2014.
.. [2] C. D. Johnson, "Accommodation of external disturbances in linear regulator and
   servomechanism problems", IEEE Trans. Automatic Control 16(6), 1971.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ...errors import StagectlInputError
from ...estimation.disturbance import StationaryObserver, check_variance
from .params import VcmStageParams
from .cascade import NO, CascadeGains, moving_mass

__all__ = ["AxisObserver", "OBSERVER_FORMS"]

OBSERVER_FORMS = ("kinematic", "model")


def _model(p: VcmStageParams, axis: str, form: str):
    """Continuous ``(A, B, H, Bd, Bt, labels, ix, iv)`` of the observer model
    (``Bt``: where a known force on the table acts)."""
    if form not in OBSERVER_FORMS:
        raise StagectlInputError(f"observer form must be one of {', '.join(OBSERVER_FORMS)}, "
                                 f"got {form!r}")
    if form == "kinematic" or axis == "x":
        M = moving_mass(p, axis)
        A = np.array([[0.0, 1.0], [0.0, -p.mu / M]])
        B = np.array([[0.0], [1.0 / M]])
        H = np.array([[1.0, 0.0]])
        return A, B, H, None, B, ["x", "v", "d"], 0, 1
    mc, mt = p.Mr + p.M1, p.M2
    # states x_t, v_t, q = x_c - x_t (link deflection), v_c
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, -(p.C2 + p.mu) / mt, p.Keq / mt, p.C2 / mt],
                  [0.0, -1.0, 0.0, 1.0],
                  [0.0, p.C2 / mc, -p.Keq / mc, -p.C2 / mc]])
    B = np.array([[0.0], [0.0], [0.0], [1.0 / mc]])
    Bd = np.array([[0.0, 0.0], [1.0 / mt, 0.0], [0.0, 0.0], [0.0, 1.0 / mc]])
    H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
    return A, B, H, Bd, Bd[:, :1], ["x_t", "v_t", "q_link", "v_c", "d_t", "d_c"], 0, 1


def _zoh_column(A, b, dt):
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = A, b
    return scipy.linalg.expm(M * dt)[:n, n:]


@dataclass(frozen=True)
class AxisObserver:
    """The observer of one axis and how the cascade kernel uses it.

    Attributes
    ----------
    obs : StationaryObserver
        Discrete model and stationary gain at the position rate.
    labels : list of str
        State names (the disturbance force ``d`` [N] last).
    ix, iv : int
        Indices of the table position and of the velocity fed back.
    use_velocity : bool
        Feed back the estimated velocity (instead of the filtered difference).
    friction_gain : float
        Fraction of ``d_hat`` fed to the force compensation (0: estimate only).
    KF : float
        Force constant of the model [N/A].
    g : float
        Force per control volt ``Ki KF`` [N/V].
    Gt : ndarray
        Discrete input column of a known force on the table (``(n, 1)``).
    coil_share : float
        Share of the nominal friction on the coil (the rest on the table) [1].
    friction_scale : bool
        The disturbance state is a friction-level correction acting through the
        compensator's friction shape (learnt while moving, held at rest).
    breakaway_rate : float
        Stick/slip logic: ramp of the break-away force while stuck [N/s] (0: none).
    stick_velocity : float
        Below this reference and estimated speed the table counts as stuck [m/s]
        (0: no stick/slip logic).
    stick_band : float
        While stuck, the break-away force ramps only with a position error beyond this [m].
    """

    obs: StationaryObserver
    labels: list
    ix: int
    iv: int
    use_velocity: bool
    friction_gain: float
    KF: float
    g: float
    Gt: np.ndarray | None = None
    coil_share: float = 1.0
    friction_scale: bool = False
    breakaway_rate: float = 0.0
    stick_velocity: float = 0.0
    stick_band: float = 0.0

    @classmethod
    def design(cls, p: VcmStageParams, axis: str, gains: CascadeGains, *, form: str | None = None,
               noise_std: float = 0.0) -> "AxisObserver":
        """The observer for ``gains`` (its ``observer_form``, ``force_psd``,
        ``disturbance_psd``, ``velocity_estimator``, ``friction_compensation``) on the
        model ``p``.

        Parameters
        ----------
        p : VcmStageParams
            The model the controller is designed on.
        axis : {"x", "y"}
            Axis.
        gains : CascadeGains
            Controller gains.
        form : {"kinematic", "model"}, optional
            Overrides ``gains.observer_form``.
        noise_std : float
            Gaussian encoder noise assumed on top of the quantisation [m].
        """
        form = gains.observer_form if form is None else form
        A, B, H, Bd, Bt, labels, ix, iv = _model(p, axis, form)
        if gains.disturbance_model == "friction" and Bd is not None:
            raise StagectlInputError("the friction-level disturbance model needs the kinematic "
                                     "observer form")
        q = float(p.encoder_resolution)
        check_variance("noise_std^2", noise_std ** 2)
        mv = [q * q / 12.0 + noise_std ** 2]
        if H.shape[0] == 2:
            mv.append(gains.coil_velocity_var)
        obs = StationaryObserver.design(A, B, H, dt=1.0 / gains.position_rate,
                                        force_psd=gains.force_psd,
                                        disturbance_psd=gains.disturbance_psd,
                                        meas_var=mv, Bd=Bd)
        # the table's known force, discretised like the motor force (ZOH)
        Aa = np.zeros((obs.n, obs.n))
        na = A.shape[0]
        Aa[:na, :na] = A
        Aa[:na, na:] = B if Bd is None else Bd
        Gt = _zoh_column(Aa, np.vstack([Bt, np.zeros((obs.n - na, 1))]), obs.dt)
        if obs.n > NO:
            raise StagectlInputError(f"observer has {obs.n} states, the kernel holds {NO}")
        return cls(obs=obs, labels=labels, ix=ix, iv=iv, Gt=Gt,
                   coil_share=float(p.friction_coil_share),
                   friction_scale=gains.disturbance_model == "friction",
                   use_velocity=gains.velocity_estimator == "kf",
                   friction_gain=1.0 if gains.friction_compensation == "observer" else 0.0,
                   KF=float(p.KF), g=float(gains.Ki * p.KF),
                   breakaway_rate=gains.breakaway_rate if gains.stiction == "breakaway" else 0.0,
                   stick_velocity=(gains.stick_velocity if gains.stiction != "none"
                                   and gains.friction_compensation == "observer" else 0.0),
                   stick_band=gains.stick_band)

    def pack(self) -> np.ndarray:
        """The kernel's observer parameters (layout of :mod:`stagectl.stages.vcm_xy.cascade`)."""
        o = self.obs
        n, nm = o.n, o.H.shape[0]
        F = np.zeros((NO, NO))
        F[:n, :n] = o.F
        G = np.zeros(NO)
        G[:n] = o.G[:, 0]
        Gt = np.zeros(NO)
        Gt[:n] = (o.G if self.Gt is None else self.Gt)[:, 0]
        K = np.zeros((NO, 2))
        K[:n, :nm] = o.K
        H = np.zeros((2, NO))
        H[:nm, :n] = o.H
        head = [1.0, n, nm, self.ix, self.iv, n - o.n_disturbances, float(self.use_velocity),
                self.friction_gain, self.KF, self.g, self.breakaway_rate, self.stick_velocity,
                self.stick_band, self.coil_share,
                (n - 1) if self.friction_scale else -1.0]
        return np.concatenate([head, F.ravel(), G, Gt, K.ravel(), H.ravel()])
