"""ProxQP (proxsuite): proximal augmented Lagrangian, dense or sparse backend, warm-started.

Through qpsolvers it follows the problem's storage (dense in -> its dense backend, 2.4x
faster than the sparse one on a 32-variable dense QP) unless the ``backend="dense"|"sparse"``
option says otherwise; the warm start is passed as ``initvals``; status and iteration count
read from ``extras["info"]``. Through CasADi its settings go in ``{"proxqp": {...}}``.
"""

from __future__ import annotations

from hybrid_qp.control.solvers.qpsolvers_interface import status_from_info
from hybrid_qp.control.solvers.spec import Accuracy, BackendSpec

# Tight: eps_abs = 1e-12, eps_rel = 0 (its defaults miss the residual check on 3 of the 5
# closed-form QPs and on most control QPs). Measured: x to 8e-13 (qpsolvers) / 1e-8 (CasADi)
# on the closed-form QPs, to 6e-12 on the SILO4 control QPs; eps_abs = 1e-11 alone leaves
# 1e-7 through CasADi.
_TIGHT = {"eps_abs": 1e-12, "eps_rel": 0.0, "max_iter": 100_000}

# With ``primal_infeasibility_solving = true`` ProxQP solves the closest feasible problem and
# says so (``..._CLOSEST_PRIMAL_FEASIBLE``); on a feasible problem that is the problem itself,
# so the status counts as a success when the solution passes the primal-residual check.
# Measured on the 132 paper_circle QPs ProxQP called PRIMAL_INFEASIBLE (clarabel and piqp
# solve them; their tip-over rows have coefficients ~3e-3): sampled ones then solve to
# 1e-11 residual, x within 4e-9 of clarabel's.
QPSOLVERS = BackendSpec(
    name="proxqp", interface="qpsolvers", matrix_format="either", warm_start=True,
    read_status=status_from_info,
    verified_statuses=frozenset({"PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE"}),
    single_iteration_options={"max_iter": 1},
    accuracy=Accuracy(tight_options=dict(_TIGHT), x_tol=1e-10),
)

CASADI = BackendSpec(
    name="proxqp", interface="casadi", warm_start=True,
    default_options={"proxqp": {"verbose": False}},
    single_iteration_options={"proxqp": {"max_iter": 1}},
    accuracy=Accuracy(tight_options={"proxqp": dict(_TIGHT)}, x_tol=1e-6),
)
