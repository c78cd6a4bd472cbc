"""A small, generic, seeded particle-swarm optimiser with a penalty method.

Global-best PSO of Kennedy & Eberhart as used in Huang 2011, section 5.2 (eqs 5-1, 5-2)::

    v_i(k+1) = w(k) v_i(k) + c1 r1 (p_i - x_i(k)) + c2 r2 (g - x_i(k))
    x_i(k+1) = x_i(k) + v_i(k+1)

with the inertia ``w`` decreasing linearly from ``inertia[0]`` to ``inertia[1]`` over
``inertia_epochs`` epochs, ``r1, r2 ~ U[0, 1]`` drawn per particle and dimension from
an explicit :class:`numpy.random.Generator`, positions clipped to the bounds (the
velocity component that hit a bound is zeroed) and velocities limited to
``velocity_limit`` times the box size.  Constraints ``g(x) <= 0`` enter through the
static quadratic penalty ``f(x) + penalty * sum(max(0, g)^2)``.  The run stops
after ``max_iterations`` or when the best penalised value has not improved by
``tolerance`` (relative) for ``stall_epochs`` epochs.

Examples
--------
>>> import numpy as np
>>> pso = ParticleSwarm(max_iterations=400, inertia_epochs=300, stall_epochs=100)
>>> res = pso.minimize(lambda x: float(np.sum((x - 1.0) ** 2)), [(-5, 5), (-5, 5)],
...                    rng=np.random.default_rng(1))
>>> bool(np.allclose(res.x_, [1.0, 1.0], atol=1e-3)), res.feasible_
(True, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..errors import StagectlInputError

__all__ = ["ParticleSwarm"]


@dataclass
class ParticleSwarm:
    """Particle-swarm minimiser (section 5.2 settings by default).

    Parameters
    ----------
    particles : int
        Swarm size (24 in the thesis).
    inertia : (float, float)
        Start and end inertia weight (0.9 -> 0.4) [1].
    inertia_epochs : int
        Epochs over which the inertia decreases (1500).
    c1, c2 : float
        Local and global acceleration constants (2, 2) [1].
    max_iterations : int
        Iteration limit (2000).
    stall_epochs : int
        Epochs without improvement before stopping (250).
    tolerance : float
        Relative improvement of the best value counted as progress [1].
    velocity_limit : float
        Largest velocity per dimension as a fraction of the box size [1].
    penalty : float
        Weight of the quadratic constraint penalty [objective unit per constraint
        unit squared].
    feasibility_tol : float
        Largest constraint value still counted as satisfied [constraint unit].

    Attributes (after :meth:`minimize`)
    -----------------------------------
    x_ : ndarray
        Best position found.
    fun_ : float
        Objective at ``x_`` (without penalty).
    constraints_ : ndarray
        Constraint values at ``x_`` (empty without constraints).
    feasible_ : bool
        Whether every constraint holds at ``x_`` within ``feasibility_tol``.
    history_ : ndarray
        Best penalised value after each iteration.
    iterations_ : int
        Iterations run.
    stop_reason_ : str
        Why the run stopped.
    evaluations_ : int
        Objective evaluations.
    """

    particles: int = 24
    inertia: tuple = (0.9, 0.4)
    inertia_epochs: int = 1500
    c1: float = 2.0
    c2: float = 2.0
    max_iterations: int = 2000
    stall_epochs: int = 250
    tolerance: float = 1e-9
    velocity_limit: float = 0.5
    penalty: float = 1e6
    feasibility_tol: float = 1e-4

    def _validate(self, bounds):
        if int(self.particles) < 2:
            raise StagectlInputError(f"particles must be >= 2, got {self.particles!r}")
        for name in ("max_iterations", "stall_epochs", "inertia_epochs"):
            if int(getattr(self, name)) < 1:
                raise StagectlInputError(f"{name} must be >= 1, got {getattr(self, name)!r}")
        b = np.asarray(bounds, dtype=float)
        if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1:
            raise StagectlInputError("bounds must be a sequence of (low, high) pairs")
        if not np.all(np.isfinite(b)) or np.any(b[:, 0] >= b[:, 1]):
            raise StagectlInputError(f"each bound needs finite low < high, got {b.tolist()}")
        return b

    def minimize(self, objective: Callable, bounds: Sequence, *, constraints: Callable | None = None,
                 rng: np.random.Generator, batch: bool = False,
                 progress: Callable[[int, float], None] | None = None,
                 progress_every: int = 100) -> "ParticleSwarm":
        """Minimise ``objective`` over the box ``bounds``.

        Parameters
        ----------
        objective : callable
            ``f(x) -> float`` (or, with ``batch=True``, ``f(X) -> (n,)`` for an
            ``(n, d)`` array of positions).
        bounds : sequence of (low, high)
            One pair per dimension.
        constraints : callable, optional
            ``g(x) -> array`` of values that must be ``<= 0`` (``(n, m)`` with
            ``batch=True``).
        rng : numpy.random.Generator
            The only source of randomness.
        batch : bool
            Evaluate the whole swarm in one call.
        progress : callable, optional
            ``progress(iteration, best_value)``, called every ``progress_every``
            iterations.
        progress_every : int
            Iterations between two ``progress`` calls.

        Returns
        -------
        self
        """
        b = self._validate(bounds)
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator")
        lo, hi = b[:, 0], b[:, 1]
        n, dim = int(self.particles), b.shape[0]
        span = hi - lo
        vmax = self.velocity_limit * span

        def evaluate(X):
            if batch:
                f = np.asarray(objective(X), dtype=float).reshape(n)
                G = (np.asarray(constraints(X), dtype=float).reshape(n, -1)
                     if constraints is not None else np.zeros((n, 0)))
            else:
                f = np.array([float(objective(x)) for x in X])
                G = (np.array([np.atleast_1d(np.asarray(constraints(x), dtype=float)) for x in X])
                     if constraints is not None else np.zeros((n, 0)))
            viol = np.maximum(G, 0.0)
            pen = f + self.penalty * np.sum(viol ** 2, axis=1)
            pen = np.where(np.isfinite(pen), pen, np.inf)
            return pen, f, G

        X = lo + rng.random((n, dim)) * span
        V = (rng.random((n, dim)) - 0.5) * vmax
        pen, f, G = evaluate(X)
        evals = n
        P, p_pen, p_f, p_G = X.copy(), pen.copy(), f.copy(), G.copy()
        k = int(np.argmin(p_pen))
        history = []
        stall, last_best = 0, p_pen[k]
        w0, w1 = self.inertia
        reason = "maximum iterations reached"
        it = 0
        for it in range(1, int(self.max_iterations) + 1):
            w = w0 + (w1 - w0) * min(1.0, (it - 1) / max(1, int(self.inertia_epochs) - 1))
            r1 = rng.random((n, dim))
            r2 = rng.random((n, dim))
            V = w * V + self.c1 * r1 * (P - X) + self.c2 * r2 * (P[k] - X)       # eq 5-1
            V = np.clip(V, -vmax, vmax)
            X = X + V                                                            # eq 5-2
            hit = (X < lo) | (X > hi)
            X = np.clip(X, lo, hi)
            V[hit] = 0.0
            pen, f, G = evaluate(X)
            evals += n
            better = pen < p_pen
            P[better], p_pen[better], p_f[better], p_G[better] = X[better], pen[better], f[better], G[better]
            k = int(np.argmin(p_pen))
            best = p_pen[k]
            history.append(best)
            if last_best - best > self.tolerance * max(abs(last_best), 1e-300):
                stall, last_best = 0, best
            else:
                stall += 1
            if progress is not None and (it % progress_every == 0):
                progress(it, float(best))
            if stall >= int(self.stall_epochs):
                reason = f"no improvement by {self.tolerance:g} for {self.stall_epochs} epochs"
                break
        self.x_ = P[k].copy()
        self.fun_ = float(p_f[k])
        self.constraints_ = p_G[k].copy()
        self.feasible_ = bool(np.all(self.constraints_ <= self.feasibility_tol))
        self.history_ = np.array(history)
        self.iterations_ = it
        self.stop_reason_ = reason
        self.evaluations_ = evals
        return self
