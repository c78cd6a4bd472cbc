"""The Y link-force loop (``position_loop = "link"``, :meth:`CascadeGains.link_design`).

Sources: the Y axis model of Wang et al. 2014 (eqs 15-17: coil Mr, connection K1/C1, fin
M1, link Keq/C2, table M2; friction eq 5 split by ``friction_coil_share``); the 2 mm step
and its +-1.5 um band (section 3); the robust target of 75 ms / 1.5 % overshoot and the
design of the loops (critically damped table loop, PD coil loop) are this library's.
"""

import dataclasses
import math

import numpy as np
import pytest

from stagectl.cli import main
from stagectl.errors import StagectlInputError
from stagectl.stages.vcm_xy.cascade import CascadeGains, simulate_axis, step_reference
from stagectl.stages.vcm_xy.cascade_observer import AxisObserver, _model, link_loop_gains
from stagectl.stages.vcm_xy.experiments import robust as vr
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.scale import scale_vcm_params

P, _ = load_vcm()
G = CascadeGains.link_design(P)


def test_link_loop_gains_place_the_designed_poles():
    K, C, KI, m2, mc, keq, c2, kc, cc, mu, *_ = link_loop_gains(P, G)
    assert (m2, mc, keq, c2, mu) == (P.M2, P.Mr + P.M1, P.Keq, P.C2, P.mu)
    assert KI == 0.0                                   # the observer carries the friction
    # table loop with the link force as its actuator: M2 s^2 + C s + K, a double root at -w
    r = np.roots([m2, C, K])
    np.testing.assert_allclose(r, [-G.state_bandwidth] * 2, rtol=1e-6)
    # coil loop: (Mr + M1) s^2 + Cc s + Kc, natural frequency w_c, damping z_c
    rc = np.roots([mc, cc, kc])
    np.testing.assert_allclose(np.abs(rc), G.link_coil_bandwidth, rtol=1e-12)
    assert -rc[0].real / np.abs(rc[0]) == pytest.approx(G.link_coil_damping, rel=1e-12)
    # the coil loop is the faster one (the table loop sees the link force it asks for)
    assert G.link_coil_bandwidth > 2 * G.state_bandwidth


def test_table_observer_estimate_converges_to_a_known_load():
    # offline: a table M2 pushed by a known link force against a constant 3 N load,
    # simulated exactly (continuous solution between samples, quantised encoder)
    import scipy.linalg

    ob = AxisObserver.design(P, "y", G).obs
    A, B, H, *_ = _model(P, "y", "table")
    dt = ob.dt
    M = np.zeros((3, 3))
    M[:2, :2], M[:2, 2:] = A, B
    E = scipy.linalg.expm(M * dt)
    q = P.encoder_resolution
    for quantised in (False, True):
        x = np.zeros(2)
        xh = np.zeros(3)
        hist = []
        for k in range(6000):
            f = 2.0 * np.sin(2 * np.pi * 20 * k * dt) + 5.0   # known force [N]
            x = E[:2, :2] @ x + E[:2, 2] * (f - 3.0)          # the load -3 N acts with it
            z = q * np.round(x[0] / q) if quantised else x[0]
            xp = ob.F @ xh + ob.G[:, 0] * f
            xh = xp + ob.K[:, 0] * (z - ob.H[0] @ xp)
            hist.append(xh[2])
        if quantised:       # the 0.5 um counts leave a noisy estimate: its mean
            assert np.mean(hist[-2000:]) == pytest.approx(-3.0, abs=0.05)
        else:
            assert hist[-1] == pytest.approx(-3.0, abs=1e-6)


def test_in_loop_estimate_is_the_friction_the_model_assumed_but_the_plant_lacks():
    # a frictionless plant (Fc, Fst, mu scaled by 0): at the step's top speed the table
    # observer's estimate is the nominal friction the loop applied, Coulomb share of the
    # table plus viscous mu v (model values, section 2.2)
    plant = scale_vcm_params(P, {"friction": 0.0})
    traj = step_reference(0.0, 2e-3, axis="y", duration=0.1)
    r = simulate_axis(P, "y", G, traj, t_final=0.1, plant_params=plant, friction=False)
    i = int(np.argmax(r["vel_table"]))
    v = r["vel_table"][i]
    want = P.Fc * (1 - P.friction_coil_share) * (1 + (P.Fst / P.Fc - 1) * np.exp(-(v / P.vs) ** 2)) + P.mu * v
    assert r["d_hat"][i] == pytest.approx(want, rel=0.1)


