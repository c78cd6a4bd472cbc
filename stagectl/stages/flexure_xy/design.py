"""Dimension optimisation of the 4-PP stage (Huang 2011, chapter 5).

Problem (section 5.2): maximise the first natural frequency (eq 4-17) over
``x = (r, t, l1, l2)`` within the bounds of the model file's ``[design]`` table,
subject to 0.05 <= t/r <= 0.65, input stiffness <= 10 % of the PZT stiffness, the
bending-stress limits (eq 3-65), the axial-stress limit (eq 3-68) and buckling
(eq 3-72), all with the safety factor ``n = 2`` (:mod:`.limits`).  The platform mass
and the other assumed geometry stay fixed while the dimensions change.

Two solvers share one model, built once as a CasADi expression graph from the same
hinge formulas and compliance algebra that give the numbers elsewhere:

* :func:`optimize_pso` - the thesis's particle swarm (24 particles, inertia
  0.9 -> 0.4, c1 = c2 = 2, penalty method; :mod:`stagectl.mechanics.pso`), seeded;
* :func:`optimize_ipopt` - gradient-based, ``casadi.nlpsol("s", "ipopt", ...)``, to
  confirm the optimum.

:func:`frequency_map` gives the Fig 5.2 surfaces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ...errors import StagectlInputError
from .params import FlexureStageParams
from .dynamics import mass_breakdown, natural_frequency_from
from ...mechanics.hinges import formula_set, hinge_compliance
from .limits import CONSTRAINT_NAMES, constraint_values
from .mechanisms import stage_core
from ...mechanics.pso import ParticleSwarm

__all__ = ["VARIABLES", "design_model", "design_function", "DesignResult", "evaluate_design",
           "optimize_pso", "optimize_ipopt", "frequency_map"]

#: Optimisation variables, in order [m].
VARIABLES = ("r", "t", "l1", "l2")


def design_model(p: FlexureStageParams, r, t, l1, l2, *, formula: str = "yong2008",
                 force: str = "operating") -> dict:
    """Frequency, input stiffness and constraints for dimensions ``(r, t, l1, l2)``.

    Works on numbers and CasADi symbols.  Returns ``frequency`` [Hz],
    ``input_stiffness`` [N/m], ``mass`` [kg] and ``constraints`` (dict, ``g <= 0``).
    """
    g, m = p.geometry, p.material
    C_h = hinge_compliance(m.E, g.w, r, t, formula=formula, on_range="ignore")
    parts = stage_core(C_h, r, l1, l2, chain_offset=g.chain_offset,
                       chain_spacing=g.chain_spacing,
                       transverse_joint_offset=g.transverse_joint_offset,
                       vertical_joint_offset=g.vertical_joint_offset)
    k_s = parts["input_stiffness"]
    M = mass_breakdown(m.density, g.w, r, t, l1, l2, g.driving_block_length,
                       g.driving_block_width, g.platform_mass).equivalent
    cons = constraint_values(p, r, t, l1, l2, k_s, parts["tran_E"][1, 1], parts["bcd_E"][1, 1],
                             parts["vert_E"][1, 1], force=force)
    return dict(frequency=natural_frequency_from(k_s, M), input_stiffness=k_s, mass=M,
                constraints=cons)


def design_function(p: FlexureStageParams, *, formula: str = "yong2008", force: str = "operating"):
    """CasADi function ``x [m] (4) -> (frequency [Hz], g (7), input stiffness [N/m])``."""
    import casadi as ca

    formula = formula_set(formula)
    x = ca.SX.sym("x", 4)
    d = design_model(p, x[0], x[1], x[2], x[3], formula=formula, force=force)
    gvec = ca.vertcat(*[d["constraints"][k] for k in CONSTRAINT_NAMES])
    return ca.Function("flexure_design", [x], [d["frequency"], gvec, d["input_stiffness"]],
                       ["x"], ["frequency", "g", "input_stiffness"])


@dataclass
class DesignResult:
    """Outcome of a dimension optimisation.

    Attributes
    ----------
    method : str
        ``"pso"`` or ``"ipopt"``.
    x : ndarray (4,)
        ``(r, t, l1, l2)`` [m].
    frequency_hz : float
        First natural frequency at ``x`` [Hz].
    input_stiffness : float
        [N/m].
    constraints : dict
        Normalised constraint values (``<= 0`` holds).
    feasible : bool
    message : str
        Solver status; names the violated constraints when infeasible.
    iterations : int
    history : ndarray
        Best frequency after each iteration (PSO) [Hz].
    """

    method: str
    x: np.ndarray
    frequency_hz: float
    input_stiffness: float
    constraints: dict
    feasible: bool
    message: str
    iterations: int = 0
    history: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def active(self) -> list[str]:
        """Constraints within 1 % of their limit (or violated), and bounds that are hit."""
        return [k for k, v in self.constraints.items() if v > -0.01]

    def as_dict(self, p: FlexureStageParams | None = None) -> dict:
        """JSON-ready summary in the CLI's units (mm, Hz, N/um)."""
        out = {f"{n}_mm": float(v) * 1e3 for n, v in zip(VARIABLES, self.x)}
        out.update(natural_frequency_hz=self.frequency_hz,
                   input_stiffness_N_per_um=self.input_stiffness / 1e6,
                   feasible=self.feasible, active_constraints=self.active,
                   constraints={k: float(v) for k, v in self.constraints.items()},
                   method=self.method, iterations=self.iterations, message=self.message)
        if p is not None:
            out["bounds_hit"] = _bounds_hit(p, self.x)
        return out


