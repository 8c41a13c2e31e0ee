"""From a solved X to the joint command: shared by every formulation."""

from __future__ import annotations

import numpy as np

from hybrid_qp.control.base import ControlProblem
from hybrid_qp.control.objective import actuated_joint_indices
from hybrid_qp.robot.model import KinematicsModel

__all__ = ["assemble_command"]


def assemble_command(model: KinematicsModel, problem: ControlProblem, X: np.ndarray,
                     Y_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fill ``z`` from ``X`` and ``Y_cmd``; joint command from ``X_act`` and wheel spins.

    The wheel spin of leg i is ``<leg>.end.vx / r`` (no-slip rolling, E_i's x axis along the
    rolling direction; see hybrid_qp.robot.model).

    Returns:
        ``(z (n_z,), qj_dot (n_joints,))``.
    """
    sys = problem.system
    part = sys.part
    z = np.zeros(sys.M.shape[1])
    z[part.X] = X
    z[part.Y] = Y_cmd
    qj_dot = np.zeros(model.n_joints)
    qj_dot[actuated_joint_indices(problem)] = X[:part.n_a]
    for k, li in enumerate(model.legs):
        if li.wheel is not None and li.limb.end.radius > 0:
            qj_dot[li.wheel] = z[sys.z_slices.end_component(k, "vx")] / li.limb.end.radius
    return z, qj_dot
