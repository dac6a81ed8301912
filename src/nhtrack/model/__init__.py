"""Vehicle models: the AUV's hot math (:mod:`.auv`) and SE(2) helpers (:mod:`.se2`)."""
from .auv import (body_force, constrained_rhs, feedback_linearization, projected_drift,
                  reaction_force, reduced_rhs, thrust_allocation)
from .se2 import constraint_form, control_matrix, kernel_basis, rotation, wrap_angle

__all__ = ["body_force", "constrained_rhs", "feedback_linearization", "projected_drift",
           "reaction_force", "reduced_rhs", "thrust_allocation", "constraint_form",
           "control_matrix", "kernel_basis", "rotation", "wrap_angle"]
