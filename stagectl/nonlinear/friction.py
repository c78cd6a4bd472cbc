r"""Exponential Stribeck friction (Wang et al. 2014, eq 5).

.. math::

    F_f(v) = \mathrm{sign}(v)\,\bigl(F_c + (F_{st} - F_c)\,e^{-(v/v_s)^2}\bigr) + \mu v

The viscous term :math:`\mu v` is linear and belongs in the plant's state matrix
(the VCM table's ``-(C1+mu)/M3`` entry); :class:`StribeckFriction` is the
nonlinear remainder, a force fed back from a velocity output of the plant into a
force input: a ``"force"`` plant element (:mod:`stagectl.plants.elements`) whose
compiled law is :func:`stribeck_update`.  At standstill the friction is set-valued:
it holds the body while the other forces stay within the break-away force ``Fst``;
the simulator resolves this per substep (see :mod:`stagectl.sim`).

Examples
--------
>>> f = StribeckFriction("vel_table", "F_table", Fc=11.0, Fst=9.0, vs=0.004)
>>> round(float(f.force(0.004)), 4)       # opposes motion: -(11 + (9-11) e^-1)
-10.2642
>>> float(f.force(-1.0))
11.0
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .._numba_cache import package_cached
from ..errors import StagectlInputError
from ..mechanics._backend import is_symbolic
from ..plants.elements import V_STICK

__all__ = ["StribeckFriction", "stribeck_force", "stribeck_magnitude", "stribeck_update"]


@package_cached
@njit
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


def stribeck_force(v, Fc, Fst, vs, *, mu=0.0, v_lin=0.0, smooth=0.0):
    r"""The eq-5 friction law along the motion,
    :math:`s(v)\,\bigl(F_c + (F_{st} - F_c)\,e^{-(v/v_s)^2}\bigr) + \mu v`, on numbers,
    numpy arrays or CasADi symbols.

    The magnitude is :func:`stribeck_magnitude` (its compiled form in numba code, its
    Python form on numpy arrays; on CasADi symbols the same expression with
    ``casadi.exp``).  The switching function :math:`s(v)` is ``sign(v)`` by default, a
    linear zone ``clip(v / v_lin, -1, 1)`` with ``v_lin > 0`` (a compensator that fades
    out as the reference comes to rest), or the smooth surrogate ``tanh(v / smooth)``
    with ``smooth > 0`` (a differentiable law for gradient-based tuning).

    Parameters
    ----------
    v : float, ndarray or casadi.SX
        Velocity [m/s].
    Fc, Fst : float, ndarray or casadi.SX
        Coulomb and static friction [N] (or, with ``Fc = 1``, the shape relative to
        the Coulomb level [1]).
    vs : float, ndarray or casadi.SX
        Stribeck velocity [m/s]; a number ``<= 0`` is the limit ``vs -> 0``: the
        Coulomb level ``Fc`` at every speed.
    mu : float
        Viscous coefficient [N*s/m].
    v_lin : float
        Width of the linear zone of the switching function [m/s]; 0: ``sign(v)``.
    smooth : float
        Velocity scale of the ``tanh`` switching function [m/s]; 0: not smoothed
        (takes precedence over ``v_lin``).

    Returns
    -------
    float, ndarray or casadi.SX
        The friction force along ``v`` (the force opposing the motion is its negative) [N].

    Examples
    --------
    >>> round(float(stribeck_force(0.004, 11.0, 9.0, 0.004)), 4)
    10.2642
    >>> float(stribeck_force(-1e-4, 11.0, 11.0, 0.004, v_lin=2e-4))
    -5.5
    """
    if is_symbolic(v, Fc, Fst, vs):
        import casadi as ca

        if smooth > 0:
            sgn = ca.tanh(v / smooth)
        elif v_lin > 0:
            sgn = ca.fmin(ca.fmax(v / v_lin, -1), 1)
        else:
            sgn = ca.sign(v)
        if is_symbolic(vs) or np.any(np.asarray(vs) > 0):
            mag = Fc + (Fst - Fc) * ca.exp(-(v / vs) ** 2)  # as stribeck_magnitude
        else:
            mag = Fc
    else:
        v = np.asarray(v, dtype=float)
        if smooth > 0:
            sgn = np.tanh(v / smooth)
        elif v_lin > 0:
            sgn = np.clip(v / v_lin, -1, 1)
        else:
            sgn = np.sign(v)
        mag = (stribeck_magnitude.py_func(v, Fc, Fst, vs) if np.any(np.asarray(vs) > 0)
               else Fc)
    f = sgn * mag
    return f + mu * v if mu else f


# cached on the package's source, not by numba's cache=True: it compiles in V_STICK of
# plants/elements.py, and numba keys a cached function on its own source file only
@package_cached
@njit
def stribeck_update(v0, p):
    """The ``"force"`` element law of Stribeck friction, ``p = (Fc, Fst, vs)``.

    Parameters
    ----------
    v0 : float
        Start-of-substep velocity [m/s].
    p : tuple of float
        Coulomb friction, break-away friction [N] and Stribeck velocity [m/s].

    Returns
    -------
    (float, float)
        The sliding force (opposing ``v0``; 0 at rest) and the largest force the
        contact holds: ``max(Fst, |F(v0)|)`` when sliding, ``Fst`` at rest [N].
    """
    if abs(v0) > V_STICK:
        fmag = stribeck_magnitude(abs(v0), p[0], p[1], p[2])
        return -math.copysign(fmag, v0), max(p[1], fmag)
    return 0.0, p[1]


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

    #: plant-element contract (:mod:`stagectl.plants.elements`)
    placement = "force"
    nstates = 0
    signals = ()
    dt = None
    update = staticmethod(stribeck_update)

    @property
    def name(self) -> str:
        """Label in errors: ``friction <force_input>``."""
        return f"friction {self.force_input}"

    @property
    def inputs(self) -> list[str]:
        """The velocity output read [m/s]."""
        return [self.velocity_output]

    @property
    def outputs(self) -> list[str]:
        """The force input written [N]."""
        return [self.force_input]

    @property
    def params(self) -> np.ndarray:
        """``(nb or 1, 3)``: (Fc, Fst, vs) per run of a batch [N, N, m/s]."""
        vals = [np.asarray(getattr(self, k), dtype=float).ravel() for k in ("Fc", "Fst", "vs")]
        nb = max(v.size for v in vals)
        return np.stack([np.broadcast_to(v, (nb,)) for v in vals], axis=1)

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
