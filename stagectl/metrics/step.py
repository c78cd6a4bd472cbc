"""Step-response metrics in absolute units.

The papers judge a step by a band in metres around the target (Wang et al. 2014,
section 3: "the +-1.5 um band at the desired level"), not by python-control's
``step_info`` 2 % band relative to the final value (+-40 um on a 2 mm step), so
:func:`step_metrics` takes the initial value, the target and the band explicitly.
It works on any sampled record (a simulation or a measured file), with steps up or
down, from a non-zero start, and on quantised signals: a sample lying exactly on the
band edge counts as inside (the comparison allows a few ulps of round-off, so an
encoder count level at exactly ``target +- band`` is inside).

Examples
--------
>>> import numpy as np
>>> t = np.linspace(0, 0.1, 1001)
>>> y = 1e-3 + 2e-3 * (1 - np.exp(-t / 0.01))
>>> m = step_metrics(t, y, initial=1e-3, target=3e-3, band=1.5e-6)
>>> round(m.settling_time_s * 1e3, 1), m.overshoot_pct
(72.0, 0.0)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import StagectlInputError

__all__ = ["StepMetrics", "step_metrics", "settling_time", "within_band"]


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step response, in SI units.

    Attributes
    ----------
    initial_m, target_m : float
        Position before the step and commanded position [m].
    band_m : float
        Half-width of the settling band about the target [m].
    settling_time_s : float
        Time from the step to the last entry into the band [s]; ``nan`` if the
        record ends outside the band.
    settled : bool
        Whether the record ends inside the band.
    rise_time_s : float
        10 % to 90 % rise time of the move [s] (``nan`` if 90 % is never reached).
    overshoot_m : float
        Largest excursion past the target in the direction of the move [m] (>= 0).
    overshoot_pct : float
        ``overshoot_m`` in percent of ``|target - initial|`` [%].
    peak_time_s : float
        Time of the largest excursion past the target, from the step [s]
        (``nan`` without overshoot).
    undershoot_m : float
        Largest excursion before the start against the direction of the move [m] (>= 0).
    steady_state_error_m : float
        Mean of ``y - target`` over the tail window [m].
    steady_state_max_error_m : float
        Largest ``|y - target|`` over the tail window [m] (the paper's "+-" figure).
    tail_s : float
        Length of the tail window [s].
    record_s : float
        Length of the record after the step [s] (what "not settled within" refers to).
    """

    initial_m: float
    target_m: float
    band_m: float
    settling_time_s: float
    settled: bool
    rise_time_s: float
    overshoot_m: float
    overshoot_pct: float
    peak_time_s: float
    undershoot_m: float
    steady_state_error_m: float
    steady_state_max_error_m: float
    tail_s: float
    record_s: float = math.nan

    def settling_text(self, width: int = 0) -> str:
        """The settling time in ms, or ``"not settled within T ms"``.

        Parameters
        ----------
        width : int
            Field width of the number (characters).
        """
        if self.settled:
            return f"{self.settling_time_s * 1e3:{width}.2f} ms"
        return f"not settled within {self.record_s * 1e3:.0f} ms"

    def to_dict(self) -> dict:
        """The fields as a plain dict (JSON-ready).

        Quantities that do not exist are ``None`` with a reason: the settling time
        of a record that ends outside the band (``not_settled`` says why; ``None``
        when it settled), the rise time of a move that never reaches 90 %, the peak
        time without overshoot.
        """
        return self.to_report(self.record_s)

    def _settling_phrase(self) -> str:
        from .._repr import format_quantity

        if self.settled:
            return f"settling {format_quantity(self.settling_time_s, 's')}"
        return f"not settled within {format_quantity(self.record_s, 's')}"

    def __repr__(self) -> str:
        from .._repr import format_quantity as q

        return (f"StepMetrics({q(self.initial_m, 'm')} -> {q(self.target_m, 'm')}, "
                f"{self._settling_phrase()} (band ±{q(self.band_m, 'm')}), "
                f"overshoot {self.overshoot_pct:.3g} % ({q(self.overshoot_m, 'm')}), "
                f"steady-state error {q(self.steady_state_error_m, 'm')} "
                f"(max {q(self.steady_state_max_error_m, 'm')}))")

    def _repr_html_(self) -> str:
        from .._repr import format_quantity as q, html_table

        rise = q(self.rise_time_s, "s") if math.isfinite(self.rise_time_s) else "90 % not reached"
        rows = [("step", f"{q(self.initial_m, 'm')} -> {q(self.target_m, 'm')}"),
                ("settling band", f"±{q(self.band_m, 'm')}"),
                ("settling time", q(self.settling_time_s, "s") if self.settled
                 else f"not settled within {q(self.record_s, 's')}"),
                ("rise time (10-90 %)", rise),
                ("overshoot", f"{self.overshoot_pct:.3g} % ({q(self.overshoot_m, 'm')})"),
                ("undershoot", q(self.undershoot_m, "m")),
                ("steady-state error (mean, max)",
                 f"{q(self.steady_state_error_m, 'm')}, {q(self.steady_state_max_error_m, 'm')}"),
                ("tail window", q(self.tail_s, "s"))]
        return html_table(rows, header=("quantity", "value"), caption="StepMetrics")

    def to_report(self, duration: float) -> dict:
        """The fields for a report: a step that does not settle has
        ``settling_time_s = None`` and ``not_settled`` says why, never ``nan``.

        Parameters
        ----------
        duration : float
            Length of the record after the step [s] (for the message).

        Returns
        -------
        dict

        Examples
        --------
        >>> m = step_metrics([0, 0.1, 0.2], [0.0, 1e-3, 1.9e-3], initial=0.0, target=2e-3,
        ...                  band=1.5e-6)
        >>> r = m.to_report(0.2)
        >>> r["settling_time_s"], r["not_settled"]
        (None, 'not settled within 200 ms: ends 100 µm off the target')
        """
        d = asdict(self)
        d["not_settled"] = None
        for k in ("rise_time_s", "peak_time_s"):
            if not math.isfinite(d[k]):
                d[k] = None
        if not self.settled:
            d["settling_time_s"] = None
            d["not_settled"] = (f"not settled within {duration * 1e3:.0f} ms: ends "
                                f"{abs(self.steady_state_error_m) * 1e6:.3g} µm off the target")
        return d


