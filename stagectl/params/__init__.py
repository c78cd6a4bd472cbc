"""Model files: value, unit and source per entry, validated into frozen dataclasses.

Each stage's schema lives with the stage (``stagectl.stages.<stage>.params``).
"""

from ._loader import (Entry, ModelFile, build, bundled_model_path, param,
                      read_model_file, resolve_model_path)

__all__ = ["Entry", "ModelFile", "param", "build", "read_model_file",
           "bundled_model_path", "resolve_model_path"]