@pytest.mark.parametrize("scales", [{"friction": 2.0}, {"mass": 0.8}, {"friction": 0.0}])
def test_link_loop_meets_the_robust_step_target(scales):
    # the cases the state-feedback loop misses (2x friction ends 1.7 um off, mass 0.8
    # settles at 186 ms, no friction overshoots 5.6 %)
    row = vr.step_case(P, "y", vr.controller(P, "y", "link"), scales)
    assert row["meets_target"], row


def test_coil_and_fin_velocity_keeps_the_coil_connection_mode_out_of_the_damping():
    # the 1.7 kHz coil-fin mode (K1 between Mr and M1): damping the measured coil velocity
    # at this coil-loop bandwidth drives it at the supply; the common velocity of coil and
    # fin (known forces integrated, crossover 500 rad/s) keeps most of it out.  Measured
    # resting after the step (the drive's RMS voltage): on a plant with half the friction
    # 0 V against 38 V; with twice the friction the settle-and-hold stick logic stops the
    # table in either case, 0 V (it hunted +-0.5 um at 20-30 V RMS without it, and with
    # half the friction 10 V: the quantised encoder kept a limit cycle going)
    traj = step_reference(0.0, 2e-3, axis="y", duration=0.2)

    def rest_voltage(g, friction):
        plant = scale_vcm_params(P, {"friction": friction})
        r = simulate_axis(P, "y", g, traj, t_final=0.2, plant_params=plant)
        return float(np.std(r["U"][r.t > 0.12]))

    assert rest_voltage(G, 2.0) < 1.0
    ok = rest_voltage(G, 0.5)
    bad = rest_voltage(dataclasses.replace(G, link_velocity_crossover=0.0), 0.5)
    assert ok < 1.0 and bad > 30.0


def test_link_loop_configuration_errors_name_what_is_wrong():
    with pytest.raises(StagectlInputError, match="Y axis"):
        CascadeGains.link_design(P, "x")
    with pytest.raises(StagectlInputError, match="Y axis"):
        vr.controller(P, "x", "link")
    with pytest.raises(StagectlInputError, match="stiction must be one of"):
        CascadeGains.link_design(P, stiction="ramp")
    with pytest.raises(StagectlInputError, match="needs observer_form 'table'"):
        dataclasses.replace(G, observer_form="full")
    with pytest.raises(StagectlInputError, match="position_loop 'link' needs"):
        dataclasses.replace(G, link_coil_bandwidth=0.0)
    with pytest.raises(StagectlInputError, match="observer of position_loop 'link'"):
        dataclasses.replace(G, position_loop="cascade")
    # the CLI's stability check replaces the loop by the plain cascade: allowed
    plain = dataclasses.replace(G, position_loop="cascade", friction_compensation="fixed")
    assert not plain.uses_observer


def test_cli_link_flag(capsys):
    assert main(["step", "--axis", "x", "--friction", "link"]) == 2
    err = capsys.readouterr().err
    assert "--friction link" in err and "Y axis" in err and "Traceback" not in err
    assert main(["step", "--axis", "y", "--friction", "link", "--gains", "paper-sim"]) == 2
    assert "--gains design-rule" in capsys.readouterr().err
    # the link loop is tuned on Y (tests/test_tuning_cascade.py), not on X
    assert main(["tune", "--stage", "vcm-x", "--friction", "link"]) == 2
    assert "Y axis" in capsys.readouterr().err
    assert main(["tune", "--stage", "vcm-y", "--friction", "state"]) == 2
    assert "not tuned" in capsys.readouterr().err
    # flags the link problem does not pose are refused on it, not ignored
    for flag in (["--ms", "3"], ["--voltage-headroom", "1.5"]):
        assert main(["tune", "--stage", "vcm-y", *flag]) == 2
        err = capsys.readouterr().err
        assert f"{flag[0]}: not posed for the Y link-force loop" in err and "Traceback" not in err
    with pytest.raises(SystemExit) as exc:
        main(["step", "--help"])
    assert exc.value.code == 0
    assert "Y link" in " ".join(capsys.readouterr().out.split())     # the default, said


