"""Helpers for readable ``repr`` and ``_repr_html_`` of stagectl objects.

Values are SI inside the package; these helpers put them in front of a person with
an engineering prefix (``0.002 m`` -> ``2 mm``, ``1e-4 s`` -> ``100 µs``).

Examples
--------
>>> format_quantity(2e-3, "m")
'2 mm'
>>> format_quantity(1.5e-6, "m")
'1.5 µm'
>>> format_quantity(1e-4, "s")
'100 µs'
>>> format_quantity(0.0, "m")
'0 m'
>>> format_number(21000.0)
'2.1e+04'
"""

from __future__ import annotations

import html
import math
from typing import Iterable, Sequence

__all__ = ["format_quantity", "format_number", "html_table", "name_list"]

_PREFIXES = [(1e9, "G"), (1e6, "M"), (1e3, "k"), (1.0, ""), (1e-3, "m"), (1e-6, "µ"),
             (1e-9, "n"), (1e-12, "p")]


def format_quantity(value: float, unit: str, *, digits: int = 4) -> str:
    """``value`` [SI ``unit``] with an engineering prefix and ``digits`` significant digits.

    Parameters
    ----------
    value : float
        The value in the SI unit ``unit`` [unit].
    unit : str
        SI unit symbol without prefix (``"m"``, ``"s"``, ``"Hz"``).
    digits : int
        Significant digits [1].

    Returns
    -------
    str
    """
    v = float(value)
    if not math.isfinite(v):
        return f"{v} {unit}"
    if v == 0.0:
        return f"0 {unit}"
    mag = abs(v)
    for scale, prefix in _PREFIXES:
        if mag >= scale * (1 - 0.5 * 10 ** (-digits)):
            break
    return f"{v / scale:.{digits}g} {prefix}{unit}"


def format_number(value: float, *, digits: int = 4) -> str:
    """A number with ``digits`` significant digits (``g`` format).

    Parameters
    ----------
    value : float
        The number [any unit].
    digits : int
        Significant digits [1].

    Returns
    -------
    str
    """
    return f"{float(value):.{digits}g}"


def name_list(names: Sequence[str], *, limit: int = 8) -> str:
    """``a, b, c`` or ``a, b, ... (12)`` when there are more than ``limit`` names.

    Parameters
    ----------
    names : sequence of str
        The names.
    limit : int
        Most names shown [1].

    Returns
    -------
    str
    """
    names = list(names)
    if not names:
        return "-"
    if len(names) <= limit:
        return ", ".join(names)
    return ", ".join(names[:limit]) + f", ... ({len(names)})"


def html_table(rows: Iterable[Sequence[object]], *, header: Sequence[str] | None = None,
               caption: str | None = None) -> str:
    """A small HTML table (every cell escaped) for a Jupyter ``_repr_html_``.

    Parameters
    ----------
    rows : iterable of sequence
        Table rows; each cell is shown with ``str``.
    header : sequence of str, optional
        Column headings.
    caption : str, optional
        Caption above the table.

    Returns
    -------
    str
    """
    esc = lambda c: html.escape(str(c))  # noqa: E731
    out = ["<table>"]
    if caption:
        out.append(f"<caption>{esc(caption)}</caption>")
    if header:
        out.append("<tr>" + "".join(f"<th>{esc(h)}</th>" for h in header) + "</tr>")
    for row in rows:
        out.append("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in row) + "</tr>")
    out.append("</table>")
    return "".join(out)
