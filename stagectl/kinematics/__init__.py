"""Constant-Jacobian kinematics and workspaces (3RRR compliant stage, XY flexure stage).

- :mod:`~stagectl.kinematics.constant_jacobian`: the stage (forward/inverse
  kinematics, stroke limits, reachability);
- :mod:`~stagectl.kinematics.workspace`: actuator grid, exact polytope, constant-
  rotation slices, largest square/circle;
- :mod:`~stagectl.kinematics.compare`: two Jacobians of one stage compared
  (slice ratios, relative rotation, stroke loss);
- :mod:`~stagectl.stages.rrr.plots`: the figures of the 3RRR workspace paper (Figs 4-8).
"""

from .compare import (JacobianComparison, compare_jacobians, slice_rotation, with_stroke_loss,
                      without_stroke_loss)
from .constant_jacobian import ILL_CONDITIONED, ConstantJacobianStage, InverseSolution
from .workspace import (Slice, WorkspacePolytope, actuator_grid, box_vertices, central_slice,
                        centre_pose, constant_slice, exact_workspace, grid_slice,
                        grid_workspace, largest_circle, largest_square, max_area_level,
                        projection_outline)

__all__ = ["ConstantJacobianStage", "InverseSolution", "ILL_CONDITIONED",
           "box_vertices", "actuator_grid", "grid_workspace", "WorkspacePolytope",
           "exact_workspace", "projection_outline", "Slice", "constant_slice",
           "centre_pose", "central_slice", "grid_slice", "max_area_level",
           "largest_square", "largest_circle",
           "JacobianComparison", "compare_jacobians", "slice_rotation",
           "with_stroke_loss", "without_stroke_loss"]
