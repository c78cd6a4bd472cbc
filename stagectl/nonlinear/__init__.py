"""Nonlinear elements: Stribeck friction, Preisach and Prandtl–Ishlinskii hysteresis
(encoder quantisation and noise are part of :class:`stagectl.sim.SampledPlant`).

Import from the modules, e.g. ``from stagectl.nonlinear.friction import StribeckFriction``.
"""

__all__: list[str] = []
