"""Compiled (numba) inner loops of the sampled-data simulator.

One plant substep of length ``h``: ``x <- Ad x + Bd u + Bf f`` with ``u`` held
(zero-order hold) and the friction forces ``f`` held over the substep, chosen by a
time-stepping rule for set-valued friction: a body that would reverse or that is at
rest is stopped exactly at the end of the substep if the force needed for that
is within the friction limit (stick), otherwise it slides with the Stribeck force
(Gauss-Seidel over the friction elements, which the plant couples through ``Bf``).

The loops are compiled once per plant shape (number of states, friction elements and
outputs; :func:`kernels`) from generated source that holds the small matrices and the
state in scalar locals, as a C loop written for that plant would.  The arithmetic, and
its order, is the same for every shape, so results do not depend on how a batch is split.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from ..nonlinear.friction import stribeck_magnitude

__all__ = ["advance", "measure", "kernels", "V_STICK"]

#: speed below which a body counts as at rest [m/s]
V_STICK = 1e-9


@njit(cache=True)
def measure(y, meas_idx, quant, noise, k, ym):
    """Measured outputs at tick ``k``: selected ``y`` plus noise (row ``k`` of ``noise``, or
    its only row), rounded to the quantum."""
    row = k if noise.shape[0] > 1 else 0
    for j in range(meas_idx.shape[0]):
        v = y[meas_idx[j]] + noise[row, j]
        q = quant[j]
        ym[j] = np.rint(v / q) * q if q > 0.0 else v


@njit(cache=True)
def _pick(a, b):
    return a[b] if a.shape[0] > 1 else a[0]


# not cached: it compiles in stribeck_magnitude (nonlinear/friction.py), and numba keys
# a cached kernel on its own source file only, so an edit there would leave a stale copy
@njit
def _slide_force(v0, Fc, Fst, vs):
    """Stribeck magnitude at the start-of-substep speed ``|v0|`` and the sliding force."""
    if abs(v0) > V_STICK:
        fmag = stribeck_magnitude(abs(v0), Fc, Fst, vs)
        return fmag, -math.copysign(fmag, v0)
    return 0.0, 0.0


@njit(cache=True)
def _stick_slip(vw, wjj, v0, fmag, Fst, fs):
    """One Gauss-Seidel update of a friction force.

    ``vw``: end-of-substep velocity of the element without its own force; ``wjj``: its
    velocity per unit own force; ``v0``, ``fmag``, ``fs``: start speed, Stribeck magnitude
    and sliding force (:func:`_slide_force`); ``Fst``: break-away force.
    """
    if abs(v0) > V_STICK:
        if (vw + wjj * fs) * v0 > 0.0 or wjj <= 0.0:
            return fs                               # keeps sliding the same way
        fmax = max(Fst, fmag)
    else:
        fmax = Fst                                  # break-away force at rest
    f0 = -vw / wjj                                  # force that ends the substep at rest
    if abs(f0) <= fmax:
        return f0
    return -math.copysign(fmax, vw)


def _dot(row: list[str], vec: list[str]) -> str:
    # left to right from 0.0, as an accumulating loop sums (same rounding)
    return "0.0" + "".join(f" + {a} * {b}" for a, b in zip(row, vec))


class _Src:
    """Lines of generated source with indentation."""

    def __init__(self):
        self.lines: list[str] = []

    def __call__(self, line: str, depth: int) -> None:
        self.lines.append("    " * depth + line)

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


def _load_plant(put: _Src, n: int, nf: int, d: int, Ad="Ad", Bf="Bf", Cv="Cv", W="W",
                fr="fr") -> None:
    """Scalar locals of the substep matrices and friction parameters."""
    for i in range(n):
        for j in range(n):
            put(f"a{i}_{j} = {Ad}[{i}, {j}]", d)
        for j in range(nf):
            put(f"bf{i}_{j} = {Bf}[{i}, {j}]", d)
    for j in range(nf):
        put(f"fc{j} = {fr}[{j}, 0]", d)
        put(f"fst{j} = {fr}[{j}, 1]", d)
        put(f"vs{j} = {fr}[{j}, 2]", d)
        for i in range(n):
            put(f"cv{j}_{i} = {Cv}[{j}, {i}]", d)
        for l in range(nf):
            put(f"w{j}_{l} = {W}[{j}, {l}]", d)


def _substeps(put: _Src, n: int, nf: int, d: int) -> None:
    """``nsub`` substeps on the scalar state ``x0..`` with the held input term ``ud0..``."""
    put("for s in range(nsub):", d)
    xs = [f"xv{i}" for i in range(n)]
    xns = [f"xw{i}" for i in range(n)]
    for i in range(n):
        put(f"xw{i} = {_dot([f'a{i}_{j}' for j in range(n)], xs)}", d + 1)
        put(f"xw{i} += ud{i}", d + 1)
    if nf:
        for j in range(nf):
            row = [f"cv{j}_{i}" for i in range(n)]
            put(f"v0_{j} = {_dot(row, xs)}", d + 1)
            put(f"vf{j} = {_dot(row, xns)}", d + 1)
        for j in range(nf):
            put(f"fm{j}, fs{j} = _slide_force(v0_{j}, fc{j}, fst{j}, vs{j})", d + 1)
            put(f"f{j} = fs{j}", d + 1)
        put("for sweep in range(3):", d + 1)
        for j in range(nf):
            vw = f"vf{j}" + "".join(f" + w{j}_{l} * f{l}" for l in range(nf) if l != j)
            put(f"f{j} = _stick_slip({vw}, w{j}_{j}, v0_{j}, fm{j}, fst{j}, fs{j})", d + 2)
        for i in range(n):
            put(f"xw{i} = xw{i}" + "".join(f" + bf{i}_{j} * f{j}" for j in range(nf)), d + 1)
    for i in range(n):
        put(f"xv{i} = xw{i}", d + 1)


def _advance_source(n: int, nf: int) -> str:
    """Source of :func:`advance` for ``n`` states and ``nf`` friction elements."""
    put = _Src()
    put("def advance(x, ud, Ad, Bf, Cv, W, fr, nsub, f, work):", 0)
    _load_plant(put, n, nf, 1)
    for i in range(n):
        put(f"xv{i} = x[{i}]", 1)
        put(f"ud{i} = ud[{i}]", 1)
    for j in range(nf):
        put(f"f{j} = f[{j}]", 1)
    _substeps(put, n, nf, 1)
    for i in range(n):
        put(f"x[{i}] = xv{i}", 1)
    for j in range(nf):
        put(f"f[{j}] = f{j}", 1)
    return put.text()


def _run_batch_source(n: int, nf: int, ny: int, nu: int, nd: int) -> str:
    """Source of the closed-loop batch runner (see :func:`kernels`)."""
    put = _Src()
    put("def run_batch(kernel, Ad, Bu, Bf, Bdist, C, meas_idx, quant, noise, ulo, uhi, fvel, "
        "fr, dist, x0, cparams, cstate, ref, nsub, Tc, nu, out_y, out_ym, out_u, out_x, "
        "b0, b1):", 0)
    put("nt = out_y.shape[1]", 1)
    put("record_x = out_x.shape[1] == nt", 1)
    put("for b in range(b0, b1):", 1)
    for name, arr in (("Adb", "Ad"), ("Bub", "Bu"), ("Bfb", "Bf"), ("Bdb", "Bdist"),
                      ("Cb", "C"), ("frb", "fr"), ("xb", "x0"), ("params", "cparams"),
                      ("refb", "ref"), ("noiseb", "noise"), ("distb", "dist")):
        put(f"{name} = _pick({arr}, b)", 2)
    put("Cv = np.ascontiguousarray(Cb[fvel, :])", 2)
    put("W = Cv @ Bfb", 2)
    put("state = _pick(cstate, b).copy()", 2)
    put("u = np.zeros(out_u.shape[2])", 2)
    put("ym = np.zeros(meas_idx.shape[0])", 2)
    put(f"y = np.zeros({ny})", 2)
    _load_plant(put, n, nf, 2, Ad="Adb", Bf="Bfb", fr="frb")
    for i in range(n):
        put(f"xv{i} = xb[{i}]", 2)
        for j in range(nu):
            put(f"bu{i}_{j} = Bub[{i}, {j}]", 2)
        for j in range(nd):
            put(f"bd{i}_{j} = Bdb[{i}, {j}]", 2)
    for i in range(ny):
        for j in range(n):
            put(f"c{i}_{j} = Cb[{i}, {j}]", 2)
    for j in range(nf):
        put(f"f{j} = 0.0", 2)
    put("for k in range(nt):", 2)
    xs = [f"xv{i}" for i in range(n)]
    for i in range(ny):
        put(f"y[{i}] = {_dot([f'c{i}_{j}' for j in range(n)], xs)}", 3)
        put(f"out_y[b, k, {i}] = y[{i}]", 3)
    put("measure(y, meas_idx, quant, noiseb, k, ym)", 3)
    put("kernel(k, k * Tc, ym, refb[k], state, params, u)", 3)
    for i in range(nu):
        put(f"u[{i}] = min(max(u[{i}], ulo[{i}]), uhi[{i}])", 3)
    put("for i in range(ym.shape[0]):", 3)
    put("out_ym[b, k, i] = ym[i]", 4)
    put("for i in range(u.shape[0]):", 3)
    put("out_u[b, k, i] = u[i]", 4)
    put("if record_x:", 3)
    for i in range(n):
        put(f"out_x[b, k, {i}] = xv{i}", 4)
    if nd:
        put("drow = distb[k if distb.shape[0] > 1 else 0]", 3)
    for i in range(n):
        terms = ([(f"bu{i}_{j}", f"u[{j}]") for j in range(nu)]
                 + [(f"bd{i}_{j}", f"drow[{j}]") for j in range(nd)])
        put(f"ud{i} = {_dot(*zip(*terms)) if terms else '0.0'}", 3)
    _substeps(put, n, nf, 3)
    return put.text()


def _compile(source: str, name: str, label: str):
    ns = {"_slide_force": _slide_force, "_stick_slip": _stick_slip, "_pick": _pick,
          "measure": measure, "np": np}
    exec(compile(source, f"<stagectl.sim {label}>", "exec"), ns)
    return njit(nogil=True)(ns[name])


@functools.lru_cache(maxsize=None)
def _advance_kernel(n: int, nf: int):
    """The compiled substep loop for ``n`` states and ``nf`` friction elements.

    Generated source (:func:`_advance_source`): the matrices and the state live in
    scalar locals, so the compiler keeps them in registers as it would for a C loop
    over fixed-size arrays; the sums run in the same order as a loop over the entries.
    """
    return _compile(_advance_source(int(n), int(nf)), "advance", f"advance n={n} nf={nf}")


@functools.lru_cache(maxsize=None)
def kernels(n: int, nf: int, ny: int, nu: int, nd: int):
    """Compiled closed-loop batch runner for one plant shape.

    Parameters
    ----------
    n, nf, ny : int
        Plant states, friction elements and outputs.
    nu, nd : int
        Controller-driven plant inputs and free (disturbance) inputs.

    Returns
    -------
    numba dispatcher
        ``run_batch(kernel, Ad, Bu, Bf, Bdist, C, meas_idx, quant, noise, ulo, uhi, fvel,
        fr, dist, x0, cparams, cstate, ref, nsub, Tc, nu, out_y, out_ym, out_u, out_x,
        b0, b1)``: the closed-loop runs ``b0 <= b < b1`` of a batch, run ``b`` using index
        ``b`` of every batched array (index 0 of arrays with a leading dimension of 1).
        Generated source as :func:`_advance_kernel`, the state kept in scalars across
        ticks.  Releases the GIL, so disjoint ranges of one batch run in parallel
        threads.  Compiled on first use, once per process (numba caches neither
        generated functions nor functions taking a dispatcher argument).
    """
    return _compile(_run_batch_source(int(n), int(nf), int(ny), int(nu), int(nd)),
                    "run_batch", f"run_batch n={n} nf={nf} ny={ny} nu={nu} nd={nd}")


def advance(x, ud, Ad, Bf, Cv, W, fr, nsub, f, work):
    """``nsub`` substeps from ``x`` (in place) with the held input term ``ud = Bd u``.

    Parameters
    ----------
    x : ndarray
        ``(n,)`` plant state, advanced in place.
    ud : ndarray
        ``(n,)`` held input term ``Bd u`` of the substep.
    Ad, Bf : ndarray
        Substep transition matrix ``(n, n)`` and friction input matrix ``(n, nf)``.
    Cv, W : ndarray
        Friction velocity rows ``(nf, n)`` of ``C`` and ``W = Cv Bf``.
    fr : ndarray
        ``(nf, 3)`` friction parameters (Fc, Fst, vs).
    nsub : int
        Number of substeps.
    f : ndarray
        ``(nf,)`` friction forces of the last substep (output).
    work : ndarray
        Scratch space of ``n + 3 nf`` floats (the generated loop keeps its temporaries
        in registers and leaves it untouched).
    """
    _advance_kernel(x.shape[0], fr.shape[0])(x, ud, Ad, Bf, Cv, W, fr, int(nsub), f, work)


