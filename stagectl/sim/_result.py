"""The result of a simulation: one object, signals by name."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

__all__ = ["SimulationResult"]


class SimulationResult:
    """Signals of a (batch of) sampled-data simulation(s), by name.

    Every signal is sampled at the controller ticks ``t``.  Arrays have shape
    ``(nb, nt)`` for a batch, ``(nt,)`` for a single run (``batch=False``).

    Attributes
    ----------
    t : ndarray
        Tick times [s].
    outputs : dict
        True plant outputs (SI units of the plant).
    measured : dict
        What the controller saw (noise, quantisation), keyed by output name.
    inputs : dict
        Controller outputs after saturation (the held plant inputs).
    signals : dict
        Extra signals a controller reports (references, inner-loop commands).
    states : dict
        Plant states (if recorded).

    ``result[name]`` looks ``name`` up in outputs, inputs, signals, states, and
    ``NAME_meas`` in measured.

    Parameters
    ----------
    t : ndarray, shape (nt,)
        Tick times [s].
    outputs, measured, inputs, signals, states : dict of str to ndarray
        The signals of each group (see Attributes) [SI units of the plant].
    batch : bool
        Whether the arrays hold a batch of runs, shape ``(nb, nt)``.
    """

    def __init__(self, t, outputs, measured, inputs, signals, states, *, batch: bool):
        self.t = t
        self.outputs = outputs
        self.measured = measured
        self.inputs = inputs
        self.signals = signals
        self.states = states
        self.batch = batch

    def __repr__(self) -> str:
        from .._repr import format_quantity, name_list

        nt = len(self.t)
        duration = float(self.t[-1] - self.t[0]) if nt > 1 else 0.0
        dt = float(self.t[1] - self.t[0]) if nt > 1 else float("nan")
        runs = (f"batch of {next(iter(self.outputs.values())).shape[0]} runs"
                if self.batch and self.outputs else "single run")
        lines = [f"SimulationResult({format_quantity(duration, 's')}, {nt} samples "
                 f"(dt {format_quantity(dt, 's')}), {runs}"]
        for group in ("outputs", "measured", "inputs", "signals", "states"):
            lines.append(f"  {group + ':':9s} {name_list(getattr(self, group))}")
        return "\n".join(lines) + ")"

    def _repr_html_(self) -> str:
        from .._repr import format_number, format_quantity, html_table

        groups = {"outputs": self.outputs, "measured": self.measured, "inputs": self.inputs,
                  "signals": self.signals}
        rows = []
        for group, d in groups.items():
            for name, v in d.items():
                v = np.asarray(v)
                rows.append((name if group != "measured" else f"{name}_meas", group,
                             format_number(np.min(v)), format_number(np.max(v)),
                             format_number(v[..., -1]) if v.ndim == 1 else "per run"))
        nt = len(self.t)
        duration = float(self.t[-1] - self.t[0]) if nt > 1 else 0.0
        runs = "batch" if self.batch else "single run"
        caption = (f"SimulationResult: {format_quantity(duration, 's')}, {nt} samples, {runs}, "
                   f"{len(self.states)} states (SI units)")
        return html_table(rows, header=("signal", "group", "min", "max", "final"),
                          caption=caption)

    def _all(self) -> dict[str, np.ndarray]:
        d = {}
        d.update(self.outputs)
        d.update({f"{k}_meas": v for k, v in self.measured.items()})
        d.update(self.inputs)
        d.update(self.signals)
        for k, v in self.states.items():
            d[k if k not in d else f"state_{k}"] = v
        return d

    @property
    def names(self) -> list[str]:
        """All signal names available through ``result[name]``."""
        return list(self._all())

    def __getitem__(self, name: str) -> np.ndarray:
        d = self._all()
        try:
            return d[name]
        except KeyError:
            raise KeyError(f"no signal '{name}' (have: {', '.join(d)})") from None

    def to_dict(self) -> dict[str, np.ndarray]:
        """``{"t": t, name: array, ...}``."""
        return {"t": self.t, **self._all()}

    def to_pandas(self):
        """A ``pandas.DataFrame`` indexed by time (single runs; needs pandas)."""
        if self.batch:
            raise ValueError("to_pandas() takes a single run; index the batch first with run(i)")
        try:
            import pandas as pd  # optional dependency
        except ImportError:
            raise ImportError("SimulationResult.to_pandas() needs pandas, which stagectl does "
                              "not install: pip install pandas (or use to_csv())") from None

        return pd.DataFrame(self._all(), index=pd.Index(self.t, name="t"))

    def run(self, i: int) -> "SimulationResult":
        """Run ``i`` of a batch as a single-run result.

        Parameters
        ----------
        i : int
            Index of the run in the batch.
        """
        if not self.batch:
            raise ValueError("not a batch result")
        pick = lambda d: {k: v[i] for k, v in d.items()}  # noqa: E731
        return SimulationResult(self.t, pick(self.outputs), pick(self.measured), pick(self.inputs),
                                pick(self.signals), pick(self.states), batch=False)

    def to_csv(self, path: str | Path) -> Path:
        """Write a single run as CSV (header row of names, SI units), atomically.

        Parameters
        ----------
        path : str or Path
            Output file.
        """
        from ..io import write_atomic

        if self.batch:
            raise ValueError("to_csv() takes a single run; index the batch first with run(i)")
        d = self.to_dict()
        names = list(d)
        data = np.column_stack([d[k] for k in names])
        lines = [",".join(names)] + [",".join(f"{v:.12g}" for v in row) for row in data]
        return write_atomic(path, "\n".join(lines) + "\n")

    def plot(self, names: Sequence[str] | None = None, *, scale: dict[str, float] | None = None,
             units: dict[str, str] | None = None, ax=None):
        """Plot signals against time [ms] with their units; returns the matplotlib figure.

        Parameters
        ----------
        names : sequence of str, optional
            Signals to plot, one panel each (default: the plant outputs).
        scale : dict, optional
            ``{name: factor}`` applied before plotting (the label then shows no unit
            unless ``units`` names one).
        units : dict, optional
            ``{name: SI unit}`` of signals whose unit the name does not tell
            (:func:`signal_unit` guesses ``m``, ``m/s``, ``A``, ``V``, ``N`` from the
            usual names). Lengths are shown in mm or µm, whichever reads better.
        ax : matplotlib Axes, optional
            Draw every signal into this one axes.
        """
        import matplotlib.pyplot as plt

        names = list(names) if names else list(self.outputs)
        scale = scale or {}
        units = units or {}
        if ax is None:
            fig, axes = plt.subplots(len(names), 1, sharex=True, figsize=(7, 1.8 * len(names) + 0.6),
                                     squeeze=False)
            axes = axes[:, 0]
        else:
            fig, axes = ax.figure, [ax] * len(names)
        for a, n in zip(axes, names):
            y = self[n]
            unit = units.get(n) or ("" if n in scale else signal_unit(n))
            if n in scale:
                factor, shown = scale[n], unit
            else:
                factor, shown = _display(unit, float(np.nanmax(np.abs(y))) if y.size else 0.0)
            a.plot(self.t * 1e3, (y * factor).T if self.batch else y * factor, lw=0.8)
            a.set_ylabel(f"{n} [{shown}]" if shown else n)
            a.grid(True, alpha=0.3)
        axes[-1].set_xlabel("time [ms]")
        return fig


_UNIT_PREFIXES = (("pos", "m"), ("x_", "m"), ("d_", "m"), ("vel", "m/s"), ("v_", "m/s"),
                  ("i_", "A"), ("u_", "V"), ("U", "V"), ("F_", "N"), ("f_", "N"))


def signal_unit(name: str) -> str:
    """The SI unit a stagectl signal name implies (``""`` when it does not tell).

    Parameters
    ----------
    name : str
        Signal name, e.g. ``"pos_table"``, ``"i_coil"``, ``"u_cmd"``.

    Returns
    -------
    str

    Examples
    --------
    >>> signal_unit("pos_table_meas"), signal_unit("vel_coil"), signal_unit("i_coil")
    ('m', 'm/s', 'A')
    """
    if name in ("x", "y", "x_meas", "y_meas", "x_ref"):
        return "m"
    for prefix, unit in _UNIT_PREFIXES:
        if name.startswith(prefix):
            return unit
    return ""


def _display(unit: str, peak: float) -> tuple[float, str]:
    """Factor and unit that show a signal of this SI unit and peak readably."""
    if unit == "m":
        return (1e3, "mm") if peak >= 1e-3 else (1e6, "µm")
    if unit == "m/s":
        return (1e3, "mm/s") if peak < 1.0 else (1.0, "m/s")
    return 1.0, unit

