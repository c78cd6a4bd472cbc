"""Frequency-domain loop analysis: margins of textbook loops, sample-and-hold phase lag,
python-control tools on stagectl plants, discrete bandwidth, H1 estimate, the cascade's
linearised loops against the nonlinear simulator, and the ``loops`` / ``frf`` CLI."""

import json
import math
import warnings

import control as ct
import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from stagectl.analysis.frf import h1_estimate, multisine
from stagectl.stages.vcm_xy.frf import simulated_vcm_frf
from stagectl.analysis.loops import check_nesting, analyse, notch_filter, pid_loop
from stagectl.stages.pzt_xy.loops import pzt_pid_loops
from stagectl.stages.vcm_xy.loops import vcm_cascade_loops
from stagectl.analysis.margins import bandwidth, evaluate, loop_margins  # noqa: E402
from stagectl.analysis.systems import lift, sampled, subsystem, upsample  # noqa: E402
from stagectl.cli import main  # noqa: E402
from stagectl.stages.vcm_xy.cascade import CascadeGains  # noqa: E402
from stagectl.control.pid import DiscretePID  # noqa: E402
from stagectl.errors import StagectlInputError  # noqa: E402
from stagectl.stages.vcm_xy.params import load_vcm
from stagectl.stages.vcm_xy.plants import vcm_axis_with_drive, vcm_dc_gains  # noqa: E402


@pytest.fixture(scope="module")
def vcm():
    return load_vcm()[0]


def _ct_margins(L):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gm, pm, _, wpc, wgc, _ = ct.stability_margins(L)
    return gm, pm, wpc, wgc


# Textbook loops with hand values (Åström & Murray, Feedback Systems, 2nd ed., ex. 10.9 /
# 11.x style): L = 1/(s(s+1)): w_c^4 + w_c^2 = 1 -> w_c = 0.7862, PM = 90 - atan(w_c);
# L = 2/(s+1)^3: phase crossover at atan(w) = 60 deg -> w = sqrt(3), |L| = 2/8 -> GM =
# 20 log10(4); |L| = 1 at w^2 = 2^(2/3) - 1, PM = 180 - 3 atan(w).
_wc1 = math.sqrt((math.sqrt(5) - 1) / 2)
_wc2 = math.sqrt(2 ** (2 / 3) - 1)
TEXTBOOK = [
    (ct.tf([1], [1, 1, 0]), _wc1, 90 - math.degrees(math.atan(_wc1)), math.inf),
    (ct.tf([2], [1, 3, 3, 1]), _wc2, 180 - 3 * math.degrees(math.atan(_wc2)), 20 * math.log10(4)),
    (ct.tf([4], [1, 2, 0]), math.sqrt(-2 + math.sqrt(4 + 16)),         # w^2 (w^2 + 4) = 16
     180 - 90 - math.degrees(math.atan(math.sqrt(-2 + math.sqrt(20)) / 2)), math.inf),
]


@pytest.mark.parametrize("L, wc, pm, gm", TEXTBOOK)
def test_textbook_margins_against_hand_values_and_python_control(L, wc, pm, gm):
    m = loop_margins(L)
    assert m.crossover_hz * 2 * math.pi == pytest.approx(wc, rel=1e-6)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-4)
    if math.isinf(gm):
        assert math.isinf(m.gain_margin_db)
    else:
        assert m.gain_margin_db == pytest.approx(gm, abs=1e-4)
    cgm, cpm, _, cwgc = _ct_margins(L)
    assert m.phase_margin_deg == pytest.approx(cpm, abs=1e-3)
    assert m.crossover_hz * 2 * math.pi == pytest.approx(cwgc, rel=1e-5)
    if math.isfinite(gm):
        assert m.gain_margin_db == pytest.approx(20 * math.log10(cgm), abs=1e-3)
    assert m.stable


