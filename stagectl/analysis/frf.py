r"""Frequency-response measurement: multisine excitation, H1 estimate with coherence,
and a simulated measurement on the nonlinear sampled-data VCM model.

The measurement is the one a stage engineer runs on the machine: a periodic
multisine :math:`d` is added to the feedback signal of one loop (the position
feedback of the position PI, the velocity feedback of the damping term or the
current feedback of the current PI) while the axis moves at a constant speed, so that
the friction is in its sliding regime (Coulomb force constant, compensated); the
encoder quantisation and the friction's nonlinearity are left in.  Over ``P``
steady-state periods of ``Ns`` samples, per excited line :math:`k`,

.. math::
    \hat H_{dy}(k) = \frac{\hat S_{dy}(k)}{\hat S_{dd}(k)}, \qquad
    \gamma^2_{dy}(k) = \frac{|\hat S_{dy}(k)|^2}{\hat S_{dd}(k)\,\hat S_{yy}(k)}, \qquad
    \hat S_{ab} = \frac{1}{P}\sum_p \overline{A_p(k)} B_p(k)

(the H1 estimator, Bendat & Piersol), with :math:`A_p, B_p` the DFTs of period
:math:`p`.  In closed loop the loop transfer is the ratio of two such estimates
referred to the excitation, the signal fed back :math:`y` and the signal the
controller reads :math:`e = y + d`: :math:`\hat L = -\hat H_{dy}/\hat H_{de}`; the
plant the same way, :math:`\hat P = \hat H_{d,pos}/\hat H_{d,u}`.

References
----------
J. S. Bendat, A. G. Piersol, *Random Data: Analysis and Measurement Procedures*,
4th ed., Wiley, 2010, ch. 9 (H1, coherence).
R. Pintelon, J. Schoukens, *System Identification: A Frequency Domain Approach*,
2nd ed., Wiley-IEEE, 2012, ch. 2-3 (periodic excitations, closed-loop FRF).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import StagectlInputError

__all__ = ["multisine", "h1_estimate", "FrfResult", "compare_frf"]



def multisine(n_samples: int, dt: float, lines, *, rms: float,
              rng: np.random.Generator) -> np.ndarray:
    """One period of a random-phase multisine with equal line amplitudes.

    Parameters
    ----------
    n_samples : int
        Samples per period.
    dt : float
        Sample period [s]; the line ``k`` is at ``k / (n_samples dt)`` Hz.
    lines : array_like of int
        DFT bins to excite (1 .. n_samples/2 - 1).
    rms : float
        RMS value of the signal [signal units].
    rng : numpy.random.Generator
        Source of the random phases.

    Returns
    -------
    ndarray, shape (n_samples,)
    """
    lines = np.unique(np.asarray(lines, dtype=int))
    if n_samples < 4 or lines.size == 0 or lines.min() < 1 or lines.max() >= n_samples // 2:
        raise StagectlInputError("multisine lines must lie in 1 .. n_samples/2 - 1")
    if not (rms > 0 and math.isfinite(rms)):
        raise StagectlInputError(f"multisine rms={rms} must be > 0")
    t = np.arange(n_samples)
    ph = rng.uniform(0.0, 2 * math.pi, lines.size)
    x = np.cos(2 * math.pi * np.outer(t, lines) / n_samples + ph).sum(axis=1)
    return x * (rms / np.sqrt(np.mean(x * x)))


def h1_estimate(d: np.ndarray, y: np.ndarray, n_period: int, lines) -> tuple[np.ndarray, np.ndarray]:
    """H1 estimate ``S_dy / S_dd`` and coherence at ``lines`` from whole periods.

    Parameters
    ----------
    d, y : array_like
        Excitation and response, same length, a whole number of periods (extra
        samples at the end are dropped).
    n_period : int
        Samples per period.
    lines : array_like of int
        DFT bins of one period to evaluate.

    Returns
    -------
    (H, coherence) : ndarray (complex), ndarray
    """
    d = np.asarray(d, dtype=float)
    y = np.asarray(y, dtype=float)
    P = min(d.size, y.size) // int(n_period)
    if P < 1:
        raise StagectlInputError("h1_estimate needs at least one whole period")
    D = np.fft.rfft(d[:P * n_period].reshape(P, n_period), axis=1)[:, lines]
    Y = np.fft.rfft(y[:P * n_period].reshape(P, n_period), axis=1)[:, lines]
    Sdd = np.mean(np.abs(D) ** 2, axis=0)
    Syy = np.mean(np.abs(Y) ** 2, axis=0)
    Sdy = np.mean(np.conj(D) * Y, axis=0)
    H = Sdy / Sdd
    coh = np.abs(Sdy) ** 2 / np.maximum(Sdd * Syy, 1e-300)
    return H, coh


@dataclass
class FrfResult:
    """A simulated loop FRF measurement compared with the linearised loop.

    Attributes
    ----------
    loop : str
        Which loop was measured.
    frequency_hz : ndarray
        Excited lines [Hz].
    L_measured, L_model : ndarray (complex)
        Estimated and linearised loop transfer at the lines.
    coherence : ndarray
        Smallest of the two coherences of the estimate (``d -> y``, ``d -> e``).
    P_measured, P_model : ndarray (complex)
        Plant ``u_cmd -> pos_table`` estimate and zero-order-hold model.
    crossover_hz : float
        Crossover of the linearised loop [Hz].
    seconds : float
        Simulated time [s].
    settings : dict
        Speed, amplitude, periods, seed.
    """

    loop: str
    frequency_hz: np.ndarray
    L_measured: np.ndarray
    L_model: np.ndarray
    coherence: np.ndarray
    P_measured: np.ndarray
    P_model: np.ndarray
    crossover_hz: float
    seconds: float
    settings: dict

    def summary(self, f_max_hz: float | None = None) -> dict:
        """Largest differences and smallest coherence up to ``f_max_hz`` (default half
        the crossover), with the frequency grid.

        Parameters
        ----------
        f_max_hz : float, optional
            Upper frequency of the comparison [Hz].
        """
        f_max = 0.5 * self.crossover_hz if f_max_hz is None else float(f_max_hz)
        sel = self.frequency_hz <= f_max
        if not np.any(sel):
            raise StagectlInputError(f"no excited line below {f_max:g} Hz")
        return dict(compare_frf(self.L_measured[sel], self.L_model[sel]),
                    min_coherence=float(np.min(self.coherence[sel])),
                    plant=compare_frf(self.P_measured[sel], self.P_model[sel]),
                    f_max_hz=f_max, crossover_hz=self.crossover_hz,
                    frequency_hz=self.frequency_hz[sel].tolist())

    def to_dict(self) -> dict:
        """Everything as JSON-ready lists (complex as magnitude dB / phase deg)."""
        out = {k: v for k, v in asdict(self).items()
               if not isinstance(v, np.ndarray)}
        out["frequency_hz"] = self.frequency_hz.tolist()
        for k in ("L_measured", "L_model", "P_measured", "P_model"):
            v = getattr(self, k)
            out[f"{k}_db"] = (20 * np.log10(np.abs(v))).tolist()
            out[f"{k}_deg"] = np.degrees(np.angle(v)).tolist()
        out["coherence"] = self.coherence.tolist()
        return out


def compare_frf(measured, model) -> dict:
    """Largest magnitude [dB] and phase [deg] differences of two responses.

    Parameters
    ----------
    measured, model : array_like (complex)
        Responses at the same frequencies.
    """
    r = np.asarray(measured) / np.asarray(model)
    return {"max_magnitude_difference_db": float(np.max(np.abs(20 * np.log10(np.abs(r))))),
            "max_phase_difference_deg": float(np.max(np.abs(np.degrees(np.angle(r)))))}




