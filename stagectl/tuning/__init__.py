"""Gain tuning with CasADi.

- :mod:`stagectl.tuning.pid`: a discrete position PID on a linear plant;
- :mod:`stagectl.tuning.scenarios`: plant scenarios (the stage names the fields);
- :mod:`stagectl.stages.vcm_xy.tuning.cascade`: the VCM cascade over plant scenarios
  (:mod:`~stagectl.stages.vcm_xy.tuning.scenarios`), verified on the nonlinear simulator
  (:mod:`~stagectl.stages.vcm_xy.tuning.verify`), with a derivative-free peer
  (:mod:`~stagectl.stages.vcm_xy.tuning.baseline`) and step profiles (:mod:`~stagectl.stages.vcm_xy.tuning.profiles`);
- :mod:`stagectl.tuning.gains_file`: the gains file ``stagectl tune --out`` writes;
- :func:`stagectl.stages.vcm_xy.time_optimal.vcm_minimum_time_move`: the minimum-time move.
"""

from .._lazy import attach

#: public name -> module that defines it
_LAZY = {
    "PidTuner": ".pid",
    "TuningResult": ".pid",
}

__all__ = list(_LAZY)
__getattr__, __dir__ = attach(__name__, _LAZY)
