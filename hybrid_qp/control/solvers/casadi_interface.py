"""The CasADi adapter: a ``casadi.conic`` plugin, built once per problem structure.

Registered as ``"casadi:<plugin>"``. ``casadi.conic`` is created once per problem structure
(shapes + sparsity pattern; dense input means a dense pattern; the last
``_CONIC_CACHE_SIZE`` structures are kept) and called through a
:class:`casadi.FunctionBuffer` bound to preallocated numpy arrays: the numeric data are
copied into those arrays and the solver runs with no numpy -> DM conversion, which is what
dominates a keyword call: on a 32-variable, 24-equality, 40-inequality dense QP daqp takes
~300 us called with separate inputs, ~390 us through a wrapper Function taking one packed
vector, ~75 us through the buffer (qpOASES 340 / 300 / 75 us).

Rows ``[A; G]`` form CasADi's ``a`` with ``lba = [b; -inf]``, ``uba = [b; h]``;
``lb``/``ub`` go to ``lbx``/``ubx``; the warm start to ``x0``. Options are the plugin's
``opts`` dict, merged over the spec's defaults (its print options off) and
``error_on_fail = False``. Banners printed at creation and at the first evaluation are
swallowed at the file-descriptor level. Per-plugin facts come from the
:class:`~hybrid_qp.control.solvers.spec.BackendSpec`: defaults, structure options, the
integer status names, and the buffer and failure quirks (``rebind_results``,
``reset_after_failure``). A conic that cannot be created with the options raises
:class:`~hybrid_qp.exceptions.SolverError`; an evaluation error is a failed solve.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import casadi
import numpy as np
import scipy.sparse as spa

from hybrid_qp.control.solvers.base import DEFAULT_PRIMAL_TOL, QPSolver
from hybrid_qp.control.solvers.options import merge_options
from hybrid_qp.control.solvers.problem import QPProblem, dense_to_csc
from hybrid_qp.control.solvers.result import BackendResult, QPDuals
from hybrid_qp.control.solvers.silence import stdout_silenced
from hybrid_qp.control.solvers.spec import BackendSpec
from hybrid_qp.exceptions import SolverError

__all__ = ["CasadiConicSolver"]

INTERFACE_OPTIONS: dict[str, Any] = {"error_on_fail": False}
"""Set under every plugin's options: a failed solve is reported, not raised."""

_CONIC_CACHE_SIZE = 16


def _casadi_sparsity(M: spa.csc_matrix) -> casadi.Sparsity:
    return casadi.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist())


