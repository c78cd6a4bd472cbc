"""Classical Preisach operator with 0/1 relays, evaluated through the Everett function.

The operator follows Huang (2011, thesis section 7.1): the memory is the staircase of
dominant input extrema (alternating maxima and minima, wiped out when the input passes
an earlier extremum), and the output is a signed sum of Everett values (eq 7-5 for a
rising input, eq 7-6 for a falling one)

.. math::

    y = y_0 + \\sum_{k<n}\\left[Y(M_k, m_{k-1}) - Y(M_k, m_k)\\right] + Y(u, m_{n-1})
    \\quad\\text{(rising)},\\qquad
    \\ldots + Y(M_n, m_{n-1}) - Y(M_n, u) \\quad\\text{(falling)},

where :math:`Y(\\alpha, \\beta) = y_\\alpha - y_{\\alpha\\beta}` (eq 7-7) is known on a
uniform mesh of input levels and interpolated bilinearly in square cells and linearly
in the triangular cells on the diagonal (eq 7-8).

The fixed part of the sum is kept as prefix sums next to the memory stack, so a sample
costs O(1) amortised (the wiping-out loop is bounded by the memory length), never the
number of relays.  The kernels are numba ``@njit`` functions working on float64 arrays.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from numba import njit
from ..._numba_cache import package_cached

from ...errors import StagectlInputError

__all__ = ["checked_input",
           "PreisachModel", "HysteresisClipWarning", "everett_interp", "density_to_everett",
           "everett_to_density"]


class HysteresisClipWarning(UserWarning):
    """Inputs outside the model's range were clipped (the message gives how many)."""


# ----------------------------------------------------------------------------- kernels

@package_cached
@njit
def everett_interp(E, u0, h, n, a, b):
    """Everett value Y(a, b), a >= b, on a uniform mesh (thesis eq 7-8).

    ``E[i, j]`` holds Y at nodes (u0 + i h, u0 + j h), i >= j, with a zero diagonal.
    Square cells are interpolated bilinearly, the triangular cells on the diagonal
    linearly.
    """
    fa = (a - u0) / h
    fb = (b - u0) / h
    i = int(math.floor(fa))
    j = int(math.floor(fb))
    if i > n - 1:
        i = n - 1
    if i < 0:
        i = 0
    if j > n - 1:
        j = n - 1
    if j < 0:
        j = 0
    x = fa - i
    z = fb - j
    if i > j:
        return (E[i, j] * (1.0 - x) * (1.0 - z) + E[i + 1, j] * x * (1.0 - z)
                + E[i, j + 1] * (1.0 - x) * z + E[i + 1, j + 1] * x * z)
    # triangular cell (i == j), vertices (i,i), (i+1,i), (i+1,i+1); 0 <= z <= x <= 1
    e00 = E[i, i]
    e10 = E[i + 1, i]
    e11 = E[i + 1, i + 1]
    return e00 + (e10 - e00) * x + (e11 - e10) * z


@package_cached
@njit(inline="always")
def staircase_update(stack, d, x):
    """Update the staircase memory ``stack[0..d]`` with input ``x``; return the new depth.

    ``stack[0]`` is the lower input limit (negative saturation), ``stack[1:d+1]``
    alternate maxima (odd index) and minima (even index), ``stack[d]`` being the current
    input.  A reversal stores ``stack[d]`` as an extremum and pushes ``x``; the new
    depth is then ``d + 1`` unless wiping-out removed pairs.  Returns -1, changing
    nothing, when a reversal needs room the stack lacks.  The one implementation of
    the memory rule, inlined into every kernel that runs it.
    """
    if d == 0:
        if x > stack[0]:
            d = 1
            stack[1] = x
    elif d & 1:                                 # rising branch: stack[d] is the running maximum
        if x >= stack[d]:
            stack[d] = x
            while d >= 3 and x >= stack[d - 2]:     # wipe out (M_k, m_k) pairs
                d -= 2
                stack[d] = x
        elif d + 1 >= stack.shape[0]:
            d = -1
        else:                                   # reversal
            d += 1
            stack[d] = x
            while d >= 2 and x <= stack[d - 2]:
                d -= 2
                stack[d] = x
    else:                                       # falling branch: stack[d] is the running minimum
        if x <= stack[d]:
            stack[d] = x
            while d >= 2 and x <= stack[d - 2]:
                d -= 2
                stack[d] = x
        elif d + 1 >= stack.shape[0]:
            d = -1
        else:                                   # reversal
            d += 1
            stack[d] = x
            while d >= 3 and x >= stack[d - 2]:
                d -= 2
                stack[d] = x
    return d


