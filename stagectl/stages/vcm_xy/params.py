"""Parameter schema of the voice-coil-motor direct-drive XY stage (Wang et al. 2014)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ...params._loader import ModelFile, build, param, read_model_file, resolve_model_path

__all__ = ["VcmStageParams", "load_vcm", "DEFAULT_VCM_MODEL"]

DEFAULT_VCM_MODEL = "vcm_xy.toml"


@dataclass(frozen=True)
class VcmStageParams:
    """Physical, drive and servo parameters of the VCM XY stage, in SI.

    Keys follow the paper's symbols (Wang et al. 2014, section 2.2 and the
    nomenclature); parameters the paper does not give are marked "assumed" in the
    model file with the reason.

    Attributes
    ----------
    Rm : float
        Coil resistance [ohm].
    Lm : float
        Coil inductance [H].
    KF : float
        Force constant [N/A].
    KB : float
        Back-EMF constant [V*s/m] (printed with unit "N/A" in the paper).
    Mr : float
        Moving coil mass [kg] (assumed).
    M1, M2 : float
        Y-axis guiding-fin and table equivalent masses [kg].
    M3 : float
        X-axis table mass [kg].
    C1 : float
        Coil-to-table (X) / coil-to-fin (Y) connecting damping [N*s/m].
    C2 : float
        Y guiding fin to table damping [N*s/m].
    K1 : float
        Coil connecting stiffness [N/m].
    Keq : float
        Y equivalent stiffness of flexure hinge, preload spring and bearing contact [N/m].
    Fc, Fst : float
        Coulomb and static friction of eq 5 [N] (printed with Fst < Fc; kept as printed).
    vs : float
        Stribeck velocity [m/s].
    mu : float
        Viscous friction coefficient [N*s/m].
    friction_coil_share : float
        Share of the eq-5 friction acting on the coil (FF1); the rest acts on the
        table (FF2) [1].
    Ks : float
        PWM driver gain [V/V] (eq 20).
    Ts : float
        PWM driver time constant [s] (eq 20).
    Kcp : float
        Current-loop proportional gain [V/A].
    Kci : float
        Current-loop integral gain [V/(A*s)].
    U_max : float
        Supply voltage limit on the coil voltage [V].
    I_max : float
        Coil current limit [A].
    encoder_resolution : float
        Linear encoder resolution [m].
    position_rate : float
        Position/velocity loop sample rate [Hz].
    current_rate : float
        Current loop sample rate [Hz].
    stroke : float
        Travel of each axis [m].
    v_max_x, v_max_y : float
        Maximum speeds [m/s].
    """

    Rm: float = param("ohm")
    Lm: float = param("H")
    KF: float = param("N/A")
    KB: float = param("V*s/m")
    Mr: float = param("kg")
    M1: float = param("kg")
    M2: float = param("kg")
    M3: float = param("kg")
    C1: float = param("N*s/m", check="nonnegative")
    C2: float = param("N*s/m", check="nonnegative")
    K1: float = param("N/m")
    Keq: float = param("N/m")
    Fc: float = param("N", check="nonnegative")
    Fst: float = param("N", check="nonnegative")
    vs: float = param("m/s")
    mu: float = param("N*s/m", check="nonnegative")
    friction_coil_share: float = param("1", check="fraction")
    Ks: float = param("V/V")
    Ts: float = param("s")
    Kcp: float = param("V/A", check="nonnegative")
    Kci: float = param("V/(A*s)", check="nonnegative")
    U_max: float = param("V")
    I_max: float = param("A")
    encoder_resolution: float = param("m", check="nonnegative")
    position_rate: float = param("Hz")
    current_rate: float = param("Hz")
    stroke: float = param("m")
    v_max_x: float = param("m/s")
    v_max_y: float = param("m/s")


def load_vcm(path: str | Path | None = None) -> tuple[VcmStageParams, ModelFile]:
    """Load a VCM stage model file (the bundled ``models/vcm_xy.toml`` by default).

    Returns the validated parameters and the parsed file (for sources and units).

    Examples
    --------
    >>> p, f = load_vcm()
    >>> p.Rm, p.KF
    (16.0, 86.0)
    """
    model = read_model_file(resolve_model_path(path, DEFAULT_VCM_MODEL))
    return build(VcmStageParams, model), model
