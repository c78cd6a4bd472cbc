"""File input/output shared by the CLI, experiments and benchmarks.

- :func:`write_atomic` writes a result file so that it is either complete or absent.
- :func:`read_csv_columns` reads numeric columns of a CSV chosen by header name or
  0-based index, with an optional row slice, and names the file/row/column of bad data.
"""

from __future__ import annotations

import csv
import io as _io
import json
import math
import os
import tempfile
import threading
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .errors import DataFileError

__all__ = ["write_atomic", "check_writable_dir", "check_regular_file", "check_distinct_paths",
           "read_json_model",
           "save_figure", "read_csv_rows",
           "read_csv_columns", "parse_row_slice", "detect_delimiter", "DELIMITERS",
           "require_samples", "check_length_scale", "MAX_TRAVEL", "INTERRUPT"]

#: Set when the user interrupted the run (Ctrl-C; the command line sets it from its
#: SIGINT handler).  Compiled code such as a solver's callbacks may swallow the
#: ``KeyboardInterrupt``: :func:`write_atomic` then still refuses to commit a result.
INTERRUPT = threading.Event()

#: Delimiter names accepted by :func:`read_csv_rows` (besides a single character).
DELIMITERS = {"comma": ",", "tab": "\t", "semicolon": ";", "whitespace": None}


