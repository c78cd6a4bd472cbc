r"""Bond-graph state-space models of the VCM direct-drive XY stage (Wang et al. 2014).

X axis (section 2.2, Fig 3a, eqs 12-14): states ``p2 = Lm i`` (coil flux linkage),
``p6 = Mr v_coil``, ``q9`` (deflection of the coil connection K1/C1),
``p12 = M3 v_table``, plus the table position (an integrator of ``p12/M3``, added so
that position is an output).  Y axis (Fig 3b, eqs 15-17): coil -> K1/C1 -> guiding
fin M1 -> Keq/C2 -> table M2, states ``p2, p6, q9, p12 = M1 v_fin, q15, p18 = M2 v_table``
plus the position.

What was verified against the paper's bond-graph equations (6)-(11) (the extracted
text is garbled; the matrices follow, re-derived here from the
junction equations):

- electrical 1-junction: ``U = Rm i + Lm di/dt + KB v_coil`` (eq 1) gives row 1;
- coil 1-junction: ``Mr dv_coil/dt = KF i - K1 q9 - C1 (v_coil - v_next) + F_coil``
  (eq 2 with the K1/C1 connection of eq 6/7) gives row 2;
- 0-junction of the connection: ``dq9/dt = v_coil - v_next`` (eq 7);
- table (X) / fin (Y) 1-junction: K1 and C1 push, the viscous ``mu`` of eq 5 (X
  table) or the Keq/C2 link (Y fin, eq 8/9) pull; the Y table feels ``Keq q15 +
  C2 (v_fin - v_table) - mu v_table`` (eqs 10/11).
- hand check: at constant speed every spring holds ``mu v`` and ``KF i = mu v``, so the
  DC gain from U to table velocity is ``1 / (KB + Rm mu / KF)`` on both axes; the
  tests compare it and the poles with this derivation.

The Coulomb/Stribeck part of friction (eq 5) is nonlinear: the plants have force
inputs ``F_coil`` and ``F_table`` where :func:`vcm_sampled_plant` feeds it back.
"""

from __future__ import annotations


import control as ct
import numpy as np

from ...errors import StagectlInputError
from ...nonlinear.friction import StribeckFriction
from .params import VcmStageParams
from ...sim import SampledPlant
from .._axes import check_axis

__all__ = ["vcm_x_axis", "vcm_y_axis", "vcm_drive", "vcm_axis_with_drive",
           "vcm_sampled_plant", "vcm_axis_matrices", "vcm_dc_gains", "AXES", "check_axis"]

AXES = ("x", "y")
_INPUTS = ["U", "F_coil", "F_table"]
_OUTPUTS = ["pos_table", "vel_table", "i_coil", "vel_coil"]
_STATES = {"x": ["p2_flux", "p6_coil", "q9_K1", "p12_table", "pos_table"],
           "y": ["p2_flux", "p6_coil", "q9_K1", "p12_fin", "q15_Keq", "p18_table", "pos_table"]}


