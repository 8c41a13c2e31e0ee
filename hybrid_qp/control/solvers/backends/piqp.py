"""PIQP: proximal interior-point method, dense or sparse backend, no warm start.

Through qpsolvers only. It follows the problem's storage (dense in -> its dense backend, 5x
faster than the sparse one on a 32-variable dense QP) unless the ``backend="dense"|"sparse"``
option says otherwise. It silently ignores unknown settings, so their names are checked
when the solver is created (:func:`option_names`). Status and iteration count read from
``extras["info"]``.
"""

from __future__ import annotations

from hybrid_qp.control.solvers.qpsolvers_interface import status_from_info
from hybrid_qp.control.solvers.spec import Accuracy, BackendSpec


def option_names() -> frozenset[str]:
    """PIQP's settings, plus qpsolvers' ``backend`` and ``verbose``."""
    import piqp

    return frozenset(a for a in dir(piqp.DenseSolver().settings) if not a.startswith("_")
                     ) | {"backend", "verbose"}


QPSOLVERS = BackendSpec(
    name="piqp", interface="qpsolvers", matrix_format="either", read_status=status_from_info,
    option_names=option_names,
    single_iteration_options={"max_iter": 1},
    # Tight: eps = 1e-11: x to 2e-9 on the closed-form QPs (defaults: 1e-8) and to 2e-13
    # on the SILO4 control QPs (measured).
    accuracy=Accuracy(tight_options={"eps_abs": 1e-11, "eps_rel": 1e-11}, x_tol=1e-7),
)
