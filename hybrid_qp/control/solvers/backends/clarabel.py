"""Clarabel: interior-point method, sparse CSC matrices only, no warm start.

Through qpsolvers only (CasADi 3.8 has no clarabel conic plugin). Its status reads from
``extras["status"]``; it reports no iteration count there.
"""

from __future__ import annotations

from typing import Any

from hybrid_qp.control.solvers.qpsolvers_interface import enum_name, generic_status
from hybrid_qp.control.solvers.spec import Accuracy, BackendSpec


def read_status(sol: Any) -> tuple[str, int | None]:
    """The name of ``extras["status"]`` (``"solved"``/``"failed"`` without one)."""
    if "status" in sol.extras:
        return enum_name(sol.extras["status"]), None
    return generic_status(sol)


QPSOLVERS = BackendSpec(
    name="clarabel", interface="qpsolvers", matrix_format="sparse", read_status=read_status,
    single_iteration_options={"max_iter": 1},
    # Tight: gap and feasibility tolerances at 1e-12 (defaults 1e-8): x to 9e-14 on the
    # closed-form QPs (defaults: 9e-10) and to 1e-14 on the SILO4 control QPs (measured).
    accuracy=Accuracy(tight_options={"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12,
                                     "tol_feas": 1e-12}, x_tol=1e-11),
)