def vcm_axis_matrices(p: VcmStageParams, axis: str, *, drive: bool = False):
    """``(A, B, C)`` of an axis; parameter fields may be arrays (a batch).

    Returns arrays of shapes ``(..., n, n)``, ``(..., n, m)``, ``(..., p, n)`` where
    ``...`` is the broadcast shape of the parameters.  With ``drive`` the PWM
    driver of eq 20 is prepended (input ``u_cmd``, state ``U_pwm``, output ``U``).
    """
    axis = check_axis(axis)
    f = {k: np.asarray(getattr(p, k), dtype=float) for k in
         ("Rm", "Lm", "KF", "KB", "Mr", "M1", "M2", "M3", "C1", "C2", "K1", "Keq", "mu", "Ks", "Ts")}
    shape = np.broadcast_shapes(*(v.shape for v in f.values()))
    f = {k: np.broadcast_to(v, shape) for k, v in f.items()}
    Rm, Lm, KF, KB, Mr, C1, K1, mu = (f[k] for k in ("Rm", "Lm", "KF", "KB", "Mr", "C1", "K1", "mu"))
    if axis == "x":
        M3 = f["M3"]
        n = 5
        A = np.zeros(shape + (n, n))
        A[..., 0, 0], A[..., 0, 1] = -Rm / Lm, -KB / Mr
        A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = KF / Lm, -C1 / Mr, -K1, C1 / M3
        A[..., 2, 1], A[..., 2, 3] = 1 / Mr, -1 / M3
        A[..., 3, 1], A[..., 3, 2], A[..., 3, 3] = C1 / Mr, K1, -(C1 + mu) / M3
        A[..., 4, 3] = 1 / M3
        table, m_table = 3, M3
    else:
        M1, M2, C2, Keq = f["M1"], f["M2"], f["C2"], f["Keq"]
        n = 7
        A = np.zeros(shape + (n, n))
        A[..., 0, 0], A[..., 0, 1] = -Rm / Lm, -KB / Mr
        A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = KF / Lm, -C1 / Mr, -K1, C1 / M1
        A[..., 2, 1], A[..., 2, 3] = 1 / Mr, -1 / M1
        A[..., 3, 1], A[..., 3, 2], A[..., 3, 3], A[..., 3, 4], A[..., 3, 5] = (
            C1 / Mr, K1, -(C1 + C2) / M1, -Keq, C2 / M2)
        A[..., 4, 3], A[..., 4, 5] = 1 / M1, -1 / M2
        A[..., 5, 3], A[..., 5, 4], A[..., 5, 5] = C2 / M1, Keq, -(C2 + mu) / M2
        A[..., 6, 5] = 1 / M2
        table, m_table = 5, M2
    B = np.zeros(shape + (n, 3))
    B[..., 0, 0] = 1.0           # U drives the flux linkage
    B[..., 1, 1] = 1.0           # F_coil on the coil momentum
    B[..., table, 2] = 1.0       # F_table on the table momentum
    C = np.zeros(shape + (4, n))
    C[..., 0, n - 1] = 1.0
    C[..., 1, table] = 1 / m_table
    C[..., 2, 0] = 1 / Lm
    C[..., 3, 1] = 1 / Mr
    if not drive:
        return A, B, C
    Ks, Ts = f["Ks"], f["Ts"]
    Aa = np.zeros(shape + (n + 1, n + 1))
    Aa[..., :n, :n] = A
    Aa[..., :n, n] = B[..., :, 0]            # U_pwm is the coil voltage
    Aa[..., n, n] = -1 / Ts
    Ba = np.zeros(shape + (n + 1, 3))
    Ba[..., :n, 1:] = B[..., :, 1:]
    Ba[..., n, 0] = Ks / Ts
    Ca = np.zeros(shape + (5, n + 1))
    Ca[..., :4, :n] = C
    Ca[..., 4, n] = 1.0
    return Aa, Ba, Ca


def _check_scalar(p: VcmStageParams):
    for name in p.physical_fields():
        if np.ndim(getattr(p, name)) != 0:
            raise StagectlInputError(
                f"{name} is an array: build one system per draw, or use vcm_sampled_plant")


def _axis_ss(p: VcmStageParams, axis: str, drive: bool) -> ct.StateSpace:
    _check_scalar(p)
    A, B, C = vcm_axis_matrices(p, axis, drive=drive)
    states = _STATES[axis] + (["U_pwm"] if drive else [])
    inputs = (["u_cmd"] + _INPUTS[1:]) if drive else _INPUTS
    outputs = _OUTPUTS + (["U"] if drive else [])
    name = f"vcm_{axis}" + ("_drive" if drive else "")
    return ct.ss(A, B, C, np.zeros((C.shape[0], B.shape[1])), inputs=inputs, outputs=outputs,
                 states=states, name=name)


def vcm_x_axis(p: VcmStageParams) -> ct.StateSpace:
    """X axis: coil voltage and friction forces in, table position/velocity, coil
    current and coil velocity out (Wang et al. 2014, eqs 12-14).

    Inputs ``U`` [V], ``F_coil`` [N], ``F_table`` [N]; outputs ``pos_table`` [m],
    ``vel_table`` [m/s], ``i_coil`` [A], ``vel_coil`` [m/s]; states
    ``p2_flux`` [V*s], ``p6_coil`` [kg*m/s], ``q9_K1`` [m], ``p12_table`` [kg*m/s],
    ``pos_table`` [m].

    Parameters
    ----------
    p : VcmStageParams
        Stage parameters (:func:`~stagectl.stages.vcm_xy.params.load_vcm`), scalar fields.

    Examples
    --------
    >>> from stagectl.stages.vcm_xy.params import load_vcm
    >>> sys = vcm_x_axis(load_vcm()[0])
    >>> sys.nstates, sys.input_labels
    (5, ['U', 'F_coil', 'F_table'])
    """
    return _axis_ss(p, "x", drive=False)


def vcm_y_axis(p: VcmStageParams) -> ct.StateSpace:
    """Y axis with its decoupling mechanism (guiding fin M1, Keq/C2 link to table M2),
    same signals as :func:`vcm_x_axis` (Wang et al. 2014, eqs 15-17).

    Parameters
    ----------
    p : VcmStageParams
        Stage parameters (:func:`~stagectl.stages.vcm_xy.params.load_vcm`), scalar fields.
    """
    return _axis_ss(p, "y", drive=False)


