"""The cascaded force-compensation controller of one VCM axis
(:class:`CascadeController`, the simulator protocol around the compiled kernel of
:mod:`stagectl.stages.vcm_xy._kernel`) and :func:`simulate_axis`, its run on one axis
of the stage."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from ...control.pid import P_KI, P_UMAX, P_UMIN, S_FIRST, S_MODE, pid_params
from ...errors import StagectlInputError
from ...nonlinear.friction import stribeck_force
from ...sim import CompiledController, simulate
from ...trajectories import Trajectory
from ._kernel import _NP, _NS, _P_OON, _S_CUR, _S_FIRST, _S_POS, SIGNALS, _cascade_kernel
from .cascade_observer import AxisObserver
from .coil_profile import FRICTION_SMOOTHING, CoilProfile
from .gains import _VSRC, CascadeGains
from .params import VcmStageParams
from .plants import vcm_sampled_plant
from .references import _AxisView, check_trajectory

__all__ = ["CascadeController", "simulate_axis"]

def _friction_shape(g: CascadeGains, v):
    """The friction compensator's shape of eq 22 with the Stribeck factor of eq 5 at the
    velocities ``v`` (``sgn`` of the kernel, 1 at speed) [1].

    Parameters
    ----------
    g : CascadeGains
        Supplies ``friction_linear_zone``, ``stribeck_velocity`` and ``static_ratio``.
    v : array_like
        Velocities [m/s].
    """
    return stribeck_force(v, 1.0, g.static_ratio, g.stribeck_velocity,
                          v_lin=g.friction_linear_zone)


class CascadeController:
    """The cascaded force-compensation controller of one VCM axis (simulator protocol).

    Parameters
    ----------
    gains : CascadeGains
        Gains, rates and limits.
    trajectory : Trajectory
        Reference motion profile; the first axis, or the axis named ``axis``, is used.
    axis : str, optional
        Which axis of ``trajectory`` to follow.
    t_offset : float
        The reference is ``trajectory(t - t_offset)`` (rest at the start before it) [s].
    coil_profile : CoilProfile, optional
        The coil's motion profile for the Y axis (:class:`CoilProfile`); None: the
        damping loop follows the table's reference velocity.
    observer : AxisObserver, optional
        In-loop stationary Kalman observer (velocity and disturbance force); None: the
        filtered backward difference and the fixed friction compensation only.

    Attributes
    ----------
    dt : float
        Tick period = 1 / current_rate [s].
    inputs : list of str
        ``["pos_table", "i_coil", "vel_table", "vel_coil"]``.
    outputs : list of str
        ``["u_cmd"]``.
    signals : list of str
        Reported extras ``["i_ref", "U_c", "x_ref", "v_est", "d_hat"]`` (``d_hat``:
        the observer's disturbance force [N], 0 without observer).
    observer : AxisObserver, optional
        In-loop observer (:class:`stagectl.stages.vcm_xy.cascade_observer.AxisObserver`).
    """

    inputs = ["pos_table", "i_coil", "vel_table", "vel_coil"]
    outputs = ["u_cmd"]
    signals = SIGNALS

    def __init__(self, gains: CascadeGains, trajectory: Trajectory, *, axis: str | None = None,
                 t_offset: float = 0.0, coil_profile: "CoilProfile | None" = None,
                 observer=None):
        self.gains = gains
        self.observer = observer
        self.coil_profile = coil_profile
        self.trajectory = trajectory
        if axis is not None and axis not in trajectory.axes:
            raise StagectlInputError(f"trajectory has no axis '{axis}' (axes: {trajectory.axes})")
        self.axis_index = trajectory.axes.index(axis) if axis is not None else 0
        self.t_offset = float(t_offset)
        self.dt = 1.0 / gains.current_rate
        self.params = self._params()
        self.state = np.zeros(_NS)
        self.reset()

    def _params(self) -> np.ndarray:
        g = self.gains
        Tp = 1.0 / g.position_rate
        pos = pid_params(g.Kp, g.KI, 0.0, dt=Tp, tf=0.0, b=1.0, c=0.0, u_min=-math.inf,
                         u_max=math.inf, anti_windup="none", k_aw=None)
        cur = pid_params(g.Kcp, g.Kci, 0.0, dt=self.dt, tf=0.0, b=1.0, c=0.0, u_min=-g.u_max,
                         u_max=g.u_max, anti_windup="clamp", k_aw=None)
        extra = [g.Ka, g.KF, g.Kv, g.Kv0, g.Kv1, g.Ki, g.I_max,
                 float(round(g.current_rate / g.position_rate)), Tp, g.velocity_filter,
                 _VSRC[g.velocity_feedback], g.friction_linear_zone, g.Kb_ff,
                 g.stribeck_velocity, g.static_ratio, g.Kpc]
        obs = (np.zeros(_NP - _P_OON) if self.observer is None
               else np.asarray(self.observer.pack(), dtype=float))
        out = np.concatenate([pos, cur, np.array(extra, dtype=float), obs])
        assert out.shape == (_NP,) and pos[P_KI] == g.KI and cur[P_UMAX] == -cur[P_UMIN]
        return out

    def reset(self) -> None:
        """Clear the loop memories (both integrators start at 0)."""
        self.state[:] = 0.0
        for off in (_S_POS, _S_CUR):
            self.state[off + S_FIRST] = 1.0     # first call of each PID
            self.state[off + S_MODE] = 1.0      # automatic mode
        self.state[_S_FIRST] = 1.0
        self._k = 0

    def reference(self, t) -> np.ndarray:
        """``(N, 5)`` rows ``[x_r(t), v_r(t), a_r(t + lead), v_r(t + lead), a_f(t + lead)]``
        at times ``t`` [s] (``a_f``: the friction forces / M included in the third column);
        with ``position_loop = "state"`` ``(N, 9)``: then the coil's lead ``d(t)`` [m], the
        table's ``v_r(t)`` and the nominal coil and table friction forces at ``t + lead`` [N].

        With a :class:`CoilProfile` the velocity reference of the damping loop is the
        coil's, ``v_r + d'``, and the acceleration column carries the coil's extra
        inertia force, ``a_r + (m_coil / M) d''`` (see :class:`CoilProfile`), the
        coil friction share switched with ``v_r + d'`` (``coil_friction``) and the
        change of the table friction by the lead's smoothing (both as forces / M,
        the column's scale: ``Ka = M / g``).

        Parameters
        ----------
        t : float or array_like, shape (N,)
            Times [s].
        """
        t = np.asarray(t, dtype=float) - self.t_offset
        s = self.trajectory.evaluate(t)
        lead = self.gains.feedforward_lead
        f = self.trajectory.evaluate(t + lead)
        j = self.axis_index
        v, a = s.vel[j].copy(), f.acc[j].copy()
        # the part of the acceleration column that is not the table's: the coil lead's
        # inertia and the friction terms (the observer's rigid model knows them as inputs)
        af = np.zeros_like(a)
        cols = []
        if self.gains.position_loop == "link":
            # the table's own profile (the coil follows the link force the table asks
            # for) and the nominal friction of coil and table at the table's speed
            cp = self.coil_profile
            shape = _friction_shape(self.gains, f.vel[j])
            fc, ft = (cp.F_coil, cp.F_table) if cp is not None else (0.0, 0.0)
            zero = np.zeros_like(v)
            return np.ascontiguousarray(np.column_stack(
                [s.pos[j], v, a, f.vel[j], zero, zero, s.vel[j], fc * shape, ft * shape]))
        if self.coil_profile is not None:
            d0, d1, d2, dfric = self._coil_terms()
            grid = self._grid
            v += np.interp(t, grid, d1, left=0.0, right=0.0)
            af += self.coil_profile.mass_ratio * np.interp(t + lead, grid, d2, left=0.0, right=0.0)
            # option: the coil's share of the friction turns with the coil's velocity v_r + d'
            cp, g = self.coil_profile, self.gains
            vt = f.vel[j]
            vc = vt + np.interp(t + lead, grid, d1, left=0.0, right=0.0)
            shape = functools.partial(_friction_shape, g)
            if cp.coil_friction:
                af += cp.F_coil * (shape(vc) - shape(vt)) / (cp.m_coil + cp.m_table)
            if cp.friction_smoothing > 0:
                af += np.interp(t + lead, grid, dfric, left=0.0, right=0.0) / (cp.m_coil + cp.m_table)
            if self.gains.position_loop == "state":
                # the state feedback's references of the link deflection and table velocity,
                # and the nominal friction forces the compensation applies on coil and table
                f_table = cp.F_table * shape(vt)
                if cp.friction_smoothing > 0:
                    f_table = f_table + np.interp(t + lead, grid, dfric, left=0.0, right=0.0)
                f_coil = cp.F_coil * (shape(vc) if cp.coil_friction else shape(vt))
                cols = [np.interp(t, grid, d0, left=0.0, right=float(d0[-1])), s.vel[j],
                        f_coil, f_table]
        elif self.gains.position_loop == "state":
            g = self.gains
            kf = self.observer.KF if self.observer is not None else 0.0
            cols = [np.zeros_like(v), s.vel[j], np.zeros_like(v),
                    kf * g.KF * g.Ki * _friction_shape(g, f.vel[j])]
        return np.ascontiguousarray(np.column_stack([s.pos[j], v, a + af, f.vel[j], af] + cols))

    def _coil_terms(self):
        if getattr(self, "_coil_cache", None) is None:
            self._grid = np.arange(0.0, self.trajectory.duration + 0.5, self.dt)
            s = self.trajectory.evaluate(self._grid)
            j = self.axis_index
            self._coil_cache = self.coil_profile.lead(self._grid, s.vel[j], s.acc[j])
        return self._coil_cache

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """One tick (Python path): same kernel as the compiled simulation.

        Parameters
        ----------
        t : float
            Time of the tick [s].
        y : ndarray, shape (4,)
            Measured ``pos_table`` [m], ``i_coil`` [A], ``vel_table``, ``vel_coil`` [m/s].
        """
        u = np.zeros(1 + len(SIGNALS))
        _cascade_kernel(self._k, float(t), np.asarray(y, dtype=float), self.reference([t])[0],
                        self.state, self.params, u)
        self._k += 1
        return u

    def compile(self, t_ticks: np.ndarray):
        """The compiled form for :func:`stagectl.sim.simulate`.

        Parameters
        ----------
        t_ticks : ndarray, shape (nt,)
            Times of the ticks [s]; the reference is sampled at them.
        """
        return CompiledController(_cascade_kernel, self.params.copy(), self.state.copy(),
                                  self.reference(t_ticks))


def simulate_axis(p: VcmStageParams, axis: str, gains: CascadeGains, trajectory: Trajectory, *,
                  t_final: float | None = None, traj_axis: str | None = None,
                  friction: bool = True, noise_std: float = 0.0,
                  rng: np.random.Generator | None = None, check: bool = True,
                  substeps: int = 4, coil_profile: bool = True, coil_friction: bool = True,
                  friction_smoothing: float = FRICTION_SMOOTHING,
                  plant_params: VcmStageParams | None = None):
    """Run the cascade on one VCM axis (:func:`stagectl.stages.vcm_xy.plants.vcm_sampled_plant`)
    following ``trajectory`` from rest at its start point.

    Parameters
    ----------
    p : VcmStageParams
        Plant parameters (fields may be arrays: a batch of plants).
    axis : {"x", "y"}
        Which axis model.
    gains : CascadeGains
        Controller gains.
    trajectory : Trajectory
        Reference; its axis ``traj_axis`` (default: ``axis`` if present, else the first).
    t_final : float, optional
        Simulated time [s] (default: the trajectory's duration).
    friction : bool
        Stribeck friction on coil and table.
    noise_std : float
        Encoder noise [m] (needs ``rng``).
    check : bool
        Reject trajectories beyond the stroke or the supply voltage first
        (:func:`check_trajectory`).
    coil_profile, coil_friction : bool
        Feed the Y axis the coil's motion profile (:class:`CoilProfile`), and with it
        switch the coil's friction share with the coil's velocity (default on).
    friction_smoothing : float
        Window on the table friction of the Y lead [s] (:class:`CoilProfile`;
        0: switched friction).
    traj_axis : str, optional
        Axis of ``trajectory`` to follow (default: ``axis`` if the trajectory has it,
        else its first).
    rng : numpy.random.Generator, optional
        Source of the encoder noise (required with ``noise_std > 0``).
    substeps : int
        Plant substeps per current-loop tick.
    plant_params : VcmStageParams, optional
        The plant to run on, when it is not the model ``p`` the controller (coil
        profile, observer) is designed on (fields may be arrays: a batch of plants).

    Returns
    -------
    stagectl.sim.SimulationResult
    """
    if gains.U_supply > 0:
        p = dataclasses.replace(p, U_max=np.minimum(p.U_max, gains.U_supply))
    if traj_axis is None:
        traj_axis = axis if axis in trajectory.axes else trajectory.axes[0]
    if check:
        scalar = p.first()
        sub = _AxisView(trajectory, traj_axis)
        check_trajectory(sub, scalar, axis)
    scalar_p = p.first()
    profile = (CoilProfile.from_params(scalar_p, axis, gains.friction_linear_zone,
                                       coil_friction=coil_friction,
                                       friction_smoothing=friction_smoothing)
               if coil_profile else None)
    observer = None
    if gains.uses_observer:
        observer = AxisObserver.design(scalar_p, axis, gains, noise_std=noise_std)
    ctrl = CascadeController(gains, trajectory, axis=traj_axis, coil_profile=profile,
                             observer=observer)
    plant = vcm_sampled_plant(p if plant_params is None else plant_params, axis,
                              friction=friction, noise_std=noise_std)
    x0 = {"pos_table": float(ctrl.reference([0.0])[0, 0])}
    T = trajectory.duration if t_final is None else t_final
    return simulate(plant, ctrl, T, substeps=substeps, x0=x0, rng=rng)

