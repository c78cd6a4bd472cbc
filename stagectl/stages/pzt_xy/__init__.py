"""The flexure XY stage driven by PZT stacks, with Preisach hysteresis (Huang 2011).

- :mod:`.params`: :class:`PztStageParams`, :func:`load_pzt` (``models/pzt_stage.toml``);
- :mod:`.plants`: the simulated actuator (amplifier, hysteresis, creep) and stage;
  :func:`pzt_xy_plant` puts the actuators in the plant as elements of the compiled loop;
- :mod:`.feedforward`: the thesis's four controllers (open loop, inverse feed-forward,
  PID, PID + feed-forward);
- :mod:`.experiments`: identification and control experiments;
- :mod:`.tuning`: the PID + feed-forward tuned with CasADi over plant scenarios and
  verified on the full simulator (``stagectl tune --stage pzt-xy``).
"""

from .feedforward import (CONTROLLER_KINDS, FeedforwardPIDController, InverseFeedforward,
                          make_pzt_controller)
from .params import PztStageParams, load_pzt
from .plants import (PztActuator, PztDrivenController, pzt_actuator, pzt_actuator_elements,
                     pzt_flexure_plant, pzt_xy_plant)

__all__ = ["PztStageParams", "load_pzt", "PztActuator", "pzt_actuator", "PztDrivenController",
           "pzt_flexure_plant", "pzt_xy_plant", "pzt_actuator_elements", "CONTROLLER_KINDS", "FeedforwardPIDController",
           "InverseFeedforward", "make_pzt_controller"]
