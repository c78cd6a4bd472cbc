"""Gain tuning with CasADi.

- :mod:`stagectl.tuning.pid`: a discrete position PID on a linear plant;
- :mod:`stagectl.tuning.cascade`: the VCM cascade over plant scenarios
  (:mod:`~stagectl.tuning.scenarios`), verified on the nonlinear simulator
  (:mod:`~stagectl.tuning.verify`), with a derivative-free peer
  (:mod:`~stagectl.tuning.baseline`) and step profiles (:mod:`~stagectl.tuning.profiles`);
- :mod:`stagectl.tuning.gains_file`: the gains file ``stagectl tune --out`` writes;
- :mod:`stagectl.tuning.time_optimal`: the minimum-time move.
"""

__all__: list[str] = []