def _tolerance(band: float, *values: float) -> float:
    # a few ulps of the magnitudes involved: a quantised sample on the band edge is inside
    scale = max([abs(v) for v in values] + [abs(band)])
    return 8 * np.finfo(float).eps * scale


def within_band(y, target: float, band: float) -> np.ndarray:
    """Boolean mask of samples with ``|y - target| <= band`` (edge inclusive, round-off tolerant).

    Parameters
    ----------
    y : array_like
        Samples [m].
    target : float
        Centre of the band [m].
    band : float
        Band half-width [m].

    Examples
    --------
    >>> q = 0.5e-6
    >>> y = np.round(np.array([2e-3 + 1.5e-6, 2e-3 + 2.0e-6]) / q) * q
    >>> within_band(y, 2e-3, 1.5e-6).tolist()
    [True, False]
    """
    y = np.asarray(y, dtype=float)
    tol = _tolerance(band, target, float(np.max(np.abs(y))) if y.size else 0.0)
    return np.abs(y - target) <= band + tol


def settling_time(t, y, *, target: float, band: float, t_step: float = 0.0) -> float:
    """Time from ``t_step`` to the last entry of ``y`` into ``target +- band`` [s].

    Returns 0 if the response never leaves the band after ``t_step`` and ``nan`` if
    it ends outside it.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s].
    y : array_like, shape (N,)
        Response [m].
    target : float
        Commanded position [m].
    band : float
        Settling band half-width [m].
    t_step : float
        Time of the step [s].
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    after = t >= t_step
    tt, yy = t[after], y[after]
    inside = within_band(yy, target, band)
    if not inside[-1]:
        return math.nan
    outside = np.nonzero(~inside)[0]
    if outside.size == 0:
        return 0.0
    return float(tt[outside[-1] + 1] - t_step)


def step_metrics(t, y, *, initial: float, target: float, band: float, t_step: float = 0.0,
                 tail: float | None = None) -> StepMetrics:
    """Settling time, overshoot, rise time and steady-state error of a step response.

    Parameters
    ----------
    t : array_like, shape (N,)
        Sample times [s], increasing.
    y : array_like, shape (N,)
        Measured position [m].
    initial : float
        Position before the step [m] (explicit: not taken from ``y[0]``).
    target : float
        Commanded position [m].
    band : float
        Settling band half-width [m] (1.5 um in Wang et al. 2014).
    t_step : float
        Time of the step [s].
    tail : float, optional
        Length of the window at the end of the record used for the steady-state
        error [s]; default 10 % of the record after the step.

    Returns
    -------
    StepMetrics

    Raises
    ------
    StagectlInputError
        On mismatched or too short arrays, NaN samples, a zero-height step, a
        non-positive band, or no samples after ``t_step``.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape:
        raise StagectlInputError(f"step_metrics: t and y must be 1-D of equal length "
                                 f"(got {t.shape} and {y.shape})")
    if len(t) < 3:
        raise StagectlInputError("step_metrics: need at least 3 samples")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise StagectlInputError("step_metrics: t or y holds NaN or inf")
    if np.any(np.diff(t) <= 0):
        raise StagectlInputError("step_metrics: t must be strictly increasing")
    for name, v in (("initial", initial), ("target", target), ("band", band)):
        if not math.isfinite(v):
            raise StagectlInputError(f"step_metrics: {name} must be finite")
    if band <= 0:
        raise StagectlInputError(f"step_metrics: band must be > 0, got {band}")
    height = target - initial
    if height == 0:
        raise StagectlInputError("step_metrics: target equals initial (zero-height step)")
    after = t >= t_step
    if np.count_nonzero(after) < 2:
        raise StagectlInputError(f"step_metrics: fewer than 2 samples after t_step = {t_step} s")
    tt, yy = t[after], y[after]
    sgn = 1.0 if height > 0 else -1.0
    ts = settling_time(tt, yy, target=target, band=band, t_step=t_step)
    # overshoot: past the target in the direction of motion
    past = sgn * (yy - target)
    k = int(np.argmax(past))
    overshoot = max(float(past[k]), 0.0)
    if overshoot <= _tolerance(band, target, initial):
        overshoot = 0.0
    peak_time = float(tt[k] - t_step) if overshoot > 0 else math.nan
    undershoot = max(float(np.max(-sgn * (yy - initial))), 0.0) + 0.0      # no -0.0
    # rise time 10 % -> 90 % of the move
    progress = sgn * (yy - initial) / abs(height)
    i10 = np.nonzero(progress >= 0.1)[0]
    i90 = np.nonzero(progress >= 0.9)[0]
    rise = float(tt[i90[0]] - tt[i10[0]]) if i90.size and i10.size else math.nan
    # steady state over the tail window
    duration = tt[-1] - tt[0]
    tail = 0.1 * duration if tail is None else float(tail)
    if not tail > 0:
        raise StagectlInputError(f"step_metrics: tail must be > 0, got {tail}")
    win = tt >= tt[-1] - tail
    err = yy[win] - target
    return StepMetrics(
        initial_m=float(initial), target_m=float(target), band_m=float(band),
        settling_time_s=ts, settled=not math.isnan(ts), rise_time_s=rise,
        overshoot_m=overshoot, overshoot_pct=100.0 * overshoot / abs(height),
        peak_time_s=peak_time, undershoot_m=undershoot,
        steady_state_error_m=float(np.mean(err)),
        steady_state_max_error_m=float(np.max(np.abs(err))), tail_s=float(tail),
        record_s=float(duration))
