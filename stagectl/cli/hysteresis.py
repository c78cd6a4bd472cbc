"""``stagectl hysteresis identify|validate|invert``: hysteresis models from measured records.

``identify`` reads a voltage and a displacement column of a delimited text file (comma,
tab or blank separated, detected or ``--delimiter``; header name or 0-based index,
optional ``--rows START:STOP``), identifies a Preisach or Prandtl–Ishlinskii model
(``--model-type``) and writes it as JSON.  ``validate`` runs a saved model over a record
and prints its errors in percent of the measured displacement range; the model starts at
negative saturation (its lower voltage limit) and rises to the first voltage of
``--warmup-rows`` (whose rows only drive the memory) or of ``--rows``.  ``validate
--inverse`` feeds the record's displacement as the desired output through the model's
inverse and scores the voltages through a second model (``--check-model``).  ``invert``
writes the voltages the model's inverse gives for a desired displacement file.
``--lag N`` pairs each voltage with the displacement N rows later (sensor delay).
Row numbers in messages are the file's line numbers.
"""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np

from ..errors import StagectlInputError
from ..io import (DELIMITERS, check_length_scale, parse_row_slice, read_csv_columns,
                  require_samples, write_atomic)
from ..nonlinear.hysteresis import (MODEL_TYPES, hysteresis_inverse, identify_hysteresis,
                                    load_hysteresis_model, model_type, save_hysteresis_model,
                                    start_transient)
from ..nonlinear.preisach import (HysteresisClipWarning, prediction_errors,
                                  straight_line_errors)
from ..nonlinear._records import _score
from ..units import to_si
from ._common import count_type, print_json, timed

__all__ = ["register", "identify", "validate", "invert"]


#: Fewest rows of a record (a hysteresis loop needs its reversals).
MIN_SAMPLES = 10
#: Largest displacement of a piezo actuator [m]: beyond it the unit is wrong.
MAX_STROKE = 1e-2

#: ``--lag``: samples the displacement lags the voltage (a whole number, at most 10 000).
_LAG = count_type(10000, "a lag longer than a record", minimum=0, what="lag")

