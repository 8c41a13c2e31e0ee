"""The direct adapter: a backend's own Python API, no qpsolvers or CasADi layer in between.

Registered as ``"direct:<backend>"``. What the qpsolvers adapter costs per call on this
project's small dense QPs (a ``qpsolvers.Problem``, its checks, stacking the constraint
matrix anew; ~60 us of a ~35 us solve, measured in ``benchmarks/step_time.py``) is done here
once per problem shape: the stacked constraint matrix, its bounds and the constraint senses
live in arrays reused while the shape stays (an active-set QP of the controller keeps its
shape within a mode/phase). The numbers the backend sees are the same as through qpsolvers.

Backends (:data:`DIRECT_BACKENDS`):

* ``daqp``: DAQP's ``Model`` on the stacked data of
  :mod:`hybrid_qp.control.solvers.stacked`: the variable bounds as DAQP's simple bounds
  (the first ``n`` entries of ``bupper``/``blower``), then ``A x = b`` (``sense = 5``:
  equality), then ``G x <= h`` (``blower = -1e30``), the values qpsolvers passes (infinite
  variable bounds as they are); a compiled QP step hands over its data already stacked
  (no copy), a Python-built problem is copied into buffers kept per shape; the exit flag
  named as in
  :data:`hybrid_qp.control.solvers.backends.daqp.EXIT_FLAGS`; options are DAQP settings
  (keywords of ``daqp.solve``), unknown names rejected when the solver is created.

  **Hot start.** One ``daqp.Model`` (DAQP's reusable workspace) per problem shape. A solve
  whose warm start is the solution array this solver last returned for that shape (the
  same object: what the controller passes back, the previous step's solution of the same
  mode/phase) updates the model's data (``Model.update``: the new ``H, f, A`` and bounds)
  and re-solves from the model's final active set. Any other solve (no warm start, another
  warm start, a new shape, the previous solve failed), and a hot start that does not end
  optimal, is ``daqp.solve`` from scratch with the warm start as ``primal_start``: a
  failure's status is always the one a solve from scratch reports (entered from a feasible
  problem's active set, an infeasible one can end ``EXIT_CYCLE``, and a model set up with a
  warm start skips DAQP's automatic equality reduction, which decides ``EXIT_INFEASIBLE``);
  after it succeeds, a workspace is set up at its solution for the next hot start. Both end
  on an exact KKT solve of their final active set (the same solution to round-off); the hot
  start skips the active-set search (one iteration on 99 % of short_bump's steps).

  :meth:`DirectSolver.solve_condensed` solves a step's condensed QP instead
  (:mod:`hybrid_qp.control.solvers.condensed`: no equality rows, the bounds and rows of the
  full QP as double-sided general rows), warm-started at ``Z' (w0 - w_p)``, and reports the
  solution ``w = w_p + Z xi`` of the full QP, its ``found`` judged on the full QP as any
  solve's (its duals are not mapped back: ``duals`` is None).
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as spa

from hybrid_qp.control.solvers.backends.daqp import EXIT_FLAGS
from hybrid_qp.control.solvers.base import DEFAULT_PRIMAL_TOL, QPSolver
from hybrid_qp.control.solvers.condensed import CondensedQP
from hybrid_qp.control.solvers.problem import QPProblem
from hybrid_qp.control.solvers.result import BackendResult, QPDuals, QPSolution
from hybrid_qp.control.solvers.spec import BackendSpec
from hybrid_qp.control.solvers.stacked import STACKED_INF, StackedQP, stacked_of
from hybrid_qp.exceptions import SolverError

__all__ = ["DIRECT_BACKENDS", "DirectSolver"]

DIRECT_BACKENDS = ("daqp",)
"""Backends the direct adapter can call."""

_EQUALITY = 5  # DAQP's sense flag of an equality row (IMMUTABLE | ACTIVE)


def _daqp_option_names() -> frozenset[str]:
    import daqp

    return frozenset(inspect.signature(daqp.solve).parameters)


_RESERVED = frozenset({"H", "f", "A", "bupper", "blower", "sense", "primal_start"})


@dataclass
class _Hot:
    """A DAQP workspace and the solution it last returned (module docstring: hot start)."""

    model: Any
    x: np.ndarray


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
        self._model_type = daqp.Model
        settings = frozenset(daqp.Model().settings)
        # settings go to Model.settings, the rest (break_points, is_avi, dual_start) to setup
        self._settings = {k: v for k, v in self._kwargs.items() if k in settings}
        self._setup_kw = {k: v for k, v in self._kwargs.items() if k not in settings}
        self._hot: dict[tuple[int, int, int], _Hot] = {}
        self._buf: StackedQP | None = None  # a Python-built problem's stacked copy
        self._last: tuple[QPProblem, StackedQP] | None = None
        self._senses: dict[tuple[int, int, int], np.ndarray] = {}
        self._sense_c = np.zeros(0, dtype=np.intc)  # the condensed QP's: all inequalities

    @staticmethod
    def is_available(spec: BackendSpec) -> bool:
        """The backend's Python package imports."""
        if spec.name != "daqp":
            return False
        import daqp  # noqa: F401

        return True

    def _stack(self, problem: QPProblem) -> StackedQP:
        """``problem``'s stacked form: the one its maker attached, else its data copied into
        this solver's buffers (reused while the shape stays; equality rows first)."""
        st = stacked_of(problem)
        if st is not None:
            return st
        P, G, A = problem.P, problem.G, problem.A
        P, G, A = (M.toarray() if spa.issparse(M) else M  # DAQP is dense
                   for M in (P, G, A))
        n = P.shape[0]
        m_in = 0 if G is None else G.shape[0]
        m_eq = 0 if A is None else A.shape[0]
        buf = self._buf
        if buf is None or (buf.n, buf.m_eq, buf.C.shape[0] - buf.m_eq) != (n, m_eq, m_in):
            N = n + m_eq + m_in
            lower = np.empty(N)
            lower[n:] = -STACKED_INF
            lower_res = np.empty(N)
            lower_res[n + m_eq:] = -np.inf
            buf = self._buf = StackedQP(np.empty((n, n)), np.empty(n),
                                        np.zeros((m_eq + m_in, n)), np.empty(N), lower,
                                        lower_res, m_eq)
        buf.H[:] = P
        buf.f[:] = problem.q
        buf.upper[:n] = problem.ub if problem.ub is not None else np.inf
        buf.lower[:n] = problem.lb if problem.lb is not None else -np.inf
        buf.lower_res[:n] = buf.lower[:n]
        if m_eq:
            buf.C[:m_eq] = A
            buf.upper[n:n + m_eq] = problem.b
            buf.lower_res[n:n + m_eq] = problem.b
        if m_in:
            buf.C[m_eq:] = G
            buf.upper[n + m_eq:] = problem.h
        self._last = (problem, buf)
        return buf

    def _sense_of(self, n: int, m_eq: int, m_in: int) -> np.ndarray:
        """DAQP's constraint senses of a stacked shape (equality rows flagged)."""
        key = (n, m_eq, m_in)
        sense = self._senses.get(key)
        if sense is None:
            sense = np.zeros(n + m_eq + m_in, dtype=np.intc)
            sense[n:n + m_eq] = _EQUALITY
            self._senses[key] = sense
        return sense

    def _primal_residual(self, problem: QPProblem, x: np.ndarray) -> float:
        """``problem.primal_residual(x)``, from its stacked form when it has one
        (:meth:`StackedQP.primal_residual`: the same maximum)."""
        st = stacked_of(problem)
        if st is None and self._last is not None and self._last[0] is problem:
            st = self._last[1]
        return problem.primal_residual(x) if st is None else st.primal_residual(x)

    def _daqp(self, key: tuple[object, ...], data: tuple[np.ndarray, ...],
              warm_start: np.ndarray | None,
              primal_start: Callable[[], np.ndarray | None]
              ) -> tuple[np.ndarray | None, int, dict[str, Any] | None, str, _Hot | None]:
        """One DAQP solve of ``data = (H, f, A, upper, lower, sense)`` (module docstring:
        hot start): hot on the workspace kept under ``key`` when ``warm_start`` is the array
        last returned from it, else (or when that fails) ``daqp.solve`` from
        ``primal_start()`` (evaluated only then). Returns ``(x, exit flag, info, start,
        workspace)``; the caller keeps the workspace (:meth:`_keep`) with the array it
        returns.

        Raises:
            SolverError: the backend rejected the call (a programming error).
        """
        H, f, A, upper, lower, sense = data
        hot = self._hot.pop(key, None)
        start = "none" if warm_start is None else "passed"
        x: np.ndarray | None = None
        try:
            flag, info = -1, None
            if hot is not None and warm_start is hot.x:
                start = "hot"
                flag = hot.model.update(H=H, f=f, A=A, bupper=upper, blower=lower)
                if flag >= 0:
                    x, _, flag, info = hot.model.solve()
            if flag <= 0:  # no hot start, or it failed: daqp.solve from scratch decides
                if start == "hot":
                    start = "hot failed: from scratch"
                x, _, flag, info = self._solve_fn(H, f, A, upper, lower, sense,
                                                  primal_start=primal_start(), **self._kwargs)
                hot = None
                if flag > 0:  # a workspace primed at the solution, for the next hot start
                    hot = _Hot(self._model_type(), x)
                    hot.model.settings = self._settings
                    if hot.model.setup(H, f, A, upper, lower, sense.copy(), primal_start=x,
                                       **self._setup_kw)[0] < 0:
                        hot = None
        except (TypeError, AttributeError) as exc:
            raise SolverError(self.name, f"backend rejected the call: {exc}") from exc
        return x, int(flag), info, start, hot

    def _keep(self, key: tuple[object, ...], hot: _Hot | None, returned: np.ndarray) -> None:
        """Keep a successful solve's workspace for the next hot start from ``returned``."""
        if hot is not None:
            hot.x = returned
            self._hot[key] = hot

    def _solve(self, problem: QPProblem, warm_start: np.ndarray | None) -> BackendResult:
        st = self._stack(problem)
        n, m_eq = st.n, st.m_eq
        m_in = st.C.shape[0] - m_eq
        key = ("full", n, m_in, m_eq)
        data = (st.H, st.f, st.C, st.upper, st.lower, self._sense_of(n, m_eq, m_in))
        try:
            x, flag, info, start, hot = self._daqp(key, data, warm_start, lambda: warm_start)
        except SolverError:
            raise
        except Exception as exc:  # numerical/problem failure inside the backend
            return BackendResult.failure(exc, warm_start="none" if warm_start is None
                                         else "passed")
        status = EXIT_FLAGS.get(flag, f"exit flag {flag}")
        success = flag > 0 and info is not None and x is not None
        duals = None
        if success:
            self._keep(key, hot, x)
            lam = np.asarray(info["lam"], dtype=float)
            duals = QPDuals(y=lam[n:n + m_eq] if problem.A is not None else None,
                            z=lam[n + m_eq:] if problem.G is not None else None,
                            z_box=lam[:n] if (problem.lb is not None or problem.ub is not None)
                            else None)
        return BackendResult(x=x if success else None,
                             success=success, status=status,
                             iterations=int(info.get("iterations", 0)) if info else None,
                             duals=duals, extras={"exit_flag": flag, "warm_start": start})

    def solve_condensed(self, problem: QPProblem, cond: CondensedQP,
                        warm_start: np.ndarray | None = None) -> QPSolution:
        """Solve ``problem`` through its condensed QP ``cond`` (module docstring), hot-started
        as a full solve is (its own workspaces, per condensed shape).

        Args:
            problem: The full QP (trusted: built by the controller), for the residual check.
            cond: Its condensed QP; warm_start: (n,) full-space initial guess, or None.
        """
        t0 = time.perf_counter()
        r, k = cond.A.shape
        if self._sense_c.shape[0] != r:
            self._sense_c = np.zeros(r, dtype=np.intc)
        key = ("condensed", k, r)
        try:
            xi, flag, info, start, hot = self._daqp(
                key, (cond.H, cond.f, cond.A, cond.upper, cond.lower, self._sense_c),
                warm_start, lambda: None if warm_start is None else cond.reduce(warm_start))
        except SolverError:
            raise
        except Exception as exc:  # numerical/problem failure inside the backend
            res = BackendResult.failure(
                exc, warm_start="none" if warm_start is None else "passed", condensed=True)
            return self._finish(problem, res, time.perf_counter() - t0)
        success = flag > 0 and xi is not None
        x = cond.expand(np.asarray(xi, dtype=float)) if success else None
        if x is not None:
            self._keep(key, hot, x)
        res = BackendResult(x=x, success=success,
                            status=EXIT_FLAGS.get(flag, f"exit flag {flag}"),
                            iterations=int(info.get("iterations", 0)) if info else None,
                            extras={"exit_flag": flag, "condensed": True, "warm_start": start})
        return self._finish(problem, res, time.perf_counter() - t0)
