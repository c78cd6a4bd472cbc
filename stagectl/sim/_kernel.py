"""Compiled (numba) inner loops of the sampled-data simulator.

One controller tick: the LTI outputs ``y = C x``, the ``"sensor"`` elements, the
measurement, the controller, the input limits, then the ``"input"`` elements (once per
tick, their outputs held over it), then ``nsub`` plant substeps of length ``h``:
``x <- Ad x + Bd u + Bf f`` with ``u`` held (zero-order hold) and the ``"force"``
elements' forces ``f`` held over the substep, chosen by a time-stepping rule for
set-valued friction: a body that would reverse or that is at rest is stopped exactly at
the end of the substep if the force needed for that is within the force the element
can hold (stick), otherwise it slides with the element's sliding force (Gauss-Seidel
over the force elements, which the plant couples through ``Bf``).  The element
contract is :mod:`stagectl.plants.elements`.

The loops are compiled once per plant shape (number of states, force elements,
outputs, element wiring; :func:`kernels`) from generated source that holds the small
matrices and the state in scalar locals, as a C loop written for that plant would, and
the controller kernel and the elements' update functions as imported globals (inlined
by the compiler), so that the compiled loops can be cached on disk under a key of
everything they compile in (:mod:`stagectl._numba_cache`).  The arithmetic,
and its order, is the same for every shape, so results do not depend on how a batch
is split.
"""

from __future__ import annotations

import functools
import math
import re

import numpy as np
from numba import njit

from ..nonlinear.friction import stribeck_update
from .._numba_cache import compile_generated, package_cached
from ..plants.elements import V_STICK

__all__ = ["advance", "measure", "kernels", "V_STICK", "ElementLayout"]


@package_cached
@njit
def measure(y, meas_idx, quant, noise, k, ym):
    """Measured outputs at tick ``k``: selected ``y`` plus noise (row ``k`` of ``noise``, or
    its only row), rounded to the quantum."""
    row = k if noise.shape[0] > 1 else 0
    for j in range(meas_idx.shape[0]):
        v = y[meas_idx[j]] + noise[row, j]
        q = quant[j]
        ym[j] = np.rint(v / q) * q if q > 0.0 else v


@package_cached
@njit
def _pick(a, b):
    return a[b] if a.shape[0] > 1 else a[0]


# cached on the package's source, not by numba's cache=True: it compiles in V_STICK of
# plants/elements.py, and numba keys a cached function on its own source file only
@package_cached
@njit
def _stick_slip(vw, wjj, v0, fs, fmax):
    """One Gauss-Seidel update of a force element's force.

    ``vw``: end-of-substep velocity of the element without its own force; ``wjj``: its
    velocity per unit own force; ``v0``: start speed; ``fs``, ``fmax``: the element's
    sliding force and the largest force it holds (its update function).
    """
    if abs(v0) > V_STICK:
        if (vw + wjj * fs) * v0 > 0.0 or wjj <= 0.0:
            return fs                               # keeps sliding the same way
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


class ElementLayout(tuple):
    """The wiring of a plant's elements as the generated loop needs it (hashable).

    ``ElementLayout((forces, inputs, sensors, ue_src, nrec, ny_lti, u_direct, dfree))``:

    - ``forces``: per force element ``(update, np)``;
    - ``inputs``: per input element ``(update, sources, nz, p_off, np, x_off, ns,
      bus)``; ``sources`` per element input ``("u", j)`` (controller output ``j``),
      ``("d", j)`` (free input ``j``) or ``("e", k)`` (bus entry ``k``); ``bus`` the bus
      entries its ``z`` entries go to;
    - ``sensors``: per sensor element ``(update, sources, nz, p_off, np, x_off, ns,
      dest)``; sources ``("y", i)`` (output ``i``, LTI or sensor); ``dest`` per ``z``
      entry ``("y", i)`` (a plant output) or ``("r", k)`` (recorded signal ``k``);
    - ``ue_src``: bus entries of the element-driven LTI inputs, in the order of their
      ``Bu`` columns after the controller-driven ones;
    - ``nrec``: recorded element signals (the input bus first, then sensor signals);
    - ``ny_lti``: outputs of the LTI part (``C`` rows);
    - ``u_direct``: the controller outputs that drive LTI inputs directly (the first
      ``Bu`` columns, in this order);
    - ``dfree``: free inputs in all (those beyond ``nd`` feed input elements only).
    """

    __slots__ = ()

    @classmethod
    def friction_only(cls, nf: int, ny: int, nu: int, nd: int) -> "ElementLayout":
        """``nf`` Stribeck frictions, ``nu`` controller outputs driving LTI inputs, ``nd``
        free inputs and no other elements."""
        return cls((tuple((stribeck_update, 3) for _ in range(nf)), (), (), (), 0, ny,
                    tuple(range(nu)), nd))


