"""The PZT PID tuner: the minimax (trust-region SLP) and IPOPT solvers over the
rolled-out scenarios."""

from __future__ import annotations

import math
import time

import numpy as np

from ....errors import StagectlInputError
from ..params import pid_error_limit
from .problem import (_PENALTY, PztGains, PztScenario, PztTuningProblem, PztTuningResult,
                      feedforward_voltages, overshoot_bound)
from .rollout import (_initial_state, _padded, _rollout, _rollouts_callback, _scenario_matrices,
                      _theta, _tick_function)

class _LinearProgramFailed(RuntimeError):
    """A minimax step's linear program has no solution (its message)."""


#: ticks per block of the minimax solver's rollouts (a block per CasADi call)
_NUMERIC_BLOCK = 500
#: the minimax solver stops when its trust region is below this relative half-width [1]
_MIN_BOX = 1e-3
#: weight of a constraint's excess when the IPOPT path ranks its grid of starts [1]
_START_PENALTY = 10.0


class PztPidTuner:
    """Tune the PZT PID (with the inverse feed-forward) over plant scenarios.

    Parameters
    ----------
    params : PztStageParams
        Nominal PZT stage parameters.
    model : PreisachModel
        The compensator's identified hysteresis model (fixed during tuning).
    problem : PztTuningProblem
        Objective and constraints.
    scenarios : sequence of PztScenario
        Plant scenarios (the first should be nominal; the step constraints use it).
    flexure : FlexureStageParams, optional
        Nominal flexure stage; None: the flexure model file ``params`` names.
    progress : callable, optional
        ``progress(line)`` for progress lines.
    """

    def __init__(self, params, model, problem: PztTuningProblem, scenarios, *, flexure=None,
                 progress=None):
        from ..params import load_pzt_flexure

        self.p = params
        self.fp = flexure if flexure is not None else load_pzt_flexure(params)
        self.model = model
        self.problem = problem
        self.scenarios = list(scenarios) or [PztScenario({})]
        self.progress = progress or (lambda line: None)
        self.dt = 1.0 / params.control.sample_rate
        self.u_limits = (0.0, params.control.voltage_limit)

    def _sequences(self):
        pr, dt = self.problem, self.dt
        ts = np.arange(int(round(pr.sine_duration / dt)) + 1) * dt
        rs = pr.reference(ts)
        tt = np.arange(int(round(pr.step_duration / dt)) + 1) * dt
        rt = pr.step_reference(tt)
        std = self.p.sensor.noise_std
        # the sensor noise simulate() draws for the one noisy measurement of the X loop
        # (stagectl.sim: rng.standard_normal((1, ticks, 1)) * std), with the seeds
        # simulator_cost runs the sinusoids and the step draws with
        def sim_noise(seed, n):
            return np.random.default_rng(seed).standard_normal(n) * std
        noise = [sim_noise(pr.noise_seed, ts.size) for _ in self.scenarios]
        if pr.feedforward:
            us = feedforward_voltages(self.model, rs, u_limits=self.u_limits)
            ut = feedforward_voltages(self.model, rt, u_limits=self.u_limits)
        else:
            us, ut = np.zeros(ts.size), np.zeros(tt.size)
        return (ts, rs, us,
                noise, tt, rt, ut,
                [sim_noise(pr.noise_seed + 1 + k, tt.size)
                 for k in range(max(1, pr.step_noise_draws))])

    def _run_setup(self):
        """The rolled-out runs both solvers pose (:meth:`build`, :meth:`_numeric_setup`):
        the sinusoid on every scenario, the step on its noise draws and the PID alone on
        the nominal sinusoid (both on the nominal plant), in the order of the position
        vector (:meth:`_parts`).  Sets the gains' scale, the sinusoid's reference and
        range, the run lengths and the settling ticks.

        Returns
        -------
        (runs, dims, integral_error_limit)
            ``runs``: per run the scenario's matrices (:func:`_scenario_matrices`) and
            its inputs ``[r; u_ff; noise]`` (3 x ticks); ``dims``: the tick's
            ``(ns, npl, nc)``; the PID's integrator input limit (:func:`_tick_function`).
        """
        pr = self.problem
        ts, rs, us, ns_, tt, rt, ut, nt_ = self._sequences()
        g0 = PztGains.from_params(self.p).as_array()
        self._scale = np.where(g0 > 0, g0, 1.0)
        ms = [_scenario_matrices(*sc.apply(self.p, self.fp), self.dt) for sc in self.scenarios]
        m0 = ms[0]
        runs = ([(m, np.vstack([rs, us, nk])) for m, nk in zip(ms, ns_)]
                + [(m0, np.vstack([rt, ut, nk])) for nk in nt_]
                + [(m0, np.vstack([rs, 0 * us, ns_[0]]))])
        self._rs, self._span = rs, pr.hi - pr.lo
        self._N, self._Nt, self._S, self._K = ts.size, tt.size, len(ms), len(nt_)
        self._late = np.flatnonzero(tt >= pr.step_time + pr.settle_time - 1e-12)
        dims = (m0["As"].shape[0], m0["r"].size, m0["ca"].size)
        return runs, dims, pid_error_limit(pr.held_integral_error_limit(self.p))

    def _parts(self, v):
        """The rows of ``v`` (the runs' positions one after the other, or rows of their
        Jacobian; numbers or CasADi) per run (:meth:`_run_setup`): the sinusoids (a list,
        ``N`` ticks each), the step draws (a list, ``Nt`` each), the PID alone (``N``)."""
        N, Nt, S, K = self._N, self._Nt, self._S, self._K
        a = S * N + K * Nt
        return ([v[j * N:(j + 1) * N] for j in range(S)],
                [v[S * N + k * Nt:S * N + (k + 1) * Nt] for k in range(K)], v[a:a + N])

    def build(self):
        """Build the NLP.

        Returns
        -------
        (solver, diag, gfun)
            The IPOPT solver over ``[gains / scale, epsilon, rho_1..rho_S]``, a function
            of the scaled gains giving the per-scenario max and RMS errors, the peak
            voltage and the step's overshoot and late error, and the constraint function.
        """
        import casadi as ca

        pr = self.problem
        runs_in, (ns, npl, nc), e_lim = self._run_setup()
        scale, rs, span = self._scale, self._rs, self._span
        S, K, N, Nt = self._S, self._K, self._N, self._Nt
        gs = ca.MX.sym("gs", 4)
        eps = ca.MX.sym("eps")
        rho = ca.MX.sym("rho", S)
        g = gs * ca.DM(scale)
        f, nx = _tick_function(ns, npl, nc, self.dt, self.u_limits, jit=pr.jit,
                               integral_error_limit=e_lim, jit_derivatives=pr.jit_derivatives)
        inner = {}
        rolls = {n: _rollout(f, n, cache=inner) for n in (N, Nt)}
        runs, outs = [], []         # (initial state, padded inputs, ticks): IPOPT's rollouts
        for m, inp in runs_in:
            n = inp.shape[1]
            roll, n_pad = rolls[n]
            z0 = ca.vertcat(ca.DM(_initial_state(m, nx)), g, ca.DM(_theta(m)))
            inp = ca.DM(_padded(inp, n_pad))
            runs.append((z0, inp, n))
            outs.append(roll(z0, inp)[1][:, :n])
        errs, rms, ucmds = [], [], []
        for out in outs[:S]:
            e = 100.0 * (out[0, :] - ca.DM(rs).T) / span
            errs.append(e)
            rms.append(ca.sqrt(ca.sum2(e ** 2) / N))
            ucmds.append(out[1, :])
        # the step on ``step_noise_draws`` noise draws: its overshoot moves +-0.2 % with it
        ysteps = [out[0, :] for out in outs[S:S + K]]
        # the PID alone (no feed-forward) on the nominal sinusoid: the same gains run
        # the thesis's PID experiment, whose figure the tuning must not worsen
        out_p = outs[-1]
        e_pid = 100.0 * (out_p[0, :] - ca.DM(rs).T) / span
        # IPOPT's constraints are formed from the positions of these runs, one vector
        # Y(gains) whose Jacobian the sensitivity rollout gives (the same derivative as
        # CasADi's forward mode through the nested mapaccum, whose graph takes seconds
        # to build): the diagnostics below keep the direct expressions
        fs, _ = _tick_function(ns, npl, nc, self.dt, self.u_limits, jit=pr.jit,
                               integral_error_limit=e_lim, sensitivities=True)
        inner_s = {}
        sens = {n: _rollout(fs, n, cache=inner_s)[0] for n in {N, Nt}}
        zs = ca.DM.zeros(4 * nx)
        yv = ca.vertcat(*[out[0, :].T for out in outs])
        jv = ca.vertcat(*[ca.mtimes(sens[n](ca.vertcat(z0, zs), inp)[1][3:15:3, :n].T,
                                    ca.diag(ca.DM(scale))) for z0, inp, n in runs])
        cb = _rollouts_callback()("pzt_rollouts", ca.Function("Y", [gs], [yv]),
                       ca.Function("dY", [gs], [jv]))
        Y = cb(gs)
        sin_y, steps_y, pid_y = self._parts(Y)
        errs_n = [100.0 * (y.T - ca.DM(rs).T) / span for y in sin_y]
        rms_n = [ca.sqrt(ca.sum2(e ** 2) / N) for e in errs_n]
        ysteps_n = [y.T for y in steps_y]
        e_pid_n = 100.0 * (pid_y.T - ca.DM(rs).T) / span
        H = pr.step_height
        ystep = ca.vertcat(*ysteps)                   # one row per noise draw
        late = self._late
        dec = np.arange(0, N, pr.decimate)
        os_bound = overshoot_bound([100.0 * (ca.mmax(ys) / H - 1.0) for ys in ysteps],
                                   pr.overshoot_noise_z)
        # the NLP's pieces: the constraints on the ticks given (:meth:`_nlp`)
        self._nlp_parts = {"gs": gs, "eps": eps, "rho": rho, "errs": errs_n, "rms": rms_n,
                           "ysteps": ysteps_n, "e_pid": e_pid_n}
        self._yfun = cb                 # (a Callback lives while referenced)
        full = {"sine": [dec] * S, "pid": dec, "late": [late] * len(ysteps)}
        solver, gfun, self._lbg, self._ubg, self._names = self._nlp(full)
        diag = ca.Function("diag", [gs], [ca.vertcat(*[ca.mmax(ca.fabs(e)) for e in errs]),
                                          ca.vertcat(*rms),
                                          ca.mmax(ca.vertcat(*[ca.mmax(u) for u in ucmds])),
                                          100.0 * (ca.mmax(ystep) / H - 1.0),
                                          100.0 * ca.mmax(ca.fabs(ystep[:, late] - H)) / H,
                                          ca.mmax(ca.fabs(e_pid[dec])), os_bound])
        # the grid of starts is scored on the nominal plant only
        diag0 = ca.Function("diag0", [gs], [ca.mmax(ca.fabs(errs[0])), rms[0], ca.mmax(ucmds[0]),
                                            100.0 * (ca.mmax(ystep) / H - 1.0),
                                            100.0 * ca.mmax(ca.fabs(ystep[:, late] - H)) / H,
                                            ca.mmax(ca.fabs(e_pid[dec])), os_bound])
        self._diag0 = diag0
        return solver, diag, gfun

    def _nlp(self, ticks: dict):
        """IPOPT over ``[gains / scale, epsilon, rho_1..rho_S]`` with the max-error,
        PID-alone and settling constraints on the ticks given (the PID alone's bound
        infinite: :meth:`tune` sets it in ``ubg``).

        Parameters
        ----------
        ticks : dict
            ``"sine"``: per scenario the sinusoid's ticks in the max-error constraints;
            ``"pid"``: the PID alone's; ``"late"``: per step draw the settling ticks.

        Returns
        -------
        (solver, gfun, lbg, ubg, names)
        """
        import casadi as ca

        pr, q = self.problem, self._nlp_parts
        eps, rho, S, H = q["eps"], q["rho"], len(q["errs"]), pr.step_height
        # epigraphs: the objective is linear, every derivative comes from the
        # constraints' Jacobian (the sensitivity rollout over the four gains)
        J = eps + pr.rms_weight * ca.sum1(rho) / S
        cons, lbg, ubg, names = [], [], [], []

        def add(expr, hi, name):
            cons.append(expr)
            n = expr.numel()
            lbg.append(np.full(n, -np.inf))
            ubg.append(np.full(n, hi))
            names.extend([name] * n)

        for j, e in enumerate(q["errs"]):
            add((e[ticks["sine"][j]] ** 2).T - eps ** 2, 0.0, "max tracking error")
            add(q["rms"][j] - rho[j], 0.0, "rms tracking error")
        ysteps = q["ysteps"]
        if pr.overshoot_noise_z > 0:
            add(overshoot_bound([100.0 * (ca.mmax(ys) / H - 1.0) for ys in ysteps],
                                pr.overshoot_noise_z), 100.0 * pr.max_overshoot, "step overshoot")
        for k, ys in enumerate(ysteps):
            if pr.overshoot_noise_z == 0:
                add((100.0 * (ys / H - 1.0)).T, 100.0 * pr.max_overshoot, "step overshoot")
            add(((ys[ticks["late"][k]] - H) / (pr.settle_band * H)).T ** 2, 1.0, "step settling")
        add((q["e_pid"][ticks["pid"]] ** 2).T, np.inf, "PID-only tracking error")
        xv = ca.vertcat(q["gs"], eps, rho)
        g = ca.vertcat(*cons)
        opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                "ipopt.max_iter": int(pr.max_iter), "ipopt.tol": 1e-6,
                "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 3,
                "ipopt.hessian_approximation": pr.hessian}
        solver = ca.nlpsol("pzt_pid_tune", "ipopt", {"x": xv, "f": J, "g": g}, opts)
        return (solver, ca.Function("g", [xv], [g]), np.concatenate(lbg), np.concatenate(ubg),
                names)

    def _set_pid_limit(self, start_figure):
        """The PID alone's limit of the rolled-out problem [% of range] (infinite: none):
        :meth:`PztTuningProblem.pid_alone_limit` with the start gains' rolled-out figure
        ``start_figure()``."""
        lim = self.problem.pid_alone_limit(start_figure)
        self._pid_limit = math.inf if lim is None else lim

    def _scaled_starts(self, g_start, factors):
        """The scaled gain bounds ``(lb, ub)`` (:attr:`PztTuningProblem.bounds` over the
        scale) and the scaled starts, ``g_start`` times each of ``factors`` clipped to
        them."""
        lb = np.array([b[0] for b in self.problem.bounds]) / self._scale
        ub = np.array([b[1] for b in self.problem.bounds]) / self._scale
        return lb, ub, [np.clip(g_start * np.asarray(f, dtype=float) / self._scale, lb, ub)
                        for f in factors]

    def _surrogate(self, diag, gains: np.ndarray) -> dict:
        mx, rms, up, os_, late, pid, osb = (np.asarray(v).ravel()
                                            for v in diag(gains / self._scale))
        return {"max_error_pct": [float(v) for v in mx], "rms_error_pct": [float(v) for v in rms],
                "worst_max_error_pct": float(mx.max()), "mean_rms_error_pct": float(rms.mean()),
                "peak_voltage_V": float(up[0]), "step_overshoot_pct": float(os_[0]),
                "step_overshoot_bound_pct": float(osb[0]),
                "step_late_error_pct": float(late[0]),
                "pid_only_max_error_pct": float(pid[0])}

    def _penalised(self, s: dict, weight: float, voltage: bool = False) -> float:
        """The penalised cost of the surrogate figures ``s``: worst max error + weighted
        mean RMS error + ``weight *`` each constraint's excess (overshoot bound [%], late
        error [% of the step] beyond the settling band, with ``voltage`` the peak voltage
        beyond the limit [% of it], the PID alone's max error beyond its limit).

        The IPOPT path ranks its grid of starts with ``weight`` :data:`_START_PENALTY` and
        the voltage; the minimax solver's merit (:meth:`_merit`) is ``weight``
        :data:`_PENALTY` without it, :func:`simulator_cost`'s figure where the
        constraints hold.
        """
        pr = self.problem
        lim = self._pid_limit
        ex = (max(s["step_overshoot_bound_pct"] - 100.0 * pr.max_overshoot, 0.0)
              + max(s["step_late_error_pct"] - 100.0 * pr.settle_band, 0.0))
        if voltage:
            ex += max(s["peak_voltage_V"] / self.u_limits[1] - 1.0, 0.0) * 100
        ex += max(s["pid_only_max_error_pct"] - lim, 0.0) if math.isfinite(lim) else 0.0
        return s["worst_max_error_pct"] + pr.rms_weight * s["mean_rms_error_pct"] + weight * ex

    def tune(self, start: PztGains | None = None) -> PztTuningResult:
        """Solve from the best starts of a coarse grid; keep the feasible one of least cost.

        The grid (the problem's ``starts``, factors on ``start``) is scored on the
        rolled-out loop with the constraint excess penalised; IPOPT starts from the
        ``n_starts`` best.

        Parameters
        ----------
        start : PztGains, optional
            Gains the start factors multiply; default the model file's.

        Raises
        ------
        StagectlInputError
            No start reaches a point meeting the constraints (the message names the
            binding ones).
        """
        t0 = time.perf_counter()
        pr = self.problem
        self.progress(f"pzt-xy {pr.label}: building the rolled-out loop ({len(self.scenarios)} "
                      f"scenarios, {pr.sine_duration:g} s sinusoid + {pr.step_duration:g} s "
                      "step)")
        if pr.solver == "minimax":
            return self._tune_minimax(start, t0)
        solver, diag, _ = self.build()
        S = len(self.scenarios)
        g_start = (start or PztGains.from_params(self.p)).as_array()
        self._set_pid_limit(
            lambda: self._surrogate(self._diag0, g_start)["pid_only_max_error_pct"])
        sel = np.array([n == "PID-only tracking error" for n in self._names])
        self._ubg[sel] = self._pid_limit ** 2 if math.isfinite(self._pid_limit) else np.inf
        lb, ub, x0s = self._scaled_starts(g_start, pr.starts)
        grid = []
        for x0 in x0s:
            s0 = self._surrogate(self._diag0, x0 * self._scale)
            grid.append((self._penalised(s0, _START_PENALTY, voltage=True), x0, s0))
        grid.sort(key=lambda q: q[0])
        self.progress(f"  {len(grid)} grid starts scored on the nominal plant in {time.perf_counter() - t0:.1f} s; "
                      f"best penalised cost {grid[0][0]:.3f}")
        if pr.rescore_starts > 0 and S > 1:
            # the objective is the worst case over the scenarios: the best nominal
            # starts are ranked again on all of them
            top = []
            for _, x0, _ in grid[:int(pr.rescore_starts)]:
                s1 = self._surrogate(diag, x0 * self._scale)
                top.append((self._penalised(s1, _START_PENALTY, voltage=True), x0, s1))
            grid = sorted(top, key=lambda q: q[0]) + grid[int(pr.rescore_starts):]
            self.progress(f"  best {len(top)} ranked on all {S} scenarios "
                          f"({time.perf_counter() - t0:.1f} s): best penalised cost {grid[0][0]:.3f}")
        runs, iters = [], 0
        chosen = grid[:max(1, int(pr.n_starts))]
        for j, (_, x0, _) in enumerate(chosen):
            cur = self._assess(diag, x0)
            cur.update(start=[float(v) for v in x0 * self._scale], source="grid", rounds=[])
            rho = pr.trust_region
            for k in range(int(pr.rounds)):
                # IPOPT inside a box around the current point (the step response is
                # sensitive to the gains: the linearisation holds only nearby)
                lbx = np.maximum(lb, cur["x"] / rho)
                ubx = np.minimum(ub, cur["x"] * rho)
                xi = np.concatenate([cur["x"], [1.02 * cur["surrogate"]["worst_max_error_pct"]],
                                     1.02 * np.asarray(cur["surrogate"]["rms_error_pct"])])
                sol = solver(x0=xi, lbx=np.concatenate([lbx, np.zeros(1 + S)]),
                             ubx=np.concatenate([ubx, np.full(1 + S, np.inf)]),
                             lbg=self._lbg, ubg=self._ubg)
                st = solver.stats()
                iters += int(st.get("iter_count", 0))
                cand = self._assess(diag, np.asarray(sol["x"]).ravel()[:4])
                if cur["feasible"] and not cand["feasible"]:
                    # a round cut short by max_iter ends at an interior-point iterate that
                    # may cross a constraint it approaches (typically the overshoot by a
                    # few hundredths of a percent): back off towards the feasible point
                    for a in pr.backoff:
                        trial = self._assess(diag, cur["x"] + a * (cand["x"] - cur["x"]))
                        if trial["feasible"]:
                            cand = dict(trial, backoff=a)
                            break
                better = ((cand["feasible"] and (not cur["feasible"]
                                                 or cand["cost"] < cur["cost"] - 1e-4))
                          or (not cur["feasible"] and cand["violation"] < cur["violation"]))
                cur["rounds"].append({"status": st["return_status"], "box": rho,
                                      "backoff": cand.get("backoff", 1.0),
                                      "iterations": int(st.get("iter_count", 0)),
                                      "cost": cand["cost"], "feasible": cand["feasible"],
                                      "accepted": bool(better)})
                self.progress(
                    f"  start {j + 1}/{len(chosen)}, round {k + 1}: IPOPT {st['return_status']} "
                    f"after {st.get('iter_count', 0)} iterations in a x{rho:.2f} box "
                    f"({time.perf_counter() - t0:.1f} s): cost {cand['cost']:.4f} "
                    f"({'feasible' if cand['feasible'] else 'infeasible'}), "
                    + ("accepted" if better else f"kept {cur['cost']:.4f}"))
                if better:
                    rounds, start = cur["rounds"], cur["start"]
                    cur = dict(cand, start=start, source="ipopt", rounds=rounds,
                               status=st["return_status"])
                    rho = min(rho ** 1.5, pr.trust_region ** 2)
                else:
                    rho = math.sqrt(rho)
                    if rho < 1.01:
                        break
            runs.append(cur)
        return self._result(runs, iters, t0)

    def _result(self, runs: list, iters: int, t0: float) -> PztTuningResult:
        """The result of the starts' ``runs`` (:meth:`_judge` dicts with ``start``,
        ``rounds``, ``status``): the feasible one of least cost."""
        pr = self.problem
        ok = [r for r in runs if r["feasible"]]
        if not ok:
            bind = sorted({b for r in runs for b in r["binding"]})
            raise StagectlInputError(
                "no PID gains meet the constraints on the rolled-out loop; binding: "
                + ", ".join(bind) + " (relax --max-overshoot, the settling band or time, the "
                "PID-alone limit or the gain bounds)")
        best = min(ok, key=lambda r: r["cost"])
        status = best.get("status", "grid start kept (no IPOPT round improved it)")
        starts = [{k: v for k, v in r.items() if k != "x"} for r in runs]
        return PztTuningResult(PztGains(*(best["x"] * self._scale),
                                        pr.held_integral_error_limit(self.p)), best["cost"],
                               best["surrogate"], status, iters, starts,
                               time.perf_counter() - t0, best["binding"])

    def _assess(self, diag, x) -> dict:
        """Surrogate figures, cost, feasibility and binding constraints at scaled gains,
        on every tick (the figures of :meth:`_surrogate`, not the constraints of one
        round's ticks)."""
        return self._judge(x, self._surrogate(diag, x * self._scale))

    def _judge(self, x, s: dict) -> dict:
        """Cost, feasibility and binding constraints of the surrogate figures ``s`` at
        the scaled gains ``x``."""
        pr = self.problem
        lim = getattr(self, "_pid_limit", math.inf)
        # each constraint's largest value as the NLP poses it, and its bound
        checks = {"step overshoot": (s["step_overshoot_bound_pct"] if pr.overshoot_noise_z > 0
                                     else s["step_overshoot_pct"], 100.0 * pr.max_overshoot),
                  "step settling": ((s["step_late_error_pct"] / (100.0 * pr.settle_band)) ** 2,
                                    1.0),
                  "PID-only tracking error": (s["pid_only_max_error_pct"] ** 2,
                                              lim ** 2 if math.isfinite(lim) else np.inf)}
        excess = {n: max(v - u, 0.0) / max(abs(u), 1.0) if math.isfinite(u) else 0.0
                  for n, (v, u) in checks.items()}
        feasible = bool(max(excess.values()) <= 1e-4)
        active = sorted(n for n, (v, u) in checks.items()
                        if math.isfinite(u) and v >= u - 1e-3 * max(abs(u), 1.0))
        return {"x": np.asarray(x, dtype=float).copy(),
                "gains": [float(v) for v in x * self._scale],
                "cost": s["worst_max_error_pct"] + pr.rms_weight * s["mean_rms_error_pct"],
                "feasible": feasible, "violation": float(sum(excess.values())),
                "binding": active if feasible else sorted(n for n, v in excess.items()
                                                          if v > 1e-4),
                "surrogate": s}

    # ----------------------------------------------------------- exact-tick minimax

    def _numeric_setup(self):
        """The rolled-out runs as numbers for the minimax path (:meth:`_roll`): the
        sinusoid on every scenario, the step on its noise draws, the PID alone on the
        nominal sinusoid, each as ``(initial loop state, scenario numbers, padded inputs,
        ticks)``, and the tick and its sensitivity tick rolled out in blocks."""
        import casadi as ca

        from ....tuning.jit import compiled_external

        pr = self.problem
        runs, (ns, npl, nc), e_lim = self._run_setup()

        def tick(sens):
            # compiled once into the disk cache (else by CasADi's JIT in this process)
            args = (ns, npl, nc, self.dt, self.u_limits)
            kw = dict(integral_error_limit=e_lim, jit_derivatives=False, sensitivities=sens)
            fn, nx = _tick_function(*args, jit=False, **kw)
            lib = compiled_external(fn) if pr.jit else None
            if pr.jit and lib is None:
                fn = _tick_function(*args, jit=True, **kw)[0]
            return (fn if lib is None else lib), nx

        f, nx = tick(False)
        fs, _ = tick(True)
        B = _NUMERIC_BLOCK

        def block(tick, name, rows):
            # B ticks, returning the last state and the outputs ``rows`` of every tick
            # (only those _roll reads: each block's outputs are copied out of CasADi)
            acc = tick.mapaccum(name, B)
            z, u = ca.MX.sym("z", tick.sparsity_in(0)), ca.MX.sym("u", 3, B)
            zb, out = acc(z, u)
            return ca.Function(name, [z, u], [zb[:, -1], out[list(rows), :]])

        # position, voltage; with sensitivities also d position / d (kp, ki, kd, tf)
        self._blocks = (block(f, "pzt_block", (0, 1)),
                        block(fs, "pzt_block_sens", (0, 1, 3, 6, 9, 12)), B, nx)
        # each run's inputs padded to whole blocks, as CasADi matrices of one block each,
        # made once (a roll then passes them as they are instead of converting numpy
        # slices on every call)
        self._runs = []
        for m, inp in runs:
            n, nb = inp.shape[1], -(-inp.shape[1] // B)
            inp = _padded(inp, nb * B)
            self._runs.append((_initial_state(m, nx), _theta(m),
                               [ca.DM(inp[:, i * B:(i + 1) * B]) for i in range(nb)], n))

    def _roll(self, x, sensitivities: bool = False):
        """Every run's positions [m] at the scaled gains ``x`` (and, with
        ``sensitivities``, their Jacobian to ``x``, one row per tick) and the sinusoids'
        largest commanded voltage [V]."""
        blk, blk_s, B, nx = self._blocks
        f = blk_s if sensitivities else blk
        g = np.asarray(x, dtype=float) * self._scale
        ys, js, umax = [], [], -np.inf
        for j, (x0, th, inp, n) in enumerate(self._runs):
            z = np.concatenate([x0, g, th] + ([np.zeros(4 * nx)] if sensitivities else []))
            outs = []
            for u in inp:
                z, o = f(z, u)
                outs.append(o.full())
            o = np.hstack(outs)[:, :n]
            ys.append(o[0])
            if j < self._S:
                umax = max(umax, float(np.max(o[1])))
            if sensitivities:
                js.append(o[2:6].T * self._scale)        # d y / d x (x = gains / scale)
        return np.concatenate(ys), (np.vstack(js) if sensitivities else None), umax

    def _split(self, y):
        """Positions of :meth:`_roll` as the sinusoids' errors [% of range], the step
        draws' positions [m] and the PID alone's error [% of range]."""
        c = 100.0 / self._span
        e, steps, ep = self._parts(y)
        return [c * (v - self._rs) for v in e], steps, c * (ep - self._rs)

    def _overshoot_of(self, o):
        """The overshoot bound of draws' overshoots ``o`` [%] (:func:`overshoot_bound`)."""
        return float(overshoot_bound(list(o), self.problem.overshoot_noise_z))

    def _figures(self, y, umax=0.0) -> dict:
        """The surrogate figures (:class:`PztTuningResult`) of the positions ``y``, on
        every tick."""
        H = self.problem.step_height
        e, steps, ep = self._split(y)
        mx = [float(np.max(np.abs(v))) for v in e]
        rms = [math.sqrt(float(np.mean(v ** 2))) for v in e]
        o = np.array([100.0 * (float(np.max(v)) / H - 1.0) for v in steps])
        late = np.concatenate([v[self._late] for v in steps])
        return {"max_error_pct": mx, "rms_error_pct": rms, "worst_max_error_pct": max(mx),
                "mean_rms_error_pct": float(np.mean(rms)), "peak_voltage_V": float(umax),
                "step_overshoot_pct": float(o.max()),
                "step_overshoot_bound_pct": self._overshoot_of(o),
                "step_late_error_pct": 100.0 * float(np.max(np.abs(late - H))) / H,
                "pid_only_max_error_pct": float(np.max(np.abs(ep)))}

    def _merit(self, y, J=None, s=None):
        """The penalised cost of the positions ``y`` (:meth:`_penalised` with ``weight``
        :data:`_PENALTY`, on every tick).  With the Jacobian ``J``: also the pieces of its
        linearisation (:meth:`_lp_step`).  ``s``: the figures of ``y`` (:meth:`_figures`)
        when the caller has them."""
        H = self.problem.step_height
        s = self._figures(y) if s is None else s
        phi = self._penalised(s, _PENALTY)
        if J is None:
            return phi
        N, S = self._N, self._S
        c = 100.0 / self._span
        e, steps, ep = self._split(y)
        A, Js, Jp = self._parts(J)
        A = [c * a for a in A]
        drms = sum(v @ a / (N * r) for v, a, r in zip(e, A, s["rms_error_pct"])) / S
        late = self._late
        return phi, {"e": np.concatenate(e), "A": np.vstack(A),
                     "rms": s["mean_rms_error_pct"], "drms": drms,
                     "steps": [(100.0 * (v / H - 1.0), 100.0 * Jk / H)
                               for v, Jk in zip(steps, Js)],
                     "late": 100.0 * (np.concatenate([v[late] for v in steps]) - H) / H,
                     "Alate": 100.0 * np.vstack([Jk[late] for Jk in Js]) / H,
                     "ep": ep, "Ap": c * Jp}

    def _lp_step(self, m, lo, hi):
        """The step ``d`` of the linearised penalised cost (:meth:`_merit`) in the box
        ``lo <= d <= hi``, and its predicted cost.

        A linear program over ``[d, t, s_os, s_late, s_pid, m_1..m_K]``: ``t`` the worst
        max error, the ``s`` the constraints' excesses, ``m_k`` the overshoot of step draw
        ``k``.  Every max over ticks is posed by constraint generation: the ticks near
        the current worst first, then, until the step's linearisation puts none above its
        bound, those it does; ticks that cannot reach the least the block's worst can
        fall to in the box are never candidates.  The overshoot bound (mean + ``z`` sample
        standard deviations of the draws) is convex in the draws' overshoots, the
        standard deviation being a max of linear functions, ``max_u u.(o - mean(o)) /
        sqrt(K - 1)`` over unit ``u``: its cuts are generated the same way (Kelley's
        cutting planes), with ``o_k`` the draw's ``m_k`` where the cut's weight is >= 0
        and its peak tick's linearisation (an upper bound there) where it is < 0.
        """
        import scipy.optimize

        pr = self.problem
        K = len(m["steps"])
        nv = 8 + K
        r = np.maximum(np.abs(lo), np.abs(hi))
        lim = self._pid_limit
        # (values, Jacobian rows, bound or None (the column is the max itself), column, signs)
        blocks = [(m["e"], m["A"], None, 4, (1.0, -1.0)),
                  (m["late"], m["Alate"], 100.0 * pr.settle_band, 6, (1.0, -1.0))]
        if math.isfinite(lim):
            blocks.append((m["ep"], m["Ap"], lim, 7, (1.0, -1.0)))
        blocks += [(v, A, None, 8 + k, (1.0,)) for k, (v, A) in enumerate(m["steps"])]
        cand = []
        for v, A, bound, col, signs in blocks:
            reach = np.abs(A) @ r
            size = np.abs(v) if len(signs) == 2 else v
            worst = float(np.max(size))
            floor = float(np.max(size - reach))
            if bound is not None:
                floor = max(floor, bound)
            for sgn in signs:
                k = np.flatnonzero(sgn * v + reach >= floor)
                first = (sgn * v[k] >= worst - 0.02 * abs(worst) if bound is None
                         else sgn * v[k] >= 0.5 * bound)
                cand.append([v, A, bound, col, sgn, k, k[first]])
        cobj = np.zeros(nv)
        cobj[:4] = pr.rms_weight * m["drms"]
        cobj[4] = 1.0
        cobj[5:8] = _PENALTY
        z_os, lim_os = pr.overshoot_noise_z, 100.0 * pr.max_overshoot
        peak = [int(np.argmax(v)) for v, _ in m["steps"]]

        def cut_rows(o):
            if z_os == 0 or K == 1:                  # the largest draw: each o_k <= limit
                weights = list(np.eye(K))
            else:
                dev = o - o.mean()
                u = dev / max(float(np.linalg.norm(dev)), 1e-300)
                weights = [1.0 / K + z_os * u / math.sqrt(K - 1)]
            rows = []
            for wk in weights:
                G, b = np.zeros(nv), lim_os
                for k, (v, A) in enumerate(m["steps"]):
                    if wk[k] >= 0:
                        G[8 + k] = wk[k]
                    else:
                        G[:4] += wk[k] * A[peak[k]]
                        b -= wk[k] * v[peak[k]]
                G[5] = -1.0
                rows.append((G, b))
            return rows

        cuts = cut_rows(np.array([v[i] for (v, _), i in zip(m["steps"], peak)]))
        bounds = ([(lo[i], hi[i]) for i in range(4)] + [(None, None)] + [(0, None)] * 3
                  + [(None, None)] * K)
        # (a pass cap reached with rows still out: the step of the rows so far, a
        # relaxation whose predicted cost is low; the ratio test judges it on every tick)
        for _ in range(100):
            Gs, bs = [np.vstack([g for g, _ in cuts])], [np.array([b for _, b in cuts])]
            for v, A, bound, col, sgn, k, act in cand:
                G = np.zeros((act.size, nv))
                G[:, :4] = sgn * A[act]
                G[:, col] = -1.0
                Gs.append(G)
                bs.append((0.0 if bound is None else bound) - sgn * v[act])
            res = scipy.optimize.linprog(cobj, A_ub=np.vstack(Gs), b_ub=np.concatenate(bs),
                                         bounds=bounds, method="highs")
            if res.status != 0:
                raise _LinearProgramFailed(res.message)
            z = res.x
            more = False
            for q in cand:
                v, A, bound, col, sgn, k, act = q
                val = sgn * (v[k] + A[k] @ z[:4]) - z[col] - (0.0 if bound is None else bound)
                out = (val > 1e-9) & ~np.isin(k, act)
                if out.any():                       # the most violated rows join
                    q[6] = np.union1d(act, k[out][np.argsort(-val[out])[:2000]])
                    more = True
            o_lin = np.array([float(np.max(v + A @ z[:4])) for v, A in m["steps"]])
            if self._overshoot_of(o_lin) - z[5] > lim_os + 1e-6:
                cuts += cut_rows(o_lin)
                more = True
            if not more:
                break
        return z[:4], float(res.fun + pr.rms_weight * m["rms"])

    def _minimax(self, x0, lb, ub, t0, label=""):
        """Trust-region sequential linear programming on the penalised cost
        (:meth:`_merit`) from the scaled gains ``x0`` inside ``lb..ub``.

        Each step is :meth:`_lp_step` in a box of relative half-width ``delta`` (first
        ``trust_region - 1``); a step is taken when the cost falls by more than a tenth
        of the predicted fall, and ``delta`` is doubled after a good step to its edge,
        halved after a poor one.  A rejected step is corrected once (second-order
        correction [3]_): the linearisation shifted by the curvature the trial showed,
        solved again in the same box.  Ends when the predicted fall is below 0.01 % of
        the cost, ``delta`` below 0.1 % or after ``minimax_iter`` steps.

        Returns
        -------
        (x, phi, steps, status, best)
            The last point, its penalised cost, the steps taken, how it ended, and the
            :meth:`_judge` figures of the feasible point of least cost it passed (the
            start's figures if none was feasible).
        """
        pr = self.problem
        x = np.asarray(x0, dtype=float).copy()
        y, J, umax = self._roll(x, sensitivities=True)
        fig = self._figures(y, umax)
        phi, m = self._merit(y, J, fig)
        best = self._judge(x, fig)
        delta = pr.trust_region - 1.0
        it, status = 0, f"{pr.minimax_iter} steps"
        for it in range(1, int(pr.minimax_iter) + 1):
            lo = np.maximum(lb - x, -delta * x)
            hi = np.minimum(ub - x, delta * x)
            try:
                d, pred = self._lp_step(m, lo, hi)
            except _LinearProgramFailed as exc:
                status = f"stopped: a step's linear program failed ({exc})"
                break
            red = phi - pred
            if red <= 1e-4 * max(phi, 1.0):
                status = "converged (predicted decrease below 0.01 %)"
                break
            yt = self._roll(x + d)[0]
            phit = self._merit(yt)
            if phi - phit <= 0.1 * red:
                # second-order correction: the positions' linearisation shifted by what
                # the trial showed beyond it, the step solved again in the same box
                _, mc = self._merit(yt - J @ d, J)
                try:
                    d2, _ = self._lp_step(mc, lo, hi)
                except _LinearProgramFailed:
                    d2 = None
                if d2 is not None:
                    y2 = self._roll(x + d2)[0]
                    phi2 = self._merit(y2)
                    if phi - phi2 > 0.1 * red:
                        d, phit = d2, phi2
            rho = (phi - phit) / red
            step = float(np.max(np.abs(d) / x))
            if rho > 0.1:
                x = x + d
                y, J, umax = self._roll(x, sensitivities=True)
                fig = self._figures(y, umax)
                phi, m = self._merit(y, J, fig)
                r = self._judge(x, fig)
                if r["feasible"] and (not best["feasible"] or r["cost"] <= best["cost"]):
                    best = r
                if rho > 0.75 and step > 0.9 * delta:
                    delta = min(2.0 * delta, 0.5)
            if rho < 0.25:
                delta = 0.5 * min(delta, step)
            if it % 5 == 0:
                self.progress(f"  {label}step {it}: cost {phi:.4f}, box +-{100 * delta:.2g} % "
                              f"({time.perf_counter() - t0:.1f} s)")
            if delta < _MIN_BOX:
                status = f"converged (trust region below {100 * _MIN_BOX:g} %)"
                break
        return x, phi, it, status, best

    def _tune_minimax(self, start: PztGains | None, t0: float) -> PztTuningResult:
        """:meth:`tune` with ``solver="minimax"``: :meth:`_minimax` from each of the
        problem's ``minimax_starts``; the feasible result of least cost is kept."""
        pr = self.problem
        self._numeric_setup()
        S = self._S
        g_start = (start or PztGains.from_params(self.p)).as_array()
        self._set_pid_limit(
            lambda: self._figures(self._roll(g_start / self._scale)[0])["pid_only_max_error_pct"])
        lb, ub, x0s = self._scaled_starts(g_start, pr.minimax_starts)
        self.progress(f"  set up in {time.perf_counter() - t0:.1f} s ({S} scenarios); "
                      f"exact-tick minimax from {len(pr.minimax_starts)} start(s)")
        runs, steps = [], 0
        for j, x0 in enumerate(x0s):
            x, phi, it, status, best = self._minimax(
                x0, lb, ub, t0, label=f"start {j + 1}/{len(pr.minimax_starts)}, ")
            steps += it
            y, _, umax = self._roll(x)
            r = self._judge(x, self._figures(y, umax))
            if not r["feasible"] and best["feasible"]:
                # the last point is over a limit (the penalty allows it): the feasible
                # point of least cost the solver passed is kept instead
                r = dict(best)
                status += "; the last point infeasible, kept the best feasible one"
            r.update(start=[float(v) for v in x0 * self._scale], source="minimax",
                     status=status, steps=it, rounds=[])
            self.progress(f"  start {j + 1}/{len(pr.minimax_starts)}: cost {r['cost']:.4f} "
                          f"({'feasible' if r['feasible'] else 'infeasible'}) after {it} steps, "
                          f"{status} ({time.perf_counter() - t0:.1f} s)")
            runs.append(r)
        return self._result(runs, steps, t0)
