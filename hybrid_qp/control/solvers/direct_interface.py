"""The direct adapter: a backend's own Python API, no qpsolvers or CasADi layer in between.

Registered as ``"direct:<backend>"``. What the qpsolvers adapter costs per call on this
project's small dense QPs (a ``qpsolvers.Problem``, its checks, stacking the constraint
matrix anew; ~60 us of a ~35 us solve, measured in ``benchmarks/step_time.py``) is done here
once per problem shape: the stacked constraint matrix, its bounds and the constraint senses
live in arrays reused while the shape stays (an active-set QP of the controller keeps its
shape within a mode/phase). The numbers the backend sees are the same as through qpsolvers.

Backends (:data:`DIRECT_BACKENDS`):

* ``daqp``: ``daqp.solve(H, f, A, bupper, blower, sense)`` with the variable bounds as
  DAQP's simple bounds (the first ``n`` entries of ``bupper``/``blower``), then ``G x <= h``
  (``blower = -1e30``), then ``A x = b`` (``sense = 5``: equality), the layout and values
  qpsolvers uses (infinite variable bounds passed as they are); the warm start as
  ``primal_start``; the exit flag named as in
  :data:`hybrid_qp.control.solvers.backends.daqp.EXIT_FLAGS`; options are DAQP settings
  (keywords of ``daqp.solve``), unknown names rejected when the solver is created.

  :meth:`DirectSolver.solve_condensed` solves a step's condensed QP instead
  (:mod:`hybrid_qp.control.solvers.condensed`: no equality rows, the bounds and rows of the
  full QP as double-sided general rows), warm-started at ``Z' (w0 - w_p)``, and reports the
  solution ``w = w_p + Z xi`` of the full QP, its ``found`` judged on the full QP as any
  solve's (its duals are not mapped back: ``duals`` is None).
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as spa

from hybrid_qp.control.solvers.backends.daqp import EXIT_FLAGS
from hybrid_qp.control.solvers.base import DEFAULT_PRIMAL_TOL, QPSolver
from hybrid_qp.control.solvers.condensed import CondensedQP
from hybrid_qp.control.solvers.problem import QPProblem
from hybrid_qp.control.solvers.result import BackendResult, QPDuals, QPSolution
from hybrid_qp.control.solvers.spec import BackendSpec
from hybrid_qp.exceptions import SolverError

__all__ = ["DIRECT_BACKENDS", "DirectSolver"]

DIRECT_BACKENDS = ("daqp",)
"""Backends the direct adapter can call."""

_INF = 1e30  # DAQP's "no bound"
_EQUALITY = 5  # DAQP's sense flag of an equality row (IMMUTABLE | ACTIVE)


def _daqp_option_names() -> frozenset[str]:
    import daqp

    return frozenset(inspect.signature(daqp.solve).parameters)


_RESERVED = frozenset({"H", "f", "A", "bupper", "blower", "sense", "primal_start"})


class DirectSolver(QPSolver):
    """A backend called through its own API (module docstring).

    Args:
        name: Registry name.
        options: Backend settings (keywords of the backend's solve call).
        primal_tol: Absolute primal-residual tolerance for ``found``.
        spec: The backend's spec (``interface == "direct"``).

    Raises:
        SolverError: an option the backend does not know, or one hybrid_qp sets itself.
    """

    def __init__(self, name: str, options: Mapping[str, Any] | None = None,
                 primal_tol: float = DEFAULT_PRIMAL_TOL, *, spec: BackendSpec) -> None:
        super().__init__(name, options, primal_tol)
        self.spec = spec
        if spec.name not in DIRECT_BACKENDS:
            raise SolverError(name, f"no direct adapter for {spec.name!r}; direct backends: "
                                    + ", ".join(DIRECT_BACKENDS))
        clash = _RESERVED & set(self.options)
        if clash:
            raise SolverError(name, f"option(s) {sorted(clash)} are set by hybrid_qp")
        unknown = sorted(set(self.options) - (_daqp_option_names() - _RESERVED))
        if unknown:
            raise SolverError(name, f"unknown option(s) {unknown} for daqp")
        import daqp

        self._solve_fn = daqp.solve
        self._kwargs = {**dict(spec.default_options), **self.options}
        self._shape: tuple[int, int, int] | None = None
        self._sense_c = np.zeros(0, dtype=np.intc)  # the condensed QP's: all inequalities

    @staticmethod
    def is_available(spec: BackendSpec) -> bool:
        """The backend's Python package imports."""
        if spec.name != "daqp":
            return False
        import daqp  # noqa: F401

        return True

    def _buffers(self, n: int, m_in: int, m_eq: int) -> None:
        if self._shape == (n, m_in, m_eq):
            return
        m = m_in + m_eq
        self._A = np.zeros((m, n))
        self._bu = np.empty(n + m)
        self._bl = np.empty(n + m)
        self._sense = np.zeros(n + m, dtype=np.intc)
        self._sense[n + m_in:] = _EQUALITY
        self._bl[n:] = -_INF  # as qpsolvers: DAQP reads an equality row's bupper
        self._shape = (n, m_in, m_eq)

    def _solve(self, problem: QPProblem, warm_start: np.ndarray | None) -> BackendResult:
        P, G, A = (M.toarray() if spa.issparse(M) else M  # DAQP is dense
                   for M in (problem.P, problem.G, problem.A))
        n, m_in, m_eq = problem.n, problem.n_ineq, problem.n_eq
        self._buffers(n, m_in, m_eq)
        lb = problem.lb if problem.lb is not None else np.full(n, -np.inf)
        ub = problem.ub if problem.ub is not None else np.full(n, np.inf)
        self._bu[:n] = ub
        self._bl[:n] = lb
        if m_in:
            self._A[:m_in] = G
            self._bu[n:n + m_in] = problem.h
        if m_eq:
            self._A[m_in:] = A
            self._bu[n + m_in:] = problem.b
        try:
            x, _, flag, info = self._solve_fn(P, problem.q, self._A, self._bu, self._bl,
                                              self._sense, primal_start=warm_start,
                                              **self._kwargs)
        except (TypeError, AttributeError) as exc:
            raise SolverError(self.name, f"backend rejected the call: {exc}") from exc
        except Exception as exc:  # numerical/problem failure inside the backend
            return BackendResult.failure(
                exc, warm_start="none" if warm_start is None else "passed")
        status = EXIT_FLAGS.get(int(flag), f"exit flag {int(flag)}")
        success = int(flag) > 0
        duals = None
        if success:
            lam = np.asarray(info["lam"], dtype=float)
            duals = QPDuals(y=lam[n + m_in:] if problem.A is not None else None,
                            z=lam[n:n + m_in] if problem.G is not None else None,
                            z_box=lam[:n] if (problem.lb is not None or problem.ub is not None)
                            else None)
        return BackendResult(x=np.asarray(x, dtype=float) if success else None,
                             success=success, status=status,
                             iterations=int(info.get("iterations", 0)) if info else None,
                             duals=duals, extras={
                                 "exit_flag": int(flag),
                                 "warm_start": "none" if warm_start is None else "passed"})

    def solve_condensed(self, problem: QPProblem, cond: CondensedQP,
                        warm_start: np.ndarray | None = None) -> QPSolution:
        """Solve ``problem`` through its condensed QP ``cond`` (module docstring).

        Args:
            problem: The full QP (trusted: built by the controller), for the residual check.
            cond: Its condensed QP; warm_start: (n,) full-space initial guess, or None.
        """
        t0 = time.perf_counter()
        r = cond.A.shape[0]
        if self._sense_c.shape[0] != r:
            self._sense_c = np.zeros(r, dtype=np.intc)
        xi0 = None if warm_start is None else cond.reduce(warm_start)
        try:
            xi, _, flag, info = self._solve_fn(cond.H, cond.f, cond.A, cond.upper, cond.lower,
                                               self._sense_c, primal_start=xi0,
                                               **self._kwargs)
        except (TypeError, AttributeError) as exc:
            raise SolverError(self.name, f"backend rejected the call: {exc}") from exc
        except Exception as exc:  # numerical/problem failure inside the backend
            res = BackendResult.failure(
                exc, warm_start="none" if warm_start is None else "passed", condensed=True)
            return self._finish(problem, res, time.perf_counter() - t0)
        flag = int(flag)
        success = flag > 0
        res = BackendResult(x=cond.expand(np.asarray(xi, dtype=float)) if success else None,
                            success=success, status=EXIT_FLAGS.get(flag, f"exit flag {flag}"),
                            iterations=int(info.get("iterations", 0)) if info else None,
                            extras={"exit_flag": flag, "condensed": True,
                                    "warm_start": "none" if warm_start is None else "passed"})
        return self._finish(problem, res, time.perf_counter() - t0)
