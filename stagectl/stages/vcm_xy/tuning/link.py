r"""Robust tuning of the Y link-force loop (``position_loop = "link"``,
:meth:`stagectl.stages.vcm_xy.gains.CascadeGains.link_design`) with CasADi/IPOPT.

The loop the kernel runs (``_link_law`` of :mod:`stagectl.stages.vcm_xy._kernel`) is
rolled out symbolically over a set of plant scenarios, every outer period as the
kernel computes it: the coil position integrated from the measured coil velocity
(trapezoidal, at the current rate), the link force ``Keq (x_c - x_t) + C2 (v_c -
\hat v_t)``, the table observer (rigid ``M2`` driven by the mean measured link force,
its stationary Kalman gain from the two noise intensities by the doubling Riccati
solution of :func:`~stagectl.stages.vcm_xy.tuning.cascade.observer_gain_function`, so
with exact derivatives), the table loop's link-force demand with its feed-forward, the
deflection filter, the coil-and-fin velocity pulled to the measured coil velocity below
the crossover and the coil loop; the current-loop ticks, the drive's smooth clip and
the tanh friction are the cascade tuner's own
(:func:`~stagectl.stages.vcm_xy.tuning.cascade.rollout._current_ticks`).  The loop's gains are
those of :func:`~stagectl.stages.vcm_xy.cascade_observer.link_loop_gains`, evaluated on
the symbolic decision variables.

What the rollout leaves out: the set-valued at-rest logic (``_link_stiction``: the
held estimate, the break-away level and its learning) is not differentiable; the
rollout runs the observer's estimate throughout (``stiction = "none"``) against the
tanh friction, as the cascade tuner treats stiction, and the full simulator with the
logic on judges every candidate (the ``select`` score) and verifies the result.

The encoder's rounding is what limits this loop under a 24 V supply: its counts reach
the stiff coil loop through the measured link deflection and the table loop, and the
drive chatters at its rails (in the simulator 18 V RMS during a 60 ms move against 9 V
without the rounding).  A rollout without it does not see that, so the position the
rollout's controller reads carries, while the reference moves, a seeded uniform error
of one count's width (``noise_counts``, the rounding error's statistics, each scenario
its own draw from a :class:`numpy.random.Generator`; a resting encoder reads one value):
the chatter and the clip it drives into are in the cost, smooth in the gains for the
fixed draw.

What that leaves: at rest on a plant whose friction is off the model's, the rollout's
table creeps on the steep tanh (the observer integrating the holding force) where the
simulator's break-away logic moves it, so the surrogate's settling time of the
friction-2x corners is not the simulator's (measured with a 2e-5 m/s tanh: they do not
settle within 80 ms in the rollout, at 44-80 ms in the simulator); the simulator's score
decides.  A tanh that steep also makes this rollout chaotic (exact gradients 1e6-1e11
times the central differences): pose ``friction_eps`` of about 2e-4 m/s
(``stagectl tune`` does).

The same gap sets the slow plants' settling: a plant with more friction and a heavier
table than the model lags the loop into the target, sticks short of the band and waits
for the break-away pushes (the simulator's slowest plants; the rollout's table creeps on
instead).  A stiffer table loop closes that lag, up to where some perturbed plant loses
its stability, and a better damped coil loop moves that limit; the rollout does not
locate the trade, so the simulator does, on a coarse grid: from the best candidate,
``stiffness_steps`` scale the table loop's frequency by ``s`` and divide its damping
ratio by ``s`` (the stiffness ``M_2 \omega^2`` times ``s^2`` at the same damping
coefficient ``2 \zeta M_2 \omega``), with each of ``coil_damping_steps`` on the coil
loop's damping ratio, each point scored by ``select``; the lowest score is kept.

Decision vector (:data:`LINK_TUNED_FIELDS`, log-scaled by the start, bounded): the table
loop's frequency and damping, the coil loop's frequency and damping, the table
observer's two noise intensities and the deflection filter's time constant.  The step
profile is a parameter of the NLP, one start each: S-curves of ``move_times`` (the link
rings after a bang-bang move: the coil would have to set the deflection ``M_2 a/Keq``
at once when the acceleration steps) or, without them, the minimum-time moves under
``profile_fractions`` of the supply; the best IPOPT point is also scored with the other
profiles.  Objective and
constraints are the cascade tuner's (:class:`~stagectl.stages.vcm_xy.tuning.cascade.CascadeProblem`):
the smoothed last exit from the band (nominal, mean and smooth maximum over the
scenarios) under the nominal overshoot limit.  The drive (and the current PI's output)
clip at the supply and the current reference at ``I_max`` in the rollout as in the
simulator, so no command limit is posed; nor an ``Ms`` limit (the linearised link loop
is not posed).

References
----------
.. [1] J. A. E. Andersson et al., "CasADi: a software framework for nonlinear
   optimization and optimal control", Math. Prog. Comp. 11, 2019.
.. [2] A. Waechter, L. T. Biegler, "On the implementation of an interior-point filter
   line-search algorithm for large-scale nonlinear programming", Math. Prog. 106, 2006.
"""