def _io_args(p, *, voltage=True):
    p.add_argument("--data", required=True, metavar="FILE",
                   help="delimited text file of the record (comma, tab or blank separated)")
    if voltage:
        p.add_argument("--voltage-col", required=True, metavar="C",
                       help="voltage column: header name or 0-based index")
    p.add_argument("--displacement-col", required=voltage, default="0" if not voltage else None,
                   metavar="C", help="displacement column: header name or 0-based index")
    p.add_argument("--rows", metavar="START:STOP", help="slice of the data rows (0-based)")
    p.add_argument("--delimiter", default="auto", metavar="D",
                   help=f"auto (default), {', '.join(DELIMITERS)} or one character")
    if voltage:
        p.add_argument("--voltage-unit", default="V", help="unit of the voltage column (default V)")
    p.add_argument("--displacement-unit", default="um",
                   help="unit of the displacement column (default um)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def register(sub) -> None:
    p = sub.add_parser("hysteresis", help="identify / validate / invert hysteresis models",
                       description="Identify a Preisach or Prandtl-Ishlinskii hysteresis model "
                                   "from a measured voltage/displacement record, validate a "
                                   "saved one, or invert it for a desired displacement.")
    hs = p.add_subparsers(dest="hysteresis_command", metavar="ACTION")
    hs.required = True
    pi = hs.add_parser("identify", help="identify a model from a record and save it (JSON)")
    _io_args(pi)
    pi.add_argument("--out", required=True, metavar="MODEL", help="model file to write (JSON)")
    pi.add_argument("--model-type", choices=MODEL_TYPES, default="preisach",
                    help="preisach (default), pi (classical Prandtl-Ishlinskii) or gpi "
                         "(generalised PI with a monotone static term)")
    pi.add_argument("--cells", type=count_type(400, "the Preisach plane of N cells has "
                                                    "N(N+1)/2 weights"), default=20,
                    help="Preisach: Everett mesh cells per axis (default 20)")
    pi.add_argument("--method", choices=["auto", "mesh", "nnls"], default="auto",
                    help="Preisach: mesh (FORCs, thesis eq 7-7), nnls (density fit) or auto")
    pi.add_argument("--prior", choices=["pi", "smooth"], default="pi",
                    help="Preisach nnls: PI-equivalent prior with hold-out chosen weight "
                         "(default) or plain smoothing")
    pi.add_argument("--operators", type=count_type(1000, "one play operator per weight"),
                    default=10,
                    help="PI: thresholds including the linear term (default 10)")
    pi.add_argument("--input-range", metavar="VMIN:VMAX",
                    help="model voltage range (in --voltage-unit); default: the rows' range")
    pi.add_argument("--lag", type=_LAG, default=0, metavar="N",
                    help="displacement lags the voltage by N rows (sensor delay)")
    pi.add_argument("--time-col", metavar="C", help="time column, checked to increase")
    pi.set_defaults(func=identify)
    pv = hs.add_parser("validate", help="errors of a saved model on a record")
    _io_args(pv)
    pv.add_argument("--model", required=True, metavar="MODEL", help="model file (JSON)")
    pv.add_argument("--warmup-rows", metavar="START:STOP",
                    help="rows whose voltages drive the memory before --rows (not scored)")
    pv.add_argument("--lag", type=_LAG, default=0, metavar="N",
                    help="displacement lags the voltage by N rows (sensor delay)")
    pv.add_argument("--clip", action="store_true",
                    help="clip voltages outside the model's range (reported) instead of failing")
    pv.add_argument("--inverse", action="store_true",
                    help="score the model's inverse: the record's displacement is the desired "
                         "output, the voltages go through --check-model")
    pv.add_argument("--check-model", metavar="MODEL",
                    help="with --inverse: a second, independently identified model (JSON)")
    pv.set_defaults(func=validate)
    pn = hs.add_parser("invert", help="voltages for a desired displacement (CSV out)")
    _io_args(pn, voltage=False)
    pn.add_argument("--model", required=True, metavar="MODEL", help="model file (JSON)")
    pn.add_argument("--out", required=True, metavar="CSV", help="voltage file to write")
    pn.add_argument("--voltage-limits", metavar="VMIN:VMAX",
                    help="drive limits [V] (default: the model's range)")
    pn.add_argument("--time-col", metavar="C", help="time column copied to the output")
    pn.set_defaults(func=invert)


# ----------------------------------------------------------------------------- reading

def _range(text, flag, factor=1.0):
    parts = text.split(":")
    try:
        lo, hi = (float(v) * factor for v in parts)
    except ValueError:
        raise StagectlInputError(f"{flag} '{text}' is not VMIN:VMAX with two numbers") from None
    if len(parts) != 2 or not hi > lo:
        raise StagectlInputError(f"{flag} '{text}' must be VMIN:VMAX with VMIN < VMAX")
    return lo, hi


def _unit(text, si, flag):
    f, unit = to_si(1.0, text)
    if unit != si:
        raise StagectlInputError(f"{flag} '{text}' is not a {'voltage' if si == 'V' else 'length'}")
    return f


def _read(args, cols, rows_text, flag="--rows"):
    """Columns of the selected rows and the file line number of each."""
    lines: list[int] = []
    data = read_csv_columns(args.data, cols, rows=parse_row_slice(rows_text),
                            delimiter=args.delimiter, line_numbers=lines)
    return data, np.array(lines)


def _record(args):
    """Voltage [V], displacement [m], extra columns, file lines (after --lag)."""
    extra = [args.time_col] if getattr(args, "time_col", None) else []
    (u, y, *rest), lines = _read(args, [args.voltage_col, args.displacement_col, *extra],
                                 args.rows)
    u = u * _unit(args.voltage_unit, "V", "--voltage-unit")
    y = y * _unit(args.displacement_unit, "m", "--displacement-unit")
    lag = int(getattr(args, "lag", 0) or 0)
    if lag:
        if lag >= u.size - 1:
            raise StagectlInputError(f"--lag {lag} leaves no samples of the {u.size} rows")
        u, y, lines = u[:-lag], y[lag:], lines[:-lag]
        rest = [r[:-lag] for r in rest]
    require_samples(args.data, u.size, MIN_SAMPLES, what="rows" + (" after --lag" if lag else ""))
    check_length_scale(args.data, str(args.displacement_col), y, limit=MAX_STROKE,
                       unit=f"m (read as {args.displacement_unit})")
    return u, y, rest, lines


def _check_time(args, t, lines):
    dt = np.diff(t)
    bad = ~(dt > 0)
    if bad.any():
        k = int(np.flatnonzero(bad)[0]) + 1
        raise StagectlInputError(f"{args.data}, row {lines[k]}: time column '{args.time_col}' "
                                 "is not strictly increasing")


def _check_range(args, model, u, lines, what="voltage"):
    tol = 1e-9 * (model.u_max - model.u_min)
    bad = (u < model.u_min - tol) | (u > model.u_max + tol)
    n = int(bad.sum())
    if n and not getattr(args, "clip", False):
        k = int(np.flatnonzero(bad)[0])
        raise StagectlInputError(
            f"{args.data}, row {lines[k]}: {what} {u[k]:.6g} V is outside the model's range "
            f"[{model.u_min:.6g}, {model.u_max:.6g}] V ({n} rows outside); use --clip to clip "
            "them, or identify the model with --input-range VMIN:VMAX")
    return n


def _cli_words(exc: StagectlInputError) -> StagectlInputError:
    """The library's advice in the command line's words."""
    msg = str(exc).replace("use method='nnls'", "use --method nnls")
    msg = msg.replace("pass clip=True to clip explicitly", "use --clip")
    return StagectlInputError(msg)


def _warn(text):
    print(f"stagectl hysteresis: warning: {text}", file=sys.stderr)


# ----------------------------------------------------------------------------- commands

def identify(args: argparse.Namespace) -> int:
    u, y, extra, lines = _record(args)
    t = extra[0] if extra else None
    if t is not None:
        _check_time(args, t, lines)
    u_range = None
    if args.input_range:
        u_range = _range(args.input_range, "--input-range",
                         _unit(args.voltage_unit, "V", "--voltage-unit"))
        tol = 1e-9 * (u_range[1] - u_range[0])
        bad = (u < u_range[0] - tol) | (u > u_range[1] + tol)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise StagectlInputError(f"{args.data}, row {lines[k]}: voltage {u[k]:.6g} V is "
                                     f"outside --input-range {args.input_range}")
    try:
        with timed(f"identifying a {args.model_type} model from {u.size} rows"):
            ident = identify_hysteresis(args.model_type, u, y, t, u_range=u_range,
                                        n_cells=args.cells, method=args.method, prior=args.prior,
                                        n_operators=args.operators)
    except StagectlInputError as exc:
        raise _cli_words(exc) from None
    model = ident.model_
    m = model.copy()
    m.reset(u0=float(u[0]))
    err = m.run(u) - y
    fit = prediction_errors(model, u, y)
    tr = start_transient(err, y)
    hold = ident.holdout_
    info = {"data": str(args.data), "rows": args.rows or ":", "voltage_col": args.voltage_col,
            "displacement_col": args.displacement_col, "model_type": args.model_type,
            "method": ident.method_, "lag_rows": args.lag,
            "residual_rms_m": ident.residual_rms_,
            "holdout_rms_error_pct_of_range": hold["rms_error_pct_of_range"] if hold else None}
    if args.model_type == "preisach":
        info["n_forcs"] = ident.n_forcs_
        info["prior_weight"] = ident.prior_weight_
    save_hysteresis_model(model, args.out, info)
    out = {"model": str(args.out), "model_type": args.model_type, "method": ident.method_,
           "u_range_V": [model.u_min, model.u_max], "n_samples": int(u.size),
           "rms_error_pct_of_range": fit["rms_error_pct_of_range"],
           "max_error_pct_of_range": fit["max_error_pct_of_range"],
           "holdout": hold,
           "straight_line_rms_error_pct_of_range":
               straight_line_errors(u, y)["rms_error_pct_of_range"],
           "start_transient": None}
    if args.model_type == "preisach":
        out.update(n_cells=model.n_cells, n_forcs=ident.n_forcs_,
                   prior_weight=ident.prior_weight_)
    else:
        out.update(n_operators=model.n_operators + 1)
    if tr is not None:
        a, b = int(lines[0]), int(lines[min(tr["stop"], lines.size - 1)])
        out["start_transient"] = dict(tr, file_rows=[a, b])
        _warn(f"{args.data}, rows {a}-{b}: the fit's error there reaches "
              f"{tr['max_error_pct_of_range']:.1f} % of range against "
              f"{tr['later_max_error_pct_of_range']:.1f} % after it: a start-up transient? "
              "Leave it out with --rows.")
    if args.json:
        print_json(out)
    else:
        print(f"identified {model!r} by {ident.method_} from {u.size} samples -> {args.out}")
        print(f"fit RMS error {out['rms_error_pct_of_range']:.3f} % of range "
              f"(straight line {out['straight_line_rms_error_pct_of_range']:.3f} %)")
        if hold:
            print(f"own hold-out (last {100 - 100 * hold['rows'][0] // max(u.size, 1)} % of the "
                  f"rows, fitted on the rest): RMS {hold['rms_error_pct_of_range']:.3f} %, "
                  f"max {hold['max_error_pct_of_range']:.3f} % of range")
    return 0


def _warmup(args, model):
    if not args.warmup_rows:
        return None
    (w,), wl = _read(args, [args.voltage_col], args.warmup_rows, "--warmup-rows")
    w = w * _unit(args.voltage_unit, "V", "--voltage-unit")
    _check_range(args, model, w, wl)
    return w


def validate(args: argparse.Namespace) -> int:
    model = load_hysteresis_model(args.model)
    u, y, _, lines = _record(args)
    warm = _warmup(args, model)
    clipped = _check_range(args, model, u, lines)
    out = {"model": str(args.model), "model_type": model_type(model), "lag_rows": args.lag,
           "warmup_rows": args.warmup_rows, "clipped_samples": clipped}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HysteresisClipWarning)
        e = prediction_errors(model, u, y, clip=args.clip, warmup=warm)
        if args.inverse:
            if not args.check_model:
                raise StagectlInputError("--inverse needs --check-model MODEL: a second model, "
                                         "identified independently (e.g. of the other "
                                         "--model-type or on other rows)")
            check = load_hysteresis_model(args.check_model)
            inv = hysteresis_inverse(model, u_limits=(max(model.u_min, check.u_min),
                                                      min(model.u_max, check.u_max)))
            start = float(np.clip((warm if warm is not None else u)[0], *inv.u_limits))
            inv.reset(start)
            c = check.copy()
            c.reset(start)
            if warm is not None:
                wc = np.clip(warm, *inv.u_limits)
                inv.model.run(wc)
                c.run(wc)
            v_ff, cl = inv.run(y, return_clipped=True)
            y_hat = c.run(v_ff)
            ei = _score(y_hat, y)
            out["inverse"] = dict(ei, check_model=str(args.check_model),
                                  check_model_type=model_type(check),
                                  clipped_samples=int(cl.sum()))
    out.update(n_samples=e["n"], rms_error_pct_of_range=e["rms_error_pct_of_range"],
               max_error_pct_of_range=e["max_error_pct_of_range"],
               rms_error_um=e["rms_error"] * 1e6, max_error_um=e["max_error"] * 1e6,
               range_um=e["range"] * 1e6)
    if args.json:
        print_json(out)
    else:
        print(f"{args.model} on {e['n']} samples: RMS {out['rms_error_pct_of_range']:.3f} %, "
              f"max {out['max_error_pct_of_range']:.3f} % of the {out['range_um']:.3f} um range")
        if clipped:
            print(f"{clipped} voltage samples outside the model range were clipped")
        if args.inverse:
            ei = out["inverse"]
            print(f"inverse through {args.check_model}: RMS {ei['rms_error_pct_of_range']:.3f} %"
                  f", max {ei['max_error_pct_of_range']:.3f} % of range "
                  f"({ei['clipped_samples']} samples clipped to the voltage limits)")
    return 0