@pytest.mark.parametrize("L, wc, pm, gm", TEXTBOOK)
def test_discrete_margins_and_disk_margin_against_python_control(L, wc, pm, gm):
    Ld = ct.c2d(ct.ss(L), 0.05)
    m = loop_margins(Ld)
    cgm, cpm, cwpc, cwgc = _ct_margins(Ld)
    assert m.phase_margin_deg == pytest.approx(cpm, abs=0.05)
    assert m.crossover_hz * 2 * math.pi == pytest.approx(cwgc, rel=1e-3)
    if np.isfinite(cgm):
        assert m.gain_margin_db == pytest.approx(20 * math.log10(cgm), abs=0.05)
    w = np.geomspace(1e-3, 0.999 * math.pi / 0.05, 4000)
    dm, _, _ = ct.disk_margins(Ld, w)
    assert m.disk_margin == pytest.approx(float(dm), rel=1e-3)
    # sampling costs phase: the discrete margin is below the continuous one
    assert m.phase_margin_deg < pm


def _integrator():
    return ct.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], inputs=["u"], outputs=["y"], name="int")


def _random_ss(rng, n, dt=0.0):
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    B, C = rng.standard_normal((n, 1)), rng.standard_normal((1, n))
    sys = ct.ss(A, B, C, rng.standard_normal((1, 1)))
    return ct.c2d(sys, dt) if dt else sys


def test_batched_state_space_response_is_python_controls_own(vcm):
    # evaluate() solves the points in blocks instead of python-control's loop over them;
    # it must give python-control's numbers to the last bit (the margins and the tuners'
    # Ms read them), across a block boundary (600 > 256 points), continuous and sampled
    rng = np.random.default_rng(11)
    w = np.logspace(-1, 4, 600)
    P = vcm_axis_with_drive(vcm, "x")
    systems = [P[0, 0], sampled(P[0, 0], 1e-4), _random_ss(rng, 4), _random_ss(rng, 7, 1e-3)]
    for sys in systems:
        assert sys.nstates > 1
        x = np.exp(1j * w * sys.dt) if ct.isdtime(sys, strict=True) else 1j * w
        ref = np.asarray(sys(x), dtype=complex).reshape(-1)
        assert np.array_equal(evaluate(sys, w), ref)
    # python-control's path where it applies: a transfer function, one state
    for sys in (ct.tf([1.0], [1.0, 2.0, 5.0]), ct.ss([[-2.0]], [[1.0]], [[3.0]], [[0.0]])):
        assert np.array_equal(evaluate(sys, w), np.asarray(sys(1j * w)).reshape(-1))


@pytest.mark.parametrize("delay", [0, 1, 2])
def test_zoh_and_delay_phase_lag_at_crossover(delay):
    """L = k T/(z - 1) z^-n: the zero-order hold of an integrator lags w T / 2 exactly
    and each sample of computation delay w T more, so PM = 90 - (w T / 2 + n w T)."""
    T, wc = 1e-3, 2 * math.pi * 20
    lp = pid_loop(DiscretePID(wc, dt=T), _integrator(), measure="y", drive="u",
                  delay_samples=delay)
    m = lp.margins()
    w = m.crossover_hz * 2 * math.pi
    expected = 90 - math.degrees(w * T / 2 + delay * w * T)
    assert m.phase_margin_deg == pytest.approx(expected, abs=1e-6)
    # |k T / (e^jwT - 1)| = 1 -> 2 sin(w T / 2) = k T: the crossover moves by < 0.1 %
    assert w == pytest.approx(2 / T * math.asin(wc * T / 2), rel=1e-9)


def test_bode_plot_of_two_indexed_subsystems_draws(vcm):
    Gx = subsystem(vcm_axis_with_drive(vcm, "x"), "vel_table", "u_cmd")
    Gy = subsystem(vcm_axis_with_drive(vcm, "y"), "vel_table", "u_cmd")
    assert "$" not in Gx.name + Gy.name
    fig = plt.figure()
    ct.bode_plot([Gx, Gy])
    fig.canvas.draw()                       # mathtext is parsed while drawing
    plt.close("all")
    Gd = sampled(Gx, 1e-4)
    assert Gd.name == "vcm_x_drive_vel_table_u_cmd_d" and Gd.input_labels == ["u_cmd"]


