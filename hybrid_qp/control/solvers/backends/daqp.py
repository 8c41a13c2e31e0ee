"""DAQP: dual active-set method, dense matrices only, warm-started.

Through qpsolvers it is given dense matrices and the warm start as ``initvals``; qpsolvers
reports no status for it (``"solved"``/``"failed"``). Through CasADi its integer exit flags
are named (:data:`EXIT_FLAGS`) and its settings go in ``{"daqp": {...}}``. Directly
(``"direct:daqp"``, :mod:`hybrid_qp.control.solvers.direct_interface`) it gets the same
stacked data without the qpsolvers layer, the exit flags named the same way, its settings as
keywords. An active-set
method ends on an exact KKT solve of the final active set: no tolerance to tighten.
"""

from __future__ import annotations

from hybrid_qp.control.solvers.spec import BackendSpec

EXIT_FLAGS = {2: "EXIT_SOFT_OPTIMAL", 1: "EXIT_OPTIMAL", -1: "EXIT_INFEASIBLE",
              -2: "EXIT_CYCLE", -3: "EXIT_UNBOUNDED", -4: "EXIT_ITERLIMIT",
              -5: "EXIT_NONCONVEX", -6: "EXIT_OVERDETERMINED_INITIAL"}
"""DAQP's exit flags (``daqp/include/constants.h``)."""

QPSOLVERS = BackendSpec(
    name="daqp", interface="qpsolvers", matrix_format="dense", warm_start=True,
    single_iteration_options={"iter_limit": 1},
)

CASADI = BackendSpec(
    name="daqp", interface="casadi", warm_start=True, status_map=EXIT_FLAGS,
    single_iteration_options={"daqp": {"iter_limit": 1}},
)

DIRECT = BackendSpec(
    name="daqp", interface="direct", matrix_format="dense", warm_start=True,
    single_iteration_options={"iter_limit": 1},
)
