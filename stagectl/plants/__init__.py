"""Plants in general: summaries of python-control systems with named signals.

The stages' plant factories live with the stages (``stagectl.stages.<stage>.plants``);
:mod:`stagectl.plants.elements` is the contract of the nonlinear plant elements
(friction, actuators, sensors) that :class:`stagectl.sim.SampledPlant` puts beside the
LTI part and the sampled-data simulator runs inside its compiled loop.
"""

from .elements import PlantElement, check_element
from .summary import dc_gains, plant_summary

__all__ = ["plant_summary", "dc_gains", "PlantElement", "check_element"]
