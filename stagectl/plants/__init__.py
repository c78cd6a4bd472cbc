"""Plants in general: summaries of python-control systems with named signals.

The stages' plant factories live with the stages (``stagectl.stages.<stage>.plants``);
:class:`stagectl.sim.SampledPlant` puts a plant and its nonlinear elements into the
sampled-data simulator.
"""

from .summary import dc_gains, plant_summary

__all__ = ["plant_summary", "dc_gains"]
