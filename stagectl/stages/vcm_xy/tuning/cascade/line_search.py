"""Step length along a gradient-based solve's direction, chosen on the true cost."""

from __future__ import annotations

from typing import Callable

import numpy as np

def simulator_line_search(score: Callable, x0, x1, f0: float, f1: float, steps,
                          admissible: Callable | None = None):
    """Step length along ``d = x1 - x0`` chosen on the true cost ``score``.

    The direction comes from the gradient-based solve (``x1``: its solution from
    ``x0``); only the step length is chosen on ``score``, which is evaluated at
    ``x0 + a d`` for the ``steps`` ``a``: when ``f1 < f0`` the steps above 1 in
    increasing order while each lowers the best cost so far (expansion), else the
    steps below 1 in decreasing order until one is below ``f0`` (backtracking), as in
    a line search on the true model [1]_. A step is kept only when its cost is below
    the best of ``f0`` and ``f1``.

    Parameters
    ----------
    score : callable
        ``score(x) -> float``, the true cost (e.g. the simulator's).
    x0, x1 : ndarray
        Start and solution of the solve.
    f0, f1 : float
        ``score`` at ``x0`` and ``x1``.
    steps : sequence of float
        Step lengths (positive, not 1).
    admissible : callable, optional
        ``admissible(x) -> bool`` (bounds, constraints); a step it rejects is not
        evaluated and ends the expansion.

    Returns
    -------
    x, f : ndarray, float
        The best of ``x0``, ``x1`` and the steps evaluated, and its cost.
    a : float
        Its step length (0: ``x0``, 1: ``x1``).
    evals : int
        Calls of ``score``.

    References
    ----------
    .. [1] J. Nocedal, S. J. Wright, *Numerical Optimization*, 2nd ed., Springer,
       2006, section 3.1 (step length along a descent direction) and 4.1 (the
       acceptance of a model's step on the true function).
    """
    x0, x1 = np.asarray(x0, float), np.asarray(x1, float)
    d = x1 - x0
    best = (f1, x1, 1.0) if f1 < f0 else (f0, x0, 0.0)
    evals = 0
    up = sorted(a for a in steps if a > 1)
    down = sorted((a for a in steps if a < 1), reverse=True)
    for a in (up if f1 < f0 else down):
        x = x0 + a * d
        if admissible is not None and not admissible(x):
            if f1 < f0:
                break
            continue
        f = float(score(x))
        evals += 1
        if f < best[0]:
            best = (f, x, a)
        elif f1 < f0:
            break                     # expansion: stop at the first step that does not help
        if f1 >= f0 and best[2] != 0.0:
            break                     # backtracking: the longest step that helps
    return best[1], best[0], best[2], evals