def _load_plant(put: _Src, n: int, forces, d: int, Ad="Ad", Bf="Bf", Cv="Cv", W="W",
                fr="fr") -> None:
    """Scalar locals of the substep matrices and force-element parameters."""
    nf = len(forces)
    for i in range(n):
        for j in range(n):
            put(f"a{i}_{j} = {Ad}[{i}, {j}]", d)
        for j in range(nf):
            put(f"bf{i}_{j} = {Bf}[{i}, {j}]", d)
    for j, (_, npar) in enumerate(forces):
        items = "".join(f"{fr}[{j}, {c}], " for c in range(npar))
        put(f"fp{j} = ({items})", d)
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
            put(f"fs{j}, fh{j} = force{j}(v0_{j}, fp{j})", d + 1)
            put(f"f{j} = fs{j}", d + 1)
        put("for sweep in range(3):", d + 1)
        for j in range(nf):
            vw = f"vf{j}" + "".join(f" + w{j}_{l} * f{l}" for l in range(nf) if l != j)
            put(f"f{j} = _stick_slip({vw}, w{j}_{j}, v0_{j}, fs{j}, fh{j})", d + 2)
        for i in range(n):
            put(f"xw{i} = xw{i}" + "".join(f" + bf{i}_{j} * f{j}" for j in range(nf)), d + 1)
    for i in range(n):
        put(f"xv{i} = xw{i}", d + 1)


def _advance_source(n: int, forces) -> str:
    """Source of :func:`advance` for ``n`` states and the force elements ``forces``."""
    nf = len(forces)
    put = _Src()
    put("def advance(x, ud, Ad, Bf, Cv, W, fr, nsub, f, work):", 0)
    _load_plant(put, n, forces, 1)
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


def _src_expr(src) -> str:
    kind, j = src
    return {"u": f"u[{j}]", "d": f"drow[{j}]", "e": f"eb{j}", "y": f"y[{j}]"}[kind]


def _element_views(put: _Src, elements, prefix: str, d: int) -> None:
    """Per element: its parameter and state views of the run and its w, z buffers."""
    for j, (_, srcs, nz, p_off, npar, x_off, ns, _) in enumerate(elements):
        put(f"{prefix}p{j} = epb[{p_off}:{p_off + npar}]", d)
        put(f"{prefix}x{j} = estate_b[{x_off}:{x_off + ns}]", d)
        put(f"{prefix}w{j} = np.zeros({len(srcs)})", d)
        put(f"{prefix}z{j} = np.zeros({nz})", d)


