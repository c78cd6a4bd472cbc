"""The voice-coil-motor direct-drive XY stage (Wang et al. 2014).

- :mod:`.params`: :class:`VcmStageParams`, :func:`load_vcm` (``models/vcm_xy.toml``);
- :mod:`.plants`: bond-graph X/Y axis models, the PWM drive, the sampled plant;
- :mod:`.cascade`, :mod:`.coil_profile`: the cascaded force-compensation controller
  (defined in :mod:`.gains`, :mod:`.references`, :mod:`._kernel` and :mod:`.controller`);
- :mod:`.gains_file`: the cascade's entries in a ``stagectl tune`` gains file;
- :mod:`.time_optimal`: the minimum-time move under the supply limit;
- :mod:`.experiments`: the paper's plant, step, trajectory and ISO 230-2 experiments.
"""

from .cascade import (CascadeController, CascadeDesign, CascadeGains, resolve_gains,
                      simulate_axis, step_reference)
from .params import VcmStageParams, load_vcm
from .plants import (vcm_axis_with_drive, vcm_dc_gains, vcm_drive, vcm_sampled_plant,
                     vcm_x_axis, vcm_y_axis)

__all__ = ["VcmStageParams", "load_vcm", "vcm_x_axis", "vcm_y_axis", "vcm_drive",
           "vcm_axis_with_drive", "vcm_sampled_plant", "vcm_dc_gains", "CascadeDesign",
           "CascadeGains", "CascadeController", "resolve_gains", "simulate_axis",
           "step_reference"]
