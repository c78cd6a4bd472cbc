"""IPOPT support shared by the VCM tuners: CasADi's JIT compile of a rollout step and an
iteration callback that reports progress and keeps the best feasible iterate."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np


def _compiled(f: ca.Function, emit) -> ca.Function:
    """``f`` compiled to C by CasADi's JIT (rollouts about 30x, with their gradient
    about 2x faster); ``f`` itself when no C compiler runs."""
    from .....tuning.jit import casadi_jit_options

    ins = f.sx_in()
    try:
        # the step itself compiled; its derivatives (which CasADi derives per number of
        # directions, each a compile of its own) stay interpreted: a compile of each
        # costs more than it saves over one tuning run
        # (the source and objects in the system's temporary directory, removed after)
        fj = ca.Function(f.name() + "_c", ins, f.call(ins),
                         casadi_jit_options("stagectl_cascade_jit"))
        fj(*[np.zeros(i.shape) for i in ins])
        return fj
    except RuntimeError as exc:           # no compiler: the same function, interpreted
        emit(f"  (no C compiler for CasADi's JIT, the rollout runs interpreted: "
             f"{str(exc).splitlines()[0][:80]})")
        return f


class _Progress(ca.Callback):
    """IPOPT iteration callback: one line every ``every`` iterations."""

    def __init__(self, emit, every, nx, ng, tag=""):
        ca.Callback.__init__(self)
        self.emit, self.every, self.nx, self.ng, self.tag = emit, every, nx, ng, tag
        self.k = 0
        self.construct("progress", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n in ("f",):
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def reset(self, lbg, ubg, D):
        """Track the best feasible iterate of the next solve, and every feasible one
        (``iterates``: (cost, log-gains)) (bounds ``lbg``, ``ubg``; the decision vector
        is scaled by ``D``)."""
        self.lbg, self.ubg, self.D = lbg, ubg, D
        self.best = None
        self.iterates = []

    def eval(self, arg):
        f, x, gv = float(arg[1]), np.asarray(arg[0]).ravel(), np.asarray(arg[2]).ravel()
        if getattr(self, "lbg", None) is not None and np.all(np.isfinite(gv)) and math.isfinite(f):
            viol = float(np.max(np.maximum(self.lbg - gv, 0) + np.maximum(gv - self.ubg, 0),
                                initial=0.0))
            if viol <= 1e-6 and (self.best is None or f < self.best[0]):
                self.best = (f, x * self.D)
            if viol <= 1e-6:
                self.iterates.append((f, x * self.D))
        self.k += 1
        if self.k % self.every == 0 or self.k == 1:
            self.emit(f"  IPOPT {self.tag}: iteration {self.k}, cost {float(arg[1]):.5g}")
        return [0]
