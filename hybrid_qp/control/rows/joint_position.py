"""Row ``joint_position``: one step keeps each joint of a set within its position limits.

``lower + margin <= q + dt X_j <= upper - margin``, as bounds on the rate ``X_j``::

    (lower + margin - q) / dt  <=  X_j  <=  (upper - margin - q) / dt

When the margins leave an empty range (``2 margin > upper - lower``) the rate is held at the
bound on the side of the measured ``q`` (below ``lower + margin``: the upper one). Listed
after ``joint_velocity``, a joint already beyond a limit moves back at its velocity limit
(bound rows stack with priority to the earlier row: :mod:`~hybrid_qp.control.rows.base`).

Options: ``joints = "actuated" | "passive"`` (a wheel has no position limit), ``margin``
[rad or m] in [0, MAX_LIMIT_MARGIN = 1].
Parameters: ``q``, ``lower``, ``upper`` (n, 1) [rad or m] of the bounded joints, ``dt`` (1, 1)
the control period [s].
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

__all__ = ["MAX_LIMIT_MARGIN", "JointPositionRow"]

MAX_LIMIT_MARGIN = 1.0
"""Largest margin [rad or m] inside the position limits (57 deg, 1 m)."""


@dataclass(frozen=True)
class JointPositionRow(JointSetRow):
    """Bounds on ``X[columns]`` that keep ``q + dt X`` within the (margin-shrunk) limits."""

    margin: float = 0.0

    @classmethod
    def from_options(cls, f: Fields) -> JointPositionRow:
        return cls(joints=cls.joints_option(f, ("actuated", "passive")),
                   margin=f.float("margin", 0.0, min=0.0, max=MAX_LIMIT_MARGIN,
                                  unit="rad or m"))

    def numeric(self, ctx: RowContext) -> RowStep:
        cols, joints = self.columns(ctx)
        n = len(cols)
        m = ctx.model
        layout = RowLayout(n, (("q", (n, 1)), ("lower", (n, 1)), ("upper", (n, 1)),
                               ("dt", (1, 1))), tuple(cols))
        values = {"q": ctx.problem.qj[joints], "lower": m.lower[joints],
                  "upper": m.upper[joints], "dt": np.array([ctx.problem.dt])}
        return RowStep(layout, values, [m.joint_names[j] for j in joints])

    def parameters(self, ctx: RowContext, sym: RowSymbols, step: RowStep
                   ) -> Mapping[str, ca.SX | np.ndarray]:
        _, joints = self.columns(ctx)
        return {"q": sym.qj[joints], "lower": step.values["lower"].reshape(-1, 1),
                "upper": step.values["upper"].reshape(-1, 1), "dt": sym.dt}

    def symbolic(self, X: ca.SX, p: Mapping[str, ca.SX], layout: RowLayout) -> Bounds:
        q, dt = p["q"], p["dt"]
        lo = (p["lower"] + self.margin - q) / dt
        hi = (p["upper"] - self.margin - q) / dt
        below = q < p["lower"] + self.margin
        empty = lo > hi
        return Bounds(layout.columns,
                      ca.if_else(ca.logic_and(empty, below), hi, lo),
                      ca.if_else(ca.logic_and(empty, ca.logic_not(below)), lo, hi))


register_row("joint_position", JointPositionRow)
