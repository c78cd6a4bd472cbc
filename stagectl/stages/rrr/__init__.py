"""The 3RRR compliant micro-motion stage: constant-Jacobian kinematics and workspace.

- :mod:`.params`: :class:`RrrStageParams`, :func:`load_rrr` (``models/rrr_3dof.toml``);
- :mod:`.stage`: :func:`rrr_kinematics`, the Jacobian as a static python-control system;
- :mod:`.plots`, :mod:`.experiments`: the paper's workspace figures.
"""

from .params import RrrStageParams, load_rrr

__all__ = ["RrrStageParams", "load_rrr"]
