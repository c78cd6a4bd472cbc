r"""The plant-element contract: nonlinear physics the compiled simulation loop runs.

A :class:`stagectl.sim.SampledPlant` is a continuous LTI part (``control.StateSpace``)
plus a list of plant elements.  A plant element is a small nonlinear (and possibly
dynamic) block at a fixed place in the loop; :func:`stagectl.sim.simulate` runs it
inside its compiled loop (and the same compiled function in its Python loop), so the
controller sees only the sensor.  python-control's ``NonlinearIOSystem`` documents its
update function the same way; an element is any object with these members:

``placement`` : {"input", "force", "sensor"}
    Where the element sits, and so when it runs:

    ``"input"``
        Between the controller and the LTI part (drive amplifiers, hysteresis, creep,
        deadzone, backlash).  Runs once per controller tick, after the controller and
        the plant's input limits and before the zero-order hold; its outputs are held
        over the tick.  Its ``inputs`` are plant inputs the controller drives (new
        names such as ``"u_x"``) or outputs of input elements earlier in the plant's
        list (a chain: amplifier -> hysteresis -> creep); its ``outputs`` are inputs
        of the LTI part (``"d_x"``) or of later input elements.
    ``"force"``
        A state-dependent force fed back from a velocity output of the LTI part into
        one of its force inputs, held over each plant substep (friction).  One input
        (the velocity output) and one output (the force input); no state.  Forces
        are set-valued at rest: the element gives the sliding force and the largest
        force it can hold, and the simulator's time-stepping rule picks stick or slip
        (see :mod:`stagectl.sim._kernel`).
    ``"sensor"``
        Between the LTI part's outputs and the controller (sensor dynamics, a
        nonlinear gauge, backlash in a measuring chain).  Runs once per tick before
        the measurement; its ``inputs`` are outputs of the LTI part (or of earlier
        sensor elements), its ``outputs`` are new plant outputs the controller may
        measure (the plant's quantisation and noise apply after it).

``inputs``, ``outputs`` : sequence of str
    Names of the signals it reads (in the order of ``w``) and writes (first entries
    of ``z``), as above.
``signals`` : sequence of str
    Extra internal signals it reports after its outputs (``"input"`` and ``"sensor"``
    elements; e.g. the amplifier voltage), recorded in the result's ``signals``.
    Every name an element writes is unique in the plant.
``nstates`` : int
    Size of its state ``x`` (0 for a static element; always 0 for ``"force"``).
``params`` : ndarray, shape ``(np,)`` or ``(nb, np)``
    Its parameters in the layout its update function reads, float; a leading batch
    dimension gives one row per run of a batch (broadcast against the plant's).
``state`` : ndarray, shape ``(nstates,)`` or ``(nb, nstates)``
    Initial state of every run (copied; the element object is never changed).
``dt`` : float or None
    The controller tick the parameters were computed for (a zero-order-hold
    discretisation, a rate over one sample); :func:`stagectl.sim.simulate` refuses a
    controller of another ``dt``.  None: any tick.
``update`` : numba-compiled function (a ``numba.njit`` dispatcher)
    The law, with a fixed signature per placement:

    ``"input"`` and ``"sensor"``: ``update(t, dt, w, x, p, z) -> None``
        One tick at time ``t`` [s] of length ``dt`` [s]: reads the inputs ``w``
        (``(len(inputs),)`` float array) and the state ``x`` (``(nstates,)``, updated
        in place), the parameters ``p`` (``(np,)``) and writes ``z``
        (``(len(outputs) + len(signals),)``): the outputs held over the tick, then the
        signals.  Write every entry of ``z``.
    ``"force"``: ``update(v0, p) -> (f_slide, f_hold)``
        At the start-of-substep velocity ``v0`` [m/s]: the force if the body keeps
        sliding and the largest force it can hold at rest [N].  ``p`` is a tuple of
        the ``np`` parameters (scalars in registers on the substep path).  A body
        with ``|v0| <=`` :data:`V_STICK` counts as at rest (``f_slide`` is then not
        used; return 0.0).

:func:`check_element` checks these members with clear errors (it compiles and calls
the update function once on zeros, so a wrong signature is found before a run);
:class:`PlantElement` makes an element of a compiled function.

Examples
--------
A deadzone of half-width 0.5 V between a voltage command and a drive input:

>>> import numpy as np
>>> from numba import njit
>>> @njit
... def deadzone(t, dt, w, x, p, z):
...     v = w[0]
...     z[0] = v - p[0] if v > p[0] else (v + p[0] if v < -p[0] else 0.0)
>>> dz = PlantElement(deadzone, "input", inputs=["u"], outputs=["U"], params=[0.5])
>>> check_element(dz)
>>> dz
PlantElement(deadzone, input: u -> U, 0 states, 1 params)
"""

