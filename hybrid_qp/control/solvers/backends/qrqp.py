"""qrqp: CasADi's own active-set QP solver (sparse QR); through CasADi only.

Its header, iteration and info prints are off by default; its options are top-level
(``max_iter``, ``print_iter``, ...), not nested in a plugin dict.
"""

from __future__ import annotations

from hybrid_qp.control.solvers.spec import BackendSpec

CASADI = BackendSpec(
    name="qrqp", interface="casadi", warm_start=True,
    default_options={"print_header": False, "print_iter": False, "print_info": False},
    single_iteration_options={"max_iter": 1},
)
