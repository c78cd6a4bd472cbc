"""Positioning accuracy and repeatability after ISO 230-2 (bidirectional runs).

Wang et al. 2014 (section 4, Fig 16) measure the VCM stage "after the ISO standard":
7 targets over 12 mm, 5 bidirectional cycles.  With targets ``P_i`` (i = 1..m),
runs ``j = 1..n`` in each direction and deviations ``x_ij = measured - target``:

.. math::
    \\bar x_{i\\uparrow} = \\frac{1}{n}\\sum_j x_{ij\\uparrow}, \\quad
    s_{i\\uparrow} = \\sqrt{\\frac{1}{n-1}\\sum_j (x_{ij\\uparrow} - \\bar x_{i\\uparrow})^2},
    \\quad B_i = \\bar x_{i\\uparrow} - \\bar x_{i\\downarrow}

    R_{i\\uparrow} = 4 s_{i\\uparrow}, \\quad
    R_i = \\max(2 s_{i\\uparrow} + 2 s_{i\\downarrow} + |B_i|, R_{i\\uparrow}, R_{i\\downarrow})

    E_\\uparrow = \\max_i \\bar x_{i\\uparrow} - \\min_i \\bar x_{i\\uparrow}, \\quad
    E = \\max(\\bar x_\\uparrow, \\bar x_\\downarrow) - \\min(\\bar x_\\uparrow, \\bar x_\\downarrow),
    \\quad M = \\max_i \\bar x_i - \\min_i \\bar x_i, \\; \\bar x_i = (\\bar x_{i\\uparrow} + \\bar x_{i\\downarrow})/2

    A_\\uparrow = \\max_i(\\bar x_{i\\uparrow} + 2 s_{i\\uparrow}) - \\min_i(\\bar x_{i\\uparrow} - 2 s_{i\\uparrow}),
    \\quad A = \\max(\\bar x + 2s)_{\\uparrow\\downarrow} - \\min(\\bar x - 2s)_{\\uparrow\\downarrow}

``R = max R_i`` (and ``R_up``, ``R_down`` likewise), ``B = max |B_i|``.
"up" (``+``) is the direction of increasing position.

Examples
--------
>>> res = iso230_2(target=[0, 0, 0, 0, 1, 1, 1, 1], direction="++--++--",
...                run=[1, 2, 1, 2, 1, 2, 1, 2],
...                measured=[0.0, 2.0, -1.0, -1.0, 1.0, 1.0, 1.0, 3.0])
>>> res.B, res.M, res.E
(2.0, 0.5, 2.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataFileError, StagectlInputError
from ..io import read_csv_rows

__all__ = ["Iso230Result", "iso230_2", "read_iso230_csv", "SCALAR_KEYS"]

#: The scalar figures of :class:`Iso230Result`, in report order.
SCALAR_KEYS = ("A", "A_up", "A_down", "R", "R_up", "R_down", "E", "E_up", "E_down",
               "B", "M")


@dataclass(frozen=True)
class Iso230Result:
    """ISO 230-2 figures (all in the unit of the input, SI: metres).

    Attributes
    ----------
    targets : ndarray, shape (m,)
        Target positions ``P_i``, increasing [m].
    mean_up, mean_down : ndarray, shape (m,)
        Mean deviations per target and direction [m].
    std_up, std_down : ndarray, shape (m,)
        Sample standard deviations (``ddof = 1``) [m].
    reversal : ndarray, shape (m,)
        ``B_i = mean_up - mean_down`` [m].
    repeat_up, repeat_down, repeat : ndarray, shape (m,)
        ``R_i_up``, ``R_i_down`` and ``R_i`` [m].
    n_up, n_down : ndarray of int
        Runs per target and direction (counts, no unit).
    A, A_up, A_down : float
        Accuracy (bidirectional and one-way) [m].
    R, R_up, R_down : float
        Repeatability [m].
    E, E_up, E_down : float
        Systematic positioning error [m].
    B : float
        Largest reversal value ``max |B_i|`` [m].
    M : float
        Mean bidirectional positioning error [m].
    """

    targets: np.ndarray
    mean_up: np.ndarray
    mean_down: np.ndarray
    std_up: np.ndarray
    std_down: np.ndarray
    reversal: np.ndarray
    repeat_up: np.ndarray
    repeat_down: np.ndarray
    repeat: np.ndarray
    n_up: np.ndarray
    n_down: np.ndarray
    A: float
    A_up: float
    A_down: float
    R: float
    R_up: float
    R_down: float
    E: float
    E_up: float
    E_down: float
    B: float
    M: float

    def scalars(self) -> dict[str, float]:
        """``{A, A_up, ..., M}`` as plain floats."""
        return {k: float(getattr(self, k)) for k in SCALAR_KEYS}

    def to_dict(self) -> dict:
        """Scalars plus the per-target table (JSON-ready)."""
        out = self.scalars()
        out["per_target"] = {
            "target": self.targets.tolist(), "mean_up": self.mean_up.tolist(),
            "mean_down": self.mean_down.tolist(), "std_up": self.std_up.tolist(),
            "std_down": self.std_down.tolist(), "B": self.reversal.tolist(),
            "R": self.repeat.tolist(), "n_up": self.n_up.tolist(), "n_down": self.n_down.tolist()}
        return out

    def plot(self, ax=None, *, scale: float = 1e6, unit: str = "µm"):
        """Deviation curves as in Wang et al. 2014, Fig 16: mean and +-2s per direction.

        Returns the matplotlib figure.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into (default: a new figure).
        scale : float
            Factor from metres to the plotted unit [``unit``/m].
        unit : str
            Label of the plotted unit.
        """
        import matplotlib.pyplot as plt

        if ax is None:
            fig, ax = plt.subplots(figsize=(6, 4))
        else:
            fig = ax.figure
        P = self.targets * 1e3
        for mean, std, style, label in ((self.mean_up, self.std_up, "-", "forward (+)"),
                                        (self.mean_down, self.std_down, "--", "backward (-)")):
            line, = ax.plot(P, mean * scale, style + "o", label=f"{label} mean")
            ax.plot(P, (mean + 2 * std) * scale, style, color=line.get_color(), lw=0.8, alpha=0.6,
                    label=f"{label} mean ± 2s")
            ax.plot(P, (mean - 2 * std) * scale, style, color=line.get_color(), lw=0.8, alpha=0.6)
        ax.set_xlabel("target position [mm]")
        ax.set_ylabel(f"deviation [{unit}]")
        ax.set_title(f"A = {self.A * scale:.2f} {unit}, R = {self.R * scale:.2f} {unit}, "
                     f"B = {self.B * scale:.2f} {unit}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
        return fig


def _direction_sign(d) -> int:
    if isinstance(d, str):
        s = d.strip()
        if s in ("+", "up", "forward", "1", "+1"):
            return 1
        if s in ("-", "down", "backward", "-1"):
            return -1
        raise StagectlInputError(f"direction '{d}' is not '+' or '-'")
    v = float(d)
    if v in (1.0, -1.0):
        return int(v)
    raise StagectlInputError(f"direction {d!r} is not +1 or -1")


def iso230_2(target, direction, run, measured, *, target_resolution: float = 1e-9) -> Iso230Result:
    """Evaluate ISO 230-2 accuracy and repeatability from a table of bidirectional runs.

    Parameters
    ----------
    target : array_like, shape (K,)
        Target position of each record [m].
    direction : array_like or str, shape (K,)
        ``'+'``/``'-'`` (or +1/-1): approach direction of each record (a label, no unit).
    run : array_like, shape (K,)
        Run number of each record (a run holds at most one record per target and
        direction; a label, no unit).
    measured : array_like, shape (K,)
        Measured position of each record [m].
    target_resolution : float
        Targets closer than this are the same target [m].

    Returns
    -------
    Iso230Result

    Raises
    ------
    StagectlInputError
        Mismatched lengths, NaN values, a repeated (target, direction, run), or a
        target with fewer than 2 runs in either direction.
    """
    target = np.asarray(target, dtype=float).ravel()
    measured = np.asarray(measured, dtype=float).ravel()
    dirs = np.array([_direction_sign(d) for d in direction], dtype=int)
    run = np.asarray(run).ravel()
    K = len(target)
    if not (len(measured) == len(dirs) == len(run) == K):
        raise StagectlInputError(f"ISO 230-2 table: columns differ in length "
                                 f"(target {K}, direction {len(dirs)}, run {len(run)}, "
                                 f"measured {len(measured)})")
    if K == 0:
        raise StagectlInputError("ISO 230-2 table is empty")
    if not (np.all(np.isfinite(target)) and np.all(np.isfinite(measured))):
        raise StagectlInputError("ISO 230-2 table holds NaN or inf positions")
    keys = np.round(target / target_resolution).astype(np.int64)
    seen = set()
    for k, d, r in zip(keys, dirs, run.tolist()):
        if (k, d, r) in seen:
            raise StagectlInputError(f"ISO 230-2 table: target {k * target_resolution:g} m, "
                                     f"direction {'+' if d > 0 else '-'}, run {r} appears twice")
        seen.add((k, d, r))
    ukeys = np.unique(keys)
    dev = measured - target
    m = len(ukeys)
    stats = {s: np.empty(m) for s in ("mu", "md", "su", "sd")}
    n_up, n_down = np.zeros(m, int), np.zeros(m, int)
    P = np.empty(m)
    for i, k in enumerate(ukeys):
        sel = keys == k
        P[i] = target[sel].mean()
        for d, nm, mk, sk in ((1, n_up, "mu", "su"), (-1, n_down, "md", "sd")):
            x = dev[sel & (dirs == d)]
            nm[i] = len(x)
            if len(x) < 2:
                raise StagectlInputError(
                    f"ISO 230-2 needs at least 2 runs per direction at every target; target "
                    f"{P[i]:g} m has {len(x)} in direction {'+' if d > 0 else '-'}")
            stats[mk][i] = x.mean()
            stats[sk][i] = x.std(ddof=1)
    mu, md, su, sd = stats["mu"], stats["md"], stats["su"], stats["sd"]
    Bi = mu - md
    Ru, Rd = 4 * su, 4 * sd
    Ri = np.maximum.reduce([2 * su + 2 * sd + np.abs(Bi), Ru, Rd])
    both_mean = np.concatenate([mu, md])
    xbar = (mu + md) / 2
    return Iso230Result(
        targets=P, mean_up=mu, mean_down=md, std_up=su, std_down=sd, reversal=Bi,
        repeat_up=Ru, repeat_down=Rd, repeat=Ri, n_up=n_up, n_down=n_down,
        A=float(max(np.max(mu + 2 * su), np.max(md + 2 * sd))
                - min(np.min(mu - 2 * su), np.min(md - 2 * sd))),
        A_up=float(np.max(mu + 2 * su) - np.min(mu - 2 * su)),
        A_down=float(np.max(md + 2 * sd) - np.min(md - 2 * sd)),
        R=float(np.max(Ri)), R_up=float(np.max(Ru)), R_down=float(np.max(Rd)),
        E=float(np.max(both_mean) - np.min(both_mean)),
        E_up=float(np.max(mu) - np.min(mu)), E_down=float(np.max(md) - np.min(md)),
        B=float(np.max(np.abs(Bi))), M=float(np.max(xbar) - np.min(xbar)))


def read_iso230_csv(path: str | Path) -> Iso230Result:
    """Evaluate ISO 230-2 from a CSV file of measured runs.

    The file has a header row ``target,direction,run,measured`` (any column order;
    target and measured in metres, direction ``+`` or ``-``, run a number).
    Errors name the file, row and column.

    Parameters
    ----------
    path : str or Path
        The CSV file.
    """
    path = Path(path)
    lines: list[int] = []
    rows = read_csv_rows(path, line_numbers=lines)
    header = [c.strip().lower() for c in rows[0]]
    need = ("target", "direction", "run", "measured")
    missing = [c for c in need if c not in header]
    if missing:
        raise DataFileError(path, f"header must name columns {','.join(need)}; missing "
                                  f"{', '.join(missing)} (header: {','.join(rows[0])})")
    col = {c: header.index(c) for c in need}
    cols = {c: [] for c in need}
    for lineno, r in zip(lines[1:], rows[1:]):
        for c in need:
            j = col[c]
            cell = r[j].strip() if j < len(r) else ""
            if c == "direction":
                if cell not in ("+", "-"):
                    raise DataFileError(path, f"direction '{cell}' is not '+' or '-'",
                                        row=lineno, column=c)
                cols[c].append(cell)
                continue
            try:
                v = float(cell)
            except ValueError:
                raise DataFileError(path, f"'{cell}' is not a number", row=lineno, column=c) from None
            if not math.isfinite(v):
                raise DataFileError(path, "missing or non-finite value", row=lineno, column=c)
            cols[c].append(v)
    if not cols["target"]:
        raise DataFileError(path, "no data rows after the header")
    try:
        return iso230_2(cols["target"], cols["direction"], cols["run"], cols["measured"])
    except StagectlInputError as exc:
        raise DataFileError(path, str(exc)) from None
