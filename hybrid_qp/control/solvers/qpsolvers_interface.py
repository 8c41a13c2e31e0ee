"""The qpsolvers adapter: a backend reached through :func:`qpsolvers.solve_problem`.

Registered as ``"qpsolvers:<backend>"``. The options are keyword arguments of
``solve_problem``, passed untouched over ``verbose=False`` and the spec's defaults. Every
per-backend fact comes from the :class:`~hybrid_qp.control.solvers.spec.BackendSpec`:

* the matrix format (``matrix_format``; the problem converted once and cached on it);
* whether the warm start is passed as ``initvals`` (``warm_start``; ``extras["warm_start"]``
  says which happened);
* how the status and iteration count read (``read_status``; default ``"solved"`` /
  ``"failed"``, see :func:`generic_status`);
* the accepted option names of a backend that would silently ignore unknown ones
  (``option_names``, checked when the solver is created) and a creation hook (``prepare``).

Python warnings raised during a solve (e.g. "OSQP exited with status ...") are recorded in
``extras["warnings"]`` instead of being printed. Option names the backend rejects at the
first solve (``TypeError``, ``AttributeError``, ``qpsolvers.ParamError``, OSQP's
"Unrecognized settings") raise :class:`~hybrid_qp.exceptions.SolverError`; any other backend
exception is a failed solve.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import qpsolvers
from qpsolvers.exceptions import ParamError as _QpsolversParamError

from hybrid_qp.control.solvers.base import DEFAULT_PRIMAL_TOL, QPSolver
from hybrid_qp.control.solvers.options import merge_options
from hybrid_qp.control.solvers.problem import QPProblem
from hybrid_qp.control.solvers.result import BackendResult, QPDuals
from hybrid_qp.control.solvers.spec import BackendSpec
from hybrid_qp.exceptions import SolverError

__all__ = ["QpsolversSolver", "enum_name", "generic_status", "status_from_info"]

INTERFACE_OPTIONS: dict[str, Any] = {"verbose": False}
"""Set under every qpsolvers backend's options (silent on stdout by default)."""

RESERVED_OPTIONS = frozenset({"initvals", "problem", "solver"})
"""Arguments of ``solve_problem`` that hybrid_qp sets itself."""


def enum_name(value: Any) -> str:
    """The ``.name`` of an enum status (its ``str`` for anything else)."""
    return str(getattr(value, "name", value))


def generic_status(sol: qpsolvers.Solution) -> tuple[str, int | None]:
    """``"solved"``/``"failed"`` from ``sol.found``, no iteration count."""
    return ("solved" if sol.found else "failed"), None


def status_from_info(sol: qpsolvers.Solution) -> tuple[str, int | None]:
    """Status name and iteration count from ``extras["info"]`` (osqp, proxqp, piqp)."""
    info = sol.extras.get("info")
    if info is None:
        return generic_status(sol)
    return enum_name(info.status), int(info.iter)


class QpsolversSolver(QPSolver):
    """A backend reached through :func:`qpsolvers.solve_problem`.

    Args:
        name: Registry name.
        options: Keyword arguments for the backend, passed untouched (``verbose`` defaults
            to False; ``backend="dense"|"sparse"`` selects the matrix format of a backend
            that takes either, and that backend's own dense/sparse solver).
        primal_tol: Absolute primal-residual tolerance for ``found``.
        spec: The backend's spec (``interface == "qpsolvers"``).

    Raises:
        SolverError: An option collides with :data:`RESERVED_OPTIONS`, or is unknown to a
            backend whose spec lists its option names.
    """

    def __init__(self, name: str, options: Mapping[str, Any] | None = None,
                 primal_tol: float = DEFAULT_PRIMAL_TOL, *, spec: BackendSpec) -> None:
        super().__init__(name, options, primal_tol)
        self.spec = spec
        clash = RESERVED_OPTIONS & set(self.options)
        if clash:
            raise SolverError(name, f"option(s) {sorted(clash)} are set by hybrid_qp "
                                    "(pass the warm start as solve(..., warm_start=x0))")
        if spec.option_names is not None:
            unknown = sorted(set(self.options) - spec.option_names())
            if unknown:
                raise SolverError(name, f"unknown option(s) {unknown} for {spec.name}")
        self._kwargs = merge_options(merge_options(INTERFACE_OPTIONS, spec.default_options),
                                     self.options)
        requested = self.options.get("backend")
        if spec.matrix_format != "either":
            self._sparse: bool | None = spec.matrix_format == "sparse"
        elif requested in ("dense", "sparse"):
            self._sparse = requested == "sparse"
        else:
            self._sparse = None  # follow the problem's storage
        if spec.prepare is not None:
            spec.prepare()

    @staticmethod
    def is_available(spec: BackendSpec) -> bool:
        """The backend is installed (listed in ``qpsolvers.available_solvers``)."""
        return spec.name in qpsolvers.available_solvers

    def _solve(self, problem: QPProblem, warm_start: np.ndarray | None) -> BackendResult:
        sparse = problem.is_sparse if self._sparse is None else self._sparse
        qp = problem.to_qpsolvers(sparse=sparse)
        use_warm = warm_start is not None and self.spec.warm_start
        extras: dict[str, Any] = {
            "matrix_format": "sparse" if sparse else "dense",
            "warm_start": ("none" if warm_start is None
                           else "passed" if use_warm else "ignored by backend"),
        }
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                sol = qpsolvers.solve_problem(qp, self.spec.name,
                                              initvals=warm_start if use_warm else None,
                                              **self._kwargs)
            except (TypeError, AttributeError, _QpsolversParamError) as exc:
                raise SolverError(self.name, f"backend rejected the call (option name or "
                                             f"type?): {type(exc).__name__}: {exc}") from exc
            except ValueError as exc:
                if "Unrecognized settings" in str(exc):  # OSQP's unknown-option error
                    raise SolverError(self.name, str(exc)) from exc
                return BackendResult.failure(exc, **extras)
            except Exception as exc:  # numerical/problem failure inside the backend
                return BackendResult.failure(exc, **extras)
        if caught:
            extras["warnings"] = [str(w.message) for w in caught]
        extras.update(sol.extras)
        extras["backend_build_time"] = sol.build_time
        extras["backend_solve_time"] = sol.solve_time
        extras["obj"] = sol.obj
        read = self.spec.read_status or generic_status
        status, iterations = read(sol)
        success = bool(sol.found) or status in self.spec.verified_statuses
        return BackendResult(x=sol.x, success=success, status=status,
                             iterations=iterations, duals=self._duals(problem, sol, success),
                             extras=extras)

    @staticmethod
    def _duals(problem: QPProblem, sol: qpsolvers.Solution, success: bool) -> QPDuals | None:
        if not success:
            return None

        def pick(v: np.ndarray | None, size: int, present: bool) -> np.ndarray | None:
            if not present or v is None:
                return None
            v = np.asarray(v, dtype=float).reshape(-1)
            return v if v.shape == (size,) else None

        return QPDuals(y=pick(sol.y, problem.n_eq, problem.A is not None),
                       z=pick(sol.z, problem.n_ineq, problem.G is not None),
                       z_box=pick(sol.z_box, problem.n,
                                  problem.lb is not None or problem.ub is not None))
