"""The PZT loop rolled out tick by tick in CasADi: scenario numbers, the tick
function and its sensitivities, blocked rollouts as a CasADi callback."""

from __future__ import annotations

import math

import numpy as np

def _scenario_matrices(p, fp, dt: float) -> dict:
    """Numbers of one scenario's actuator and stage, as the simulator runs them."""
    import control as ct

    from ....nonlinear.elements import amplifier_ad_bd
    from ..plants import _stack_thresholds, pzt_actuator, pzt_flexure_plant

    act = pzt_actuator(p, dt)
    Aa, Ba = amplifier_ad_bd(act.amplifier.natural_frequency, act.amplifier.damping_ratio, dt)
    plant = pzt_flexure_plant(fp, p, noise=False)
    sysx = ct.ss(plant.sys.A, plant.sys.B[:, :1], plant.sys.C[:1, :], 0)
    d = ct.c2d(sysx, dt, "zoh")
    sp = p.stack
    r, w = _stack_thresholds(sp.operators, sp.max_threshold, sp.threshold_decay)
    taus = p.creep.tau_min * 10.0 ** np.arange(p.creep.decades)
    hp = p.hysteresis
    return {"As": np.asarray(d.A), "Bs": np.asarray(d.B).ravel(), "Cs": np.asarray(d.C).ravel(),
            "Aa": np.asarray(Aa), "Ba": np.asarray(Ba), "r": r, "w": w, "P0": float(np.sum(w * r)),
            "stroke": hp.free_stroke, "s": sp.static_fraction, "ka": sp.asymmetry,
            "tau": sp.rate_time, "gamma": p.creep.per_decade, "ca": np.exp(-dt / taus),
            "v_min": act.v_min, "v_max": act.v_max, "h_min": hp.voltage_min,
            "h_max": hp.voltage_max}


#: scenario numbers carried through the rolled-out state, in this order (sizes from
#: the stage: ``ns`` stage states, ``npl`` plays, ``nc`` creep lags)
_THETA_SCALARS = ("P0", "stroke", "s", "ka", "tau", "gamma", "v_min", "v_max", "h_min", "h_max")


def _theta(m: dict) -> np.ndarray:
    """One scenario's numbers as a flat vector (see :data:`_THETA_SCALARS`)."""
    return np.concatenate([m["As"].ravel(), m["Bs"], m["Cs"], m["Aa"].ravel(), m["Ba"], m["r"],
                           m["w"], m["ca"], [m[k] for k in _THETA_SCALARS]])