@pytest.mark.parametrize("opts", [{"velocity": "kf"}, {"objective": "itae"}])
def test_tune_y_default_falls_back_to_the_fixed_compensator(opts):
    # Y's default structure (the link loop) is tuned for the settle objective with the
    # backward difference; with other options and no --friction, tune starts from the
    # fixed compensator, as `stagectl step` runs it with those options
    import argparse

    from stagectl.cli.tune import start_gains

    args = argparse.Namespace(**{"velocity": None, "friction": None, "objective": "settle",
                                 "compare": False, "ms": None, "voltage_headroom": None,
                                 **opts})
    g = start_gains(P, None, "y", args)
    assert g.position_loop == "cascade" and g.friction_compensation == "fixed"
    for compare in (False, True):          # the derivative-free peer tunes the link loop too
        assert start_gains(P, None, "y", argparse.Namespace(
            velocity=None, friction=None, objective="settle", compare=compare, ms=None,
            voltage_headroom=None)).position_loop == "link"


def test_derivative_free_peer_moves_the_link_loops_fields(monkeypatch):
    # --compare on Y: Nelder-Mead on the simulator over the link tuner's decision vector,
    # from the link tuner's start (the deflection filter, off in the design, at one
    # outer period); the cascade's gains stay.  Its first n + 1 evaluations are the
    # initial simplex: the start, then each link field alone scaled by exp(0.5), each
    # scored by a real simulation (an exception would cost 1e3 s, an unsettled run 0.12 s;
    # in 60 ms the start does not settle, scaling the coil bandwidth or the state
    # bandwidth up settles it)
    from stagectl.stages.vcm_xy.tuning import baseline
    from stagectl.stages.vcm_xy.tuning.link import LINK_TUNED_FIELDS, link_start
    from stagectl.stages.vcm_xy.tuning.cascade import CascadeProblem

    seen = []
    real = baseline.simulator_cost

    def spy(plants, axis, g, problem, **kw):
        c = real(plants, axis, g, problem, **kw)
        seen.append((g, c))
        return c

    monkeypatch.setattr(baseline, "simulator_cost", spy)
    start = link_start(G)
    assert G.link_force_filter == 0 and start.link_force_filter == 1.0 / G.position_rate
    pr = CascadeProblem(move_times=(0.036,), ms_max=math.inf)
    n = len(LINK_TUNED_FIELDS)
    r = baseline.derivative_free_cascade([P], "y", start, pr, max_evaluations=n + 1,
                                         fields=LINK_TUNED_FIELDS, duration=0.06)
    assert len(seen) == n + 1 == r["evaluations"]
    assert all(getattr(seen[0][0], k) == getattr(start, k) for k in LINK_TUNED_FIELDS)
    for i, k in enumerate(LINK_TUNED_FIELDS):
        g = seen[i + 1][0]
        assert getattr(g, k) == pytest.approx(getattr(start, k) * math.exp(0.5), rel=1e-12), k
        assert all(getattr(g, o) == getattr(start, o) for o in LINK_TUNED_FIELDS if o != k), k
    costs = [c for _, c in seen]
    assert all(0.0 < c <= 2 * 0.06 for c in costs)            # simulated, no exception
    assert min(costs) < 2 * 0.06                               # some settle in 60 ms
    assert r["cost"] == min(costs)
    g = r["gains"]
    assert all(getattr(g, k) == getattr(start, k) for k in ("Ka", "KF", "Kv", "Kp", "KI"))


#: the link loop with the model file's slip band (1.5 counts) and ramp (55/s)
G_SLIP = CascadeGains.link_design(P, design=dataclasses.replace(
    P.design, link_slip_counts_y=1.5, link_breakaway_rate_y=55.0))


def _stiction_kernel(slip_band=True):
    """The link loop's stick logic with the packed parameters of ``G_SLIP`` (without its
    slip band and supervisor for ``slip_band=False``), fresh state."""
    from stagectl.stages.vcm_xy import _kernel as kn
    from stagectl.stages.vcm_xy.controller import CascadeController

    traj = step_reference(0.0, 2e-3, axis="y", duration=0.1)
    params = CascadeController(G_SLIP, traj, axis="y",
                               observer=AxisObserver.design(P, "y", G_SLIP)).params
    if not slip_band:
        params = params.copy()
        params[kn._P_LKSLP] = 0.0
    state = np.zeros(kn._NS)
    state[kn._S_LKFS] = params[kn._P_LKFS0]          # the kernel's start: the model's level
    state[kn._S_LKE0] = np.nan
    return kn, params, state


