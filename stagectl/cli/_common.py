"""Helpers shared by the CLI sub-commands: argument types and JSON output."""

from __future__ import annotations

import argparse
import contextlib
import json
import time
import sys
from typing import Any

from ..errors import StagectlInputError
from ..report import to_jsonable
from ..units import parse_quantity

__all__ = ["quantity_type", "print_json", "positive_int", "seed_int", "nonnegative_int",
           "count_type", "check_limit", "format_si", "timed"]


def format_si(value: float, si_unit: str) -> str:
    """``value`` [``si_unit``] in the unit people read it in (mm, µm, ms, kHz).

    Parameters
    ----------
    value : float
        The value in SI.
    si_unit : str
        Its SI unit.
    """
    a = abs(value)
    if si_unit == "m" and 0 < a < 1:
        return (f"{value * 1e3:g} mm" if a >= 1e-3 else f"{value * 1e6:g} µm" if a >= 1e-6
                else f"{value * 1e9:g} nm")
    if si_unit == "m/s" and 0 < a < 1:
        return f"{value * 1e3:g} mm/s"
    if si_unit == "s" and 0 < a < 1:
        return f"{value * 1e3:g} ms" if a >= 1e-3 else f"{value * 1e6:g} µs"
    if si_unit == "Hz" and a >= 1e3:
        return f"{value * 1e-3:g} kHz"
    return f"{value:g}" + ("" if si_unit == "1" else f" {si_unit}")


def check_limit(flag: str, value: float, si_unit: str, *, minimum: float | None = None,
                maximum: float | None = None, why: str = "") -> float:
    """Refuse ``value`` of ``flag`` outside ``[minimum, maximum]``, naming flag and limit.

    Parameters
    ----------
    flag : str
        The flag (or flags) that set the value, e.g. ``"--turns"``.
    value : float
        The value [``si_unit``].
    si_unit : str
        Its SI unit.
    minimum, maximum : float, optional
        The limits [``si_unit``].
    why : str
        Why the limit is there (work that would not fit, a meaningless figure).

    Returns
    -------
    float
        ``value``.

    Raises
    ------
    StagectlInputError
    """
    reason = f" ({why})" if why else ""
    if maximum is not None and not value <= maximum:
        raise StagectlInputError(f"{flag} {format_si(value, si_unit)} is above the limit "
                                 f"{format_si(maximum, si_unit)}{reason}")
    if minimum is not None and not value >= minimum:
        raise StagectlInputError(f"{flag} {format_si(value, si_unit)} is below the limit "
                                 f"{format_si(minimum, si_unit)}{reason}")
    return value


def quantity_type(si_unit: str, *, positive: bool = True, minimum: float | None = None,
                  maximum: float | None = None, why: str = ""):
    """argparse ``type=`` for a quantity with an optional unit suffix ("2mm", "16um").

    Parameters
    ----------
    si_unit : str
        SI unit of the result.
    positive : bool
        Refuse values <= 0.
    minimum, maximum : float, optional
        Limits [``si_unit``]: a value outside is refused naming the limit and ``why``
        (argparse adds the flag).
    why : str
        Why the limits are there.
    """

    def convert(text: str) -> float:
        bare = text.strip().lstrip("+-").replace(".", "", 1).replace("e", "", 1).replace(
            "E", "", 1).replace("-", "", 1).replace("+", "", 1).isdigit()
        if si_unit in ("m", "m/s", "m/s^2") and bare and float(text) != 0:
            # a bare 2 would be 2 m on a stage with a stroke of millimetres
            raise argparse.ArgumentTypeError(
                f"'{text}' has no unit: give one, e.g. "
                + (f"{text}mm or {text}um (lengths are not read as bare metres)" if si_unit == "m"
                   else f"{text}mm/s (speeds are not read as bare m/s)" if si_unit == "m/s"
                   else f"{text}mm/s^2"))
        try:
            v = parse_quantity(text, si_unit)
        except StagectlInputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if positive and v <= 0:
            raise argparse.ArgumentTypeError(f"'{text}' must be > 0")
        try:
            check_limit(f"'{text}' =", v, si_unit, minimum=minimum, maximum=maximum, why=why)
        except StagectlInputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return v

    convert.__name__ = f"quantity in {si_unit}"
    return convert


def _whole_number(minimum: int, what: str, maximum: int | None = None, why: str = ""):
    def convert(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"{what} {v} must be >= {minimum}")
        if maximum is not None and v > maximum:
            raise argparse.ArgumentTypeError(f"{what} {v} is above the limit {maximum}"
                                             + (f" ({why})" if why else ""))
        return v

    convert.__name__ = what
    return convert


def count_type(maximum: int, why: str, *, minimum: int = 1, what: str = "count"):
    """argparse ``type=`` for a whole number in ``[minimum, maximum]``.

    Parameters
    ----------
    maximum : int
        Largest accepted (a bigger one is refused naming the limit and ``why``).
    why : str
        Why the limit is there (the work or memory it would take).
    minimum : int
        Smallest accepted.
    what : str
        Name of the number in messages.
    """
    return _whole_number(minimum, what, maximum, why)


#: argparse ``type=`` for a whole number >= 1
positive_int = _whole_number(1, "count")
#: argparse ``type=`` for a random seed: a whole number >= 0
seed_int = _whole_number(0, "seed", 2**63 - 1, "numpy seeds are 64-bit")
#: argparse ``type=`` for a count that may be zero (e.g. samples of delay)
nonnegative_int = _whole_number(0, "count")


@contextlib.contextmanager
def timed(what: str):
    """Progress lines around a long step of a command: what starts, and when it is done.

    They go through :func:`stagectl.report.progress_line` (the ``stagectl`` logger:
    ``stagectl -q`` silences them).

    Parameters
    ----------
    what : str
        The work, e.g. ``"simulating the ISO test (7 targets, 5 cycles)"``.
    """
    from ..report import progress_line

    t0 = time.perf_counter()
    progress_line(f"{what} ...")
    yield
    progress_line(f"{what}: done in {time.perf_counter() - t0:.1f} s")


def print_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on stdout."""
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")