@package_cached
@njit
def _store_extremum(stack, psum, d, E, u0, h, n):
    """After a reversal kept at depth ``d + 1``: fix the Everett partial sum of term ``d``."""
    if d & 1:
        psum[d] = psum[d - 1] + everett_interp(E, u0, h, n, stack[d], stack[d - 1])
    else:
        psum[d] = psum[d - 1] - everett_interp(E, u0, h, n, stack[d - 1], stack[d])


@package_cached
@njit
def _advance(x, stack, psum, d, E, u0, h, n):
    """:func:`staircase_update` plus the Everett partial sums ``psum[k]`` (the sum of
    the fixed terms 1..k); returns the new depth or -1 if the stack is full."""
    nd = staircase_update(stack, d, x)
    if d > 0 and nd == d + 1:
        _store_extremum(stack, psum, d, E, u0, h, n)
    return nd


@package_cached
@njit
def _output(stack, psum, d, E, u0, h, n):
    """Output above the offset for the memory ``stack[0..d]`` (eq 7-5 / 7-6)."""
    if d == 0:
        return 0.0
    if d % 2 == 1:
        return psum[d - 1] + everett_interp(E, u0, h, n, stack[d], stack[d - 1])
    return psum[d - 1] - everett_interp(E, u0, h, n, stack[d - 1], stack[d])


@package_cached
@njit
def _run_kernel(u, y, start, stack, psum, depth, E, u0, h, n, offset):
    """Apply inputs ``u[start:]``; write outputs to ``y``; return the next index.

    The memory update of :func:`staircase_update` is written out here on purpose:
    this is the forward model's hot loop and the inlined call runs 2.7x slower
    (15 vs 41 million samples/s, benchmarks/speed_preisach.py); the tests compare
    the two against the relay grid.  Stops early, returning the
    index not yet processed, when the memory stack is full.
    """
    d = depth[0]
    cap = stack.shape[0]
    for t in range(start, u.shape[0]):
        x = u[t]
        if d == 0:
            if x > stack[0]:
                d = 1
                stack[1] = x
        elif d & 1:                              # rising branch
            if x >= stack[d]:
                stack[d] = x
                while d >= 3 and x >= stack[d - 2]:
                    d -= 2
                    stack[d] = x
            else:
                if d + 1 >= cap:
                    depth[0] = d
                    return t
                psum[d] = psum[d - 1] + everett_interp(E, u0, h, n, stack[d], stack[d - 1])
                d += 1
                stack[d] = x
                while d >= 2 and x <= stack[d - 2]:
                    d -= 2
                    stack[d] = x
        else:                                    # falling branch
            if x <= stack[d]:
                stack[d] = x
                while d >= 2 and x <= stack[d - 2]:
                    d -= 2
                    stack[d] = x
            else:
                if d + 1 >= cap:
                    depth[0] = d
                    return t
                psum[d] = psum[d - 1] - everett_interp(E, u0, h, n, stack[d - 1], stack[d])
                d += 1
                stack[d] = x
                while d >= 3 and x >= stack[d - 2]:
                    d -= 2
                    stack[d] = x
        if d == 0:
            y[t] = offset
        elif d & 1:
            y[t] = offset + psum[d - 1] + everett_interp(E, u0, h, n, stack[d], stack[d - 1])
        else:
            y[t] = offset + psum[d - 1] - everett_interp(E, u0, h, n, stack[d - 1], stack[d])
    depth[0] = d
    return u.shape[0]


# ----------------------------------------------------------------------------- helpers

