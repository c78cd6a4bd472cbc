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
- ``full`` (Y): as ``model`` with the coil and the fin apart, joined by their stiff
  connection ``K1``/``C1`` (the 1.7 kHz mode the coil velocity sees), states
  ``[x_t, v_t, x_f - x_t, v_f, x_c - x_f, v_c, d_t, d_c]``;
- ``table`` (Y, for the link-force loop): the table ``M2`` alone, its known force
  the link force measured from the coil position (the integrated coil velocity) and
  the table encoder, states ``[x_t, v_t, d_t]``;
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
from ._kernel import NM, NO
from .gains import CascadeGains, moving_mass

__all__ = ["AxisObserver", "OBSERVER_FORMS", "state_feedback_gain", "link_frequency",
           "link_loop_gains"]

OBSERVER_FORMS = ("kinematic", "model", "full", "table")


def _model(p: VcmStageParams, axis: str, form: str, friction_scale: bool = False,
           coil_position: bool = False):
    """Continuous ``(A, B, H, Bd, Bt, labels, ix, iv)`` of the observer model
    (``Bt``: where a known force on the table acts); with ``friction_scale`` (``full``
    form) the coil disturbance is replaced by a friction-level state ``f_scale``, the
    nominal friction of coil and table scaled by it; with ``coil_position`` (``model``
    and ``full`` forms) the coil position is a third measurement."""
    if form not in OBSERVER_FORMS:
        raise StagectlInputError(f"observer form must be one of {', '.join(OBSERVER_FORMS)}, "
                                 f"got {form!r}")
    if form in ("table", "kinematic") or axis == "x":
        # one rigid body: the moving mass, or (form "table", position_loop "link") the
        # Y table alone, driven by the measured link force
        table = form == "table"
        M = p.M2 if table else moving_mass(p, axis)
        A = np.array([[0.0, 1.0], [0.0, -p.mu / M]])
        B = np.array([[0.0], [1.0 / M]])
        labels = ["x_t", "v_t", "d_t"] if table else ["x", "v", "d"]
        return A, B, np.array([[1.0, 0.0]]), None, B, labels, 0, 1
    if form == "full":
        mr, mf, mt = p.Mr, p.M1, p.M2
        # states x_t, v_t, q = x_f - x_t (link), v_f (fin), q1 = x_c - x_f (coil connection), v_c
        A = np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
                      [0.0, -(p.C2 + p.mu) / mt, p.Keq / mt, p.C2 / mt, 0.0, 0.0],
                      [0.0, -1.0, 0.0, 1.0, 0.0, 0.0],
                      [0.0, p.C2 / mf, -p.Keq / mf, -(p.C1 + p.C2) / mf, p.K1 / mf, p.C1 / mf],
                      [0.0, 0.0, 0.0, -1.0, 0.0, 1.0],
                      [0.0, 0.0, 0.0, p.C1 / mr, -p.K1 / mr, -p.C1 / mr]])
        B = np.array([[0.0], [0.0], [0.0], [0.0], [0.0], [1.0 / mr]])
        Bd = np.zeros((6, 2))
        Bd[1, 0], Bd[5, 1] = 1.0 / mt, 1.0 / mr
        H = np.zeros((3 if coil_position else 2, 6))
        H[0, 0], H[1, 5] = 1.0, 1.0
        if coil_position:
            H[2, 0], H[2, 2], H[2, 4] = 1.0, 1.0, 1.0     # x_c = x_t + q + q1
        labels = ["x_t", "v_t", "q_link", "v_f", "q_K1", "v_c", "d_t", "d_c"]
        Bt = Bd[:, :1].copy()                       # a known force on the table
        if friction_scale:
            fc, ft = _nominal_friction(p)
            # one state: the level in newtons of the total Coulomb friction, shared as the
            # friction is (a second, additive force would leave the link deflection and the
            # table force indistinguishable at rest)
            Bd = np.zeros((6, 1))
            Bd[1, 0], Bd[5, 0] = -ft / (fc + ft) / mt, -fc / (fc + ft) / mr
            labels = labels[:6] + ["f_scale"]
        return A, B, H, Bd, Bt, labels, 0, 1
    mc, mt = p.Mr + p.M1, p.M2
    # states x_t, v_t, q = x_c - x_t (link deflection), v_c
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [0.0, -(p.C2 + p.mu) / mt, p.Keq / mt, p.C2 / mt],
                  [0.0, -1.0, 0.0, 1.0],
                  [0.0, p.C2 / mc, -p.Keq / mc, -p.C2 / mc]])
    B = np.array([[0.0], [0.0], [0.0], [1.0 / mc]])
    Bd = np.array([[0.0, 0.0], [1.0 / mt, 0.0], [0.0, 0.0], [0.0, 1.0 / mc]])
    H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
                 + ([[1.0, 0.0, 1.0, 0.0]] if coil_position else []))
    return A, B, H, Bd, Bd[:, :1], ["x_t", "v_t", "q_link", "v_c", "d_t", "d_c"], 0, 1