def vcm_drive(p: VcmStageParams) -> ct.StateSpace:
    """PWM driver of eq 20, ``G_PWM = Ks / (Ts s + 1)``: ``u_cmd`` [V] in, ``U`` [V] out.

    Parameters
    ----------
    p : VcmStageParams
        Stage parameters (:func:`~stagectl.stages.vcm_xy.params.load_vcm`), scalar fields.
    """
    _check_scalar(p)
    return ct.ss([[-1 / p.Ts]], [[p.Ks / p.Ts]], [[1.0]], [[0.0]], inputs=["u_cmd"],
                 outputs=["U"], states=["U_pwm"], name="pwm")


def vcm_axis_with_drive(p: VcmStageParams, axis: str = "x") -> ct.StateSpace:
    """The axis behind its PWM driver: input ``u_cmd`` instead of ``U``; output ``U`` added.

    Equivalent to ``ct.interconnect([vcm_drive(p), vcm_x_axis(p)], ...)`` with
    clean state names (a test checks the equivalence).

    Parameters
    ----------
    p : VcmStageParams
        Stage parameters (:func:`~stagectl.stages.vcm_xy.params.load_vcm`), scalar fields.
    axis : {"x", "y"}
        Which axis model.
    """
    return _axis_ss(p, axis, drive=True)


def vcm_sampled_plant(p: VcmStageParams, axis: str = "x", *, friction: bool = True,
                      quantize: bool = True, noise_std: float = 0.0,
                      drive: bool = True) -> SampledPlant:
    """The axis ready for :func:`stagectl.sim.simulate`.

    Stribeck friction (eq 5) on coil and table, split by ``friction_coil_share``;
    the supply limit ``U_max`` on the driven input; encoder quantisation
    ``encoder_resolution`` and optional Gaussian noise of ``noise_std`` [m] on
    ``pos_table``.  Parameter fields may be arrays of one length (a Monte Carlo
    batch): the plant is then batched.

    Parameters
    ----------
    p : VcmStageParams
        Stage parameters; fields may be arrays of one length (a batch).
    axis : {"x", "y"}
        Which axis model.
    friction : bool
        Stribeck friction on coil and table.
    quantize : bool
        Quantise ``pos_table`` to ``encoder_resolution``.
    noise_std : float
        Standard deviation of the encoder noise [m] (0: none).
    drive : bool
        Include the PWM driver (input ``u_cmd``) or drive the coil voltage ``U``.
    """
    axis = check_axis(axis)
    batched = p.batched
    first = p.first()
    sys = _axis_ss(first, axis, drive)
    A, B, C = vcm_axis_matrices(p, axis, drive=drive) if batched else (None, None, None)
    frictions = []
    if friction:
        share = np.asarray(p.friction_coil_share, dtype=float)
        for name, vel, frac in (("F_coil", "vel_coil", share), ("F_table", "vel_table", 1 - share)):
            if np.all(frac == 0):
                continue
            frictions.append(StribeckFriction(vel, name, Fc=np.asarray(p.Fc) * frac,
                                              Fst=np.asarray(p.Fst) * frac, vs=p.vs))
    drive_in = "u_cmd" if drive else "U"
    lim = float(np.min(p.U_max)) / (float(np.min(p.Ks)) if drive else 1.0)
    return SampledPlant(sys, frictions=frictions, input_limits={drive_in: (-lim, lim)},
                        quantization={"pos_table": float(np.min(p.encoder_resolution))} if quantize else {},
                        noise_std={"pos_table": noise_std} if noise_std else {},
                        A=A, B=B, C=C)


def vcm_dc_gains(sys: ct.StateSpace) -> dict[str, float]:
    """DC gains from the voltage input (``U`` or ``u_cmd``) to each output.

    The table position integrates the velocity (infinite DC gain, reported as
    ``inf``); the other gains come from the system without the position state --
    the same numbers as ``control.dcgain(subsystem(sys, out, u))`` with
    :func:`stagectl.analysis.systems.subsystem`, which drops the states an output
    cannot see (``control.dcgain(sys[[out], [u]])`` keeps the integrator: ``nan``).

    Parameters
    ----------
    sys : control.StateSpace
        An axis model (:func:`vcm_x_axis`, :func:`vcm_y_axis`).
    """
    u = "u_cmd" if "u_cmd" in sys.input_labels else "U"
    iu = sys.input_labels.index(u)
    ip = sys.state_labels.index("pos_table")
    keep = [i for i in range(sys.nstates) if i != ip]
    A = sys.A[np.ix_(keep, keep)]
    B = sys.B[keep, iu]
    gains = {}
    for k, out in enumerate(sys.output_labels):
        if out == "pos_table":
            gains[f"{out}/{u}"] = float("inf")
            continue
        c = sys.C[k, keep]
        gains[f"{out}/{u}"] = float(-c @ np.linalg.solve(A, B))
    return gains
