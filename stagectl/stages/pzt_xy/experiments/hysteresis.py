"""PZT hysteresis: Preisach identification on measured and on simulated data
(Huang 2011, section 8.3, Figs 8.4 and 8.7-8.11).

Two parts, every figure measured in the run:

1. **Measured piezo loops** (``data/hysteresis_v_150_1hz.csv``: +-150 V, 1 Hz, 5 kHz
   sampling; SmartHysteresis data of "Discovery of sparse hysteresis models for
   piezoelectric materials", Appl. Phys. Lett. 2023, doi:10.1063/5.0146134).  The file
   holds major loops only (no FORCs), so the model is the NNLS density fit: identified on
   cycles 1-3 (from the first -150 V minimum), it predicts cycles 4-6; the straight line
   fitted on the same cycles is the baseline.  The file is looked up at
   ``$STAGECTL_HYSTERESIS_DATA``, else the bundled copy (:mod:`stagectl.datasets`);
   without it this part is skipped (and says so).
2. **The thesis's identification experiment on the simulated stage**: the 10-loop
   decaying sinusoid of Fig 8.7 (0-75 V) drives the simulated PZT stage (true
   rate-dependent PI stack hysteresis with creep, amplifier, flexure dynamics,
   laser-sensor noise; models/pzt_stage.toml);
   the FORCs of the measured platform displacement give the 10-cell data mesh of Fig 8.9;
   the model then predicts the response to the open-loop test of Fig 8.3/8.4 (0.05 Hz,
   0-71.7 V) with an inner minor loop, the comparison of Figs 8.10/8.11.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ....datasets import HYSTERESIS_DATA, data_path
from ..feedforward import VoltagePlayback
from ....io import read_csv_columns, save_figure
from ....nonlinear.prandtl_ishlinskii import PrandtlIshlinskiiIdentifier
from ....nonlinear.preisach import (PreisachIdentifier, decaying_sine_voltage, prediction_errors,
                                  straight_line_errors)
from ..params import PztStageParams, load_pzt
from ..plants import (PztDrivenController, fit_smooth_density, pzt_actuator,  # noqa: F401
                      pzt_flexure_plant, pzt_xy_plant)
from ....report import ExperimentContext, ExperimentResult, Row
from ....sim import simulate

__all__ = ["TITLE", "run", "measured_data_path", "load_measured_loops",
           "identify_on_simulated_stage", "simulate_voltage_record"]

TITLE = "PZT hysteresis: Preisach identification, measured and simulated (Huang 2011 sec. 8.3)"

DATA_NAME = HYSTERESIS_DATA
#: Columns of the data file (0-based): time [s], displacement [um], voltage [V].
TIME_COL, DISP_COL, VOLT_COL = 1, 2, 3


def measured_data_path() -> Path | None:
    """The measured hysteresis file: ``$STAGECTL_HYSTERESIS_DATA`` when set, else the
    bundled copy (:func:`stagectl.datasets.data_path`); None when it is not available."""
    env = os.environ.get("STAGECTL_HYSTERESIS_DATA")
    if env:
        return Path(env) if Path(env).is_file() else None
    return data_path(DATA_NAME)


def load_measured_loops(path: Path):
    """Voltage [V], displacement [m] and the indices of the -150 V minima of the file."""
    v, x = read_csv_columns(path, [VOLT_COL, DISP_COL])
    x = x * 1e-6
    active = np.flatnonzero(np.abs(v) > 1.0)
    start = int(active[0]) if active.size else 0
    mins = [i for i in range(start + 1, v.size - 1)
            if v[i] <= v[i - 1] and v[i] < v[i + 1] and v[i] <= v.min() + 1e-6]
    return v, x, np.array(mins, dtype=int)


def simulate_voltage_record(p: PztStageParams, voltages, dt: float, rng, *, noise: bool = True):
    """Play a voltage sequence into the simulated X axis; return the result."""
    plant = pzt_xy_plant(pzt_params=p, axes=("x",), noise=noise, dt=dt)
    ctrl = VoltagePlayback(voltages, dt=dt, drive=["u_x"], measure=["x"])
    return simulate(plant, ctrl, dt * (len(voltages) - 1), rng=rng, record_states=False)


def identify_on_simulated_stage(p: PztStageParams, rng):
    """The thesis's identification (Fig 8.7 input, Fig 8.9 mesh) on the simulated stage.

    Returns ``(identifier, voltages, measured_x, result)``.
    """
    ip = p.identification
    hp = p.hysteresis
    dt = 1.0 / ip.sample_rate
    _, u = decaying_sine_voltage(hp.voltage_min, hp.voltage_max, n_loops=ip.loops,
                                 loop_period=ip.loop_period, dt=dt)
    res = simulate_voltage_record(p, u, dt, rng)
    ident = PreisachIdentifier(ip.mesh_cells, method="mesh",
                               u_range=(hp.voltage_min, hp.voltage_max))
    ident.fit(res["u_x"], res["x_meas"], res.t)
    return ident, res["u_x"], res["x_meas"], res


def _validation_voltage(p: PztStageParams, dt: float):
    """Fig 8.3-like test: 0.05 Hz sinusoid 0-71.7 V, then an inner 20-50 V minor loop."""
    vmax = p.control.voltage_limit
    t1 = np.arange(0, 20.0, dt)
    major = 0.5 * vmax * (1 - np.cos(2 * np.pi * 0.05 * t1))
    t2 = np.arange(0, 10.0, dt)
    minor_up = np.interp(t2, [0, 2.5, 5, 7.5, 10], [0, 50, 20, 50, 20])
    return np.concatenate([major, minor_up])


def _part_measured(ctx, rows, values, plots):
    path = measured_data_path()
    if path is None:
        rows.append(Row("measured-data identification", None, "skipped", "",
                        note=f"{DATA_NAME} not found (set STAGECTL_HYSTERESIS_DATA)"))
        values["measured_data"] = None
        return
    ctx.progress(f"pzt hysteresis: identification on {path.name}")
    v, x, mins = load_measured_loops(path)
    if mins.size < 5:
        rows.append(Row("measured-data identification", None, "skipped", "",
                        note="fewer than 5 full cycles in the file"))
        return
    a = int(mins[0])
    split = int(mins[3])
    u, y = v[a:], x[a:]
    train = np.arange(u.size) < split - a
    ident = PreisachIdentifier(20, method="nnls", max_rows=5000).fit(u[train], y[train])
    e = prediction_errors(ident.model_, u, y, mask=~train)
    e_tr = prediction_errors(ident.model_, u, y, mask=train)
    line = straight_line_errors(u, y, train_mask=train, test_mask=~train)
    pi_ident = PrandtlIshlinskiiIdentifier(10).fit(u[train], y[train])
    e_pi = prediction_errors(pi_ident.model_, u, y, mask=~train)
    smooth = fit_smooth_density(u, y, u_range=(float(v.min()), float(v.max())), stride=10)
    n_cycles = int(mins.size - 1)
    split_txt = (f"identified on rows {a}:{split} (cycles 1-3), predicted rows {split}:{v.size} "
                 f"(cycles 4-{n_cycles} and the partial last one)")
    rows += [
        Row("measured: held-out RMS error, Preisach (NNLS, 20 cells)", None,
            e["rms_error_pct_of_range"], "% of range", "<= 1.5",
            e["rms_error_pct_of_range"] <= 1.5, split_txt),
        Row("measured: held-out max error, Preisach", None, e["max_error_pct_of_range"],
            "% of range", "", None, "includes the 0.05 um sensor noise of the file"),
        Row("measured: held-out RMS error, Prandtl-Ishlinskii (10 thresholds)", None,
            e_pi["rms_error_pct_of_range"], "% of range", "", None,
            f"peer model, same split; Preisach / PI = "
            f"{e['rms_error_pct_of_range'] / e_pi['rms_error_pct_of_range']:.3f}"),
        Row("measured: held-out RMS error, straight line", 4.9, line["rms_error_pct_of_range"],
            "% of range", "", None, "baseline (an earlier measurement gave about 4.9 %)"),
        Row("measured: training RMS error, Preisach", None, e_tr["rms_error_pct_of_range"],
            "% of range"),
        Row("measured: smooth-density fit RMS error (the simulated PZT's shape)", None,
            smooth["rms_error_pct_of_range"], "% of range", "", None,
            "models/pzt_stage.toml hysteresis.* come from this fit"),
    ]
    values["measured_data"] = {
        "file": str(path), "train_rows": [a, split], "test_rows": [split, int(v.size)],
        "preisach_test": e, "preisach_train": e_tr, "straight_line_test": line,
        "prandtl_ishlinskii_test": e_pi,
        "smooth_fit": smooth, "range_um": e["range"] * 1e6}
    out = ctx.plot_path("pzt_measured_holdout.png")
    if out is not None:
        import matplotlib.pyplot as plt

        m = ident.model_.copy()
        m.reset(u0=float(u[0]))
        pred = m.run(u)
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
        te = ~train
        ax[0].plot(u[te], y[te] * 1e6, lw=0.4, label="measured (held out)")
        ax[0].plot(u[te], pred[te] * 1e6, lw=0.8, label="Preisach prediction")
        ax[0].set(xlabel="voltage (V)", ylabel="displacement (µm)",
                  title="Held-out cycles of the measured loops")
        ax[0].legend()
        tt = np.arange(u.size) / 5000.0
        ax[1].plot(tt[te], (pred[te] - y[te]) * 1e6, lw=0.4, label="Preisach")
        cf = np.polyfit(u[train], y[train], 1)
        ax[1].plot(tt[te], (np.polyval(cf, u[te]) - y[te]) * 1e6, lw=0.4, label="straight line")
        ax[1].set(xlabel="time from first minimum (s)", ylabel="error (µm)")
        ax[1].legend()
        plots.append(save_figure(fig, out))


def _part_simulated(ctx, rows, values, plots, p):
    ctx.progress("pzt hysteresis: thesis identification on the simulated stage")
    rng = np.random.default_rng(ctx.seed)
    ident, u_id, x_id, _ = identify_on_simulated_stage(p, rng)
    model = ident.model_
    dt = 1.0 / p.identification.sample_rate      # the validation record, sampled alike
    v_val = _validation_voltage(p, dt)
    if ctx.quick:
        v_val = v_val[: int(20.0 / dt)]
    res = simulate_voltage_record(p, v_val, dt, np.random.default_rng(ctx.seed + 1))
    x_meas = res["x_meas"]
    e = prediction_errors(model, res["u_x"], x_meas)
    n_major = int(20.0 / dt)
    xm = res["x"][:n_major]
    half = n_major // 2
    up, down = xm[:half], xm[half:][::-1]
    width = float(np.max(np.abs(down - up)) / np.ptp(xm) * 100)
    rng_um = float(np.ptp(xm) * 1e6)
    rows += [
        Row("simulated: FORCs found in the 10-loop record", 10, ident.n_forcs_, "", "== 10",
            ident.n_forcs_ == 10, "thesis Fig 8.8: 10 loops"),
        Row("simulated: open-loop range at 71.7 V (X)", 19.2, rng_um, "um", "", None,
            "20 um PAS020 x stage gain 0.904 (stage model); thesis measured 19.2 um"),
        Row("simulated: max hysteresis width", 15.0, width, "% of range", "", None,
            "thesis Fig 8.4: about 15 %; the true stack model fitted to the measured file"),
        Row("simulated: model vs 'measured' loops, RMS", None, e["rms_error_pct_of_range"],
            "% of range", "", None, "Figs 8.10/8.11 (thesis: qualitative 'high similarity')"),
        Row("simulated: model vs 'measured' loops, max", None, e["max_error_pct_of_range"],
            "% of range", "", None, "includes 0.06 um sensor noise"),
    ]
    values["simulated"] = {"n_forcs": ident.n_forcs_, "range_um": rng_um,
                           "hysteresis_width_pct": width, "validation": e,
                           "identification_residual_rms_um": ident.residual_rms_ * 1e6,
                           "mesh_cells": model.n_cells}
    out = ctx.plot_path("pzt_identification.png")
    if out is not None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(14, 4.2))
        ax1 = fig.add_subplot(1, 3, 1)
        ax1.plot(u_id, x_id * 1e6, lw=0.4)
        ax1.set(xlabel="voltage (V)", ylabel="displacement (µm)",
                title="Fig 8.8: 10 loops, simulated stage (sensor noise included)")
        ax2 = fig.add_subplot(1, 3, 2, projection="3d")
        lv = model.levels
        A, B = np.meshgrid(lv, lv, indexing="ij")
        Y = np.where(A >= B, model.everett, np.nan) * 1e6
        ax2.plot_wireframe(B, A, Y, lw=0.6)
        ax2.set(xlabel="β (V)", ylabel="α (V)", zlabel="Y (µm)", title="Fig 8.9: data mesh")
        ax3 = fig.add_subplot(1, 3, 3)
        m = model.copy()
        m.reset()
        ax3.plot(res["u_x"], x_meas * 1e6, lw=0.4, label="'measured'")
        ax3.plot(res["u_x"], m.run(res["u_x"]) * 1e6, lw=0.9, label="Preisach model")
        ax3.set(xlabel="voltage (V)", ylabel="displacement (µm)", title="Fig 8.10: comparison")
        ax3.legend()
        fig.subplots_adjust(wspace=0.4)
        plots.append(save_figure(fig, out))


def run(ctx: ExperimentContext) -> ExperimentResult:
    p, _ = load_pzt()
    rows: list[Row] = []
    values: dict = {}
    plots: list = []
    _part_measured(ctx, rows, values, plots)
    _part_simulated(ctx, rows, values, plots, p)
    return ExperimentResult("pzt_hysteresis", TITLE, rows, values, plots,
                            notes="Measured data: SmartHysteresis hysteresis_v_150_1hz.csv "
                                  "(doi:10.1063/5.0146134). The simulated stage's true "
                                  "hysteresis is a rate-dependent PI stack model with creep "
                                  "fitted to that file, not of the identified Preisach class.")
