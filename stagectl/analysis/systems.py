"""Plants and loop blocks that python-control's own tools accept by name.

python-control names derived systems with a ``$`` suffix (``P[...]`` gives
``name$indexed``, ``c2d`` gives ``name$sampled``).  Plot titles are built from the
system names and matplotlib parses text between two ``$`` as mathtext, so
``ct.bode_plot([Px[..], Py[..]])`` fails with ``ParseFatalException: Double
subscript``, and an interconnect that refers to systems by name cannot spell the
``$``.  The helpers here keep every signal name and give clean system names:

- :func:`subsystem` -- ``sys[outputs, inputs]`` named ``<name>_<out>_<in>``, without
  the states the selected outputs cannot see (so the velocity subsystem of a VCM axis
  loses the position integrator and ``ct.dcgain`` is finite);
- :func:`sampled` -- ``ct.c2d`` with the signal names and ``<name>_d``;
- :func:`lift` -- a discrete system whose input is held for ``n`` samples, seen every
  ``n`` samples (the exact slow-rate model of a fast inner loop);
- :func:`upsample` -- a slow discrete system running inside a fast loop, in the
  frequency-response (fundamental component) form ``G(z^n) (1 + ... + z^-(n-1))/n``;
- :func:`delay` -- ``n`` samples of pure delay on one signal.

Examples
--------
>>> import control as ct
>>> from stagectl.stages.vcm_xy.params import load_vcm
>>> from stagectl.stages.vcm_xy.plants import vcm_axis_with_drive
>>> P = vcm_axis_with_drive(load_vcm()[0], "x")
>>> G = subsystem(P, "vel_table", "u_cmd")
>>> G.name, G.nstates          # the position integrator is gone
('vcm_x_drive_vel_table_u_cmd', 5)
>>> round(float(ct.dcgain(G)), 5)     # 1 / (KB + Rm mu / KF) with Ks = 1 [m/(V s)]
0.0072
>>> sampled(P, 1e-4).name
'vcm_x_drive_d'
"""

from __future__ import annotations

import control as ct
import numpy as np

from ..errors import StagectlInputError

__all__ = ["subsystem", "sampled", "lift", "upsample", "delay", "rename", "clean_name"]


def clean_name(name: str | None) -> str:
    """``name`` with python-control's ``$`` suffixes turned into ``_``.

    Parameters
    ----------
    name : str or None
        A system name (None gives ``"sys"``).

    Examples
    --------
    >>> clean_name("vcm_x_drive$sampled")
    'vcm_x_drive_sampled'
    """
    return "sys" if not name else str(name).replace("$", "_")


def _labels(sys, which: str, names) -> list[str]:
    have = list(getattr(sys, f"{which}_labels"))
    names = [names] if isinstance(names, str) else list(names)
    for n in names:
        if n not in have:
            raise StagectlInputError(f"{clean_name(sys.name)} has no {which} '{n}' "
                                     f"(have: {', '.join(have)})")
    return names


