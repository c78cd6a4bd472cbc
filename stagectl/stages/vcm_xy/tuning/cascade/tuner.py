"""The cascade tuner: the rollout over the scenarios, IPOPT in trust-region rounds
from several starts, the simulator's judgement of every candidate."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable

import casadi as ca
import numpy as np

from ...cascade import CascadeController, CascadeGains, CoilProfile, step_reference
from .....errors import StagectlInputError
from .....nonlinear.friction import stribeck_force
from ...plants import vcm_axis_matrices
from .....tuning.nlp_library import compiled_nlpsol, compiles_on_success
from .ipopt import _compiled, _Progress
from .line_search import simulator_line_search
from .linearised import (ObserverModel, _gain_vector, _loop_function, _plant, _plant_response,
                         observer_gain_function, peak_sensitivities)
from .problem import (OBSERVER_FIELDS, TUNED_FIELDS, CascadeProblem, CascadeTuningResult,
                      InfeasibleTuningError)
from .rollout import _current_ticks
from .surrogates import _last_exit_time, _smooth_abs, _smooth_max, smooth_quantiser

def ranked_starts(starts: list, ranking: str) -> list:
    """The start points in the order IPOPT runs from them: by surrogate cost ``"J0"``
    (``ranking`` ``"surrogate"``), or by simulator ``"score"`` (``"simulator"``; the
    unscored after the scored, by surrogate cost)."""
    if ranking == "surrogate":
        return sorted(starts, key=lambda c: c["J0"])
    return sorted(starts, key=lambda c: (c["score"] is None,
                                         c["score"] if c["score"] is not None else c["J0"]))


class CascadeTuner:
    """Tune the cascade of one VCM axis over a scenario set.

    Parameters
    ----------
    problem : CascadeProblem
        Objective and constraints.
    progress : callable, optional
        Called with one line of text per block of IPOPT iterations and per start.
    progress_every : int
        IPOPT iterations per progress line.
    select : callable, optional
        ``select(gains) -> float``: scores each start's IPOPT solution and each feasible
        start point itself (e.g. on the full simulator,
        :func:`stagectl.stages.vcm_xy.tuning.baseline.simulator_cost`); the lowest is kept (the
        result's ``solver_status`` says when that is a start point). Default: the
        surrogate cost of the IPOPT solutions.
    noise_counts : float
        Width of the uniform reading error of the rollout's encoder while the reference
        moves, in counts (0: the exact position; :meth:`_reading_errors`) [1].
    noise_seed : int
        Seed of its draws.
    """

    def __init__(self, problem: CascadeProblem, *, progress: Callable[[str], None] | None = None,
                 progress_every: int = 10, select: Callable | None = None,
                 noise_counts: float = 0.0, noise_seed: int = 2014):
        self.problem = problem
        self.select = select
        self.simulator_evals = 0        # calls of `select` (all solves)
        if select is not None:
            def counted(gains):
                self.simulator_evals += 1
                return select(gains)

            self.select = counted
        self.progress = progress or (lambda s: None)
        self.progress_every = progress_every
        if not (noise_counts >= 0 and math.isfinite(noise_counts)):
            raise StagectlInputError(f"tuner: noise_counts={noise_counts} must be >= 0")
        self.noise_counts, self.noise_seed = float(noise_counts), int(noise_seed)
        self.nlp_compiled = False       # the last solve's NLP ran from its compiled library

    def _reading_errors(self, p0, S: int, N: int) -> np.ndarray:
        """The encoder's rounding as the rollout's reading error: per scenario a row of
        ``N`` seeded uniform draws of one count's width times ``noise_counts`` (the
        rounding error's statistics); the rollout applies them while the reference moves
        (a resting encoder reads one value) [m].

        Parameters
        ----------
        p0 : VcmStageParams
            The nominal plant (its encoder resolution).
        S, N : int
            Scenarios and outer samples.

        Returns
        -------
        numpy.ndarray
            ``(S, N)`` draws [m].
        """
        rng = np.random.default_rng(self.noise_seed)
        q = float(np.min(p0.encoder_resolution)) * self.noise_counts
        return np.array([rng.uniform(-0.5 * q, 0.5 * q, N) for _ in range(S)]).reshape(S, N)

    def _scenario_parameters(self, PP, p0, N: int):
        """The NLP parameters of the scenarios' plants (columns of ``PP``) and of their
        encoder reading errors (:meth:`_reading_errors`), and their values: the symbols
        ``(plants, reading)`` and the vector appended to every parameter vector.

        Parameters
        ----------
        PP : numpy.ndarray
            ``(n, S)``: each scenario's plant vector.
        p0 : VcmStageParams
            The nominal plant (its encoder resolution).
        N : int
            Outer samples.

        Returns
        -------
        plants, reading : casadi.MX
            ``(n, S)`` and ``(S, N)`` symbols.
        values : numpy.ndarray
            Their values, column-major, plants first.
        """
        S = PP.shape[1]
        PPs, Ws = ca.MX.sym("plants", PP.shape[0], S), ca.MX.sym("reading", S, N)
        return PPs, Ws, np.concatenate([PP.ravel(order="F"),
                                        self._reading_errors(p0, S, N).ravel(order="F")])

    @staticmethod
    def _kept_surrogate(fg, combos, prof, x, widths, pfix) -> float:
        """The surrogate cost of log-gains ``x`` with the step profile ``prof`` (its
        parameters from ``combos``, the starts), at the sharpest band edge (the last of
        ``widths``)."""
        pval = next(c["pval"] for c in combos if c["prof"] == prof)
        return float(fg(x, np.concatenate([pval, np.ones(len(x)), widths[-1:], pfix]))[0])

    def _solver(self, name: str, nlp: dict, opts: dict, extra: tuple, fast):
        """IPOPT on ``nlp``, the NLP's ``(f, g)`` function and the ``extra`` functions
        (``(name, expression)`` of ``(x, p)``): with ``problem.jit`` compiled into the disk
        cache (:func:`stagectl.tuning.nlp_library.compiled_nlpsol`; while a library is
        not there, ``fast()``: the NLP with its rollout step JIT-compiled alone, see
        :meth:`_jit_rollouts`), else interpreted."""
        jit = self.problem.jit
        solver, fns, self.nlp_compiled = compiled_nlpsol(
            name, nlp, opts, extra=extra, fallback=fast if jit else None, emit=self.progress,
            interpret=not jit)
        return solver, solver.oracle(), fns

    def _jit_rollouts(self, f: ca.Function, N: int, calls, nlp: dict, extra: tuple):
        """``nlp`` and the ``extra`` expressions with each rollout of ``calls`` (its
        inputs and output, from ``f.mapaccum(N)``) on ``f`` compiled alone by CasADi's JIT
        (its derivatives interpreted): the same operations."""
        roll = _compiled(f, self.progress).mapaccum("roll", N)
        new = ca.graph_substitute([nlp["f"], nlp["g"]] + [e for _, e in extra],
                                  [o for _, o in calls], [roll(*a)[1] for a, _ in calls])
        return dict(nlp, f=new[0], g=new[1]), tuple((n, e) for (n, _), e in zip(extra, new[2:]))

    # -- reference -----------------------------------------------------------------------
    def _reference(self, p, axis, gains, N):
        """Rows [x_r, v_r, a_r(t+lead), v_r(t+lead), a_f(t+lead)] at the outer ticks (the
        controller's own)."""
        pr = self.problem
        if pr.objective == "track":
            traj = pr.trajectory
        else:
            traj = step_reference(0.0, pr.height, axis=axis, duration=pr.horizon + 0.05,
                                  gains=gains, params=p)
        profile = CoilProfile.from_params(p, axis, gains.friction_linear_zone) if axis == "y" else None
        ctrl = CascadeController(gains, traj, coil_profile=profile)
        t = np.arange(N) / gains.position_rate
        ref = ctrl.reference(t)[:, :5]      # with a_f, the observer's known friction column
        return ref - np.array([ref[0, 0], 0, 0, 0, 0]), t, traj

    # -- rollout -------------------------------------------------------------------------
    def _step_function(self, axis, base: CascadeGains, n, om: ObserverModel | None = None,
                       quantum: float = 0.0):
        """One outer period; symbolic plant matrices (per scenario) as parameters.

        Inputs ``(z, ref, th, pp, K, rq, wq)``: state, reference row, the :data:`TUNED_FIELDS`
        values, the scenario vector, the observer gain (unused without ``om``),
        ``rq = [r, phase]``: the sharpness ``0 <= r < 1`` of the encoder's smooth
        quantiser (:func:`smooth_quantiser`; 0: the exact position) and the grating's
        offset [m], and the encoder's reading error this tick [m]; output rows
        ``[pos, iref, u...]`` with the true position."""
        pr = self.problem
        ndiv = int(round(base.current_rate / base.position_rate))
        Tp = 1.0 / base.position_rate
        coil = base.velocity_feedback == "coil"
        no = 5 if om is not None else 0
        # plant, vf, vrf, xprev, xrprev, Ipos, Icur [, observer x_hat (3), fixed comp., sum i]
        z = ca.SX.sym("z", n + 6 + no)
        th = ca.SX.sym("th", len(TUNED_FIELDS))
        Ko = ca.SX.sym("K", 3)
        ref = ca.SX.sym("ref", 5)
        rq = ca.SX.sym("rq", 2)
        wq = ca.SX.sym("wq")
        pp = ca.SX.sym("pp", n * n + 3 * n + 5 * n + 4)  # Ad, Bd, C, [Fc, Fst, share, vs]
        Ad = ca.reshape(pp[:n * n], n, n)
        Bd = ca.reshape(pp[n * n:n * n + 3 * n], n, 3)
        C = ca.reshape(pp[n * n + 3 * n:n * n + 8 * n], 5, n)
        Fc, Fst, share, vs = (pp[n * n + 8 * n + i] for i in range(4))
        Ka, KF, Kv, Kv1, Kp, KI, tf = (th[i] for i in range(7))
        x, vf, vrf, xprev, xrprev, Ipos, Icur = (z[:n], z[n], z[n + 1], z[n + 2], z[n + 3], z[n + 4],
                                                 z[n + 5])
        xr, vr, ar, vlead, af = ref[0], ref[1], ref[2], ref[3], ref[4]
        y = ca.mtimes(C, x)
        pos_true = y[0]
        pos = smooth_quantiser(pos_true + rq[1], quantum, rq[0]) - rq[1] + wq   # the encoder's reading
        if coil:
            raw, raw_r = y[3], vr
        else:
            raw, raw_r = (pos - xprev) / Tp, (xr - xrprev) / Tp
        vf = (tf * vf + Tp * raw) / (tf + Tp)
        vrf = (tf * vrf + Tp * raw_r) / (tf + Tp)
        vlin = base.friction_linear_zone
        sgn = stribeck_force(vlead, 1.0, base.static_ratio, base.stribeck_velocity, v_lin=vlin)
        e = xr - pos
        vfb, vrfb, dcomp = vf, vrf, 0.0
        if om is not None:
            # the kernel's observer update: predict with the mean measured current of the
            # last period minus the fixed compensation's force, correct with the position
            xh, ufp, isum = z[n + 6:n + 9], z[n + 9], z[n + 10]
            ff = om.g * ufp
            fk = om.KF * isum / ndiv - om.coil_share * ff
            ft = -(1 - om.coil_share) * ff
            xn = ca.mtimes(ca.DM(om.F), xh) + ca.DM(om.G) * fk + ca.DM(om.Gt) * ft
            xh = xn + Ko * (pos - ca.dot(ca.DM(om.H), xn))
            dcomp = -om.friction_gain * xh[2] / om.g
            if om.use_velocity:
                vfb, vrfb = xh[1], vr
        uc = (Ka * ar + KF * sgn + Kv * base.Kv0 * (vrfb - vfb) + Kv * (Kv1 - base.Kv0) * vlead
              + Kp * e + Ipos + dcomp)
        iref = base.Ki * uc
        Ipos_n = Ipos + Tp * KI * e
        x, Icur, isum_n, upre, _ = _current_ticks(pr, base, ndiv, x, iref, vlead, Icur,
                                                  Ad, Bd, C, (Fc, Fst, share, vs))
        zn = ca.vertcat(x, vf, vrf, pos, xr, Ipos_n, Icur)
        if om is not None:
            zn = ca.vertcat(zn, xh, KF * sgn + Ka * af, isum_n)
        out = ca.vertcat(pos_true, iref, *upre)
        return ca.Function("outer", [z, ref, th, pp, Ko, rq, wq], [zn, out]), ndiv

    def _scenario_vector(self, p, axis, dt):
        Ad, Bd, C = _plant(p, axis, dt)
        return np.concatenate([Ad.ravel(order="F"), Bd.ravel(order="F"), C.ravel(order="F"),
                               [p.Fc, p.Fst, p.friction_coil_share, p.vs]])

    # -- the solve -----------------------------------------------------------------------
    def tune(self, scenarios, axis: str, start: CascadeGains) -> CascadeTuningResult:
        """Solve from ``start`` (one start per step profile and gain start) over ``scenarios``.

        The NLP is built once, the step profile of a start its parameter; every start
        is one IPOPT solve of it.

        Parameters
        ----------
        scenarios : sequence of VcmStageParams
            Plants; the first is the nominal one.
        axis : {"x", "y"}
            Axis.
        start : CascadeGains
            Starting gains (also the scale of the decision vector and the source of
            the fixed hardware entries: rates, current PI, feed-forward lead, and the
            estimators: with the in-loop observer its noise intensities are tuned too).
        """
        with compiles_on_success():     # a failed run leaves no library compile behind
            return self._tune(scenarios, axis, start)

    def _tune(self, scenarios, axis: str, start: CascadeGains) -> CascadeTuningResult:
        pr = self.problem
        t0 = time.perf_counter()
        evals0 = self.simulator_evals
        plants = list(scenarios)
        S = len(plants)
        base = dataclasses.replace(start, U_supply=pr.u_max * plants[0].Ks)
        dt, Tp = 1.0 / base.current_rate, 1.0 / base.position_rate
        # track: the first `horizon` seconds of the trajectory
        horizon = min(pr.trajectory.duration, pr.horizon) if pr.objective == "track" else pr.horizon
        N = int(round(horizon / Tp))
        n = vcm_axis_matrices(plants[0], axis, drive=True)[0].shape[0]
        om = ObserverModel.from_gains(plants[0], axis, base) if base.uses_observer else None
        quantum = float(np.min(plants[0].encoder_resolution))
        f, ndiv = self._step_function(axis, base, n, om, quantum=quantum)
        roll = f.mapaccum("roll", N)
        calls = []                              # each rollout's inputs and output
        PP = np.column_stack([self._scenario_vector(q, axis, dt) for q in plants])
        scale = _gain_vector(base)
        scale = np.where(scale > 0, scale, 1.0)
        free = [i for i, k in enumerate(TUNED_FIELDS)
                if k in pr.tuned and (om is not None or k not in OBSERVER_FIELDS)]
        nf = len(free)
        # decision variables y, the log-gains s = D y with the per-start diagonal scaling D a
        # parameter (from the curvature of the nominal cost at the start, see below)
        yv = ca.MX.sym("y", nf)
        Dp = ca.MX.sym("D", nf)
        s = yv * Dp
        ths = [float(v) for v in scale]
        for j, i in enumerate(free):
            ths[i] = ca.exp(s[j]) * scale[i]    # log-scaled gains
        th = ca.vertcat(*ths)
        Kobs = (observer_gain_function(om)(th[7], th[8]) if om is not None else ca.DM.zeros(3))
        t_k = np.arange(N) * Tp
        REF = ca.MX.sym("ref", 5, N)            # the start's step profile: a parameter
        WB = ca.MX.sym("wband")                 # width of the band edge (continuation)
        g, lbg, ubg, names = [], [], [], []
        costs = []
        target = pr.height if pr.objective != "track" else None
        z0 = ca.DM.zeros(n + 6 + (5 if om is not None else 0))
        if math.isfinite(pr.ms_max):
            w = np.logspace(0, math.log10(0.999 * math.pi / Tp), pr.ms_points)
            loop = _loop_function(base.velocity_feedback == "coil", base.Ki, base.Kv0, Tp,
                                  om).map(len(w))
        # the scenarios' plants and the encoder's rounding as a reading error while the
        # reference moves: parameters, so the compiled NLP serves every scenario set of this
        # size (the nominal plant's design, the start gains, the problem's bounds and, with
        # ms_nominal_only off, every scenario's frequency response are its constants)
        PPs, Ws, pfix = self._scenario_parameters(PP, plants[0], N)
        moving = ca.fabs(REF[1, :]) > 0

        def rollout(j, rq, noisy=True):
            args = (z0, REF, ca.repmat(th, 1, N), ca.repmat(PPs[:, j], 1, N),
                    ca.repmat(Kobs, 1, N), ca.DM(rq),
                    Ws[j, :] * moving if noisy else ca.DM.zeros(1, N))
            out = roll(*args)[1]
            calls.append((args, out))
            return out[0, :], out[1, :], out[2:, :]

        def cost_of(pos):
            e = (pos - (target if target is not None else REF[0, :]))
            if pr.objective == "settle" and pr.settle_form == "last-exit":
                return _last_exit_time(e, pr.band * pr.band_margin, WB, Tp, pr.log_weight)
            if pr.objective == "settle":
                b = pr.band * pr.band_margin
                lr = (ca.log(e * e + (0.05 * b) ** 2) - math.log(b * b)) / pr.band_softness
                sp = ca.log1p(ca.exp(-ca.fabs(lr))) + ca.fmax(lr, 0)      # softplus
                return ca.sum2(1 / (1 + ca.exp(-lr)) + pr.log_weight * sp) * Tp
            if pr.objective == "itae":
                return ca.sum2(ca.DM(t_k).T * _smooth_abs(e, 0.1 * pr.band)) * Tp / pr.height
            return ca.sqrt(ca.sum2(e * e) / N + 1e-18) / pr.band

        quantised = pr.quantiser_sharpness > 0 and quantum > 0
        read = quantised or self.noise_counts > 0         # the encoder's reading modelled
        exact0 = None
        for j in range(S):
            # each scenario its own grating offset (golden-ratio sequence): the set
            # averages over where the quantiser's steps fall
            pos, iref, U = rollout(j, [pr.quantiser_sharpness, quantum * ((0.6180339887 * j) % 1.0)])
            costs.append(cost_of(pos))
            if read:
                # the constraints on the command and the overshoot hold for the exact
                # encoder on the nominal plant: the quantiser's steps (or the reading
                # error) make the command chatter, which the drive clips (in the
                # simulator as in the rollout)
                if j == 0:
                    pos, iref, U = exact0 = rollout(0, [0.0, 0.0], noisy=False)
            # the command limits (voltage, current) on the plants `voltage_nominal_only` says
            command = (not read or j == 0) and (j == 0 or not pr.voltage_nominal_only)
            if j == 0 and pr.objective != "track":
                g.append(_smooth_max((pos - pr.height) / pr.height / max(pr.max_overshoot, 1e-4)))
                lbg.append([-np.inf])
                ubg.append([1.0])
                names += ["overshoot"]
            if command:
                k0 = int(round(pr.voltage_skip / Tp))
                Uv = U[-1, k0:] / (pr.u_max * pr.voltage_headroom)
                g.append(_smooth_max(ca.horzcat(Uv, -Uv)))
                lbg.append([-np.inf])
                ubg.append([1.0])
                names += ["peak voltage"]
            if command:
                g.append(_smooth_max(ca.horzcat(iref, -iref) / base.I_max))
                lbg.append([-np.inf])
                ubg.append([1.0])
                names += ["peak current"]
            if math.isfinite(pr.ms_max) and (j == 0 or not pr.ms_nominal_only):
                P, z = _plant_response(plants[j], axis, base, w)
                PR = np.vstack([P.real[:, 0], P.imag[:, 0], P.real[:, 1], P.imag[:, 1],
                                P.real[:, 2], P.imag[:, 2]])
                re, im = loop(th, Kobs, PR, np.vstack([z.real, z.imag]))
                if pr.ms_aggregate:
                    # one constraint: the smooth minimum of |1 + L|^2 Ms_max^2 over the grid
                    # (under-estimates by at most log(n)/300: on the safe side)
                    g.append(-_smooth_max(-(re * re + im * im) * pr.ms_max ** 2))
                    lbg.append([1.0])
                    ubg.append([np.inf])
                    names += ["Ms"]
                else:
                    g.append((re * re + im * im).T)
                    lbg.append(np.full(len(z), 1.0 / pr.ms_max ** 2))
                    ubg.append(np.full(len(z), np.inf))
                    names += ["Ms"] * len(z)
        if pr.objective == "settle":
            # as the simulator's settling cost: nominal, mean and a smooth maximum (the tail)
            wn = pr.nominal_weight if S > 1 else 1.0
            cv = ca.vertcat(*costs).T
            J = (wn * costs[0] + (1 - wn) * 0.5 * (ca.sum2(cv) / S
                                                  + _smooth_max(cv, pr.tail_sharpness))) / 0.01
        else:
            J = sum(costs) / S
        lbg, ubg = np.concatenate(lbg), np.concatenate(ubg)
        nlp = {"x": yv, "p": ca.vertcat(ca.vec(REF), Dp, WB, ca.vec(PPs), ca.vec(Ws)),
               "f": J, "g": ca.vertcat(*g)}
        bounds = [pr.psd_bounds if TUNED_FIELDS[i] in OBSERVER_FIELDS else pr.gain_bounds
                  for i in free]
        lbx = np.array([math.log(b[0]) for b in bounds])
        ubx = np.array([math.log(b[1]) for b in bounds])
        cb = _Progress(self.progress, self.progress_every, nf, nlp["g"].shape[0])
        c_curv = cost_of(exact0[0]) if exact0 is not None else costs[0]
        extra = (("cascade_grad0", ca.gradient(c_curv / 0.01, yv)),)
        solver, fg, (grad0,) = self._solver("cascade_tune", nlp, {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": pr.max_iter, "ipopt.hessian_approximation": pr.hessian,
            "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5,
            "iteration_callback": cb, "expand": pr.expand, "ipopt.mu_strategy": pr.mu_strategy,
            "ipopt.mu_init": pr.mu_init, "ipopt.watchdog_shortened_iter_trigger": 0,
            **({"ipopt.limited_memory_initialization": "constant",
                "ipopt.limited_memory_init_val": pr.lbfgs_init}
               if pr.hessian == "limited-memory" and pr.lbfgs_init else {})},
            extra, lambda: self._jit_rollouts(f, N, calls, nlp, extra))

        def curvature(x, pv, h=1e-3):
            # the diagonal of the nominal cost's Hessian by central differences of its
            # exact gradient (second derivatives of the compiled rollout cost a long
            # compile)
            out = np.zeros(nf)
            for i in range(nf):
                dx = np.zeros(nf)
                dx[i] = h
                out[i] = float((np.asarray(grad0(x + dx, pv)).ravel()[i]
                                - np.asarray(grad0(x - dx, pv)).ravel()[i]) / (2 * h))
            return out

        hdiag = curvature if pr.curvature_scaling else None
        self.progress(f"  NLP: {nf} variables, {nlp['g'].shape[0]} constraints, {S} scenarios, "
                      f"{N} outer samples (built in {time.perf_counter() - t0:.1f} s)")

        widths = np.array(pr.band_widths if pr.objective == "settle"
                          and pr.settle_form == "last-exit" else pr.band_widths[:1], dtype=float)
        if pr.objective == "track":
            start_list = [{}]
        elif pr.move_times:
            start_list = [{"move_time": T, "profile_voltage": 0.0} for T in pr.move_times]
        else:
            start_list = [{"profile_voltage": fr * pr.u_max * plants[0].Ks, "move_time": 0.0}
                          for fr in pr.profile_fractions]
        def gains_of(xs, prof):
            vals = {TUNED_FIELDS[i]: float(np.exp(xs[j]) * scale[i]) for j, i in enumerate(free)}
            return dataclasses.replace(base, **vals, **prof)

        # every start: its surrogate cost and violations, and (with `select`) the
        # simulator's score of the feasible ones; IPOPT runs from the best
        # `ipopt_starts` of them (feasible by score first, then the others by cost)
        combos = []
        for prof in start_list:
            ref, _, _ = self._reference(plants[0], axis, dataclasses.replace(base, **prof), N)
            pval = np.asarray(ref.T).ravel(order="F")
            for gs in pr.gain_starts:
                gmul = dict(gs)
                tag = (f"profile {prof['profile_voltage']:.1f} V" if prof.get("profile_voltage")
                       else f"S-curve {prof['move_time'] * 1e3:.1f} ms" if prof.get("move_time")
                       else "track")
                if gmul:
                    tag += ", " + ", ".join(f"{k} x{v:g}" for k, v in gmul.items())
                x0 = np.array([math.log(gmul.get(TUNED_FIELDS[i], 1.0)) for i in free])
                J0, g0 = (np.asarray(v).ravel() for v in fg(x0, np.concatenate(
                    [pval, np.ones(nf), widths[:1], pfix])))
                v0 = np.maximum(lbg - g0, 0) + np.maximum(g0 - ubg, 0)
                worst0 = {}
                for nm, v in zip(names, v0):
                    worst0[nm] = max(worst0.get(nm, 0.0), float(v))
                feasible = float(np.max(v0)) <= 1e-6
                # every start is scored (the simulator cost carries its own constraint
                # penalties); one that violates the NLP's constraints competes only when
                # ``start_points_compete`` says so
                score = (self.select(gains_of(x0, prof))
                         if self.select and (feasible or pr.start_points_compete) else None)
                self.progress(f"  start ({tag}): surrogate cost {float(J0[0]):.4g}, violations "
                              + (", ".join(f"{k} {v:.3g}" for k, v in worst0.items() if v > 0)
                                 or "none")
                              + (f", simulator cost {score * 1e3:.2f} ms" if score is not None else ""))
                combos.append({"tag": tag, "prof": prof, "pval": pval, "x0": x0, "J0": float(J0[0]),
                               "score": score})
        order = ranked_starts(combos, pr.start_ranking)
        k_ipopt = len(order) if pr.ipopt_starts is None else pr.ipopt_starts
        cands, starts, iters = [], [], 0

        def admissible_at(pk):
            # within the gain bounds and the NLP's constraints (parameters pk, D = 1)
            def admissible(x):
                if np.any(x < lbx) or np.any(x > ubx):
                    return False
                gv = np.asarray(fg(x, pk)[1]).ravel()
                return float(np.max(np.maximum(lbg - gv, 0) + np.maximum(gv - ubg, 0))) < 1e-4
            return admissible

        for c in order:
            if c["score"] is not None:
                cands.append((c["J0"], c["x0"], "start point (IPOPT not kept)", c["prof"],
                              {"profile": c["tag"] + " (start point)", "simulator_cost": c["score"]}))
                starts.append(cands[-1][4])
        for c in order[:k_ipopt]:
            tag, prof, pval, x0 = c["tag"], c["prof"], c["pval"], c["x0"]
            cb.tag = tag
            D = np.ones(nf)
            if hdiag is not None:
                # the nominal cost's curvature per log-gain at the start: a variable whose
                # cost changes by its curvature h over a step has its unit at 1/sqrt(|h|)
                # (Ka: about 1 %), none larger than 1
                h = np.abs(np.asarray(hdiag(x0, np.concatenate([pval, D, widths[:1], pfix]))).ravel())
                D = 1.0 / np.sqrt(np.maximum(np.nan_to_num(h, nan=1.0), 1.0))
                self.progress(f"  start ({tag}): variable scales "
                              + ", ".join(f"{TUNED_FIELDS[i]} {d:.3g}" for i, d in zip(free, D)))
            xk, radius, score_k = x0, pr.trust_radius, c["score"]
            if self.select is not None and score_k is None:
                score_k = self.select(gains_of(x0, prof))
            score0 = score_k
            for stage, wb in enumerate(widths):
                # continuation over the band edge's width: each round starts from the best
                # point so far and solves within a box of `radius` around it (a trust
                # region: the surrogate follows the simulator only so far); its solution
                # is the next round's start if it lowers the simulator's score (with
                # `select`; else the surrogate cost), else the box is halved
                stag = tag + (f", band edge {wb:g}" if len(widths) > 1 else "")
                cb.tag = stag
                pk = np.concatenate([pval, D, [wb], pfix])
                # the NLP's figures at log-gains x: its variable is x / D, so with D = 1
                pe = np.concatenate([pval, np.ones(nf), [wb], pfix])
                Jk, gk = (np.asarray(v).ravel() for v in fg(xk, pe))
                feas_k = float(np.max(np.maximum(lbg - gk, 0) + np.maximum(gk - ubg, 0))) <= 1e-6
                lo_k, hi_k = np.maximum(lbx, xk - radius), np.minimum(ubx, xk + radius)
                cb.reset(lbg, ubg, D)
                sol = solver(x0=xk / D, p=pk, lbx=lo_k / D, ubx=hi_k / D, lbg=lbg, ubg=ubg)
                st = solver.stats()
                iters += int(st.get("iter_count", 0))
                xs, fs = np.asarray(sol["x"]).ravel() * D, float(sol["f"])
                if cb.best is not None and cb.best[0] < fs:
                    # the interior-point iterates need not descend monotonically on this
                    # rough surrogate: keep the best feasible one it visited
                    fs, xs = cb.best
                Jx, gx = fg(xs, pe)
                gval = np.asarray(gx).ravel()
                viol = np.maximum(lbg - gval, 0) + np.maximum(gval - ubg, 0)
                status = st["return_status"]
                ok = status in ("Solve_Succeeded", "Solved_To_Acceptable_Level") or (
                    status == "Maximum_Iterations_Exceeded" and float(np.max(viol)) < 1e-4)
                entry = {"profile": stag, "status": status, "cost": float(Jx),
                         "max_violation": float(np.max(viol)),
                         "iterations": int(st.get("iter_count", 0))}
                if not ok:
                    bind = {}
                    for nm, v in zip(names, viol):
                        bind[nm] = max(bind.get(nm, 0.0), float(v))
                    entry["binding"] = sorted((k for k, v in bind.items() if v > 1e-6),
                                              key=lambda k: -bind[k])
                starts.append(entry)
                self.progress(f"  start ({stag}): {status}, surrogate cost {entry['cost']:.4g}, "
                              f"{entry['iterations']} iterations")
                if not ok:
                    radius *= 0.5
                    continue
                if self.select is not None:
                    sc_ = self.select(gains_of(xs, prof))
                    entry["simulator_cost"] = sc_
                    self.progress(f"  IPOPT ({stag}): simulator cost {sc_ * 1e3:.2f} ms")
                    improved = sc_ < score_k
                else:
                    sc_, improved = None, not (feas_k and entry["cost"] >= float(Jk[0]))
                cands.append((entry["cost"], xs, status, prof, entry))
                if self.select is not None and pr.score_iterates:
                    # the round's other feasible iterates, each scored once (the start
                    # and the solution are scored already)
                    seen = [xk, np.asarray(xs)]
                    n_it = 0
                    for fi, xi in cb.iterates:
                        if any(np.max(np.abs(xi - y)) <= 1e-12 for y in seen):
                            continue
                        seen.append(xi)
                        si = self.select(gains_of(xi, prof))
                        n_it += 1
                        e3 = dict(entry, profile=stag + " (IPOPT iterate)", cost=float(fi),
                                  simulator_cost=si)
                        e3.pop("max_violation", None)
                        cands.append((float(fi), xi, status, prof, e3))
                        if si < sc_:
                            xs, sc_, improved = xi, si, si < score_k
                    self.progress(f"  IPOPT iterates ({stag}): {n_it} more scored, best "
                                  f"simulator cost {sc_ * 1e3:.2f} ms")
                if self.select is not None and pr.line_search:
                    # IPOPT's step gives the direction; its length is chosen on the
                    # simulator (steps outside the gain bounds or the NLP's constraints
                    # at this round's band edge are not tried)
                    xl, fl, al, ne = simulator_line_search(
                        lambda x, prof=prof: self.select(gains_of(x, prof)), xk, xs, score_k, sc_,
                        pr.line_search, admissible_at(pe))
                    entry["line_search"] = {"step": al, "simulator_cost": fl, "evaluations": ne}
                    self.progress(f"  line search ({stag}): step {al:g} of IPOPT's, simulator "
                                  f"cost {fl * 1e3:.2f} ms ({ne} evaluations)")
                    if al not in (0.0, 1.0):
                        e2 = dict(entry, profile=stag + f" (IPOPT direction, step {al:g})",
                                  simulator_cost=fl)
                        e2.pop("line_search")
                        cands.append((float(fg(xl, pe)[0]), xl, status, prof, e2))
                        xs, sc_, improved = xl, fl, fl < score_k
                if improved:
                    xk, score_k = xs, sc_
                else:
                    radius *= 0.5
            if self.select is not None and pr.line_search and xk is not x0:
                # the rounds' total step from the start, lengthened on the simulator
                # while it falls (the sharpest band edge's constraints)
                xl, fl, al, ne = simulator_line_search(
                    lambda x, prof=prof: self.select(gains_of(x, prof)), x0, xk, score0, score_k,
                    [a for a in pr.line_search if a > 1], admissible_at(pe))
                self.progress(f"  line search ({tag}, all rounds): step {al:g} of the rounds' "
                              f"total, simulator cost {fl * 1e3:.2f} ms ({ne} evaluations)")
                if al > 1:
                    cands.append((float(fg(xl, pe)[0]), xl, "line search", prof,
                                  {"profile": tag + f" (the rounds' total step x{al:g})",
                                   "simulator_cost": fl, "evaluations": ne}))
                    starts.append(cands[-1][4])

        best = None
        for c in cands:
            # the simulator's score where the tuner has one (every candidate then), else
            # the surrogate cost
            score = c[4]["simulator_cost"] if self.select is not None else c[0]
            if best is None or score < best[0]:
                best = (score, c[1], c[2], c[3])
        if best is None:
            binding = [b for e in starts for b in e.get("binding", [])]
            names_b = ", ".join(dict.fromkeys(binding)) or "unknown"
            raise InfeasibleTuningError(
                f"no gains meet the constraints on the scenario set; binding: {names_b} "
                f"(relax --max-overshoot/--umax/--ms, widen the move time or the horizon)",
                {"starts": starts})
        score, xs, status, prof = best
        sur_cost = self._kept_surrogate(fg, combos, prof, xs, widths, pfix)
        gains = dataclasses.replace(gains_of(xs, prof),
                                    label=f"tuned (CasADi/IPOPT, {pr.objective}, {S} scenarios)")
        ms = max(peak_sensitivities(plants, axis, gains, model=plants[0]))
        return CascadeTuningResult(gains, sur_cost, status, iters, time.perf_counter() - t0, ms, {},
                                   starts, self.simulator_evals - evals0,
                                   score if self.select is not None else None)
