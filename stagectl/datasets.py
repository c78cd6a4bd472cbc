"""Reference data shipped with stagectl (the repository's ``data/`` folder).

Each file keeps its source and licence notice beside it in ``data/``.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

__all__ = ["data_path", "HYSTERESIS_DATA"]

#: The measured piezo hysteresis record (SmartHysteresis, doi:10.1063/5.0146134).
HYSTERESIS_DATA = "hysteresis_v_150_1hz.csv"


def data_path(name: str) -> Path | None:
    """Path of the reference data file ``name``, or None when it is not available.

    Looked up in ``$STAGECTL_DATA_DIR`` when set, then in the installed package (a
    wheel carries ``data/`` as ``stagectl/_bundled_data``), then in the ``data/``
    folder of the checkout an editable install runs from.

    Parameters
    ----------
    name : str
        File name, e.g. :data:`HYSTERESIS_DATA`.

    Returns
    -------
    pathlib.Path or None

    Examples
    --------
    >>> data_path(HYSTERESIS_DATA).name
    'hysteresis_v_150_1hz.csv'
    """
    env = os.environ.get("STAGECTL_DATA_DIR")
    candidates = [Path(env) / name] if env else []
    packaged = resources.files("stagectl") / "_bundled_data" / name
    candidates += [Path(str(packaged)), Path(__file__).resolve().parents[1] / "data" / name]
    for c in candidates:
        if c.is_file():
            return c
    return None
