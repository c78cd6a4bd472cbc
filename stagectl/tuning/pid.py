r"""Tune a discrete PID position loop with CasADi/IPOPT.

The loop is the one :class:`stagectl.control.pid.DiscretePID` runs (parallel form,
filtered derivative, forward-Euler integral) around the zero-order-hold
discretisation of a linear plant.  The closed-loop recursion over the horizon is
unrolled symbolically (``casadi.Function.mapaccum``), so IPOPT gets exact
derivatives of

.. math::

    J(K_p, K_i, K_d) = \frac{1}{N}\sum_{k=0}^{N-1} \Bigl(1 + \frac{t_k}{T}\Bigr)
                       \Bigl(\frac{r - y_k}{r}\Bigr)^2

(time-weighted squared error of a step of height ``r`` over the horizon ``T``,
optionally against a constant load disturbance ``d`` on a second plant input, e.g.
the Coulomb friction opposing the move, which makes integral action pay off)
subject to the overshoot limit :math:`y_k \le r(1 + \mathrm{os})`, the actuator
limit :math:`|u_k| \le u_{max}` and, if asked, the settling band
:math:`|r - y_k| \le b` for :math:`t_k \ge t_s`.  Gains are scaled by nominal
values derived from the plant (so IPOPT sees numbers of order one) and the best of
a few starting points is kept.

The derivative-free peer (:meth:`PidTuner.tune_derivative_free`: Nelder-Mead on a
penalty version of the same problem, each evaluation a :func:`stagectl.sim.simulate`
run) is there to be compared against in ``benchmarks/tune_pid.py``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import control as ct
import numpy as np
import scipy.optimize

from ..control.pid import DiscretePID, PIDController
from ..errors import StagectlInputError
from ..sim import SampledPlant, simulate

__all__ = ["PidTuner", "TuningResult", "casadi_pid_step"]


@dataclass(frozen=True)
class TuningResult:
    """Outcome of one tuning run.

    Attributes
    ----------
    kp, ki, kd : float
        Gains [u/m], [u/(m*s)], [u*s/m].
    cost : float
        Objective ``J`` at the gains (linear loop) [1].
    feasible : bool
        Whether every constraint holds (within 1e-6 relative).
    max_overshoot : float
        Largest ``y/r - 1`` over the horizon [1].
    max_u : float
        Largest ``|u|`` [u].
    spectral_radius : float
        Largest closed-loop eigenvalue magnitude (< 1: stable) [1].
    solver : str
        Which optimiser and its return status.
    evaluations : int
        Objective evaluations (IPOPT iterations for CasADi).
    seconds : float
        Wall time of the tuning [s].
    """

    kp: float
    ki: float
    kd: float
    cost: float
    feasible: bool
    max_overshoot: float
    max_u: float
    spectral_radius: float
    solver: str
    evaluations: int
    seconds: float

    @property
    def gains(self) -> tuple[float, float, float]:
        return (self.kp, self.ki, self.kd)


class PidTuner:
    """Tune ``kp, ki, kd`` of a discrete PID on a step response.

    Parameters
    ----------
    dt : float
        Controller sample period [s].
    horizon : float
        Length of the simulated step [s].
    step : float
        Step height ``r`` [m].
    u_max : float
        Actuator limit [u] (e.g. the supply voltage).
    overshoot : float
        Allowed overshoot as a fraction of the step [1].
    band, settle_time : float, optional
        Require ``|r - y| <= band`` [m] from ``settle_time`` [s] on.
    tf : float, optional
        Derivative filter time constant [s] (default ``2*dt``).
    disturbance : float
        Constant value of the plant's second input (if it has one) during the step,
        e.g. ``-Fc`` on a force input for friction opposing a positive move [input units].
    starts : sequence of float
        Multipliers of the nominal gains used as starting points [1].
    """

    def __init__(self, *, dt: float, horizon: float, step: float, u_max: float,
                 overshoot: float = 0.01, band: float | None = None,
                 settle_time: float | None = None, tf: float | None = None,
                 disturbance: float = 0.0, starts=(0.5, 1.0, 2.0)):
        self.dt, self.horizon, self.step, self.u_max = dt, horizon, step, u_max
        self.overshoot, self.band, self.settle_time = overshoot, band, settle_time
        self.tf = 2 * dt if tf is None else tf
        self.disturbance = disturbance
        self.starts = tuple(starts)

    # -- set-up -----------------------------------------------------------------------
    def _validate(self, plant: ct.StateSpace):
        for name in ("dt", "horizon", "step", "u_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise StagectlInputError(f"{name}={v} must be a finite number > 0")
        if not 0 <= self.overshoot < 1:
            raise StagectlInputError(f"overshoot={self.overshoot} must be in [0, 1)")
        if (self.band is None) != (self.settle_time is None):
            raise StagectlInputError("give both band and settle_time, or neither")
        if self.settle_time is not None and not 0 < self.settle_time < self.horizon:
            raise StagectlInputError(f"settle_time={self.settle_time} must lie inside the horizon")
        if self.horizon / self.dt > 20000:
            raise StagectlInputError("horizon/dt > 20000 samples: shorten the horizon")
        if self.horizon < 10 * self.dt:
            raise StagectlInputError(f"horizon={self.horizon} s is under 10 samples of dt={self.dt} s")
        if not (isinstance(plant, ct.StateSpace) and plant.ninputs in (1, 2)
                and plant.noutputs == 1 and ct.isctime(plant, strict=True)):
            raise StagectlInputError("plant must be a continuous control.StateSpace with one "
                                     "output and inputs [control] or [control, disturbance] "
                                     "(e.g. sys[['pos_table'], ['u_cmd', 'F_table']])")
        if plant.ninputs == 1 and self.disturbance != 0:
            raise StagectlInputError("a disturbance needs a plant with a second input")

    def _nominal(self, plant: ct.StateSpace) -> np.ndarray:
        """Nominal gains: half the actuator range on the full step error, integral and
        derivative corners a decade around the crossover of ``kp * P``."""
        kp = 0.5 * self.u_max / self.step
        w = np.logspace(-1, math.log10(math.pi / self.dt), 400)
        mag = np.abs(plant[0, 0].frequency_response(w).complex).ravel() * kp
        wc = float(w[np.argmin(np.abs(mag - 1.0))])
        return np.array([kp, kp * wc / 5.0, kp / wc * 0.5])

    def _plant_forms(self, plant):
        """The plant's ZOH discretisation at ``dt`` and its :class:`SampledPlant`, made
        once per plant and ``dt`` (the optimisers evaluate one plant many times)."""
        key = (self.dt, plant.ninputs, *((m.shape, m.tobytes()) for m in
                                         (np.asarray(plant.A), np.asarray(plant.B),
                                          np.asarray(plant.C), np.asarray(plant.D))))
        memo = getattr(self, "_memo", None)
        if memo is None or memo[0] != key:
            d = ct.c2d(plant, self.dt, "zoh")
            names = ["u", "d"][:plant.ninputs]
            sp = SampledPlant(ct.ss(plant.A, plant.B, plant.C, 0, inputs=names, outputs=["y"]))
            memo = self._memo = (key, (np.asarray(d.A), np.asarray(d.B), np.asarray(d.C)), sp)
        return memo[1], memo[2]

    def _loop_matrices(self, plant):
        (A, Bd, C), _ = self._plant_forms(plant)
        w = Bd[:, 1] * self.disturbance if Bd.shape[1] > 1 else np.zeros(Bd.shape[0])
        return A.copy(), Bd[:, 0].copy(), C.ravel().copy(), w

    def _casadi_rollout(self, A, B, C, Wd, N):
        n = A.shape[0]
        h, tf, r = self.dt, self.tf, self.step
        z = ca.SX.sym("z", n + 3)                 # plant state, integrator, derivative, ed_prev
        g = ca.SX.sym("g", 3)
        x, integ, dfilt, ed_prev = z[:n], z[n], z[n + 1], z[n + 2]
        y = ca.mtimes(ca.DM(C).T, x)
        e, ed = r - y, -y
        dnew = (tf * dfilt + g[2] * (ed - ed_prev)) / (tf + h)
        u = g[0] * e + integ + dnew
        xn = ca.mtimes(ca.DM(A), x) + ca.DM(B) * u + ca.DM(Wd)
        f = ca.Function("loop", [z, g], [ca.vertcat(xn, integ + h * g[1] * e, dnew, ed),
                                          ca.vertcat(y, u)])
        return f.mapaccum("rollout", N)

    # -- evaluation shared by both optimisers --------------------------------------
    def evaluate(self, plant: ct.StateSpace, gains) -> dict:
        """Step response of the linear loop with ``gains`` via :func:`stagectl.sim.simulate`.

        Parameters
        ----------
        plant : control.StateSpace
            Continuous-time plant with one output, the driven input first and optionally a
            disturbance input second (discretised at the tuner's ``dt``).
        gains : sequence of float
            ``(kp, ki, kd)`` [u/y, u/(y*s), u*s/y].
        """
        _, sp = self._plant_forms(plant)
        pid = DiscretePID(*(max(float(v), 0.0) for v in gains), dt=self.dt, tf=self.tf)
        res = simulate(sp, PIDController(pid, measure="y", drive="u", reference=self.step),
                       self.horizon - self.dt, substeps=1, record_states=False,
                       disturbances={"d": self.disturbance} if plant.ninputs > 1 else None)
        y, u, t = res["y"], res["u"], res.t
        w = 1.0 + t / self.horizon
        cost = float(np.mean(w * ((self.step - y) / self.step) ** 2))
        viol = [np.maximum(y / self.step - 1 - self.overshoot, 0),
                np.maximum(np.abs(u) / self.u_max - 1, 0)]
        if self.band is not None:
            late = t >= self.settle_time - 1e-12
            viol.append(np.maximum(np.abs(self.step - y[late]) / self.band - 1, 0))
        A, B, C, _ = self._loop_matrices(plant)
        return {"t": t, "y": y, "u": u, "cost": cost,
                "violation": float(max(np.max(v) if v.size else 0.0 for v in viol)),
                "max_overshoot": float(np.max(y) / self.step - 1), "max_u": float(np.max(np.abs(u))),
                "spectral_radius": self.spectral_radius(A, B, C, gains)}

    def spectral_radius(self, A, B, C, gains) -> float:
        """Largest closed-loop eigenvalue magnitude of plant + PID (linear).

        Parameters
        ----------
        A, B, C : ndarray
            Discretised plant matrices at the tuner's ``dt``, driven input only [SI units
            of the plant].
        gains : sequence of float
            ``(kp, ki, kd)`` [u/y, u/(y*s), u*s/y].
        """
        pid = DiscretePID(*(max(float(v), 0.0) for v in gains), dt=self.dt, tf=self.tf).to_statespace()
        P = ct.ss(A, B[:, None], C[None, :], 0, self.dt, inputs=["u"], outputs=["y"])
        cl = ct.interconnect([P, pid], inputs=["r"], outputs=["y"])
        return float(np.max(np.abs(np.linalg.eigvals(cl.A))))

    def _result(self, plant, gains, solver, evals, seconds) -> TuningResult:
        ev = self.evaluate(plant, gains)
        return TuningResult(*(max(float(v), 0.0) for v in gains), ev["cost"], ev["violation"] <= 1e-6,
                            ev["max_overshoot"], ev["max_u"], ev["spectral_radius"], solver,
                            int(evals), seconds)

    # -- optimisers -------------------------------------------------------------------
    def tune(self, plant: ct.StateSpace) -> "PidTuner":
        """Gradient-based tuning (CasADi + IPOPT); sets ``result_`` and ``gains_``.

        Parameters
        ----------
        plant : control.StateSpace
            Continuous-time plant with one output, the driven input first and optionally a
            disturbance input second (discretised at the tuner's ``dt``).
        """
        self._validate(plant)
        t0 = time.perf_counter()
        A, B, C, Wd = self._loop_matrices(plant)
        N = int(round(self.horizon / self.dt))
        scale = self._nominal(plant)
        gs = ca.SX.sym("gs", 3)
        g = gs * ca.DM(scale)
        roll = self._casadi_rollout(A, B, C, Wd, N)
        _, out = roll(ca.DM.zeros(A.shape[0] + 3), ca.repmat(g, 1, N))
        y, u = out[0, :], out[1, :]
        t = np.arange(N) * self.dt
        w = ca.DM(1.0 + t / self.horizon).T
        J = ca.sum2(w * ((self.step - y) / self.step) ** 2) / N
        cons, lbg, ubg = [y.T / self.step - 1], [-np.inf * np.ones(N)], [self.overshoot * np.ones(N)]
        cons.append(u.T / self.u_max)
        lbg.append(-np.ones(N))
        ubg.append(np.ones(N))
        if self.band is not None:
            k0 = int(math.ceil(self.settle_time / self.dt - 1e-9))
            cons.append((self.step - y[k0:]).T / self.band)
            lbg.append(-np.ones(N - k0))
            ubg.append(np.ones(N - k0))
        nlp = {"x": gs, "f": J, "g": ca.vertcat(*cons)}
        solver = ca.nlpsol("pid_tune", "ipopt", nlp, {
            "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False, "ipopt.max_iter": 300,
            "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8})
        best, evals = None, 0
        for s in self.starts:
            sol = solver(x0=[s, s, s], lbx=[0, 0, 0], ubx=[100, 100, 100],
                         lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
            st = solver.stats()
            evals += int(st.get("iter_count", 0))
            cand = (float(sol["f"]), np.asarray(sol["x"]).ravel() * scale, st["return_status"])
            ok = st["success"]
            if ok and (best is None or cand[0] < best[0]):
                best = cand
        if best is None:
            raise StagectlInputError(
                "no gains meet the constraints (overshoot, actuator limit, settling band) "
                "on this plant; relax the band/settle time or raise the actuator limit")
        self.result_ = self._result(plant, best[1], f"casadi/ipopt: {best[2]}", evals,
                                    time.perf_counter() - t0)
        self.gains_ = self.result_.gains
        return self

    def tune_derivative_free(self, plant: ct.StateSpace, *, max_evaluations: int = 2000,
                             penalty: float = 1e3) -> TuningResult:
        """The peer: Nelder-Mead on ``J + penalty * violation^2`` from the same nominal start.

        Parameters
        ----------
        plant : control.StateSpace
            Continuous-time plant with one output, the driven input first and optionally a
            disturbance input second (discretised at the tuner's ``dt``).
        max_evaluations : int
            Most cost evaluations.
        penalty : float
            Weight of the squared constraint violation [1].
        """
        self._validate(plant)
        t0 = time.perf_counter()
        scale = self._nominal(plant)
        count = [0]

        def f(gs):
            count[0] += 1
            if np.any(gs < 0):
                return 1e6 * (1 + float(np.sum(np.minimum(gs, 0) ** 2)))
            ev = self.evaluate(plant, gs * scale)
            if not np.isfinite(ev["cost"]) or ev["spectral_radius"] >= 1:
                return 1e6
            return ev["cost"] + penalty * ev["violation"] ** 2

        best = None
        for s in self.starts:
            r = scipy.optimize.minimize(f, np.full(3, s), method="Nelder-Mead",
                                        options={"maxfev": max_evaluations // len(self.starts),
                                                 "xatol": 1e-6, "fatol": 1e-10})
            if best is None or r.fun < best.fun:
                best = r
        return self._result(plant, best.x * scale, f"scipy nelder-mead: {best.message}", count[0],
                            time.perf_counter() - t0)


def casadi_pid_step(state, gains, r, y, *, dt: float, u_min, u_max, b: float = 1.0,
                    c: float = 0.0, anti_windup: str = "clamp",
                    integral_error_limit: float = math.inf):
    """One sample of :func:`stagectl.control.pid.pid_step` (automatic mode) in CasADi.

    The same arithmetic as the numba controller, written on CasADi symbols so that a
    rolled-out loop has exact derivatives with respect to the gains: parallel form,
    backward-Euler filtered derivative, forward-Euler integral, output limits and the
    ``"clamp"`` (conditional integration) or ``"none"`` anti-windup, and the
    integrator input limit (the error clipped to ``+-integral_error_limit`` before it is
    integrated, the same ``min``/``max`` as the numba step, so a rolled-out loop is the
    simulator's to rounding; its derivative is the clip's one-sided one).

    Parameters
    ----------
    state : casadi.SX or casadi.MX, shape (4,)
        Integrator [u], filtered derivative [u], previous derivative error [y] and the
        first-sample flag (1: no previous sample), as :func:`pid_step` keeps them
        (its ``S_I, S_D, S_ED, S_FIRST`` entries).
    gains : casadi.SX or casadi.MX, shape (4,)
        ``kp`` [u/y], ``ki`` [u/(y*s)], ``kd`` [u*s/y] and the derivative filter
        time constant ``tf`` [s].
    r, y : casadi.SX or casadi.MX
        Reference and measurement this sample [y].
    dt : float
        Sample period [s].
    u_min, u_max : float or casadi.SX or casadi.MX
        Output limits this sample [u].
    b, c : float
        Set-point weights of the proportional and derivative terms [1].
    anti_windup : {"clamp", "none"}
        Anti-windup strategy (back-calculation is not provided).
    integral_error_limit : float
        Limit of the integrator's input [y] (``DiscretePID(integral_error_limit=)``);
        infinite: none.

    Returns
    -------
    (u, u_unlimited, new_state)
        The limited output, the output before the limits [u], and the next state.
    """
    if anti_windup not in ("clamp", "none"):
        raise StagectlInputError(f"anti_windup={anti_windup!r}: the CasADi PID has 'clamp' "
                                 "and 'none'")
    if not integral_error_limit > 0:
        raise StagectlInputError(f"integral_error_limit={integral_error_limit} must be > 0")
    integ, dfilt, ed_prev, first = state[0], state[1], state[2], state[3]
    kp, ki, kd, tf = gains[0], gains[1], gains[2], gains[3]
    ed = c * r - y
    ed_prev = ca.if_else(first != 0, ed, ed_prev)
    d = (tf * dfilt + kd * (ed - ed_prev)) / (tf + dt)
    u = kp * (b * r - y) + integ + d
    u_sat = ca.fmin(ca.fmax(u, u_min), u_max)
    ei = r - y
    if math.isfinite(integral_error_limit):
        ei = ca.fmin(ca.fmax(ei, -integral_error_limit), integral_error_limit)
    di = dt * ki * ei
    if anti_windup == "clamp":
        hold = ca.logic_or(ca.logic_and(u > u_max, di > 0), ca.logic_and(u < u_min, di < 0))
        di = ca.if_else(hold, 0.0, di)
    return u_sat, u, ca.vertcat(integ + di, d, ed, 0.0)