def write_atomic(path: str | Path, data: str | bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    The file gets the usual permissions (``0o666`` less the umask); a path that
    cannot be written raises :class:`~stagectl.errors.DataFileError`.  After an
    interrupt (:data:`INTERRUPT`) nothing is written: ``KeyboardInterrupt`` is raised.

    Parameters
    ----------
    path : str or Path
        The file to write.
    data : str or bytes
        Its whole content (text is written as UTF-8).
    """
    path = Path(path)
    mode = "wb" if isinstance(data, bytes) else "w"
    if path.exists() and not path.is_file():
        raise DataFileError(path, "exists and is not a regular file (a folder, device or "
                                  "pipe): refusing to replace it")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise DataFileError(path, f"cannot write: {exc.strerror or exc}") from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, mode, **({} if mode == "wb" else {"encoding": "utf-8"})) as fh:
            fh.write(data)
        if INTERRUPT.is_set():              # an interrupt swallowed on the way: no result
            raise KeyboardInterrupt
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise DataFileError(path, f"cannot write: {exc.strerror or exc}") from None
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


#: Largest input file read whole [bytes] (a 50 000-row record is about 2 MB).
MAX_INPUT_BYTES = 512 * 2**20


def check_regular_file(path: str | Path) -> Path:
    """Refuse, before reading, what is not a regular file of a readable size.

    Parameters
    ----------
    path : str or Path
        The input file.

    Returns
    -------
    Path

    Raises
    ------
    DataFileError
        If it is missing, a folder, a device or pipe (which would be read forever), or
        larger than :data:`MAX_INPUT_BYTES`.
    """
    path = Path(path)
    if not path.exists():
        raise DataFileError(path, "file not found")
    if not path.is_file():
        raise DataFileError(path, "not a regular file (a folder, device or pipe)")
    size = path.stat().st_size
    if size > MAX_INPUT_BYTES:
        raise DataFileError(path, f"{size / 2**20:.0f} MiB is larger than the "
                                  f"{MAX_INPUT_BYTES / 2**20:.0f} MiB an input file may have")
    return path


class _BeyondFloat(Exception):
    pass


def _float_range_int(text: str) -> int:
    # JSON integers become floats in the models: refuse one no float can hold
    if len(text.lstrip("-")) > 308 and abs(int(text)) > 1.7976931348623157e308:
        raise _BeyondFloat(text)
    return int(text)


def read_json_model(path: str | Path, *, max_bytes: int = 64 * 2**20) -> Any:
    """The parsed content of a JSON model file, with every failure a clear error.

    Parameters
    ----------
    path : str or Path
        The JSON file.
    max_bytes : int
        Largest file accepted [bytes].

    Returns
    -------
    object
        The decoded JSON.

    Raises
    ------
    ModelFileError
        Missing, not a regular file (folder, device, pipe), too large, unreadable,
        nested too deeply or not valid JSON.
    """
    from .errors import ModelFileError

    path = Path(path)
    if path.exists() and (not path.is_file() or path.stat().st_size > max_bytes):
        raise ModelFileError(path, None, "not a regular model file (a folder, device, pipe, "
                                         f"or larger than {max_bytes / 2**20:.0f} MiB)")
    try:
        return json.loads(path.read_text(encoding="utf-8"), parse_int=_float_range_int)
    except _BeyondFloat as exc:
        raise ModelFileError(path, None, f"integer {str(exc)[:12]}... of {len(str(exc))} digits "
                                         "is beyond the range of a float") from None
    except FileNotFoundError:
        raise ModelFileError(path, None, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelFileError(path, None, f"cannot read: {exc}") from None
    except RecursionError:
        raise ModelFileError(path, None, "JSON nested too deeply: not a model file") from None
    except json.JSONDecodeError as exc:
        raise ModelFileError(path, None, f"not valid JSON: {exc}") from None


def check_distinct_paths(inputs, outputs) -> None:
    """Refuse an output path that is also an input (the run would destroy its input).

    Parameters
    ----------
    inputs, outputs : mapping of str to path or None
        ``{flag: path}`` of the files read and the files (or folders) written.

    Raises
    ------
    StagectlInputError
        Naming both flags.
    """
    from .errors import StagectlInputError

    seen = {}
    for flag, p in inputs.items():
        if p:
            seen[Path(p).resolve()] = flag
    for flag, p in outputs.items():
        if p and Path(p).resolve() in seen:
            raise StagectlInputError(f"{flag} {p} is also the input of {seen[Path(p).resolve()]}: "
                                     "refusing to overwrite an input")


def check_writable_dir(path: str | Path) -> Path:
    """Fail early (before long work) if ``path`` cannot be an output folder."""
    path = Path(path)
    for parent in (path, *path.parents):
        if parent.exists():
            if not parent.is_dir():
                raise DataFileError(path, f"'{parent}' is a file, not a folder")
            if not os.access(parent, os.W_OK):
                raise DataFileError(path, f"folder '{parent}' is not writable")
            break
    return path


def save_figure(fig, path: str | Path, *, dpi: int = 120) -> Path:
    """Save a matplotlib figure atomically as PNG and close it."""
    import io as _io

    import matplotlib.pyplot as plt

    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return write_atomic(path, buf.getvalue())


def parse_row_slice(text: str | None) -> slice:
    """Parse ``"START:STOP"`` (either side may be empty) into a slice."""
    if text is None:
        return slice(None)
    parts = text.split(":")
    if len(parts) != 2:
        raise DataFileError("--rows", f"'{text}' is not START:STOP")
    try:
        start, stop = (int(p) if p.strip() else None for p in parts)
    except ValueError:
        raise DataFileError("--rows", f"'{text}' is not START:STOP with whole numbers") from None
    return slice(start, stop)


def detect_delimiter(lines: Sequence[str]) -> str | None:
    """The delimiter of a delimited text file from its first lines.

    A comma anywhere makes it comma separated, else a tab makes it tab separated, else a
    semicolon; otherwise runs of blanks separate the cells (None).

    Parameters
    ----------
    lines : sequence of str
        The first lines of the file.
    """
    body = [ln for ln in lines if ln.strip()]
    for d in (",", "\t", ";"):
        if any(d in ln for ln in body):
            return d
    return None


def _delimiter(spec: str | None, path: Path, head: list[str]):
    if spec in (None, "auto"):
        return detect_delimiter(head)
    if spec in DELIMITERS:
        return DELIMITERS[spec]
    if spec == "\\t":
        return "\t"
    if len(spec) == 1:
        return spec
    raise DataFileError(path, f"delimiter '{spec}' is not one of auto, "
                              f"{', '.join(DELIMITERS)} or a single character")


def read_csv_rows(path: str | Path, *, line_numbers: list[int] | None = None,
                  delimiter: str | None = ",") -> list[list[str]]:
    """The non-empty rows of a CSV file as lists of cells; errors name the file.

    Parameters
    ----------
    path : str or Path
        The file.
    line_numbers : list or None
        If a list, the file line number of each returned row is appended to it
        (blank lines are skipped, so error messages need these).
    delimiter : str or None
        ``","`` (default), a name of :data:`DELIMITERS` (``"whitespace"``: runs of
        blanks), a single character, or ``"auto"``/None: detected from the first
        lines (:func:`detect_delimiter`).
    """
    path = Path(path)
    check_regular_file(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise DataFileError(path, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataFileError(path, f"cannot read: {exc}") from None
    lines = text.splitlines()
    d = _delimiter(delimiter, path, lines[:50])
    table = []
    if d is None:
        for k, ln in enumerate(lines, start=1):
            cells = ln.split()
            if cells:
                table.append(cells)
                if line_numbers is not None:
                    line_numbers.append(k)
    else:
        reader = csv.reader(_io.StringIO(text, newline=""), delimiter=d)
        try:
            for r in reader:
                if r and any(c.strip() for c in r):
                    table.append(r)
                    if line_numbers is not None:
                        line_numbers.append(reader.line_num)
        except csv.Error as exc:
            raise DataFileError(path, f"cannot read: {exc}", row=reader.line_num) from None
    if not table:
        raise DataFileError(path, "file is empty")
    return table


def _resolve_column(path, header: list[str] | None, ncols: int, col: str | int) -> int:
    if isinstance(col, int) or (isinstance(col, str) and col.strip().lstrip("-").isdigit()):
        idx = int(col)
        if not 0 <= idx < ncols:
            raise DataFileError(path, f"column index {idx} out of range (file has {ncols} columns)")
        return idx
    if header is None:
        raise DataFileError(path, f"column '{col}' named but the file has no header row")
    try:
        return header.index(col)
    except ValueError:
        raise DataFileError(path, f"no column '{col}' (header: {', '.join(header)})") from None


def read_csv_columns(path: str | Path, columns: Sequence[str | int], *,
                     rows: slice = slice(None), header: bool | None = None,
                     allow_nan: bool = False, delimiter: str | None = ",",
                     line_numbers: list[int] | None = None) -> list[np.ndarray]:
    """Read numeric columns from a CSV file.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    columns : sequence of str or int
        Header names or 0-based indices.
    rows : slice
        Data rows to keep (after the header).
    header : bool or None
        Whether the first row is a header; None detects it (a first row that is
        not all numbers is a header).
    allow_nan : bool
        Accept empty/NaN cells instead of raising.
    delimiter : str or None
        As for :func:`read_csv_rows` (``"auto"`` detects it).
    line_numbers : list or None
        If a list, the file line number of each selected row is appended to it.

    Returns
    -------
    list of ndarray
        One float array per requested column.
    """
    path = Path(path)
    lines: list[int] = []
    table = read_csv_rows(path, line_numbers=lines, delimiter=delimiter)

    def numeric(cell):
        try:
            float(cell)
            return True
        except ValueError:
            return cell.strip() == ""

    if header is None:
        header = not all(numeric(c) for c in table[0])
    names = [c.strip() for c in table[0]] if header else None
    body = table[1:] if header else table
    ncols = max(len(r) for r in table)
    idx = [_resolve_column(path, names, ncols, c) for c in columns]
    first = (1 if header else 0)
    selected = list(range(len(body)))[rows]
    if not selected:
        raise DataFileError(path, f"row selection {rows.start}:{rows.stop} holds no rows")
    if line_numbers is not None:
        line_numbers.extend(lines[i + (1 if header else 0)] for i in selected)
    out = [np.empty(len(selected)) for _ in idx]
    for k, i in enumerate(selected):
        r = body[i]
        for a, j in zip(out, idx):
            cell = r[j].strip() if j < len(r) else ""
            try:
                v = float(cell) if cell else math.nan
            except ValueError:
                raise DataFileError(path, f"'{cell}' is not a number",
                                    row=lines[i + first], column=columns[idx.index(j)]) from None
            if not math.isfinite(v) and not allow_nan:
                raise DataFileError(path, "missing or non-finite value",
                                    row=lines[i + first], column=columns[idx.index(j)])
            a[k] = v
    return out


#: Largest position a precision positioning stage reaches [m]: position data beyond it
#: are in another unit than the one they are read in.
MAX_TRAVEL = 1.0


def require_samples(path: str | Path, n: int, minimum: int, *, what: str = "rows") -> None:
    """Refuse a record with fewer than ``minimum`` samples (its figures would mean nothing).

    Parameters
    ----------
    path : str or Path
        The data file (for the message).
    n : int
        Samples the record has (after any row selection).
    minimum : int
        Fewest accepted.
    what : str
        What is counted, in words (``"rows"``, ``"rows after --lag"``).

    Raises
    ------
    DataFileError
    """
    if n < minimum:
        raise DataFileError(path, f"record too short: {n} {what}, need at least {minimum} for "
                                  "meaningful figures (check --rows and the file)")


def check_length_scale(path: str | Path, column: str, values, *, unit: str = "m",
                       limit: float = MAX_TRAVEL, span: float | None = None,
                       span_what: str = "the commanded move") -> None:
    """Refuse positions that are evidently in another unit than the one they are read in.

    Two tests: a value beyond ``limit`` (a precision stage travels less than a metre,
    so a 2 mm position written as ``2`` reads as 2 m), and a record whose range is a
    hundred times or more ``span`` (what the run is known to span: the commanded
    step, the reference path), which data in mm or µm read as metres give.

    Parameters
    ----------
    path : str or Path
        The data file.
    column : str
        The column (for the message).
    values : array_like
        The positions, converted to SI [m].
    unit : str
        The unit the column was read in (for the message).
    limit : float
        Largest plausible magnitude [m].
    span : float, optional
        What the record should span [m].
    span_what : str
        What ``span`` is, in words.

    Raises
    ------
    DataFileError
        Naming the file, the column, the value and the likely unit.
    """
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return
    peak = float(np.max(np.abs(a)))
    if peak > limit:
        raise DataFileError(path, f"positions up to {peak:g} {unit} are beyond the {limit:g} m a "
                                  f"precision stage travels: the column seems to be in mm or "
                                  f"µm, not {unit}; convert it", column=column)
    if span:
        ratio = float(np.ptp(a)) / abs(span)
        if ratio >= 100:
            likely = "mm" if 300 <= ratio <= 3000 else "another unit"
            raise DataFileError(path, f"the record spans {np.ptp(a):g} {unit}, {ratio:.0f} times "
                                      f"{span_what} ({abs(span):g} m): the column seems to be "
                                      f"in {likely}, not {unit}; convert it", column=column)