from __future__ import annotations

import dataclasses
import math
import time
import types
from typing import Callable

import casadi as ca
import numpy as np

from ....errors import StagectlInputError
from ..plants import vcm_axis_matrices
from .cascade import (CascadeProblem, CascadeTuner, CascadeTuningResult, InfeasibleTuningError,
                      ObserverModel, observer_gain_function)
from .cascade.ipopt import _Progress
from .cascade.rollout import _current_ticks
from .cascade.surrogates import _last_exit_time, _smooth_clip, _smooth_max
from .cascade.tuner import ranked_starts

__all__ = ["LINK_TUNED_FIELDS", "LinkTuner", "link_start", "table_observer_model"]

#: the link loop's fields the tuner moves: table loop frequency and damping, coil loop
#: frequency and damping, the table observer's noise intensities and the time constant
#: of the deflection filter (from one outer period when the start has none)
LINK_TUNED_FIELDS = ("state_bandwidth", "link_table_damping", "link_coil_bandwidth",
                     "link_coil_damping", "force_psd", "disturbance_psd", "link_force_filter")
_PSD = ("force_psd", "disturbance_psd")


def table_observer_model(p, gains) -> ObserverModel:
    """The table observer of the link loop (rigid ``M2``, states ``[x_t, v_t, d_t]``,
    encoder measured) as the rollout's :class:`ObserverModel`: its process covariance
    per unit of each noise intensity, for :func:`observer_gain_function`.

    Parameters
    ----------
    p : VcmStageParams
        The model the controller is designed on.
    gains : CascadeGains
        Link-loop gains (``observer_form = "table"``).
    """
    from ..cascade_observer import AxisObserver

    if gains.position_loop != "link":
        raise StagectlInputError("the link tuner needs position_loop 'link' gains")
    ob = AxisObserver.design(p, "y", gains)
    q1 = AxisObserver.design(p, "y", dataclasses.replace(gains, force_psd=1.0,
                                                         disturbance_psd=0.0)).obs.Q
    q2 = AxisObserver.design(p, "y", dataclasses.replace(gains, force_psd=0.0,
                                                         disturbance_psd=1.0)).obs.Q
    o = ob.obs
    return ObserverModel(F=o.F, G=o.G[:, 0], Gt=o.G[:, 0], H=o.H[0], R=float(o.R[0, 0]),
                         Q1=q1, Q2=q2, KF=ob.KF, g=ob.g, coil_share=ob.coil_share,
                         use_velocity=False, friction_gain=1.0)


def _grid_point(xs, idx, s, c, lbx, ubx, names):
    """A point of the link tuner's simulator grid and its label.

    From the log-scaled decision vector ``xs``, the table loop's frequency times ``s``
    and its damping ratio over ``s`` (the same damping coefficient), the coil loop's
    damping ratio times ``c`` (``idx``: the three entries), clipped to the bounds
    ``lbx``, ``ubx``; the label says when the clip moved the point off that line, and
    which of ``names`` it clipped.
    """
    jw, jz, jc = idx
    xl = np.array(xs, dtype=float)
    xl[jw] += math.log(s)
    xl[jz] -= math.log(s)
    xl[jc] += math.log(c)
    xc = np.clip(xl, lbx, ubx)
    tag = f"table loop frequency x{s:g}, damping ratio /{s:g}, coil loop damping x{c:g}"
    if not np.array_equal(xc, xl):
        tag += ", clipped to the bounds of " + ", ".join(names[j] for j in np.flatnonzero(xc != xl))
    return xc, tag


