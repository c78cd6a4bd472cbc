"""Linearised loops of the VCM cascade (current, velocity, position), as python-control
systems; see :mod:`stagectl.analysis.loops` for the conventions."""

from __future__ import annotations


import control as ct
import numpy as np

from ...errors import StagectlInputError
from ...analysis.loops import Loop, connect, gain_block, negated, VCM_LOOP_ORDER
from ...analysis.systems import delay, lift, rename, sampled, subsystem, upsample
from ...control.pid import DiscretePID

__all__ = ["vcm_cascade_loops", "linearised"]


def _velocity_estimator(source: str, Tp: float, tf: float) -> ct.StateSpace:
    """``v_est`` of the cascade kernel: backward difference of ``pos_table`` (or a
    velocity sensor) through ``v[k] = (tf v[k-1] + Tp raw[k]) / (tf + Tp)``."""
    a = tf / (tf + Tp)
    b = (1.0 - a)
    if source == "pos_table":
        A = [[0.0, 0.0], [-b / Tp, a]]
        B = [[1.0], [b / Tp]]
        C = [[-b / Tp, a]]
        D = [[b / Tp]]
        states = ["x_prev", "v_filt"]
    else:
        A, B, C, D = [[a]], [[b]], [[a]], [[b]]
        states = ["v_filt"]
    return ct.ss(A, B, C, D, Tp, inputs=[source], outputs=["v_est"], states=states,
                 name="velocity_estimate")


def linearised(gains) -> bool:
    """Whether :func:`vcm_cascade_loops` linearises the controller of ``gains`` as it runs:
    the cascade with the backward-difference velocity, with or without the disturbance
    observer (not the Kalman velocity, not the Y state-feedback or link-force loops).

    Parameters
    ----------
    gains : CascadeGains
        Controller gains.
    """
    return gains.position_loop == "cascade" and gains.velocity_estimator == "diff"


def _observer_block(p, axis: str, gains, Tp: float) -> ct.StateSpace:
    """The in-loop disturbance observer of the kernel (``_observer_update``), linearised:
    at tick ``k`` the prediction from ``x_hat[k-1]`` and the last period's motor force
    ``KF i`` (here the coil current sampled at the previous tick), the update with the
    encoder; output ``U_d = -friction_gain d_hat / g``, the compensation voltage.  The
    fixed friction compensation is a known input, constant in a linearisation."""
    from .cascade_observer import AxisObserver

    if not linearised(gains):
        raise StagectlInputError("the loop analysis linearises the cascade with the observer's "
                                 "force estimate only (--friction observer, --velocity diff)")
    ob = AxisObserver.design(p, axis, gains)
    o = ob.obs
    if o.H.shape[0] != 1:
        raise StagectlInputError("the loop analysis linearises the encoder-only observer forms")
    n = o.n
    IKH = np.eye(n) - o.K @ o.H
    Fo, Go = IKH @ o.F, IKH @ o.G * ob.KF
    cd = np.zeros((1, n))
    cd[0, n - o.n_disturbances:] = -ob.friction_gain / ob.g
    A = np.block([[Fo, Go], [np.zeros((1, n)), np.zeros((1, 1))]])
    B = np.block([[o.K, np.zeros((n, 1))], [np.zeros((1, 1)), np.ones((1, 1))]])
    C = np.hstack([cd @ Fo, cd @ Go])
    D = np.hstack([cd @ o.K, np.zeros((1, 1))])
    return ct.ss(A, B, C, D, Tp, inputs=["pos_table", "i_coil"], outputs=["U_d"],
                 states=[f"xhat_{lab}" for lab in ob.labels] + ["i_prev"], name="observer")