def test_velocity_dc_gain_and_interconnect_by_name(vcm):
    P = vcm_axis_with_drive(vcm, "x")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert np.isnan(ct.dcgain(P[["vel_table"], ["u_cmd"]]))       # why subsystem exists
    G = subsystem(P, "vel_table", "u_cmd")
    hand = vcm.Ks / (vcm.KB + vcm.Rm * vcm.mu / vcm.KF)   # module docstring of stagectl.stages.vcm_xy.plants
    assert float(ct.dcgain(G)) == pytest.approx(hand, rel=1e-9)
    assert float(ct.dcgain(G)) == pytest.approx(vcm_dc_gains(P)["vel_table/u_cmd"], rel=1e-9)
    Pd = sampled(P, 1e-4)
    pid = DiscretePID(1e4, 5e4, 30.0, dt=1e-4, tf=2e-4).to_statespace(
        reference="x_ref", measurement="pos_table", output="u_cmd")
    cl = ct.interconnect([Pd, pid], inputs=["x_ref"], outputs=["pos_table"], check_unused=False)
    assert float(np.squeeze(ct.dcgain(cl))) == pytest.approx(1.0, rel=1e-9)
    assert DiscretePID(1.0, dt=0.1).to_statespace().input_labels == ["r", "y"]


def test_discrete_bandwidth_matches_continuous():
    """Second-order closed loop: |T| = 1/sqrt(2) at
    w_b = wn sqrt(1 - 2 z^2 + sqrt((1 - 2 z^2)^2 + 1)) (Franklin, Powell & Emami-Naeini,
    Feedback Control of Dynamic Systems, sec. 6.1); python-control's default -3 dB."""
    wn, z = 10.0, 0.5
    half = -10 * math.log10(2)
    T = ct.tf([wn * wn], [1, 2 * z * wn, wn * wn])
    hand = wn * math.sqrt(1 - 2 * z * z + math.sqrt((1 - 2 * z * z) ** 2 + 1))
    assert bandwidth(T, half) == pytest.approx(hand, rel=1e-9)
    assert bandwidth(T) == pytest.approx(float(ct.bandwidth(T)), rel=1e-6)
    Td = ct.c2d(T, 1e-4, method="tustin", prewarp_frequency=hand)
    assert bandwidth(Td, half) == pytest.approx(hand, rel=1e-9)
    assert bandwidth(Td) == pytest.approx(float(ct.bandwidth(T)), rel=1e-4)
    assert bandwidth(ct.c2d(T, 1e-3), half) == pytest.approx(hand, rel=1e-2)     # ZOH: close
    # and inside loop_margins: T of L = wn^2 / (s (s + 2 z wn)) is the system above
    Lc = ct.tf([wn * wn], [1, 2 * z * wn, 0])
    assert loop_margins(Lc).bandwidth_hz * 2 * math.pi == pytest.approx(bandwidth(T), rel=1e-6)
    assert loop_margins(ct.c2d(Lc, 1e-4, method="tustin")).bandwidth_hz * 2 * math.pi == \
        pytest.approx(bandwidth(T), rel=1e-3)
    with pytest.raises(StagectlInputError, match="finite, nonzero DC gain"):
        bandwidth(ct.tf([1, 0], [1, 1]))


def test_lift_and_upsample():
    G = ct.c2d(ct.ss(ct.tf([1], [1, 2, 1])), 1e-3)
    Gl = lift(G, 4)
    u = np.repeat([1.0, -0.5, 2.0, 0.0, 0.3], 4)
    y_fast = ct.forced_response(G, U=u).outputs
    y_slow = ct.forced_response(Gl, U=u[::4]).outputs
    assert np.allclose(y_slow, y_fast[::4], atol=1e-12)
    slow = ct.c2d(ct.ss(ct.tf([5], [1, 5])), 4e-3)
    fast = upsample(slow, 4)
    w = np.array([3.0, 30.0, 300.0])
    zf = np.exp(1j * w * 1e-3)
    avg = sum(zf ** -k for k in range(4)) / 4
    assert np.allclose(evaluate(fast, w), evaluate(slow, w) * avg, rtol=1e-9, atol=0)


