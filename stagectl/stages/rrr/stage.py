"""The 3RRR compliant stage's entry in the stage registry: ``rrr``."""

from __future__ import annotations

import control as ct
import numpy as np

from .._registry import Experiment, Stage
from ...kinematics import ConstantJacobianStage
from .params import RRR_OUTPUT_UNITS, RRR_OUTPUTS, load_rrr

__all__ = ["STAGES", "EXPERIMENTS", "rrr_kinematics", "rrr_stages"]


def rrr_kinematics(params, name: str | None = None) -> ct.StateSpace:
    """The constant-Jacobian kinematics as a static python-control system.

    Parameters
    ----------
    params : RrrStageParams
        Stage parameters (from :func:`~stagectl.stages.rrr.params.load_rrr`).
    name : str, optional
        Which Jacobian of the model file (the first, the reference, by default).

    Returns
    -------
    control.StateSpace
        No states; inputs ``d_1, d_2, d_3`` (actuator displacements [m]); outputs
        ``x, y`` [m] and ``gamma`` [rad]; the feed-through matrix is the Jacobian.
    """
    jac = params.jacobian(name or params.names[0])
    J = np.asarray(jac.value, dtype=float)
    n = J.shape[1]
    return ct.ss(np.zeros((0, 0)), np.zeros((0, n)), np.zeros((J.shape[0], 0)), J,
                 inputs=[f"d_{i + 1}" for i in range(n)], outputs=list(RRR_OUTPUTS),
                 name=f"rrr_{jac.name}")


def rrr_stages(params) -> dict[str, ConstantJacobianStage]:
    """One :class:`ConstantJacobianStage` per Jacobian of a 3RRR model file.

    Parameters
    ----------
    params : stagectl.stages.rrr.params.RrrStageParams
        From :func:`stagectl.stages.rrr.params.load_rrr`.

    Returns
    -------
    dict
        ``{name: stage}`` in file order (the first is the reference).

    Examples
    --------
    >>> from stagectl.stages.rrr.params import load_rrr
    >>> st = rrr_stages(load_rrr()[0])["theoretical"]
    >>> round(float(st.forward([5e-6, 5e-6, 5e-6])[2]) * 1e6, 6)  # gamma at the centre, µrad
    -899.4
    """
    return {j.name: ConstantJacobianStage(j.value, params.lower, params.upper,
                                          outputs=RRR_OUTPUTS, output_units=RRR_OUTPUT_UNITS,
                                          inputs=params.actuator_names, name=j.name)
            for j in params.jacobians}


STAGES = (Stage(name="rrr", model="rrr_3dof.toml", load=load_rrr, plant=rrr_kinematics,
                title="3RRR compliant micro-motion stage, constant-Jacobian kinematics"),)

EXPERIMENTS = (Experiment("rrr_workspace", "stagectl.stages.rrr.experiments"),)