def invert(args: argparse.Namespace) -> int:
    model = load_hysteresis_model(args.model)
    cols = [args.displacement_col] + ([args.time_col] if args.time_col else [])
    data, lines = _read(args, cols, args.rows)
    fx = _unit(args.displacement_unit, "m", "--displacement-unit")
    yd = data[0] * fx
    check_length_scale(args.data, str(args.displacement_col), yd, limit=MAX_STROKE,
                       unit=f"m (read as {args.displacement_unit})")
    limits = None
    if args.voltage_limits:
        limits = _range(args.voltage_limits, "--voltage-limits")
    inv = hysteresis_inverse(model, u_limits=limits)
    v, clipped = inv.run(yd, return_clipped=True)
    head = (["time"] if args.time_col else []) + [f"displacement_{args.displacement_unit}",
                                                   "voltage_V"]
    cols_out = ([data[1]] if args.time_col else []) + [data[0], v]
    body = "\n".join(",".join(f"{c[k]:.9g}" for c in cols_out) for k in range(v.size))
    write_atomic(args.out, ",".join(head) + "\n" + body + "\n")
    n_cl = int(clipped.sum())
    out = {"model": str(args.model), "model_type": model_type(model), "out": str(args.out),
           "n_samples": int(v.size), "voltage_limits_V": list(inv.u_limits),
           "clipped_samples": n_cl,
           "first_clipped_row": int(lines[np.flatnonzero(clipped)[0]]) if n_cl else None,
           "voltage_range_V": [float(v.min()), float(v.max())]}
    if args.json:
        print_json(out)
    else:
        print(f"{v.size} voltages ({out['voltage_range_V'][0]:.4g} to "
              f"{out['voltage_range_V'][1]:.4g} V) -> {args.out}")
        if n_cl:
            print(f"{n_cl} desired samples were out of reach and clipped to the voltage limits "
                  f"[{inv.u_limits[0]:.4g}, {inv.u_limits[1]:.4g}] V (first at file row "
                  f"{out['first_clipped_row']})")
    return 0
