"""Control laws: the discrete PID (:mod:`~stagectl.control.pid`).

Stage-specific controllers live with their stage (the VCM cascade in
:mod:`stagectl.stages.vcm_xy.cascade`, the PZT feed-forward in
:mod:`stagectl.stages.pzt_xy.feedforward`).  The names below are imported on first use.
"""

from .._lazy import attach

#: public name -> module that defines it
_LAZY = {
    "DiscretePID": ".pid",
    "PIDController": ".pid",
    "pid_step": ".pid",
    "pid_params": ".pid",
    "ANTI_WINDUP": ".pid",
}

__all__ = list(_LAZY)
__getattr__, __dir__ = attach(__name__, _LAZY)
