"""Simulated frequency-response measurement of the VCM cascade loops on the nonlinear
sampled-data model (multisine injection, H1 estimate; :mod:`stagectl.analysis.frf`)."""

from __future__ import annotations

import math

import numpy as np

from ...errors import StagectlInputError
from ...analysis.frf import FrfResult, h1_estimate, multisine

__all__ = ["simulated_vcm_frf", "INJECTION_COLUMNS"]


#: Reference column of the cascade kernel that carries each loop's test signal.
INJECTION_COLUMNS = {"position": 5, "velocity": 6, "current": 7}


class _Injected:
    """A compiled controller with test-signal columns appended to its reference."""

    def __init__(self, ctrl, columns: np.ndarray):
        self.ctrl = ctrl
        self.columns = columns
        self.dt, self.inputs, self.outputs = ctrl.dt, ctrl.inputs, ctrl.outputs
        self.signals = list(getattr(ctrl, "signals", []))

    def reset(self):
        self.ctrl.reset()

    def step(self, t, y):  # pragma: no cover - the compiled path is always used
        raise StagectlInputError("the test-signal injection runs in the compiled simulation only")

    def compile(self, t_ticks):
        from ...sim import CompiledController

        cc = self.ctrl.compile(t_ticks)
        ref = np.ascontiguousarray(np.column_stack([cc.ref, self.columns[:len(t_ticks)]]))
        return CompiledController(cc.kernel, cc.params, cc.state, ref)


