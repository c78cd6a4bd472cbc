r"""Loop margins, sensitivities and a discrete-safe closed-loop bandwidth.

For a SISO loop transfer :math:`L` (negative feedback, the loop broken at one
point) with sensitivity :math:`S = 1/(1+L)` and complementary sensitivity
:math:`T = L/(1+L)`:

- gain crossover :math:`|L(j\omega_c)| = 1`, phase margin
  :math:`|180^\circ + \angle L(j\omega_c)|` wrapped to [0, 180] (smallest over all
  crossovers: an inner loop under a closed outer loop crosses twice, once with a
  phase lead);
- gain margin :math:`-20\log_{10}|L|` at the phase crossovers
  :math:`\angle L = -180^\circ` where :math:`|L| < 1` (smallest);
- disk margin (skew 0, the balanced disk) :math:`\alpha = 1/\max_\omega |S - 1/2|`
  (Seiler, Packard & Gahinet 2020): the loop stays stable for every gain/phase
  perturbation :math:`f` in the disk :math:`|(f - 1)/(f + 1)| < \alpha/2`, i.e. gains
  in :math:`[(2 - \alpha)/(2 + \alpha), (2 + \alpha)/(2 - \alpha)]` with the phase
  :math:`2\arctan(\alpha/2)`;
- :math:`M_s = \max|S|`, :math:`M_t = \max|T|`;
- bandwidth: first frequency where :math:`|T|` falls 3 dB below :math:`|T(0)|`
  (for a :math:`T` that vanishes at DC, the last fall through -3 dB).

All of it is evaluated on a dense logarithmic grid (up to the Nyquist frequency of
a discrete loop) and refined by root finding, so it works on continuous and
discrete loops alike.  ``control.bandwidth`` fails on discrete systems (its
bracketing assumes a continuous response); :func:`bandwidth` here does not.

References
----------
P. Seiler, A. Packard, P. Gahinet, "An introduction to disk margins", IEEE Control
Systems Magazine 40(5), 2020.
K. J. Åström, R. M. Murray, *Feedback Systems*, 2nd ed., Princeton, 2021, ch. 10-12.
S. Skogestad, I. Postlethwaite, *Multivariable Feedback Control*, 2nd ed., Wiley,
2005, section 2.4.5 (bandwidth).

Examples
--------
>>> import control as ct
>>> m = loop_margins(ct.tf([1], [1, 1, 0]))      # L = 1 / (s (s + 1))
>>> round(m.phase_margin_deg, 2), m.gain_margin_db
(51.83, inf)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import control as ct
import numpy as np
from scipy.optimize import brentq

from ..errors import StagectlInputError

__all__ = ["LoopMargins", "loop_margins", "bandwidth", "frequency_grid", "evaluate",
           "lightly_damped_modes", "disk_margin", "STABILITY_TOL"]


def _siso(sys, what: str = "loop"):
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise StagectlInputError(f"{what} must be SISO, got {sys.noutputs}x{sys.ninputs}")


def evaluate(sys, omega) -> np.ndarray:
    """Complex frequency response of a SISO system at ``omega`` [rad/s].

    Parameters
    ----------
    sys : control.LTI
        Continuous (``s = j omega``) or discrete (``z = exp(j omega dt)``) system.
    omega : array_like
        Frequencies [rad/s].
    """
    _siso(sys, "system")
    w = np.atleast_1d(np.asarray(omega, dtype=float))
    x = np.exp(1j * w * sys.dt) if ct.isdtime(sys, strict=True) else 1j * w
    out = _state_space_response(sys, x)
    return np.asarray(sys(x), dtype=complex).reshape(-1) if out is None else out


def _state_space_response(sys, x):
    """``C (x I - A)^-1 B + D`` of a state-space system at the points ``x``, as
    python-control evaluates it without Slycot (a solve and a product per point), in one
    batched solve instead of its Python loop over the points: the same LAPACK solve and
    product for each point, so the same numbers.  None where python-control's own path
    applies (Slycot installed, a transfer function, at most one state, a pole on the
    points: its values and warning)."""
    if _HAVE_SLYCOT or not isinstance(sys, ct.StateSpace) or sys.nstates <= 1:
        return None
    x = np.atleast_1d(x).astype(complex, copy=False)
    out = np.empty(x.size, dtype=complex)
    eye = np.eye(sys.nstates)
    for i in range(0, x.size, 256):                     # blocks: small temporaries
        xi = x[i:i + 256]
        try:
            xr = np.linalg.solve(xi[:, None, None] * eye - sys.A, sys.B)
        except np.linalg.LinAlgError:
            return None
        out[i:i + xi.size] = (sys.C @ xr + sys.D).reshape(-1)
    return out


_HAVE_SLYCOT = ct.slycot_check()         # python-control's own test of its Slycot path


def frequency_grid(sys, n: int = 4000, *, w_min: float | None = None,
                   w_max: float | None = None) -> np.ndarray:
    """Logarithmic grid [rad/s] covering the dynamics of ``sys``.

    Parameters
    ----------
    sys : control.LTI
        The system.
    n : int
        Number of points.
    w_min, w_max : float, optional
        Limits [rad/s]; default: two decades around the pole magnitudes, and for a
        discrete system up to 0.999 of the Nyquist frequency and down to at most
        seven decades below it.
    """
    p = np.asarray(ct.poles(sys), dtype=complex)
    if ct.isdtime(sys, strict=True):
        p = p[np.abs(p) > 1e-12]
        p = np.log(p.astype(complex)) / sys.dt
    mags = np.abs(p)
    mags = mags[(mags > 0) & np.isfinite(mags)]
    lo = (mags.min() / 100 if mags.size else 1e-2)
    hi = (mags.max() * 100 if mags.size else 1e4)
    if ct.isdtime(sys, strict=True):
        hi = 0.999 * math.pi / sys.dt
        lo = min(max(lo, hi * 1e-7), hi / 1e5)           # at most 12 decades
    lo = w_min if w_min is not None else lo
    hi = w_max if w_max is not None else hi
    if not 0 < lo < hi:
        raise StagectlInputError(f"frequency grid limits {lo} .. {hi} rad/s are not increasing")
    return np.logspace(np.log10(lo), np.log10(hi), int(n))


def _refine(f, w, idx):
    """Roots of ``f(log w)`` bracketed by grid points ``idx, idx+1``."""
    out = []
    for i in idx:
        a, b = math.log(w[i]), math.log(w[i + 1])
        try:
            out.append(math.exp(brentq(lambda x: f(math.exp(x)), a, b, xtol=1e-12)))
        except ValueError:
            out.append(math.sqrt(w[i] * w[i + 1]))
    return np.array(out)


def bandwidth(sys, dbdrop: float = -3.0, *, omega=None) -> float:
    """First frequency [rad/s] where ``|sys|`` falls ``dbdrop`` dB below its DC gain.

    Works on discrete systems (searched up to the Nyquist frequency), unlike
    ``control.bandwidth`` in python-control 0.10.

    Parameters
    ----------
    sys : control.LTI
        SISO system with a finite, nonzero DC gain (a closed loop).
    dbdrop : float
        Drop that defines the bandwidth [dB], negative.
    omega : array_like, optional
        Search grid [rad/s] (default :func:`frequency_grid`).

    Returns
    -------
    float
        The bandwidth [rad/s]; ``nan`` if the response stays above the level over
        the grid, ``inf`` never (a finite grid).

    Examples
    --------
    >>> import control as ct
    >>> round(bandwidth(ct.tf([1], [1, 1]), -10 * math.log10(2)), 6)   # 1/sqrt(2) at 1 rad/s
    1.0
    >>> round(bandwidth(ct.tf([1], [1, 1])), 4)          # -3 dB, control.bandwidth's default
    0.9976
    """
    _siso(sys, "system")
    if not dbdrop < 0:
        raise StagectlInputError(f"dbdrop={dbdrop} must be negative")
    w = frequency_grid(sys) if omega is None else np.asarray(omega, dtype=float)
    g0 = abs(complex(np.squeeze(ct.dcgain(sys))))
    if not (np.isfinite(g0) and g0 > 0):
        raise StagectlInputError("bandwidth needs a finite, nonzero DC gain")
    level = g0 * 10 ** (dbdrop / 20)
    mag = np.abs(evaluate(sys, w))
    below = np.nonzero(mag < level)[0]
    if below.size == 0:
        return float("nan")
    i = below[0]
    if i == 0:
        return float(w[0])
    f = lambda x: abs(evaluate(sys, [x])[0]) - level  # noqa: E731
    return float(_refine(f, w, [i - 1])[0])


def disk_margin(L, omega) -> tuple[float, float, float]:
    """Balanced (skew 0) disk margin of a SISO loop on a frequency grid.

    Parameters
    ----------
    L : control.LTI
        Loop transfer function.
    omega : array_like
        Frequencies [rad/s].

    Returns
    -------
    (alpha, gain_margin_db, phase_margin_deg)
        ``alpha = 1 / max|S - 1/2|``, the disk's gain margin
        ``20 log10((2 + alpha)/(2 - alpha))`` (inf for alpha >= 2) and its phase
        margin ``2 arctan(alpha / 2)``.
    """
    Lw = evaluate(L, omega)
    peak = float(np.max(np.abs(1.0 / (1.0 + Lw) - 0.5)))
    alpha = 1.0 / peak if peak > 0 else float("inf")
    gm = 20 * math.log10((2 + alpha) / (2 - alpha)) if alpha < 2 else float("inf")
    pm = math.degrees(2 * math.atan(alpha / 2)) if math.isfinite(alpha) else 180.0
    return alpha, gm, pm


@dataclass
class LoopMargins:
    """Frequency-domain figures of one loop (SI: frequencies in Hz, angles in degrees).

    Attributes
    ----------
    name : str
        Loop name.
    crossover_hz : float
        Gain crossover ``|L| = 1``; with several, the highest (where the loop gain
        falls below 1 for good) [Hz].
    phase_margin_deg : float
        Smallest angular distance of ``L`` from -1 over the crossovers [deg]: the
        phase change, lag or lead, that makes the loop marginally stable (for a
        stable loop; see ``stable``).
    phase_margin_hz : float
        The crossover where it is taken [Hz].
    gain_margin_db : float
        Smallest gain margin over the phase crossovers with ``|L| < 1`` [dB] (inf:
        none up to the grid's end).
    lower_gain_margin_db : float
        Gain reduction that destabilises a conditionally stable loop (phase
        crossovers with ``|L| > 1``), negative [dB] (-inf: none).
    phase_crossover_hz : float
        Where that gain margin is taken [Hz] (nan: none).
    disk_margin : float
        Balanced disk margin alpha [1].
    disk_gain_margin_db, disk_phase_margin_deg : float
        The gain and phase variations the disk margin guarantees [dB], [deg].
    Ms, Mt : float
        Peak sensitivity and complementary sensitivity [1].
    Ms_hz, Mt_hz : float
        Where they peak [Hz].
    bandwidth_hz : float
        Closed-loop -3 dB bandwidth of ``T`` [Hz]: 3 dB below ``|T(0)|`` (the
        definition of :func:`bandwidth` and ``control.bandwidth``) when ``|T(0)|``
        is above -3 dB; for a loop whose ``T`` vanishes at DC (an inner loop under a
        closed outer loop) the highest frequency where ``|T|`` falls through -3 dB;
        nan for an unstable loop.
    stable : bool
        All closed-loop poles stable (left half plane / inside the unit circle, up
        to :data:`STABILITY_TOL`).
    pole_growth : float
        Largest ``|z| - 1`` (discrete) or real part [1/s] (continuous) of the
        closed-loop poles: how far from stable.
    dt : float
        Sample period of the loop [s] (0: continuous).
    crossovers_hz : list of float
        Every gain crossover found [Hz].
    """

    name: str
    crossover_hz: float
    phase_margin_deg: float
    phase_margin_hz: float
    gain_margin_db: float
    lower_gain_margin_db: float
    phase_crossover_hz: float
    disk_margin: float
    disk_gain_margin_db: float
    disk_phase_margin_deg: float
    Ms: float
    Mt: float
    Ms_hz: float
    Mt_hz: float
    bandwidth_hz: float
    stable: bool
    pole_growth: float
    dt: float
    crossovers_hz: list = field(default_factory=list)

    def to_dict(self) -> dict:
        """The figures as a JSON-ready dict."""
        return asdict(self)


#: Largest |z| - 1 (discrete) or real part (continuous) of a closed-loop pole still
#: counted as stable: hidden modes on the boundary (pole-zero cancellations).
STABILITY_TOL = 1e-8


def _loop_bandwidth(T: np.ndarray, w: np.ndarray, L, T0: float) -> float:
    """-3 dB bandwidth of ``T`` [rad/s]: below the DC gain (``control.bandwidth``'s
    definition) when ``|T(0)|`` is above -3 dB, otherwise the highest frequency where
    ``|T|`` falls through -3 dB (omega_BT of Skogestad & Postlethwaite)."""
    mag = np.abs(T)
    lvl = 10 ** (-3.0 / 20)
    if T0 > lvl:
        drop = T0 * lvl
        below = np.nonzero(mag < drop)[0]
        if below.size == 0:
            return float("nan")
        i = int(below[0])
    else:
        drop = lvl
        idx = np.nonzero((mag[:-1] >= lvl) & (mag[1:] < lvl))[0]
        if idx.size == 0:
            return float("nan")
        i = int(idx[-1]) + 1
    if i == 0:
        return float(w[0])

    def f(x):
        Lx = evaluate(L, [x])[0]
        return abs(Lx / (1 + Lx)) - drop

    return float(_refine(f, w, [i - 1])[0])


def _wrap180(x):
    return (np.asarray(x) + 180.0) % 360.0 - 180.0


def loop_margins(L, *, name: str = "loop", omega=None) -> LoopMargins:
    """Crossover, margins, peak sensitivities and bandwidth of a SISO loop.

    Parameters
    ----------
    L : control.LTI
        Loop transfer function (negative feedback convention), continuous or
        discrete.
    name : str
        Loop name for the report.
    omega : array_like, optional
        Frequency grid [rad/s]; default :func:`frequency_grid` (4000 points, to the
        Nyquist frequency of a discrete loop).

    Returns
    -------
    LoopMargins
    """
    _siso(L)
    w = frequency_grid(L) if omega is None else np.asarray(omega, dtype=float)
    Lw = evaluate(L, w)
    mag = np.abs(Lw)
    ph = np.degrees(np.unwrap(np.angle(Lw)))
    # gain crossovers
    s = np.log(np.maximum(mag, 1e-300))
    idx = np.nonzero(np.sign(s[:-1]) * np.sign(s[1:]) < 0)[0]
    fmag = lambda x: math.log(max(abs(evaluate(L, [x])[0]), 1e-300))  # noqa: E731
    wc = _refine(fmag, w, idx)
    if wc.size:
        # angular distance of L(j wc) from the critical point -1, either way
        pms = np.abs(_wrap180(np.degrees(np.angle(evaluate(L, wc))) + 180.0))
        k = int(np.argmin(pms))
        crossover, pm, wpm = float(wc[-1]), float(pms[k]), float(wc[k])
    else:
        crossover, pm, wpm = float("nan"), float("inf"), float("nan")
    # phase crossovers: angle(L) = -180 (mod 360)
    g = _wrap180(ph + 180.0)
    jump = np.abs(np.diff(g)) > 180.0
    idx = np.nonzero((np.sign(g[:-1]) * np.sign(g[1:]) < 0) & ~jump)[0]

    def fph(x):
        return float(_wrap180(np.degrees(np.angle(evaluate(L, [x])[0])) + 180.0))

    wp = _refine(fph, w, idx)
    gms = -20 * np.log10(np.abs(evaluate(L, wp))) if wp.size else np.array([])
    upper = gms > 0
    if np.any(upper):
        k = int(np.argmin(np.where(upper, gms, np.inf)))
        gm, wpc = float(gms[k]), float(wp[k])
    else:
        gm, wpc = float("inf"), float("nan")
    lower = gms < 0
    lgm = float(np.max(gms[lower])) if np.any(lower) else float("-inf")
    S = 1.0 / (1.0 + Lw)
    T = Lw / (1.0 + Lw)
    alpha, dgm, dpm = disk_margin(L, w)
    iS, iT = int(np.argmax(np.abs(S))), int(np.argmax(np.abs(T)))
    cl = ct.feedback(L, 1)
    poles = np.asarray(ct.poles(cl), dtype=complex)
    # modes on the stability boundary within STABILITY_TOL are hidden ones (cancelled
    # by zeros, e.g. the images of an integrator in an upsampled slow controller)
    if ct.isdtime(L, strict=True):
        growth = float(np.max(np.abs(poles))) - 1.0 if poles.size else -1.0
    else:
        growth = float(np.max(poles.real)) if poles.size else -1.0
    stable = growth < STABILITY_TOL
    if stable:
        with np.errstate(all="ignore"):
            T0 = abs(complex(np.squeeze(ct.dcgain(cl))))
        bw = _loop_bandwidth(T, w, L, T0 if np.isfinite(T0) else float(np.abs(T[0])))
    else:
        bw = float("nan")
    hz = 1.0 / (2 * math.pi)
    return LoopMargins(name=name, crossover_hz=crossover * hz, phase_margin_deg=pm,
                       phase_margin_hz=wpm * hz, gain_margin_db=gm,
                       lower_gain_margin_db=lgm,
                       phase_crossover_hz=wpc * hz, disk_margin=alpha,
                       disk_gain_margin_db=dgm, disk_phase_margin_deg=dpm,
                       Ms=float(np.abs(S[iS])), Mt=float(np.abs(T[iT])),
                       Ms_hz=float(w[iS] * hz), Mt_hz=float(w[iT] * hz),
                       bandwidth_hz=bw * hz, stable=stable, pole_growth=growth,
                       dt=float(L.dt) if ct.isdtime(L, strict=True) else 0.0,
                       crossovers_hz=[float(x * hz) for x in wc])


def lightly_damped_modes(sys, zeta_max: float = 0.2) -> list[tuple[float, float]]:
    """Resonances of ``sys``: ``(frequency_hz, damping_ratio)`` of its complex poles
    with damping below ``zeta_max``, by frequency (one per conjugate pair).

    Parameters
    ----------
    sys : control.LTI
        Continuous or discrete system (discrete poles are mapped by
        ``s = ln(z)/dt``; a mode above the Nyquist frequency shows at its alias).
    zeta_max : float
        Damping threshold [1].
    """
    p = np.asarray(ct.poles(sys), dtype=complex)
    if ct.isdtime(sys, strict=True):
        p = p[np.abs(p) > 1e-12]
        p = np.log(p) / sys.dt
    out = []
    for q in p:
        if q.imag <= 0:
            continue
        wn = abs(q)
        z = -q.real / wn
        if z < zeta_max:
            out.append((float(wn / (2 * math.pi)), float(z)))
    return sorted(out)
