"""Simulated ISO 230-2 positioning test of the VCM stage (Wang et al. 2014, section 4,
Fig 16): 12 mm in six 2 mm segments (7 targets), 5 bidirectional cycles.

The closed loop (cascade on the sampled plant with Stribeck friction and the
quantised encoder) is simulated for every cycle; the "laser interferometer" reads
the true table position at the end of each dwell.  On top of what the simulation
produces by itself (reversal error from friction and stiction, the encoder's
quantisation), a seeded model of error sources the plant model does not hold is
added.  Each is an explicit assumption (:class:`IsoErrorModel`):

- encoder noise on the servo's measurement (simulated, in the loop);
- friction varying from cycle to cycle (simulated: Fc, Fst drawn per cycle);
- encoder scale error (linear in position) and sub-divisional (cyclic) error: the
  servo holds the *encoder* at the target, so the table sits at ``P - e_enc(P)``;
- guideway / Abbe error, a smooth systematic error along the travel;
- thermal drift of the set-up, a random walk from cycle to cycle;
- interferometer reading noise.

Every random number comes from one ``numpy.random.Generator`` seeded by the caller.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..cascade import CascadeGains, simulate_axis
from ....errors import StagectlInputError
from ....metrics.iso230 import Iso230Result, iso230_2
from ..params import VcmStageParams
from ....trajectories import Dwell, MoveSequence, SCurveMove

__all__ = ["IsoErrorModel", "IsoSimulation", "iso_cycle", "simulate_iso230"]


@dataclass(frozen=True)
class IsoErrorModel:
    """Error sources of the simulated ISO test (all assumptions; SI units).

    Attributes
    ----------
    encoder_noise : float
        Standard deviation of the encoder reading the servo sees [m] (assumed
        0.05 um: electrical noise of an RGH22 read head, below one 0.5 um count).
    friction_spread : float
        Relative standard deviation of Fc and Fst from cycle to cycle [1] (assumed
        10 %: lubrication and temperature of the guides).
    scale_error : float
        Encoder scale error [m/m] (assumed 3 um/m, the RGH22/RGS scale accuracy class,
        incl. thermal expansion of a 0.2 K scale temperature error).
    cyclic_amplitude : float
        Encoder sub-divisional error amplitude [m] (assumed 0.15 um, RGH22 data).
    cyclic_period : float
        Its period [m] (20 um scale pitch).
    guide_amplitude : float
        Amplitude of the systematic guideway / Abbe error [m] (assumed 0.5 um).
    guide_period : float
        Its period along the travel [m] (assumed 24 mm: one bow over the 12 mm test).
    drift_per_cycle : float
        Standard deviation of the thermal drift step between cycles [m] (assumed 0.1 um).
    laser_noise : float
        Interferometer reading noise [m] (assumed 0.05 um, EC10-compensated ML10).
    """

    encoder_noise: float = 0.05e-6
    friction_spread: float = 0.10
    scale_error: float = 3e-6
    cyclic_amplitude: float = 0.15e-6
    cyclic_period: float = 20e-6
    guide_amplitude: float = 0.5e-6
    guide_period: float = 24e-3
    drift_per_cycle: float = 0.1e-6
    laser_noise: float = 0.05e-6

    def to_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


@dataclass
class IsoSimulation:
    """Result of :func:`simulate_iso230`.

    Attributes
    ----------
    result : Iso230Result
        The ISO 230-2 figures.
    table : dict of ndarray
        The records: ``target``, ``direction`` (+1/-1), ``run``, ``measured`` [m].
    sources : dict
        The error model used (for reports).
    servo_deviation : ndarray
        Deviations produced by the closed loop alone (no added error sources) [m].
    """

    result: Iso230Result
    table: dict
    sources: dict
    servo_deviation: np.ndarray


def iso_cycle(targets: np.ndarray, axis: str, *, overrun: float, move_time: float,
              dwell: float):
    """One bidirectional cycle: a warm-up move of ``overrun`` in +, then approach every
    target in +, overrun, every target in -, and back to the start.

    Returns the trajectory and, per record, ``(target index, direction, time at the
    end of the dwell)``.
    """
    pieces, records = [], []
    t = dwell                          # the cycle starts with a dwell at the start point

    def move(a, b):
        nonlocal t
        m = SCurveMove.with_duration(a, b, move_time, axis=axis)
        pieces.append(m)
        pieces.append(Dwell(b, dwell, axis=axis))
        t += m.duration + dwell

    start = targets[0] - overrun
    pos = start - overrun
    move(pos, start)                   # warm-up: the loop's integrator takes its friction load
    pos = start
    for i, P in enumerate(targets):
        move(pos, P)
        pos = P
        records.append((i, +1, t))
    move(pos, targets[-1] + overrun)
    pos = targets[-1] + overrun
    for i in range(len(targets) - 1, -1, -1):
        move(pos, targets[i])
        pos = targets[i]
        records.append((i, -1, t))
    move(pos, start)
    return MoveSequence([Dwell(start - overrun, dwell, axis=axis)] + pieces), records


def simulate_iso230(p: VcmStageParams, axis: str, *, gains: CascadeGains | None = None,
                    span: float = 12e-3, n_targets: int = 7, cycles: int = 5,
                    model: IsoErrorModel | None = None, rng_seed: int = 20141,
                    overrun: float = 1e-3, move_time: float = 0.06, dwell: float = 1.0,
                    read_window: float = 0.2,
                    plant_params: VcmStageParams | None = None) -> IsoSimulation:
    """Simulate the ISO 230-2 test of Wang et al. 2014 on one axis.

    Parameters
    ----------
    p : VcmStageParams
        Nominal plant parameters.
    axis : {"x", "y"}
        Axis.
    gains : CascadeGains, optional
        Controller gains (default: the design rule).
    span : float
        Travel covered by the targets, centred on the middle of the stroke [m].
    n_targets, cycles : int
        Targets (>= 2) and bidirectional cycles (>= 2).
    model : IsoErrorModel, optional
        Error sources (default: :class:`IsoErrorModel`).
    rng_seed : int
        Seed of the one generator used for every random draw.
    overrun, move_time, dwell : float
        Overrun past the end targets [m], time of each move [s], dwell at each
        target [s] (1 s: the loop's integrator creeps the table out of the friction
        dead band; the laser reading is the mean of the last ``read_window``).
    read_window : float
        The interferometer averages the last ``read_window`` seconds of each dwell [s].
    plant_params : VcmStageParams, optional
        The plant, when it is not the model ``p`` the controller is designed on
        (the friction spread between cycles applies to it).
    """
    if n_targets < 2 or cycles < 2:
        raise StagectlInputError("ISO 230-2 test needs at least 2 targets and 2 cycles")
    if not 0 < span <= p.stroke - 4 * overrun:
        raise StagectlInputError(f"ISO span {span * 1e3:g} mm does not fit the "
                                 f"{p.stroke * 1e3:g} mm stroke with the overrun")
    model = IsoErrorModel() if model is None else model
    gains = CascadeGains.design_rule(p, axis) if gains is None else gains
    rng = np.random.default_rng(rng_seed)
    targets = np.linspace(-span / 2, span / 2, n_targets)
    traj, records = iso_cycle(targets, axis, overrun=overrun, move_time=move_time, dwell=dwell)
    # friction per cycle: one batched simulation, one plant variant per cycle
    scale = np.clip(1 + model.friction_spread * rng.standard_normal((2, cycles)), 0.0, None)
    plant = p if plant_params is None else plant_params
    pb = dataclasses.replace(plant, Fc=plant.Fc * scale[0], Fst=plant.Fst * scale[1])
    res = simulate_axis(p if plant_params is not None else pb, axis, gains, traj,
                        noise_std=model.encoder_noise, rng=rng,
                        plant_params=pb if plant_params is not None else None)
    x = np.atleast_2d(res["pos_table"])
    t = res.t
    # systematic errors at each target (fixed for the test)
    phase = rng.uniform(0, 2 * math.pi)
    enc = (model.scale_error * targets
           + model.cyclic_amplitude * np.sin(2 * math.pi * targets / model.cyclic_period + phase))
    guide = model.guide_amplitude * np.sin(2 * math.pi * (targets - targets[0]) / model.guide_period)
    drift = np.cumsum(model.drift_per_cycle * rng.standard_normal(cycles))
    rows = {"target": [], "direction": [], "run": [], "measured": []}
    servo = []
    for c in range(cycles):
        for i, d, t_end in records:
            win = (t > t_end - read_window) & (t <= t_end)
            dev_servo = float(np.mean(x[c, win])) - targets[i]
            servo.append(dev_servo)
            dev = (dev_servo - enc[i] + guide[i] + drift[c]
                   + model.laser_noise * rng.standard_normal())
            rows["target"].append(targets[i])
            rows["direction"].append(d)
            rows["run"].append(c + 1)
            rows["measured"].append(targets[i] + dev)
    result = iso230_2(rows["target"], rows["direction"], rows["run"], rows["measured"])
    table = {k: np.asarray(v) for k, v in rows.items()}
    sources = model.to_dict()
    sources.update({"friction_scale_Fc": scale[0].tolist(), "friction_scale_Fst": scale[1].tolist(),
                    "seed": rng_seed})
    return IsoSimulation(result, table, sources, np.asarray(servo))
