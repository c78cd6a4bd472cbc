"""Helpers shared by the CLI sub-commands: argument types and JSON output."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from ..errors import StagectlInputError
from ..report import to_jsonable
from ..units import parse_quantity

__all__ = ["quantity_type", "print_json", "positive_int", "seed_int", "nonnegative_int"]


def quantity_type(si_unit: str, *, positive: bool = True):
    """argparse ``type=`` for a quantity with an optional unit suffix ("2mm", "16um")."""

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
        return v

    convert.__name__ = f"quantity in {si_unit}"
    return convert


def _whole_number(minimum: int, what: str):
    def convert(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
        if v < minimum:
            raise argparse.ArgumentTypeError(f"{what} {v} must be >= {minimum}")
        return v

    convert.__name__ = what
    return convert


#: argparse ``type=`` for a whole number >= 1
positive_int = _whole_number(1, "count")
#: argparse ``type=`` for a random seed: a whole number >= 0
seed_int = _whole_number(0, "seed")
#: argparse ``type=`` for a count that may be zero (e.g. samples of delay)
nonnegative_int = _whole_number(0, "count")


def print_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on stdout."""
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")