def density_to_everett(weights: np.ndarray) -> np.ndarray:
    """Everett node values from relay-cell weights on a uniform mesh.

    Parameters
    ----------
    weights : ndarray, shape (n, n)
        ``weights[i, j]`` (i >= j) is the output weight of the relays in cell i (alpha
        between levels i and i+1) and j (beta between levels j and j+1) [output unit];
        the diagonal cells are the triangles alpha >= beta.

    Returns
    -------
    ndarray, shape (n + 1, n + 1)
        ``E[p, q] = sum_{q <= j <= i < p} weights[i, j]`` for p >= q (zero elsewhere).
    """
    w = np.tril(np.asarray(weights, dtype=float))
    n = w.shape[0]
    E = np.zeros((n + 1, n + 1))
    # E[p, q] = sum_{i < p} sum_{j >= q, j <= i} w[i, j]
    rev = np.cumsum(w[:, ::-1], axis=1)[:, ::-1]          # rev[i, q] = sum_{j >= q} w[i, j]
    E[1:, :n] = np.cumsum(rev, axis=0)
    return np.tril(E, -1)


def everett_to_density(E: np.ndarray) -> np.ndarray:
    """Relay-cell weights from Everett node values (inverse of :func:`density_to_everett`).

    ``w[i, j] = E[i+1, j] - E[i, j] - E[i+1, j+1] + E[i, j+1]`` (mixed second difference).
    """
    E = np.asarray(E, dtype=float)
    w = E[1:, :-1] - E[:-1, :-1] - E[1:, 1:] + E[:-1, 1:]
    return np.tril(w)


# ----------------------------------------------------------------------------- model

def checked_input(model, u, *, clip: bool = False, name: str = "input") -> np.ndarray:
    """Inputs of a hysteresis model as a contiguous float array inside its range.

    Shared by the Preisach and Prandtl–Ishlinskii models (their ``check_input``).

    Parameters
    ----------
    model : object
        Has ``u_min``, ``u_max`` (the input range [input unit]) and a ``clipped_`` count.
    u : float or array_like
        Inputs [input unit].
    clip : bool
        Clip out-of-range inputs (counted in ``model.clipped_`` and warned about) instead
        of raising.
    name : str
        What the inputs are, for the messages.
    """
    u = np.ascontiguousarray(np.atleast_1d(np.asarray(u, dtype=float)))
    if np.any(~np.isfinite(u)):
        k = int(np.flatnonzero(~np.isfinite(u))[0])
        raise StagectlInputError(f"{name} sample {k} is NaN or infinite")
    tol = 1e-9 * (model.u_max - model.u_min)
    bad = (u < model.u_min - tol) | (u > model.u_max + tol)
    if np.any(bad):
        nbad = int(bad.sum())
        if not clip:
            k = int(np.flatnonzero(bad)[0])
            raise StagectlInputError(
                f"{name} sample {k} = {u[k]:.6g} is outside the model's range "
                f"[{model.u_min:.6g}, {model.u_max:.6g}] ({nbad} samples outside); "
                "pass clip=True to clip explicitly")
        model.clipped_ += nbad
        warnings.warn(f"{nbad} {name} samples outside [{model.u_min:.6g}, "
                      f"{model.u_max:.6g}] were clipped", HysteresisClipWarning,
                      stacklevel=4)
    return np.clip(u, model.u_min, model.u_max)


