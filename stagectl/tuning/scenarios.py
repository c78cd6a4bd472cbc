"""Plant scenarios for robust tuning and Monte Carlo verification.

A scenario is a copy of a stage's parameters with some fields scaled: the friction
fields together by one factor (log-uniform in ``friction``), each mass field
independently (uniform in ``1 +- mass``) and any field the user names
(``{"Keq": (0.8, 1.2)}``: a uniform factor).  Which fields are the friction and the
masses is the stage's choice (:class:`ScenarioSpec`, e.g.
:func:`stagectl.stages.vcm_xy.tuning.scenarios.scenario_spec`).
:func:`tuning_scenarios` gives a deterministic design set (the nominal plant, the
corners of friction x mass, then seeded random draws); :func:`monte_carlo_scenarios`
the random set used to verify; :func:`selection_scenarios` the design set extended by
independent draws.  Every draw comes from an explicit seeded
:class:`numpy.random.Generator`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import StagectlInputError

__all__ = ["ScenarioSpec", "tuning_scenarios", "monte_carlo_scenarios", "selection_scenarios",
           "batch_params", "parse_perturbation"]


@dataclass(frozen=True)
class ScenarioSpec:
    """Ranges of the plant perturbations.

    Parameters
    ----------
    friction : tuple of float
        Range of the friction factor (log-uniform) [1].
    mass : float
        Relative half-range of each mass (uniform ``1 +- mass``) [1].
    extra : dict
        ``{field: (lo, hi)}`` uniform factors on further parameter fields [1].
    friction_fields : tuple of str
        Parameter fields the friction factor scales (together).
    mass_fields : tuple of str
        Parameter fields that are masses (each drawn on its own).
    """

    friction: tuple[float, float] = (0.5, 2.0)
    mass: float = 0.2
    extra: dict = field(default_factory=dict)
    friction_fields: tuple = ()
    mass_fields: tuple = ()

    def __post_init__(self):
        lo, hi = self.friction
        if not (0 < lo <= hi and math.isfinite(hi)):
            raise StagectlInputError(f"friction range {self.friction} must satisfy 0 < lo <= hi")
        if not 0 <= self.mass < 1:
            raise StagectlInputError(f"mass spread {self.mass} must be in [0, 1)")
        for k, (a, b) in self.extra.items():
            if not (0 < a <= b and math.isfinite(b)):
                raise StagectlInputError(f"perturbation of {k}: range ({a}, {b}) must satisfy 0 < lo <= hi")

    def to_dict(self) -> dict:
        return {"friction": list(self.friction), "mass": self.mass,
                "extra": {k: list(v) for k, v in self.extra.items()},
                "friction_fields": list(self.friction_fields),
                "mass_fields": list(self.mass_fields)}


def parse_perturbation(text: str) -> tuple[str, tuple[float, float]]:
    """``"NAME=LO:HI"`` (factors, e.g. ``Keq=0.8:1.2``) -> ``(NAME, (LO, HI))``.

    Parameters
    ----------
    text : str
        The option text.
    """
    try:
        name, rng = text.split("=", 1)
        lo, hi = (float(v) for v in rng.split(":", 1))
    except ValueError:
        raise StagectlInputError(f"--perturb '{text}': expected NAME=LO:HI, e.g. Keq=0.8:1.2") from None
    return name.strip(), (lo, hi)


def _check_fields(p, spec: ScenarioSpec) -> None:
    names = {f.name for f in dataclasses.fields(p) if "unit" in f.metadata}
    for k in spec.friction_fields + spec.mass_fields:
        if k not in names:
            raise StagectlInputError(f"scenario field '{k}' is not a plant parameter")
    for k in spec.extra:
        if k not in names:
            raise StagectlInputError(f"--perturb: '{k}' is not a plant parameter "
                                     f"(one of {', '.join(sorted(names))})")


def _scaled(p, spec: ScenarioSpec, fric: float, masses: dict[str, float],
            extra: dict[str, float]):
    kw = {k: getattr(p, k) * fric for k in spec.friction_fields}
    kw.update({k: getattr(p, k) * masses[k] for k in spec.mass_fields})
    kw.update({k: getattr(p, k) * v for k, v in extra.items()})
    return dataclasses.replace(p, **kw)


def _draw(p, spec: ScenarioSpec, rng: np.random.Generator):
    lo, hi = spec.friction
    fric = float(np.exp(rng.uniform(math.log(lo), math.log(hi))))
    masses = {k: float(rng.uniform(1 - spec.mass, 1 + spec.mass)) for k in spec.mass_fields}
    extra = {k: float(rng.uniform(a, b)) for k, (a, b) in spec.extra.items()}
    return _scaled(p, spec, fric, masses, extra), {"friction": fric, **masses, **extra}


def tuning_scenarios(p, n: int, spec: ScenarioSpec | None = None, *, seed: int = 0):
    """Design set of ``n`` plants: nominal first, then the corners of friction x mass
    (all masses at ``1 - mass`` or ``1 + mass`` together), then random draws.

    Parameters
    ----------
    p : VcmStageParams
        Nominal parameters.
    n : int
        Number of scenarios (>= 1).
    spec : ScenarioSpec, optional
        Perturbation ranges and fields (default: no fields named, the nominal plant
        repeated).
    seed : int
        Seed of the random draws.

    Returns
    -------
    list of (params, dict of factors)
    """
    spec = ScenarioSpec() if spec is None else spec
    if n < 1:
        raise StagectlInputError(f"--scenarios {n} must be >= 1")
    _check_fields(p, spec)
    out = [(p, {"friction": 1.0, **{k: 1.0 for k in spec.mass_fields}})]
    lo, hi = spec.friction
    for f, m in itertools.product((lo, hi), (1 - spec.mass, 1 + spec.mass)):
        if len(out) >= n:
            break
        masses = {k: m for k in spec.mass_fields}
        extra = {k: b if f == hi else a for k, (a, b) in spec.extra.items()}
        out.append((_scaled(p, spec, f, masses, extra), {"friction": f, **masses, **extra}))
    rng = np.random.default_rng([seed, 1])
    while len(out) < n:
        out.append(_draw(p, spec, rng))
    return out


def monte_carlo_scenarios(p, n: int, spec: ScenarioSpec | None = None, *, seed: int = 2014):
    """``n`` random plants (sample ``i`` from ``default_rng([seed, i])``).

    Parameters
    ----------
    p : VcmStageParams
        Nominal parameters.
    n : int
        Number of draws.
    spec : ScenarioSpec, optional
        Perturbation ranges.
    seed : int
        Study seed.

    Returns
    -------
    list of (params, dict of factors)
    """
    spec = ScenarioSpec() if spec is None else spec
    _check_fields(p, spec)
    return [_draw(p, spec, np.random.default_rng([seed, i])) for i in range(n)]


def selection_scenarios(p, n_design: int, n: int, spec: ScenarioSpec | None = None, *,
                        seed: int = 0):
    """The plants candidates are judged on: the design set of :func:`tuning_scenarios`
    (``n_design`` plants, nominal first), then random draws up to ``n`` from a stream of
    their own (independent of the design set's and of :func:`monte_carlo_scenarios`).

    Parameters
    ----------
    p : VcmStageParams
        Nominal parameters.
    n_design : int
        Plants of the design set at the front.
    n : int
        Total plants (at least ``n_design``).
    spec : ScenarioSpec, optional
        Perturbation ranges.
    seed : int
        Seed of the design set and of the extra draws.

    Returns
    -------
    list of (params, dict of factors)
    """
    spec = ScenarioSpec() if spec is None else spec
    out = tuning_scenarios(p, n_design, spec, seed=seed)
    if n < n_design:
        raise StagectlInputError(f"selection set of {n} plants is smaller than the "
                                 f"{n_design} tuning scenarios")
    return out + [_draw(p, spec, np.random.default_rng([seed, 2, i]))
                  for i in range(n - n_design)]


def batch_params(plants):
    """One parameter set whose fields are arrays over ``plants`` (a simulator batch).

    Parameters
    ----------
    plants : sequence of VcmStageParams
        Scalar parameter sets.
    """
    first = plants[0]
    kw = {}
    for f in dataclasses.fields(first):
        if "unit" not in f.metadata:            # not a model-file number (e.g. the design)
            continue
        vals = np.array([getattr(q, f.name) for q in plants], dtype=float)
        kw[f.name] = vals if np.ptp(vals) > 0 else float(vals[0])
    return dataclasses.replace(first, **kw)
