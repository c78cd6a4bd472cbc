"""Nonlinear elements: Stribeck friction, Preisach and Prandtl–Ishlinskii hysteresis
(encoder quantisation and noise are part of :class:`stagectl.sim.SampledPlant`).

The names below are imported on first use (``stagectl.nonlinear.PreisachModel``).
"""

from .._lazy import attach

#: public name -> module that defines it
_LAZY = {
    "StribeckFriction": ".friction",
    "stribeck_magnitude": ".friction",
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
