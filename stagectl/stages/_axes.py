"""The one check of axis names for the stage packages, with the message they share.

A stage's plant factories, design rules, tables and sweep adapters take an axis
(``"x"``) or a set of axes (``("x", "y")``) by name; :func:`check_axis` and
:func:`check_axes` refuse any other with a :class:`~stagectl.errors.StagectlInputError`
naming what was given and where.
"""

from __future__ import annotations

from typing import Sequence

from ..errors import StagectlInputError

__all__ = ["XY", "check_axis", "check_axes"]

#: The axes of an XY stage.
XY = ("x", "y")


def _alternatives(axes: Sequence[str], word: str) -> str:
    names = [f"'{a}'" for a in axes]
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} {word} {names[-1]}"


def check_axis(axis: str, where: str = "axis", axes: Sequence[str] = XY) -> str:
    """Return ``axis`` if it is one of ``axes``, else raise naming ``where``.

    Parameters
    ----------
    axis : str
        The axis name given.
    where : str
        What the axis was given as, for the message (an argument, a file's key).
    axes : sequence of str
        The stage's axes (default ``("x", "y")``).

    Raises
    ------
    StagectlInputError
        ``"<where> must be 'x' or 'y', got 'z'"``.

    Examples
    --------
    >>> check_axis("y")
    'y'
    """
    if axis not in tuple(axes):
        raise StagectlInputError(f"{where} must be {_alternatives(axes, 'or')}, got '{axis}'")
    return axis


def check_axes(axes, where: str = "axes", known: Sequence[str] = XY) -> tuple:
    """Return ``axes`` as a tuple if it names one or more of ``known``, each once.

    Parameters
    ----------
    axes : sequence of str
        The axes given.
    where : str
        What they were given as, for the message.
    known : sequence of str
        The stage's axes (default ``("x", "y")``).

    Raises
    ------
    StagectlInputError
        ``"<where> must be 'x' and/or 'y', got (...)"``: empty, repeated or unknown.

    Examples
    --------
    >>> check_axes(["x", "y"])
    ('x', 'y')
    """
    got = tuple(axes)
    if not got or len(set(got)) != len(got) or any(a not in tuple(known) for a in got):
        raise StagectlInputError(f"{where} must be {_alternatives(known, 'and/or')}, "
                                 f"got {got}")
    return got
