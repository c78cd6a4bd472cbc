"""State estimation from the simulated (quantised, noisy) encoder, with filterpy
(:mod:`~stagectl.estimation.kalman`; the names below are imported on first use).
"""

from .._lazy import attach

#: public name -> module that defines it
_LAZY = {
    "encoder_kalman": ".kalman",
    "model_kalman": ".kalman",
    "run_filter": ".kalman",
    "steady_state_gain": ".kalman",
}

__all__ = list(_LAZY)
__getattr__, __dir__ = attach(__name__, _LAZY)
