"""Parameter schema of the compliant 4-PP XY flexure stage (Huang 2011, chapters 2-6, 8).

The model file ``models/flexure_xy.toml`` groups its entries into tables; each table
is one frozen dataclass here, and :class:`FlexureStageParams` holds them all.  The
geometric interpretation (which body is where, hinge centre distance ``l + 2r``, link
width ``2r + t``) is stated at the top of the model file and in
:mod:`stagectl.stages.flexure_xy.mechanisms`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from ...errors import ModelFileError
from ...params._loader import Validated, ModelFile, build, param, read_model_file, resolve_model_path

__all__ = ["Material", "FlexureGeometry", "PztParams", "DesignLimits", "PsoSettings",
           "FlexureStageParams", "load_flexure", "DEFAULT_FLEXURE_MODEL"]

DEFAULT_FLEXURE_MODEL = "flexure_xy.toml"


@dataclass(frozen=True)
class Material(Validated):
    """Linear-elastic material (AL7075-T6, Table 8.1).

    Attributes
    ----------
    E : float
        Young's modulus [Pa].
    yield_strength : float
        Yield strength [Pa].
    poisson : float
        Poisson's ratio [1] (not used by the plane-stress in-plane model).
    density : float
        Density [kg/m^3].
    """

    E: float = param("Pa")
    yield_strength: float = param("Pa")
    poisson: float = param("1", check="fraction")
    density: float = param("kg/m^3")


@dataclass(frozen=True)
class FlexureGeometry(Validated):
    """Dimensions of the stage (Table 8.1) and the assumed geometry of Fig 5.1.

    Attributes
    ----------
    r : float
        Notch radius of every right-circular hinge [m].
    t : float
        Minimum hinge thickness [m].
    w : float
        Plate thickness (hinge width out of plane) [m].
    l1 : float
        Rigid link length of the transverse P joints [m].
    l2 : float
        Rigid link length of the vertical P joints [m].
    h1, h2, h3, h4, h5, h6, h7 : float
        The thesis's further dimensions (Table 8.1) [m]; their meaning was in the lost
        Fig 5.1, only ``h4`` and ``h6`` feed assumptions (see the model file).
    chain_offset : float
        Distance ``a`` from a P joint's centre line to the first notch of its chains [m].
    chain_spacing : float
        Half distance ``d`` between the two links of one four-bar [m].
    transverse_joint_offset : float
        Platform centre to the transverse P joint's centre line [m].
    vertical_joint_offset : float
        Platform centre to the vertical P joint's centre line (the driving point) [m].
    driving_block_length, driving_block_width : float
        In-plane size of the driving block E (thickness ``w``) [m].
    platform_mass : float
        Mobile platform mass [kg] (the calibrated quantity).
    """

    r: float = param("m")
    t: float = param("m")
    w: float = param("m")
    l1: float = param("m")
    l2: float = param("m")
    h1: float = param("m")
    h2: float = param("m")
    h3: float = param("m")
    h4: float = param("m")
    h5: float = param("m")
    h6: float = param("m")
    h7: float = param("m")
    chain_offset: float = param("m", check="nonnegative")
    chain_spacing: float = param("m")
    transverse_joint_offset: float = param("m")
    vertical_joint_offset: float = param("m")
    driving_block_length: float = param("m")
    driving_block_width: float = param("m")
    platform_mass: float = param("kg", check="nonnegative")

    @property
    def link_width(self) -> float:
        """In-plane width of every link, ``2r + t`` [m] (Table 8.1 lists 4.67 mm)."""
        return 2.0 * self.r + self.t

    def with_dimensions(self, *, r: float | None = None, t: float | None = None,
                        l1: float | None = None, l2: float | None = None) -> "FlexureGeometry":
        """A copy with new optimisation variables (the others unchanged)."""
        new = {k: v for k, v in (("r", r), ("t", t), ("l1", l1), ("l2", l2)) if v is not None}
        return dataclasses.replace(self, **new)


@dataclass(frozen=True)
class PztParams(Validated):
    """Piezoelectric stack actuator (Thorlabs PAS020, Table 8.2).

    Attributes
    ----------
    stiffness : float
        Axial stiffness ``k_p`` [N/m].
    nominal_travel : float
        Unloaded travel at ``max_voltage`` [m].
    max_voltage : float
        Rated maximum drive voltage [V].
    reachable_voltage : float
        The highest voltage the thesis's drive reached (71.7 V) [V].
    blocking_force : float
        Blocking force at ``blocking_force_voltage`` [N].
    blocking_force_voltage : float
        Voltage of ``blocking_force`` [V].
    blocking_force_full : float
        Blocking force at ``max_voltage`` [N]; the maximum PZT force of eqs 3-66, 3-70.
    preload : float
        Preload ``f_pl`` of eq 3-58 [N].
    length : float
        Actuator length [m].
    """

    stiffness: float = param("N/m")
    nominal_travel: float = param("m")
    max_voltage: float = param("V")
    reachable_voltage: float = param("V")
    blocking_force: float = param("N")
    blocking_force_voltage: float = param("V")
    blocking_force_full: float = param("N")
    preload: float = param("N", check="nonnegative")
    length: float = param("m")

    @property
    def gain(self) -> float:
        """Unloaded displacement per volt, ``nominal_travel / max_voltage`` [m/V]."""
        return self.nominal_travel / self.max_voltage


@dataclass(frozen=True)
class DesignLimits(Validated):
    """Safety factor and the PSO problem's bounds (section 5.2).

    Attributes
    ----------
    safety_factor : float
        ``n`` in eqs 3-65, 3-68, 3-72 [1].
    stiffness_ratio : float
        Largest allowed input stiffness as a fraction of the PZT stiffness [1].
    r_min, r_max, t_min, t_max, l_min, l_max : float
        Bounds of r, t and l1, l2 [m].
    t_over_r_min, t_over_r_max : float
        Validity range of the hinge formulas [1].
    """

    safety_factor: float = param("1")
    stiffness_ratio: float = param("1", check="fraction")
    r_min: float = param("m")
    r_max: float = param("m")
    t_min: float = param("m")
    t_max: float = param("m")
    l_min: float = param("m")
    l_max: float = param("m")
    t_over_r_min: float = param("1")
    t_over_r_max: float = param("1")


@dataclass(frozen=True)
class PsoSettings(Validated):
    """Particle-swarm settings of section 5.2.

    Attributes
    ----------
    particles : int
        Swarm size.
    inertia_start, inertia_end : float
        Inertia weight, decreasing linearly [1].
    inertia_epochs : int
        Epochs over which the inertia decreases.
    c1, c2 : float
        Local and global acceleration constants [1].
    max_iterations : int
        Iteration limit.
    stall_epochs : int
        Stop when the best value has not improved by ``tolerance`` for this many epochs.
    tolerance : float
        Relative improvement counted as progress [1].
    """

    particles: int = param("1", check="count")
    inertia_start: float = param("1")
    inertia_end: float = param("1")
    inertia_epochs: int = param("1", check="count")
    c1: float = param("1")
    c2: float = param("1")
    max_iterations: int = param("1", check="count")
    stall_epochs: int = param("1", check="count")
    tolerance: float = param("1")


@dataclass(frozen=True)
class FlexureStageParams:
    """Everything the flexure-stage models need, grouped by model-file table.

    Attributes
    ----------
    material : Material
    geometry : FlexureGeometry
    pzt : PztParams
    design : DesignLimits
    pso : PsoSettings
    damping_ratio : float
        Assumed modal damping ratio of the PZT-loaded first mode [1].
    """

    material: Material
    geometry: FlexureGeometry
    pzt: PztParams
    design: DesignLimits
    pso: PsoSettings
    damping_ratio: float

    def with_dimensions(self, **dims: float) -> "FlexureStageParams":
        """A copy with new ``r``, ``t``, ``l1``, ``l2`` [m].

        Parameters
        ----------
        **dims : float
            New values of ``r``, ``t``, ``l1``, ``l2`` [m] (the others unchanged).
        """
        return dataclasses.replace(self, geometry=self.geometry.with_dimensions(**dims))


@dataclass(frozen=True)
class _Dynamics(Validated):
    damping_ratio: float = param("1", check="fraction")


def load_flexure(path: str | Path | None = None) -> tuple[FlexureStageParams, ModelFile]:
    """Load a flexure-stage model file (the bundled ``models/flexure_xy.toml`` by default).

    Returns the validated parameters and the parsed file (for sources and units).

    Parameters
    ----------
    path : str or Path, optional
        A model file of the same schema; None: the bundled one.

    Examples
    --------
    >>> p, f = load_flexure()
    >>> round(p.geometry.r * 1e3, 3), round(p.pzt.stiffness / 1e6, 1)
    (2.0, 50.0)
    >>> round(p.geometry.link_width * 1e3, 2)
    4.67
    """
    model = read_model_file(resolve_model_path(path, DEFAULT_FLEXURE_MODEL))
    geometry = build(FlexureGeometry, model, "geometry.")
    p = FlexureStageParams(
        material=build(Material, model, "material."),
        geometry=geometry,
        pzt=build(PztParams, model, "pzt."),
        design=build(DesignLimits, model, "design."),
        pso=build(PsoSettings, model, "pso."),
        damping_ratio=build(_Dynamics, model, "dynamics.").damping_ratio)
    _check(p, model)
    model.check_no_unknown_keys()
    return p, model


def _check(p: FlexureStageParams, model: ModelFile) -> None:
    g, d = p.geometry, p.design
    if g.t > 2.0 * g.r:
        raise ModelFileError(model.path, "geometry.t", f"t = {g.t * 1e3:g} mm exceeds 2r = "
                             f"{2e3 * g.r:g} mm")
    for lo, hi in (("r_min", "r_max"), ("t_min", "t_max"), ("l_min", "l_max"),
                   ("t_over_r_min", "t_over_r_max")):
        if getattr(d, lo) >= getattr(d, hi):
            raise ModelFileError(model.path, f"design.{lo}", f"must be below design.{hi}")
    if p.pso.inertia_end > p.pso.inertia_start:
        raise ModelFileError(model.path, "pso.inertia_end", "must not exceed pso.inertia_start")


# Plausible ranges of the model-file values (SI): a value outside is refused with the
# file, key and range, so a slip of unit or exponent cannot pass as a stage.
from ...params._loader import plausible_ranges  # noqa: E402

_SIZE = "dimensions of a desk-size flexure stage"
plausible_ranges(Material, {
    "E": (1e8, 1.2e12, "Young's moduli of solids: polymers 0.1 GPa to diamond 1200 GPa"),
    "yield_strength": (1e6, 1e10, "yield strengths of structural solids"),
    "density": (500.0, 25000.0, "densities of structural solids"),
})
plausible_ranges(FlexureGeometry, {
    **{k: (1e-5, 0.1, "notch-hinge dimensions of a flexure stage") for k in ("r", "t")},
    **{k: (1e-4, 1.0, _SIZE) for k in ("w", "l1", "l2", "h1", "h2", "h3", "h4", "h5", "h6",
                                        "h7", "chain_spacing", "transverse_joint_offset",
                                        "vertical_joint_offset", "driving_block_length",
                                        "driving_block_width")},
    "chain_offset": (0.0, 1.0, _SIZE),
    "platform_mass": (0.0, 100.0, "the platform of a desk-size flexure stage"),
})
plausible_ranges(PztParams, {
    "stiffness": (1e5, 1e10, "stiffness of piezo stack actuators"),
    "nominal_travel": (1e-7, 1e-3, "strokes of piezo stack actuators: 0.1 um to 1 mm"),
    "max_voltage": (1.0, 2000.0, "drive voltages of piezo stacks"),
    "reachable_voltage": (1.0, 2000.0, "drive voltages of piezo stacks"),
    "blocking_force": (1.0, 1e5, "blocking forces of piezo stacks"),
    "blocking_force_full": (1.0, 1e5, "blocking forces of piezo stacks"),
    "length": (1e-3, 0.5, "lengths of piezo stacks"),
})
plausible_ranges(PsoSettings, {
    "particles": (2, 1000, "each particle is one design evaluation per iteration"),
    "max_iterations": (1, 1e5, "iterations of the swarm (2000 take seconds)"),
    "inertia_epochs": (1, 1e5, "iterations of the swarm"),
    "stall_epochs": (1, 1e5, "iterations of the swarm"),
})
