"""Identification of the Preisach model from measured input/output records.

Two estimators share one interface (:class:`PreisachIdentifier`):

``method="mesh"`` (the thesis's, section 8.3)
    Every falling branch that starts from a maximum alpha_k reached from negative
    saturation is a first-order reversal curve (FORC): Y(alpha_k, beta) =
    y(alpha_k) - y(beta) (eq 7-7).  The decaying-amplitude sinusoid of Fig 8.7 (10 loops
    from 0 V, see :func:`decaying_sine_voltage`) yields one FORC per loop.  The branch
    values are read at the mesh nodes beta_j and interpolated in alpha between the
    FORCs, which gives the data mesh of Fig 8.9.

``method="nnls"`` (where the data do not cover the mesh)
    The output of the operator is linear in the relay-cell weights w (every Everett
    value is a sum of weights, :func:`~stagectl.nonlinear.preisach.density_to_everett`),
    so any record, e.g. a few major loops, gives a linear least-squares problem
    ``y = y0 + A w`` solved with ``w >= 0`` and a smoothness penalty that fills the
    cells the data do not reach.

``method="auto"`` uses the mesh when the FORCs of the record cover every mesh row,
else NNLS.

Where the record leaves part of the Preisach plane unexcited (major loops leave the
interior, the minor loops, to the prior), ``prior="pi"`` takes as prior mean the
Preisach density equivalent to a Prandtl-Ishlinskii model identified on the same record
(a play of threshold r is the relay line alpha - beta = 2r, Brokate and Sprekels 1996):
the smoothness penalty acts on the deviation from it and a ridge term of weight
``prior_weight`` on its size, so cells the data do not reach keep the PI values and the
interior extrapolates as the PI model does, while the data may still move the density
where they reach.  The weight is chosen by hold-out on the last part of the record
(``prior_weight="cv"``), and the identification reports that held-out error
(``holdout_``).

References
----------
.. [1] M. Brokate, J. Sprekels, "Hysteresis and Phase Transitions", Springer, 1996
   (section 2.3: the Prandtl-Ishlinskii operator as a Preisach operator).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.optimize import nnls

from ..._numba_cache import package_cached
from ...errors import StagectlInputError
from .._records import _check_record, _score, identification_range
from ._model import PreisachModel, density_to_everett, everett_to_density, staircase_update

__all__ = ["PreisachIdentifier", "PRIOR_WEIGHTS", "decaying_sine_voltage", "forc_voltage",
           "turning_points", "prediction_errors", "straight_line_errors"]


def decaying_sine_voltage(u_min: float, u_max: float, *, n_loops: int = 10,
                          loop_period: float = 12.0, dt: float = 0.01):
    """The identification input of thesis Fig 8.7: loops of decaying amplitude from u_min.

    Loop k (k = 0..n_loops-1) is ``u_min + (alpha_k - u_min) (1 - cos(2 pi tau / T)) / 2``
    with peak ``alpha_k = u_max - k (u_max - u_min) / n_loops``, so each loop rises from
    negative saturation and its falling half is a first-order reversal curve.

    Parameters
    ----------
    u_min, u_max : float
        Voltage range [V] (thesis: 0-75 V).
    n_loops : int
        Number of loops (thesis: 10).
    loop_period : float
        Duration of one loop [s] (thesis Fig 8.7: 120 s for 10 loops).
    dt : float
        Sample period [s].

    Returns
    -------
    t, u : ndarray
        Time [s] and voltage [V].

    Examples
    --------
    >>> t, u = decaying_sine_voltage(0.0, 75.0, n_loops=10, loop_period=12.0, dt=0.5)
    >>> round(float(u.max()), 6), round(float(t[-1]), 6)
    (75.0, 120.0)
    """
    if n_loops < 1 or loop_period <= 0 or dt <= 0 or not u_max > u_min:
        raise StagectlInputError("decaying_sine_voltage needs n_loops >= 1, loop_period > 0, "
                                 "dt > 0 and u_max > u_min")
    n_per = max(int(round(loop_period / dt)), 8)
    tau = np.arange(n_per) / n_per
    parts = []
    for k in range(n_loops):
        peak = u_max - k * (u_max - u_min) / n_loops
        parts.append(u_min + (peak - u_min) * 0.5 * (1.0 - np.cos(2.0 * np.pi * tau)))
    u = np.concatenate(parts + [np.array([u_min])])
    t = np.arange(u.size) * (loop_period / n_per)
    return t, u


def forc_voltage(u_min: float, u_max: float, n_cells: int, *, samples_per_cell: int = 20):
    """First-order reversal curves on the mesh rows: rise to each node alpha_i, back to u_min.

    Returns the voltage sequence [V] (triangular ramps, peaks increasing).

    Parameters
    ----------
    u_min, u_max : float
        Voltage range [V].
    n_cells : int
        Mesh cells (one reversal curve per mesh row).
    samples_per_cell : int
        Samples per cell width of each ramp.
    """
    h = (u_max - u_min) / n_cells
    parts = [np.array([u_min])]
    for i in range(1, n_cells + 1):
        m = samples_per_cell * i
        up = np.linspace(u_min, u_min + i * h, m + 1)[1:]
        parts += [up, up[::-1][1:], np.array([u_min])]
    return np.concatenate(parts)


def turning_points(u: np.ndarray, tolerance: float) -> np.ndarray:
    """Indices of the input's reversals, ignoring excursions smaller than ``tolerance``.

    The first and last samples are included.
    """
    u = np.asarray(u, dtype=float)
    idx = [0]
    direction = 0
    ext = 0
    for k in range(1, u.size):
        if direction >= 0:
            if u[k] >= u[ext]:
                ext = k
            elif u[ext] - u[k] > tolerance:
                if direction > 0 or ext != 0:
                    idx.append(ext)
                direction, ext = -1, k
        if direction < 0:
            if u[k] <= u[ext]:
                ext = k
            elif u[k] - u[ext] > tolerance:
                idx.append(ext)
                direction, ext = 1, k
        if direction == 0 and u[k] < u[0] - tolerance:
            direction, ext = -1, k
    if idx[-1] != u.size - 1:
        idx.append(u.size - 1)
    return np.unique(np.array(idx))


# cached on the package's source, not by numba's cache=True: it compiles in
# staircase_update (_model.py), and numba keys a cached kernel on its own source file only
@package_cached
@njit
def _regressor_kernel(u, stride, u0, h, n, R):
    """Coefficients of the Everett node values in the output, sample by sample.

    Runs the staircase memory (:func:`~._model.staircase_update`) and, every ``stride``
    samples, writes row ``t // stride`` of ``R``: output - y0 = R[row] . E_nodes, with
    node (i, j), i >= j, at flat index i (i + 1) / 2 + j.
    """
    cap = u.shape[0] + 2
    stack = np.empty(cap)
    stack[0] = u0
    d = 0
    for t in range(u.shape[0]):
        d = staircase_update(stack, d, u[t])      # the stack holds every sample: never full
        if t % stride != 0:
            continue
        row = t // stride
        for k in range(1, d + 1):
            if k & 1:
                a = stack[k]
                b = stack[k - 1]
                sgn = 1.0
            else:
                a = stack[k - 1]
                b = stack[k]
                sgn = -1.0
            fa = (a - u0) / h
            fb = (b - u0) / h
            i = min(max(int(math.floor(fa)), 0), n - 1)
            j = min(max(int(math.floor(fb)), 0), n - 1)
            xa = fa - i
            zb = fb - j
            if i > j:
                R[row, (i * (i + 1)) // 2 + j] += sgn * (1 - xa) * (1 - zb)
                R[row, ((i + 1) * (i + 2)) // 2 + j] += sgn * xa * (1 - zb)
                R[row, (i * (i + 1)) // 2 + j + 1] += sgn * (1 - xa) * zb
                R[row, ((i + 1) * (i + 2)) // 2 + j + 1] += sgn * xa * zb
            else:
                # E = e00 + (e10 - e00) x + (e11 - e10) z; diagonal nodes are zero
                R[row, ((i + 1) * (i + 2)) // 2 + i] += sgn * (xa - zb)


class PreisachIdentifier:
    """Identify a :class:`PreisachModel` from an input/output record.

    Parameters
    ----------
    n_cells : int
        Mesh cells per axis (levels = n_cells + 1).
    method : {"auto", "mesh", "nnls"}
        Estimator (see the module docstring).
    u_range : (float, float) or None
        Model input range [V]; None uses the record's range.
    smoothing : float
        Weight of the density smoothness penalty of the NNLS fit (relative to the data
        term; dimensionless).
    reversal_tolerance : float or None
        Input excursions smaller than this are not reversals when the FORCs are located
        [V]; None uses 0.2 % of the input range.
    branch_window : float
        Mesh: the branch value at a node is the mean of straight-line fits over the
        samples within ``branch_window`` cells left and right of it (averages sensor
        noise, exact on a piecewise-linear branch); 0 interpolates between the two
        nearest samples [cells].
    max_rows : int
        NNLS: at most this many samples enter the least-squares problem (the memory
        still sees every sample).
    prior : {"smooth", "pi"}
        NNLS: ``"smooth"`` penalises differences between neighbouring cells (prior mean
        zero); ``"pi"`` takes the PI-equivalent density as prior mean (module docstring).
    prior_weight : float or "cv"
        Weight of the ``"pi"`` prior's ridge term (relative to the data term, like
        ``smoothing``), or ``"cv"``: the one of :data:`PRIOR_WEIGHTS` with the smallest
        held-out error [1].
    holdout_fraction : float
        NNLS: the last fraction of the record is held out to choose ``prior_weight``
        and to report the identification's own held-out error (the model is then
        refitted on the whole record); 0 skips that [1].

    Attributes
    ----------
    model_ : PreisachModel
        The identified model.
    method_ : str
        The estimator actually used.
    n_forcs_ : int
        FORCs found in the record.
    residual_rms_ : float
        RMS of the fit residual on the record [output unit].
    holdout_ : dict or None
        NNLS: errors on the held-out tail of the record when fitted on the rest, with
        the memory carried through (keys of :func:`prediction_errors`, plus ``rows``).
    prior_weight_ : float or None
        The prior weight used (chosen by hold-out with ``prior_weight="cv"``).
    prior_density_ : ndarray or None
        ``prior="pi"``: the PI-equivalent cell weights (lower-triangle order of
        ``numpy.tril_indices``) [output unit].

    Examples
    --------
    >>> true = PreisachModel.from_density(lambda a, b: 1.0 + 0 * a, 0.0, 75.0, 10)
    >>> t, u = decaying_sine_voltage(0.0, 75.0, dt=0.05)
    >>> ident = PreisachIdentifier(10, method="mesh", branch_window=0).fit(u, true.run(u))
    >>> bool(np.allclose(ident.model_.everett, true.everett, atol=1e-3 * true.everett.max()))
    True
    """

    def __init__(self, n_cells: int = 10, *, method: str = "auto", u_range=None,
                 smoothing: float = 1e-2, reversal_tolerance: float | None = None,
                 branch_window: float = 0.25, max_rows: int = 20000,
                 prior: str = "smooth", prior_weight="cv", holdout_fraction: float = 0.2):
        self.n_cells = n_cells
        self.prior = prior
        self.prior_weight = prior_weight
        self.holdout_fraction = holdout_fraction
        self.method = method
        self.u_range = u_range
        self.smoothing = smoothing
        self.reversal_tolerance = reversal_tolerance
        self.branch_window = branch_window
        self.max_rows = max_rows

    # ------------------------------------------------------------------ public
    def fit(self, u, y, t=None) -> "PreisachIdentifier":
        """Identify the model from input ``u`` [V] and output ``y`` [m] (time ``t`` optional).

        Parameters
        ----------
        u : array_like, shape (N,)
            Input record [V].
        y : array_like, shape (N,)
            Output record [m].
        t : array_like, shape (N,), optional
            Sample times [s] (checked to increase).
        """
        if self.method not in ("auto", "mesh", "nnls"):
            raise StagectlInputError(f"unknown identification method '{self.method}' "
                                     "(auto, mesh, nnls)")
        n = int(self.n_cells)
        if n < 1:
            raise StagectlInputError("n_cells must be >= 1")
        if self.prior not in ("smooth", "pi"):
            raise StagectlInputError(f"unknown prior '{self.prior}' (smooth, pi)")
        if not (self.prior_weight == "cv" or (isinstance(self.prior_weight, (int, float))
                                              and self.prior_weight >= 0)):
            raise StagectlInputError(f"prior_weight {self.prior_weight!r} must be >= 0 or 'cv'")
        if not 0 <= self.holdout_fraction < 0.9:
            raise StagectlInputError("holdout_fraction must be in [0, 0.9)")
        u, y = _check_record(u, y, t)
        u, u_min, u_max = identification_range(u, self.u_range)
        tol = (self.reversal_tolerance if self.reversal_tolerance is not None
               else 2e-3 * (u_max - u_min))
        turns = turning_points(u, tol)
        if turns.size < 3:
            raise StagectlInputError("identification record holds no reversal of the input "
                                     "(need at least one rise and one fall)")
        forcs = self._find_forcs(u, y, turns, u_min, u_max, tol)
        self.holdout_ = None
        self.prior_weight_ = None
        self.prior_density_ = None
        self.n_forcs_ = len(forcs)
        method = self.method
        if method in ("auto", "mesh"):
            covered, why = self._covers(u, forcs, u_min, u_max, n, tol)
            if not covered:
                if method == "mesh":
                    raise StagectlInputError(f"mesh identification impossible: {why}; "
                                             "use method='nnls'")
                method = "nnls"
            else:
                method = "mesh"
        if method == "mesh":
            E, y0 = self._mesh(u, y, forcs, u_min, u_max, n, tol)
        else:
            E, y0 = self._nnls(u, y, u_min, u_max, n)
        self.method_ = method
        self.model_ = PreisachModel(u_min, u_max, E, y0)
        pred = self.model_.copy()
        pred.reset()
        self.residual_rms_ = float(np.sqrt(np.mean((pred.run(u) - y) ** 2)))
        return self

    # ------------------------------------------------------------------ FORCs
    @staticmethod
    def _find_forcs(u, y, turns, u_min, u_max, tol):
        """Falling branches (start, stop) whose maximum was reached from negative saturation."""
        forcs = []
        for a, b, c in zip(turns[:-2], turns[1:-1], turns[2:]):
            # a = min before the peak, b = peak, c = min after the peak
            if u[b] > u[a] and u[b] > u[c] and u[a] <= u_min + tol:
                forcs.append((b, c))
        return forcs

    @staticmethod
    def _covers(u, forcs, u_min, u_max, n, tol):
        """Whether the FORC peaks reach u_max with gaps of at most 1.5 mesh cells."""
        if not forcs:
            return False, ("the record holds no first-order reversal curve (a fall from a "
                           "maximum reached from the lower input limit)")
        h = (u_max - u_min) / n
        alphas = np.sort(np.array([u[b] for b, _ in forcs]))
        gaps = np.diff(np.concatenate([[u_min], alphas]))
        if alphas[-1] < u_max - tol or gaps.max() > 1.5 * h + tol:
            return False, (f"the {len(alphas)} FORC peaks (max {alphas[-1]:.4g}) do not cover "
                           f"the mesh rows up to {u_max:.4g} with spacing <= 1.5 cells "
                           f"({h:.4g})")
        return True, ""

    def _mesh(self, u, y, forcs, u_min, u_max, n, tol):
        h = (u_max - u_min) / n
        levels = u_min + h * np.arange(n + 1)
        win_h = float(self.branch_window) * h
        near_min = u <= u_min + tol
        y0 = float(np.mean(y[near_min])) if near_min.any() else float(y[np.argmin(u)])

        def branch_value(su, sy, x):
            # mean of one-sided straight-line fits left and right of x: exact where the
            # branch is piecewise linear with a kink at the node, and it averages noise
            if win_h > 0:
                ests = []
                for win in ((su >= x - win_h) & (su <= x), (su >= x) & (su <= x + win_h)):
                    if win.sum() >= 4 and np.ptp(su[win]) > 0.25 * win_h:
                        ests.append(np.polyval(np.polyfit(su[win], sy[win], 1), x))
                if ests:
                    return float(np.mean(ests))
            return float(np.interp(x, su, sy))

        rows = {}
        ends = []
        for b, c in forcs:
            alpha = float(u[b])
            seg_u = u[b:c + 1]
            seg_y = y[b:c + 1]
            if np.any(np.diff(seg_u) > tol):
                raise StagectlInputError(
                    f"identification record: the falling branch from sample {b} is not "
                    "monotone (the input rises by more than the reversal tolerance)")
            order = np.argsort(seg_u, kind="stable")
            su, sy = seg_u[order], seg_y[order]
            y_alpha = branch_value(su, sy, alpha)
            if su[0] <= u_min + tol:
                ends.append(branch_value(su, sy, u_min))
            vals = np.full(n + 1, np.nan)
            for j, beta in enumerate(levels):
                if beta > alpha + tol:
                    break
                if beta < su[0] - tol:
                    continue
                vals[j] = y_alpha - branch_value(su, sy, beta)
            rows[alpha] = vals
        if ends:                       # y0: the FORCs' ends at the lower limit
            y0 = float(np.mean(ends))
        alphas = np.array(sorted(rows))
        E = np.zeros((n + 1, n + 1))
        for j in range(n + 1):
            beta = levels[j]
            # E(alpha, beta) as a function of alpha: zero at alpha = beta, FORC values above
            pa, pv = [beta], [0.0]
            for a in alphas:
                v = rows[a][j]
                if a > beta + 0.5 * tol and np.isfinite(v):
                    pa.append(a)
                    pv.append(v)
            pa, pv = np.array(pa), np.array(pv)
            for i in range(j + 1, n + 1):
                E[i, j] = np.interp(levels[i], pa, pv)
        return E, y0

    # ------------------------------------------------------------------ NNLS
    def _nnls(self, u, y, u_min, u_max, n):
        h = (u_max - u_min) / n
        stride = max(1, int(math.ceil(u.size / self.max_rows)))
        rows = (u.size + stride - 1) // stride
        n_nodes = (n + 1) * (n + 2) // 2
        R = np.zeros((rows, n_nodes))
        _regressor_kernel(np.ascontiguousarray(u), stride, u_min, h, n, R)
        ys = y[::stride]
        # S maps cell weights (i >= j) to node values: E[p, q] = sum_{q <= j <= i < p} w[i, j]
        ci, cj = np.tril_indices(n)
        S = np.zeros((n_nodes, ci.size))
        for p in range(n + 1):
            for q in range(p + 1):
                S[p * (p + 1) // 2 + q] = (cj >= q) & (ci < p)
        A = R @ S
        # smoothness: first differences between neighbouring cells of the same kind
        cell = {(i, j): k for k, (i, j) in enumerate(zip(ci, cj))}
        pairs = []
        for (i, j), k in cell.items():
            for (di, dj) in ((1, 0), (0, 1)):
                nb = (i + di, j + dj)
                if nb in cell and (i == j) == (nb[0] == nb[1]):
                    pairs.append((k, cell[nb]))
            if i == j and (i + 1, i + 1) in cell:
                pairs.append((k, cell[(i + 1, i + 1)]))
        D_iso = np.zeros((len(pairs), ci.size))
        for r, (k1, k2) in enumerate(pairs):
            D_iso[r, k1], D_iso[r, k2] = 1.0, -1.0
        # prior mean: zero (plain smoothing) or the PI-equivalent density
        def prior_mean(k):
            # from the first k samples only, so that the hold-out stays unseen
            if self.prior != "pi":
                return np.zeros(ci.size)
            return _pi_prior_density(u[:k], y[:k], u_min, u_max, n, self.max_rows)[ci, cj]

        def prepare(A, ys):
            # the free offset is eliminated by centring; the data term enters through a
            # square root of its Gram matrix (eigen-decomposition, rank-revealing), so
            # each prior weight costs one small Lawson-Hanson NNLS
            scale_y = float(np.std(ys)) or 1.0
            ymean = float(np.mean(ys))
            cm = A.mean(axis=0)
            Ac = (A - cm) / scale_y
            b = (ys - ymean) / scale_y
            G = Ac.T @ Ac
            ev, V = np.linalg.eigh(G)
            keep = ev > 1e-13 * max(float(ev.max()), 1e-300)
            sq = np.sqrt(ev[keep])
            R = sq[:, None] * V[:, keep].T
            c = (V[:, keep].T @ (Ac.T @ b)) / sq
            return R, c, math.sqrt(float(np.trace(G))), ymean, cm

        def solve(prep, weight, w_prior):
            # penalties act on the deviation from the prior mean: smoothness of it and,
            # for the PI prior, its size (ridge), so unexcited cells keep the PI values
            R, c, norm, ymean, cm = prep
            lam = self.smoothing * norm / math.sqrt(max(len(pairs), 1))
            blocks = [R, lam * D_iso]
            rhs = [c, lam * (D_iso @ w_prior)]
            if self.prior == "pi":
                lam_pi = weight * norm / math.sqrt(ci.size)
                blocks.append(lam_pi * np.eye(ci.size))
                rhs.append(lam_pi * w_prior)
            x, _ = nnls(np.vstack(blocks), np.concatenate(rhs), maxiter=50 * ci.size)
            return x, ymean - float(cm @ x), 0

        weights = ([float(self.prior_weight)] if self.prior_weight != "cv" else
                   list(PRIOR_WEIGHTS)) if self.prior == "pi" else [0.0]
        best = weights[0]
        if self.holdout_fraction > 0:
            cut = int(round((1.0 - self.holdout_fraction) * rows))
            if cut >= 20 and rows - cut >= 2:
                scores = []
                prep = prepare(A[:cut], ys[:cut])
                w_cut = prior_mean(cut * stride)
                for wgt in weights:
                    x, y0, _ = solve(prep, wgt, w_cut)
                    scores.append(_score(A[cut:] @ x + y0, ys[cut:]))
                k = int(np.argmin([sc["rms_error"] for sc in scores]))
                best = weights[k]
                self.holdout_ = dict(scores[k], rows=[int(cut * stride), int(u.size)])
        w_prior = prior_mean(u.size)
        if self.prior == "pi":
            self.prior_density_ = w_prior
        x, y0, status = solve(prepare(A, ys), best, w_prior)
        self.prior_weight_ = best if self.prior == "pi" else None
        w = np.zeros((n, n))
        w[ci, cj] = x
        self.nnls_status_ = status
        return density_to_everett(w), float(y0)


def _pi_prior_density(u, y, u_min, u_max, n, max_rows):
    """Cell weights of the Preisach mesh equivalent to a PI model fitted to the record.

    A play of threshold r with weight w is the relay line alpha - beta = 2r, so the PI
    operator's Everett function is ``w_0 d + sum_i w_i max(d - 2 r_i, 0)``, ``d = alpha -
    beta``; its node values give the cell weights (non-negative: the function is convex).
    """
    from ..prandtl_ishlinskii import PrandtlIshlinskiiIdentifier

    pim = PrandtlIshlinskiiIdentifier(10, u_range=(u_min, u_max), max_rows=max_rows,
                                      holdout_fraction=0).fit(u, y).model_
    lv = u_min + (u_max - u_min) / n * np.arange(n + 1)
    d = np.maximum(lv[:, None] - lv[None, :], 0.0)
    E = pim.linear_weight * d
    for r, w in zip(pim.thresholds, pim.weights):
        E += w * np.maximum(d - 2.0 * r, 0.0)
    return np.maximum(everett_to_density(np.tril(E, -1)), 0.0)


#: Prior weights tried by ``prior_weight="cv"`` (relative to the data term).
PRIOR_WEIGHTS = (0.0, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)


def prediction_errors(model: PreisachModel, u, y, *, mask=None, clip: bool = False,
                      warmup=None) -> dict:
    """Errors of ``model`` run over the whole record (from negative saturation).

    The model starts at negative saturation and rises to the first input (of
    ``warmup`` if given, else of ``u``).

    Parameters
    ----------
    model : PreisachModel or PrandtlIshlinskiiModel
        The model (a copy is run; its state is not changed); any model with ``copy``,
        ``reset(u0)``, ``run(u, clip=)``, ``u_min`` and ``u_max``.
    u, y : array_like
        Input [V] and measured output [m].
    mask : array_like of bool or None
        Samples that are scored (e.g. the held-out cycles); None scores all.
    clip : bool
        Clip inputs outside the model range (reported by a warning) instead of raising.
    warmup : array_like or None
        Inputs [V] run before ``u`` to set the memory (not scored), e.g. the earlier
        rows of the record.

    Returns
    -------
    dict
        ``rms_error``, ``max_error`` [output unit], ``range`` (of the scored measured
        output), ``rms_error_pct_of_range``, ``max_error_pct_of_range`` [%], ``n``.
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    w = np.zeros(0) if warmup is None else np.asarray(warmup, dtype=float)
    first = w if w.size else u
    m = model.copy()
    m.reset(u0=float(np.clip(first[0], model.u_min, model.u_max)) if first.size else None)
    if w.size:
        m.run(w, clip=clip)
    pred = m.run(u, clip=clip)
    sel = np.ones(u.size, bool) if mask is None else np.asarray(mask, bool)
    return _score(pred[sel], y[sel])


def straight_line_errors(u, y, *, train_mask=None, test_mask=None) -> dict:
    """The straight-line baseline: least-squares line fitted on ``train_mask``, scored on
    ``test_mask`` (same keys as :func:`prediction_errors`)."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    tr = np.ones(u.size, bool) if train_mask is None else np.asarray(train_mask, bool)
    te = np.ones(u.size, bool) if test_mask is None else np.asarray(test_mask, bool)
    cf = np.polyfit(u[tr], y[tr], 1)
    return _score(np.polyval(cf, u[te]), y[te])
