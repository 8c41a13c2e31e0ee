"""quadprog: Goldfarb-Idnani dual active-set method, dense matrices only, no warm start.

Through qpsolvers only. It has no iteration-limit option; its iteration count reads from
``extras["iterations"]`` and a failure is ``"no solution"``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hybrid_qp.control.solvers.qpsolvers_interface import generic_status
from hybrid_qp.control.solvers.spec import BackendSpec


def read_status(sol: Any) -> tuple[str, int | None]:
    """``"solved"``/``"no solution"`` and the first entry of ``extras["iterations"]``."""
    status, _ = generic_status(sol)
    it = sol.extras.get("iterations")
    return (status if sol.found else "no solution"), (
        None if it is None else int(np.asarray(it).reshape(-1)[0]))


QPSOLVERS = BackendSpec(
    name="quadprog", interface="qpsolvers", matrix_format="dense", read_status=read_status,
)
