"""Injected solver faults (scenario ``[faults.solver]``): a solver that fails, returns NaN,
or hits its iteration limit on a random fraction of the control steps.

The fault goes through the controller's fault hook (:meth:`Controller.set_fault
<hybrid_qp.control.base.Controller.set_fault>`), called once at each of its solve points, so
that the controller realises it where its real solver would fail and its own failure
handling (status, documented fallback) is what gets exercised:

* QP formulations: the backend's result is replaced by a
  :class:`~hybrid_qp.control.solvers.QPSolution` with ``found=False`` and status
  ``injected:fail`` / ``injected:max_iter``, or ``found=True`` with a NaN solution
  (``injected:nan``), which the controller must catch.
* The pinv formulation: its pseudo-inverse solve returns NaN (``nan``) or raises
  ``numpy.linalg.LinAlgError`` (``fail``, ``max_iter``).

One uniform draw of the scenario's fault generator per solve decides whether that solve
fails (probability ``rate``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hybrid_qp.control.base import FAULT_KINDS, Controller
from hybrid_qp.exceptions import HybridQPError
from hybrid_qp.sim.scenario import FaultConfig

__all__ = ["SolverFault", "inject_solver_faults"]


@dataclass
class SolverFault:
    """The fault hook: with probability ``rate`` per call, the fault ``kind``.

    Attributes:
        rate: Probability of a fault per solve.
        kind: ``fail``, ``nan`` or ``max_iter``.
        rng: The scenario's fault generator (one draw per call).
        injected: Number of faults injected so far.
    """

    rate: float
    kind: str
    rng: np.random.Generator
    injected: int = 0

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise HybridQPError(f"unknown solver fault kind {self.kind!r}; expected one of: "
                                + ", ".join(FAULT_KINDS))

    def __call__(self) -> str | None:
        if self.rng.random() >= self.rate:
            return None
        self.injected += 1
        return self.kind


def inject_solver_faults(controller: Controller, faults: FaultConfig,
                         rng: np.random.Generator) -> Controller:
    """Install the scenario's solver fault on ``controller`` (in place); returns it."""
    if faults.solver_rate > 0.0:
        controller.set_fault(SolverFault(faults.solver_rate, faults.solver_kind, rng))
    return controller
