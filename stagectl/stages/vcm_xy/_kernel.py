"""The compiled kernel of the VCM cascade (:class:`~stagectl.stages.vcm_xy.controller.CascadeController`)
and the layout of its parameter and state vectors, by name.

One tick of the cascade (:func:`_cascade_kernel`) with its parts: the in-loop observer's
update (:func:`_observer_update`), the stick/slip logic of its compensation
(:func:`_breakaway`) and the state feedback of the Y axis (:func:`_state_feedback`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..._numba_cache import package_cached
from ...control.pid import N_PARAMS, N_STATE, S_I, pid_step
from ...nonlinear.friction import stribeck_magnitude

__all__ = ["NO", "SIGNALS"]

# ---- compiled kernel ------------------------------------------------------------------
# params layout: [0:N_PARAMS] position PI, [N_PARAMS:2 N_PARAMS] current PI, then the
# scalars below
_P_POS, _P_CUR = 0, N_PARAMS
(_P_KA, _P_KF, _P_KV, _P_KV0, _P_KV1, _P_KIC, _P_IMAX, _P_NDIV, _P_TP,
 _P_TFV, _P_VSRC, _P_VLIN, _P_KBFF, _P_VS, _P_FSTR, _P_KPC) = range(2 * N_PARAMS, 2 * N_PARAMS + 16)
# the in-loop observer (stagectl.stages.vcm_xy.cascade_observer): flags and scalars, then
# its matrices F (NO x NO), G (NO), K (NO x NM), H (NM x NO), zero-padded to NO states and
# NM measurements (table encoder, coil velocity, coil position)
NO = 8
NM = 3
(_P_OON, _P_ON, _P_ONM, _P_OIX, _P_OIV, _P_OID, _P_OVEL, _P_OFRIC, _P_OKF, _P_OG,
 _P_OBRK, _P_OVST, _P_OEDB, _P_OSHR, _P_OFS) = range(2 * N_PARAMS + 16, 2 * N_PARAMS + 31)
_P_OF = 2 * N_PARAMS + 31
_P_OGV = _P_OF + NO * NO
_P_OGT = _P_OGV + NO
_P_OK = _P_OGT + NO
_P_OH = _P_OK + NM * NO
# state feedback on the plant-model observer (Y, ``position_loop = "state"``): flag, number
# of reference columns before the test signals, integral gain, link stiffness, stick
# speed, then the gain row over the observer states (zero-padded to NO)
(_P_SFON, _P_NREF, _P_SFKI, _P_SFKEQ, _P_SFST, _P_SFRATE, _P_SFFC, _P_SFFT,
 _P_SFMU) = range(_P_OH + NM * NO, _P_OH + NM * NO + 9)
_P_SFK = _P_OH + NM * NO + 9
_P_SFR = _P_SFK + NO
# the link-force loop (Y, ``position_loop = "link"``): flag, table stiffness, damping and
# integral gain, table and coil-and-fin masses, link stiffness and damping, coil loop
# stiffness and damping, viscous coefficient, ..., the delay of the parking at rest
(_P_LKON, _P_LKKP, _P_LKKD, _P_LKKI, _P_LKM2, _P_LKMC, _P_LKKEQ, _P_LKC2, _P_LKCP, _P_LKCD,
 _P_LKMU, _P_LKTF, _P_LKCI, _P_LKVST, _P_LKEDB, _P_LKFS0, _P_LKVSL, _P_LKLR,
 _P_LKRMP, _P_LKFC0, _P_LKJMP, _P_LKPER, _P_LKQF, _P_LKSHR, _P_LKSLP,
 _P_LKPKT) = range(_P_SFR + NO, _P_SFR + NO + 26)
_NP = _P_SFR + NO + 26
# state layout: [0:6] position PI, [6:12] current PI, then
_S_POS, _S_CUR = 0, N_STATE
(_S_XPREV, _S_VF, _S_IREF, _S_FIRST, _S_UC, _S_XRPREV, _S_VRF,
 _S_VLEAD, _S_CERR, _S_IACC, _S_NACC, _S_UFPREV, _S_DHAT, _S_STUCK, _S_DFROZ,
 _S_BRK, _S_SPREV) = range(2 * N_STATE, 2 * N_STATE + 17)
_S_XHAT = 2 * N_STATE + 17
# state feedback: integral of the table position error, stuck flag, held disturbances
(_S_SFI, _S_SFSTK, _S_SFDT, _S_SFDC, _S_FCPREV, _S_FTPREV, _S_SFQ,
 _S_SFX) = range(_S_XHAT + NO, _S_XHAT + NO + 8)
# the coil position: the measured coil velocity integrated (trapezoidal, at the current rate)
# from the table position at the start (the links unloaded), its last sample, started flag
(_S_XC, _S_VCPREV, _S_XCON) = range(_S_XHAT + NO + 8, _S_XHAT + NO + 11)
# the link-force loop: integral of the table position error, link force at the last and
# at this outer tick, ..., the position error when the table stuck, the supervisor's
# arrived flag, its count of readings in the target count and the reading it holds; the
# parking at rest: time the reference has rested, phase (0 off, 1 creeping, 2 parked),
# coil position commanded, the reading held, its leaky count of next-count readings and
# the reference when the rest began
(_S_LKI, _S_FLPREV, _S_FLNOW, _S_LKVC, _S_LKIC, _S_LKIM, _S_LKFS, _S_LKSTK, _S_LKDH,
 _S_LKRAMP, _S_LKOUT, _S_LKQ, _S_LKLAST, _S_LKE0, _S_LKARR, _S_LKIN,
 _S_LKXH, _S_PKT, _S_PKPH, _S_PKXC, _S_PKX0, _S_PKN, _S_PKR) = range(_S_XHAT + NO + 11,
                                                                    _S_XHAT + NO + 34)
_NS = _S_XHAT + NO + 34
#: the link loop's settle-and-hold supervisor (with a slip band): consecutive readings in
#: the target count that end a push, and out of it that end the hold
_ARRIVE_READINGS = 3.0
_LEAVE_READINGS = 2.0
#: the link loop's parking at rest (:func:`_link_park`): the link is loaded at the fast
#: coil speed up to this share of the model's table static friction, then at the creep
#: speed [m/s] until the table reaches the count's edge; parked, the coil backs off by
#: this share of it (the table stays stuck), and the creep gives up after this many
#: times the static friction's deflection plus counts of coil travel; the table is at the
#: edge once its readings of the next count, counted leakily over a window of ticks,
#: reach a threshold
_PARK_FAST_SHARE = 0.6
_PARK_FAST_SPEED = 1.5e-3
_PARK_CREEP_SPEED = 5e-5
_PARK_BACKOFF_SHARE = 0.1
_PARK_TRAVEL_FRICTION = 3.0
_PARK_TRAVEL_COUNTS = 8.0
_PARK_WINDOW = 16.0
_PARK_OUT = 2.5
_PARK_LEAVE_COUNTS = 3.0
_PARK_REF_SHIFT = 0.5

SIGNALS = ["i_ref", "U_c", "x_ref", "v_est", "d_hat"]


@package_cached
@njit
def _observer_update(y, state, params):
    """One step of the stationary observer at the outer rate; returns
    ``(d_hat, v_hat, f_hat)``.

    The known force over the last period is the force constant times the mean
    measured coil current, minus the force of the fixed friction compensation
    ``KF sign`` (the nominal friction it stands for): the observer's disturbance
    states are the force the fixed compensation leaves over.  A friction-scale state
    (index ``_P_OFS``, if any) acts as ``f_hat * s`` with ``s`` the compensator's
    friction shape of the last period: its column of ``F`` and its gain row are
    scaled by ``s`` and ``|s|`` (the gain is designed for ``|s| = 1``), so it learns
    only while the reference moves and holds its value at rest.  The table encoder's
    reading is the link loop's held reading while its settle-and-hold supervisor holds
    (:func:`_link_stiction`) or it parks the table (:func:`_link_park`).
    """
    n = int(params[_P_ON])
    nm = int(params[_P_ONM])
    xh = state[_S_XHAT:_S_XHAT + n]
    z0 = _link_reading(state, y[0]) if params[_P_LKON] != 0.0 else y[0]
    z1 = y[3]
    z2 = state[_S_XC]
    if state[_S_FIRST] != 0.0 or state[_S_NACC] == 0.0:
        for i in range(n):
            xh[i] = 0.0
        xh[int(params[_P_OIX])] = z0
    else:
        i_mean = state[_S_IACC] / state[_S_NACC]
        # the motor force and the coil's share of the nominal friction act on the coil,
        # the table's share on the table (the same body in the rigid model)
        ff = params[_P_OG] * state[_S_UFPREV]
        fk = params[_P_OKF] * i_mean - params[_P_OSHR] * ff
        ft = -(1.0 - params[_P_OSHR]) * ff
        if params[_P_SFON] != 0.0:
            # the state feedback's observer: the nominal coil and table friction as applied
            fk = params[_P_OKF] * i_mean - state[_S_FCPREV]
            ft = -state[_S_FTPREV]
        if params[_P_LKON] != 0.0:
            # the table observer of the link-force loop: the measured link force over the
            # period, less the table's nominal friction the loop applied
            fk = 0.5 * (state[_S_FLPREV] + state[_S_FLNOW]) - state[_S_FTPREV]
            ft = 0.0
        js = int(params[_P_OFS])
        sp = state[_S_SPREV]
        xn = np.empty(n)
        for i in range(n):
            acc = params[_P_OGV + i] * fk + params[_P_OGT + i] * ft
            for j in range(n):
                fij = params[_P_OF + i * NO + j]
                if j == js and i != js:
                    fij *= sp
                acc += fij * xh[j]
            xn[i] = acc
        e0 = z0
        e1 = z1
        e2 = z2
        for j in range(n):
            e0 -= params[_P_OH + j] * xn[j]
            e1 -= params[_P_OH + NO + j] * xn[j]
            e2 -= params[_P_OH + 2 * NO + j] * xn[j]
        for i in range(n):
            w = min(abs(sp), 1.0) if i == js else 1.0
            xh[i] = xn[i] + w * params[_P_OK + NM * i] * e0
            if nm > 1:
                xh[i] += w * params[_P_OK + NM * i + 1] * e1
            if nm > 2:
                xh[i] += w * params[_P_OK + NM * i + 2] * e2
    state[_S_IACC] = 0.0
    state[_S_NACC] = 0.0
    dhat = 0.0
    fhat = 0.0
    js = int(params[_P_OFS])
    for i in range(int(params[_P_OID]), n):
        if i == js:
            fhat = xh[i]
        else:
            dhat += xh[i]                                  # the disturbance forces, summed
    state[_S_DHAT] = dhat
    return dhat, xh[int(params[_P_OIV])], fhat


@package_cached
@njit
def _breakaway(state, params, dcomp, vhat, vr, err, Tp):
    """Stick/slip logic on top of the observer's compensation (Karnopp-type).

    While the reference and the estimated velocity are both below ``v_stick`` the
    table counts as stuck: friction is set-valued there, and the observer, seeing no
    motion, would attribute every applied force to the disturbance and wind its
    estimate up in the direction of the force.  So the compensation is frozen at
    its value when the stick began, and (with a ``rate`` > 0) while the position
    error is beyond ``e_db`` a break-away force ramps at ``rate`` [N/s] in the
    direction of the error.  When the table moves again the observer's disturbance state is set to
    the force then applied (frozen compensation plus ramp) and takes over.
    Returns the compensation voltage.
    """
    g = params[_P_OG]
    vst = params[_P_OVST]
    stuck = abs(vhat) < vst and abs(vr) < vst
    if stuck:
        if state[_S_STUCK] == 0.0:
            state[_S_STUCK] = 1.0
            state[_S_DFROZ] = dcomp
            state[_S_BRK] = 0.0
        if abs(err) > params[_P_OEDB] and params[_P_OBRK] > 0.0:
            state[_S_BRK] += math.copysign(params[_P_OBRK] * Tp / g, err)
        return state[_S_DFROZ] + state[_S_BRK]
    if state[_S_STUCK] != 0.0:
        state[_S_STUCK] = 0.0
        held = state[_S_DFROZ] + state[_S_BRK]
        # the held force goes to the disturbance states, shared out as the observer had it
        dsum = -held * g / params[_P_OFRIC] if params[_P_OFRIC] > 0.0 else 0.0
        n = int(params[_P_ON])
        nd = n - int(params[_P_OID])
        for i in range(int(params[_P_OID]), n):
            state[_S_XHAT + i] = dsum / nd
        state[_S_DHAT] = dsum
        state[_S_BRK] = 0.0
        return held
    return dcomp


@package_cached
@njit
def _state_feedback(state, params, ref, x, vc, Tp):
    """Force of the state feedback on the plant-model observer (Y), as a voltage, and
    the disturbance compensation voltage it goes with; returns ``(u_sf, dcomp)``.

    The observer states ``[x_t, v_t, q, v_c, d_t, d_c]`` are compared with their
    references ``[x_r, v_r, d - d_t/Keq, v_r + d']`` (reference columns 0, 6, 5 and 1:
    the table's profile, the coil's lead ``d`` of :class:`CoilProfile` and its
    velocity): the link deflection the table's estimated extra force ``d_t`` needs is
    added to the lead, and ``-(d_t + d_c)`` to the motor force (the disturbance
    rejection of a state-feedback servo, the unmatched table force through the link).
    An integral of the measured table position error removes what is left.

    Stick/slip logic (Karnopp-type): while the reference and the estimated table
    velocity are below the stick speed, the table is held by static friction, which
    takes whatever force the link applies; the observer would put that force into
    ``d_t`` and the compensation would follow it (an integrator against stiction: the
    table hunts).  So the disturbance estimates are held at their values at stick,
    and written back into the observer when the table moves again.
    """
    n = int(params[_P_ON])
    xh = state[_S_XHAT:_S_XHAT + n]
    keq = params[_P_SFKEQ]
    vst = params[_P_SFST]
    it, ic, iv, iq = -1, -1, -1, -1
    for i in range(n):
        r = params[_P_SFR + i]
        if r == 5.0:
            it = i
        elif r == 6.0:
            ic = i
        elif r == 2.0:
            iv = i
        elif r == 3.0:
            iq = i
    dt_h = xh[it] if it >= 0 else 0.0
    dc_h = xh[ic] if ic >= 0 else 0.0
    if vst > 0.0:
        resting = abs(ref[6]) < vst
        if resting and (state[_S_SFSTK] != 0.0 or abs(xh[iv]) < vst):
            if state[_S_SFSTK] == 0.0:
                state[_S_SFSTK] = 1.0
                state[_S_SFDT] = dt_h
                state[_S_SFDC] = dc_h
                state[_S_SFQ] = xh[iq]
                state[_S_SFX] = x
            # the link deflection from the motion of its two ends (the coil's measured
            # velocity, the table's encoder): the observer's model has no static friction
            state[_S_SFQ] += Tp * vc
            if int(params[_P_ONM]) < 3:                    # else the observer measures it
                xh[iq] = state[_S_SFQ] - (x - state[_S_SFX])
            xh[iv] = 0.0
            err = ref[0] - x
            if abs(err) > params[_P_OEDB]:
                # break-away: while the table sticks off target, the held table force
                # ramps so that the link is loaded towards the target; held while it slides
                state[_S_SFDT] -= math.copysign(params[_P_SFRATE] * Tp, err)
            dt_h, dc_h = state[_S_SFDT], state[_S_SFDC]
            if it >= 0:
                xh[it] = dt_h
            if ic >= 0:
                xh[ic] = dc_h
        elif state[_S_SFSTK] != 0.0:
            state[_S_SFSTK] = 0.0
    for i in range(n):
        if params[_P_SFR + i] == 7.0:
            # friction level: the nominal friction of table and coil, times its regressor
            fn = params[_P_SFFT] + params[_P_SFFC]
            dt_h -= xh[i] * state[_S_SPREV] * params[_P_SFFT] / fn
            dc_h -= xh[i] * state[_S_SPREV] * params[_P_SFFC] / fn
    force = -params[_P_SFKI] * state[_S_SFI]
    for i in range(n):
        r = params[_P_SFR + i]
        if r == 1.0:
            e = xh[i] - ref[0]
        elif r == 2.0:
            e = xh[i] - ref[6]
        elif r == 3.0:
            e = xh[i] - (ref[5] - dt_h / keq)
        elif r == 4.0:
            e = xh[i] - ref[1]
        else:
            e = 0.0
        force -= params[_P_SFK + i] * e
    state[_S_SFI] += Tp * (x - ref[0])
    g = params[_P_OG]
    return force / g, -params[_P_OFRIC] * (dt_h + dc_h) / g


# it compiles in pid_step (control/pid.py) and stribeck_magnitude (nonlinear/friction.py):
# cached under the package's source key, not numba's own file-only key
@package_cached
@njit
def _link_stiction(state, params, ref, e, dhat, vhat, vst, Tp):
    """Stick logic of the link-force loop; returns the table force estimate to compensate.

    While the reference moves faster than ``v_learn`` (outside the linear zone of the
    nominal compensation, where the estimate lags the friction's turn) the friction
    met, ``F_t + mu v_r - d_hat``, as a multiple of the model's at that speed
    ``F_t + mu v_r`` (the observer's model has the nominal viscous term), scales
    the model's static level ``F_s0`` into the break-away level ``F_s`` (learnt
    first-order, starting from ``F_s0``): the friction is taken to keep the model's
    Stribeck shape.  While the
    reference and the table rest, friction is set-valued and the observer's estimate
    is the holding force (compensating it would integrate against stiction): inside
    the band ``e_db`` (and for ``t_persist`` after the error left it: encoder noise)
    the estimate is held at its value when the table stopped; outside it the
    compensation is the break-away level towards the target,
    ``d = F_t - sign(e) F_s (j + r t)``: a share ``j`` of the level at once (the level
    is learnt from the sliding friction, which can exceed the static), then ramped at
    the relative rate ``r`` [1/s] until the table moves (no ramp on a table without
    friction).  A push that carries the table past the target shrinks the level (the
    break-away force is learnt from the pushes too).  A table that sticks again within
    the slip band ``e_slip`` of where it stuck, and no closer to the target, has not
    slipped: the encoder's noise flickers a table resting on a count's edge by one count,
    and the speed estimate past the release speed with it, so the hold force, the push
    and its ramp resume instead of restarting (restarted, the push never built up and
    the table stayed off target); one count closer, the push starts again from there.

    With a slip band the stick logic also settles and holds: a push ends once the
    table reads the target count for ``_ARRIVE_READINGS`` ticks in a row (it may still
    be sliding: the speed estimate lags), and the estimate to compensate is then 0 (the
    nominal friction alone, static friction holds the table) until the table has read
    outside the count for ``_LEAVE_READINGS`` ticks in a row.  Without it a push that
    stopped only when the table stuck again carried the table through the count, and
    back, in a limit cycle at twice the model's friction.  Resting within the count
    leaves the table anywhere in it (one count of spread, the encoder's resolution).
    While it holds, the loops see the reading of the target count (held at arrival):
    a single reading out of it is the encoder's noise on a table that static friction
    holds, and through the table stiffness, the observer's velocity and the coil loop
    it chattered the drive of a table resting near the count's edge by tens of volts.

    References
    ----------
    .. [1] B. Armstrong-Helouvry, P. Dupont and C. Canudas de Wit, "A survey of models,
       analysis tools and compensation methods for the control of machines with
       friction", Automatica 30(7), 1994, sec. 5 (stick-slip at rest, dead band).
    """
    moving = abs(ref[6]) >= vst
    if moving:
        state[_S_LKARR] = 0.0
        state[_S_LKIN] = 0.0
    elif params[_P_LKSLP] > 0.0:
        # settle and hold: a push that has brought the table into the target count ends
        # there; the compensation relaxes to the nominal (static friction holds the
        # table) and stays so, whatever the speed estimate, until the table leaves the
        # count for good; then it is a new stick (pushes that stopped only when the
        # table stuck again carried it through the count, and back: a limit cycle)
        if state[_S_LKARR] != 0.0:
            if abs(e) <= params[_P_LKEDB]:
                state[_S_LKOUT] = 0.0
                return state[_S_LKDH]
            state[_S_LKOUT] += Tp
            if state[_S_LKOUT] < (_LEAVE_READINGS - 0.5) * Tp:
                return state[_S_LKDH]
            state[_S_LKARR] = 0.0
            state[_S_LKSTK] = 0.0
            state[_S_LKE0] = math.nan
        elif abs(e) > params[_P_LKEDB]:
            state[_S_LKIN] = 0.0
        elif state[_S_LKLAST] != 0.0:                 # a push of this rest
            state[_S_LKIN] += 1.0
            if state[_S_LKIN] >= _ARRIVE_READINGS:
                state[_S_LKIN] = 0.0
                state[_S_LKARR] = 1.0
                state[_S_LKSTK] = 1.0
                state[_S_LKOUT] = 0.0
                state[_S_LKRAMP] = 0.0
                state[_S_LKDH] = 0.0
                state[_S_LKXH] = ref[0] - e           # the reading held from now on
                return 0.0
    # at rest the table counts as stuck until it moves at twice the stick speed (the
    # estimate of a resting table's speed is noisy: no flicker between the two)
    vrel = vst if state[_S_LKSTK] == 0.0 else 2.0 * vst
    if moving or abs(vhat) >= vrel:
        state[_S_LKSTK] = 0.0
        if moving:
            state[_S_LKLAST] = 0.0
            state[_S_LKE0] = math.nan                # a new rest: no stick to resume
        fnom = ref[8] + params[_P_LKMU] * ref[6]
        if abs(ref[6]) >= params[_P_LKVSL] and abs(vhat) >= vst and fnom != 0.0:
            # the friction met, as a multiple of the model's at this speed (Coulomb,
            # Stribeck and viscous), times the model's static level
            lvl = (fnom - dhat) / fnom * params[_P_LKFS0]
            state[_S_LKFS] += params[_P_LKLR] * (max(lvl, 0.0) - state[_S_LKFS])
        return dhat
    if state[_S_LKSTK] == 0.0:
        state[_S_LKSTK] = 1.0
        # a table resting on a count's edge flickers one count with the encoder's noise,
        # and its speed estimate with it: stuck again within the slip band around where
        # it stuck and no closer to the target, the stick logic resumes (hold force, push
        # and its ramp) rather than restarting, which would keep the push from ever
        # building up
        if not (params[_P_LKSLP] > 0.0 and abs(e - state[_S_LKE0]) <= params[_P_LKSLP]
                and abs(e) >= abs(state[_S_LKE0])):
            state[_S_LKE0] = e
            state[_S_LKDH] = dhat
            state[_S_LKRAMP] = 0.0
            state[_S_LKOUT] = 0.0
            if (abs(e) > params[_P_LKEDB] and state[_S_LKLAST] != 0.0
                    and math.copysign(1.0, e) != state[_S_LKLAST]):
                # the last push carried the table past the target: its level was high
                state[_S_LKFS] *= params[_P_LKSHR]
    if abs(e) <= params[_P_LKEDB]:
        if state[_S_LKOUT] >= params[_P_LKPER] and state[_S_LKOUT] > 0.0:
            # back in the band after a push: hold the force that holds the table now
            state[_S_LKDH] = dhat
        state[_S_LKOUT] = 0.0
        state[_S_LKRAMP] = 0.0
        return state[_S_LKDH]
    state[_S_LKOUT] += Tp
    if state[_S_LKOUT] < params[_P_LKPER]:
        return state[_S_LKDH]                     # one count of encoder noise is not an error
    state[_S_LKLAST] = math.copysign(1.0, e)
    d = ref[8] - math.copysign(params[_P_LKJMP] * state[_S_LKFS] + state[_S_LKRAMP], e)
    state[_S_LKRAMP] += params[_P_LKRMP] * state[_S_LKFS] * Tp
    return d


@package_cached
@njit
def _link_reading(state, x):
    """The table reading the link loop's loops and observer see: the one held when the
    parking (:func:`_link_park`) began while it parks, the one held on arrival while the
    settle-and-hold supervisor (:func:`_link_stiction`) holds, else the encoder's ``x``.

    A reading out of the target count while either holds is the encoder's noise on a
    table static friction holds, not motion (acted on, it chattered the drive by tens of
    volts).
    """
    if state[_S_PKPH] != 0.0:
        return state[_S_PKX0]
    if state[_S_LKARR] != 0.0:
        return state[_S_LKXH]
    return x


@package_cached
@njit
def _link_park(state, params, ref, x, Tp):
    """Parking of the Y link-force loop at rest; updates the parking's state.

    A table resting inside the target count can be anywhere in it: the encoder does not
    see where.  Its count's edges are the one place it does: a table there reads the
    next count (with the encoder's noise) now and then.  Once the reference has rested
    for ``t_park``, the table has read within a count of the target all that time and
    the stick logic has it stuck in the target count, the coil is position-controlled
    in its own (measured) coordinate and moved towards the edge nearest the target: at
    ``_PARK_FAST_SPEED`` while the link force, known from the coil's travel while the
    table sticks, is below ``_PARK_FAST_SHARE`` of the model's table static friction,
    then at ``_PARK_CREEP_SPEED``.  Past its break-away the table follows the coil
    quasi-statically (the model's friction rises with speed: no stick-slip), so it
    creeps to the edge at the creep speed and stops as the coil does.  Once the readings
    of the next count reach ``_PARK_OUT`` in a leaky count over ``_PARK_WINDOW`` ticks
    (single noise readings of a table still short of the edge do not), the table is at
    the edge and the coil backs off by ``_PARK_BACKOFF_SHARE`` of that
    friction and holds: the table stays stuck on the edge (reading either count), the
    same point on every approach from either side (a fixed offset from the target,
    half a count, not a spread over the count).
    While the parking is on, the loops see the reading held when it began (the
    flicker at the edge is not motion).  It ends when the reference moves (faster than
    the stick speed, or by more than ``_PARK_REF_SHIFT`` of a count ``e_db``: a slow
    move is not a rest, and restarts the delay) or the table reads more than
    ``_PARK_LEAVE_COUNTS`` counts from where the parking began.

    References
    ----------
    .. [1] B. Armstrong-Helouvry, P. Dupont and C. Canudas de Wit, "A survey of models,
       analysis tools and compensation methods for the control of machines with
       friction", Automatica 30(7), 1994, sec. 5 (stiction and motion at rest).
    """
    if params[_P_LKPKT] <= 0.0:
        return
    # moving: the reference faster than the stick speed; once parked, also a reference
    # more than half a count from where the parking began (a slow move is not a rest) or
    # a table pushed off it by more than a few counts
    edb = params[_P_LKEDB]
    if (abs(ref[6]) >= params[_P_LKVST]
            or (state[_S_PKPH] != 0.0
                and (abs(ref[0] - state[_S_PKX0]) > (1.0 + _PARK_REF_SHIFT) * edb
                     or abs(x - state[_S_PKX0]) > _PARK_LEAVE_COUNTS * edb))):
        if state[_S_PKPH] != 0.0:
            # the coil loop takes over from the deflection the parking left
            state[_S_LKQ] = state[_S_PKXC] - state[_S_PKX0]
        state[_S_PKT] = 0.0
        state[_S_PKPH] = 0.0
        return
    fs0 = params[_P_LKFS0]
    if state[_S_PKPH] == 0.0:
        # settled: the table has read within a count of the target, and the reference
        # has stood within half a count of where it was, since the delay began
        if state[_S_PKT] == 0.0:
            state[_S_PKR] = ref[0]
        if (abs(ref[0] - x) > 3.0 * edb
                or abs(ref[0] - state[_S_PKR]) > _PARK_REF_SHIFT * edb):
            state[_S_PKT] = 0.0
        else:
            state[_S_PKT] += Tp
        if (state[_S_PKT] >= params[_P_LKPKT] and abs(ref[0] - x) <= edb
                and state[_S_LKSTK] != 0.0):
            state[_S_PKPH] = 1.0
            state[_S_PKX0] = x
            state[_S_PKXC] = state[_S_XC]
            state[_S_PKN] = 0.0
        return
    if state[_S_PKPH] != 1.0:
        return
    # towards the edge nearest the target (a target in the count's middle: the upper one)
    s = -1.0 if ref[0] - state[_S_PKX0] < -1e-3 * edb else 1.0
    state[_S_PKN] *= 1.0 - 1.0 / _PARK_WINDOW
    if s * (x - state[_S_PKX0]) > edb:
        state[_S_PKN] += 1.0
    if state[_S_PKN] >= _PARK_OUT:
        state[_S_PKPH] = 2.0                          # at the edge: parked
        state[_S_PKXC] = state[_S_XC] - s * _PARK_BACKOFF_SHARE * fs0 / params[_P_LKKEQ]
        return
    fl = s * params[_P_LKKEQ] * (state[_S_XC] - state[_S_PKX0])
    v = _PARK_FAST_SPEED if fl < _PARK_FAST_SHARE * fs0 else _PARK_CREEP_SPEED
    state[_S_PKXC] += s * v * Tp
    if (s * (state[_S_PKXC] - state[_S_PKX0])
            > _PARK_TRAVEL_FRICTION * fs0 / params[_P_LKKEQ] + _PARK_TRAVEL_COUNTS * edb):
        state[_S_PKPH] = 2.0                          # no edge found: hold where it is
        state[_S_PKXC] = state[_S_XC]


@package_cached
@njit
def _link_law(state, params, ref, x, vc, dhat, vhat, Tp):
    """Motor force of the Y link-force loop, as a voltage.

    The table asks for the link force
    ``F* = M2 a_r + F_t + mu v_r - d_hat + K e + C (v_r - v_hat) + K_I int e``
    (``F_t``: the table's nominal friction, ``d_hat``: the table observer's estimate of
    the rest, ``v_hat`` its velocity); the coil's PD sets the link deflection
    ``q = x_c - x_t`` to ``F*/Keq`` with the measured link force, the coil's nominal
    friction and its inertia ``(Mr + M1) a_r`` fed forward.  Reference columns:
    ``x_r`` (0), ``a_r`` (2), ``v_r`` (6), nominal coil and table friction (7, 8).
    While the settle-and-hold supervisor of :func:`_link_stiction` holds, ``x`` is its
    held reading of the target count.  While :func:`_link_park` parks the table, the
    coil is held at (or moved to) its commanded position in its own coordinate, and the
    table's loop is frozen on the reading held when the parking began.
    """
    e = ref[0] - x
    vr = ref[6]
    ar = ref[2]
    vst = params[_P_LKVST]
    if vst > 0.0:
        dhat = _link_stiction(state, params, ref, e, dhat, vhat, vst, Tp)
    park = state[_S_PKPH] != 0.0
    x = _link_reading(state, x)
    e = ref[0] - x
    f_req = (params[_P_LKM2] * ar + ref[8] + params[_P_LKMU] * vr - dhat
             + params[_P_LKKP] * e + params[_P_LKKD] * (vr - vhat)
             + params[_P_LKKI] * state[_S_LKI])
    # the deflection asked for, low-pass filtered (the encoder's counts and the force
    # estimate's noise would otherwise reach the stiff coil loop amplified Kc/Keq times)
    tq = params[_P_LKQF]
    state[_S_LKQ] = (tq * state[_S_LKQ] + Tp * f_req / params[_P_LKKEQ]) / (tq + Tp)
    q_req = state[_S_LKQ]
    q = state[_S_XC] - x
    if park:
        q_req = state[_S_PKXC] - x                    # the coil's commanded position
    # the coil and fin's common velocity: the known forces on the two as one body
    # integrated, pulled to the measured coil velocity below the crossover (the
    # 1.7 kHz coil-fin mode, which the coil velocity carries, stays out of the damping)
    wx = params[_P_LKTF]
    if wx > 0.0:
        fk = params[_P_OKF] * state[_S_LKIM] - state[_S_FLNOW] - state[_S_FCPREV]
        state[_S_LKVC] += Tp * fk / params[_P_LKMC]
        state[_S_LKVC] += min(wx * Tp, 1.0) * (vc - state[_S_LKVC])
    else:
        state[_S_LKVC] = vc
    fm = (params[_P_LKMC] * ar + state[_S_FLNOW] + ref[7]
          + params[_P_LKCP] * (q_req - q) + params[_P_LKCD] * (vr - state[_S_LKVC])
          + params[_P_LKCI] * state[_S_LKIC])
    if (state[_S_LKSTK] != 0.0 and abs(e) > params[_P_LKEDB] and params[_P_LKFS0] > 0.0
            and not park):
        # the table sticks off target: the coil, resting too, is moved against its own
        # break-away friction (the model's, times the learnt scale)
        fm += math.copysign(params[_P_LKFC0] * state[_S_LKFS] / params[_P_LKFS0], q_req - q)
    state[_S_LKIC] += Tp * (q_req - q)
    if not park:
        state[_S_LKI] += Tp * e
    return fm / params[_P_OG]


@package_cached
@njit
def _cascade_kernel(k, t, y, ref, state, params, u):
    """One tick: outer loops every NDIV ticks, current loop every tick.

    ``y = [pos_table, i_coil, vel_table, vel_coil]``,
    ``ref = [x_r(t), v_r(t), a_r(t + lead), v_r(t + lead), a_f(t + lead)]`` (``a_f``:
    the friction part of the acceleration column, for the observer), optionally followed
    by test signals added to the position feedback of the position PI, the velocity
    feedback of the damping term and the current feedback of the current PI
    (columns 5-7, for a frequency-response measurement); writes
    ``u = [u_cmd, i_ref, U_c, x_ref, v_est, d_hat]``.

    With the in-loop observer on (:mod:`stagectl.stages.vcm_xy.cascade_observer`), its
    velocity estimate replaces the filtered difference in the damping loop and/or
    its disturbance-force estimate is added to the force compensation.

    The reference velocity of the damping feedback goes through the same
    differencing and filter as the measured one, so that their difference holds the
    tracking error only; the feed-forward terms (inertia, friction, viscous part
    of eq 24) use the reference ``lead`` seconds ahead, the lag of the current loop.
    With the coil velocity as damping feedback the integral of its error, the
    coil's position error, gets the stiffness ``Kpc`` (frozen with the position
    integral at the current limit).
    """
    ndiv = int(params[_P_NDIV])
    if state[_S_XCON] == 0.0:
        state[_S_XCON] = 1.0
        state[_S_XC] = y[0]
    else:
        state[_S_XC] += 0.5 * params[_P_TP] / ndiv * (y[3] + state[_S_VCPREV])
    state[_S_VCPREV] = y[3]
    if k % ndiv == 0:
        x = y[0]
        Tp = params[_P_TP]
        xr, vr, ar, vlead = ref[0], ref[1], ref[2], ref[3]
        if state[_S_FIRST] != 0.0:
            state[_S_XPREV] = x
            state[_S_XRPREV] = xr
            state[_S_FIRST] = 0.0
        raw = (x - state[_S_XPREV]) / Tp                   # backward difference
        raw_r = (xr - state[_S_XRPREV]) / Tp
        if params[_P_VSRC] == 1.0:
            raw = y[2]                                     # table velocity sensor
            raw_r = vr
        elif params[_P_VSRC] == 2.0:
            raw = y[3]                                     # coil velocity sensor
            raw_r = vr
        tf = params[_P_TFV]
        state[_S_VF] = (tf * state[_S_VF] + Tp * raw) / (tf + Tp)
        state[_S_VRF] = (tf * state[_S_VRF] + Tp * raw_r) / (tf + Tp)
        state[_S_XPREV] = x
        state[_S_XRPREV] = xr
        v2 = state[_S_VF]
        vrf = state[_S_VRF]
        dcomp = 0.0
        dhat, vhat, fhat = 0.0, 0.0, 0.0
        if params[_P_LKON] != 0.0:
            if k == 0:
                state[_S_LKFS] = params[_P_LKFS0]         # the model's static friction
                state[_S_LKE0] = math.nan
                state[_S_LKARR] = 0.0
            state[_S_LKIM] = state[_S_IACC] / state[_S_NACC] if state[_S_NACC] > 0.0 else 0.0
            # the link force from the measured deflection (coil position less table position)
            ivh = _S_XHAT + int(params[_P_OIV])
            state[_S_FLPREV] = state[_S_FLNOW]
            vcl = state[_S_LKVC] if params[_P_LKTF] > 0.0 else y[3]
            _link_park(state, params, ref, x, Tp)
            xl = _link_reading(state, x)
            state[_S_FLNOW] = (params[_P_LKKEQ] * (state[_S_XC] - xl)
                               + params[_P_LKC2] * (vcl - state[ivh]))
        if params[_P_OON] != 0.0:
            dhat, vhat, fhat = _observer_update(y, state, params)
            if params[_P_OVEL] != 0.0:
                v2 = vhat                                  # Kalman velocity instead of the difference
                vrf = vr
        cerr_before = state[_S_CERR]
        if params[_P_VSRC] == 2.0:
            state[_S_CERR] += Tp * (raw_r - raw)          # coil position error x_r + d - x_coil
        # sign(v_r) of eq 22, with a linear zone |v_r| < v_lin so that the
        # compensation fades out as the reference comes to rest
        vlin = params[_P_VLIN]
        if vlin > 0.0:
            sgn = min(max(vlead / vlin, -1.0), 1.0)
        else:
            sgn = 0.0
            if vlead > 0.0:
                sgn = 1.0
            elif vlead < 0.0:
                sgn = -1.0
        # optional Stribeck shape of eq 5: Fc + (Fst - Fc) exp(-(v/vs)^2), relative to Fc
        vsb = params[_P_VS]
        if vsb > 0.0:
            sgn *= stribeck_magnitude(vlead, 1.0, params[_P_FSTR], vsb)
        if params[_P_OON] != 0.0:
            # estimated force (load, and the friction scale times the shape), as a voltage
            dcomp = -params[_P_OFRIC] * (dhat + fhat * sgn) / params[_P_OG]
            if params[_P_OVST] > 0.0:
                dcomp = _breakaway(state, params, dcomp, vhat, vr, xr - x, Tp)
            state[_S_DHAT] = dhat + fhat * sgn
        state[_S_SPREV] = sgn
        pos = params[_P_POS:_P_POS + N_PARAMS]
        spos = state[_S_POS:_S_POS + N_STATE]
        i_before = spos[S_I]
        # optional test signals (frequency-response measurement): reference columns
        # 4 and 5 are added to the position and velocity feedback of their own loop
        ninj = ref.shape[0]
        nref = int(params[_P_NREF]) if params[_P_NREF] > 0.0 else 5
        x_pi = x + ref[nref] if ninj > nref else x
        v2_fb = v2 + ref[nref + 1] if ninj > nref + 1 else v2
        u_p = pid_step(pos, spos, xr, x_pi)                # spring + integral, eq 26
        sfi_before = state[_S_SFI]
        lki_before = state[_S_LKI]
        lkic_before = state[_S_LKIC]
        u_link = 0.0
        if params[_P_LKON] != 0.0:
            u_link = _link_law(state, params, ref, x, y[3], dhat, vhat, Tp)
        if params[_P_SFON] != 0.0:
            # state feedback on the plant-model observer replaces spring, integral and damping
            fn = params[_P_SFFC] + params[_P_SFFT]
            if fn > 0.0:
                # the friction-level state's regressor: the nominal friction, viscous included
                state[_S_SPREV] = (ref[7] + ref[8] + params[_P_SFMU] * ref[6]) / fn
            u_p, dcomp = _state_feedback(state, params, ref, x_pi, y[3], Tp)
            v2_fb = vrf
        kv, kv0, kv1 = params[_P_KV], params[_P_KV0], params[_P_KV1]
        uc = (params[_P_KA] * ar + params[_P_KF] * sgn       # eqs 21, 22
              + kv * kv0 * (vrf - v2_fb) + kv * (kv1 - kv0) * vlead   # eq 24, split
              + params[_P_KPC] * state[_S_CERR]
              + dcomp
              + u_p)
        if params[_P_LKON] != 0.0:
            uc = u_link                                     # the link-force loop's motor force
        iref = params[_P_KIC] * uc                          # eq 23
        imax = params[_P_IMAX]
        if iref > imax or iref < -imax:
            # anti-windup of the position integral: no integration into the limit
            if (iref > imax and xr - x > 0.0) or (iref < -imax and xr - x < 0.0):
                spos[S_I] = i_before
                state[_S_CERR] = cerr_before
                state[_S_SFI] = sfi_before
                state[_S_LKI] = lki_before
                state[_S_LKIC] = lkic_before
            iref = min(max(iref, -imax), imax)
        state[_S_IREF] = iref
        state[_S_UC] = uc
        state[_S_VLEAD] = vlead
        # the fixed friction compensation applied (eq 22 and the coil profile's friction terms)
        state[_S_UFPREV] = params[_P_KF] * sgn + params[_P_KA] * ref[4]
        if params[_P_SFON] != 0.0 or params[_P_LKON] != 0.0:
            state[_S_FCPREV] = ref[7]
            state[_S_FTPREV] = ref[8]

    state[_S_IACC] += y[1]                                 # mean coil current over the period
    state[_S_NACC] += 1.0
    cur = params[_P_CUR:_P_CUR + N_PARAMS]
    scur = state[_S_CUR:_S_CUR + N_STATE]
    nref = int(params[_P_NREF]) if params[_P_NREF] > 0.0 else 5
    i_fb = y[1] + ref[nref + 2] if ref.shape[0] > nref + 2 else y[1]   # test signal
    u[0] = (pid_step(cur, scur, state[_S_IREF], i_fb)      # current loop, Fig 7
            + params[_P_KBFF] * state[_S_VLEAD])            # back-EMF U_B of Fig 7
    u[1] = state[_S_IREF]
    u[2] = state[_S_UC]
    u[3] = ref[0]
    u[4] = state[_S_VF]
    u[5] = state[_S_DHAT]