def test_h1_estimate_on_a_linear_plant_against_the_exact_response():
    rng = np.random.default_rng(3)
    G = ct.c2d(ct.ss(ct.tf([2 * math.pi * 20], [1, 2 * math.pi * 20])), 1e-3)
    ns, P = 500, 6
    lines = np.arange(1, 60, 3)
    d1 = multisine(ns, 1e-3, lines, rms=1.0, rng=rng)
    d = np.tile(d1, P + 1)
    y = ct.forced_response(G, U=d).outputs[ns:]          # steady state: drop a period
    H, coh = h1_estimate(d[ns:], y, ns, lines)
    exact = evaluate(G, 2 * math.pi * lines / (ns * 1e-3))
    assert np.allclose(H, exact, rtol=1e-9, atol=0)
    assert np.all(coh > 1 - 1e-9)
    noisy = y + 0.05 * rng.standard_normal(y.size)
    Hn, cn = h1_estimate(d[ns:], noisy, ns, lines)
    assert np.all(cn < 1.0) and np.all(cn > 0.5)
    assert np.max(np.abs(Hn / exact - 1)) < 0.2


def test_cascade_loops_nesting_and_margins(vcm):
    loops = vcm_cascade_loops(vcm, "x", CascadeGains.design_rule(vcm, "x"))
    m = analyse(loops)
    assert all(v.stable for v in m.values())
    assert [n["ok"] for n in check_nesting(m)] == [True, True]
    # the loop names and rates follow the controller
    assert loops["current"].dt == pytest.approx(1 / 40e3) and loops["position"].dt == 1e-4
    # the rigid-body design: position loop ~ K / (s (M s + C)) crosses near K/C = w / 2
    w = 9.55 / 0.06
    assert m["position"].crossover_hz * 2 * math.pi == pytest.approx(w / 2, rel=0.15)
    assert 45 < m["position"].phase_margin_deg < 90 and m["position"].Ms < 1.5


@pytest.mark.parametrize("gain_set, velocity_filter, unstable", [
    # the paper's simulation gains with a 0.2 ms velocity filter destabilise the coil /
    # guiding-fin K1 mode; the model file's Y filter (1 ms) keeps the design rule stable
    ("paper_sim", 2e-4, True),
    ("design_rule", None, False),
])
def test_y_axis_k1_mode_in_two_independent_models(vcm, gain_set, velocity_filter, unstable):
    """The lifted discrete loop and a continuous model of the same law agree on whether
    the Y cascade's coil / guiding-fin K1 mode is unstable."""
    import dataclasses

    g = getattr(CascadeGains, gain_set)(vcm, "y")
    if velocity_filter is not None:
        g = dataclasses.replace(g, velocity_filter=velocity_filter)
    L = vcm_cascade_loops(vcm, "y", g)["position"].L
    m = loop_margins(L)
    assert m.stable is not unstable
    if not unstable:
        assert m.phase_margin_deg > 45 and m.Ms < 2.0
    p = ct.poles(ct.feedback(L, 1))
    s = np.log(p[np.argmax(np.abs(p))]) / L.dt
    # continuous: plant + current PI + PD(coil velocity, filtered) + I on position
    G = vcm_axis_with_drive(vcm, "y")
    A, B, C = G.A, G.B[:, 0], G.C
    n = A.shape[0]
    ci, cx, cv = (C[G.output_labels.index(k)] for k in ("i_coil", "pos_table", "vel_coil"))
    iref = np.r_[-g.Ki * g.Kp * cx, 0.0, g.Ki, -g.Ki * g.Kv * g.Kv0]
    e_i = iref - np.r_[ci, 0.0, 0.0, 0.0]
    M = np.zeros((n + 3, n + 3))
    M[:n, :n] = A
    M[:n] += np.outer(B, g.Kcp * e_i + np.eye(n + 3)[n])
    M[n] = g.Kci * e_i
    M[n + 1, :n] = -g.KI * cx
    M[n + 2, :n] = cv / g.velocity_filter
    M[n + 2, n + 2] = -1 / g.velocity_filter
    ev = np.linalg.eigvals(M)
    sc = ev[np.argmax(ev.real)]
    if unstable:
        assert sc.real > 0 and s.real > 0
        assert abs(s.imag) == pytest.approx(abs(sc.imag), rel=0.03)
        assert 1.5e3 < abs(s.imag) / (2 * math.pi) < 2e3
    else:
        assert sc.real < 0 and s.real < 0


