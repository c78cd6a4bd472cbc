"""The VCM stage's plant scenarios: which of its parameters are the friction and the
masses (:class:`stagectl.tuning.scenarios.ScenarioSpec`)."""

from __future__ import annotations

from ....tuning.scenarios import ScenarioSpec

__all__ = ["MASS_FIELDS", "FRICTION_FIELDS", "scenario_spec"]

#: mass fields of :class:`stagectl.stages.vcm_xy.params.VcmStageParams` varied by ``mass``
MASS_FIELDS = ("Mr", "M1", "M2", "M3")
#: friction fields scaled together by ``friction`` (Coulomb and static)
FRICTION_FIELDS = ("Fc", "Fst")


def scenario_spec(friction: tuple = (0.5, 2.0), mass: float = 0.2,
                  extra: dict | None = None) -> ScenarioSpec:
    """The perturbations of the VCM axes: friction ``friction`` (factor range), each mass
    ``1 +- mass``, and ``extra`` ``{field: (lo, hi)}``.

    Parameters
    ----------
    friction : tuple of float
        Friction factor range [1].
    mass : float
        Relative mass spread [1].
    extra : dict, optional
        Further parameter fields and their factor ranges [1].
    """
    return ScenarioSpec(friction=tuple(friction), mass=mass, extra=dict(extra or {}),
                        friction_fields=FRICTION_FIELDS, mass_fields=MASS_FIELDS)