class _ConicEntry:
    """One ``casadi.conic`` and the numpy arrays its FunctionBuffer reads and writes.

    ``h_sp``/``a_sp`` None mean the dense path (full patterns, column-major copies);
    ``rebind_results`` rebinds the result arrays before every call (the spec's quirk).
    """

    def __init__(self, name: str, plugin: str, opts: dict[str, Any], n: int, n_eq: int,
                 n_ineq: int, h_sp: casadi.Sparsity | None, a_sp: casadi.Sparsity | None,
                 rebind_results: bool) -> None:
        nc = n_eq + n_ineq
        self.n, self.n_eq, self.n_ineq = n, n_eq, n_ineq
        self.dense = h_sp is None  # dense data path: full patterns, column-major copies
        if h_sp is None or a_sp is None:
            h_sp, a_sp = casadi.Sparsity.dense(n, n), casadi.Sparsity.dense(nc, n)
        with stdout_silenced():  # qpOASES/HiGHS banners at creation and memory allocation
            t0 = time.perf_counter()
            self.conic = casadi.conic(name, plugin, {"h": h_sp, "a": a_sp}, opts)
            self.buffer, self.trigger = self.conic.buffer()
            self.build_time = time.perf_counter() - t0
            self.h = np.zeros(h_sp.nnz())
            self.a = np.zeros(a_sp.nnz())
            self.g = np.zeros(n)
            self.lba = np.zeros(nc)
            self.uba = np.zeros(nc)
            self.lba[n_eq:] = -np.inf
            self.lbx = np.full(n, -np.inf)
            self.ubx = np.full(n, np.inf)
            self.x0 = np.zeros(n)
            self.x = np.zeros(n)
            self.cost = np.zeros(1)
            self.lam_a = np.zeros(nc)
            self.lam_x = np.zeros(n)
            # column-major views of the nonzero buffers for the dense path
            self.h_mat = self.h.reshape((n, n), order="F") if self.dense else None
            self.a_mat = self.a.reshape((nc, n), order="F") if self.dense else None
            # (casadi's type stub wants a byte size; the documented call omits it)
            for key in ("h", "g", "a", "lba", "uba", "lbx", "ubx", "x0"):
                self.buffer.set_arg(self.conic.index_in(key),  # type: ignore[call-arg]
                                    memoryview(getattr(self, key)))
            self._results = [(self.conic.index_out(key), memoryview(getattr(self, key)))
                             for key in ("x", "cost", "lam_a", "lam_x")]
            for index, view in self._results:
                self.buffer.set_res(index, view)  # type: ignore[call-arg]
            self.rebind_results = rebind_results
            self.first_call = True

    def run(self) -> None:
        """Evaluate on the current array contents (silenced the first time)."""
        if self.rebind_results:
            for index, view in self._results:
                self.buffer.set_res(index, view)  # type: ignore[call-arg]
        if self.first_call:
            with stdout_silenced():
                self.trigger()
            self.first_call = False
        else:
            self.trigger()


