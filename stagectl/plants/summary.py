"""What a plant is, in numbers: its signals, poles and DC gains."""

from __future__ import annotations

import control as ct
import numpy as np

__all__ = ["plant_summary", "dc_gains"]


def dc_gains(sys: ct.StateSpace) -> dict[str, float]:
    """DC gain of every input-output pair, ``inf`` where an integrator makes it unbounded.

    Parameters
    ----------
    sys : control.StateSpace
        A continuous-time system with named signals.

    Returns
    -------
    dict
        ``{"output/input": gain}`` in the signals' SI units; pairs through a pole at
        the origin are ``inf`` (use the subsystem without the integrator for those).

    Examples
    --------
    >>> import control as ct
    >>> g = ct.ss(ct.tf([2.0], [1.0, 3.0]), inputs="u", outputs="y")
    >>> round(dc_gains(g)["y/u"], 4)
    0.6667
    """
    out = {}
    for i, o in enumerate(sys.output_labels):
        for j, u in enumerate(sys.input_labels):
            with np.errstate(all="ignore"):
                try:
                    g = float(np.real(ct.ss(sys.A, sys.B[:, [j]], sys.C[[i], :],
                                            sys.D[[i]][:, [j]]).dcgain()))
                except (np.linalg.LinAlgError, ValueError):
                    g = float("inf")
            out[f"{o}/{u}"] = g if np.isfinite(g) else float("inf")
    return out


def plant_summary(sys: ct.StateSpace) -> dict:
    """States, signals, poles and natural frequencies of a plant (SI units).

    Parameters
    ----------
    sys : control.StateSpace
        A system with named signals.

    Returns
    -------
    dict
        ``system``, ``states``, ``inputs``, ``outputs``, ``poles`` (``[re, im]`` pairs
        [1/s], sorted by magnitude) and ``natural_frequencies_hz``.
    """
    poles = sorted(sys.poles(), key=lambda s: (abs(s), s.imag)) if sys.nstates else []
    return {
        "system": sys.name,
        "states": list(sys.state_labels),
        "inputs": list(sys.input_labels),
        "outputs": list(sys.output_labels),
        "poles": [[float(s.real), float(s.imag)] for s in poles],
        "natural_frequencies_hz": sorted({round(float(abs(s)) / (2 * np.pi), 6) for s in poles}),
    }