def _seen_states(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """States that reach the outputs through the structure of (A, C)."""
    seen = np.any(C != 0, axis=0)
    while True:
        more = seen | np.any(A[seen, :] != 0, axis=0)
        if np.array_equal(more, seen):
            return seen
        seen = more


def subsystem(sys: ct.StateSpace, outputs, inputs, *, name: str | None = None,
              prune: bool = True) -> ct.StateSpace:
    """The part of ``sys`` from ``inputs`` to ``outputs``, named cleanly.

    Parameters
    ----------
    sys : control.StateSpace
        A system with named signals.
    outputs, inputs : str or sequence of str
        Output and input names to keep (in this order).
    name : str, optional
        Name of the result; default ``<sys>_<outputs>_<inputs>``.
    prune : bool
        Remove the states the kept outputs cannot see (structurally: no path from
        the state to the outputs through ``A`` and ``C``).  The position integrator
        of a VCM axis is such a state for the velocity outputs; without it
        ``control.dcgain`` of the velocity subsystem is finite instead of ``nan``.

    Returns
    -------
    control.StateSpace
        Same timebase, signal and (kept) state names as ``sys``.
    """
    if not isinstance(sys, ct.StateSpace):
        raise StagectlInputError("subsystem needs a control.StateSpace")
    outs, ins = _labels(sys, "output", outputs), _labels(sys, "input", inputs)
    io_ = [sys.output_labels.index(o) for o in outs]
    ii = [sys.input_labels.index(i) for i in ins]
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    C, B, D = C[io_, :], B[:, ii], D[np.ix_(io_, ii)]
    keep = _seen_states(A, C) if prune else np.ones(A.shape[0], dtype=bool)
    states = [s for s, k in zip(sys.state_labels, keep) if k]
    if name is None:
        name = f"{clean_name(sys.name)}_{'_'.join(outs)}_{'_'.join(ins)}"
    return ct.ss(A[np.ix_(keep, keep)], B[keep], C[:, keep], D, sys.dt,
                 inputs=ins, outputs=outs, states=states or None, name=name)


def rename(sys: ct.StateSpace, *, name: str | None = None, inputs: dict | None = None,
           outputs: dict | None = None) -> ct.StateSpace:
    """A copy of ``sys`` with some signals renamed (``{old: new}``) and a new name.

    Parameters
    ----------
    sys : control.StateSpace
        The system.
    name : str, optional
        New system name (default: the cleaned old one).
    inputs, outputs : dict, optional
        ``{old_name: new_name}`` for the signals to rename.
    """
    inputs, outputs = dict(inputs or {}), dict(outputs or {})
    _labels(sys, "input", list(inputs))
    _labels(sys, "output", list(outputs))
    return ct.ss(sys.A, sys.B, sys.C, sys.D, sys.dt,
                 inputs=[inputs.get(s, s) for s in sys.input_labels],
                 outputs=[outputs.get(s, s) for s in sys.output_labels],
                 states=list(sys.state_labels) or None,
                 name=name if name is not None else clean_name(sys.name))


def sampled(sys: ct.StateSpace, dt: float, *, method: str = "zoh",
            name: str | None = None) -> ct.StateSpace:
    """``control.c2d`` keeping the signal and state names, named ``<name>_d``.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous-time system.
    dt : float
        Sample period [s].
    method : str
        Discretisation method of ``control.c2d`` (default zero-order hold: the
        exact model of a plant behind a held input, sampled at the ticks).
    name : str, optional
        Name of the result.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise StagectlInputError(f"sample period dt={dt} must be > 0")
    if not ct.isctime(sys, strict=True):
        raise StagectlInputError(f"{clean_name(sys.name)} is not a continuous-time system")
    d = ct.c2d(ct.ss(sys), dt, method=method)
    return ct.ss(d.A, d.B, d.C, d.D, dt, inputs=list(sys.input_labels),
                 outputs=list(sys.output_labels), states=list(sys.state_labels) or None,
                 name=name or f"{clean_name(sys.name)}_d")


def lift(sys: ct.StateSpace, n: int, *, name: str | None = None) -> ct.StateSpace:
    """Slow-rate model of a discrete system whose inputs are held for ``n`` samples
    and whose outputs are read at the first sample of each slow period.

    ``x[k+n] = A^n x[k] + (A^(n-1) + ... + I) B u``, ``y = C x[k] + D u``: exact for
    an input that changes only every ``n`` samples (a slow outer loop commanding a
    fast inner loop).

    Parameters
    ----------
    sys : control.StateSpace
        Discrete-time system at the fast period ``dt``.
    n : int
        Samples per slow period.
    name : str, optional
        Name of the result (default ``<name>_lifted``).

    Returns
    -------
    control.StateSpace
        At period ``n * dt``, with the signal and state names of ``sys``.
    """
    n = int(n)
    if n < 1 or not ct.isdtime(sys, strict=True):
        raise StagectlInputError("lift needs a discrete-time system and n >= 1")
    A = np.asarray(sys.A, dtype=float)
    An = np.eye(A.shape[0])
    S = np.zeros_like(An)
    for _ in range(n):
        S = S + An
        An = A @ An
    return ct.ss(An, S @ sys.B, sys.C, sys.D, n * sys.dt, inputs=list(sys.input_labels),
                 outputs=list(sys.output_labels), states=list(sys.state_labels) or None,
                 name=name or f"{clean_name(sys.name)}_lifted")


def upsample(sys: ct.StateSpace, n: int, *, hold: bool = True,
             name: str | None = None) -> ct.StateSpace:
    """A slow discrete system as seen from a loop ``n`` times faster.

    The slow system samples its inputs every ``n`` fast samples and holds its output
    for ``n`` samples.  This periodic operation is replaced by its fundamental
    (non-aliased) frequency response: ``G(z^n)`` times the hold's average
    ``(1 + z^-1 + ... + z^-(n-1)) / n`` -- exact for the part of a fast signal at the
    excitation frequency, the aliases at ``k/(n dt) +- f`` being dropped.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete system at the slow period ``n * dt``.
    n : int
        Rate ratio.
    hold : bool
        Include the hold's average (True, for a zero-order-held output).
    name : str, optional
        Name of the result.

    Returns
    -------
    control.StateSpace
        At period ``sys.dt / n``, same signal names.
    """
    n = int(n)
    if n < 1 or not ct.isdtime(sys, strict=True):
        raise StagectlInputError("upsample needs a discrete-time system and n >= 1")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    ns, m = B.shape
    dt = sys.dt / n
    # G(z^n): state [xi_k, xi_{k+1}, ..., xi_{k+n-1}], xi_{k+n} = A xi_k + B u_k
    N = n * ns
    Au = np.zeros((N, N))
    Bu = np.zeros((N, m))
    for j in range(n - 1):
        Au[j * ns:(j + 1) * ns, (j + 1) * ns:(j + 2) * ns] = np.eye(ns)
    Au[(n - 1) * ns:, :ns] = A
    Bu[(n - 1) * ns:, :] = B
    Cu = np.zeros((C.shape[0], N))
    Cu[:, :ns] = C
    G = ct.ss(Au, Bu, Cu, D, dt) if ns else ct.ss([], [], [], D, dt)
    if hold and n > 1:
        # moving average (u[k] + u[k-1] + ... + u[k-n+1]) / n on each output
        p = C.shape[0]
        k = n - 1
        Aa = np.eye(k, k=-1)
        Ba = np.zeros((k, 1))
        Ba[0, 0] = 1.0
        avg = ct.ss(Aa, Ba, np.full((1, k), 1.0 / n), [[1.0 / n]], dt)
        H = ct.append(*([avg] * p)) if p > 1 else avg
        G = ct.series(G, H)
    return ct.ss(G.A, G.B, G.C, G.D, dt, inputs=list(sys.input_labels),
                 outputs=list(sys.output_labels), name=name or f"{clean_name(sys.name)}_fast")


def delay(signal_in: str, signal_out: str, n: int, dt: float, *,
          name: str | None = None) -> ct.StateSpace:
    """``n`` samples of delay from ``signal_in`` to ``signal_out`` (a computation delay).

    Parameters
    ----------
    signal_in, signal_out : str
        Signal names.
    n : int
        Delay in samples (0: a unit gain).
    dt : float
        Sample period [s].
    name : str, optional
        System name.
    """
    n = int(n)
    if n < 0:
        raise StagectlInputError(f"delay of {n} samples must be >= 0")
    if n == 0:
        return ct.ss([], [], [], [[1.0]], dt, inputs=[signal_in], outputs=[signal_out],
                     name=name or f"delay_{signal_out}")
    A = np.eye(n, k=-1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = np.zeros((1, n))
    C[0, -1] = 1.0
    return ct.ss(A, B, C, [[0.0]], dt, inputs=[signal_in], outputs=[signal_out],
                 states=[f"{signal_out}_z{k + 1}" for k in range(n)],
                 name=name or f"delay_{signal_out}")

