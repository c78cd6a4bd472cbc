"""Mutation check of the stagectl core: do the tests notice a one-line change?

Each mutation below replaces one exact piece of one line of a core module (the
simulator kernel, friction and quantisation, the PID and cascade laws, trajectories,
the step/tracking/ISO 230-2 metrics, the Preisach model, identification and inverse,
the hinge formulas, the compliance-matrix method, kinematics and workspace, the Kalman
filters).  For every mutation a scratch copy of the project is made, the mutation
applied there, and pytest run on the test files mapped to it plus the mutated
module's own doctests, with a fresh numba cache (``STAGECTL_TEST_FRESH_CACHE=1``: the
root ``conftest.py`` gives the run a new ``NUMBA_CACHE_DIR``).  A
mutation is *caught* when that run fails (or times out); a *missed* mutation is a gap
in the tests, unless it cannot change behaviour (an equivalent mutation).

Usage::

    python tools/mutation_check.py                 # table, all mutations, 1 job
    python tools/mutation_check.py --json          # one JSON object
    python tools/mutation_check.py --only P1,I1    # some mutations
    python tools/mutation_check.py --full          # the whole suite for each mutation
    python tools/mutation_check.py --mutations extra.json   # another list, same fields
    python tools/mutation_check.py --list          # print the list and stop

``--mutations`` reads a JSON list of objects with the keys of :class:`Mutation`
(``id``, ``path``, ``old``, ``new``, ``why``; ``tests`` optional, the module's mapped
tests by default).

Why a home-made tool and not mutmut or cosmic-ray: both generate operator mutations
over whole files and drive the test runner themselves.  Here most of the core is
numba-compiled: mutmut 3 wraps every function in a Python trampoline that selects the
active mutant at run time, which an ``@njit`` kernel cannot compile in nopython mode;
cosmic-ray edits the files in place, where a warm numba cache can keep running the
unmutated copy of a kernel that compiles in the mutated function (a mutant "survives"
without ever having run).  A useful check here needs (a) a fresh numba cache for every
mutant, (b) a curated list of meaningful one-line mutations (anti-windup clauses, signs
of friction and coordinate transforms, formula constants) rather than thousands of
operator swaps, each costing tens of seconds of compilation on a shared 2-core machine,
and (c) a mapping from each mutation to the tests that should catch it, so that a run
costs about 20 minutes, not hours.  A plain copy-edit-run loop does all three with the
standard library.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COPY = ("stagectl", "tests", "tools", "benchmarks", "examples", "models", "data", "conftest.py",
        "pyproject.toml", "README.md")
TIMEOUT_S = 300


@dataclass
class Mutation:
    """One one-line mutation.

    Attributes
    ----------
    id : str
        Short name.
    path : str
        Module, relative to the project root.
    old, new : str
        Exact text replaced (it must occur exactly once in the file) and its replacement.
    why : str
        What the mutation breaks.
    tests : list of str
        Test files (or node ids) run against it; empty: those mapped to the module.
    """

    id: str
    path: str
    old: str
    new: str
    why: str
    tests: list = field(default_factory=list)


# Test files mapped to each core module (a mutation there runs these and the module's
# doctests).  Files that do not exist (yet) are skipped.
MODULE_TESTS = {
    "stagectl/sim/_kernel.py": ["tests/test_sim.py"],
    "stagectl/nonlinear/friction.py": ["tests/test_sim.py", "tests/test_friction_law.py"],
    "stagectl/nonlinear/elements.py": ["tests/test_plant_elements.py", "tests/test_pzt_plant.py"],
    "stagectl/control/pid.py": ["tests/test_pid.py", "tests/test_pid_antiwindup.py"],
    # the kernel also holds the Y link-force loop, the state feedback and the coil
    # position they read (the trapezoid of the coil velocity): their tests
    "stagectl/stages/vcm_xy/_kernel.py": ["tests/test_cascade.py", "tests/test_y_link_loop.py",
                                          "tests/test_y_state_feedback.py"],
    "stagectl/trajectories.py": ["tests/test_trajectories.py"],
    "stagectl/metrics/step.py": ["tests/test_metrics_step.py"],
    "stagectl/metrics/tracking.py": ["tests/test_metrics_tracking.py"],
    "stagectl/metrics/iso230.py": ["tests/test_iso230.py"],
    # _model.py holds the memory update and Everett interpolation the inverse and the
    # identification compile in
    "stagectl/nonlinear/preisach/_model.py": ["tests/test_preisach_model.py",
                                              "tests/test_preisach_inverse.py",
                                              "tests/test_preisach_identify.py"],
    "stagectl/nonlinear/preisach/_identify.py": ["tests/test_preisach_identify.py"],
    "stagectl/nonlinear/preisach/_inverse.py": ["tests/test_preisach_inverse.py"],
    "stagectl/mechanics/hinges.py": ["tests/test_hinges.py", "tests/test_compliance.py"],
    "stagectl/mechanics/compliance.py": ["tests/test_compliance.py"],
    "stagectl/stages/flexure_xy/mechanisms.py": ["tests/test_compliance.py", "tests/test_flexure_stage.py"],
    "stagectl/kinematics/constant_jacobian.py": ["tests/test_kinematics.py",
                                                 "tests/test_workspace.py"],
    "stagectl/kinematics/workspace.py": ["tests/test_workspace.py", "tests/test_kinematics.py"],
    "stagectl/estimation/kalman.py": ["tests/test_estimation.py"],
    "stagectl/stages/pzt_xy/feedforward.py": ["tests/test_pzt_control.py"],
}

_K = "stagectl/sim/_kernel.py"
_F = "stagectl/nonlinear/friction.py"
_E = "stagectl/nonlinear/elements.py"
_P = "stagectl/control/pid.py"
_C = "stagectl/stages/vcm_xy/_kernel.py"
_T = "stagectl/trajectories.py"
_S = "stagectl/metrics/step.py"
_TR = "stagectl/metrics/tracking.py"
_I = "stagectl/metrics/iso230.py"
_PM = "stagectl/nonlinear/preisach/_model.py"
_PID = "stagectl/nonlinear/preisach/_identify.py"
_PI = "stagectl/nonlinear/preisach/_inverse.py"
_H = "stagectl/mechanics/hinges.py"
_CM = "stagectl/mechanics/compliance.py"
_ME = "stagectl/stages/flexure_xy/mechanisms.py"
_J = "stagectl/kinematics/constant_jacobian.py"
_W = "stagectl/kinematics/workspace.py"
_KF = "stagectl/estimation/kalman.py"
_FF = "stagectl/stages/pzt_xy/feedforward.py"

MUTATIONS = [
    # --- simulator kernel: friction time-stepping, quantisation, saturation
    Mutation("K1", _K, "if (vw + wjj * fs) * v0 > 0.0 or wjj <= 0.0:",
             "if (vw + wjj * fs) * v0 < 0.0 or wjj <= 0.0:", "stick/slip test sign"),
    Mutation("K2", _F, "return 0.0, p[1]", "return 0.0, p[0]",
             "static (break-away) friction read as the Coulomb level"),
    Mutation("K3", _K, "return -math.copysign(fmax, vw)", "return math.copysign(fmax, vw)",
             "break-away friction pushes instead of opposing"),
    Mutation("K4", _K, "ym[j] = np.rint(v / q) * q if q > 0.0 else v",
             "ym[j] = np.floor(v / q) * q if q > 0.0 else v", "quantiser truncates"),
    Mutation("K5", _K, 'put(f"u[{i}] = min(max(u[{i}], ulo[{i}]), uhi[{i}])", 3)',
             'put(f"u[{i}] = min(u[{i}], uhi[{i}])", 3)',
             "lower actuator limit dropped"),
    Mutation("K6", _K, 'f" + bf{i}_{j} * f{j}"', 'f" - bf{i}_{j} * f{j}"',
             "friction force enters with the wrong sign"),
    # --- actuator-chain element laws
    Mutation("E1", _E, "sc = 1.0 + p[6] * abs(a - x[0]) / p[7]",
             "sc = 1.0 + p[6] * (a - x[0]) / p[7]", "play thresholds shrink on falling inputs"),
    Mutation("E2", _E, "x[0] = (p[0] * x0 + p[1] * x1) + p[4] * u",
             "x[0] = (p[0] * x0 + p[1] * x1) - p[4] * u", "amplifier input enters negated"),
    Mutation("E3", _E, "x[1 + i] = a * x[1 + i] + (1.0 - a) * d",
             "x[1 + i] = a * x[1 + i] + a * d", "creep lag gain wrong"),
    # --- friction law
    Mutation("F1", _F, "return Fc + (Fst - Fc) * np.exp(-r * r)",
             "return Fc + (Fst - Fc) * np.exp(-r)", "Stribeck exponent 1 instead of 2"),
    Mutation("F2", _F, "return -np.sign(v) * stribeck_magnitude",
             "return np.sign(v) * stribeck_magnitude", "force() along the motion"),
    Mutation("F3", _F, "r = v / vs", "r = v / (2.0 * vs)", "Stribeck velocity doubled"),
    # --- PID
    Mutation("P1", _P, "(u < params[P_UMIN] and di < 0.0)", "(u < params[P_UMIN] and di > 0.0)",
             "clamp anti-windup at the lower limit inverted"),
    Mutation("P2", _P, "(u > params[P_UMAX] and di > 0.0)", "(u > params[P_UMAX] and di < 0.0)",
             "clamp anti-windup at the upper limit inverted"),
    Mutation("P3", _P, "di += h * params[P_KAW] * (u_sat - u)", "di += h * params[P_KAW] * (u - u_sat)",
             "back-calculation sign"),
    Mutation("P4", _P, "state[S_I] = state[S_U] - p - d", "state[S_I] = state[S_U] - p",
             "bumpless transfer ignores the derivative term"),
    Mutation("P5", _P, "k_aw = ki / kp if kp > 0 else 1.0 / dt",
             "k_aw = 2.0 * ki / kp if kp > 0 else 1.0 / dt", "default tracking gain doubled"),
    Mutation("P6", _P, "d = (tf * state[S_D] + params[P_KD] * (ed - state[S_ED])) / (tf + h)",
             "d = (tf * state[S_D] + params[P_KD] * (ed - state[S_ED])) / (tf + 2 * h)",
             "derivative filter discretisation"),
    # --- PZT PID + feed-forward, compiled form
    Mutation("FF1", _FF, "pp[P_UMIN] = lo - uff", "pp[P_UMIN] = lo",
             "compiled PID's lower limit does not follow the feed-forward"),
    Mutation("FF2", _FF, "u[a] = min(max(uff + upid, lo), hi)", "u[a] = uff + upid",
             "compiled total command not limited"),
    # --- cascade kernel
    Mutation("C1", _C, "(iref < -imax and xr - x < 0.0)", "(iref < -imax and xr - x > 0.0)",
             "cascade anti-windup at the negative current limit inverted"),
    Mutation("C2", _C, "uc = (params[_P_KA] * ar + params[_P_KF] * sgn",
             "uc = (params[_P_KA] * ar - params[_P_KF] * sgn", "friction compensation sign"),
    Mutation("C3", _C, "state[_S_VF] = (tf * state[_S_VF] + Tp * raw) / (tf + Tp)",
             "state[_S_VF] = (tf * state[_S_VF] + Tp * raw) / (tf + 2 * Tp)",
             "velocity filter gain"),
    Mutation("C4", _C, "iref = min(max(iref, -imax), imax)", "iref = min(iref, imax)",
             "negative current limit dropped"),
    Mutation("C5", _C, "+ kv * kv0 * (vrf - v2_fb) + kv * (kv1 - kv0) * vlead",
             "+ kv * kv0 * (v2_fb - vrf) + kv * (kv1 - kv0) * vlead", "damping feedback sign"),
    # --- trajectories
    Mutation("T1", _T, "v = 6 * D / T * tau * (1 - tau)", "v = 6 * D / T * tau * (1 + tau)",
             "parabolic move velocity"),
    Mutation("T2", _T, "v = H * w * tau * ex", "v = H * tau * ex", "model step velocity"),
    Mutation("T3", _T, "p = p0 + v0 * h + a0 * h ** 2 / 2 + jk * h ** 3 / 6",
             "p = p0 + v0 * h + a0 * h ** 2 / 2 + jk * h ** 3 / 3", "S-curve jerk term"),
    Mutation("T4", _T, "a = np.vstack([-r * w ** 2 * c, -r * w ** 2 * s])",
             "a = np.vstack([-r * w ** 2 * c, r * w ** 2 * s])", "circle acceleration sign (y)"),
    Mutation("T5", _T, "return s.pos, s.vel * d1, s.acc * d1 ** 2 + s.vel * d2",
             "return s.pos, s.vel * d1, s.acc * d1 + s.vel * d2", "time-warp chain rule"),
    # --- step metrics
    Mutation("S1", _S, "return float(tt[outside[-1] + 1] - t_step)",
             "return float(tt[outside[-1]] - t_step)", "settling time one sample early"),
    Mutation("S2", _S, "past = sgn * (yy - target)", "past = (yy - target)",
             "overshoot of downward steps"),
    Mutation("S3", _S, "i90 = np.nonzero(progress >= 0.9)[0]", "i90 = np.nonzero(progress >= 0.8)[0]",
             "rise time to 80 %"),
    Mutation("S4", _S, "win = tt >= tt[-1] - tail", "win = tt >= tt[-1] - 2 * tail",
             "steady-state window twice the tail"),
    Mutation("S5", _S, "return np.abs(y - target) <= band + tol", "return np.abs(y - target) <= band - tol",
             "band edge excluded"),
    # --- tracking metrics
    Mutation("TR1", _TR, "rms=float(np.sqrt(np.mean(e ** 2)))", "rms=float(np.mean(np.abs(e)))",
             "RMS replaced by mean absolute error"),
    Mutation("TR2", _TR, "s = np.clip(s, 0.0, 1.0)", "s = np.clip(s, -1.0, 2.0)",
             "point-segment distance beyond the segment ends"),
    Mutation("TR3", _TR, "return np.abs(np.hypot(pts[0] - centre[0], pts[1] - centre[1]) - radius)",
             "return np.abs(np.hypot(pts[0] - centre[0], pts[1] - centre[0]) - radius)",
             "circle contour error uses the wrong centre coordinate"),
    Mutation("TR4", _TR, "max_pos=float(np.max(e)), max_neg=float(np.min(e))",
             "max_pos=float(np.max(e)), max_neg=float(np.max(-e))", "sign of the negative peak"),
    # --- ISO 230-2
    Mutation("I1", _I, "Ri = np.maximum.reduce([2 * su + 2 * sd + np.abs(Bi), Ru, Rd])",
             "Ri = np.maximum.reduce([2 * su + 2 * sd, Ru, Rd])", "|B_i| dropped from R_i"),
    Mutation("I2", _I, "stats[sk][i] = x.std(ddof=1)", "stats[sk][i] = x.std(ddof=0)",
             "population instead of sample standard deviation"),
    Mutation("I3", _I, "xbar = (mu + md) / 2", "xbar = (mu - md) / 2", "mean bidirectional deviation"),
    Mutation("I4", _I, "A_down=float(np.max(md + 2 * sd) - np.min(md - 2 * sd))",
             "A_down=float(np.max(md + 2 * sd) - np.min(md - sd))", "A_down band"),
    # --- Preisach model, identification, inverse
    Mutation("PM1", _PM, "return e00 + (e10 - e00) * x + (e11 - e10) * z",
             "return e00 + (e10 - e00) * x + (e11 - e00) * z", "diagonal-cell interpolation"),
    Mutation("PM2", _PM, "psum[d] = psum[d - 1] + everett_interp(E, u0, h, n, stack[d], stack[d - 1])\n"
                         "                d += 1",
             "psum[d] = psum[d - 1] - everett_interp(E, u0, h, n, stack[d], stack[d - 1])\n"
             "                d += 1", "forward kernel: sign of a stored maximum's term"),
    Mutation("PM3", _PM, "E[1:, :n] = np.cumsum(rev, axis=0)", "E[1:, :n] = rev",
             "density -> Everett misses the sum over rows"),
    Mutation("PM4", _PM, "if d > 0 and nd == d + 1:", "if d > 1 and nd == d + 1:",
             "first reversal's partial sum not stored (shared _advance)"),
    Mutation("PID1", _PID, "R[row, (i * (i + 1)) // 2 + j] += sgn * (1 - xa) * (1 - zb)",
             "R[row, (i * (i + 1)) // 2 + j] += sgn * (1 - xa) * zb", "regressor weight"),
    Mutation("PI1", _PI, "lo = lo_lim if lo_lim < cur else cur", "lo = cur",
             "inverse cannot move the input down"),
    Mutation("PI2", _PI, "if target > yhi + ytol:\n                    flag = 1",
             "if target > yhi + ytol:\n                    flag = 0", "upper clipping not flagged"),
    # --- hinges, compliance matrices, mechanisms
    Mutation("H1", _H, "return 9.0 * math.pi * ns.sqrt(r) / (2.0 * E * w * t ** 2.5)",
             "return 9.9 * math.pi * ns.sqrt(r) / (2.0 * E * w * t ** 2.5)",
             "Paros-Weisbord rotational constant +10 %"),
    Mutation("H2", _H, "+ 3.0 * math.pi * r * ns.sqrt(r) / (2.0 * E * w * t * ns.sqrt(t)))",
             "+ 3.3 * math.pi * r * ns.sqrt(r) / (2.0 * E * w * t * ns.sqrt(t)))",
             "Paros-Weisbord transverse constant +10 %"),
    Mutation("H3", _H, "return (math.pi * ns.sqrt(r / t) - (1.0 + math.pi / 2)) / (E * w)",
             "return (math.pi * ns.sqrt(r / t) - (1.0 + math.pi / 3)) / (E * w)",
             "Paros-Weisbord axial constant"),
    Mutation("H4", _H, "2 * (2 + pi) * r + pi * t", "2.2 * (2 + pi) * r + pi * t",
             "Lobontiu transverse term +10 %"),
    Mutation("CM1", _CM, "return ns.matrix([[c, -s, py],", "return ns.matrix([[c, s, py],",
             "rotation sign in T"),
    Mutation("CM2", _CM, "[s, c, -px],", "[s, c, px],", "translation sign in T"),
    Mutation("CM3", _CM, "K = K + ns.inv(C)", "K = K + C", "parallel adds compliances"),
    Mutation("ME1", _ME, "outer = _hinge_at(C_hinge, (x, side * (y_inner + 3 * r + l)), angle, r)",
             "outer = _hinge_at(C_hinge, (x, side * (y_inner + 2 * r + l)), angle, r)",
             "outer hinge position in a chain"),
    Mutation("ME2", _ME, "jac = bcd_E[1, 1] / (tran_E[1, 1] + bcd_E[1, 1])",
             "jac = tran_E[1, 1] / (tran_E[1, 1] + bcd_E[1, 1])", "input-output ratio (eq 3-51)"),
    # (the moment of the X input, pB x nB, was tried and is equivalent: both input forces
    # act along lines through the platform centre, so the moment is 0 either way)
    Mutation("ME3", _ME, "tran = transform(C_T, (0.0, -yT), 0.0)", "tran = transform(C_T, (0.0, yT), 0.0)",
             "transverse joint on the wrong side of the limb"),
    # --- kinematics and workspace
    Mutation("J1", _J, "return np.abs(self.J) @ self.stroke", "return self.J @ self.stroke",
             "output extent without |J|"),
    Mutation("J2", _J, "ok = np.all((l >= self.lower - tol) & (l <= self.upper + tol), axis=1)",
             "ok = np.all((l >= self.lower - tol) | (l <= self.upper + tol), axis=1)",
             "stroke limits: or instead of and"),
    Mutation("J3", _J, "ok = np.all(z @ A.T <= b + 1e-9, axis=1)", "ok = np.any(z @ A.T <= b + 1e-9, axis=1)",
             "redundant reachability: any facet instead of all"),
    Mutation("W1", _W, "lo = np.minimum(stage.J * stage.lower, stage.J * stage.upper).sum(axis=1)",
             "lo = (stage.J * stage.lower).sum(axis=1)", "exact workspace lower bounds"),
    Mutation("W2", _W, "return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))",
             "return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))",
             "shoelace area doubled"),
    Mutation("W3", _W, "return c0 + res.x[:2] * size, float(2 * res.x[2] * size)",
             "return c0 + res.x[:2] * size, float(res.x[2] * size)", "square side = half side"),
    Mutation("W4", _W, "keep = np.all(np.abs(p[:, 2:] - g) <= np.asarray(band, dtype=float), axis=1)",
             "keep = np.any(np.abs(p[:, 2:] - g) <= np.asarray(band, dtype=float), axis=1)",
             "grid slice band on any instead of all levels"),
    # --- more of the same kinds (one per area)
    Mutation("K7", _K, 'put(f"xw{i} += ud{i}", d + 1)', 'put(f"xw{i} += 0.5 * ud{i}", d + 1)',
             "input term halved in the substep"),
    Mutation("P7", _P, "p = params[P_KP] * (params[P_B] * r - y)", "p = params[P_KP] * (r - y)",
             "set-point weight b ignored"),
    Mutation("C6", _C, "sgn = min(max(vlead / vlin, -1.0), 1.0)", "sgn = min(vlead / vlin, 1.0)",
             "friction compensation not limited for negative speeds"),
    Mutation("T6", _T, "v = np.vstack([-r * w * s, r * w * c])", "v = np.vstack([r * w * s, r * w * c])",
             "circle velocity sign (x)"),
    Mutation("S6", _S, "undershoot = max(float(np.max(-sgn * (yy - initial))), 0.0) + 0.0",
             "undershoot = max(float(np.max(sgn * (yy - initial))), 0.0) + 0.0", "undershoot direction"),
    Mutation("I5", _I, "E=float(np.max(both_mean) - np.min(both_mean)),",
             "E=float(np.max(mu) - np.min(md)),", "bidirectional systematic error"),
    Mutation("PI3", _PI, "        out[k] = u_r[m]", "        out[k] = u_r[min(m + 1, n - 1)]",
             "table search returns the neighbouring entry"),
    Mutation("H5", _H, "+ 12 * s ** 2 * (2 * s + 1) / (4 * s + 1) ** 2.5 * ns.arctan(ns.sqrt(4 * s + 1)))",
             "+ 12 * s ** 2 * (2 * s + 1) / (4 * s + 1) ** 2.5 * ns.arctan(ns.sqrt(4 * s + 2)))",
             "Wu & Zhou rotational compliance"),
    Mutation("ME4", _ME, "inner = parallel(chain(C_hinge, l, r, d / 2, a, -1), chain(C_hinge, l, r, -d / 2, a, -1))",
             "inner = serial(chain(C_hinge, l, r, d / 2, a, -1), chain(C_hinge, l, r, -d / 2, a, -1))",
             "double parallelogram: inner chains in series"),
    Mutation("J4", _J, "l = np.linalg.lstsq(self.J * w[:, None], (p * w).T, rcond=None)[0].T",
             "l = np.linalg.lstsq(self.J, (p * w).T, rcond=None)[0].T", "weighted least squares unbalanced"),
    # --- Kalman filters
    Mutation("KF1", _KF, "F[0, 2] = dt**2 / 2", "F[0, 2] = dt**2", "constant-acceleration model"),
    Mutation("KF2", _KF, "return resolution**2 / 12.0 + noise_std**2",
             "return resolution**2 / 6.0 + noise_std**2", "quantisation noise variance"),
    Mutation("KF3", _KF, "return P @ kf.H.T @ np.linalg.inv(S)", "return P @ kf.H.T",
             "steady-state gain without the innovation covariance"),
    Mutation("KF4", _KF, "kf.Q = G @ W @ G.T", "kf.Q = G @ G.T", "process noise ignores its variance"),
]


def _resolve(root: Path, rel: str) -> Path:
    """The module ``rel`` under ``root``; falls back to a unique file of that name under
    ``stagectl/`` (modules may move between packages)."""
    p = root / rel
    if p.is_file():
        return p
    hits = [h for h in (root / "stagectl").rglob(Path(rel).name) if "__pycache__" not in h.parts]
    if len(hits) == 1:
        return hits[0]
    raise FileNotFoundError(f"mutation target {rel} not found (candidates: {hits})")


def _copy_tree(dst: Path) -> None:
    for name in COPY:
        src = ROOT / name
        if src.is_dir():
            shutil.copytree(src, dst / name, ignore=shutil.ignore_patterns(
                "__pycache__", "*.pyc", ".numba_cache", "*.nbi", "*.nbc"))
        elif src.is_file():
            shutil.copy2(src, dst / name)


def _tests_for(m: Mutation, root: Path, full: bool) -> list[str]:
    if full:
        return ["tests", "stagectl"]
    rel = _resolve(root, m.path).relative_to(root).as_posix()
    tests = m.tests or MODULE_TESTS.get(m.path, MODULE_TESTS.get(rel, []))
    keep = [t for t in tests if (root / t.split("::")[0]).exists()]
    return keep + [rel]                       # plus the module's doctests


def _pytest(root: Path, args: list[str], timeout: float) -> tuple[int | None, str, float]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(root)
    env["NUMBA_CACHE_DIR"] = str(root / ".numba_cache")
    env["STAGECTL_TEST_FRESH_CACHE"] = "1"
    env["MPLBACKEND"] = "Agg"
    t0 = time.perf_counter()
    try:
        out = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                              *args], cwd=root, env=env,
                             capture_output=True, text=True, timeout=timeout)
        return out.returncode, out.stdout + out.stderr, time.perf_counter() - t0
    except subprocess.TimeoutExpired as exc:
        text = (exc.stdout or b"") if isinstance(exc.stdout, bytes) else (exc.stdout or "")
        return None, str(text), time.perf_counter() - t0


def _first_failure(text: str) -> str:
    for line in text.splitlines():
        if line.startswith(("FAILED ", "ERROR ")):
            return line.split(" - ")[0][:160]
    return ""


def run_one(m: Mutation, *, full: bool, timeout: float) -> dict:
    """Apply ``m`` in a scratch copy and run its tests; the result row."""
    with tempfile.TemporaryDirectory(prefix=f"stagectl-mut-{m.id}-") as tmp:
        root = Path(tmp)
        _copy_tree(root)
        target = _resolve(root, m.path)
        src = target.read_text()
        n = src.count(m.old)
        row = {"id": m.id, "path": m.path, "why": m.why}
        if n != 1:
            row.update(status="invalid", detail=f"text to replace occurs {n} times", seconds=0.0)
            return row
        target.write_text(src.replace(m.old, m.new))
        tests = _tests_for(m, root, full)
        rc, text, secs = _pytest(root, tests, timeout)
        row["tests"] = tests
        row["seconds"] = round(secs, 1)
        if rc is None:
            row.update(status="caught", detail=f"timeout after {timeout:.0f} s")
        elif rc == 0:
            row.update(status="missed", detail="all tests passed")
        elif rc in (1, 2, 3):
            row.update(status="caught", detail=_first_failure(text) or f"pytest exit {rc}")
        else:
            row.update(status="error", detail=f"pytest exit {rc}: {text[-300:]}")
        return row


def baseline(mutations: list[Mutation], *, full: bool, timeout: float) -> tuple[bool, str, float]:
    """The unmutated copy must pass every test file the mutations use."""
    with tempfile.TemporaryDirectory(prefix="stagectl-mut-base-") as tmp:
        root = Path(tmp)
        _copy_tree(root)
        probe = subprocess.run([sys.executable, "-c", "import stagectl; print(stagectl.__file__)"],
                               cwd=root, env={**os.environ, "PYTHONPATH": str(root)},
                               capture_output=True, text=True)
        if not probe.stdout.strip().startswith(str(root)):
            return False, f"scratch copy not imported: {probe.stdout.strip()} {probe.stderr[-200:]}", 0.0
        args = sorted({t for m in mutations for t in _tests_for(m, root, full)})
        rc, text, secs = _pytest(root, args, timeout)
        return rc == 0, _first_failure(text) or text[-300:], secs


def load_mutations(path: str | None) -> list[Mutation]:
    if path is None:
        return list(MUTATIONS)
    try:
        items = json.loads(Path(path).read_text())
        return [Mutation(**{k: v for k, v in it.items()}) for it in items]
    except (OSError, ValueError, TypeError) as exc:
        raise SystemExit(f"mutation_check: --mutations {path}: {exc}") from None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--only", help="comma-separated mutation ids")
    ap.add_argument("--full", action="store_true", help="run the whole suite for each mutation")
    ap.add_argument("--jobs", type=int, default=1, help="mutations run in parallel (default 1)")
    ap.add_argument("--mutations", help="JSON file with another list of mutations")
    ap.add_argument("--timeout", type=float, default=TIMEOUT_S, help="seconds per pytest run")
    ap.add_argument("--no-baseline", action="store_true", help="skip the unmutated run")
    ap.add_argument("--list", action="store_true", help="list the mutations and stop")
    args = ap.parse_args(argv)
    muts = load_mutations(args.mutations)
    if args.only:
        want = set(args.only.split(","))
        unknown = want - {m.id for m in muts}
        if unknown:
            ap.error(f"--only: unknown mutation ids {', '.join(sorted(unknown))}")
        muts = [m for m in muts if m.id in want]
    if args.jobs < 1:
        ap.error("--jobs must be >= 1")
    if args.list:
        for m in muts:
            print(f"{m.id:5s} {m.path:45s} {m.why}")
        return 0
    t0 = time.perf_counter()
    base_ok, base_detail, base_s = (True, "skipped", 0.0)
    if not args.no_baseline:
        base_ok, base_detail, base_s = baseline(muts, full=args.full, timeout=args.timeout)
        if not base_ok:
            print(f"mutation_check: the unmutated tests fail: {base_detail}", file=sys.stderr)
            return 1
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        rows = list(pool.map(lambda m: run_one(m, full=args.full, timeout=args.timeout), muts))
    valid = [r for r in rows if r["status"] in ("caught", "missed")]
    caught = sum(r["status"] == "caught" for r in valid)
    score = caught / len(valid) if valid else float("nan")
    summary = {
        "mutations": len(valid), "caught": caught, "score": round(score, 4),
        "missed": [{k: r.get(k) for k in ("id", "path", "why", "tests")}
                   for r in rows if r["status"] == "missed"],
        "invalid": [{k: r.get(k) for k in ("id", "path", "detail")}
                    for r in rows if r["status"] in ("invalid", "error")],
        "scope": "full suite" if args.full else "mapped tests + module doctests",
        "baseline_seconds": round(base_s, 1), "seconds": round(time.perf_counter() - t0, 1),
        "results": rows,
    }
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{'id':5s} {'module':42s} {'result':7s} {'s':>6s}  what / first failure")
        for r in rows:
            print(f"{r['id']:5s} {r['path'][9:]:42s} {r['status']:7s} {r.get('seconds', 0):6.1f}  "
                  f"{r['why']}  [{r.get('detail', '')}]")
        print(f"\ncaught {caught} of {len(valid)} ({100 * score:.1f} %), "
              f"{len(rows) - len(valid)} invalid; {summary['scope']}; "
              f"{summary['seconds']:.0f} s")
    return 0 if not summary["invalid"] else 1


if __name__ == "__main__":
    sys.exit(main())
