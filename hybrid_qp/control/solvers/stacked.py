"""A QP's constraints stacked the way DAQP takes them: one matrix, one pair of bound vectors.

``min 1/2 w'Hw + f'w`` subject to ``lower <= (w, C w) <= upper``, where the first ``n``
entries are the variable bounds and the rows of ``C`` (m, n) are the ``m_eq`` equality rows
first (``lower = upper = b`` for the residual; DAQP reads an equality row's ``upper`` only,
its ``lower`` is :data:`STACKED_INF` below), then the ``m_in`` inequality rows (``G w <= h``):

* ``upper = (ub, b, h)``, ``lower = (lb, -1e30, ..., -1e30)`` (DAQP's data),
* ``lower_res = (lb, b, -inf, ...)``: the lower side the primal residual is taken against.

:class:`StackedQP` holds these arrays (row-major ``H`` and ``C``, contiguous vectors) and makes
the :class:`~hybrid_qp.control.solvers.problem.QPProblem` whose matrices and vectors are views
of them; the problem carries it in its cache (``problem._cache["stacked"]``), so that the
direct DAQP adapter solves it without restacking. The compiled QP step of a generated
formulation writes these arrays directly (:mod:`hybrid_qp.control.qp`); the direct adapter
stacks a Python-built problem into its own buffers in the same layout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hybrid_qp.control.solvers.problem import QPProblem

__all__ = ["STACKED_INF", "StackedQP", "refreshed", "stacked_of"]

STACKED_INF = 1e30
"""DAQP's "no bound" (an equality row's unused lower side)."""

_max = np.maximum.reduce  # NaN-propagating, without ndarray.max's Python-level wrapper


@dataclass
class StackedQP:
    """The stacked data of one QP (module docstring).

    Attributes:
        H: (n, n) symmetric cost matrix, C-contiguous; f: (n,) cost vector.
        C: (m, n) constraint rows, C-contiguous, the ``m_eq`` equality rows first.
        upper, lower, lower_res: (n + m,) bounds of ``(w, C w)`` (module docstring).
        m_eq: Number of equality rows.
    """

    H: np.ndarray
    f: np.ndarray
    C: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    lower_res: np.ndarray
    m_eq: int
    #: ``(x, (x, C x))`` of the last :meth:`primal_residual` (:meth:`rows_at`)
    _at: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False)

    @property
    def n(self) -> int:
        return int(self.f.shape[0])

    def problem(self, ineq: bool = True) -> QPProblem:
        """The QP of this data as views (``ineq = False``: without the inequality rows,
        which must then be none), carrying this stacked form in its cache."""
        n, e = self.n, self.m_eq
        prob = QPProblem.trusted(P=self.H, q=self.f, A=self.C[:e], b=self.upper[n:n + e],
                                 G=self.C[e:] if ineq else None,
                                 h=self.upper[n + e:] if ineq else None,
                                 lb=self.lower[:n], ub=self.upper[:n])
        prob._cache["stacked"] = self
        return prob

    def primal_residual(self, x: np.ndarray) -> float:
        """``max(0, [(x, Cx) - upper]^+, [lower_res - (x, Cx)]^+)`` at ``x`` (n,): the same
        maximum as :meth:`QPProblem.primal_residual` (``|A x - b|``, ``[G x - h]^+`` and the
        bounds); inf when ``x`` is not finite (a NaN or an infinity reaches the maximum as
        NaN or inf)."""
        n = x.shape[0]
        N = self.upper.shape[0]
        d = np.empty(N)
        d[:n] = x
        np.matmul(self.C, x, out=d[n:])
        self._at = (x, d)
        t = np.empty(2 * N)
        np.subtract(d, self.upper, out=t[:N])
        np.subtract(self.lower_res, d, out=t[N:])
        r = float(_max(t))
        return r if 0.0 <= r < np.inf else (0.0 if r < 0.0 else np.inf)

    def rows_at(self, x: np.ndarray) -> np.ndarray | None:
        """``G x`` (the inequality rows) as :meth:`primal_residual` last evaluated it, when
        that was at this very array ``x`` (else None: compute it)."""
        at = self._at
        if at is None or at[0] is not x:
            return None
        return at[1][self.n + self.m_eq:]


def stacked_of(problem: QPProblem) -> StackedQP | None:
    """The stacked form a problem's maker attached (:meth:`StackedQP.problem`), or None."""
    return problem._cache.get("stacked")


def refreshed(problem: QPProblem) -> QPProblem:
    """``problem`` (views of a :class:`StackedQP` whose arrays were rewritten in place)
    with every other adapter's converted copies dropped from its cache."""
    problem._cache = {"stacked": problem._cache["stacked"]}
    return problem