class CasadiConicSolver(QPSolver):
    """A CasADi ``conic`` plugin, built once per problem structure.

    Args:
        name: Registry name.
        options: The plugin's ``opts`` dict, passed untouched except that nested plugin
            dicts are merged over the spec's defaults and ``error_on_fail`` defaults to
            False; the spec's structure options are added when none of them is given.
        primal_tol: Absolute primal-residual tolerance for ``found``.
        spec: The plugin's spec (``interface == "casadi"``).
    """

    def __init__(self, name: str, options: Mapping[str, Any] | None = None,
                 primal_tol: float = DEFAULT_PRIMAL_TOL, *, spec: BackendSpec) -> None:
        super().__init__(name, options, primal_tol)
        self.spec = spec
        self._opts = merge_options(merge_options(INTERFACE_OPTIONS, spec.default_options),
                                   self.options)
        self._cache: OrderedDict[tuple[Any, ...], _ConicEntry] = OrderedDict()

    def clear_cache(self) -> None:
        """Drop every cached conic (the next solve pays the build time again)."""
        self._cache.clear()

    @staticmethod
    def is_available(spec: BackendSpec) -> bool:
        """The plugin ships with this CasADi build and its library loads."""
        if not casadi.has_conic(spec.name):
            return False
        casadi.load_conic(spec.name)
        return True

    def _structure(self, problem: QPProblem) -> tuple[tuple[Any, ...], Any, Any]:
        n, me, mi = problem.n, problem.n_eq, problem.n_ineq
        if not problem.is_sparse:
            return ("dense", n, me, mi), None, None
        P = dense_to_csc(problem.P)
        blocks = [dense_to_csc(M) for M in (problem.A, problem.G) if M is not None]
        if blocks:
            A_all = spa.csc_matrix(spa.vstack(blocks, format="csc"))
            A_all.sort_indices()
        else:
            A_all = spa.csc_matrix((0, n))
        key = ("sparse", n, me, mi, P.indptr.tobytes(), P.indices.tobytes(),
               A_all.indptr.tobytes(), A_all.indices.tobytes())
        return key, P, A_all

    def _entry(self, key: tuple[Any, ...], problem: QPProblem, P: Any, A_all: Any
               ) -> tuple[_ConicEntry, float]:
        entry = self._cache.get(key)
        if entry is not None:
            self._cache.move_to_end(key)
            return entry, 0.0
        n, me, mi = problem.n, problem.n_eq, problem.n_ineq
        h_sp = None if P is None else _casadi_sparsity(P)
        a_sp = None if P is None else _casadi_sparsity(A_all)
        opts = dict(self._opts)
        if self.spec.structure_options is not None:
            structure = self.spec.structure_options(n, me + mi)
            if not structure.keys() & opts.keys():
                opts.update(structure)
        try:
            entry = _ConicEntry(self.name.replace(":", "_"), self.spec.name, opts, n, me, mi,
                                h_sp, a_sp, self.spec.rebind_results)
        except RuntimeError as exc:  # unknown option / unsupported structure
            raise SolverError(self.name, f"cannot create casadi.conic: {exc}") from exc
        self._cache[key] = entry
        if len(self._cache) > _CONIC_CACHE_SIZE:
            self._cache.popitem(last=False)
        return entry, entry.build_time

    def _solve(self, problem: QPProblem, warm_start: np.ndarray | None) -> BackendResult:
        key, P_csc, A_csc = self._structure(problem)
        e, build_time = self._entry(key, problem, P_csc, A_csc)
        me = e.n_eq
        if e.dense:
            e.h_mat[...] = problem.P  # type: ignore[index]
            if problem.A is not None:
                e.a_mat[:me] = problem.A  # type: ignore[index]
            if problem.G is not None:
                e.a_mat[me:] = problem.G  # type: ignore[index]
        else:
            e.h[:] = P_csc.data
            e.a[:] = A_csc.data
        e.g[:] = problem.q
        if problem.b is not None:
            e.lba[:me] = problem.b
            e.uba[:me] = problem.b
        if problem.h is not None:
            e.uba[me:] = problem.h
        if problem.lb is None:
            e.lbx.fill(-np.inf)
        else:
            e.lbx[:] = problem.lb
        if problem.ub is None:
            e.ubx.fill(np.inf)
        else:
            e.ubx[:] = problem.ub
        if warm_start is not None and self.spec.warm_start:
            e.x0[:] = warm_start
            used = "passed"
        else:
            e.x0.fill(0.0)
            used = "none" if warm_start is None else "ignored by backend"
        extras: dict[str, Any] = {"warm_start": used}
        try:
            e.run()
            stats = e.buffer.stats()
        except Exception as exc:  # CasADi evaluation error: a failed solve, not a bug here
            res = BackendResult.failure(exc, **extras)
            res.build_time = build_time
            return res
        ret = e.buffer.ret()
        extras["stats"] = stats
        extras["eval_return"] = ret
        status = self._status(stats)
        success = bool(stats.get("success", False))
        if success and ret != 0:
            success = False
            status = f"{status} (evaluation returned {ret})"
        if not success and self.spec.reset_after_failure:
            self._cache.pop(key, None)
        it = stats.get("iter_count")
        iterations = int(it) if isinstance(it, (int, float)) and it >= 0 else None
        duals = None
        if success:
            duals = QPDuals(
                y=e.lam_a[:me].copy() if problem.A is not None else None,
                z=e.lam_a[me:].copy() if problem.G is not None else None,
                z_box=(e.lam_x.copy() if problem.lb is not None or problem.ub is not None
                       else None))
        extras["cost"] = float(e.cost[0])
        return BackendResult(x=e.x.copy(), success=success, status=status,
                             iterations=iterations, build_time=build_time, duals=duals,
                             extras=extras)

    def _status(self, stats: Mapping[str, Any]) -> str:
        rs = stats.get("return_status", "unknown")
        if isinstance(rs, str):
            return rs
        code = int(rs) if isinstance(rs, (int, float)) else rs
        name = self.spec.status_map.get(code, stats.get("unified_return_status", "status"))
        return f"{name} ({code})"