@pytest.mark.parametrize("slip_band", [True, False])
def test_stuck_table_flickering_on_a_count_edge_is_still_pushed(slip_band):
    # a table stuck 2 counts short of its target, resting on a count's edge: the encoder
    # noise flickers the reading by one count every 5th tick and the velocity estimate
    # spikes past the release speed with it.  Within the slip band (1.5 counts) the push
    # resumes and its ramp builds up; without it every flicker restarted the push at
    # its first level and a table off target stayed stuck (ISO 230-2 readings on Y)
    kn, params, state = _stiction_kernel(slip_band)
    Tp = 1.0 / G_SLIP.position_rate
    vst = params[kn._P_LKVST]
    ref = np.zeros(9)                                 # reference at rest on the target
    q = P.encoder_resolution
    push = []
    for k in range(200):                              # 20 ms
        flick = k % 5 == 4
        e = 3 * q if flick else 2 * q
        d = kn._link_stiction(state, params, ref, e, 0.0, 5 * vst if flick else 0.0, vst, Tp)
        if not flick:
            push.append(-(d - ref[8]))                # the force towards the target
    fs = state[kn._S_LKFS]
    first = G_SLIP.link_breakaway_share * fs
    ramp = G_SLIP.breakaway_rate * fs * 0.02               # what 20 ms of ramp adds
    if slip_band:
        assert push[-1] >= first + 0.7 * ramp
    else:
        assert push[-1] <= first + 0.1 * ramp


def test_a_table_that_slipped_past_the_slip_band_starts_a_new_push():
    # the push resumes only around where the table stuck: once the encoder has moved
    # more than the slip band (or one count closer to the target), the next stick
    # starts from the first level again
    kn, params, state = _stiction_kernel()
    Tp = 1.0 / G_SLIP.position_rate
    vst = params[kn._P_LKVST]
    ref = np.zeros(9)
    q = P.encoder_resolution
    for _ in range(100):
        kn._link_stiction(state, params, ref, 4 * q, 0.0, 0.0, vst, Tp)
    built = state[kn._S_LKRAMP]
    assert built > 0
    assert G_SLIP.link_slip_band == pytest.approx(1.5 * q)
    assert G.link_slip_band == pytest.approx(1.5 * q)  # the model file's
    kn._link_stiction(state, params, ref, 2 * q, 0.0, 5 * vst, vst, Tp)   # slipped 2 counts
    d = kn._link_stiction(state, params, ref, 2 * q, 0.0, 0.0, vst, Tp)
    assert -(d - ref[8]) == pytest.approx(G_SLIP.link_breakaway_share * state[kn._S_LKFS])
    assert state[kn._S_LKRAMP] < 0.1 * built


@pytest.mark.parametrize("supervisor", [True, False])
def test_a_push_that_brought_the_table_into_the_target_count_ends_there(supervisor):
    # settle and hold: a table stuck 1 count off target is pushed; it breaks away and
    # reads the target count while still sliding (the velocity estimate past the release
    # speed, the observer's estimate still the push).  3 readings in the count end the
    # push: the compensation is the nominal alone (0 estimate) and stays so through a
    # one-reading flicker out of the count; 2 readings out in a row are a new stick.
    # Without it the push went on through the observer's estimate and the table slid
    # through the count and back (2x friction: +-0.5 um, 20-30 V RMS at rest)
    kn, params, state = _stiction_kernel(supervisor)
    Tp = 1.0 / G_SLIP.position_rate
    vst = params[kn._P_LKVST]
    ref = np.zeros(9)
    q = P.encoder_resolution
    for _ in range(50):                               # stuck 1 count short: pushed
        d = kn._link_stiction(state, params, ref, q, 0.0, 0.0, vst, Tp)
    push = d - ref[8]
    assert push < 0.0                                 # towards the target (e > 0)
    out = [kn._link_stiction(state, params, ref, 0.0, push, 5 * vst, vst, Tp)
           for _ in range(10)]                         # sliding in the target count
    out += [kn._link_stiction(state, params, ref, q, push, 5 * vst, vst, Tp)]   # a flicker
    out += [kn._link_stiction(state, params, ref, 0.0, push, 0.0, vst, Tp) for _ in range(5)]
    if supervisor:
        assert out[:2] == [push, push]                # 2 readings: the push still on
        assert all(d == 0.0 for d in out[2:])         # then ended, through the flicker
        for _ in range(2):                            # 2 readings out of the count
            d = kn._link_stiction(state, params, ref, q, push, 0.0, vst, Tp)
        assert d - ref[8] < 0.0                       # a new push
    else:
        assert all(abs(d - push) < 1e-12 * abs(push) for d in out[:10])