def vcm_cascade_loops(p, axis: str, gains, *, delay_samples: int = 0) -> dict[str, Loop]:
    """The current, velocity and position loops of the VCM cascade on one axis.

    Parameters
    ----------
    p : VcmStageParams
        Plant parameters (scalars).
    axis : {"x", "y"}
        Axis model.
    gains : CascadeGains
        Controller gains, rates and filter.
    delay_samples : int
        Computation delay at each controller output, in samples of that
        controller's period (0: the simulator's timing, output within the tick).

    Returns
    -------
    dict of str to Loop
        ``"current"`` (at ``1/current_rate``), ``"velocity"`` and ``"position"``
        (at ``1/position_rate``).

    Notes
    -----
    With ``gains.friction_compensation == "observer"`` the in-loop disturbance observer
    is part of the outer controller (:func:`_observer_block`): it measures the encoder
    and the coil current, so the position loop is broken at the position PI only (the
    observer keeps its encoder) and the current loop sees the observer's current input
    closed.  The Y state-feedback loop and the Kalman velocity are not linearised here.
    """
    from .plants import vcm_axis_with_drive

    g = gains
    Tc, Tp = 1.0 / g.current_rate, 1.0 / g.position_rate
    N = int(round(g.current_rate / g.position_rate))
    outs = ["pos_table", "vel_table", "i_coil", "vel_coil"]
    P = sampled(subsystem(vcm_axis_with_drive(p, axis), outs, ["u_cmd"], prune=False), Tc,
                name=f"vcm_{axis}_d")
    cur_pi = DiscretePID(g.Kcp, g.Kci, 0.0, dt=Tc, tf=0.0).to_statespace(
        reference="i_ref", measurement="i_coil", output="u_pi", name="current_pi")
    cur_delay = delay("u_pi", "u_cmd", delay_samples, Tc, name="current_delay")
    pos_pi = DiscretePID(g.Kp, g.KI, 0.0, dt=Tp, tf=0.0).to_statespace(
        reference="x_ref", measurement="pos_table", output="U_p", name="position_pi")
    vsrc = {"encoder": "pos_table", "table": "vel_table", "coil": "vel_coil"}[g.velocity_feedback]
    est = _velocity_estimator(vsrc, Tp, g.velocity_filter)
    damp = gain_block(-g.Kv * g.Kv0, "v_est", "U_v", Tp, "damping")
    terms = ["U_p", "U_v"]
    outer = [pos_pi, est, damp]
    if g.velocity_feedback == "coil" and g.Kpc > 0:
        # coil-position term: cerr[k] = cerr[k-1] - Tp v_coil[k], U_pc = Kpc cerr[k]
        outer.append(ct.ss([[1.0]], [[-Tp]], [[g.Kpc]], [[-g.Kpc * Tp]], Tp, inputs=["vel_coil"],
                           outputs=["U_pc"], states=["coil_error"], name="coil_position"))
        terms.append("U_pc")
    if gains.friction_compensation == "observer":
        outer.append(_observer_block(p, axis, g, Tp))
        terms.append("U_d")
    outer += [ct.summing_junction(inputs=terms, output="U_c", dt=Tp, name="sum_Uc"),
              gain_block(g.Ki, "U_c", "i_ref0", Tp, "current_reference"),
              delay("i_ref0", "i_ref", delay_samples, Tp, name="outer_delay")]
    measured = sorted({"pos_table", vsrc} | ({"i_coil"} if "U_d" in terms else set()),
                      key=outs.index)

    inner = connect([P, cur_pi, cur_delay], ["i_ref"], outs + ["u_cmd"], "current_loop")
    inner_slow = lift(inner, N, name="current_loop_lifted")

    loops = {}
    # position loop: break the position feedback of the position PI
    pi_b = rename(pos_pi, inputs={"pos_table": "pos_table_pi"})
    blocks = [inner_slow, pi_b] + outer[1:]
    cl = connect(blocks, ["pos_table_pi", "x_ref"], outs + ["i_ref", "v_est"],
                       "position_open")
    loops["position"] = Loop(
        "position", negated(subsystem(cl, "pos_table", "pos_table_pi", prune=False), "L_position"),
        "position feedback of the position PI (velocity estimate and current loop closed)",
        closed=cl)
    # velocity loop: break the velocity feedback of the damping term
    damp_b = rename(damp, inputs={"v_est": "v_est_fb"})
    blocks = [inner_slow, pos_pi, est, damp_b] + outer[3:]
    cl = connect(blocks, ["v_est_fb", "x_ref"], outs + ["i_ref", "v_est"], "velocity_open")
    loops["velocity"] = Loop(
        "velocity", negated(subsystem(cl, "v_est", "v_est_fb", prune=False), "L_velocity"),
        "velocity feedback of the damping term (position and current loops closed)", closed=cl)
    # reference response, every loop closed
    full = connect([inner_slow] + outer, ["x_ref"], outs + ["i_ref"], "cascade_closed")
    loops["position"].reference_response = subsystem(full, "pos_table", "x_ref", prune=False,
                                                     name="T_position")
    # current loop at the fast rate, outer loops through their fundamental response
    outer_ctrl = connect(outer, measured, ["i_ref"], "outer_controller")
    outer_fast = upsample(outer_ctrl, N, name="outer_controller_fast")
    cur_b = rename(cur_pi, inputs={"i_coil": "i_coil_pi"})
    cl = connect([P, cur_b, cur_delay, outer_fast], ["i_coil_pi"], outs + ["u_cmd"],
                       "current_open")
    loops["current"] = Loop(
        "current", negated(subsystem(cl, "i_coil", "i_coil_pi", prune=False), "L_current"),
        "current feedback of the current PI (outer loops closed, fundamental response)",
        closed=cl)
    for lp in loops.values():
        lp.info.update(axis=axis, rate_hz=1.0 / lp.dt, delay_samples=int(delay_samples))
    return {k: loops[k] for k in VCM_LOOP_ORDER}
