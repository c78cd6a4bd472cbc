"""The linearised cascade loop: the current loop lifted to the outer rate, the
in-loop observer's model and Kalman gain with exact derivatives, and the peak
sensitivity ``Ms`` of the loop broken at the current reference."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg

from ...cascade import CascadeGains
from .....errors import StagectlInputError
from ...plants import vcm_axis_matrices
from .problem import TUNED_FIELDS

def _zoh(A, B, dt):
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A * dt, B * dt
    E = scipy.linalg.expm(M)
    return E[:n, :n], E[:n, n:]


def _plant(p, axis, dt):
    A, B, C = vcm_axis_matrices(p, axis, drive=True)
    Ad, Bd = _zoh(A, B, dt)
    return Ad, Bd, C


def _current_loop(p, axis: str, gains: CascadeGains):
    """One current-loop tick of the plant with its current PI, state ``[x, I]`` (plant,
    PI integral): ``(Acl, Bcl)`` from the held current reference, the plant's output
    rows ``C`` and the ticks per outer period."""
    dt = 1.0 / gains.current_rate
    ndiv = int(round(gains.current_rate / gains.position_rate))
    Ad, Bd, C = _plant(p, axis, dt)
    n = Ad.shape[0]
    ci = C[2]                                            # coil current row
    Acl = np.zeros((n + 1, n + 1))
    Acl[:n, :n] = Ad - gains.Kcp * np.outer(Bd[:, 0], ci)
    Acl[:n, n] = Bd[:, 0]
    Acl[n, :n] = -dt * gains.Kci * ci
    Acl[n, n] = 1.0
    Bcl = np.concatenate([gains.Kcp * Bd[:, 0], [dt * gains.Kci]])
    return Acl, Bcl, C, ndiv


def lifted_loop(p, axis: str, gains: CascadeGains):
    """The current loop closed around the plant and lifted to the outer rate.

    Parameters
    ----------
    p : VcmStageParams
        Plant parameters (scalars).
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains
        Rates and the current PI (``Kcp``, ``Kci``).

    Returns
    -------
    (A4, B4, C2) : arrays
        State update over one outer period from the held current reference, and the
        rows of ``[pos_table, vel_coil]`` (friction and limits left out).
    """
    Acl, Bcl, C, ndiv = _current_loop(p, axis, gains)
    n = C.shape[1]
    A4, B4 = np.eye(n + 1), np.zeros(n + 1)
    for _ in range(ndiv):
        A4, B4 = Acl @ A4, Acl @ B4 + Bcl
    C2 = np.zeros((2, n + 1))
    C2[0, :n], C2[1, :n] = C[0], C[3]
    return A4, B4, C2


def _mean_current(p, axis: str, gains: CascadeGains):
    """Rows ``(Cm, Dm)`` of the mean measured coil current over one outer period (the
    observer's known input) in the lifted state of :func:`lifted_loop`: ``i_mean =
    Cm x_k + Dm i_ref,k`` (the currents at the start of each current-loop tick)."""
    Acl, Bcl, C, ndiv = _current_loop(p, axis, gains)
    n = C.shape[1]
    ci = np.concatenate([C[2], [0.0]])
    Aj, Bj = np.eye(n + 1), np.zeros(n + 1)
    Cm, Dm = np.zeros(n + 1), 0.0
    for _ in range(ndiv):
        Cm, Dm = Cm + ci @ Aj / ndiv, Dm + ci @ Bj / ndiv
        Aj, Bj = Acl @ Aj, Acl @ Bj + Bcl
    return Cm, Dm


def _plant_response(p, axis, gains, w):
    """Lifted responses to the held current reference on ``z = exp(j w Tp)``:
    ``(nw, 3)`` columns ``[pos_table, vel_coil, mean coil current]``."""
    A4, B4, C2 = lifted_loop(p, axis, gains)
    Cm, Dm = _mean_current(p, axis, gains)
    Tp = 1.0 / gains.position_rate
    z = np.exp(1j * w * Tp)
    I = np.eye(A4.shape[0])
    rows = np.vstack([C2, Cm])
    D = np.array([0.0, 0.0, Dm])
    return np.array([rows @ np.linalg.solve(zi * I - A4, B4) + D for zi in z]), z   # (nw, 3)


@dataclass(frozen=True)
class ObserverModel:
    """The in-loop observer of a VCM axis as the rollout uses it (kinematic form: states
    ``[x, v, d]``, measured position, force-noise and disturbance-rate covariances
    linear in the two intensities, :class:`stagectl.stages.vcm_xy.cascade_observer.AxisObserver`).

    Attributes
    ----------
    F, G, Gt : ndarray
        Discrete model ``(3, 3)`` and the input columns of the motor and table forces.
    H : ndarray
        Measurement row ``(3,)``.
    R : float
        Measurement variance [m^2].
    Q1, Q2 : ndarray
        Process covariance per unit ``force_psd`` and per unit ``disturbance_psd``.
    KF, g, coil_share : float
        Model force constant [N/A], force per control volt [N/V], coil's friction share.
    use_velocity : bool
        The damping loop feeds back the observer's velocity.
    friction_gain : float
        Fraction of the disturbance estimate fed to the force compensation [1].
    """

    F: np.ndarray
    G: np.ndarray
    Gt: np.ndarray
    H: np.ndarray
    R: float
    Q1: np.ndarray
    Q2: np.ndarray
    KF: float
    g: float
    coil_share: float
    use_velocity: bool
    friction_gain: float

    def state_scale(self, Tp: float) -> np.ndarray:
        """Typical sizes of the states for one unit of position: ``[1, 1/Tp, M/Tp^2]``
        (``M`` from the model's input column).

        Parameters
        ----------
        Tp : float
            Sample period [s].
        """
        M = 0.5 * Tp * Tp / self.G[0]                 # G[0] = Tp^2 / (2 M)
        return np.array([1.0, 1.0 / Tp, M / (Tp * Tp)])

    @classmethod
    def from_gains(cls, p, axis: str, gains: CascadeGains) -> "ObserverModel":
        """The observer ``gains`` run on the model ``p``.

        Parameters
        ----------
        p : VcmStageParams
            The model the controller is designed on.
        axis : {"x", "y"}
            Axis.
        gains : CascadeGains
            Gains with the observer in use (kinematic form, force disturbance model, no
            stick/slip logic: what the rollout mirrors).
        """
        from ...cascade_observer import AxisObserver

        bad = [f"{k} = {getattr(gains, k)!r}" for k, ok in (
            ("observer_form", gains.observer_form == "kinematic" or axis == "x"),
            ("disturbance_model", gains.disturbance_model == "force"),
            ("stiction", gains.stiction == "none")) if not ok]
        if bad:
            raise StagectlInputError("the tuner's rollout mirrors the kinematic observer with a "
                                     "force disturbance and no stick/slip logic; the start has "
                                     + ", ".join(bad))
        ob = AxisObserver.design(p, axis, gains)
        q1 = AxisObserver.design(p, axis, dataclasses.replace(gains, force_psd=1.0,
                                                              disturbance_psd=0.0)).obs.Q
        q2 = AxisObserver.design(p, axis, dataclasses.replace(gains, force_psd=0.0,
                                                              disturbance_psd=1.0)).obs.Q
        o = ob.obs
        return cls(F=o.F, G=o.G[:, 0], Gt=(o.G if ob.Gt is None else ob.Gt)[:, 0], H=o.H[0],
                   R=float(o.R[0, 0]), Q1=q1, Q2=q2, KF=ob.KF, g=ob.g,
                   coil_share=ob.coil_share, use_velocity=ob.use_velocity,
                   friction_gain=ob.friction_gain)


def observer_gain_function(om: ObserverModel, iterations: int = 16) -> ca.Function:
    r"""CasADi function ``(force_psd, disturbance_psd) -> K`` (the stationary filter gain,
    ``(3,)``) with exact derivatives: the a-priori Riccati solution by the structure-
    preserving doubling algorithm, a fixed number of iterations (quadratic convergence).

    Parameters
    ----------
    om : ObserverModel
        The observer.
    iterations : int
        Doubling steps (``2**iterations`` Riccati steps).

    References
    ----------
    .. [1] E. K.-W. Chu, H.-Y. Fan, W.-W. Lin, "A structure-preserving doubling algorithm
       for continuous-time algebraic Riccati equations", Linear Algebra Appl. 396, 2005
       (the discrete-time form, section 2).
    """
    qf, qd = ca.SX.sym("qf"), ca.SX.sym("qd")
    H = ca.DM(om.H).T                                       # (1, 3)
    A = ca.SX(ca.DM(om.F.T))
    Gm = ca.SX(ca.mtimes(H.T, H) / om.R)
    X = qf * ca.DM(om.Q1) + qd * ca.DM(om.Q2) + 1e-30 * ca.DM.eye(3)
    for _ in range(iterations):
        W = ca.inv(ca.SX.eye(3) + ca.mtimes(Gm, X))
        AW = ca.mtimes(A, W)
        A, Gm, X = (ca.mtimes(AW, A), Gm + ca.mtimes(ca.mtimes(AW, Gm), A.T),
                    X + ca.mtimes(ca.mtimes(A.T, X), ca.mtimes(W, A)))
    X = 0.5 * (X + X.T)
    PH = ca.mtimes(X, H.T)
    K = PH / (ca.mtimes(H, PH) + om.R)
    return ca.Function("observer_gain", [qf, qd], [K])


def _loop_function(coil: bool, Ki: float, Kv0: float, Tp: float, om: ObserverModel | None):
    """CasADi function ``(th, K, P, z) -> (Re, Im)`` of ``1 + L`` at one frequency, the
    loop broken at the current reference: ``th`` the :data:`TUNED_FIELDS` values, ``K``
    the observer gain, ``P`` the lifted plant responses ``[pos, vel_coil, i_mean]``
    (real, imaginary parts), ``z`` on the unit circle.  The observer (when ``om``) adds
    ``-d_hat / g`` (and its velocity) to the control volts; real arithmetic throughout."""
    th = ca.SX.sym("th", len(TUNED_FIELDS))
    K = ca.SX.sym("K", 3)
    P = ca.SX.sym("P", 6)
    zz = ca.SX.sym("z", 2)
    Kv, Kp, KI, tf = th[2], th[4], th[5], th[6]

    def mul(a, b):
        return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])

    def div(a, b):
        d = b[0] * b[0] + b[1] * b[1]
        return ((a[0] * b[0] + a[1] * b[1]) / d, (a[1] * b[0] - a[0] * b[1]) / d)

    z = (zz[0], zz[1])
    q = div((1.0, 0.0), z)
    ppos, pvel, pim = (P[0], P[1]), (P[2], P[3]), (P[4], P[5])
    one_m_q = (1 - q[0], -q[1])
    # position PI: Kp + KI Tp / (z - 1)
    pi = div((Tp * KI, 0.0), (z[0] - 1, z[1]))
    cpos = (Kp + pi[0], pi[1])
    a = Tp / (tf + Tp)
    filt = div((a, 0.0), (1 - (1 - a) * q[0], -(1 - a) * q[1]))
    if coil:
        vel = mul(filt, pvel)
    else:
        dpos = mul(one_m_q, ppos)
        vel = mul(filt, (dpos[0] / Tp, dpos[1] / Tp))
    re_u, im_u = mul(cpos, ppos)                       # volts per ampere of reference, feedback
    if om is not None:
        # x_hat = (zI - A_o)^-1 (B_o KF i_mean + z K pos), A_o = (I - K H) F, B_o = (I - K H) G
        # in scaled states (position, position per period, force moving it per period^2):
        # the matrices span 16 decades otherwise
        t = om.state_scale(Tp)
        Ti = ca.DM(np.diag(1.0 / t))
        Ts = ca.DM(np.diag(t))
        Ks = ca.mtimes(Ti, K)
        Hs = ca.mtimes(ca.DM(om.H).T, Ts)
        IKH = ca.SX.eye(3) - ca.mtimes(Ks, Hs)
        Ao = ca.mtimes(IKH, ca.DM(np.diag(1.0 / t) @ om.F @ np.diag(t)))
        Bo = ca.mtimes(IKH, ca.DM(om.G / t))
        rr = Bo * om.KF * pim[0] + Ks * (z[0] * ppos[0] - z[1] * ppos[1])
        ri = Bo * om.KF * pim[1] + Ks * (z[0] * ppos[1] + z[1] * ppos[0])
        Mr = z[0] * ca.SX.eye(3) - Ao
        Mi = z[1] * ca.SX.eye(3)
        M = ca.vertcat(ca.horzcat(Mr, -Mi), ca.horzcat(Mi, Mr))
        xs = ca.solve(M, ca.vertcat(rr, ri))
        xs = ca.vertcat(xs[:3] * t, xs[3:] * t)
        dh = (xs[2], xs[5])
        fg = om.friction_gain / om.g
        re_u, im_u = re_u + fg * dh[0], im_u + fg * dh[1]
        if om.use_velocity:
            vel = (xs[1], xs[4])
    re_u, im_u = re_u + Kv * Kv0 * vel[0], im_u + Kv * Kv0 * vel[1]
    return ca.Function("one_plus_L", [th, K, P, zz], [1 + Ki * re_u, Ki * im_u])


def _gain_vector(gains: CascadeGains) -> np.ndarray:
    return np.array([float(getattr(gains, k)) for k in TUNED_FIELDS])


def peak_sensitivity(p, axis: str, gains: CascadeGains, *, n: int = 400) -> float:
    """Peak sensitivity ``Ms`` of the linearised cascade loop (broken at the current
    reference, current loop lifted to the outer rate, friction left out; with the
    gains' in-loop observer when they use one).

    Parameters
    ----------
    p : VcmStageParams
        Plant parameters (scalars).
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains
        Gains.
    n : int
        Frequency grid points (log-spaced up to Nyquist).
    """
    return peak_sensitivities([p], axis, gains, n=n)[0]


def peak_sensitivities(plants, axis: str, gains: CascadeGains, *, n: int = 400,
                       model=None) -> list:
    """:func:`peak_sensitivity` of each plant, the controller (its observer) designed
    on ``model``, as the simulator runs a batch (the loop function built once).

    Parameters
    ----------
    plants : sequence of VcmStageParams
        Plants (scalars).
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains
        Gains.
    n : int
        Frequency grid points (log-spaced up to Nyquist).
    model : VcmStageParams, optional
        The plant the observer is designed on (default: each plant itself).
    """
    Tp = 1.0 / gains.position_rate
    w = np.logspace(0, math.log10(0.999 * math.pi / Tp), n)
    coil = gains.velocity_feedback == "coil"
    cache = {}

    def loop_for(q):
        key = id(q) if model is None else None
        if key not in cache:
            om, K = None, np.zeros(3)
            if gains.uses_observer:
                from ...cascade_observer import AxisObserver

                om = ObserverModel.from_gains(q, axis, gains)
                K = AxisObserver.design(q, axis, gains).obs.K[:, 0]
            f = _loop_function(coil, gains.Ki, gains.Kv0, Tp, om).map(len(w))
            cache[key] = (f, K)
        return cache[key]

    out = []
    for q in plants:
        f, K = loop_for(q if model is None else model)
        P, z = _plant_response(q, axis, gains, w)
        PR = np.vstack([P.real[:, 0], P.imag[:, 0], P.real[:, 1], P.imag[:, 1], P.real[:, 2],
                        P.imag[:, 2]])
        re, im = f(_gain_vector(gains), K, PR, np.vstack([z.real, z.imag]))
        out.append(float(np.max(1.0 / np.hypot(np.asarray(re), np.asarray(im)))))
    return out