def _nominal_friction(p: VcmStageParams):
    """Coulomb friction of the coil and of the table [N] (eq 5, split by the coil share)."""
    return float(p.Fc * p.friction_coil_share), float(p.Fc * (1 - p.friction_coil_share))


def link_frequency(p: VcmStageParams) -> float:
    """Natural frequency of the Y fin-table link with the coil and fin as one body
    [rad/s]: ``sqrt(Keq (1/(Mr + M1) + 1/M2))`` (67 Hz nominal).

    Parameters
    ----------
    p : VcmStageParams
        The model.

    Examples
    --------
    >>> from stagectl.stages.vcm_xy.params import load_vcm
    >>> round(link_frequency(load_vcm()[0]) / (2 * np.pi), 1)
    67.5
    """
    return float(np.sqrt(p.Keq * (1.0 / (p.Mr + p.M1) + 1.0 / p.M2)))


def state_feedback_gain(p: VcmStageParams, gains: CascadeGains) -> np.ndarray:
    r"""Gain row ``[k_x, k_v, k_q, k_c, k_I]`` of the Y state feedback [N/m, N*s/m,
    N/m, N*s/m, N/(m*s)] on the plant-model states ``[x_t, v_t, q, v_c]`` and the
    integral of the table position error, by pole placement (Ackermann) on the
    zero-order-hold model at the position rate.

    The continuous poles placed: the table's rigid-body pair at ``-w`` (critically
    damped, ``w = gains.state_bandwidth``), the integrator's at
    ``-gains.state_integral_ratio * w``, and the link mode at its open-loop frequency
    (:func:`link_frequency`) with the damping ``gains.state_link_damping`` (0.19 open
    loop): the link is damped, not stiffened, so the motor force stays within what the
    48 V drive gives through ``Lm``.

    Parameters
    ----------
    p : VcmStageParams
        The model the controller is designed on.
    gains : CascadeGains
        Supplies ``state_bandwidth``, ``state_link_damping``, ``state_integral_ratio``
        and ``position_rate``.

    References
    ----------
    .. [1] G. F. Franklin, J. D. Powell, M. Workman, *Digital Control of Dynamic
       Systems*, 3rd ed., Addison-Wesley, 1998, ch. 8 (pole placement, integral
       control and disturbance estimation with the estimator in the loop).
    """
    import control as ct

    A, B, *_ = _model(p, "y", "model")
    dt = 1.0 / gains.position_rate
    n = A.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, 0] = 1.0                                   # integral of the table position
    Ba = np.vstack([B, [[0.0]]])
    M = np.zeros((n + 2, n + 2))
    M[:n + 1, :n + 1], M[:n + 1, n + 1:] = Aa, Ba
    E = scipy.linalg.expm(M * dt)
    F, G = E[:n + 1, :n + 1], E[:n + 1, n + 1:]
    w = gains.state_bandwidth
    wl, zl = link_frequency(p), gains.state_link_damping
    s_link = wl * (-zl + 1j * np.sqrt(max(1.0 - zl * zl, 0.0)))
    poles = [-w, -w, s_link, np.conj(s_link)]
    if gains.state_integral_ratio == 0:             # no integrator: the observer's d_t carries it
        K = np.real(np.asarray(ct.acker(F[:n, :n], G[:n], np.exp(np.array(poles) * dt)))).ravel()
        return np.r_[K, 0.0]
    poles.append(-gains.state_integral_ratio * w)
    return np.real(np.asarray(ct.acker(F, G, np.exp(np.array(poles) * dt)))).ravel()


#: time constant of the link-force loop's learning of the table's break-away level [s]
LINK_LEARN_TIME = 5e-3
#: the link-force loop learns the break-away level while the reference moves faster than
#: this multiple of the nominal compensation's linear zone [1]
LINK_LEARN_SPEED_RATIO = 2.5