def link_start(start, tuned=LINK_TUNED_FIELDS):
    """The link loop's gains as its tuners start from them: a deflection filter that is
    tuned (log-scaled) and off starts at one outer period.

    Parameters
    ----------
    start : CascadeGains
        Gains of the link loop.
    tuned : tuple of str
        The fields that move (among :data:`LINK_TUNED_FIELDS`).
    """
    if "link_force_filter" in tuned and start.link_force_filter == 0:
        return dataclasses.replace(start, link_force_filter=1.0 / start.position_rate)
    return start


class LinkTuner(CascadeTuner):
    """Tune the Y link-force loop over a scenario set (see the module docstring).

    Parameters
    ----------
    problem : CascadeProblem
        Objective (``settle``) and constraints; ``move_times`` (or
        ``profile_fractions``) are the starts' step profiles, ``gain_starts``
        multipliers of :data:`LINK_TUNED_FIELDS`.
    progress : callable, optional
        Called with one line of text per start and per block of IPOPT iterations.
    progress_every : int
        IPOPT iterations per progress line.
    select : callable, optional
        ``select(gains) -> float``: the simulator's score of a candidate (lowest kept).
    tuned : tuple of str
        Which of :data:`LINK_TUNED_FIELDS` move.
    noise_counts : float
        Width of the uniform reading error of the rollout's encoder, in counts (0: the
        exact position) [1].
    noise_seed : int
        Seed of its draws.
    stiffness_steps : tuple of float
        Factors ``s`` on the table loop's frequency (its damping ratio over ``s``: the
        same damping coefficient) tried with ``select`` from the best candidate (needs
        ``select`` and the three fields tuned; empty: none) [1].
    coil_damping_steps : tuple of float
        Factors on the coil loop's damping ratio, each with every stiffness step (and
        with none) [1].
    """

    def __init__(self, problem: CascadeProblem, *, progress: Callable[[str], None] | None = None,
                 progress_every: int = 10, select: Callable | None = None,
                 tuned: tuple = LINK_TUNED_FIELDS, noise_counts: float = 1.0,
                 noise_seed: int = 2014, stiffness_steps: tuple = (),
                 coil_damping_steps: tuple = (1.0,)):
        super().__init__(problem, progress=progress, progress_every=progress_every, select=select,
                         noise_counts=noise_counts, noise_seed=noise_seed)
        bad = [k for k in tuned if k not in LINK_TUNED_FIELDS]
        if bad or not tuned:
            raise StagectlInputError(f"link tuner: tuned fields {tuned} must be among "
                                     f"{', '.join(LINK_TUNED_FIELDS)}")
        self.tuned = tuple(tuned)
        for name, steps in (("stiffness", stiffness_steps), ("coil damping", coil_damping_steps)):
            if any(not (v > 0 and math.isfinite(v)) for v in steps):
                raise StagectlInputError(f"link tuner: {name} steps {steps} must be positive "
                                         "factors")
        self.stiffness_steps = tuple(stiffness_steps)
        self.coil_damping_steps = tuple(coil_damping_steps) or (1.0,)

    @property
    def decision_fields(self) -> tuple:
        """The decision vector's fields: those of :data:`LINK_TUNED_FIELDS` tuned, in
        that order."""
        return tuple(k for k in LINK_TUNED_FIELDS if k in self.tuned)

    def _link_reference(self, p, gains, N):
        """The kernel's nine reference columns at the outer ticks."""
        from ..cascade import CascadeController, CoilProfile, step_reference

        pr = self.problem
        traj = step_reference(0.0, pr.height, axis="y", duration=pr.horizon + 0.05,
                              gains=gains, params=p)
        profile = CoilProfile.from_params(p, "y", gains.friction_linear_zone)
        ctrl = CascadeController(gains, traj, coil_profile=profile)
        return ctrl.reference(np.arange(N) / gains.position_rate)

    def _link_step_function(self, p0, base, n):
        """One outer period of the link loop designed on the model ``p0``; inputs
        ``(z, ref, th, pp, K)``: state, the nine reference columns, the
        :data:`LINK_TUNED_FIELDS` values, the scenario vector (:meth:`_scenario_vector`),
        the observer gain and the encoder's reading error this tick [m]; outputs
        ``(z, [pos, iref, u...])`` with the true position."""
        from ..cascade_observer import link_loop_gains

        pr = self.problem
        ndiv = int(round(base.current_rate / base.position_rate))
        Tp, dt = 1.0 / base.position_rate, 1.0 / base.current_rate
        # plant, x_c, v_c prev, I_cur, x_hat (3), F_L, v_cf, I_coil, I_table, q filter,
        # F_coil prev, F_table prev, current sum
        nz = n + 14
        z = ca.SX.sym("z", nz)
        th = ca.SX.sym("th", len(LINK_TUNED_FIELDS))
        Ko = ca.SX.sym("K", 3)
        ref = ca.SX.sym("ref", 9)
        pp = ca.SX.sym("pp", n * n + 3 * n + 5 * n + 4)
        wq = ca.SX.sym("wq")
        Ad = ca.reshape(pp[:n * n], n, n)
        Bd = ca.reshape(pp[n * n:n * n + 3 * n], n, 3)
        C = ca.reshape(pp[n * n + 3 * n:n * n + 8 * n], 5, n)
        fr = tuple(pp[n * n + 8 * n + i] for i in range(4))
        # the loop gains of link_loop_gains on the model, the tuned fields symbolic
        sym = dict(dataclasses.asdict(base))
        sym.update({k: th[i] for i, k in enumerate(LINK_TUNED_FIELDS)})
        lk = link_loop_gains(p0, types.SimpleNamespace(**sym))
        K, Cd, KI, M2, Mc, Keq, C2, Kc, Cc, mu, wx, KIc = lk[:12]
        tq = lk[21]
        KFm = float(p0.KF)
        g = base.Ki * KFm
        x = z[:n]
        xc, vcprev, Icur = z[n], z[n + 1], z[n + 2]
        xh = z[n + 3:n + 6]
        flprev, vcf, lkic, lki, lkq, fcprev, ftprev, isum = (z[n + 6 + i] for i in range(8))
        y = ca.mtimes(C, x)
        pos_true, vc = y[0], y[3]
        pos = pos_true + wq                        # the encoder's reading
        xc = xc + 0.5 * dt * (vc + vcprev)
        xr, ar, vlead, vr, fc_r, ft_r = ref[0], ref[2], ref[3], ref[6], ref[7], ref[8]
        lkim = isum / ndiv
        vcl = vcf if wx else vc
        flnow = Keq * (xc - pos) + C2 * (vcl - xh[1])
        # the table observer: the mean measured link force less the nominal table friction
        fk = 0.5 * (flprev + flnow) - ftprev
        xn = ca.mtimes(ca.DM(self._om.F), xh) + ca.DM(self._om.G) * fk
        xh = xn + Ko * (pos - ca.dot(ca.DM(self._om.H), xn))
        dhat, vhat = xh[2], xh[1]
        e = xr - pos
        f_req = M2 * ar + ft_r + mu * vr - dhat + K * e + Cd * (vr - vhat) + KI * lki
        lkq = (tq * lkq + Tp * f_req / Keq) / (tq + Tp)
        q = xc - pos
        if wx:
            vcf = vcf + Tp * (KFm * lkim - flnow - fcprev) / Mc
            vcf = vcf + min(wx * Tp, 1.0) * (vc - vcf)
        else:
            vcf = vc
        fm = Mc * ar + flnow + fc_r + Kc * (lkq - q) + Cc * (vr - vcf) + KIc * lkic
        lkic = lkic + Tp * (lkq - q)
        lki = lki + Tp * e
        iref = base.Ki * fm / g
        # the kernel clips the current reference at I_max (smoothly here)
        ic = _smooth_clip(iref, base.I_max, 200.0 / base.I_max)
        x, Icur, isum_n, upre, ys = _current_ticks(pr, base, ndiv, x, ic, vlead, Icur,
                                                   Ad, Bd, C, fr, pi_clamp=True)
        for j in range(1, ndiv):
            xc = xc + 0.5 * dt * (ys[j][3] + ys[j - 1][3])
        zn = ca.vertcat(x, xc, ys[-1][3], Icur, xh, flnow, vcf, lkic, lki, lkq, fc_r, ft_r,
                        isum_n)
        out = ca.vertcat(pos_true, iref, *upre)
        return ca.Function("link_outer", [z, ref, th, pp, Ko, wq], [zn, out]), nz

    def tune(self, scenarios, axis: str, start) -> CascadeTuningResult:
        """Solve from ``start`` (link-loop gains) over ``scenarios`` (nominal first).

        Parameters
        ----------
        scenarios : sequence of VcmStageParams
            Plants; the first is the nominal one (the controller's model).
        axis : {"y"}
            Only Y has the link loop.
        start : CascadeGains
            Starting link-loop gains (also the scale of the decision vector).
        """
        return super().tune(scenarios, axis, start)

    def _tune(self, scenarios, axis: str, start) -> CascadeTuningResult:
        """:meth:`tune`'s solve."""
        if axis != "y" or start.position_loop != "link":
            raise StagectlInputError("the link tuner tunes the Y axis's link-force loop "
                                     "(position_loop 'link')")
        pr = self.problem
        if pr.objective != "settle":
            raise StagectlInputError("the link tuner poses the settle objective only")
        t0 = time.perf_counter()
        evals0 = self.simulator_evals
        plants = list(scenarios)
        S = len(plants)
        p0 = plants[0]
        base = link_start(dataclasses.replace(start, U_supply=pr.u_max * p0.Ks), self.tuned)
        Tp = 1.0 / base.position_rate
        N = int(round(pr.horizon / Tp))
        n = vcm_axis_matrices(p0, "y", drive=True)[0].shape[0]
        self._om = table_observer_model(p0, dataclasses.replace(base, stiction="none"))
        f, nz = self._link_step_function(p0, base, n)
        roll = f.mapaccum("roll", N)
        calls = []                              # each rollout's inputs and output
        dt = 1.0 / base.current_rate
        PP = np.column_stack([self._scenario_vector(q, "y", dt) for q in plants])
        free = list(self.decision_fields)
        scale = np.array([getattr(base, k) or 1.0 for k in LINK_TUNED_FIELDS])
        nf = len(free)
        yv, Dp = ca.MX.sym("y", nf), ca.MX.sym("D", nf)
        s = yv * Dp
        ths = [float(v) for v in scale]
        for j, k in enumerate(free):
            i = LINK_TUNED_FIELDS.index(k)
            ths[i] = ca.exp(s[j]) * scale[i]
        th = ca.vertcat(*ths)
        Kobs = observer_gain_function(self._om)(th[LINK_TUNED_FIELDS.index("force_psd")],
                                                th[LINK_TUNED_FIELDS.index("disturbance_psd")])
        REF, WB = ca.MX.sym("ref", 9, N), ca.MX.sym("wband")
        # the scenarios' plants and reading errors: parameters (the compiled NLP's source,
        # its cache key, holds no scenario's numbers)
        PPs, Ws, pfix = self._scenario_parameters(PP, p0, N)
        z0 = ca.DM.zeros(nz)
        g, lbg, ubg, names, costs = [], [], [], [], []
        moving = ca.fabs(REF[6, :]) > 0            # the profile moves
        for j in range(S):
            args = (z0, REF, ca.repmat(th, 1, N), ca.repmat(PPs[:, j], 1, N),
                    ca.repmat(Kobs, 1, N), Ws[j, :] * moving)
            out = roll(*args)[1]
            calls.append((args, out))
            pos = out[0, :]
            costs.append(_last_exit_time(pos - pr.height, pr.band * pr.band_margin, WB, Tp,
                                         pr.log_weight))
            if j == 0:
                g.append(_smooth_max((pos - pr.height) / pr.height / max(pr.max_overshoot, 1e-4)))
                names.append("overshoot")
        lbg, ubg = np.full(len(g), -np.inf), np.ones(len(g))
        wn = pr.nominal_weight if S > 1 else 1.0
        cv = ca.vertcat(*costs).T
        J = (wn * costs[0] + (1 - wn) * 0.5 * (ca.sum2(cv) / S
                                              + _smooth_max(cv, pr.tail_sharpness))) / 0.01
        nlp = {"x": yv, "p": ca.vertcat(ca.vec(REF), Dp, WB, ca.vec(PPs), ca.vec(Ws)),
               "f": J, "g": ca.vertcat(*g)}
        bounds = [pr.psd_bounds if k in _PSD else pr.gain_bounds for k in free]
        lbx = np.log([b[0] for b in bounds])
        ubx = np.log([b[1] for b in bounds])
        cb = _Progress(self.progress, self.progress_every, nf, len(g))
        solver, fg, _ = self._solver("link_tune", nlp, {
            "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
            "ipopt.max_iter": pr.max_iter, "ipopt.hessian_approximation": "limited-memory",
            "ipopt.tol": 1e-6, "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5,
            "iteration_callback": cb, "ipopt.mu_strategy": pr.mu_strategy,
            "ipopt.mu_init": pr.mu_init}, (), lambda: self._jit_rollouts(f, N, calls, nlp, ()))
        self.progress(f"  link NLP: {nf} variables ({', '.join(free)}), {len(g)} constraints, "
                      f"{S} scenarios, {N} outer samples (built in {time.perf_counter() - t0:.1f} s)")

        def gains_of(xs, prof):
            vals = {k: float(np.exp(xs[j]) * scale[LINK_TUNED_FIELDS.index(k)])
                    for j, k in enumerate(free)}
            return dataclasses.replace(base, **vals, **prof)

        widths = np.array(pr.band_widths, dtype=float)
        combos = []
        profs = ([{"move_time": T, "profile_voltage": 0.0} for T in pr.move_times]
                 or [{"profile_voltage": fr_ * pr.u_max * p0.Ks, "move_time": 0.0}
                     for fr_ in pr.profile_fractions])
        for prof in profs:
            pval = np.asarray(self._link_reference(p0, dataclasses.replace(base, **prof), N).T
                              ).ravel(order="F")
            for gs in pr.gain_starts:
                gmul = dict(gs)
                x0 = np.array([math.log(gmul.get(k, 1.0)) for k in free])
                tag = (f"profile {prof['profile_voltage']:.1f} V" if prof["profile_voltage"]
                       else f"S-curve {prof['move_time'] * 1e3:.1f} ms") + "".join(
                    f", {k} x{v:g}" for k, v in gmul.items())
                J0, g0 = (np.asarray(v).ravel() for v in fg(x0, np.concatenate(
                    [pval, np.ones(nf), widths[:1], pfix])))
                viol = np.maximum(g0 - ubg, 0)
                score = self.select(gains_of(x0, prof)) if self.select else None
                self.progress(f"  start ({tag}): surrogate cost {float(J0[0]):.4g}, violations "
                              + (", ".join(f"{nm} {v:.3g}" for nm, v in zip(names, viol) if v > 0)
                                 or "none")
                              + (f", simulator cost {score * 1e3:.2f} ms" if score is not None
                                 else ""))
                combos.append({"tag": tag, "prof": prof, "pval": pval, "x0": x0,
                               "J0": float(J0[0]), "score": score})
        order = ranked_starts(combos, pr.start_ranking)
        k_ipopt = len(order) if pr.ipopt_starts is None else pr.ipopt_starts
        cands = [(c["score"], c["x0"], "start point (IPOPT not kept)", c["prof"])
                 for c in order if c["score"] is not None]
        starts = [{"profile": c["tag"] + " (start point)", "simulator_cost": c["score"]}
                  for c in order if c["score"] is not None]
        iters = 0
        for c in order[:k_ipopt]:
            xk, radius, score_k, prof = c["x0"], pr.trust_radius, c["score"], c["prof"]
            D = np.ones(nf)
            for wb in widths:
                stag = c["tag"] + f", band edge {wb:g}"
                cb.tag = stag
                pk = np.concatenate([c["pval"], D, [wb], pfix])
                cb.reset(lbg, ubg, D)
                sol = solver(x0=xk, p=pk, lbx=np.maximum(lbx, xk - radius),
                             ubx=np.minimum(ubx, xk + radius), lbg=lbg, ubg=ubg)
                st = solver.stats()
                iters += int(st.get("iter_count", 0))
                xs, fs = np.asarray(sol["x"]).ravel(), float(sol["f"])
                if cb.best is not None and cb.best[0] < fs:
                    fs, xs = cb.best
                gx = np.asarray(fg(xs, pk)[1]).ravel()
                viol = float(np.max(np.maximum(gx - ubg, 0)))
                entry = {"profile": stag, "status": st["return_status"], "cost": fs,
                         "max_violation": viol, "iterations": int(st.get("iter_count", 0))}
                starts.append(entry)
                if viol > 1e-4:
                    entry["binding"] = [nm for nm, v in zip(names, gx - ubg) if v > 1e-6]
                    self.progress(f"  start ({stag}): {st['return_status']}, infeasible "
                                  f"({', '.join(entry['binding'])})")
                    radius *= 0.5
                    continue
                sc_ = self.select(gains_of(xs, prof)) if self.select else fs
                entry["simulator_cost"] = sc_
                self.progress(f"  IPOPT ({stag}): {st['return_status']}, surrogate cost "
                              f"{fs:.4g}, {entry['iterations']} iterations"
                              + (f", simulator cost {sc_ * 1e3:.2f} ms" if self.select else ""))
                cands.append((sc_, xs, st["return_status"], prof))
                if score_k is None or sc_ < score_k:
                    xk, score_k = xs, sc_
                else:
                    radius *= 0.5
        if self.select is not None and len(profs) > 1:
            # the best IPOPT point with every other step profile (the loop's gains do not
            # depend on the profile; the simulator scores each pairing)
            ip = [c for c in cands if c[2] != "start point (IPOPT not kept)"]
            if ip:
                sc_, xs, status, prof = min(ip, key=lambda c: c[0])
                for other in profs:
                    if other == prof:
                        continue
                    so = self.select(gains_of(xs, other))
                    tag = (f"profile {other['profile_voltage']:.1f} V" if other["profile_voltage"]
                           else f"S-curve {other['move_time'] * 1e3:.1f} ms")
                    self.progress(f"  best IPOPT point with the {tag}: simulator cost {so * 1e3:.2f} ms")
                    starts.append({"profile": tag + " (best IPOPT point)", "simulator_cost": so})
                    cands.append((so, xs, status, other))
        line = ("state_bandwidth", "link_table_damping", "link_coil_damping")
        grid = bool(self.stiffness_steps and cands)
        if grid and (self.select is None or not all(k in free for k in line)):
            grid = False
            self.progress("  simulator grid not run: it needs the selection plants and "
                          f"{', '.join(line)} among the tuned parameters")
        if grid:
            # the simulator's grid: the table loop's stiffness at the same damping
            # coefficient, by the coil loop's damping (the rollout has no stick short of
            # the target; module docstring)
            sc_, xs, status, prof = min(cands, key=lambda c: c[0])
            jw, jz, jc = (free.index(k) for k in line)
            for c_ in self.coil_damping_steps:
                for s_ in (1.0,) + self.stiffness_steps:
                    if s_ == 1.0 and c_ == 1.0:
                        continue
                    xl, tag = _grid_point(xs, (jw, jz, jc), s_, c_, lbx, ubx, free)
                    so = self.select(gains_of(xl, prof))
                    self.progress(f"  {tag}: simulator cost {so * 1e3:.2f} ms")
                    starts.append({"profile": f"best candidate, {tag}", "simulator_cost": so})
                    cands.append((so, xl, f"{status}; kept a simulator grid point ({tag})",
                                  prof))
        if not cands:
            binding = [b for e in starts for b in e.get("binding", [])]
            raise InfeasibleTuningError(
                "no link-loop gains meet the constraints on the scenario set; binding: "
                + (", ".join(dict.fromkeys(binding)) or "unknown"), {"starts": starts})
        score, xs, status, prof = min(cands, key=lambda c: c[0])
        gains = dataclasses.replace(gains_of(xs, prof),
                                    label=f"tuned link loop (CasADi/IPOPT, settle, {S} scenarios)")
        # the candidates are ranked by the simulator (with `select`)
        sur = self._kept_surrogate(fg, combos, prof, xs, widths, pfix)
        return CascadeTuningResult(gains, sur, status, iters, time.perf_counter() - t0,
                                   math.nan, {}, starts, self.simulator_evals - evals0,
                                   score if self.select is not None else None)