def _tick_function(ns: int, npl: int, nc: int, dt: float, u_limits, jit: bool = False,
                   integral_error_limit: float = math.inf, jit_derivatives: bool = True,
                   sensitivities: bool = False):
    """CasADi function of one tick: ``(z, [r, u_ff, noise]) -> (z+, [y, u_cmd, u])``.

    ``z`` is the loop state (stage, amplifier, plays, previous normalised input,
    creep lags, PID), then the gains ``(kp, ki, kd, tf)`` and the scenario's numbers
    (:func:`_theta`), both carried unchanged, so one function rolls out every
    scenario and the gains' derivatives flow through the state.  The PID's integrator
    input is clipped to ``+-integral_error_limit`` [m] (infinite: none), as
    :class:`~stagectl.control.pid.DiscretePID` clips it.  With ``jit`` the function
    (and, with ``jit_derivatives``, its derivatives) is compiled with the system C
    compiler (:func:`stagectl.tuning.jit.casadi_jit_options`).
    """
    import casadi as ca

    from ....tuning.pid import casadi_pid_step

    nx = ns + 2 + npl + 1 + nc + 4
    nth = ns * ns + 2 * ns + 4 + 2 + 2 * npl + nc + len(_THETA_SCALARS)
    zz = ca.SX.sym("z", nx + 4 + nth)
    inp = ca.SX.sym("inp", 3)
    r, uff, noise = inp[0], inp[1], inp[2]
    x, g, th = zz[:nx], zz[nx:nx + 4], zz[nx + 4:]
    cut = np.cumsum([0, ns * ns, ns, ns, 4, 2, npl, npl, nc])
    As = ca.reshape(th[cut[0]:cut[1]], ns, ns).T          # row-major ravel
    Bs, Cs = th[cut[1]:cut[2]], th[cut[2]:cut[3]]
    Aa, Ba = ca.reshape(th[cut[3]:cut[4]], 2, 2).T, th[cut[4]:cut[5]]
    thr, w, lag = th[cut[5]:cut[6]], th[cut[6]:cut[7]], th[cut[7]:cut[8]]
    P0, stroke, s, ka, tau, gamma, v_min, v_max, h_min, h_max = (
        th[cut[8] + i] for i in range(len(_THETA_SCALARS)))
    i = 0
    xs = x[i:i + ns]; i += ns                       # noqa: E702
    xa = x[i:i + 2]; i += 2                         # noqa: E702
    z = x[i:i + npl]; i += npl                      # noqa: E702
    a_prev = x[i]; i += 1                           # noqa: E702
    cr = x[i:i + nc]; i += nc                       # noqa: E702
    pid = x[i:i + 4]
    lo, hi = float(u_limits[0]), float(u_limits[1])
    y = ca.dot(Cs, xs)
    u_pid, _, pid_n = casadi_pid_step(pid, g, r, y + noise, dt=dt, u_min=lo - uff,
                                      u_max=hi - uff, integral_error_limit=integral_error_limit)
    u_cmd = uff + u_pid
    u = ca.fmin(ca.fmax(u_cmd, lo), hi)
    # actuator (PztActuator.step): rails, stack hysteresis, creep, amplifier update
    v = ca.fmin(ca.fmax(xa[0], v_min), v_max)
    a = (ca.fmin(ca.fmax(v, h_min), h_max) - h_min) / (h_max - h_min)
    sc = 1.0 + tau * ca.fabs(a - a_prev) / dt
    zn = ca.fmin(ca.fmax(z, a - thr * sc), a + thr * sc)
    P = ca.dot(w, zn)
    dh = stroke * ((1.0 - s) * (P - P0) + s * (a + ka * a * (1.0 - a)))
    d = dh + gamma * ca.sum1(cr)
    crn = lag * cr + (1.0 - lag) * dh
    xan = ca.mtimes(Aa, xa) + Ba * u
    xsn = ca.mtimes(As, xs) + Bs * d
    zn_all = ca.vertcat(xsn, xan, zn, a, crn, pid_n, g, th)
    out = ca.vertcat(y, u_cmd, u)
    import shutil

    from ....tuning.jit import casadi_jit_options

    # the JIT needs the system C compiler; without one the function runs interpreted
    opts = (casadi_jit_options("stagectl_pzt_jit", derivatives=jit_derivatives)
            if jit and shutil.which("gcc") else {})
    if not sensitivities:
        return ca.Function("pzt_tick", [zz, inp], [zn_all, out], opts), nx
    # forward sensitivities to the gains carried in the state: S = d(loop state)/d(gains)
    # (nx x 4, column-major after z), S+ = (dx+/dx) S + dx+/dg, and the outputs'
    # derivatives (dy/dg, du_cmd/dg, du/dg, column-major after the outputs): the
    # directional derivatives CasADi's forward mode forms, one tick at a time
    S = ca.SX.sym("S", nx, 4)
    xg = zz[:nx + 4]
    seed = ca.vertcat(S, ca.SX.eye(4))
    Sn = ca.jtimes(zn_all[:nx], xg, seed)
    dout = ca.jtimes(out, xg, seed)
    return ca.Function("pzt_tick_sens", [ca.vertcat(zz, ca.vec(S)), inp],
                       [ca.vertcat(zn_all, ca.vec(Sn)), ca.vertcat(out, ca.vec(dout))],
                       casadi_jit_options("stagectl_pzt_sens_jit") if opts else {}), nx


