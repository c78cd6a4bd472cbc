"""The continuous plant of a sampled-data simulation: an LTI part plus plant elements
(:mod:`stagectl.plants.elements`: friction, actuators, sensors), input saturation,
sensor quantisation and noise."""

from __future__ import annotations

from typing import Mapping, Sequence

import control as ct
import numpy as np
import scipy.linalg

from ..errors import StagectlInputError
from ..nonlinear.friction import StribeckFriction
from ..plants.elements import _label, check_elements, element_arrays

__all__ = ["SampledPlant"]


def _index(names: Sequence[str], name: str, what: str) -> int:
    try:
        return list(names).index(name)
    except ValueError:
        raise StagectlInputError(f"unknown {what} '{name}' (have: {', '.join(names)})") from None


class SampledPlant:
    """A continuous plant ready for :func:`stagectl.sim.simulate`.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous-time, strictly proper plant with named inputs, outputs, states.
        Its matrices define a single plant; pass ``A``, ``B``, ``C`` to simulate a
        batch of parameter variants with the same signal names.
    frictions : sequence of StribeckFriction
        Nonlinear forces fed back from velocity outputs into force inputs.  Their
        ``Fc``, ``Fst``, ``vs`` may be arrays of the batch size.
    elements : sequence, optional
        Further plant elements (:mod:`stagectl.plants.elements`), in order: ``"input"``
        elements between the controller and the LTI part (their external inputs become
        the plant's inputs, the LTI inputs they drive are no longer plant inputs),
        ``"force"`` elements like ``frictions``, ``"sensor"`` elements whose outputs
        become plant outputs.  Their ``params``/``state`` may have a batch dimension.
    input_limits : mapping, optional
        ``{input: (lo, hi)}`` saturation applied to controller outputs before the
        zero-order hold and the input elements (e.g. the supply voltage) [input units].
    quantization : mapping, optional
        ``{output: resolution}`` of the measured outputs (encoder counts) [output units].
    noise_std : mapping, optional
        ``{output: std}`` of additive Gaussian measurement noise [output units].
    A, B, C : ndarray, optional
        Batched matrices of shapes ``(nb, n, n)``, ``(nb, n, m)``, ``(nb, p, n)``
        overriding ``sys``'s (a Monte Carlo set of parameter draws) [SI units of ``sys``].
    """

    def __init__(self, sys: ct.StateSpace, *, frictions: Sequence[StribeckFriction] = (),
                 elements: Sequence = (),
                 input_limits: Mapping[str, tuple[float, float]] | None = None,
                 quantization: Mapping[str, float] | None = None,
                 noise_std: Mapping[str, float] | None = None,
                 A=None, B=None, C=None):
        if not isinstance(sys, ct.StateSpace) or not ct.isctime(sys, strict=True):
            raise StagectlInputError("SampledPlant needs a continuous-time control.StateSpace")
        if np.any(np.asarray(sys.D) != 0):
            raise StagectlInputError("SampledPlant needs a strictly proper plant (D = 0)")
        self.sys = sys
        self.state_names = list(sys.state_labels)
        self.lti_input_names = list(sys.input_labels)
        self.lti_output_names = list(sys.output_labels)
        n, m, p = sys.nstates, sys.ninputs, sys.noutputs
        self.A = np.asarray(sys.A if A is None else A, dtype=float).reshape(-1, n, n)
        self.B = np.asarray(sys.B if B is None else B, dtype=float).reshape(-1, n, m)
        self.C = np.asarray(sys.C if C is None else C, dtype=float).reshape(-1, p, n)
        sizes = {a.shape[0] for a in (self.A, self.B, self.C)} - {1}
        if len(sizes) > 1:
            raise StagectlInputError(f"batched A, B, C disagree on the batch size: {sizes}")
        self.elements = list(frictions) + list(elements)
        check_elements(self.elements, self.lti_input_names, self.lti_output_names)
        #: the force elements (friction), in order
        self.frictions = [e for e in self.elements if e.placement == "force"]
        self.input_elements = [e for e in self.elements if e.placement == "input"]
        self.sensor_elements = [e for e in self.elements if e.placement == "sensor"]
        for e in self.elements:
            pa, xa = element_arrays(e)
            sizes |= {pa.shape[0], xa.shape[0]} - {1}
        if len(sizes) > 1:
            raise StagectlInputError(f"batched parameters disagree on the batch size: {sizes}")
        self.batch_size = sizes.pop() if sizes else 1
        self._wire_inputs()
        self.output_names = self.lti_output_names + [
            s for e in self.sensor_elements for s in e.outputs]
        forced = [e.outputs[0] for e in self.frictions]
        clash = set(forced) & set(self.element_driven)
        if clash or len(set(forced)) != len(forced):
            raise StagectlInputError(f"plant input(s) {sorted(clash) or forced} driven twice "
                                     "(a force element and another element)")
        self.input_limits = dict(input_limits or {})
        for name, (lo, hi) in self.input_limits.items():
            _index(self.input_names, name, "limited input")
            if not lo < hi:
                raise StagectlInputError(f"input limit of '{name}': {lo} >= {hi}")
        self.quantization = dict(quantization or {})
        self.noise_std = dict(noise_std or {})
        for name, v in {**self.quantization, **self.noise_std}.items():
            _index(self.output_names, name, "measured output")
            if not (np.isfinite(v) and v >= 0):
                raise StagectlInputError(f"quantisation/noise of '{name}' must be >= 0, got {v}")

    def _wire_inputs(self) -> None:
        """Plant inputs from the input elements' wiring (see ``elements``)."""
        written: list[str] = []
        external: list[str] = []
        for e in self.input_elements:
            for s in e.inputs:
                if s in self.lti_input_names:
                    raise StagectlInputError(
                        f"{_label(e)}: input '{s}' is an input of the LTI part; an "
                        "input element reads a new plant input or an earlier element's output")
                if s not in written and s not in external:
                    later = [_label(f) for f in self.input_elements
                             if s in list(f.outputs) + list(getattr(f, "signals", ()))]
                    if later:
                        raise StagectlInputError(f"{_label(e)}: input '{s}' is "
                                                 f"written by a later element ({later[0]}); "
                                                 "order the elements along the chain")
                    external.append(s)
            written += list(e.outputs) + list(getattr(e, "signals", ()))
        read = {s for e in self.input_elements for s in e.inputs}
        for e in self.input_elements:
            for s in e.outputs:
                if s not in self.lti_input_names and s not in read:
                    raise StagectlInputError(
                        f"{_label(e)}: output '{s}' drives nothing (not an input "
                        f"of the LTI part ({', '.join(self.lti_input_names)}) nor of a later "
                        "element)")
        #: LTI inputs driven by input elements, in order
        self.element_driven = [s for e in self.input_elements for s in e.outputs
                               if s in self.lti_input_names]
        self.input_names = [s for s in self.lti_input_names
                            if s not in self.element_driven] + external

    def __repr__(self) -> str:
        els = ", ".join(str(getattr(e, "name", type(e).__name__)) for e in self.elements)
        batch = f", batch of {self.batch_size}" if self.batch_size > 1 else ""
        return (f"SampledPlant({self.nstates} states{batch}; inputs "
                f"{', '.join(self.input_names) or '-'}; outputs {', '.join(self.output_names)}"
                f"; elements: {els or 'none'})")

    @property
    def nstates(self) -> int:
        return len(self.state_names)

    def lti_input_index(self, name: str) -> int:
        """Index of ``name`` among the LTI part's inputs (columns of ``B``).

        Parameters
        ----------
        name : str
            Input signal name of the LTI part.
        """
        return _index(self.lti_input_names, name, "LTI input")

    def lti_output_index(self, name: str) -> int:
        """Index of ``name`` among the LTI part's outputs (rows of ``C``).

        Parameters
        ----------
        name : str
            Output signal name of the LTI part.
        """
        return _index(self.lti_output_names, name, "LTI output")

    def input_index(self, name: str) -> int:
        """Index of the plant input ``name``.

        Parameters
        ----------
        name : str
            Input signal name.

        Returns
        -------
        int
        """
        return _index(self.input_names, name, "plant input")

    def output_index(self, name: str) -> int:
        """Index of the plant output ``name``.

        Parameters
        ----------
        name : str
            Output signal name.

        Returns
        -------
        int
        """
        return _index(self.output_names, name, "plant output")

    def discretize(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        """Exact zero-order-hold discretisation over ``h`` seconds.

        Returns ``(Ad, Bd)`` of shapes ``(nb, n, n)`` and ``(nb, n, m)``, from the
        matrix exponential of ``[[A, B], [0, 0]] h`` (batched).  Remembered per ``h``
        (the plant's matrices are not meant to change after construction).

        Parameters
        ----------
        h : float
            Substep [s].
        """
        cache = self.__dict__.setdefault("_discretized", {})
        if h in cache:
            return cache[h]
        nb = max(self.A.shape[0], self.B.shape[0])
        n, m = self.A.shape[1], self.B.shape[2]
        M = np.zeros((nb, n + m, n + m))
        M[:, :n, :n] = self.A
        M[:, :n, n:] = self.B
        E = scipy.linalg.expm(M * h)
        out = (np.ascontiguousarray(E[:, :n, :n]), np.ascontiguousarray(E[:, :n, n:]))
        for a in out:
            a.setflags(write=False)
        cache[h] = out
        return out

    def friction_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Force-element parameters ``(nb or 1, nf, np)`` (for friction: Fc, Fst, vs), the
        LTI input index of each force and the LTI output index of each velocity.

        Remembered (read-only arrays), like :meth:`discretize`."""
        cached = self.__dict__.get("_friction_arrays")
        if cached is not None:
            return cached
        nf = len(self.frictions)
        rows = [element_arrays(f)[0] for f in self.frictions]
        nb = max((r.shape[0] for r in rows), default=1)
        npar = max((r.shape[1] for r in rows), default=3)
        fr = np.zeros((nb, nf, npar))
        for j, r in enumerate(rows):
            fr[:, j, :r.shape[1]] = np.broadcast_to(r, (nb, r.shape[1]))
        fin = np.array([self.lti_input_index(f.outputs[0]) for f in self.frictions],
                       dtype=np.int64)
        fvel = np.array([self.lti_output_index(f.inputs[0]) for f in self.frictions],
                        dtype=np.int64)
        for a in (fr, fin, fvel):
            a.setflags(write=False)
        self._friction_arrays = (fr, fin, fvel)
        return fr, fin, fvel
