"""Gain tuning with CasADi (:mod:`~stagectl.tuning.pid`; imported on first use)."""

from .._lazy import attach

#: public name -> module that defines it
_LAZY = {
    "PidTuner": ".pid",
    "TuningResult": ".pid",
}

__all__ = list(_LAZY)
__getattr__, __dir__ = attach(__name__, _LAZY)
