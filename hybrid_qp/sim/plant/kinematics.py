"""The plant's own forward kinematics: a Pinocchio ``Data`` of its own, never the model's.

A configuration is the body pose ``T_world_B`` (free-flyer, world frame W) and the joint
vector ``qj`` (``model.joint_names`` order, [rad or m]); :meth:`PlantKinematics.full_q` lays
them out as Pinocchio's ``q``. Frame poses are read after :meth:`PlantKinematics.forward`
as stacked rotations (k, 3, 3) and origins (k, 3) in W.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hybrid_qp.robot.model import KinematicsModel

__all__ = ["PlantKinematics"]


class PlantKinematics:
    """Forward kinematics into a private ``pinocchio.Data``.

    Args:
        model: The kinematics model (its Pinocchio model is shared, its data is not).

    Attributes:
        model: The Pinocchio model.
        data: The plant's own data (using it never disturbs the model's cached data).
        iq: (n_joints,) indices of the joints in Pinocchio's ``q``.
        iv: (n_joints,) indices of the joints in Pinocchio's ``v``.
    """

    def __init__(self, model: KinematicsModel) -> None:
        M = model.model
        self.model = M
        self.data = M.createData()
        jids = [M.getJointId(name) for name in model.joint_names]
        self.iq = np.array([M.joints[j].idx_q for j in jids], dtype=int)
        self.iv = np.array([M.joints[j].idx_v for j in jids], dtype=int)

    def full_q(self, qj: np.ndarray, T: pin.SE3) -> np.ndarray:
        """Pinocchio's ``q`` (nq,) of body pose ``T`` and joints ``qj``."""
        q = np.zeros(self.model.nq)
        q[:7] = pin.SE3ToXYZQUAT(T)
        q[self.iq] = qj
        return q

    def forward(self, T: pin.SE3, qj: np.ndarray) -> None:
        """Place every frame at ``(T, qj)``."""
        pin.framesForwardKinematics(self.model, self.data, self.full_q(qj, T))

    def frames(self, fids: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Rotations (k, 3, 3) and origins (k, 3) of frames after :meth:`forward`."""
        oMf = self.data.oMf
        F = [oMf[f] for f in fids]
        # stacked from the transposes (Pinocchio's rotations are column-major: numpy stacks
        # the transposed views twice as fast), then laid out C-contiguous as before
        R = np.array([x.rotation.T for x in F]).reshape(len(F), 3, 3).transpose(0, 2, 1).copy()
        return R, np.array([x.translation for x in F]).reshape(len(F), 3)

    def com(self, T: pin.SE3, qj: np.ndarray) -> np.ndarray:
        """(3,) centre of mass in W at ``(T, qj)`` [m]."""
        return pin.centerOfMass(self.model, self.data, self.full_q(qj, T), False)