def link_loop_gains(p: VcmStageParams, gains: CascadeGains) -> tuple:
    r"""Gains of the Y link-force loop (``position_loop = "link"``), SI.

    The table loop is the design rule's critically damped rigid-body loop on the
    table mass alone, ``K = M_2 w^2``, ``C = 2 z M_2 w``, ``K_I = K r w`` with
    ``w = gains.state_bandwidth``, ``z = gains.link_table_damping`` (1: critically
    damped) and ``r = gains.state_integral_ratio``: its closed
    loop (with the link force as a perfect actuator) has the characteristic polynomial
    ``M_2 s^3 + C s^2 + K s + K_I``.  The coil loop that sets the link deflection is a
    PD on the coil and fin, ``K_c = (M_r + M_1) w_c^2``, ``C_c = 2 z_c (M_r + M_1) w_c``
    (``w_c = gains.link_coil_bandwidth``, ``z_c = gains.link_coil_damping``).

    Parameters
    ----------
    p : VcmStageParams
        The model the controller is designed on.
    gains : CascadeGains
        Supplies ``state_bandwidth``, ``state_integral_ratio``, ``link_coil_bandwidth``
        and ``link_coil_damping``.

    Returns
    -------
    tuple of float
        ``(K, C, K_I, M2, Mr + M1, Keq, C2, K_c, C_c, mu, w_x, K_Ic, v_stick, e_db,
        F_s0, v_learn, learn, ramp, F_c0, share, persist, filter, shrink, e_slip,
        t_park)``: the
        gains, the crossover of the coil-and-fin velocity, the coil integral, and the
        stick logic (``_link_stiction`` of the kernel): stick speed (0: off), band, the
        model's table static friction ``Fst (1 - friction_coil_share)`` the break-away
        level starts from, the speed below which it is learnt (the Stribeck velocity),
        the learning step per tick, the break-away ramp [N/s], the coil's static
        friction, the link fields of ``gains``, its slip band [m] and the delay of its
        parking at rest [s] (0: off).
    """
    w, r = gains.state_bandwidth, gains.state_integral_ratio
    mt, mc = float(p.M2), float(p.Mr + p.M1)
    K = mt * w * w
    wc, zc = gains.link_coil_bandwidth, gains.link_coil_damping
    return (K, 2.0 * gains.link_table_damping * mt * w, K * r * w, mt, mc, float(p.Keq),
            float(p.C2),
            mc * wc * wc, 2.0 * zc * mc * wc, float(p.mu), gains.link_velocity_crossover,
            mc * wc * wc * wc * gains.link_coil_integral_ratio,
            gains.stick_velocity if gains.stiction != "none" else 0.0,
            gains.stick_band, float(p.Fst * (1.0 - p.friction_coil_share)),
            LINK_LEARN_SPEED_RATIO * gains.friction_linear_zone,
            min(1.0, 1.0 / (gains.position_rate * LINK_LEARN_TIME)),
            gains.breakaway_rate if gains.stiction == "breakaway" else 0.0,
            float(p.Fst * p.friction_coil_share), gains.link_breakaway_share,
            gains.link_stick_persist, gains.link_force_filter, gains.link_overshoot_shrink,
            gains.link_slip_band, gains.link_park_delay)


#: what each observer state is compared with in the kernel's state feedback (the roles
#: of :mod:`stagectl.stages.vcm_xy.cascade`): table position, table velocity, link
#: deflection, coil/fin velocity, table and coil disturbance forces
_ROLES = {"x_t": 1, "v_t": 2, "q_link": 3, "v_f": 4, "v_c": 4, "q_K1": 0, "d_t": 5, "d_c": 6,
          "f_scale": 7}


