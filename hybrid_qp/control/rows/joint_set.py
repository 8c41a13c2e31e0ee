"""The joint variables a joint row bounds, and the base of the rows over such a set.

``X = (X_act, X_unk)``. ``"actuated"``: every actuated rate (all are joint rates);
``"passive"``: the unknown rates of passive chain joints (their limits still hold on the
robot, so a formulation may keep them in range too); ``"wheel"``: the unknown rolling rates
``<leg>.end.vx`` [m/s] of wheel legs (rolling), from which the wheel command ``vx / r`` is
made (hybrid_qp.control.command), so a bound on them in m/s is ``r`` times the wheel's.
"""

from __future__ import annotations

from dataclasses import dataclass

from hybrid_qp.config import Fields
from hybrid_qp.control.rows.base import ConstraintRow, RowContext

__all__ = ["JOINT_SETS", "JointSetRow", "joint_columns"]

JOINT_SETS = ("actuated", "passive", "wheel")


def joint_columns(ctx: RowContext, which: str) -> tuple[list[int], list[int]]:
    """``(columns into X, model joint indices)`` of the joint set ``which`` (JOINT_SETS).

    For ``"wheel"`` the joint index is the wheel joint of the leg whose ``end.vx`` the column
    holds.
    """
    sys = ctx.problem.system
    part = sys.part
    if which == "actuated":
        return list(range(part.n_a)), [int(j) for j in sys.joints_of(part.act)]
    cols: list[int] = []
    joints: list[int] = []
    if which == "wheel":
        unk = {int(zi): k for k, zi in enumerate(part.unk)}
        for leg, li in enumerate(ctx.model.legs):
            if li.wheel is None or li.limb.end.radius <= 0:
                continue
            k = unk.get(sys.z_slices.end_component(leg, "vx"))
            if k is not None:
                cols.append(part.n_a + k)
                joints.append(int(li.wheel))
        return cols, joints
    for k, zi in enumerate(part.unk):
        if sys.is_joint(int(zi)):
            j = int(sys.joints_of(zi))
            if ctx.model.roles[j] == "passive":
                cols.append(part.n_a + k)
                joints.append(j)
    return cols, joints


@dataclass(frozen=True)
class JointSetRow(ConstraintRow):
    """A bound row over one joint set (option ``joints``, one of :data:`JOINT_SETS`)."""

    joints: str = "actuated"

    @staticmethod
    def joints_option(f: Fields, choices: tuple[str, ...] = JOINT_SETS) -> str:
        """The ``joints`` option of a ``[[qp.rows]]`` table, one of ``choices``."""
        return f.str("joints", "actuated", choices=choices)

    def columns(self, ctx: RowContext) -> tuple[list[int], list[int]]:
        """``(columns into X, model joint indices)`` of this row's joints at this step."""
        return joint_columns(ctx, self.joints)
