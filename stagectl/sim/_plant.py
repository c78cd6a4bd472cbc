"""The continuous plant of a sampled-data simulation: an LTI part plus nonlinear
elements (friction, input saturation, sensor quantisation and noise)."""

from __future__ import annotations

from typing import Mapping, Sequence

import control as ct
import numpy as np
import scipy.linalg

from ..errors import StagectlInputError
from ..nonlinear.friction import StribeckFriction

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
    input_limits : mapping, optional
        ``{input: (lo, hi)}`` saturation applied to controller outputs before the
        zero-order hold (e.g. the supply voltage) [input units].
    quantization : mapping, optional
        ``{output: resolution}`` of the measured outputs (encoder counts) [output units].
    noise_std : mapping, optional
        ``{output: std}`` of additive Gaussian measurement noise [output units].
    A, B, C : ndarray, optional
        Batched matrices of shapes ``(nb, n, n)``, ``(nb, n, m)``, ``(nb, p, n)``
        overriding ``sys``'s (a Monte Carlo set of parameter draws) [SI units of ``sys``].
    """

    def __init__(self, sys: ct.StateSpace, *, frictions: Sequence[StribeckFriction] = (),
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
        self.input_names = list(sys.input_labels)
        self.output_names = list(sys.output_labels)
        n, m, p = sys.nstates, sys.ninputs, sys.noutputs
        self.A = np.asarray(sys.A if A is None else A, dtype=float).reshape(-1, n, n)
        self.B = np.asarray(sys.B if B is None else B, dtype=float).reshape(-1, n, m)
        self.C = np.asarray(sys.C if C is None else C, dtype=float).reshape(-1, p, n)
        sizes = {a.shape[0] for a in (self.A, self.B, self.C)} - {1}
        if len(sizes) > 1:
            raise StagectlInputError(f"batched A, B, C disagree on the batch size: {sizes}")
        self.frictions = list(frictions)
        for f in self.frictions:
            _index(self.output_names, f.velocity_output, "friction velocity output")
            _index(self.input_names, f.force_input, "friction force input")
            sizes |= {np.size(getattr(f, k)) for k in ("Fc", "Fst", "vs")} - {1}
        if len(sizes) > 1:
            raise StagectlInputError(f"batched parameters disagree on the batch size: {sizes}")
        self.batch_size = sizes.pop() if sizes else 1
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

    @property
    def nstates(self) -> int:
        return len(self.state_names)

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
        """Friction parameters ``(nb or 1, nf, 3)`` = (Fc, Fst, vs), input and output indices.

        Remembered (read-only arrays), like :meth:`discretize`."""
        cached = self.__dict__.get("_friction_arrays")
        if cached is not None:
            return cached
        nf = len(self.frictions)
        nb = max((np.size(getattr(f, k)) for f in self.frictions for k in ("Fc", "Fst", "vs")),
                 default=1)
        fr = np.zeros((nb, nf, 3))
        for j, f in enumerate(self.frictions):
            for c, k in enumerate(("Fc", "Fst", "vs")):
                fr[:, j, c] = np.broadcast_to(np.asarray(getattr(f, k), dtype=float).ravel(), (nb,))
        fin = np.array([self.input_index(f.force_input) for f in self.frictions], dtype=np.int64)
        fvel = np.array([self.output_index(f.velocity_output) for f in self.frictions], dtype=np.int64)
        for a in (fr, fin, fvel):
            a.setflags(write=False)
        self._friction_arrays = (fr, fin, fvel)
        return fr, fin, fvel
