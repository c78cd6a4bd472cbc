"""The coil's motion profile of the Y axis (Wang et al. 2014, eqs 31-32).

Used by :class:`stagectl.stages.vcm_xy.cascade.CascadeController`: the reference of the
table becomes the reference of the coil, which leads the table through the
compliant guiding-fin link.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...nonlinear.friction import stribeck_force
from .params import VcmStageParams

__all__ = ["CoilProfile", "FRICTION_SMOOTHING"]

#: Default width of the zero-phase window on the table friction of the lead [s]
#: (:attr:`CoilProfile.friction_smoothing`).  Measured on the Y axis of
#: ``benchmarks/vcm_paper.py`` (design-rule gains, coil friction on the coil
#: velocity): 2 ms gives circles 1.5/1.9 um, complex 1.7 um, parabolic move 28.9 um,
#: ISO A 12.0 um (seed 20141); 4 ms 1.7/2.0, 2.5, 21.7 and 3.2 um; 6 ms 2.0/2.2, 3.6,
#: 18.3 and 9.7 um.  Much below 2 ms the lead asks for a coil acceleration the 48 V
#: drive cannot build through Lm = 27 mH.
FRICTION_SMOOTHING = 4e-3


@dataclass(frozen=True)
class CoilProfile:
    """The coil's motion profile of an axis with a compliant link to the table (Y).

    For the table to follow ``x_r``, the guiding-fin link (``Keq``, ``C2``) must carry
    the table's inertia and friction, so the coil and fin lead the table by ``d``:

    .. math::
        C_2 \\dot d + K_{eq} d = M_2 a_r + \\mu v_r + F_{f2}(v_r)

    (Wang et al. 2014, eq 32: the force on the Y table through the link).  The coil's
    reference is then ``x_r + d`` ("taking the motion parameters of the VCM coil as
    the reference commands", section 3): its velocity ``v_r + d'`` feeds the damping
    loop, and its extra acceleration adds the inertia force ``m_coil d''``.

    The table's friction ``F_f2`` is the Stribeck shape of eq 5 (the table's share,
    switched with ``v_r`` through the compensator's linear zone), so the link is
    deflected by ``F_f2 / Keq`` (up to 46 um) while the table moves.  A friction
    step (start from rest, reversal) would ask the coil to jump by that deflection;
    with ``friction_smoothing`` the friction term is averaged over a centred (zero-phase,
    non-causal: the reference is known in advance) Hann window, so the coil starts
    pre-deflecting the link half a window before the table's reference reverses, and
    the compensator's table friction is smoothed the same way (the link force and the
    motor's feed-forward stay one force balance).

    Attributes
    ----------
    m_coil : float
        Coil and fin mass, ``Mr + M1`` [kg].
    m_table : float
        Table mass ``M2`` [kg].
    Keq, C2 : float
        Link stiffness [N/m] and damping [N*s/m].
    mu : float
        Viscous friction of the table [N*s/m].
    F_table, F_table_static : float
        Coulomb and static friction on the table (its share of ``Fc``, ``Fst``) [N].
    F_coil : float
        Coulomb friction on the coil (the rest of ``Fc``) [N].
    coil_friction : bool
        Switch the coil's share of the friction compensation with the coil's
        velocity ``v_r + d'`` instead of ``v_r`` (on by default: the coil reverses
        ahead of the table by the lead; with the smoothed friction lead the 2 mm step
        no longer sticks 2.5 um short, as it did with the switched one).
    friction_smoothing : float
        Width of the zero-phase Hann window on the table friction of the lead [s]
        (0: the friction as switched; default
        :data:`FRICTION_SMOOTHING`).
    vs : float
        Stribeck velocity [m/s].
    v_lin : float
        Linear zone of the friction sign [m/s] (as the friction compensator's).
    """

    m_coil: float
    m_table: float
    Keq: float
    C2: float
    mu: float
    F_table: float
    F_table_static: float
    vs: float
    v_lin: float
    F_coil: float = 0.0
    coil_friction: bool = True
    friction_smoothing: float = FRICTION_SMOOTHING

    @classmethod
    def from_params(cls, p: VcmStageParams, axis: str, v_lin: float = 0.0, *,
                    coil_friction: bool = True,
                    friction_smoothing: float = FRICTION_SMOOTHING) -> "CoilProfile | None":
        """The Y axis's profile; None for X (its coil-table link, K1 = 2.6e7 N/m, is rigid)."""
        if axis != "y":
            return None
        share = 1 - p.friction_coil_share
        return cls(m_coil=p.Mr + p.M1, m_table=p.M2, Keq=p.Keq, C2=p.C2, mu=p.mu,
                   F_table=p.Fc * share, F_table_static=p.Fst * share, vs=p.vs, v_lin=v_lin,
                   F_coil=p.Fc * p.friction_coil_share, coil_friction=coil_friction,
                   friction_smoothing=friction_smoothing)

    @property
    def mass_ratio(self) -> float:
        """``m_coil / (m_coil + m_table)`` [1]."""
        return self.m_coil / (self.m_coil + self.m_table)

    def smooth(self, f, h):
        """Centred (zero-phase) Hann-window average of ``f`` (samples ``h`` [s] apart) over
        ``friction_smoothing`` [s].  The ends are extended by odd reflection, so the
        smoothed force keeps its first and last values and does not jump at a start
        from rest.

        Examples
        --------
        >>> cp = CoilProfile(1.5, 1.2, 1.2e5, 110.0, 120.0, 5.5, 4.5, 0.004, 0.0,
        ...                  friction_smoothing=4e-3)
        >>> f = np.r_[np.zeros(10), np.ones(10)]
        >>> s = cp.smooth(f, 1e-3)
        >>> float(s[0]), float(s[-1]), round(float(s[9] + s[10]), 12)
        (0.0, 1.0, 1.0)
        """
        n = 2 * int(round(self.friction_smoothing / (2 * h))) + 1     # odd: centred
        if n < 3:
            return f
        w = np.hanning(n + 2)[1:-1]
        w /= w.sum()
        half = len(w) // 2
        tail = len(w) - 1 - half
        if len(f) <= max(half, tail):
            return f
        # odd reflection about the end points: the smoothed force keeps its end values
        pad = np.concatenate([2 * f[0] - f[half:0:-1], f, 2 * f[-1] - f[-2:-2 - tail:-1]])
        return np.convolve(pad, w[::-1], mode="valid")

    def lead_derivatives(self, t, v_r, a_r):
        """``d'`` [m/s] and ``d''`` [m/s^2] on the uniform grid ``t`` (exact
        discretisation of the first-order link, then a central difference), and the
        change the smoothing made to the table friction [N] (smoothed minus switched:
        the compensator adds it to its friction feed-forward).

        Parameters
        ----------
        t : ndarray
            Uniform time grid [s].
        v_r, a_r : ndarray
            The table's reference velocity [m/s] and acceleration [m/s^2] on ``t``.
        """
        return self.lead(t, v_r, a_r)[1:]

    def lead(self, t, v_r, a_r):
        """``(d, d', d'', dfric)``: the lead itself [m] (the link deflection the
        coil keeps ahead of the table), then the outputs of :meth:`lead_derivatives`.

        Parameters
        ----------
        t : ndarray
            Uniform time grid [s].
        v_r, a_r : ndarray
            The table's reference velocity [m/s] and acceleration [m/s^2] on ``t``.
        """
        fric = stribeck_force(v_r, self.F_table, self.F_table_static, self.vs, v_lin=self.v_lin)
        h = t[1] - t[0]
        fric_s = self.smooth(fric, h)
        dfric = fric_s - fric
        f = self.m_table * a_r + self.mu * v_r + fric_s
        tau = self.C2 / self.Keq
        e = math.exp(-h / tau)
        d = np.zeros_like(f)
        for k in range(1, len(f)):                      # zero-order hold of the force
            d[k] = e * d[k - 1] + (1 - e) * f[k - 1] / self.Keq
        d1 = (f - self.Keq * d) / self.C2
        d2 = np.gradient(d1, h)
        return d, d1, d2, dfric