def _run_batch_source(n: int, ny: int, nu: int, nd: int, lay: ElementLayout) -> str:
    """Source of the closed-loop batch runner (see :func:`kernels`)."""
    forces, inputs, sensors, ue_src, nrec, ny_lti, u_direct, dfree = lay
    nf, nue, nud = len(forces), len(ue_src), len(u_direct)
    put = _Src()
    put("def run_batch(Ad, Bu, Bf, Bdist, C, meas_idx, quant, noise, ulo, uhi, fvel, "
        "fr, dist, x0, cparams, cstate, ref, nsub, Tc, nu, out_y, out_ym, out_u, out_x, "
        "eparams, estate, out_e, b0, b1):", 0)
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
    if inputs or sensors:
        put("epb = _pick(eparams, b)", 2)
        put("estate_b = _pick(estate, b).copy()", 2)
        _element_views(put, inputs, "ie", 2)
        _element_views(put, sensors, "se", 2)
    _load_plant(put, n, forces, 2, Ad="Adb", Bf="Bfb", fr="frb")
    for i in range(n):
        put(f"xv{i} = xb[{i}]", 2)
        for j in range(nud + nue):
            put(f"bu{i}_{j} = Bub[{i}, {j}]", 2)
        for j in range(nd):
            put(f"bd{i}_{j} = Bdb[{i}, {j}]", 2)
    for i in range(ny_lti):
        for j in range(n):
            put(f"c{i}_{j} = Cb[{i}, {j}]", 2)
    for j in range(nf):
        put(f"f{j} = 0.0", 2)
    put("for k in range(nt):", 2)
    xs = [f"xv{i}" for i in range(n)]
    for i in range(ny_lti):
        put(f"y[{i}] = {_dot([f'c{i}_{j}' for j in range(n)], xs)}", 3)
    if sensors or inputs:
        put("tk = k * Tc", 3)
    for j, (_, srcs, nz, *_rest, dest) in enumerate(sensors):
        for i, src in enumerate(srcs):
            put(f"sew{j}[{i}] = {_src_expr(src)}", 3)
        put(f"senel{j}(tk, Tc, sew{j}, sex{j}, sep{j}, sez{j})", 3)
        for i, (kind, idx) in enumerate(dest):
            put(f"y[{idx}] = sez{j}[{i}]" if kind == "y" else f"out_e[b, k, {idx}] = sez{j}[{i}]",
                3)
    for i in range(ny):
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
    if dfree:
        put("drow = distb[k if distb.shape[0] > 1 else 0]", 3)
    for j, (_, srcs, nz, *_rest, bus) in enumerate(inputs):
        for i, src in enumerate(srcs):
            put(f"iew{j}[{i}] = {_src_expr(src)}", 3)
        put(f"inel{j}(tk, Tc, iew{j}, iex{j}, iep{j}, iez{j})", 3)
        for i, kb in enumerate(bus):
            put(f"eb{kb} = iez{j}[{i}]", 3)
            put(f"out_e[b, k, {kb}] = eb{kb}", 3)
    for i in range(n):
        terms = ([(f"bu{i}_{c}", f"u[{j}]") for c, j in enumerate(u_direct)]
                 + [(f"bu{i}_{nud + c}", f"eb{kb}") for c, kb in enumerate(ue_src)]
                 + [(f"bd{i}_{j}", f"drow[{j}]") for j in range(nd)])
        put(f"ud{i} = {_dot(*zip(*terms)) if terms else '0.0'}", 3)
    _substeps(put, n, nf, 3)
    return put.text()


def _compile(source: str, name: str, label: str, lay: ElementLayout, kernel=None):
    forces, inputs, sensors = lay[0], lay[1], lay[2]
    refs = {"_stick_slip": _stick_slip, "_pick": _pick, "measure": measure}
    refs.update({f"force{j}": e[0] for j, e in enumerate(forces)})
    refs.update({f"inel{j}": e[0] for j, e in enumerate(inputs)})
    refs.update({f"senel{j}": e[0] for j, e in enumerate(sensors)})
    if kernel is not None:
        refs["kernel"] = kernel
    used = {k: v for k, v in refs.items() if re.search(rf"\b{k}\(", source)}
    return compile_generated(source, name, used, label, nogil=True)


@functools.lru_cache(maxsize=None)
def _advance_kernel(n: int, forces: tuple):
    """The compiled substep loop for ``n`` states and the force elements ``forces``
    (``(update, np)`` each).

    Generated source (:func:`_advance_source`): the matrices and the state live in
    scalar locals, so the compiler keeps them in registers as it would for a C loop
    over fixed-size arrays; the sums run in the same order as a loop over the entries.
    """
    lay = ElementLayout((forces, (), (), (), 0, 0, (), 0))
    return _compile(_advance_source(int(n), forces), "advance",
                    f"advance n={n} nf={len(forces)}", lay)


