"""OSQP: ADMM (first-order), sparse CSC matrices only, warm-started.

Through qpsolvers it is given CSC matrices (converted once per problem) and the warm start as
``initvals``; its status and iteration count read from ``extras["info"]``. Its default
``eps_abs = eps_rel = 1e-3`` stops early by design: a formulation using it tightens them so
that residuals pass ``primal_tol`` (1e-6). Through CasADi its settings go in
``{"osqp": {...}}``.
"""

from __future__ import annotations

from hybrid_qp.control.solvers.qpsolvers_interface import status_from_info
from hybrid_qp.control.solvers.spec import Accuracy, BackendSpec

# Tight: x to 6e-12 on the closed-form QPs and to 1e-14 on the SILO4 control QPs
# (measured; the default eps = 1e-3 leaves errors of 1e-2, eps = 1e-10 of 1e-10). The
# polish step adds nothing there (and prints "Polishing not needed" from C when no
# inequality is active): it is left off.
_TIGHT = {"eps_abs": 1e-11, "eps_rel": 1e-11, "max_iter": 200_000}

QPSOLVERS = BackendSpec(
    name="osqp", interface="qpsolvers", matrix_format="sparse", warm_start=True,
    read_status=status_from_info,
    single_iteration_options={"max_iter": 1},
    accuracy=Accuracy(tight_options=dict(_TIGHT), x_tol=1e-9),
)

CASADI = BackendSpec(
    name="osqp", interface="casadi", warm_start=True,
    default_options={"osqp": {"verbose": False}},
    single_iteration_options={"osqp": {"max_iter": 1}},
    accuracy=Accuracy(tight_options={"osqp": dict(_TIGHT)}, x_tol=1e-9),
)
