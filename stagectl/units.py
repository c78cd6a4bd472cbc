"""Unit conversion at the edges: model files, CLI arguments, reports.

Only a small, explicit table of units is known; anything else is an error.  Inside
stagectl every quantity is SI.

Examples
--------
>>> to_si(2.0, "mm")
(0.002, 'm')
>>> parse_quantity("2mm", "m")
0.002
>>> parse_quantity("16 um", "m")
1.6e-05
"""

from __future__ import annotations

import math
import re

from .errors import StagectlInputError

__all__ = ["UNITS", "to_si", "parse_quantity", "canonical_unit"]

#: unit -> (factor to SI, SI unit).  Aliases (µm/um) map to the same entry.
UNITS: dict[str, tuple[float, str]] = {
    # length
    "m": (1.0, "m"), "mm": (1e-3, "m"), "um": (1e-6, "m"), "µm": (1e-6, "m"),
    "nm": (1e-9, "m"), "cm": (1e-2, "m"),
    # time, frequency
    "s": (1.0, "s"), "ms": (1e-3, "s"), "us": (1e-6, "s"), "µs": (1e-6, "s"),
    "Hz": (1.0, "Hz"), "kHz": (1e3, "Hz"), "rad/s": (1.0, "rad/s"), "1/s": (1.0, "1/s"),
    # mass, density
    "kg": (1.0, "kg"), "g": (1e-3, "kg"), "kg/m^3": (1.0, "kg/m^3"),
    # electrical
    "V": (1.0, "V"), "A": (1.0, "A"), "ohm": (1.0, "ohm"), "H": (1.0, "H"), "mH": (1e-3, "H"),
    "N/A": (1.0, "N/A"), "V*s/m": (1.0, "V*s/m"), "A/V": (1.0, "A/V"), "V/A": (1.0, "V/A"),
    # controller gains (stagectl.stages.vcm_xy.cascade)
    "V/m": (1.0, "V/m"), "V/mm": (1e3, "V/m"), "V/(m/s^2)": (1.0, "V/(m/s^2)"),
    "V/(m*s)": (1.0, "V/(m*s)"),
    "V/V": (1.0, "V/V"), "V/(A*s)": (1.0, "V/(A*s)"), "m/V": (1.0, "m/V"), "um/V": (1e-6, "m/V"),
    # mechanics
    "N": (1.0, "N"), "N/m": (1.0, "N/m"), "N/um": (1e6, "N/m"), "N*s/m": (1.0, "N*s/m"),
    "mm/s": (1e-3, "m/s"), "um/s": (1e-6, "m/s"), "N/s": (1.0, "N/s"),
    # observer noise intensities (stagectl.stages.vcm_xy.cascade_observer)
    "N^2*s": (1.0, "N^2*s"), "N^2/s": (1.0, "N^2/s"), "(m/s)^2": (1.0, "(m/s)^2"),
    "m/s": (1.0, "m/s"), "m/s^2": (1.0, "m/s^2"), "m/N": (1.0, "m/N"), "um/N": (1e-6, "m/N"),
    "Pa": (1.0, "Pa"), "MPa": (1e6, "Pa"), "GPa": (1e9, "Pa"),
    "rad": (1.0, "rad"), "mrad": (1e-3, "rad"), "urad": (1e-6, "rad"), "µrad": (1e-6, "rad"),
    "rad/(N*m)": (1.0, "rad/(N*m)"), "deg": (math.pi / 180.0, "rad"),
    # PZT drive gains
    "V/um": (1e6, "V/m"), "V/(um*s)": (1e6, "V/(m*s)"), "V*s/um": (1e6, "V*s/m"),
    "rad/m": (1.0, "rad/m"), "urad/um": (1.0, "rad/m"), "µrad/µm": (1.0, "rad/m"), "um/um": (1.0, "1"), "µm/µm": (1.0, "1"),
    # dimensionless
    "1": (1.0, "1"), "-": (1.0, "1"), "%": (1e-2, "1"), "count": (1.0, "1"),
}


def canonical_unit(unit: str) -> str:
    """The SI unit that ``unit`` converts to; raises for unknown units."""
    return to_si(1.0, unit)[1]


def to_si(value: float, unit: str) -> tuple[float, str]:
    """Convert ``value`` given in ``unit`` to SI; return ``(si_value, si_unit)``."""
    try:
        factor, si = UNITS[unit.strip()]
    except KeyError:
        raise StagectlInputError(
            f"unknown unit '{unit}' (known: {', '.join(sorted(UNITS))})") from None
    return value * factor, si


_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\d\s].*)?$")


def parse_quantity(text: str, si_unit: str, *, name: str = "value") -> float:
    """Parse a CLI quantity such as ``"2mm"``, ``"16 um"`` or ``"0.002"`` (already SI).

    Parameters
    ----------
    text : str
        Number with an optional unit suffix.
    si_unit : str
        The SI unit the result is in; the suffix must convert to it.
    name : str
        Argument name, used in error messages.
    """
    m = _QUANTITY.match(str(text))
    if not m:
        raise StagectlInputError(f"{name}: cannot read '{text}' as a number with a unit")
    value = float(m.group(1))
    unit = (m.group(2) or si_unit).strip()
    try:
        si_value, si = to_si(value, unit)
    except StagectlInputError as exc:
        raise StagectlInputError(f"{name}: {exc}") from None
    if si != si_unit:
        raise StagectlInputError(f"{name}: unit '{unit}' is not a {si_unit} quantity")
    if not math.isfinite(si_value):
        raise StagectlInputError(f"{name}: '{text}' is not finite")
    return si_value
