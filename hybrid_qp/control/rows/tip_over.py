"""Row ``tip_over``: the linearised tip-over measures of the next step stay above a floor.

With ``lambda`` (m,) the per-edge measures of the support polygon of the legs in contact
(:mod:`hybrid_qp.stability`) and ``d lambda / dt = D_X X + D_Y Y_cmd``
(:func:`~hybrid_qp.control.objective.evaluate_objective`)::

    lambda + dt (D_X X + D_Y Y_cmd) >= target,
    target = lambda_min                                       where lambda >= lambda_min
             lambda + recovery dt (lambda_min - lambda)        elsewhere

(an edge already below ``lambda_min`` recovers at the rate ``recovery`` instead of demanding
a jump, so the rows stay feasible), as ``G X <= h``: ``-dt D_X X <= lambda - target + dt D_Y
Y_cmd``. Inactive (no rows) with fewer than three legs in contact: no support polygon.

Options: ``lambda_min`` in [-1, 1], ``recovery`` [1/s] in [0, MAX_RECOVERY = 1e3].
Parameters: ``lam`` (m, 1), ``D_X`` (m, n_X), ``dlam_Y`` (m, 1) ``= D_Y Y_cmd`` [1/s],
``dt`` (1, 1) [s]. Rows are named ``tip_over:edge<k>`` (support order).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hybrid_qp.config import Fields
from hybrid_qp.control.rows.base import (
    ConstraintRow,
    Inequality,
    RowContext,
    RowLayout,
    RowStep,
    RowSymbols,
    register_row,
)

__all__ = ["MAX_RECOVERY", "TipOverRow"]

MAX_RECOVERY = 1e3
"""Largest recovery rate [1/s] of an edge below ``lambda_min``."""


@dataclass(frozen=True)
class TipOverRow(ConstraintRow):
    """``lambda_i(t + dt) >= lambda_min`` linearised, per edge of the support polygon."""

    lambda_min: float = 0.02
    recovery: float = 2.0

    @classmethod
    def from_options(cls, f: Fields) -> TipOverRow:
        return cls(lambda_min=f.float("lambda_min", 0.02, min=-1.0, max=1.0),
                   recovery=f.float("recovery", 2.0, min=0.0, max=MAX_RECOVERY, unit="1/s"))

    def numeric(self, ctx: RowContext) -> RowStep:
        obj = ctx.objective
        if obj.lambdas.size < 3:
            return RowStep(RowLayout(0), {}, [])
        part = ctx.problem.system.part
        m, n_X = obj.lambdas.size, part.n_a + part.n_u
        layout = RowLayout(m, (("lam", (m, 1)), ("D_X", (m, n_X)), ("dlam_Y", (m, 1)),
                               ("dt", (1, 1))))
        values = {"lam": obj.lambdas, "D_X": obj.D_z[:, part.X],
                  "dlam_Y": obj.D_z[:, part.Y] @ ctx.Y_cmd, "dt": np.array([ctx.problem.dt])}
        return RowStep(layout, values, [f"tip_over:edge{k}" for k in range(m)])

    def parameters(self, ctx: RowContext, sym: RowSymbols, step: RowStep
                   ) -> Mapping[str, ca.SX]:
        assert sym.lambdas is not None and sym.D_z is not None  # active: a support polygon
        X, Y = [int(i) for i in sym.X], [int(i) for i in sym.Y]
        return {"lam": sym.lambdas, "D_X": sym.D_z[:, X], "dlam_Y": sym.D_z[:, Y] @ sym.Y_cmd,
                "dt": sym.dt}

    def symbolic(self, X: ca.SX, p: Mapping[str, ca.SX], layout: RowLayout) -> Inequality:
        lam, dt = p["lam"], p["dt"]
        target = ca.if_else(lam >= self.lambda_min, self.lambda_min,
                            lam + self.recovery * dt * (self.lambda_min - lam))
        return Inequality(ca.mtimes(-dt * p["D_X"], X), lam - target + dt * p["dlam_Y"])


register_row("tip_over", TipOverRow)
