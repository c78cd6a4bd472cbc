"""Schema of a PID gains file (written by ``stagectl tune --out``)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from ._loader import build, param, read_model_file

__all__ = ["PidGains", "load_pid_gains", "pid_gains_toml"]


@dataclass(frozen=True)
class PidGains:
    """Gains of a discrete PID position loop, SI.

    Attributes
    ----------
    kp : float
        Proportional gain [V/m].
    ki : float
        Integral gain [V/(m*s)].
    kd : float
        Derivative gain [V*s/m].
    tf : float
        Derivative filter time constant [s].
    dt : float
        Sample period [s].
    integral_error_limit : float
        Limit of the integrator's input [m] (the error is clipped to this before it is
        integrated, ``DiscretePID(integral_error_limit=)``); 0, the default: none.
    """

    kp: float = param("V/m", check="nonnegative")
    ki: float = param("V/(m*s)", check="nonnegative")
    kd: float = param("V*s/m", check="nonnegative")
    tf: float = param("s", check="nonnegative")
    dt: float = param("s")
    integral_error_limit: float = param("m", check="nonnegative", default=0.0)


def load_pid_gains(path: str | Path) -> PidGains:
    """Read and validate a gains file."""
    return build(PidGains, read_model_file(path))


def pid_gains_toml(g: PidGains, source: str, meta: dict[str, str]) -> str:
    """TOML text of ``g`` in the model-file format (value, unit, source per entry)."""
    q = json.dumps        # a JSON string is a valid TOML basic string (escapes included)
    lines = ["[meta]"] + [f"{k} = {q(str(v))}" for k, v in meta.items()] + [""]
    keys = [("kp", "V/m"), ("ki", "V/(m*s)"), ("kd", "V*s/m"), ("tf", "s"), ("dt", "s")]
    if g.integral_error_limit > 0:                     # 0: none, and no entry
        keys.append(("integral_error_limit", "m"))
    for key, unit in keys:
        lines += [f"[{key}]", f"value = {getattr(g, key)!r}", f"unit = {q(unit)}",
                  f"source = {q(source)}", ""]
    return "\n".join(lines)
