"""Sampled-data simulation: continuous plants with nonlinear forces under discrete,
multi-rate controllers (python-control cannot mix timebases in one interconnect).

- :class:`SampledPlant`: continuous LTI plant + plant elements (friction, actuator chains,
  sensors; the contract is :mod:`stagectl.plants.elements`), saturation, quantisation,
  noise.
- :func:`simulate`: runs a controller against it; a compiled (numba) loop for
  controllers with ``compile()``, a Python loop otherwise; batches of parameter
  variants run in one compiled call.
- :class:`SimulationResult`: the signals by name, ``plot()``, ``to_dict()``, ``to_pandas()``.
"""

from ._plant import SampledPlant
from ._result import SimulationResult
from ._simulate import CompiledController, check_run_size, simulate

__all__ = ["SampledPlant", "SimulationResult", "CompiledController", "simulate",
           "check_run_size"]
