"""Prandtl–Ishlinskii hysteresis: model, identification, inverse, files.

- :class:`PrandtlIshlinskiiModel`: weighted play operators (classical PI), optionally with
  a monotone static ramp term (generalised, asymmetric variant).
- :class:`PrandtlIshlinskiiIdentifier`: non-negative least squares on a threshold grid.
- :class:`PrandtlIshlinskiiInverse`: analytic inverse (Kuhnen 2003) or bisection.
- :func:`save_model`, :func:`load_model`: JSON model files (same conventions as the
  Preisach files).
"""

from ._model import PrandtlIshlinskiiModel, play_states, shape_basis
from ._identify import PrandtlIshlinskiiIdentifier
from ._inverse import PrandtlIshlinskiiInverse
from ._io import FORMAT, load_model, model_from_dict, model_to_dict, save_model

__all__ = ["PrandtlIshlinskiiModel", "PrandtlIshlinskiiIdentifier", "PrandtlIshlinskiiInverse",
           "play_states", "shape_basis", "save_model", "load_model", "model_to_dict",
           "model_from_dict", "FORMAT"]
