"""What a solve returns: multipliers, the adapter's raw result, the caller's solution.

An adapter returns a :class:`BackendResult` (the backend's own success flag and status);
``QPSolver.solve`` turns it into a :class:`QPSolution`, whose ``found`` adds the residual
check. Multipliers follow qpsolvers: at a KKT point ``P x + q + A'y + G'z + z_box = 0`` with
``z >= 0``; ``z_box[i] < 0`` when the lower bound of ``x[i]`` is active, ``> 0`` when the upper
one is. Times are wall-clock seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["BackendResult", "QPDuals", "QPSolution"]


@dataclass
class QPDuals:
    """Lagrange multipliers in the qpsolvers convention (``P x + q + A'y + G'z + z_box = 0``).

    Attributes:
        y: (m_eq,) equality multipliers, or None (no equalities or not given by the backend).
        z: (m_in,) inequality multipliers (>= 0), or None.
        z_box: (n,) bound multipliers (< 0 at an active lower bound, > 0 at an upper one), or
            None.
    """

    y: np.ndarray | None = None
    z: np.ndarray | None = None
    z_box: np.ndarray | None = None


@dataclass
class QPSolution:
    """Result of ``QPSolver.solve``.

    Attributes:
        x: (n,) primal solution; NaN-filled when the backend returned none. Meaningful only
            when ``found``.
        found: Backend reported success and ``primal_residual <= primal_tol``.
        status: Status string from the backend (e.g. ``"solved"``, ``"PROXQP_SOLVED"``,
            ``"Successful return."``); backends that report no status through qpsolvers
            (daqp, highs) give ``"solved"``/``"failed"``; a backend exception gives
            ``"exception: <type>: <message>"``.
        solver: Registry name of the solver.
        iterations: Iteration count reported by the backend, or None.
        solve_time: Wall time of this call minus ``build_time`` [s].
        build_time: One-off setup paid in this call [s]: CasADi conic creation when a new
            problem structure is seen, 0.0 otherwise and for qpsolvers backends.
        primal_residual: ``QPProblem.primal_residual`` of ``x`` (inf when none).
        duals: Multipliers when the backend gives them, else None.
        extras: Backend-specific details (status objects, warnings, stats, ...).
    """

    x: np.ndarray
    found: bool
    status: str
    solver: str
    iterations: int | None
    solve_time: float
    build_time: float
    primal_residual: float
    duals: QPDuals | None = None
    extras: dict[str, Any] = field(default_factory=dict)


@dataclass
class BackendResult:
    """What an adapter's ``QPSolver._solve`` returns; ``QPSolver.solve`` adds the rest.

    Attributes:
        x: (n,) primal solution or None.
        success: The backend's own success flag.
        status: The backend's status string.
        iterations: Iteration count or None.
        build_time: One-off setup time spent in this call [s].
        duals: Multipliers or None.
        extras: Backend-specific details.
    """

    x: np.ndarray | None
    success: bool
    status: str
    iterations: int | None = None
    build_time: float = 0.0
    duals: QPDuals | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def failure(cls, exc: Exception, **extras: Any) -> BackendResult:
        """A failed solve caused by ``exc`` raised inside the backend (kept in extras)."""
        return cls(x=None, success=False, status=f"exception: {type(exc).__name__}: {exc}",
                   extras={"exception": exc, **extras})