def _bounds(p: FlexureStageParams) -> np.ndarray:
    d = p.design
    return np.array([[d.r_min, d.r_max], [d.t_min, d.t_max], [d.l_min, d.l_max],
                     [d.l_min, d.l_max]])


def _bounds_hit(p: FlexureStageParams, x) -> list[str]:
    b = _bounds(p)
    out = []
    for name, v, (lo, hi) in zip(VARIABLES, x, b):
        if abs(v - lo) <= 1e-4 * (hi - lo):
            out.append(f"{name} = lower bound")
        elif abs(v - hi) <= 1e-4 * (hi - lo):
            out.append(f"{name} = upper bound")
    return out


def evaluate_design(p: FlexureStageParams, x, *, formula: str = "yong2008",
                    force: str = "operating") -> tuple[float, float, dict]:
    """``(frequency [Hz], input stiffness [N/m], constraints)`` at ``x`` with numpy."""
    d = design_model(p, *[float(v) for v in x], formula=formula, force=force)
    return (float(d["frequency"]), float(d["input_stiffness"]),
            {k: float(v) for k, v in d["constraints"].items()})


def _result(p, method, x, formula, force, message, **kw) -> DesignResult:
    f, k, cons = evaluate_design(p, x, formula=formula, force=force)
    feasible = all(v <= 1e-4 for v in cons.values())
    if not feasible:
        bad = [k_ for k_, v in cons.items() if v > 1e-4]
        message = (f"{message}; INFEASIBLE: no design within the bounds satisfies "
                   f"{', '.join(bad)} (best compromise reported)")
    return DesignResult(method=method, x=np.asarray(x, dtype=float), frequency_hz=f,
                        input_stiffness=k, constraints=cons, feasible=feasible,
                        message=message, **kw)


def optimize_pso(p: FlexureStageParams, *, rng: np.random.Generator, formula: str = "yong2008",
                 force: str = "operating", max_iterations: int | None = None,
                 progress: Callable[[int, float], None] | None = None) -> DesignResult:
    """The thesis's PSO (section 5.2) on the design problem.

    Parameters
    ----------
    p : FlexureStageParams
        Model; its ``[pso]`` table gives the swarm settings.
    rng : numpy.random.Generator
        Seeded generator (the only randomness).
    formula : str
        Hinge formula set.
    max_iterations : int, optional
        Override of ``pso.max_iterations`` (quick runs); the inertia ramp is
        shortened in proportion.
    progress : callable, optional
        ``progress(iteration, best_frequency_hz)`` every 100 iterations.
    """
    s = p.pso
    iters = s.max_iterations if max_iterations is None else int(max_iterations)
    if iters < 1:
        raise StagectlInputError(f"max_iterations must be >= 1, got {max_iterations!r}")
    ramp = max(1, round(s.inertia_epochs * iters / s.max_iterations))
    F = design_function(p, formula=formula, force=force).map(s.particles)
    f_scale = 1000.0

    def objective(X):
        f, _, _ = F(X.T)
        return -np.asarray(f).ravel() / f_scale

    def constraints(X):
        _, G, _ = F(X.T)
        return np.asarray(G).T

    pso = ParticleSwarm(particles=s.particles, inertia=(s.inertia_start, s.inertia_end),
                        inertia_epochs=ramp, c1=s.c1, c2=s.c2, max_iterations=iters,
                        stall_epochs=s.stall_epochs, tolerance=s.tolerance)
    cb = None if progress is None else (lambda it, best: progress(it, -best * f_scale))
    pso.minimize(objective, _bounds(p), constraints=constraints, rng=rng, batch=True, progress=cb)
    return _result(p, "pso", pso.x_, formula, force, f"PSO: {pso.stop_reason_} "
                   f"after {pso.iterations_} iterations", iterations=pso.iterations_,
                   history=-pso.history_ * f_scale)