from __future__ import annotations

import inspect
import math
from typing import Sequence

import numpy as np

from ..errors import StagectlInputError

__all__ = ["PlantElement", "check_element", "check_elements", "PLACEMENTS", "V_STICK",
           "element_arrays"]

#: where an element may sit (see the module text)
PLACEMENTS = ("input", "force", "sensor")

#: speed below which a body counts as at rest [m/s]
V_STICK = 1e-9

_SIGNATURES = {"input": ("t", "dt", "w", "x", "p", "z"), "sensor": ("t", "dt", "w", "x", "p", "z"),
               "force": ("v0", "p")}


class PlantElement:
    """A plant element made of a compiled update function (see the module text).

    Parameters
    ----------
    update : numba dispatcher or function
        The law, ``update(t, dt, w, x, p, z)`` (``"input"``, ``"sensor"``) or
        ``update(v0, p) -> (f_slide, f_hold)`` (``"force"``); a plain Python function is
        compiled with ``numba.njit``.
    placement : {"input", "force", "sensor"}
        Where it sits in the loop.
    inputs, outputs : sequence of str
        Signals it reads and writes.
    signals : sequence of str
        Extra reported signals after the outputs (``"input"``, ``"sensor"``).
    nstates : int
        State size (None: the length of ``state``, else 0).
    params : array_like
        ``(np,)`` or batched ``(nb, np)`` parameters [the update's layout].
    state : array_like, optional
        ``(nstates,)`` or ``(nb, nstates)`` initial state (default zeros) [the update's
        layout].
    dt : float, optional
        Controller tick the parameters were made for [s] (None: any).
    name : str, optional
        Label in errors and ``repr`` (default: the update function's name).
    """

    def __init__(self, update, placement: str, *, inputs: Sequence[str],
                 outputs: Sequence[str], signals: Sequence[str] = (),
                 nstates: int | None = None, params=(), state=None,
                 dt: float | None = None, name: str | None = None):
        if not hasattr(update, "py_func") and callable(update):
            from numba import njit
            update = njit(update)
        self.update = update
        self.placement = placement
        self.inputs = list(inputs)
        self.outputs = list(outputs)
        self.signals = list(signals)
        self.params = np.array(params, dtype=float)
        if state is None:
            self.nstates = 0 if nstates is None else nstates
            n = self.nstates if isinstance(self.nstates, (int, np.integer)) else 0
            self.state = np.zeros(max(int(n), 0))
        else:
            self.state = np.array(state, dtype=float)
            self.nstates = self.state.shape[-1] if nstates is None else nstates
        self.dt = dt
        self.name = name or getattr(getattr(update, "py_func", update), "__name__", "element")

    def __repr__(self) -> str:
        return (f"PlantElement({self.name}, {self.placement}: {', '.join(self.inputs)} -> "
                f"{', '.join(self.outputs)}, {self.nstates} states, "
                f"{np.shape(self.params)[-1] if np.ndim(self.params) else 0} params)")


def _label(el) -> str:
    name = getattr(el, "name", None) or type(el).__name__
    return f"plant element {name}"


def _names(el, attr: str, required: bool = True) -> list[str]:
    names = getattr(el, attr, None if required else ())
    if names is None:
        raise StagectlInputError(f"{_label(el)}: missing '{attr}'")
    if isinstance(names, str) or not all(isinstance(s, str) for s in names):
        raise StagectlInputError(f"{_label(el)}: '{attr}' must be a sequence of signal "
                                 f"names, got {names!r}")
    return list(names)