def test_a_held_table_near_a_count_edge_leaves_the_drive_quiet():
    # encoder noise (0.05 um, as the ISO 230-2 test's) on a 2 mm + 0.1 um step: the table
    # rests in the target count near its edge and the noise flickers single readings one
    # count out; static friction holds the table.  While the settle-and-hold supervisor
    # holds, the loops and the table observer see the held reading of the target count:
    # the drive rests at 0.0 V RMS.  Acted on, the flicker went through the table
    # stiffness, the observer's velocity and the coil loop: 7.8 V (Y ISO dwells: up to
    # 28 V, 51 of 70 readings above 1 V on seed 1)
    target = 2e-3 + 0.1e-6
    traj = step_reference(0.0, target, axis="y", duration=0.2)
    r = simulate_axis(P, "y", G, traj, t_final=0.3, noise_std=0.05e-6,
                      rng=np.random.default_rng(1))
    rest = r.t > 0.2
    assert abs(np.mean(r["pos_table"][rest]) - target) < 0.5 * P.encoder_resolution
    assert np.std(r["U"][rest]) < 1.0


@pytest.mark.parametrize("park", [True, False])
def test_a_resting_table_is_parked_at_the_edge_of_its_count(park):
    # encoder noise (0.05 um, as the ISO 230-2 test's) on 2 mm steps with 0.8, 1 and 1.25x
    # the model's friction: the table comes to rest anywhere in the target count (here
    # 0.09-0.19 um above the target).  Parked (the coil creeps the table on until it reads
    # the next count), it rests at the count's upper edge, target + q/2 (the edge nearest a
    # target in the count's middle), within 0.075 um whatever the friction, and the drive
    # is quiet; unparked, two of them rest 0.16-0.17 um from the edge and the one nearest
    # it chatters the drive by 3.6 V RMS
    q = P.encoder_resolution
    g = G if park else dataclasses.replace(G, link_park_delay=0.0)
    assert G.link_park_delay == P.design.link_park_delay_y > 0.0
    off, drive = [], []
    for friction in (0.8, 1.0, 1.25):
        traj = step_reference(0.0, 2e-3, axis="y", duration=0.2)
        r = simulate_axis(P, "y", g, traj, t_final=0.9, noise_std=0.05e-6,
                          rng=np.random.default_rng(1),
                          plant_params=scale_vcm_params(P, {"friction": friction}))
        rest = r.t > 0.8
        off.append(abs(np.mean(r["pos_table"][rest]) - (2e-3 + 0.5 * q)))
        drive.append(np.std(r["U"][rest]))
    if park:
        assert max(off) < 0.075e-6 and max(drive) < 1.0
    else:                                   # without it the rest point spreads over the count
        assert max(off) > 0.15e-6


def test_a_slow_move_is_not_a_rest_for_the_parking():
    # a 60 um move in 1 s (peak 90 um/s, below the stick speed the supervisor's "at rest"
    # uses) with the ISO test's encoder noise: the reference moves all the time, so the
    # parking must not freeze the table on its last reading (it did: -53.7 um at the end,
    # -23.7 um at 0.5 s), and the table tracks as with the parking off (final 0.14 um)
    from stagectl.trajectories import ParabolicMove

    assert 1.5 * 60e-6 / 1.0 < G.stick_velocity
    errs = []
    for g in (G, dataclasses.replace(G, link_park_delay=0.0)):
        r = simulate_axis(P, "y", g, ParabolicMove(0.0, 60e-6, duration=1.0, axis="y"), t_final=1.1,
                          noise_std=0.05e-6, rng=np.random.default_rng(1))
        errs.append(np.abs(r["pos_table"] - r["x_ref"])[r.t > 0.3])
    assert errs[0].max() < 2e-6 and errs[1].max() < 2e-6, (errs[0].max(), errs[1].max())