def _initial_state(m: dict, nx: int) -> np.ndarray:
    """Loop state at rest at 0 V (plays as :meth:`StackHysteresis.reset` leaves them,
    the PID's first-sample flag set)."""
    ns, npl = m["As"].shape[0], m["r"].size
    x0 = np.zeros(nx)
    x0[ns + 2:ns + 2 + npl] = m["r"]
    x0[-1] = 1.0
    return x0


def _rollout(f, n: int, block: int = 50, cache: dict | None = None):
    """``f`` rolled out over ``n`` ticks as nested ``mapaccum`` (inner blocks of
    ``block`` ticks: far quicker to build and differentiate than one long one).

    ``cache``: a dict keeping the inner block, shared by rollouts of several lengths.

    Returns ``(function, padded length)``; pad the inputs to that length and keep the
    first ``n`` outputs.
    """
    cache = {} if cache is None else cache
    if "block" not in cache:
        cache["block"] = f.mapaccum("block", block)
    outer = -(-int(n) // block)
    return cache["block"].mapaccum("rollout", outer), outer * block


def _padded(a: np.ndarray, n: int) -> np.ndarray:
    """Columns of ``a`` repeated from the last one up to ``n`` columns."""
    if a.shape[1] >= n:
        return a
    return np.hstack([a, np.repeat(a[:, -1:], n - a.shape[1], axis=1)])


def _rollouts_callback():
    """The class :class:`_Rollouts` (defined on first use: it derives from
    :class:`casadi.Callback`, and casadi is imported lazily)."""
    global _Rollouts
    if _Rollouts is not None:
        return _Rollouts
    import casadi as ca

    class Unary(ca.Callback):
        """A callback of one input and one output, with the sparsity of ``self._f``."""

        def __init__(self, name, f):
            ca.Callback.__init__(self)
            self._f = f
            self.construct(name, {})

        def get_n_in(self):
            return 1

        def get_n_out(self):
            return 1

        def get_sparsity_in(self, i):
            return self._f.sparsity_in(0)

        def get_sparsity_out(self, i):
            return self._f.sparsity_out(0)

    class Rollouts(Unary):
        """A vector function of the gains given by two CasADi functions, its value and
        its Jacobian (the sensitivity rollout), so that the NLP built on it does not
        differentiate the rollout graph."""

        def __init__(self, name, value, jacobian):
            self._value, self._jacobian = value, jacobian
            Unary.__init__(self, name, value)

        def eval(self, arg):
            return [self._value(arg[0])]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            x = ca.MX.sym("x", self._value.sparsity_in(0))
            y = ca.MX.sym("y", self._value.sparsity_out(0))
            if self._jac_cb is None:
                self._jac_cb = Jacobian(name + "_rollout", self._jacobian)
            return ca.Function(name, [x, y], [self._jac_cb(x)], inames, onames, opts)

        _jac_cb = None

    class Jacobian(Unary):
        """The rollout's Jacobian, the last one kept (IPOPT asks for it again for the
        Hessian); its own derivative is taken as zero: the Hessian of the Lagrangian
        is then the Gauss-Newton one (the rollout linearised, the functions of its
        positions, squares, RMS, maxima, differentiated twice)."""

        def __init__(self, name, jacobian):
            self._jacobian, self._last = jacobian, (None, None)
            Unary.__init__(self, name, jacobian)

        def eval(self, arg):
            x = np.asarray(arg[0]).ravel()
            if self._last[0] is None or not np.array_equal(self._last[0], x):
                self._last = (x.copy(), self._jacobian(arg[0]))
            return [self._last[1]]

        def has_jacobian(self):
            return True

        def get_jacobian(self, name, inames, onames, opts):
            x = ca.MX.sym("x", self._jacobian.sparsity_in(0))
            o = ca.MX.sym("o", self._jacobian.sparsity_out(0))
            zero = ca.MX(ca.Sparsity(o.numel(), x.numel()))
            return ca.Function(name, [x, o], [zero], inames, onames, opts)

    _Rollouts = Rollouts
    return Rollouts


_Rollouts = None
