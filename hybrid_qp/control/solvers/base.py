"""The solver interface: :class:`QPSolver`, a configured backend that solves a QPProblem.

A new adapter subclasses :class:`QPSolver` and implements :meth:`QPSolver._solve` on a
validated problem; :meth:`QPSolver.solve` checks the arguments, times the call and decides
``found``: True only when the backend reports success *and* the primal residual
(``QPProblem.primal_residual``) is at most ``primal_tol`` (default
:data:`DEFAULT_PRIMAL_TOL`, absolute). First-order solvers (osqp's default
``eps_abs = 1e-3``) therefore need tighter tolerances to be "found" at the default.

Error policy:

* :class:`~hybrid_qp.exceptions.QPProblemError` (a ``ConfigError``): malformed problem
  data or warm start, naming the matrix.
* :class:`~hybrid_qp.exceptions.SolverError`: programming errors only -- options that are
  not a dict or that the backend rejects, options colliding with arguments of
  :meth:`QPSolver.solve`, a non-positive ``primal_tol``, or a non-QPProblem argument.
* Anything else -- infeasible, unbounded, iteration limit, non-convex ``P``, a backend
  exception while solving -- returns a :class:`QPSolution` with ``found=False`` and the
  status (:meth:`BackendResult.failure`); :meth:`QPSolver.solve` never raises for
  numerical failure.

Solver objects may keep state (caches, buffers) and are not thread-safe: use one per thread.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from hybrid_qp.control.solvers.problem import QPProblem, check_vector
from hybrid_qp.control.solvers.result import BackendResult, QPSolution
from hybrid_qp.exceptions import SolverError

__all__ = ["DEFAULT_PRIMAL_TOL", "QPSolver"]

DEFAULT_PRIMAL_TOL = 1e-6
"""Default absolute primal-residual tolerance for ``QPSolution.found``."""


class QPSolver(abc.ABC):
    """A configured QP backend. Subclass and implement :meth:`_solve` to add one.

    Args:
        name: Registry name, e.g. ``"qpsolvers:osqp"``.
        options: Backend options, passed through untouched (see the adapter).
        primal_tol: Absolute primal-residual tolerance for ``found``.
    """

    def __init__(self, name: str, options: Mapping[str, Any] | None = None,
                 primal_tol: float = DEFAULT_PRIMAL_TOL) -> None:
        if options is not None and not isinstance(options, Mapping):
            raise SolverError(name, f"options must be a dict, got {type(options).__name__}")
        if not (isinstance(primal_tol, (int, float)) and np.isfinite(primal_tol)
                and primal_tol > 0):
            raise SolverError(name, f"primal_tol must be a positive number, got {primal_tol!r}")
        self.name = name
        self.options: dict[str, Any] = dict(options or {})
        for key in self.options:
            if not isinstance(key, str):
                raise SolverError(name, f"option names must be strings, got {key!r}")
        self.primal_tol = float(primal_tol)
        self._found: np.ndarray | None = None  # the last found solution (a warm start)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, options={self.options!r})"

    def solve(self, problem: QPProblem, warm_start: np.ndarray | None = None) -> QPSolution:
        """Solve ``problem``; never raises for numerical failure (see the error policy above).

        Args:
            problem: The QP.
            warm_start: (n,) primal initial guess, or None.

        Returns:
            The solution; check ``found`` before using ``x``.

        Raises:
            QPProblemError: ``warm_start`` has the wrong shape or is not finite.
            SolverError: ``problem`` is not a QPProblem, or the backend rejected the options.
        """
        if not isinstance(problem, QPProblem):
            raise SolverError(self.name, f"expected a QPProblem, got {type(problem).__name__}")
        x0 = None
        if warm_start is not None:
            if warm_start is self._found and warm_start.shape == problem.q.shape:
                x0 = warm_start  # this solver's last found solution: checked already
            else:
                x0 = check_vector("warm_start", warm_start, problem.n)
        t0 = time.perf_counter()
        res = self._solve(problem, x0)
        return self._finish(problem, res, time.perf_counter() - t0)

    def _primal_residual(self, problem: QPProblem, x: np.ndarray) -> float:
        """``problem.primal_residual(x)`` (an adapter may compute it from its own stacked
        copy of the data: the same maximum)."""
        return problem.primal_residual(x)

    def _finish(self, problem: QPProblem, res: BackendResult, elapsed: float) -> QPSolution:
        """The solution of ``problem`` from the backend's result ``res`` (``elapsed`` [s] in
        the backend call): ``found`` when the backend succeeded and the primal residual of
        ``res.x`` on ``problem`` is within ``primal_tol``."""
        n = problem.n
        x = res.x
        if not (type(x) is np.ndarray and x.dtype == np.float64 and x.shape == (n,)):
            x = None if x is None else np.asarray(x, dtype=float).reshape(-1)
            if x is None or x.shape != (n,):
                x = np.full(n, np.nan)
        r = self._primal_residual(problem, x)
        found = bool(res.success) and r <= self.primal_tol
        if found:
            self._found = x  # finite (its residual is), float64, (n,)
        res.extras.setdefault("backend_success", bool(res.success))
        return QPSolution(x=x, found=found, status=res.status, solver=self.name,
                          iterations=res.iterations, solve_time=elapsed - res.build_time,
                          build_time=res.build_time, primal_residual=r, duals=res.duals,
                          extras=res.extras)

    @abc.abstractmethod
    def _solve(self, problem: QPProblem, warm_start: np.ndarray | None) -> BackendResult:
        """Run the backend on a validated problem and (n,) warm start or None."""