def _state_roles(labels, k, mass_split):
    """Gains and roles per observer state: the reduced model's coil-and-fin velocity
    gain is split over the fin and the coil velocities by their masses (the centre of
    mass of the two, which the 1.7 kHz coil connection mode leaves alone)."""
    gain = np.zeros(len(labels))
    role = np.zeros(len(labels))
    for i, name in enumerate(labels):
        role[i] = _ROLES[name]
        if name == "x_t":
            gain[i] = k[0]
        elif name == "v_t":
            gain[i] = k[1]
        elif name == "q_link":
            gain[i] = k[2]
        elif name == "v_c":
            gain[i] = k[3] * (1.0 - mass_split)
        elif name == "v_f":
            gain[i] = k[3] * mass_split
    return gain, role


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
    state_gain : ndarray, optional
        Gain row of the Y state feedback (:func:`state_feedback_gain`); None: the cascade.
    Keq : float
        Link stiffness of the model [N/m] (the state feedback's deflection shift).
    state_stick_velocity : float
        State feedback: below this reference and estimated table speed the disturbance
        estimates are held (0: never) [m/s].
    mass_split : float
        ``full`` form: the fin's share ``M1 / (Mr + M1)`` of the coil-and-fin velocity
        gain (the coil's the rest); 0 with the ``model`` form [1].
    state_breakaway_rate : float
        State feedback: while the table is stuck off target, the held table force
        ramps at this rate towards the target [N/s] (0: held only).
    friction_regressor : tuple of float
        Friction-level state of the ``full`` form: the nominal Coulomb friction of the
        coil and of the table [N] and the viscous coefficient [N*s/m] it scales (zeros
        without that state).
    link_gains : tuple of float, optional
        Link-force loop (``position_loop = "link"``, :func:`link_loop_gains`): table
        stiffness, damping and integral gain [N/m, N*s/m, N/(m*s)], table and
        coil-and-fin masses [kg], link stiffness and damping [N/m, N*s/m], coil loop
        stiffness and damping [N/m, N*s/m], viscous coefficient [N*s/m]; None: off.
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
    state_gain: np.ndarray | None = None
    Keq: float = 0.0
    state_stick_velocity: float = 0.0
    mass_split: float = 0.0
    state_breakaway_rate: float = 0.0
    friction_regressor: tuple = (0.0, 0.0, 0.0)
    link_gains: tuple | None = None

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
        fscale = gains.disturbance_model == "friction" and form == "full"
        A, B, H, Bd, Bt, labels, ix, iv = _model(p, axis, form, fscale,
                                                 gains.coil_position_var > 0)
        if gains.disturbance_model == "friction" and Bd is not None and not fscale:
            raise StagectlInputError("the friction-level disturbance model needs the kinematic "
                                     "or the full observer form")
        q = float(p.encoder_resolution)
        check_variance("noise_std^2", noise_std ** 2)
        mv = [q * q / 12.0 + noise_std ** 2]
        if H.shape[0] >= 2:
            mv.append(gains.coil_velocity_var)
        if H.shape[0] == 3:
            mv.append(gains.coil_position_var)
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
        state_gain = None
        if gains.position_loop == "state":
            if axis != "y" or form not in ("model", "full"):
                raise StagectlInputError("position_loop 'state' is the Y axis's, with the "
                                         "plant-model observer form")
            state_gain = state_feedback_gain(p, gains)
        link = None
        if gains.position_loop == "link":
            if axis != "y" or form != "table":
                raise StagectlInputError("position_loop 'link' is the Y axis's, with the "
                                         "table observer form")
            link = link_loop_gains(p, gains)
        return cls(obs=obs, link_gains=link, labels=labels, ix=ix, iv=iv, Gt=Gt, state_gain=state_gain,
                   Keq=float(p.Keq), mass_split=float(p.M1 / (p.Mr + p.M1)) if form == "full" else 0.0,
                   state_stick_velocity=gains.stick_velocity if gains.stiction != "none" else 0.0,
                   state_breakaway_rate=(gains.breakaway_rate if gains.stiction == "breakaway"
                                         else 0.0),
                   friction_regressor=((*_nominal_friction(p), float(p.mu)) if fscale
                                       else (0.0, 0.0, 0.0)),
                   coil_share=float(p.friction_coil_share),
                   friction_scale=gains.disturbance_model == "friction",
                   use_velocity=gains.velocity_estimator == "kf",
                   friction_gain=1.0 if gains.friction_compensation == "observer" else 0.0,
                   KF=float(p.KF), g=float(gains.Ki * p.KF),
                   breakaway_rate=gains.breakaway_rate if gains.stiction == "breakaway" else 0.0,
                   stick_velocity=(gains.stick_velocity if gains.stiction != "none"
                                   and gains.friction_compensation == "observer"
                                   and gains.position_loop == "cascade" else 0.0),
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
        K = np.zeros((NO, NM))
        K[:n, :nm] = o.K
        H = np.zeros((NM, NO))
        H[:nm, :n] = o.H
        head = [1.0, n, nm, self.ix, self.iv, n - o.n_disturbances, float(self.use_velocity),
                self.friction_gain, self.KF, self.g, self.breakaway_rate, self.stick_velocity,
                self.stick_band, self.coil_share,
                float(self.labels.index("f_scale")) if "f_scale" in self.labels
                else (n - 1) if self.friction_scale else -1.0]
        sf = np.zeros(9 + 2 * NO)
        sf[1] = 9.0 if self.link_gains is not None else 5.0   # reference columns before the test signals
        if self.state_gain is not None:
            k = self.state_gain
            sf[:9] = (1.0, 9.0, k[4], self.Keq, self.state_stick_velocity,
                      self.state_breakaway_rate, *self.friction_regressor)
            gain, role = _state_roles(self.labels, k, self.mass_split)
            sf[9:9 + len(gain)] = gain
            sf[9 + NO:9 + NO + len(role)] = role
        lk = np.zeros(26)
        if self.link_gains is not None:
            lk[0] = 1.0
            lk[1:] = self.link_gains
        return np.concatenate([head, F.ravel(), G, Gt, K.ravel(), H.ravel(), sf, lk])
