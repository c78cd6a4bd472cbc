"""Parameter schema of the voice-coil-motor direct-drive XY stage (Wang et al. 2014)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...params._loader import Validated, ModelFile, build, param, read_model_file, resolve_model_path

__all__ = ["VcmStageParams", "CascadeDesign", "load_vcm", "DEFAULT_VCM_MODEL"]

DEFAULT_VCM_MODEL = "vcm_xy.toml"


@dataclass(frozen=True)
class CascadeDesign(Validated):
    """Design choices of :meth:`CascadeGains.design_rule` (model-file group ``[control]``).

    Attributes
    ----------
    Ki : float
        Current reference per control volt, eq 23 [A/V].
    settling_time : float
        Design settling time of the rigid-body loop into ``band`` [s].
    band : float
        Settling band half-width [m].
    step_height : float
        Step the settling time refers to [m].
    zeta : float
        Damping ratio of the rigid-body loop [1].
    integral_ratio : float
        PI zero of the position integral as a fraction of the loop frequency [1].
    velocity_filter : float
        Time constant of the low-pass filter on the encoder velocity [s] (X).
    velocity_filter_y : float
        The same on Y [s]: slower, because Y damps with the coil velocity behind the
        stiff coil-fin link and a fast filter leaves its current and velocity loops
        without phase margin (:mod:`stagectl.analysis`).
    observer_settling_time : float
        Design settling time of the rigid-body loop of :meth:`CascadeGains.observer_design`
        on X [s]: with the friction carried by the disturbance observer the loop can
        be stiffer than the integral-carried design (Y keeps ``settling_time``: its
        fin-table link, a 67 Hz mode, limits its loop).
    disturbance_psd : float
        Observer: intensity of the disturbance force's rate on X [N^2/s].
    disturbance_psd_y : float
        The same on Y [N^2/s] (slower: a faster estimate excites the fin-table link).
    force_psd : float
        Observer: intensity of the white force noise with the motor force [N^2*s].
    state_bandwidth_y : float
        Y state feedback (:meth:`CascadeGains.state_design`): the table's closed-loop
        rigid-body poles [rad/s].
    state_integral_ratio_y : float
        Y state feedback: the integrator's pole as a fraction of ``state_bandwidth_y`` [1].
    state_link_damping_y : float
        Y state feedback: damping ratio of the closed-loop fin-table link mode [1].
    state_disturbance_psd_y : float
        Y state feedback: intensity of the rate of the observer's table and coil
        disturbance forces [N^2/s].
    coil_velocity_var_y : float
        Y state feedback: variance of the coil velocity measurement in the full-model
        observer [(m/s)^2].
    link_bandwidth_y : float
        Y link-force loop (:meth:`CascadeGains.link_design`): natural frequency of the
        table's critically damped loop [rad/s].
    link_coil_bandwidth_y : float
        Y link-force loop: natural frequency of the coil's position loop [rad/s].
    link_coil_damping_y : float
        Y link-force loop: damping ratio of the coil's position loop [1].
    link_disturbance_psd_y : float
        Y link-force loop: intensity of the rate of the table observer's friction
        force [N^2/s].
    link_velocity_crossover_y : float
        Y link-force loop: crossover of the coil-and-fin velocity estimate its coil loop
        damps [rad/s].
    link_breakaway_rate_y : float
        Y link-force loop: while the table sticks off target, the break-away force
        ramps at this rate relative to the learnt break-away level [1/s].
    link_overshoot_shrink_y : float
        Y link-force loop: factor on the learnt break-away level after a push carried
        the resting table past the target [1] (1: kept; 0.7 is the benchmark's
        ``link-shrink``).
    link_slip_counts_y : float
        Y link-force loop: a table stuck off target that the velocity estimate shows
        moving but whose encoder is back within this many counts of where it stuck is
        taken as not to have slipped, unless it is closer to the target: the push
        resumes (its ramp kept) instead of restarting [1] (0: every stick restarts it).
        Non-zero, the stick logic also settles and holds: a push ends once the table
        reads the target count, and the compensation relaxes to the nominal until the
        table has left the count (``_link_stiction`` of the kernel).
    link_park_delay_y : float
        Y link-force loop: once the reference has rested this long, a table reading the
        target count is parked at the edge of the count nearest the target, found by
        creeping it with the coil until it reads the next count [s] (0: off;
        ``_link_park`` of the kernel).
    """

    Ki: float = param("A/V", default=0.1)
    settling_time: float = param("s", default=0.06)
    band: float = param("m", default=1.5e-6)
    step_height: float = param("m", default=2e-3)
    zeta: float = param("1", default=1.0)
    integral_ratio: float = param("1", check="nonnegative", default=0.1)
    velocity_filter: float = param("s", check="nonnegative", default=2e-4)
    velocity_filter_y: float = param("s", check="nonnegative", default=1e-3)
    observer_settling_time: float = param("s", default=0.02)
    disturbance_psd: float = param("N^2/s", check="nonnegative", default=1e5)
    disturbance_psd_y: float = param("N^2/s", check="nonnegative", default=1e4)
    force_psd: float = param("N^2*s", check="nonnegative", default=1e-2)
    state_bandwidth_y: float = param("rad/s", default=300.0)
    state_integral_ratio_y: float = param("1", check="nonnegative", default=1.0)
    state_link_damping_y: float = param("1", default=0.7)
    state_disturbance_psd_y: float = param("N^2/s", check="nonnegative", default=1e5)
    coil_velocity_var_y: float = param("(m/s)^2", default=1e-6)
    link_bandwidth_y: float = param("rad/s", default=420.0)
    link_coil_bandwidth_y: float = param("rad/s", default=850.0)
    link_coil_damping_y: float = param("1", default=0.7)
    link_velocity_crossover_y: float = param("rad/s", default=500.0)
    link_disturbance_psd_y: float = param("N^2/s", check="nonnegative", default=1e4)
    link_breakaway_rate_y: float = param("1/s", check="nonnegative", default=55.0)
    link_overshoot_shrink_y: float = param("1", check="nonnegative", default=1.0)
    link_slip_counts_y: float = param("1", check="nonnegative", default=1.5)
    link_park_delay_y: float = param("s", check="nonnegative", default=0.2)

    def velocity_filter_for(self, axis: str) -> float:
        """The velocity-filter time constant of ``axis`` [s].

        Parameters
        ----------
        axis : {"x", "y"}
            Axis.
        """
        return self.velocity_filter_y if axis == "y" else self.velocity_filter

    @classmethod
    def from_model(cls, path=None) -> "CascadeDesign":
        """The ``[control]`` group of a VCM model file (defaults for missing entries).

        Parameters
        ----------
        path : str or Path, optional
            A model file of the same schema; None: the bundled one.
        """
        return build(cls, read_model_file(resolve_model_path(path, DEFAULT_VCM_MODEL)),
                     prefix="control.")


@dataclass(frozen=True)
class VcmStageParams(Validated):
    """Physical, drive and servo parameters of the VCM XY stage, in SI.

    Keys follow the paper's symbols (Wang et al. 2014, section 2.2 and the
    nomenclature); parameters the paper does not give are marked "assumed" in the
    model file with the reason.

    Attributes
    ----------
    Rm : float
        Coil resistance [ohm].
    Lm : float
        Coil inductance [H].
    KF : float
        Force constant [N/A].
    KB : float
        Back-EMF constant [V*s/m] (printed with unit "N/A" in the paper).
    Mr : float
        Moving coil mass [kg] (assumed).
    M1, M2 : float
        Y-axis guiding-fin and table equivalent masses [kg].
    M3 : float
        X-axis table mass [kg].
    C1 : float
        Coil-to-table (X) / coil-to-fin (Y) connecting damping [N*s/m].
    C2 : float
        Y guiding fin to table damping [N*s/m].
    K1 : float
        Coil connecting stiffness [N/m].
    Keq : float
        Y equivalent stiffness of flexure hinge, preload spring and bearing contact [N/m].
    Fc, Fst : float
        Coulomb and static friction of eq 5 [N] (printed with Fst < Fc; kept as printed).
    vs : float
        Stribeck velocity [m/s].
    mu : float
        Viscous friction coefficient [N*s/m].
    friction_coil_share : float
        Share of the eq-5 friction acting on the coil (FF1); the rest acts on the
        table (FF2) [1].
    Ks : float
        PWM driver gain [V/V] (eq 20).
    Ts : float
        PWM driver time constant [s] (eq 20).
    Kcp : float
        Current-loop proportional gain [V/A].
    Kci : float
        Current-loop integral gain [V/(A*s)].
    U_max : float
        Supply voltage limit on the coil voltage [V].
    I_max : float
        Coil current limit [A].
    encoder_resolution : float
        Linear encoder resolution [m].
    position_rate : float
        Position/velocity loop sample rate [Hz].
    current_rate : float
        Current loop sample rate [Hz].
    stroke : float
        Travel of each axis [m].
    v_max_x, v_max_y : float
        Maximum speeds [m/s].
    design : CascadeDesign
        The controller design choices of the same model file (its ``[control]``
        group), so a controller designed from these parameters follows that file.
    """

    Rm: float = param("ohm")
    Lm: float = param("H")
    KF: float = param("N/A")
    KB: float = param("V*s/m")
    Mr: float = param("kg")
    M1: float = param("kg")
    M2: float = param("kg")
    M3: float = param("kg")
    C1: float = param("N*s/m", check="nonnegative")
    C2: float = param("N*s/m", check="nonnegative")
    K1: float = param("N/m")
    Keq: float = param("N/m")
    Fc: float = param("N", check="nonnegative")
    Fst: float = param("N", check="nonnegative")
    vs: float = param("m/s")
    mu: float = param("N*s/m", check="nonnegative")
    friction_coil_share: float = param("1", check="fraction")
    Ks: float = param("V/V")
    Ts: float = param("s")
    Kcp: float = param("V/A", check="nonnegative")
    Kci: float = param("V/(A*s)", check="nonnegative")
    U_max: float = param("V")
    I_max: float = param("A")
    encoder_resolution: float = param("m", check="nonnegative")
    position_rate: float = param("Hz")
    current_rate: float = param("Hz")
    stroke: float = param("m")
    v_max_x: float = param("m/s")
    v_max_y: float = param("m/s")
    design: CascadeDesign = dataclasses.field(default_factory=CascadeDesign)

    def physical_fields(self) -> tuple[str, ...]:
        """Names of the numeric (model-file) fields, the ones a batch may vary."""
        return tuple(f.name for f in dataclasses.fields(self) if "unit" in f.metadata)

    @property
    def batched(self) -> bool:
        """Whether any numeric field is an array (a Monte Carlo batch of stages)."""
        return any(np.ndim(getattr(self, n)) for n in self.physical_fields())

    def first(self) -> "VcmStageParams":
        """The first draw of a batch as scalar parameters (``self`` if not batched)."""
        if not self.batched:
            return self
        return dataclasses.replace(self, **{n: float(np.ravel(getattr(self, n))[0])
                                            for n in self.physical_fields()})


def load_vcm(path: str | Path | None = None) -> tuple[VcmStageParams, ModelFile]:
    """Load a VCM stage model file (the bundled ``models/vcm_xy.toml`` by default).

    Returns the validated parameters and the parsed file (for sources and units).

    Parameters
    ----------
    path : str or Path, optional
        A model file of the same schema; None: the bundled one.

    Examples
    --------
    >>> p, f = load_vcm()
    >>> p.Rm, p.KF
    (16.0, 86.0)
    """
    model = read_model_file(resolve_model_path(path, DEFAULT_VCM_MODEL))
    p = build(VcmStageParams, model)
    p = dataclasses.replace(p, design=build(CascadeDesign, model, prefix="control."))
    model.check_no_unknown_keys()
    return p, model


# Plausible ranges of the model-file values (SI): a value outside is refused (or, marked
# "warn", reported) with the file, key and range, so a slip of unit or exponent cannot
# pass as a stage.  They bound what a desk-size VCM positioning stage can be.
from ...params._loader import plausible_ranges  # noqa: E402

_COIL = "voice-coil motors of positioning stages"
_MASS = "moving masses of a desk-size XY stage"
plausible_ranges(VcmStageParams, {
    "Rm": (0.1, 1e3, f"coil resistances of {_COIL}"),
    "Lm": (1e-5, 1.0, f"coil inductances of {_COIL}"),
    "KF": (0.1, 1e3, f"force constants of {_COIL}"),
    "KB": (0.1, 1e3, f"back-EMF constants of {_COIL}"),
    "Mr": (1e-3, 50.0, _MASS), "M1": (1e-3, 100.0, _MASS), "M2": (1e-3, 100.0, _MASS),
    "M3": (1e-3, 100.0, _MASS),
    "C1": (0.0, 1e5, "damping of a guided table", "warn"),
    "C2": (0.0, 1e5, "damping of a guided table", "warn"),
    "K1": (1e3, 1e10, "stiffness of a coil-to-table link"),
    "Keq": (1e2, 1e10, "stiffness of a flexure hinge, spring and bearing"),
    "Fc": (0.0, 1e3, "friction of a table on linear guides"),
    "Fst": (0.0, 1e3, "friction of a table on linear guides"),
    "vs": (1e-6, 1.0, "Stribeck velocities of linear guides"),
    "mu": (0.0, 1e5, "viscous friction of linear guides"),
    "Ks": (0.01, 100.0, "voltage gain of a PWM driver"),
    "Ts": (1e-7, 1e-2, "time constant of a PWM driver"),
    "Kcp": (0.0, 1e5, "current-loop gains of such a drive", "warn"),
    "Kci": (0.0, 1e9, "current-loop gains of such a drive", "warn"),
    "U_max": (1.0, 1e3, "supply voltages of such a drive"),
    "I_max": (0.01, 100.0, "coil currents of such a drive"),
    "encoder_resolution": (0.0, 1e-4, "a linear encoder of a precision stage"),
    "position_rate": (500.0, 2e5, "servo rates of precision stages: below 500 Hz the "
                                  "position loop cannot settle a step in tens of ms"),
    "current_rate": (1e3, 1e6, "current-loop rates of such a drive"),
    "stroke": (1e-4, 1.0, "travel of a precision XY stage"),
    "v_max_x": (1e-3, 10.0, "speeds of a precision XY stage", "warn"),
    "v_max_y": (1e-3, 10.0, "speeds of a precision XY stage", "warn"),
})
# design choices a user may mean: warned about, not refused
plausible_ranges(CascadeDesign, {
    "Ki": (1e-3, 100.0, "current per control volt of such a drive"),
    "settling_time": (1e-3, 10.0, "a design settling time of a positioning step", "warn"),
    "band": (1e-9, 1e-3, "a settling band of a precision stage"),
    "step_height": (1e-6, 1.0, "a step within a precision stage's travel"),
    "zeta": (0.1, 10.0, "a damping ratio a loop is designed for", "warn"),
    "velocity_filter": (0.0, 0.1, "a velocity filter inside a ms-scale loop", "warn"),
    "velocity_filter_y": (0.0, 0.1, "a velocity filter inside a ms-scale loop", "warn"),
    "observer_settling_time": (1e-3, 10.0, "a design settling time of a positioning step",
                               "warn"),
})
