r"""Exponential Stribeck friction (Wang et al. 2014, eq 5).

.. math::

    F_f(v) = \mathrm{sign}(v)\,\bigl(F_c + (F_{st} - F_c)\,e^{-(v/v_s)^2}\bigr) + \mu v

The viscous term :math:`\mu v` is linear and belongs in the plant's state matrix
(the VCM table's ``-(C1+mu)/M3`` entry); :class:`StribeckFriction` is the
nonlinear remainder, a force fed back from a velocity output of the plant into a
force input.  At standstill the friction is set-valued: it holds the body while
the other forces stay within the break-away force ``Fst``; the simulator resolves
this per substep (see :mod:`stagectl.sim`).

Examples
--------
>>> f = StribeckFriction("vel_table", "F_table", Fc=11.0, Fst=9.0, vs=0.004)
>>> round(float(f.force(0.004)), 4)       # opposes motion: -(11 + (9-11) e^-1)
-10.2642
>>> float(f.force(-1.0))
11.0
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import StagectlInputError

__all__ = ["StribeckFriction", "stribeck_magnitude"]


@njit(cache=True)
def stribeck_magnitude(v, Fc, Fst, vs):
    """Magnitude of the eq-5 friction at speed ``|v|`` (no viscous term) [N].

    Compiled for scalars (the simulator's inner loop) and arrays alike.

    Parameters
    ----------
    v : float or ndarray
        Speed ``|v|`` [m/s].
    Fc, Fst : float or ndarray
        Coulomb and static friction [N].
    vs : float or ndarray
        Stribeck velocity [m/s].
    """
    r = v / vs
    return Fc + (Fst - Fc) * np.exp(-r * r)


@dataclass(frozen=True)
class StribeckFriction:
    """Stribeck friction acting between a velocity output and a force input.

    Attributes
    ----------
    velocity_output : str
        Plant output giving the sliding velocity [m/s].
    force_input : str
        Plant input the friction force enters (positive along the motion axis) [N].
    Fc : float
        Coulomb friction [N].
    Fst : float
        Static (break-away) friction [N].
    vs : float
        Stribeck velocity [m/s].
    """

    velocity_output: str
    force_input: str
    Fc: float
    Fst: float
    vs: float

    def __post_init__(self):
        for name in ("Fc", "Fst", "vs"):
            v = np.asarray(getattr(self, name), dtype=float)
            if not np.all(np.isfinite(v)) or np.any(v < 0) or (name == "vs" and np.any(v <= 0)):
                raise StagectlInputError(f"StribeckFriction.{name}={getattr(self, name)} is invalid")

    def force(self, v):
        """Friction force at velocity ``v`` (opposing it; 0 at ``v == 0``) [N].

        Parameters
        ----------
        v : float or array_like
            Velocity [m/s].
        """
        v = np.asarray(v, dtype=float)
        return -np.sign(v) * stribeck_magnitude(np.abs(v), *np.broadcast_arrays(
            np.asarray(self.Fc, float), np.asarray(self.Fst, float), np.asarray(self.vs, float)))
