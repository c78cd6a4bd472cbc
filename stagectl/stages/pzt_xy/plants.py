"""Simulated PZT actuators with "true" hysteresis, composed with the flexure stage.

The signal chain of one axis (Huang 2011, Fig 7.11 and section 8.1) is

    controller voltage -> drive amplifier (2nd-order low-pass, rails) -> PZT hysteresis
    (rate-dependent asymmetric PI stack model) -> [log creep] -> free displacement d -> stage

With a zero-order-hold voltage the rate-independent hysteresis output is piecewise
constant too, so amplifier + hysteresis + creep are a discrete block applied to the
controller's output before the simulator's hold.  :func:`pzt_xy_plant` puts them in
the plant as ``"input"`` elements (:mod:`stagectl.plants.elements`; amplifier ->
rate-dependent PI hysteresis -> creep per axis, :func:`pzt_actuator_elements`) that the
simulator's compiled loop runs: the controller drives the voltages ``u_x``/``u_y`` and
measures only the laser sensors.  :func:`pzt_flexure_plant` is the bare stage (inputs
``d_x``/``d_y``) with the sensors' noise.  :class:`PztActuator` is the same block in
Python (one sample per ``step``), and :class:`PztDrivenController`, deprecated, wraps
"controller followed by actuators" into the controller protocol for the bare stage.

The "true" hysteresis (:class:`StackHysteresis`, the default of :func:`pzt_actuator`) is
of another model class than the Preisach model the controllers identify: a
Prandtl–Ishlinskii stack model whose play thresholds grow with the input rate
(rate-dependent PI, Al Janaideh and Krejci 2013) beside an asymmetric memoryless part,
its shape fitted by :func:`fit_stack_hysteresis` to the measured piezo loops, followed by
the log creep of :class:`PztActuator`.  Rate dependence and creep are outside the
Preisach class, so identification and compensation face a real model mismatch.

The previous "true" hysteresis, still available (``true_model="preisach"``), is a
Preisach operator with the smooth parametric density (normalised inputs a >= b in [0, 1])

.. math::

    \\mu(a, b) = (1 - r) N_h e^{k_c (a - b) + k_i (a + b - 1)}
                 + r N_r e^{k_r (2a - 1)} \\delta(a - b),

(:func:`smooth_density_weights`), fitted by :func:`fit_smooth_density` to the measured
piezo loops of ``data/hysteresis_v_150_1hz.csv`` (SmartHysteresis data of
doi:10.1063/5.0146134) and scaled to the PAS020's 20 um at 75 V.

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
import warnings

import numpy as np
from scipy.optimize import least_squares

from ...errors import StagectlInputError
from .._axes import check_axes, check_axis
from ...nonlinear.preisach import PreisachModel, density_to_everett
from .params import (AmplifierParams, CreepParams, PztStageParams, StackHysteresisParams,
                          TrueHysteresisParams)

__all__ = ["smooth_density_weights", "smooth_preisach_model", "fit_smooth_density",
           "StackHysteresis", "stack_hysteresis", "fit_stack_hysteresis",
           "PztActuator", "pzt_actuator", "PztDrivenController", "pzt_flexure_plant",
           "pzt_actuator_elements", "pzt_xy_plant"]


def smooth_density_weights(n: int, coercive_tilt: float, interaction_tilt: float,
                           reversible_fraction: float, reversible_tilt: float, *,
                           subdivisions: int = 3) -> np.ndarray:
    """Relay-cell weights of the smooth density on an n-cell mesh, total weight 1.

    Square cells integrate ``exp(k_c (a - b) + k_i (a + b - 1))`` by the midpoint rule
    (``subdivisions``^2 points); the diagonal cells hold the triangle part plus the
    reversible line mass ``exp(k_r (2a - 1))``.  Each part is normalised to total 1
    before mixing with ``reversible_fraction``.
    """
    if n < 1 or not 0.0 <= reversible_fraction <= 1.0:
        raise StagectlInputError("smooth density needs n >= 1 and 0 <= reversible_fraction <= 1")
    s = int(subdivisions)
    off = (np.arange(s) + 0.5) / s
    i, j = np.tril_indices(n)
    fa = (i[:, None, None] + off[None, :, None]) / n
    fb = (j[:, None, None] + off[None, None, :]) / n
    inside = (fa >= fb) | (i != j)[:, None, None]
    dens = np.exp(coercive_tilt * (fa - fb) + interaction_tilt * (fa + fb - 1.0)) * inside
    wh = dens.sum(axis=(1, 2))
    wh /= wh.sum()
    wr = np.zeros_like(wh)
    diag = i == j
    wr[diag] = np.exp(reversible_tilt * (2.0 * (i[diag] + 0.5) / n - 1.0))
    wr /= wr.sum()
    w = np.zeros((n, n))
    w[i, j] = (1.0 - reversible_fraction) * wh + reversible_fraction * wr
    return w


def smooth_preisach_model(hp: TrueHysteresisParams, *, offset: float = 0.0,
                          n_cells: int | None = None) -> PreisachModel:
    """The "true" PZT hysteresis: voltage [V] -> free displacement [m].

    Examples
    --------
    >>> from stagectl.stages.pzt_xy.params import load_pzt
    >>> m = smooth_preisach_model(load_pzt()[0].hysteresis)
    >>> round(m.output_range[1] * 1e6, 6)
    20.0
    """
    n = int(hp.mesh_cells if n_cells is None else n_cells)
    w = smooth_density_weights(n, hp.coercive_tilt, hp.interaction_tilt,
                               hp.reversible_fraction, hp.reversible_tilt) * hp.free_stroke
    return PreisachModel(hp.voltage_min, hp.voltage_max, density_to_everett(w), offset)


def fit_smooth_density(u, y, *, u_range=None, n_cells: int = 60, stride: int = 1) -> dict:
    """Fit the smooth density's shape to a measured record (least squares).

    Parameters
    ----------
    u, y : array_like
        Input [V] and output [m]; the record should start at the lower input limit
        (negative saturation), e.g. at a minimum of a major-loop record.
    u_range : (float, float) or None
        Saturation limits the normalisation uses; None: the record's range.
    n_cells : int
        Mesh cells of the fitted operator.
    stride : int
        Use every ``stride``-th sample.

    Returns
    -------
    dict
        ``coercive_tilt``, ``interaction_tilt``, ``reversible_fraction``,
        ``reversible_tilt`` (the shape), ``stroke`` and ``offset`` [m], ``rms_error`` [m],
        ``rms_error_pct_of_range`` [%].
    """
    u = np.asarray(u, dtype=float)[::stride]
    y = np.asarray(y, dtype=float)[::stride]
    if u.size < 20 or np.any(~np.isfinite(u)) or np.any(~np.isfinite(y)):
        raise StagectlInputError("fit_smooth_density needs at least 20 finite samples")
    lo, hi = (float(u.min()), float(u.max())) if u_range is None else map(float, u_range)
    scale = float(np.ptp(y)) or 1.0

    def model(p):
        kc, ki, r, kr, stroke, y0 = p
        w = smooth_density_weights(n_cells, kc, ki, r, kr) * stroke * scale
        return PreisachModel(lo, hi, density_to_everett(w), y0 * scale + float(y.min()))

    def residual(p):
        return (model(p).run(u) - y) / scale

    p0 = [0.0, 0.0, 0.3, 0.0, 1.0, 0.0]
    res = least_squares(residual, p0, bounds=([-20, -10, 0, -10, 0.1, -1], [20, 10, 1, 10, 10, 1]))
    kc, ki, r, kr, stroke, y0 = res.x
    rms = float(np.sqrt(np.mean((res.fun * scale) ** 2)))
    return {"coercive_tilt": float(kc), "interaction_tilt": float(ki),
            "reversible_fraction": float(r), "reversible_tilt": float(kr),
            "stroke": float(stroke * scale), "offset": float(y0 * scale + y.min()),
            "rms_error": rms, "rms_error_pct_of_range": 100.0 * rms / float(np.ptp(y))}


# ----------------------------------------------------------------------------- stack model

def _stack_thresholds(n: int, max_threshold: float, decay: float):
    r = (np.arange(n) + 0.5) / n * max_threshold
    w = np.exp(-r / decay)
    return r, w / np.sum(w * (1.0 - 2.0 * r))     # quasi-static major loop spans 1


class StackHysteresis:
    """Rate-dependent asymmetric Prandtl–Ishlinskii model of a PZT stack, voltage -> m.

    With ``a = (v - v_min) / (v_max - v_min)`` the free displacement is

    ``d = D [(1 - s) (P(a) - P_0) + s (a + k_a a (1 - a))]``,

    ``P`` a weighted sum of play operators whose thresholds ``r_i (1 + tau |da/dt|)``
    widen with the input rate (Al Janaideh and Krejci 2013), ``P_0`` its value at
    negative saturation, and the memoryless part bent by ``k_a`` (asymmetric branches,
    monotone for ``|k_a| <= 1``; Gu et al. 2014 use a polynomial).  The rate is the
    input change per sample over ``dt``, so the model is a discrete-time block.

    Parameters
    ----------
    sp : StackHysteresisParams
        Shape (see the model file's ``[stack]`` table).
    v_min, v_max : float
        Input range [V].
    stroke : float
        D, the quasi-static major-loop span [m].
    dt : float
        Sample period [s].

    Examples
    --------
    >>> from stagectl.stages.pzt_xy.params import load_pzt
    >>> p = load_pzt()[0]
    >>> m = StackHysteresis(p.stack, 0.0, 75.0, 20e-6, 1e-3)
    >>> float(round(m.run(np.linspace(0, 75, 750001))[-1] * 1e6, 3))   # 750 s ramp to 75 V
    20.0
    >>> m.reset()
    >>> float(round(m.run(np.linspace(0, 75, 751))[-1] * 1e6, 3))      # 0.75 s: wider loop
    19.593
    """

    def __init__(self, sp: StackHysteresisParams, v_min: float, v_max: float, stroke: float,
                 dt: float):
        if not (math.isfinite(dt) and dt > 0) or not v_max > v_min:
            raise StagectlInputError("stack hysteresis needs dt > 0 and v_max > v_min")
        if abs(sp.asymmetry) > 1:
            raise StagectlInputError(f"stack asymmetry {sp.asymmetry} must lie in [-1, 1]")
        self.sp = sp
        self.u_min = float(v_min)
        self.u_max = float(v_max)
        self.stroke = float(stroke)
        self.dt = float(dt)
        self._r, self._w = _stack_thresholds(sp.operators, sp.max_threshold,
                                             sp.threshold_decay)
        # the law of the in-loop element (one implementation), run here over records
        self._element = self.element("v", "d")
        self._buf = np.empty(1)
        self.reset()

    def element(self, voltage: str, output: str, *, name: str | None = None):
        """This model, at negative saturation, as an ``"input"`` plant element.

        Parameters
        ----------
        voltage, output : str
            Signal names of the voltage in [V] and the free displacement out [m].
        name : str, optional
            Label in errors.

        Returns
        -------
        PlantElement
            :func:`~stagectl.nonlinear.elements.rate_dependent_pi_element` with this
            model's parameters and ``dt``.
        """
        from ...nonlinear.elements import rate_dependent_pi_element

        sp = self.sp
        return rate_dependent_pi_element(
            voltage, output, u_min=self.u_min, u_max=self.u_max, stroke=self.stroke,
            static_fraction=sp.static_fraction, asymmetry=sp.asymmetry,
            rate_time=sp.rate_time, thresholds=self._r, weights=self._w, dt=self.dt,
            name=name)

    def copy(self) -> "StackHysteresis":
        """An independent copy in the same state."""
        c = StackHysteresis(self.sp, self.u_min, self.u_max, self.stroke, self.dt)
        c._x, c._y = self._x.copy(), self._y
        return c

    def reset(self, u0: float | None = None) -> None:
        """Negative saturation; then, if given, a quasi-static rise to ``u0`` [V]."""
        from ...nonlinear.elements import PI_DT, PI_RATE, rate_dependent_pi_run

        self._x = self._element.state.copy()
        self._y = 0.0
        if u0 is not None:
            v0 = min(max(float(u0), self.u_min), self.u_max)
            self._x[0] = (v0 - self.u_min) / (self.u_max - self.u_min)
            quasi_static = self._element.params.copy()
            quasi_static[PI_RATE], quasi_static[PI_DT] = 0.0, 1.0
            rate_dependent_pi_run(np.array([v0]), self._x, quasi_static, self._buf)
            self._y = float(self._buf[0])

    @property
    def output(self) -> float:
        """The current free displacement [m]."""
        return self._y

    def run(self, v) -> np.ndarray:
        """Apply voltages ``v`` [V] (one per ``dt``, clipped to the range); return [m].

        Parameters
        ----------
        v : array_like
            Voltages [V].
        """
        from ...nonlinear.elements import rate_dependent_pi_run

        v = np.ascontiguousarray(np.atleast_1d(np.asarray(v, dtype=float)))
        y = np.empty_like(v)
        rate_dependent_pi_run(v, self._x, self._element.params, y)
        if y.size:
            self._y = float(y[-1])
        return y

    def step(self, v: float) -> float:
        """Apply one voltage [V]; return the free displacement [m]."""
        return float(self.run(np.array([v]))[0])


def stack_hysteresis(p: PztStageParams, dt: float) -> StackHysteresis:
    """The model file's stack hysteresis (range and stroke of ``[hysteresis]``).

    Parameters
    ----------
    p : PztStageParams
        The PZT stage parameters.
    dt : float
        Sample period [s].
    """
    hp = p.hysteresis
    return StackHysteresis(p.stack, hp.voltage_min, hp.voltage_max, hp.free_stroke, dt)


def fit_stack_hysteresis(u, y, dt: float, *, u_range=None, operators: int = 20,
                         max_threshold: float = 0.45, rate: bool = True) -> dict:
    """Fit the stack model's shape to a measured record (nonlinear least squares).

    Parameters
    ----------
    u, y : array_like
        Voltage [V] and displacement [m], sampled every ``dt``; the record should start
        at the lower input limit (e.g. at a minimum of a major-loop record).
    dt : float
        Sample period [s].
    u_range : (float, float) or None
        Input range for the normalisation; None: the record's.
    operators, max_threshold : int, float
        Fixed play grid.
    rate : bool
        Fit the rate dependence (False: ``rate_time = 0``).

    Returns
    -------
    dict
        ``threshold_decay``, ``static_fraction``, ``asymmetry``, ``rate_time`` (the
        shape), ``stroke``, ``offset`` [m], ``rms_error`` [m], ``rms_error_pct_of_range``.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.size < 20 or np.any(~np.isfinite(u)) or np.any(~np.isfinite(y)):
        raise StagectlInputError("fit_stack_hysteresis needs at least 20 finite samples")
    lo, hi = (float(u.min()), float(u.max())) if u_range is None else map(float, u_range)
    scale = float(np.ptp(y)) or 1.0

    def model(q):
        lam, s, ka, tau, stroke, y0 = q
        sp = StackHysteresisParams(operators, max_threshold, lam, s, ka, tau)
        m = StackHysteresis(sp, lo, hi, stroke * scale, dt)
        m.reset(u[0])
        return m.run(u) + y0 * scale

    def residual(q):
        q = list(q)
        if not rate:
            q.insert(3, 0.0)
        return (model(q) - y) / scale

    q0 = [0.1, 0.5, 0.0] + ([0.01] if rate else []) + [1.0, float(y.min()) / scale]
    lb = [1e-3, 0.0, -1.0] + ([0.0] if rate else []) + [0.2, -10.0]
    ub = [5.0, 1.0, 1.0] + ([2.0] if rate else []) + [5.0, 10.0]
    res = least_squares(residual, q0, bounds=(lb, ub))
    q = list(res.x)
    if not rate:
        q.insert(3, 0.0)
    rms = float(np.sqrt(np.mean((res.fun * scale) ** 2)))
    return {"threshold_decay": float(q[0]), "static_fraction": float(q[1]),
            "asymmetry": float(q[2]), "rate_time": float(q[3]), "stroke": float(q[4] * scale),
            "offset": float(q[5] * scale), "rms_error": rms,
            "rms_error_pct_of_range": 100.0 * rms / float(np.ptp(y))}


class PztActuator:
    """Discrete PZT actuator: amplifier low-pass, rails, true hysteresis, optional creep.

    Parameters
    ----------
    hysteresis : StackHysteresis or PreisachModel
        The "true" hysteresis, voltage [V] -> free displacement [m] (a copy is kept;
        any object with ``copy``, ``reset(u0)``, ``output``, ``step(v)``, ``u_min``,
        ``u_max``; a :class:`StackHysteresis` must have the actuator's ``dt``).
    amplifier : AmplifierParams
        Drive amplifier (second-order low-pass, output rails [0, voltage_max]).
    dt : float
        Sample period of the controller driving it [s] (the filter is discretised by
        zero-order hold at this period).
    creep : CreepParams or None
        Log creep; None or ``per_decade = 0`` disables it.

    Attributes
    ----------
    rail_clips_ : int
        Samples whose amplifier output was clipped to the rails.
    """

    def __init__(self, hysteresis: PreisachModel, amplifier: AmplifierParams, dt: float,
                 creep: CreepParams | None = None):
        if not (math.isfinite(dt) and dt > 0):
            raise StagectlInputError(f"actuator dt={dt} must be > 0")
        self.hysteresis = hysteresis.copy()
        self.v_max = min(amplifier.voltage_max, hysteresis.u_max)
        self.v_min = max(0.0, hysteresis.u_min)
        self.amplifier = amplifier
        self.dt = float(dt)
        self.creep = creep if (creep is not None and creep.per_decade > 0) else None
        self.reset()

    def reset(self, v0: float = 0.0) -> None:
        """Rest at voltage ``v0`` (reached by rising from negative saturation).

        Parameters
        ----------
        v0 : float
            Voltage to rest at [V].
        """
        from ...nonlinear.elements import amplifier_element, log_creep_element

        v0 = float(np.clip(v0, self.v_min, self.v_max))
        amp = self.amplifier
        # the laws of the in-loop elements (one implementation), run here from Python
        self._amp = amplifier_element("v_command", "v_amp", v_min=self.v_min, v_max=self.v_max,
                                      natural_frequency=amp.natural_frequency,
                                      damping_ratio=amp.damping_ratio, dt=self.dt, v0=v0)
        self.hysteresis.reset(v0 if v0 > self.hysteresis.u_min else None)
        d0 = self.hysteresis.output
        self._creep = None if self.creep is None else log_creep_element(
            "d_hyst", "d", per_decade=self.creep.per_decade, tau_min=self.creep.tau_min,
            decades=self.creep.decades, dt=self.dt, d0=d0)
        self._w = np.zeros(1)
        self._z = np.zeros(1)
        self.voltage = v0

    @property
    def rail_clips_(self) -> int:
        """Samples whose amplifier output was clipped to the rails."""
        return int(self._amp.state[2])

    def step(self, v_command: float) -> float:
        """Advance one sample with the held command [V]; return the free displacement [m].

        Parameters
        ----------
        v_command : float
            Commanded voltage, held over the sample [V].
        """
        w, z = self._w, self._z
        w[0] = float(v_command)
        a = self._amp
        a.update(0.0, self.dt, w, a.state, a.params, z)   # output before the command acts
        v = float(z[0])
        self.voltage = v
        d = self.hysteresis.step(v)
        if self._creep is not None:
            # each lag c_i follows d with time constant tau_i; the sum of their growth is
            # about gamma * d * (decades elapsed) after a step: log creep
            c = self._creep
            w[0] = d
            c.update(0.0, self.dt, w, c.state, c.params, z)
            return float(z[0])
        return d

    def elements(self, command: str, output: str) -> list:
        """This actuator, from rest at 0 V, as ``"input"`` plant elements.

        Amplifier -> stack hysteresis -> creep (if enabled), the same arithmetic as
        :meth:`step`, run by the simulator's compiled loop (:func:`pzt_xy_plant`).
        Intermediate signals: ``v_amp_<output>`` [V] and, with creep,
        ``d_hyst_<output>`` [m].

        Parameters
        ----------
        command, output : str
            The voltage command (a plant input) and the free displacement it gives
            (an input of the flexure stage).

        Returns
        -------
        list of PlantElement
        """
        from ...nonlinear.elements import amplifier_element, log_creep_element

        h = self.hysteresis
        if not isinstance(h, StackHysteresis):
            raise StagectlInputError("the in-loop actuator needs the stack hysteresis "
                                     f"(true_model='stack'), not {type(h).__name__}")
        if abs(h.dt - self.dt) > 1e-12 * self.dt:
            raise StagectlInputError("stack hysteresis dt differs from the actuator's dt")
        v_amp = f"v_amp_{output}"
        d_h = f"d_hyst_{output}" if self.creep is not None else output
        amp = self.amplifier
        els = [amplifier_element(command, v_amp, natural_frequency=amp.natural_frequency,
                                 damping_ratio=amp.damping_ratio, v_min=self.v_min,
                                 v_max=self.v_max, dt=self.dt, name=f"amplifier {command}")]
        els.append(h.element(v_amp, d_h, name=f"stack hysteresis {output}"))
        if self.creep is not None:
            els.append(log_creep_element(d_h, output, per_decade=self.creep.per_decade,
                                         tau_min=self.creep.tau_min,
                                         decades=self.creep.decades, dt=self.dt,
                                         name=f"creep {output}"))
        return els


def pzt_actuator(p: PztStageParams, dt: float | None = None, *, creep: bool = True,
                 true_model: str = "stack") -> PztActuator:
    """The actuator of the model file (true hysteresis, amplifier, creep if enabled).

    Parameters
    ----------
    p : PztStageParams
        The PZT stage parameters.
    dt : float or None
        Sample period [s]; None: the controller's.
    creep : bool
        Include the model file's log creep.
    true_model : {"stack", "preisach"}
        The true hysteresis: the rate-dependent PI stack model (default) or the smooth
        Preisach density (a model of the class the controllers identify).
    """
    dt = 1.0 / p.control.sample_rate if dt is None else dt
    if true_model == "stack":
        hyst = stack_hysteresis(p, dt)
    elif true_model == "preisach":
        hyst = smooth_preisach_model(p.hysteresis)
    else:
        raise StagectlInputError(f"unknown true_model '{true_model}' (stack, preisach)")
    return PztActuator(hyst, p.amplifier, dt, p.creep if creep else None)


class PztDrivenController:
    """Controller protocol for "voltage controller followed by PZT actuators" (deprecated).

    Deprecated: the actuators belong to the plant.  ``simulate(pzt_xy_plant(...),
    controller)`` runs the same actuators as plant elements inside the compiled loop
    (:func:`pzt_xy_plant`), with the same results.

    Parameters
    ----------
    controller : object
        A controller whose outputs are voltages (protocol of :func:`stagectl.sim.simulate`
        except that its ``outputs`` name voltages, e.g. ``["u_x"]``).
    actuators : sequence of PztActuator
        One per controller output, in order.
    outputs : sequence of str
        The plant inputs the actuators drive (``["d_x"]`` or ``["d_x", "d_y"]``).

    The wrapper reports the controller's voltages and its own ``signals`` as extra
    signals, plus the amplifier outputs as ``v_amp_<output>``.
    """

    def __init__(self, controller, actuators, outputs):
        warnings.warn("PztDrivenController is deprecated: simulate(pzt_xy_plant(...), "
                      "controller) runs the actuators in the plant", DeprecationWarning,
                      stacklevel=2)
        self.controller = controller
        self.actuators = list(actuators)
        self.outputs = list(outputs)
        if not (len(self.actuators) == len(self.outputs) == len(controller.outputs)):
            raise StagectlInputError("PztDrivenController needs one actuator and one plant "
                                     "input per controller output")
        self.dt = controller.dt
        self.inputs = list(controller.inputs)
        self.signals = (list(controller.outputs) + list(getattr(controller, "signals", []))
                        + [f"v_amp_{o}" for o in self.outputs])
        for a in self.actuators:
            if abs(a.dt - self.dt) > 1e-12 * self.dt:
                raise StagectlInputError("actuator dt differs from the controller's dt")

    def reset(self) -> None:
        self.controller.reset()
        for a in self.actuators:
            a.reset()

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """One sample: the controller's voltages through the actuators.

        Parameters
        ----------
        t : float
            Time of the sample [s].
        y : ndarray
            Measured plant outputs, in the order of ``inputs`` [m].

        Returns
        -------
        ndarray
            Free PZT displacements [m], then the controller's voltages [V] and signals, and
            the amplifier outputs [V].
        """
        out = np.asarray(self.controller.step(t, y), dtype=float)
        nv = len(self.actuators)
        d = [a.step(v) for a, v in zip(self.actuators, out[:nv])]
        vamp = [a.voltage for a in self.actuators]
        return np.concatenate([d, out, vamp])


def pzt_flexure_plant(flexure_params=None, pzt_params: PztStageParams | None = None, *,
                      noise: bool = True, damping_ratio: float | None = None):
    """The flexure XY stage driven by PZT free displacements, with laser-sensor noise.

    Returns a :class:`stagectl.sim.SampledPlant` with inputs ``d_x, d_y`` [m], outputs
    ``x, y, v_x, v_y`` and Gaussian noise of ``sensor.noise_std`` on ``x`` and ``y``.

    Parameters
    ----------
    flexure_params : FlexureStageParams, optional
        The flexure stage; None: the flexure model file ``pzt_params`` names
        (:func:`~stagectl.stages.pzt_xy.params.load_pzt_flexure`).
    pzt_params : PztStageParams, optional
        The PZT stage (sensor noise); None: the bundled model file.
    noise : bool
        Add the sensor noise ``sensor.noise_std`` [m] on ``x`` and ``y``.
    damping_ratio : float, optional
        Modal damping ratio [1]; None: the flexure model file's.
    """
    from .params import load_pzt, load_pzt_flexure
    from ...sim import SampledPlant
    from ..flexure_xy.plants import flexure_xy_stage

    pp = pzt_params if pzt_params is not None else load_pzt()[0]
    fp = flexure_params if flexure_params is not None else load_pzt_flexure(pp)
    sys = flexure_xy_stage(fp, damping_ratio=damping_ratio)
    std = pp.sensor.noise_std if noise else 0.0
    return SampledPlant(sys, noise_std={"x": std, "y": std} if std > 0 else None)


def pzt_actuator_elements(p: PztStageParams, axis: str, dt: float | None = None, *,
                          creep: bool = True) -> list:
    """The PZT actuator of one axis as plant elements: ``u_<axis>`` -> ``d_<axis>``.

    Amplifier (``v_amp_d_<axis>``), stack hysteresis and, if ``creep``, log creep
    (:meth:`PztActuator.elements`).

    Parameters
    ----------
    p : PztStageParams
        The PZT stage parameters.
    axis : {"x", "y"}
        The axis.
    dt : float or None
        Controller tick [s]; None: the model file's sample rate.
    creep : bool
        Include the model file's log creep.
    """
    check_axis(axis)
    act = pzt_actuator(p, dt, creep=creep)
    return act.elements(f"u_{axis}", f"d_{axis}")


def pzt_xy_plant(flexure_params=None, pzt_params: PztStageParams | None = None, *,
                 axes=("x", "y"), noise: bool = True, creep: bool = True,
                 damping_ratio: float | None = None, dt: float | None = None):
    """The PZT flexure XY stage with its actuators in the plant, voltages in.

    The flexure stage of :func:`pzt_flexure_plant` behind one PZT actuator per axis in
    ``axes`` (amplifier, rate-dependent PI stack hysteresis, log creep) as ``"input"``
    elements the simulator's compiled loop runs once per tick.  Inputs ``u_<axis>``
    [V] for the axes in ``axes`` (``d_<axis>`` [m] of the other axes stays a free
    input); outputs ``x, y, v_x, v_y`` [m, m/s] with the laser-sensor noise on ``x``
    and ``y``.  The result records ``v_amp_d_<axis>`` and ``d_<axis>`` as signals.

    Parameters
    ----------
    flexure_params : FlexureStageParams, optional
        The flexure stage; None: the flexure model file ``pzt_params`` names
        (:func:`~stagectl.stages.pzt_xy.params.load_pzt_flexure`).
    pzt_params : PztStageParams, optional
        The PZT stage; None: the bundled model file.
    axes : sequence of {"x", "y"}
        Axes with an actuator.
    noise : bool
        Add the sensor noise ``sensor.noise_std`` [m] on ``x`` and ``y``.
    creep : bool
        Include the model file's log creep.
    damping_ratio : float, optional
        Modal damping ratio [1]; None: the flexure model file's.
    dt : float, optional
        Controller tick the actuators are discretised at [s]; None: the model file's
        sample rate (a controller of another ``dt`` is refused by ``simulate``).

    Returns
    -------
    stagectl.sim.SampledPlant

    Examples
    --------
    >>> plant = pzt_xy_plant(axes=("x",))
    >>> plant.input_names
    ['d_y', 'u_x']
    """
    from ...sim import SampledPlant
    from .params import load_pzt

    pp = pzt_params if pzt_params is not None else load_pzt()[0]
    axes = check_axes(axes)
    bare = pzt_flexure_plant(flexure_params, pp, noise=noise, damping_ratio=damping_ratio)
    els = [e for a in axes for e in pzt_actuator_elements(pp, a, dt, creep=creep)]
    return SampledPlant(bare.sys, elements=els, noise_std=bare.noise_std or None)
