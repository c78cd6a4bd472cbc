"""Metrics: step metrics in absolute units, tracking and contouring errors, ISO 230-2.

The names below are imported on first use (``stagectl.metrics.step_metrics``).
"""

from .._lazy import attach

#: public name -> module that defines it
_LAZY = {
    "StepMetrics": ".step",
    "step_metrics": ".step",
    "settling_time": ".step",
    "within_band": ".step",
    "AxisTracking": ".tracking",
    "TrackingMetrics": ".tracking",
    "tracking_errors": ".tracking",
    "contour_error": ".tracking",
    "circle_contour_error": ".tracking",
    "Iso230Result": ".iso230",
    "iso230_2": ".iso230",
    "read_iso230_csv": ".iso230",
}

__all__ = list(_LAZY)
__getattr__, __dir__ = attach(__name__, _LAZY)