def simulated_vcm_frf(p, axis: str, gains, *, loop: str = "position",
                      speed: float = 0.012, period: float = 0.8, periods: int = 4,
                      settle: float = 0.3,
                      f_min: float | None = None, f_max: float | None = None,
                      n_lines: int = 24, rms: float | None = None, friction: bool = True,
                      quantize: bool = True, substeps: int = 4,
                      rng: np.random.Generator | None = None) -> FrfResult:
    """Measure one cascade loop's FRF on the nonlinear sampled-data VCM model.

    The axis runs a jerk-limited move across 90 % of the stroke at ``speed``; a
    multisine is injected into the feedback of ``loop`` from the start; the first
    ``settle`` seconds are discarded (transient), the next ``periods`` periods are
    averaged.

    Parameters
    ----------
    p : VcmStageParams
        Plant parameters.
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains
        Controller gains.
    loop : {"position", "velocity", "current"}
        Loop to measure.
    speed : float
        Cruise speed [m/s]; well above the Stribeck velocity so that the friction
        slides throughout.
    period : float
        Multisine period [s] (frequency resolution ``1/period``).
    periods : int
        Periods averaged.
    settle : float
        Time discarded after the start of the move and the test signal [s].
    f_min, f_max : float, optional
        Excited band [Hz]; default ``1/period`` to the linearised crossover.
    n_lines : int
        Number of excited lines (log-spaced bins, duplicates merged).
    rms : float, optional
        RMS of the test signal [m, m/s or A]; default 20 encoder counts, 2 % of
        the speed, or 0.67 % of the current limit (at 2 % the velocity dips to
        1.6 vs at 12 mm/s, into the Stribeck region of the friction law where it
        depends on the velocity, and the low-gain lines of the current loop miss the
        linear model by about 1.3 dB / 6 deg).
    friction, quantize : bool
        Stribeck friction and encoder quantisation in the simulated plant.
    substeps : int
        Plant substeps per controller tick.
    rng : numpy.random.Generator, optional
        Source of the multisine phases (default ``default_rng(0)``).

    Returns
    -------
    FrfResult
    """
    from .cascade import CascadeController, CoilProfile
    from .plants import vcm_sampled_plant
    from ...sim import simulate
    from ...trajectories import SCurveMove
    from .loops import vcm_cascade_loops
    from ...analysis.margins import loop_margins
    from ...analysis.systems import sampled, subsystem

    if loop not in INJECTION_COLUMNS:
        raise StagectlInputError(f"loop must be one of {', '.join(INJECTION_COLUMNS)}, got {loop!r}")
    if not (speed >= 3 * p.vs):
        raise StagectlInputError(f"speed={speed} m/s must be at least 3 vs = {3 * p.vs:g} m/s "
                                 "(friction must slide during the measurement)")
    if not (isinstance(periods, (int, np.integer)) and periods >= 2):
        raise StagectlInputError(f"periods={periods} must be a whole number >= 2")
    rng = np.random.default_rng(0) if rng is None else rng
    g = gains
    Tc, Tp = 1.0 / g.current_rate, 1.0 / g.position_rate
    N = int(round(g.current_rate / g.position_rate))
    model = vcm_cascade_loops(p, axis, g)[loop]
    m = loop_margins(model.L, name=loop)
    if not m.stable:
        raise StagectlInputError(f"the linearised {loop} loop of axis {axis} is unstable: "
                                 "no steady state to measure")
    dt_loop = Tc if loop == "current" else Tp
    ns = int(round(period / dt_loop))
    f0 = 1.0 / (ns * dt_loop)
    f_lo = f0 if f_min is None else max(f_min, f0)
    f_hi = m.crossover_hz if f_max is None else f_max
    k_hi = min(int(f_hi / f0), ns // 2 - 1)
    k_lo = max(int(round(f_lo / f0)), 1)
    if k_hi < k_lo:
        raise StagectlInputError(f"no line between {f_lo:g} and {f_hi:g} Hz at {f0:g} Hz spacing")
    lines = np.unique(np.round(np.geomspace(k_lo, k_hi, n_lines)).astype(int))
    if rms is None:
        rms = {"position": 20 * p.encoder_resolution, "velocity": 0.02 * speed,
               "current": 0.02 / 3.0 * p.I_max}[loop]
    one = multisine(ns, dt_loop, lines, rms=rms, rng=rng)
    # stroke: centre +- 0.45 stroke; cruise long enough for periods + 1
    half = 0.45 * p.stroke
    a_max, j_max = 2.0, 400.0
    move = SCurveMove(-half, half, v_max=speed, a_max=a_max, j_max=j_max, axis=axis)
    t_acc = speed / a_max + a_max / j_max
    # the test signal starts with the move (friction slides once v > 3 vs, a few ms
    # in); a window of whole periods after `settle` is averaged (any window of
    # `ns` samples of a periodic signal is one period)
    t_start = 0.0
    n_settle = int(math.ceil(settle / dt_loop))
    n_per = periods
    t_end = t_start + (n_settle + n_per * ns) * dt_loop
    if t_end > move.duration - t_acc:
        raise StagectlInputError(f"{periods} periods of {period:g} s after {settle:g} s at "
                                 f"{speed:g} m/s need {t_end * speed * 1e3:.1f} mm of cruise: "
                                 "lower the speed, the period or the number of periods")
    T = t_end + 0.01
    nt = int(round(T / Tc)) + 1
    t = np.arange(nt) * Tc
    # test signal at the fast ticks (held over a slow period for the outer loops)
    k_loop = np.floor((t - t_start) / dt_loop + 1e-9).astype(int)
    active = (k_loop >= 0) & (k_loop < n_settle + n_per * ns)
    d = np.where(active, one[np.mod(k_loop, ns)], 0.0)
    cols = np.zeros((nt, 3))
    cols[:, INJECTION_COLUMNS[loop] - 5] = d
    profile = CoilProfile.from_params(p, axis, g.friction_linear_zone)
    ctrl = CascadeController(g, move, axis=axis, coil_profile=profile)
    plant = vcm_sampled_plant(p, axis, friction=friction, quantize=quantize)
    res = simulate(plant, _Injected(ctrl, cols), T, substeps=substeps,
                   x0={"pos_table": -half}, record_states=False)
    # signals at the loop's ticks of the averaged periods
    step = N if loop != "current" else 1
    first = int(np.argmax(active)) + n_settle * step
    idx = first + step * np.arange(periods * ns)
    dd = d[idx]
    if loop == "position":
        y = res.measured["pos_table"][idx] - res.signals["x_ref"][idx]
    elif loop == "velocity":
        y = res.signals["v_est"][idx]
    else:
        y = res.measured["i_coil"][idx]
    y = y - np.mean(y)
    Hy, cy = h1_estimate(dd, y, ns, lines)
    He, ce = h1_estimate(dd, y + dd, ns, lines)
    L_meas = -Hy / He
    f = lines * f0
    L_mod = model.response(2 * math.pi * f)
    # plant u_cmd -> pos_table at the current-loop ticks, over the same periods
    fidx = np.arange(idx[0], idx[0] + periods * ns * step)
    pos = res.measured["pos_table"][fidx] - res.signals["x_ref"][fidx]
    u = res.inputs["u_cmd"][fidx]
    dfast = d[fidx]
    Hp, _ = h1_estimate(dfast, pos - pos.mean(), ns * step, lines)
    Hu, _ = h1_estimate(dfast, u - u.mean(), ns * step, lines)
    from .plants import vcm_axis_with_drive
    from ...analysis.margins import evaluate

    Pd = sampled(subsystem(vcm_axis_with_drive(p, axis), "pos_table", "u_cmd"), Tc)
    P_mod = evaluate(Pd, 2 * math.pi * f)
    out = FrfResult(loop=loop, frequency_hz=f, L_measured=L_meas, L_model=L_mod,
                     coherence=np.minimum(cy, ce), P_measured=Hp / Hu, P_model=P_mod,
                     crossover_hz=m.crossover_hz, seconds=T,
                     settings={"axis": axis, "speed_m_per_s": speed, "period_s": period,
                               "periods": int(periods), "rms": float(rms),
                               "friction": bool(friction), "quantize": bool(quantize),
                               "substeps": int(substeps), "gains": g.label})
    out.model = model                   # the linearised Loop (not part of to_dict)
    return out