class PreisachModel:
    """Classical Preisach operator with 0/1 relays on a uniform Everett mesh.

    Parameters
    ----------
    u_min, u_max : float
        Input range [input unit, V for a PZT]; ``u_min`` is negative saturation (all
        relays off).
    everett : array_like, shape (n + 1, n + 1)
        Everett function Y(alpha_i, beta_j) at the mesh nodes, i >= j (thesis eq 7-7)
        [output unit, m for a PZT].  The upper triangle is ignored and the diagonal
        must be zero.
    offset : float
        Output at negative saturation, y_0 [output unit].

    Examples
    --------
    Constant density gives Y = gamma (alpha - beta)^2 / 2 at the nodes:

    >>> m = PreisachModel.from_density(lambda a, b: 2.0 + 0 * a, 0.0, 1.0, 10)
    >>> round(m.everett_at(1.0, 0.0), 6)
    1.0
    >>> y = m.run(np.array([0.5, 1.0, 0.0]))
    >>> [round(float(v), 4) for v in y]
    [0.25, 1.0, 0.0]
    """

    def __init__(self, u_min: float, u_max: float, everett, offset: float = 0.0):
        E = np.array(everett, dtype=float)
        if E.ndim != 2 or E.shape[0] != E.shape[1] or E.shape[0] < 2:
            raise StagectlInputError("everett must be a square (n+1, n+1) array with n >= 1")
        if not (math.isfinite(u_min) and math.isfinite(u_max) and u_max > u_min):
            raise StagectlInputError(f"input range [{u_min}, {u_max}] is not a finite, "
                                     "increasing interval")
        E = np.tril(E)
        if not np.all(np.isfinite(E)):
            raise StagectlInputError("everett holds NaN or infinite values")
        if np.any(np.abs(np.diag(E)) > 0):
            raise StagectlInputError("everett diagonal Y(u, u) must be zero")
        if not math.isfinite(offset):
            raise StagectlInputError("offset must be finite")
        self.u_min = float(u_min)
        self.u_max = float(u_max)
        self.n_cells = E.shape[0] - 1
        self.h = (self.u_max - self.u_min) / self.n_cells
        self.everett = E
        self.offset = float(offset)
        self.clipped_ = 0
        self._stack = np.zeros(64)
        self._psum = np.zeros(64)
        self._depth = np.zeros(1, dtype=np.int64)
        self.reset()

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_density(cls, density, u_min: float, u_max: float, n_cells: int, *,
                     offset: float = 0.0, subdivisions: int = 4) -> "PreisachModel":
        """Model whose Everett mesh integrates a Preisach density ``density(alpha, beta)``.

        Parameters
        ----------
        density : callable
            Vectorised density [output unit / input unit^2] over alpha >= beta.
        u_min, u_max : float
            Input range [input unit].
        n_cells : int
            Mesh cells per axis.
        offset : float
            Output at negative saturation [output unit].
        subdivisions : int
            Midpoint-rule points per cell edge used for the integration.
        """
        h = (u_max - u_min) / n_cells
        s = int(subdivisions)
        off = (np.arange(s) + 0.5) / s
        i, j = np.tril_indices(n_cells)
        w = np.zeros((n_cells, n_cells))
        # square cells: full s*s midpoint grid; diagonal: points with a >= b only
        fa = off[:, None] * np.ones(s)[None, :]
        fb = np.ones(s)[:, None] * off[None, :]
        a = u_min + (i[:, None, None] + fa[None]) * h
        b = u_min + (j[:, None, None] + fb[None]) * h
        vals = density(a, b) * (h * h / (s * s))
        diag = (i == j)
        mask = (fa >= fb)
        tri = np.where(mask[None], vals, 0.0)
        # points exactly on the diagonal count half
        tri = np.where((fa == fb)[None], 0.5 * vals, tri)
        w[i, j] = np.where(diag, tri.sum(axis=(1, 2)), vals.sum(axis=(1, 2)))
        return cls(u_min, u_max, density_to_everett(w), offset)

    def copy(self) -> "PreisachModel":
        """An independent copy (same mesh, fresh memory at the same state)."""
        m = PreisachModel(self.u_min, self.u_max, self.everett, self.offset)
        m._stack = self._stack.copy()
        m._psum = self._psum.copy()
        m._depth = self._depth.copy()
        return m

    # -- state ----------------------------------------------------------------------
    def reset(self, u0: float | None = None) -> None:
        """Negative saturation (all relays off); then, if given, rise to ``u0``.

        Parameters
        ----------
        u0 : float, optional
            Input to rise to from negative saturation [input unit].
        """
        self._stack[:] = 0.0
        self._psum[:] = 0.0
        self._stack[0] = self.u_min
        self._depth[0] = 0
        self.clipped_ = 0
        if u0 is not None:
            self.run(np.array([float(u0)]))

    @property
    def memory(self) -> np.ndarray:
        """The staircase memory: [u_min, M_1, m_1, M_2, ..., current input] [input unit]."""
        return self._stack[: self._depth[0] + 1].copy()

    @property
    def input(self) -> float:
        """The current input [input unit]."""
        return float(self._stack[self._depth[0]])

    @property
    def output(self) -> float:
        """The current output [output unit]."""
        return self.offset + float(_output(self._stack, self._psum, int(self._depth[0]),
                                           self.everett, self.u_min, self.h, self.n_cells))

    @property
    def levels(self) -> np.ndarray:
        """Mesh input levels u_min + i h, i = 0..n [input unit]."""
        return self.u_min + self.h * np.arange(self.n_cells + 1)

    @property
    def output_range(self) -> tuple[float, float]:
        """Outputs at negative and positive saturation [output unit]."""
        return self.offset, self.offset + float(self.everett[-1, 0])

    # -- evaluation -----------------------------------------------------------------
    def everett_at(self, alpha, beta):
        """Interpolated Everett function Y(alpha, beta), alpha >= beta (eq 7-8).

        Parameters
        ----------
        alpha, beta : float or array_like
            Switching-up and switching-down inputs, ``alpha >= beta`` [input unit].
        """
        a = np.atleast_1d(np.asarray(alpha, dtype=float))
        b = np.atleast_1d(np.asarray(beta, dtype=float))
        a, b = np.broadcast_arrays(a, b)
        if np.any(a < b):
            raise StagectlInputError("everett_at needs alpha >= beta")
        out = np.array([everett_interp(self.everett, self.u_min, self.h, self.n_cells, x, z)
                        for x, z in zip(a.ravel(), b.ravel())]).reshape(a.shape)
        return float(out[0]) if np.ndim(alpha) == 0 and np.ndim(beta) == 0 else out

    def check_input(self, u, *, clip: bool = False, name: str = "input") -> np.ndarray:
        """Validate inputs against the identified range.

        NaN always raises.  Values outside ``[u_min, u_max]`` (beyond a 1e-9 relative
        tolerance) raise :class:`StagectlInputError`, or with ``clip=True`` are clipped
        and reported by a :class:`HysteresisClipWarning` and ``clipped_``.

        Parameters
        ----------
        u : float or array_like
            Inputs [input unit].
        clip : bool
            Clip out-of-range inputs (reported) instead of raising.
        name : str
            What the inputs are, for the error message.
        """
        return checked_input(self, u, clip=clip, name=name)

    def run(self, u, *, clip: bool = False) -> np.ndarray:
        """Apply the input sequence ``u`` from the current memory; return the outputs.

        Parameters
        ----------
        u : array_like
            Inputs [input unit].
        clip : bool
            Clip out-of-range inputs (reported) instead of raising.

        Returns
        -------
        ndarray
            Outputs [output unit], one per input sample.
        """
        u = self.check_input(u, clip=clip)
        y = np.empty_like(u)
        start = 0
        while True:
            start = _run_kernel(u, y, start, self._stack, self._psum, self._depth,
                                self.everett, self.u_min, self.h, self.n_cells, self.offset)
            if start >= u.shape[0]:
                return y
            self._grow()

    def step(self, u: float, *, clip: bool = False) -> float:
        """Apply one input sample; return the output.

        Parameters
        ----------
        u : float
            Input sample [input unit].
        clip : bool
            Clip an out-of-range input (reported) instead of raising.
        """
        return float(self.run(np.array([u], dtype=float), clip=clip)[0])

    def _grow(self) -> None:
        cap = self._stack.shape[0]
        self._stack = np.concatenate([self._stack, np.zeros(cap)])
        self._psum = np.concatenate([self._psum, np.zeros(cap)])

    def __repr__(self) -> str:
        lo, hi = self.output_range
        return (f"PreisachModel(u=[{self.u_min:.4g}, {self.u_max:.4g}], n_cells={self.n_cells}, "
                f"y=[{lo:.4g}, {hi:.4g}])")
