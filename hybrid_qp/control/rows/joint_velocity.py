"""Row ``joint_velocity``: ``|X_j| <= v_j``, the velocity limit of each joint of a set.

Options: ``joints = "actuated" | "passive" | "wheel"`` (:mod:`~hybrid_qp.control.rows.joint_set`).
Parameters: ``v`` (n, 1) the velocity limits [rad/s or m/s] of the bounded joints; for the
``"wheel"`` set the limit of the rolling rate, ``r * v_wheel`` [m/s].
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hybrid_qp.config import Fields
from hybrid_qp.control.rows.base import (
    Bounds,
    RowContext,
    RowLayout,
    RowStep,
    RowSymbols,
    register_row,
)
from hybrid_qp.control.rows.joint_set import JointSetRow

__all__ = ["JointVelocityRow"]


@dataclass(frozen=True)
class JointVelocityRow(JointSetRow):
    """Bounds ``-v <= X[columns] <= v``."""

    @classmethod
    def from_options(cls, f: Fields) -> JointVelocityRow:
        return cls(joints=cls.joints_option(f))

    def numeric(self, ctx: RowContext) -> RowStep:
        cols, joints = self.columns(ctx)
        n = len(cols)
        layout = RowLayout(n, (("v", (n, 1)),), tuple(cols))
        v = np.asarray(ctx.model.velocity[joints], dtype=float)
        if self.joints == "wheel":
            wheel_radius = {li.wheel: li.limb.end.radius for li in ctx.model.legs}
            v = v * np.array([wheel_radius[j] for j in joints])
        return RowStep(layout, {"v": v},
                       [ctx.model.joint_names[j] for j in joints])

    def parameters(self, ctx: RowContext, sym: RowSymbols, step: RowStep
                   ) -> Mapping[str, np.ndarray]:
        return {"v": np.asarray(step.values["v"], dtype=float).reshape(-1, 1)}  # constants

    def symbolic(self, X: ca.SX, p: Mapping[str, ca.SX], layout: RowLayout) -> Bounds:
        return Bounds(layout.columns, -p["v"], p["v"])


register_row("joint_velocity", JointVelocityRow)