def optimize_ipopt(p: FlexureStageParams, x0=None, *, formula: str = "yong2008",
                   force: str = "operating") -> DesignResult:
    """Gradient-based solution of the same problem with CasADi/IPOPT.

    Variables are scaled to mm, the objective is ``-f / 1 kHz``, the constraints are
    the normalised ``g <= 0``.  ``x0`` [m] defaults to the centre of the box.
    """
    import casadi as ca

    b = _bounds(p)
    x0 = b.mean(axis=1) if x0 is None else np.asarray(x0, dtype=float)
    F = design_function(p, formula=formula, force=force)
    z = ca.SX.sym("z", 4)                 # mm
    f, G, _ = F(z * 1e-3)
    nlp = {"x": z, "f": -f / 1000.0, "g": G}
    solver = ca.nlpsol("s", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": False,
                                           "ipopt.tol": 1e-10, "ipopt.max_iter": 500,
                                           "ipopt.sb": "yes"})
    sol = solver(x0=x0 * 1e3, lbx=b[:, 0] * 1e3, ubx=b[:, 1] * 1e3,
                 lbg=-np.inf, ubg=np.zeros(len(CONSTRAINT_NAMES)))
    stats = solver.stats()
    x = np.asarray(sol["x"]).ravel() * 1e-3
    return _result(p, "ipopt", np.clip(x, b[:, 0], b[:, 1]), formula, force,
                   f"IPOPT: {stats.get('return_status', '?')}",
                   iterations=int(stats.get("iter_count", 0)))


def frequency_map(p: FlexureStageParams, pair: str, n: int = 25, *, formula: str = "yong2008",
                  fixed: dict | None = None):
    """Natural frequency over two dimensions, the others fixed (Fig 5.2).

    Parameters
    ----------
    pair : {"r-t", "l1-l2"}
        Which surface.
    n : int
        Grid points per axis.
    fixed : dict, optional
        Values of the other two dimensions [m]; the thesis's r = 2 mm, t = 0.5 mm,
        l1 = l2 = 5 mm by default.

    Returns
    -------
    (a, b, f) : ndarray
        Grid vectors [m] and frequencies ``f[i, j]`` at ``(a[j], b[i])`` [Hz].
    """
    base = {"r": 2e-3, "t": 0.5e-3, "l1": 5e-3, "l2": 5e-3}
    base.update(fixed or {})
    if pair == "r-t":
        names, a, b = ("r", "t"), np.linspace(1e-3, 3e-3, n), np.linspace(0.2e-3, 1.0e-3, n)
    elif pair == "l1-l2":
        names, a, b = ("l1", "l2"), np.linspace(5e-3, 20e-3, n), np.linspace(5e-3, 20e-3, n)
    else:
        raise StagectlInputError(f"pair must be 'r-t' or 'l1-l2', not {pair!r}")
    Fm = design_function(p, formula=formula).map(n * n)
    A, B = np.meshgrid(a, b)
    X = np.tile([base[v] for v in VARIABLES], (n * n, 1))
    X[:, VARIABLES.index(names[0])] = A.ravel()
    X[:, VARIABLES.index(names[1])] = B.ravel()
    f, _, _ = Fm(X.T)
    return a, b, np.asarray(f).reshape(n, n)


def _finite(v) -> bool:
    return isinstance(v, float) and math.isfinite(v)
