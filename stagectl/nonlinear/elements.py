"""Compiled laws of actuator-chain plant elements (:mod:`stagectl.plants.elements`).

Each law has the ``"input"`` element signature ``update(t, dt, w, x, p, z)`` and runs
once per controller tick inside the simulator's compiled loop; the factories give a
:class:`~stagectl.plants.elements.PlantElement` with the parameter layout the law reads.

- :func:`amplifier_element`: a second-order low-pass drive amplifier, discretised by
  zero-order hold at the tick, with output rails; the output of tick ``k`` is the
  filter state before the command of tick ``k`` acts (one sample of delay), clipped.
- :func:`rate_dependent_pi_element`: a Prandtl–Ishlinskii hysteresis whose play
  thresholds widen with the input rate ``r_i (1 + tau |da/dt|)`` beside an asymmetric
  memoryless part (Al Janaideh and Krejci 2013 [1]_; Gu et al. 2014 [2]_).
- :func:`log_creep_element`: logarithmic creep as one first-order lag per decade.

References
----------
.. [1] M. Al Janaideh, P. Krejci, "Inverse rate-dependent Prandtl-Ishlinskii model for
   feedforward compensation of hysteresis in a piezomicropositioning actuator",
   IEEE/ASME Trans. Mechatronics 18(5), 1498-1507, 2013.
.. [2] G.-Y. Gu, L.-M. Zhu, C.-Y. Su, "Modeling and compensation of asymmetric
   hysteresis nonlinearity for piezoceramic actuators with a modified Prandtl-Ishlinskii
   model", IEEE Trans. Industrial Electronics 61(3), 1583-1595, 2014.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from numba import njit
from .._numba_cache import package_cached

from ..errors import StagectlInputError
from ..plants.elements import PlantElement

__all__ = ["amplifier_update", "rate_dependent_pi_update", "rate_dependent_pi_run",
           "log_creep_update",
           "amplifier_element", "rate_dependent_pi_element", "log_creep_element",
           "numpy_sum"]


@package_cached
@njit
def numpy_sum(a, i0, n):
    """``numpy.sum(a[i0:i0 + n])`` with numpy's summation order (bit for bit).

    numpy adds fewer than 8 numbers in order and up to 128 in 8 interleaved partial
    sums (the leaves of its pairwise summation); longer sums are refused here.

    Parameters
    ----------
    a : ndarray
        Values.
    i0, n : int
        First index and count.
    """
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i0 + i]
        return res
    if n <= 128:
        r0, r1, r2, r3 = a[i0], a[i0 + 1], a[i0 + 2], a[i0 + 3]
        r4, r5, r6, r7 = a[i0 + 4], a[i0 + 5], a[i0 + 6], a[i0 + 7]
        m = n - n % 8
        for i in range(8, m, 8):
            r0 += a[i0 + i]
            r1 += a[i0 + i + 1]
            r2 += a[i0 + i + 2]
            r3 += a[i0 + i + 3]
            r4 += a[i0 + i + 4]
            r5 += a[i0 + i + 5]
            r6 += a[i0 + i + 6]
            r7 += a[i0 + i + 7]
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        for i in range(m, n):
            res += a[i0 + i]
        return res
    raise ValueError("numpy_sum: more than 128 values")


# ------------------------------------------------------------------------------ amplifier

@package_cached
@njit
def amplifier_update(t, dt, w, x, p, z):
    """Second-order low-pass amplifier with rails, one tick.

    ``p = (a00, a01, a10, a11, b0, b1, v_min, v_max)``: the zero-order-hold transition
    and input matrices at the tick and the rails [V]; ``x = (v, dv/dt, rail_clips)``;
    ``w = (v_command,)``; ``z = (v_out,)``: the filter output at the start of the tick,
    clipped to the rails (``rail_clips`` counts the clipped ticks).

    Parameters
    ----------
    t, dt : float
        Time and tick [s] (the matrices in ``p`` hold the tick).
    w, x, p, z : ndarray
        Inputs, state (in place), parameters and outputs (see above).
    """
    v = x[0]
    if v > p[7] or v < p[6]:
        x[2] += 1.0
        v = min(max(v, p[6]), p[7])
    z[0] = v
    u = w[0]
    x0 = x[0]
    x1 = x[1]
    x[0] = (p[0] * x0 + p[1] * x1) + p[4] * u
    x[1] = (p[2] * x0 + p[3] * x1) + p[5] * u


def amplifier_ad_bd(natural_frequency: float, damping_ratio: float, dt: float):
    """Zero-order-hold matrices ``(Ad (2, 2), Bd (2,))`` of the amplifier low-pass
    ``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` (state: output and its rate) at ``dt``.

    Parameters
    ----------
    natural_frequency : float
        Corner frequency [Hz].
    damping_ratio : float
        Damping ratio [1].
    dt : float
        Tick [s].
    """
    wn = 2.0 * math.pi * natural_frequency
    A = np.array([[0.0, 1.0], [-wn * wn, -2.0 * damping_ratio * wn]])
    B = np.array([[0.0], [wn * wn]])
    M = scipy.linalg.expm(np.block([[A, B], [np.zeros((1, 3))]]) * dt)
    return M[:2, :2], M[:2, 2]


def amplifier_element(command: str, output: str, *, natural_frequency: float,
                      damping_ratio: float, v_min: float, v_max: float, dt: float,
                      v0: float = 0.0, name: str | None = None) -> PlantElement:
    """A drive amplifier between a voltage command and the voltage it delivers.

    Parameters
    ----------
    command, output : str
        Signal names of the command (a plant input) and of the delivered voltage [V].
    natural_frequency : float
        Corner frequency of the second-order low-pass [Hz].
    damping_ratio : float
        Its damping ratio [1].
    v_min, v_max : float
        Output rails [V].
    dt : float
        Controller tick the filter is discretised at [s].
    v0 : float
        Initial output (at rest) [V].
    name : str, optional
        Label in errors.
    """
    if not (math.isfinite(dt) and dt > 0) or not v_max > v_min:
        raise StagectlInputError(f"amplifier needs dt > 0 and v_max > v_min (dt={dt}, "
                                 f"rails {v_min}..{v_max} V)")
    Ad, Bd = amplifier_ad_bd(natural_frequency, damping_ratio, dt)
    p = [Ad[0, 0], Ad[0, 1], Ad[1, 0], Ad[1, 1], Bd[0], Bd[1], v_min, v_max]
    return PlantElement(amplifier_update, "input", inputs=[command], outputs=[output],
                        params=p, state=[v0, 0.0, 0.0], dt=dt,
                        name=name or f"amplifier {command}->{output}")


# ----------------------------------------------------------- rate-dependent PI hysteresis

#: layout of :func:`rate_dependent_pi_update`'s parameters before the play grid
PI_U_MIN, PI_U_MAX, PI_STROKE, PI_STATIC, PI_ASYM, PI_P0, PI_RATE, PI_DT, PI_N = range(9)


@package_cached
@njit
def rate_dependent_pi_update(t, dt, w, x, p, z):
    """Rate-dependent asymmetric Prandtl–Ishlinskii hysteresis, one tick.

    With ``a = (clip(v, u_min, u_max) - u_min) / (u_max - u_min)`` the output is
    ``D [(1 - s) (P(a) - P_0) + s (a + k_a a (1 - a))]``, ``P`` the weighted sum of
    plays of thresholds ``r_i (1 + tau |a - a_prev| / T)``.

    ``p = (u_min, u_max, D, s, k_a, P_0, tau, T, n, r_1..r_n, w_1..w_n)``;
    ``x = (a_prev, z_1..z_n)`` (last normalised input, play outputs); ``w = (v,)``;
    ``z = (d,)``.  The rate uses the sample period ``T`` of the parameters.

    Parameters
    ----------
    t, dt : float
        Time and tick [s].
    w, x, p, z : ndarray
        Inputs, state (in place), parameters and outputs (see above).
    """
    lo = p[0]
    hi = p[1]
    a = (min(max(w[0], lo), hi) - lo) / (hi - lo)
    n = int(p[8])
    sc = 1.0 + p[6] * abs(a - x[0]) / p[7]
    x[0] = a
    s = 0.0
    for i in range(n):
        ri = p[9 + i] * sc
        zi = x[1 + i]
        if zi < a - ri:
            zi = a - ri
        elif zi > a + ri:
            zi = a + ri
        x[1 + i] = zi
        s += p[9 + n + i] * zi
    st = p[3]
    z[0] = p[2] * ((1.0 - st) * (s - p[5]) + st * (a + p[4] * a * (1.0 - a)))


@package_cached
@njit
def rate_dependent_pi_run(v, x, p, out):
    """:func:`rate_dependent_pi_update` over a record: one voltage per sample.

    Parameters
    ----------
    v : ndarray
        Voltages [V], one per sample period ``p[7]``.
    x : ndarray
        State, advanced in place (see :func:`rate_dependent_pi_update`).
    p : ndarray
        Parameters (see :func:`rate_dependent_pi_update`).
    out : ndarray
        Outputs [m], written.
    """
    w = np.zeros(1)
    z = np.zeros(1)
    for k in range(v.shape[0]):
        w[0] = v[k]
        rate_dependent_pi_update(0.0, p[7], w, x, p, z)
        out[k] = z[0]


def rate_dependent_pi_element(voltage: str, output: str, *, u_min: float, u_max: float,
                              stroke: float, static_fraction: float, asymmetry: float,
                              rate_time: float, thresholds, weights, dt: float,
                              name: str | None = None) -> PlantElement:
    """A rate-dependent PI hysteresis from a voltage to a displacement.

    Starts at negative saturation (every play at its threshold, the last input at
    ``u_min``).

    Parameters
    ----------
    voltage, output : str
        Signal names of the input [V] and the output [m].
    u_min, u_max : float
        Input range [V].
    stroke : float
        D, the quasi-static major-loop span [m].
    static_fraction, asymmetry : float
        s and k_a of the memoryless part [1].
    rate_time : float
        tau, the threshold widening per unit normalised rate [s].
    thresholds, weights : array_like
        The play grid r_i [1] and weights w_i [1].
    dt : float
        Sample period the rate is taken over (the controller tick) [s].
    name : str, optional
        Label in errors.
    """
    r = np.asarray(thresholds, dtype=float).ravel()
    wt = np.asarray(weights, dtype=float).ravel()
    if r.size != wt.size or r.size < 1:
        raise StagectlInputError("rate-dependent PI needs one weight per threshold")
    if not (math.isfinite(dt) and dt > 0) or not u_max > u_min:
        raise StagectlInputError("rate-dependent PI needs dt > 0 and u_max > u_min")
    p0 = float(np.sum(wt * r))
    head = [u_min, u_max, stroke, static_fraction, asymmetry, p0, rate_time, dt, r.size]
    return PlantElement(rate_dependent_pi_update, "input", inputs=[voltage], outputs=[output],
                        params=np.concatenate([head, r, wt]),
                        state=np.concatenate([[0.0], r]), dt=dt,
                        name=name or f"rate-dependent PI {voltage}->{output}")


# -------------------------------------------------------------------------------- creep

@package_cached
@njit
def log_creep_update(t, dt, w, x, p, z):
    """Log creep as first-order lags, one tick.

    ``p = (gamma, n, a_1..a_n)`` with ``a_i = exp(-T / tau_i)``; ``x = (c_0, c_1..c_n)``
    (the output at rest and the lags); ``w = (d,)``; ``z = (d + gamma sum(c_i - c_0),)``,
    the sum taken before the lags follow ``d``.

    Parameters
    ----------
    t, dt : float
        Time and tick [s].
    w, x, p, z : ndarray
        Inputs, state (in place), parameters and outputs (see above).
    """
    d = w[0]
    n = int(p[1])
    c0 = x[0]
    diff = np.empty(n)
    for i in range(n):
        diff[i] = x[1 + i] - c0
    extra = p[0] * numpy_sum(diff, 0, n)
    for i in range(n):
        a = p[2 + i]
        x[1 + i] = a * x[1 + i] + (1.0 - a) * d
    z[0] = d + extra


def log_creep_element(inp: str, output: str, *, per_decade: float, tau_min: float,
                      decades: int, dt: float, d0: float = 0.0,
                      name: str | None = None) -> PlantElement:
    """Logarithmic creep after a displacement: ``per_decade`` of it per decade of time.

    Parameters
    ----------
    inp, output : str
        Signal names of the displacement in and out [m].
    per_decade : float
        gamma, creep per decade [1].
    tau_min : float
        Shortest lag [s]; one lag per decade from it.
    decades : int
        Number of lags.
    dt : float
        Controller tick [s].
    d0 : float
        Displacement at rest at the start [m].
    name : str, optional
        Label in errors.
    """
    if not 1 <= decades <= 128 or not (math.isfinite(dt) and dt > 0) or not tau_min > 0:
        raise StagectlInputError("log creep needs 1 <= decades <= 128, tau_min > 0 and dt > 0")
    taus = tau_min * 10.0 ** np.arange(decades)
    a = np.exp(-dt / taus)
    return PlantElement(log_creep_update, "input", inputs=[inp], outputs=[output],
                        params=np.concatenate([[per_decade, decades], a]),
                        state=np.concatenate([[d0], np.full(decades, d0)]), dt=dt,
                        name=name or f"log creep {inp}->{output}")
