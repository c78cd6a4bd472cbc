"""A controller of your own in the sampled-data simulator: PID plus model feed-forward.

Anything with the controller contract runs in ``sc.simulate``:

- ``dt``: sample period [s];
- ``inputs``: the plant outputs it measures (names), ``outputs``: the plant inputs it
  drives (names), optional ``signals``: extra values it reports;
- ``reset()``: forget the memory (called before every run);
- ``step(t, y) -> u``: one sample, time ``t`` [s] and the measured ``y`` (an array in
  the order of ``inputs``) in, an array of ``len(outputs) + len(signals)`` values out.

``sc.simulate`` holds the plant inputs over each period (zero-order hold), applies the
plant's input limits, friction and encoder quantisation, and returns every signal by
name.  A class without ``compile()`` runs in Python, one ``step`` per sample.

The controller here is what many stage engineers write first after a plain PID: the
PID on the encoder plus a feed-forward of the force the reference move needs, from
the stage's model file - inertia ``M a_r``, viscous friction ``mu v_r``, Coulomb
friction ``Fc sign(v_r)`` (smoothed over a small velocity) - turned into PWM volts
with the coil's resistance and force constant, plus the back-EMF ``KB v_r``.  The
script runs a 2 mm jerk-limited move on the VCM X axis with and without the
feed-forward and prints the following error and the settling after the move.

What to expect: the feed-forward cuts the following error by more than an order of
magnitude, but at rest it gives no force (``sign(0) = 0``), so whatever error is left
when the move ends must be pushed through the static friction by the PID alone.  With
a 40 Hz loop that happens within tens of milliseconds; with a 20 Hz loop
(``--bandwidth 20``) the table sticks a few micrometres off target for longer than
the record - the stick-slip sensitivity the paper's cascade is designed around.

Run ``python examples/custom_controller.py`` (``--help`` for options).
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import stagectl as sc


class FeedforwardPID:
    """PID on ``pos_table`` plus the model force feed-forward of a reference move.

    Parameters
    ----------
    pid : stagectl.DiscretePID
        Feedback law [V/m]; its ``dt`` is the controller's sample period.
    trajectory : stagectl.Trajectory
        Reference move (first axis used) [m].
    p : stagectl.VcmStageParams
        Stage parameters the feed-forward is computed from.
    feedforward : bool
        False leaves the PID alone (the comparison run).
    """

    inputs = ["pos_table"]
    outputs = ["u_cmd"]
    signals = ["x_ref", "u_ff"]

    def __init__(self, pid, trajectory, p, *, feedforward: bool = True):
        self.pid = pid
        self.dt = pid.dt
        self.feedforward = feedforward
        self.mass = p.Mr + p.M3                    # rigid body the coil accelerates (X) [kg]
        self.mu, self.Fc, self.v_lin = p.mu, p.Fc, p.vs / 10
        self.volts_per_newton = p.Rm / (p.KF * p.Ks)        # DC: F = KF Ks u / Rm [V/N]
        self.KB_per_Ks = p.KB / p.Ks                         # back-EMF [V*s/m]
        self.lead = p.Lm / p.Rm + p.Ts                       # coil + PWM lag [s]
        # the reference at every tick, evaluated once (t is always a multiple of dt)
        ticks = np.arange(int(math.ceil(trajectory.duration / self.dt)) + 2) * self.dt
        now, ahead = trajectory.evaluate(ticks), trajectory.evaluate(ticks + self.lead)
        self._x, self._v, self._a = now.pos[0], ahead.vel[0], ahead.acc[0]

    def reset(self) -> None:
        self.pid.reset()

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        k = min(int(round(t / self.dt)), len(self._x) - 1)
        x_ref, v, a = self._x[k], self._v[k], self._a[k]
        u_ff = 0.0
        if self.feedforward:
            force = self.mass * a + self.mu * v + self.Fc * np.clip(v / self.v_lin, -1.0, 1.0)
            u_ff = force * self.volts_per_newton + self.KB_per_Ks * v
        return np.array([u_ff + self.pid.step(x_ref, y[0]), x_ref, u_ff])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--height", type=float, default=2e-3, help="move length [m]")
    ap.add_argument("--move-time", type=float, default=0.06, help="duration of the move [s]")
    ap.add_argument("--duration", type=float, default=0.25, help="simulated time [s]")
    ap.add_argument("--bandwidth", type=float, default=40.0, help="PID loop frequency [Hz]")
    ap.add_argument("--quick", action="store_true", help="shorter record (0.15 s)")
    args = ap.parse_args(argv)
    if args.quick:
        args.duration = min(args.duration, 0.15)

    p, _ = sc.load_vcm()
    dt = 1.0 / p.position_rate
    move = sc.SCurveMove.with_duration(0.0, args.height, args.move_time, axis="x")
    traj = sc.MoveSequence([move, sc.Dwell(args.height, args.duration - move.duration, axis="x")])

    # PID by rigid-body pole placement: critically damped at w, integral zero at w/4
    g = p.KF * p.Ks / p.Rm                                 # force per PWM volt at DC [N/V]
    M, w = p.Mr + p.M3, 2 * np.pi * args.bandwidth
    kp, kd, ki = M * w * w / g, 2 * M * w / g, M * w * w / g * w / 4

    band = 1.5e-6
    out = {}
    for label, ff in (("PID + feed-forward", True), ("PID alone", False)):
        pid = sc.DiscretePID(kp, ki, kd, dt=dt, tf=2 * dt, c=1.0)   # D on the error: smooth reference
        ctrl = FeedforwardPID(pid, traj, p, feedforward=ff)
        res = sc.simulate(sc.vcm_sampled_plant(p, "x"), ctrl, args.duration)
        err = res["pos_table"] - res["x_ref"]
        moving = res.t <= move.duration
        m = sc.step_metrics(res.t, res["pos_table"], initial=0.0, target=args.height,
                            band=band, t_step=move.duration)
        out[label] = {"max_following_error_m": float(np.max(np.abs(err[moving]))),
                      "metrics": m, "peak_u_ff_V": float(np.max(np.abs(res["u_ff"])))}
    print(f"{FeedforwardPID.__name__} on the VCM X axis: {args.height * 1e3:g} mm in "
          f"{move.duration * 1e3:.0f} ms, {pid}")
    print(f"{'controller':20s} {'max following error':>20s} {'settling after the move':>26s} "
          f"{'overshoot':>10s}")
    for label, o in out.items():
        m = o["metrics"]
        print(f"{label:20s} {o['max_following_error_m'] * 1e6:17.1f} um {m.settling_text(20):>26s} "
              f"{m.overshoot_m * 1e6:7.2f} um")
    return out


if __name__ == "__main__":
    results = main()
