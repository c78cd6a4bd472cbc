"""PZT flexure stage: identify the Preisach hysteresis on the stage, then track with
inverse feed-forward and PID.

The simulated stage (``sc.pzt_xy_plant``) is the flexure XY stage driven by a
PZT stack per axis; in the plant, behind each voltage input, sit a drive amplifier,
the stack's "true" hysteresis (a rate-dependent Prandtl-Ishlinskii stack model) and
log creep, run by the simulator's compiled loop; the controller sees only the laser
sensor, which adds noise.  As on the bench:

1. **Identify**: play a decaying sinusoid (``sc.decaying_sine_voltage``: every
   loop rises from the lower voltage, its falling half is a first-order reversal
   curve) into the X axis open loop and fit a 10-cell Preisach model
   (``sc.PreisachIdentifier``, mesh method) to the measured platform displacement.
   The identified model is not the plant (fewer cells, noise, dynamics, creep).
2. **Track** a sinusoid from 0 to 16 um with the four controllers built by
   ``sc.make_pzt_controller``: open loop through a straight line (the nominal gain),
   the inverse Preisach feed-forward alone, PID alone, PID + inverse feed-forward.
   Errors are the true platform position minus the reference.

The model file's PID gains are tuned for the slow 0.04 Hz sinusoid of the bench; at
the faster sinusoids of the defaults the PID alone lags and does worse than the open
loop, while the inverse feed-forward carries most of the motion and the PID only its
residual - the combination stays the best.

Every controller here runs in Python, one ``step`` per sample, so the script's
defaults are faster than the bench (loops of 2 s instead of 12 s, a 0.2 Hz
sinusoid instead of 0.04 Hz); ``--loop-period 12 --frequency 0.04`` runs the bench
figures (about a minute).

Run ``python examples/pzt_preisach_compensation.py`` (``--help`` for options).
"""

from __future__ import annotations

import argparse

import numpy as np

import stagectl as sc

KINDS = ("open-loop", "feedforward", "pid", "pid+ff")


def identify(p, flexure, rng, *, loop_period: float):
    """Fit the Preisach model of the X axis from an open-loop decaying sinusoid."""
    hp, ip = p.hysteresis, p.identification
    dt = 1.0 / ip.sample_rate
    _, u = sc.decaying_sine_voltage(hp.voltage_min, hp.voltage_max, n_loops=ip.loops,
                                    loop_period=loop_period, dt=dt)
    playback = sc.VoltagePlayback(u, dt=dt, drive=["u_x"], measure=["x"])
    # the actuator (amplifier, hysteresis, creep) runs in the plant at the playback's tick
    plant = sc.pzt_xy_plant(flexure, p, axes=("x",), dt=dt)
    rec = sc.simulate(plant, playback, dt * (len(u) - 1), rng=rng, record_states=False)
    ident = sc.PreisachIdentifier(ip.mesh_cells, method="mesh",
                                  u_range=(hp.voltage_min, hp.voltage_max))
    return ident.fit(rec["u_x"], rec["x_meas"], rec.t), rec


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loop-period", type=float, default=2.0,
                    help="duration of one identification loop [s]")
    ap.add_argument("--frequency", type=float, default=0.2, help="sinusoid frequency [Hz]")
    ap.add_argument("--range", type=float, default=16e-6, help="sinusoid peak-to-peak [m]")
    ap.add_argument("--seed", type=int, default=1, help="seed of the sensor noise")
    ap.add_argument("--quick", action="store_true", help="a 0.5 Hz sinusoid")
    args = ap.parse_args(argv)
    if args.quick:
        args.frequency = 0.5

    p, _ = sc.load_pzt()
    flexure, _ = sc.load_flexure()
    rng = np.random.default_rng(args.seed)

    ident, rec = identify(p, flexure, rng, loop_period=args.loop_period)
    model = ident.model_
    span = float(np.ptp(rec["x"]))
    print(f"identified {ident.method_} Preisach model ({ident.n_forcs_} reversal curves) from "
          f"{len(rec.t)} samples: fit residual {ident.residual_rms_ * 1e9:.0f} nm rms "
          f"({100 * ident.residual_rms_ / span:.2f} % of the {span * 1e6:.1f} um range)")

    c = p.control
    dt = 1.0 / c.sample_rate
    plant = sc.pzt_xy_plant(flexure, p, axes=("x",), dt=dt)
    lo, hi, f = 0.0, args.range, args.frequency

    def reference(t):
        return np.array([lo + (hi - lo) * 0.5 * (1.0 - np.cos(2 * np.pi * f * t))])

    out = {}
    for kind in KINDS:
        ctrl = sc.make_pzt_controller(kind, reference, dt=dt, model=model, measure=["x"],
                                      drive=["u_x"], kp=c.kp, ki=c.ki, kd=c.kd, tf=c.tf,
                                      u_limits=(0.0, c.voltage_limit))
        res = sc.simulate(plant, ctrl, 1.0 / f, rng=np.random.default_rng(args.seed + 1),
                          record_states=False)
        err = res["x"] - res["ref_x"]
        out[kind] = {"max_error_pct_of_range": float(100 * np.max(np.abs(err)) / (hi - lo)),
                     "rms_error_m": float(np.sqrt(np.mean(err ** 2))),
                     "peak_voltage_V": float(np.max(res["u_x"]))}

    print(f"\n{f:g} Hz sinusoid {lo * 1e6:g}-{hi * 1e6:g} um, one period at {c.sample_rate:g} Hz, "
          f"PID kp={c.kp:g} V/m, ki={c.ki:g} V/(m*s), kd={c.kd:g} V*s/m (model file):")
    print(f"{'controller':12s} {'max error':>16s} {'rms error':>10s} {'peak voltage':>13s}")
    for kind, o in out.items():
        print(f"{kind:12s} {o['max_error_pct_of_range']:8.2f} % range {o['rms_error_m'] * 1e9:7.0f} nm "
              f"{o['peak_voltage_V']:10.1f} V")
    return {"identification": {"residual_rms_m": ident.residual_rms_, "range_m": span,
                               "n_forcs": ident.n_forcs_}, "tracking": out}


if __name__ == "__main__":
    results = main()