def test_pzt_loop_resonance_and_notch():
    base = pzt_pid_loops(axes=("x",))["pid_x"]
    r = base.info["resonances"][0]
    assert r["frequency_hz"] > 2 * base.info["rate_hz"]          # PZT-loaded mode, aliased
    notched = pzt_pid_loops(axes=("x",), notch_hz=r["alias_hz"])["pid_x"]
    assert notched.info["resonances"][0]["loop_gain_db"] < r["loop_gain_db"] - 20
    assert base.margins().stable
    N = notch_filter(100.0, 1e-3, depth_db=-30)
    assert 20 * math.log10(abs(evaluate(N, [2 * math.pi * 100])[0])) == pytest.approx(-30, abs=1e-6)
    with pytest.raises(StagectlInputError, match="Nyquist"):
        notch_filter(600.0, 1e-3)


def test_simulated_frf_matches_linearised_position_loop(vcm):
    """Nonlinear sampled-data simulator (Stribeck friction, 0.5 um encoder) vs the lifted
    linear model; short run (2 periods of 0.4 s)."""
    g = CascadeGains.design_rule(vcm, "x")
    r = simulated_vcm_frf(vcm, "x", g, period=0.4, periods=2, settle=0.2, n_lines=10,
                          rng=np.random.default_rng(1))
    s = r.summary()
    assert s["max_magnitude_difference_db"] < 1.0
    assert s["max_phase_difference_deg"] < 5.0
    assert s["min_coherence"] > 0.9
    assert s["plant"]["max_magnitude_difference_db"] < 1.0
    assert len(s["frequency_hz"]) >= 2 and max(s["frequency_hz"]) <= s["crossover_hz"] / 2


def test_current_loop_fundamental_response_matches_the_multirate_simulation(vcm):
    """The current loop sees the 10 kHz outer loops through ``upsample`` (aliases
    dropped); on the linear plant (no friction, no quantisation) the periodic
    multi-rate simulation agrees with it up to the crossover."""
    g = CascadeGains.design_rule(vcm, "x")
    r = simulated_vcm_frf(vcm, "x", g, loop="current", period=0.1, periods=2, settle=0.3,
                          n_lines=12, friction=False, quantize=False,
                          rng=np.random.default_rng(2))
    s = r.summary(f_max_hz=r.crossover_hz)
    assert max(s["frequency_hz"]) > 500
    assert s["max_magnitude_difference_db"] < 0.05
    assert s["max_phase_difference_deg"] < 0.5


def test_simulated_frf_bad_input(vcm):
    g = CascadeGains.design_rule(vcm, "x")
    with pytest.raises(StagectlInputError, match="at least 3 vs"):
        simulated_vcm_frf(vcm, "x", g, speed=1e-3)
    with pytest.raises(StagectlInputError, match="loop must be one of"):
        simulated_vcm_frf(vcm, "x", g, loop="torque")
    with pytest.raises(StagectlInputError, match="mm of cruise"):
        simulated_vcm_frf(vcm, "x", g, speed=0.2, period=1.0, periods=4)


def test_cli_loops_json_and_plots(capsys, tmp_path):
    assert main(["loops", "--stage", "vcm-x", "--gains", "paper-exp", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out["loops"]) == ["current", "velocity", "position"]
    for v in out["loops"].values():
        for key in ("crossover_hz", "phase_margin_deg", "gain_margin_db", "disk_margin", "Ms",
                    "Mt", "bandwidth_hz"):
            assert key in v
    assert all(n["ok"] for n in out["nesting"])
    assert main(["loops", "--stage", "pzt-xy", "--json", "--plot", str(tmp_path)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert list(out["loops"]) == ["pid_x", "pid_y"]
    assert len(out["plots"]) == 3 and all((tmp_path / p).stat().st_size > 1000
                                          for p in out["plots"])


@pytest.mark.parametrize("argv, msg", [
    (["loops", "--stage", "vcm-x", "--gains", "nope.toml"], "neither one of"),
    (["loops", "--stage", "pzt-xy", "--gains", "paper-sim"], "model file"),
    (["loops", "--stage", "pzt-xy", "--notch", "600Hz"], "Nyquist"),
    (["loops", "--stage", "vcm-x", "--notch", "100Hz"], "PZT stage only"),
    (["frf", "--stage", "vcm-x", "--speed", "1mm/s"], "at least 3 vs"),
])
def test_cli_bad_input_exit_2(capsys, argv, msg):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and "Traceback" not in err
