"""The shipped backends: one module per backend, holding its spec for each interface.

Each module is named after the backend and defines ``QPSOLVERS`` and/or ``CASADI``, the
:class:`~hybrid_qp.control.solvers.spec.BackendSpec` of that backend behind each interface,
with the backend's own helpers (status readers, option-name checks, quirks) beside it.
:data:`SHIPPED` is the registration: the specs the registry registers at import, in this
order (which is the order of ``available_solvers()``). A new backend is one new module here
plus its entries in :data:`SHIPPED`.
"""

from __future__ import annotations

from hybrid_qp.control.solvers.backends import (
    clarabel,
    daqp,
    highs,
    hpipm,
    osqp,
    piqp,
    proxqp,
    qpoases,
    qrqp,
    quadprog,
)
from hybrid_qp.control.solvers.spec import BackendSpec

__all__ = ["CASADI_PLUGINS", "DIRECT_BACKENDS", "QPSOLVERS_BACKENDS", "SHIPPED"]

SHIPPED: tuple[BackendSpec, ...] = (
    osqp.QPSOLVERS,
    proxqp.QPSOLVERS,
    daqp.QPSOLVERS,
    quadprog.QPSOLVERS,
    clarabel.QPSOLVERS,
    piqp.QPSOLVERS,
    highs.QPSOLVERS,
    osqp.CASADI,
    proxqp.CASADI,
    qpoases.CASADI,
    daqp.CASADI,
    highs.CASADI,
    qrqp.CASADI,
    hpipm.CASADI,
    daqp.DIRECT,
)
"""Every shipped spec, registered as ``"<interface>:<name>"`` in this order."""

QPSOLVERS_BACKENDS = tuple(s.name for s in SHIPPED if s.interface == "qpsolvers")
"""Shipped qpsolvers backends (``"qpsolvers:<b>"``)."""

CASADI_PLUGINS = tuple(s.name for s in SHIPPED if s.interface == "casadi")
"""Shipped CasADi conic plugins (``"casadi:<p>"``)."""

DIRECT_BACKENDS = tuple(s.name for s in SHIPPED if s.interface == "direct")
"""Shipped backends called through their own API (``"direct:<b>"``)."""