def _rows(a, width: int, what: str, el) -> np.ndarray:
    """``a`` as a float ``(nb, width)`` array, or an error naming ``what``."""
    try:
        a = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise StagectlInputError(f"{_label(el)}: '{what}' must be a float array") from None
    if a.ndim == 0 or a.ndim > 2 or a.shape[-1] != width:
        raise StagectlInputError(f"{_label(el)}: '{what}' has shape {a.shape}, expected "
                                 f"({width},) or (nb, {width})")
    if not np.all(np.isfinite(a)):
        raise StagectlInputError(f"{_label(el)}: '{what}' holds NaN or infinite values")
    return a.reshape(-1, width)


def element_arrays(el) -> tuple[np.ndarray, np.ndarray]:
    """Parameters ``(nb or 1, np)`` and initial state ``(nb or 1, nstates)`` of ``el``.

    Parameters
    ----------
    el : object
        A plant element (checked by :func:`check_element`).
    """
    p = np.asarray(el.params, dtype=float)
    p = p.reshape(-1, p.shape[-1] if p.ndim else 0) if p.size else np.zeros((1, 0))
    ns = int(el.nstates)
    x = np.asarray(getattr(el, "state", np.zeros(ns)), dtype=float)
    x = x.reshape(-1, ns) if ns else np.zeros((1, 0))
    return p, x


def check_element(el) -> None:
    """Check ``el`` against the plant-element contract, with clear errors.

    Checks the placement, the signal names, the state size and shape of ``state``
    and ``params``, ``dt``, and the update function: its signature, that it stays
    within its arrays (one call in Python on zero inputs, where indexing is checked)
    and that it compiles and runs (one compiled call).

    Parameters
    ----------
    el : object
        The element to check.

    Raises
    ------
    StagectlInputError
        Naming the element and the member that is missing or wrong.
    """
    label = _label(el)
    placement = getattr(el, "placement", None)
    if placement not in PLACEMENTS:
        raise StagectlInputError(f"{label}: placement {placement!r} is not one of "
                                 f"{', '.join(PLACEMENTS)}")
    ins, outs = _names(el, "inputs"), _names(el, "outputs")
    sigs = _names(el, "signals", required=False)
    if not ins or not outs:
        raise StagectlInputError(f"{label}: needs at least one input and one output "
                                 f"(inputs={ins}, outputs={outs})")
    written = outs + sigs
    dup = sorted({s for s in written if written.count(s) > 1} | (set(ins) & set(written)))
    if dup:
        raise StagectlInputError(f"{label}: signal names used twice: {', '.join(dup)}")
    ns = getattr(el, "nstates", None)
    if not isinstance(ns, (int, np.integer)) or isinstance(ns, bool) or ns < 0:
        raise StagectlInputError(f"{label}: nstates = {ns!r} must be a whole number >= 0")
    params = getattr(el, "params", None)
    if params is None:
        raise StagectlInputError(f"{label}: missing 'params' (an array, possibly empty)")
    p = np.asarray(params, dtype=float)
    npar = p.shape[-1] if p.ndim else 0
    if p.ndim == 0 and p.size:
        raise StagectlInputError(f"{label}: 'params' must be an array of shape (np,) or "
                                 f"(nb, np), got a scalar")
    p = _rows(p, npar, "params", el) if p.size else np.zeros((1, npar))
    x = getattr(el, "state", None)
    x = np.zeros(int(ns)) if x is None else x
    x = _rows(x, int(ns), "state", el) if int(ns) else np.zeros((1, 0))
    if np.size(getattr(el, "state", [])) and int(ns) == 0:
        raise StagectlInputError(f"{label}: 'state' has {np.size(el.state)} entries but "
                                 f"nstates = 0")
    dt = getattr(el, "dt", None)
    if dt is not None and not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt)
                               and dt > 0):
        raise StagectlInputError(f"{label}: dt = {dt!r} must be a tick in s > 0 (or None)")
    if placement == "force":
        if len(ins) != 1 or len(outs) != 1 or sigs:
            raise StagectlInputError(f"{label}: a force element reads one velocity output "
                                     f"and writes one force input (inputs={ins}, "
                                     f"outputs={outs}, signals={sigs})")
        if int(ns):
            raise StagectlInputError(f"{label}: a force element has no state "
                                     f"(nstates = {ns}); put dynamics in an input element")
    _check_update(el, placement, p[0], x[0], len(ins), len(written))