@functools.lru_cache(maxsize=None)
def kernels(n: int, nf: int, ny: int, nu: int, nd: int, layout: ElementLayout | None,
            kernel):
    """Compiled closed-loop batch runner for one plant shape and controller kernel.

    Parameters
    ----------
    n, nf, ny : int
        Plant states, force elements and outputs (of the LTI part and of sensor
        elements).
    nu, nd : int
        Controller outputs (limited) and free (disturbance) inputs of the LTI part.
    layout : ElementLayout or None
        The plant's elements; None: ``nf`` Stribeck frictions and nothing else.
    kernel : numba dispatcher
        The controller's kernel (:class:`stagectl.sim.CompiledController`), called
        once per tick.

    Returns
    -------
    numba dispatcher
        ``run_batch(Ad, Bu, Bf, Bdist, C, meas_idx, quant, noise, ulo, uhi, fvel, fr,
        dist, x0, cparams, cstate, ref, nsub, Tc, nu, out_y, out_ym, out_u, out_x,
        eparams, estate, out_e, b0, b1)``: the closed-loop runs ``b0 <= b < b1`` of a
        batch, run ``b`` using index ``b`` of every batched array (index 0 of arrays
        with a leading dimension of 1).  ``Bu`` holds the columns of the LTI inputs the
        controller drives, then those the input elements drive.  Generated source as
        :func:`_advance_kernel`, the state kept in scalars across ticks, the controller
        kernel and the elements' updates called as globals.  Releases the GIL, so
        disjoint ranges of one batch run in parallel threads.  Built once per process
        for each generated source; cached on disk when every function it compiles in
        can be keyed (:mod:`stagectl._numba_cache`: a stagectl function on the source
        of the whole package, another on its file and what it calls), so an edit
        cannot leave stale code.
    """
    if not callable(kernel):
        raise ValueError(f"kernel must be a numba dispatcher (numba.njit), got {kernel!r}")
    lay = ElementLayout.friction_only(nf, ny, nu, nd) if layout is None else layout
    if len(lay[0]) != nf:
        raise ValueError("layout and nf disagree on the force elements")
    return _compile(_run_batch_source(int(n), int(ny), int(nu), int(nd), lay),
                    "run_batch", f"run_batch n={n} nf={nf} ny={ny} nu={nu} nd={nd}", lay,
                    kernel)


def advance(x, ud, Ad, Bf, Cv, W, fr, nsub, f, work, forces=None):
    """``nsub`` substeps from ``x`` (in place) with the held input term ``ud = Bd u``.

    Parameters
    ----------
    x : ndarray
        ``(n,)`` plant state, advanced in place.
    ud : ndarray
        ``(n,)`` held input term ``Bd u`` of the substep.
    Ad, Bf : ndarray
        Substep transition matrix ``(n, n)`` and force input matrix ``(n, nf)``.
    Cv, W : ndarray
        Velocity rows ``(nf, n)`` of ``C`` read by the force elements, ``W = Cv Bf``.
    fr : ndarray
        ``(nf, np)`` force-element parameters (for friction: Fc, Fst, vs).
    nsub : int
        Number of substeps.
    f : ndarray
        ``(nf,)`` forces of the last substep (output).
    work : ndarray
        Scratch space (the generated loop keeps its temporaries in registers and
        leaves it untouched).
    forces : tuple, optional
        ``(update, np)`` per force element; default Stribeck friction for each row of
        ``fr``.
    """
    forces = tuple((stribeck_update, 3) for _ in range(fr.shape[0])) if forces is None else forces
    _advance_kernel(x.shape[0], tuple(forces))(x, ud, Ad, Bf, Cv, W, fr, int(nsub), f, work)
