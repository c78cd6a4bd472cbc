"""Nonlinear elements: Stribeck friction, Preisach and Prandtl–Ishlinskii hysteresis,
the compiled laws of actuator-chain plant elements (amplifier, rate-dependent PI
hysteresis, log creep; :mod:`stagectl.nonlinear.elements`); encoder quantisation and
noise are part of :class:`stagectl.sim.SampledPlant`.

The names below are imported on first use (``stagectl.nonlinear.PreisachModel``).
"""

from .._lazy import attach

#: public name -> module that defines it
_LAZY = {
    "StribeckFriction": ".friction",
    "stribeck_force": ".friction",
    "stribeck_magnitude": ".friction",
    "stribeck_update": ".friction",
    "amplifier_element": ".elements",
    "rate_dependent_pi_element": ".elements",
    "log_creep_element": ".elements",
    "PreisachModel": ".preisach",
    "PreisachIdentifier": ".preisach",
    "PreisachInverse": ".preisach",
    "HysteresisClipWarning": ".preisach",
    "decaying_sine_voltage": ".preisach",
    "forc_voltage": ".preisach",
    "table_search_inverse": ".preisach",
    "save_model": ".preisach",
    "load_model": ".preisach",
}

__all__ = list(_LAZY)
__getattr__, __dir__ = attach(__name__, _LAZY)