def _check_update(el, placement: str, p: np.ndarray, x: np.ndarray, nin: int, nz: int):
    label = _label(el)
    fn = getattr(el, "update", None)
    if fn is None or not callable(fn):
        raise StagectlInputError(f"{label}: missing 'update' (a numba-compiled function)")
    if not hasattr(fn, "py_func"):
        raise StagectlInputError(f"{label}: 'update' must be numba-compiled "
                                 f"(decorate it with numba.njit), got {fn!r}")
    want = _SIGNATURES[placement]
    try:
        got = tuple(inspect.signature(fn.py_func).parameters)
    except (TypeError, ValueError):
        got = ()
    if len(got) != len(want):
        raise StagectlInputError(f"{label}: update{tuple(got)} has the wrong signature; a "
                                 f"{placement} element's is update({', '.join(want)})")
    sizes = (f"{len(p)} params, {len(x)} states, {nin} inputs, {nz} outputs+signals")
    try:                               # in Python first: indexing is checked there
        if placement == "force":
            fn.py_func(0.0, tuple(float(v) for v in p))
        else:
            fn.py_func(0.0, 1.0, np.zeros(nin), x.copy(), p.copy(), np.zeros(nz))
    except IndexError as exc:
        raise StagectlInputError(f"{label}: update reads or writes beyond its arrays "
                                 f"({exc}) with {sizes}: check nstates, params, inputs, "
                                 "outputs and signals") from None
    except Exception:                  # left to the compiled call below to report
        pass
    try:
        if placement == "force":
            r = fn(0.0, tuple(float(v) for v in p))
            ok = isinstance(r, tuple) and len(r) == 2 and all(
                isinstance(v, (float, np.floating)) for v in r)
            if not ok:
                raise StagectlInputError(f"{label}: update(v0, p) must return "
                                         f"(f_slide, f_hold) as two floats, got {r!r}")
        else:
            z = np.zeros(nz)
            fn(0.0, 1.0, np.zeros(nin), x.copy(), p.copy(), z)
    except StagectlInputError:
        raise
    except Exception as exc:                       # numba typing errors, index errors
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise StagectlInputError(f"{label}: update({', '.join(want)}) failed on zeros with "
                                 f"{sizes}: {first}") from None


def check_elements(elements, lti_inputs: Sequence[str], lti_outputs: Sequence[str]) -> None:
    """Check each element and their wiring to the LTI part of a plant.

    Force elements read an LTI output and write an LTI input; input elements read
    plant inputs (new names or earlier input elements' outputs) and write LTI inputs
    or later elements' inputs; sensor elements read LTI outputs (or earlier sensor
    outputs) and write new outputs.  No signal is written twice.

    Parameters
    ----------
    elements : sequence
        The plant's elements, in order.
    lti_inputs, lti_outputs : sequence of str
        Input and output names of the LTI part.

    Raises
    ------
    StagectlInputError
        Naming the element and the signal.
    """
    written: dict[str, str] = {}
    sensor_out: set[str] = set()
    lti_in, lti_out = list(lti_inputs), list(lti_outputs)
    for el in elements:
        check_element(el)
        label = _label(el)
        for s in list(el.outputs) + list(getattr(el, "signals", ())):
            if s in written:
                raise StagectlInputError(f"{label}: '{s}' is already written by {written[s]}")
            written[s] = label
        if el.placement == "force":
            if el.inputs[0] not in lti_out:
                raise StagectlInputError(f"{label}: unknown velocity output '{el.inputs[0]}' "
                                         f"(LTI outputs: {', '.join(lti_out)})")
            if el.outputs[0] not in lti_in:
                raise StagectlInputError(f"{label}: unknown force input '{el.outputs[0]}' "
                                         f"(LTI inputs: {', '.join(lti_in)})")
        elif el.placement == "sensor":
            for s in el.inputs:
                if s not in lti_out and s not in sensor_out:
                    raise StagectlInputError(f"{label}: unknown signal '{s}' (an output of "
                                             f"the LTI part or of an earlier sensor element: "
                                             f"{', '.join(lti_out + sorted(sensor_out))})")
            for s in el.outputs:
                if s in lti_out:
                    raise StagectlInputError(f"{label}: output '{s}' is already an output "
                                             "of the LTI part; name the sensed signal anew")
            sensor_out |= set(el.outputs)
        else:
            for s in el.inputs:
                if s in lti_out:
                    raise StagectlInputError(f"{label}: input '{s}' is a plant output; an "
                                             "input element reads plant inputs")
