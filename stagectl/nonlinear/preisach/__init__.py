"""Classical Preisach hysteresis: model, identification, inverse, files.

- :class:`PreisachModel`: Everett-function operator with staircase memory (thesis eq 7-5/7-6).
- :class:`PreisachIdentifier`, :func:`decaying_sine_voltage`: identification (eq 7-7/7-8, NNLS).
- :class:`PreisachInverse`, :func:`table_search_inverse`: inverse compensator (Fig 7.12).
- :func:`save_model`, :func:`load_model`: human-readable JSON model files.
"""

from ._model import (HysteresisClipWarning, PreisachModel, density_to_everett,
                     everett_to_density)

from ._identify import (PRIOR_WEIGHTS, PreisachIdentifier, decaying_sine_voltage,
                        forc_voltage,
                        prediction_errors, straight_line_errors, turning_points)
from ._inverse import PreisachInverse, table_search_inverse
from ._io import load_model, model_from_dict, model_to_dict, save_model

__all__ = ["PreisachModel", "HysteresisClipWarning", "density_to_everett", "everett_to_density",
           "PreisachIdentifier", "decaying_sine_voltage", "forc_voltage", "turning_points",
           "prediction_errors", "straight_line_errors", "PRIOR_WEIGHTS", "PreisachInverse",
           "table_search_inverse", "save_model", "load_model", "model_to_dict",
           "model_from_dict"]
