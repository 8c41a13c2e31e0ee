"""The direct DAQP adapter's hot start and the stacked QP layout, against ``daqp.solve``
from scratch and :meth:`QPProblem.primal_residual` (hybrid_qp/control/solvers/direct_interface.py,
hybrid_qp/control/solvers/stacked.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hybrid_qp.control.solvers import QPProblem, make_solver
from hybrid_qp.control.solvers.stacked import STACKED_INF, StackedQP, stacked_of

daqp = pytest.importorskip("daqp")


def _problem(rng: np.random.Generator, n: int = 12, m_eq: int = 5, m_in: int = 4,
             shift: float = 0.0) -> QPProblem:
    """A strictly convex QP with equalities, inequalities and bounds, feasible at 0."""
    P = np.diag(rng.uniform(1.0, 3.0, n))
    q = rng.normal(size=n) + shift
    A = rng.normal(size=(m_eq, n))
    G = rng.normal(size=(m_in, n))
    return QPProblem(P=P, q=q, A=A, b=0.1 * rng.normal(size=m_eq), G=G,
                     h=rng.uniform(0.05, 0.2, m_in), lb=-np.ones(n), ub=np.ones(n))


def _reference(p: QPProblem) -> np.ndarray:
    """``daqp.solve`` from scratch on the qpsolvers layout (bounds, G, then A)."""
    n, m_in, m_eq = p.n, p.n_ineq, p.n_eq
    C = np.vstack([p.G, p.A])
    bu = np.concatenate([p.ub, p.h, p.b])
    bl = np.concatenate([p.lb, np.full(m_in + m_eq, -1e30)])
    sense = np.zeros(n + m_in + m_eq, dtype=np.intc)
    sense[n + m_in:] = 5
    x, _, flag, _ = daqp.solve(p.P, p.q, C, bu, bl, sense)
    assert flag > 0
    return np.asarray(x)


def test_a_sequence_hot_starts_and_equals_solves_from_scratch():
    rng = np.random.default_rng(3)
    base = _problem(rng)
    s = make_solver("direct:daqp")
    warm = None
    starts = []
    for k in range(30):
        d = 1e-3 * k  # a slowly changing problem, as a control loop's
        p = QPProblem(P=base.P, q=base.q + d, A=base.A + d, b=base.b, G=base.G, h=base.h,
                      lb=base.lb, ub=base.ub)
        sol = s.solve(p, warm_start=warm)
        assert sol.found
        np.testing.assert_allclose(sol.x, _reference(p), atol=1e-10)
        starts.append(sol.extras["warm_start"])
        warm = sol.x
    assert starts[0] == "none" and set(starts[1:]) == {"hot"}


def test_a_copied_warm_start_solves_from_scratch():
    rng = np.random.default_rng(4)
    p = _problem(rng)
    s = make_solver("direct:daqp")
    first = s.solve(p)
    again = s.solve(p, warm_start=first.x.copy())  # equal values, not the solver's array
    assert again.extras["warm_start"] == "passed"
    np.testing.assert_allclose(again.x, first.x, atol=1e-12)


def test_a_failed_hot_start_reports_the_status_from_scratch():
    rng = np.random.default_rng(5)
    p = _problem(rng)
    s = make_solver("direct:daqp")
    sol = s.solve(p)
    # the same shape, infeasible: |G x| <= sum |G_ij| < 50 within the unit bounds
    infeasible = QPProblem(P=p.P, q=p.q, A=p.A, b=p.b, G=p.G, h=-50.0 * np.ones(p.n_ineq),
                           lb=p.lb, ub=p.ub)
    r = s.solve(infeasible, warm_start=sol.x)
    assert not r.found
    assert r.extras["warm_start"] == "hot failed: from scratch"
    _, _, flag, _ = daqp.solve(*_daqp_args(infeasible))
    assert flag < 0 and r.extras["exit_flag"] == flag
    again = s.solve(p)  # and the solver recovers: from scratch, then hot
    assert again.found and s.solve(p, warm_start=again.x).extras["warm_start"] == "hot"


def _daqp_args(p: QPProblem) -> tuple[np.ndarray, ...]:
    n, m_in, m_eq = p.n, p.n_ineq, p.n_eq
    sense = np.zeros(n + m_in + m_eq, dtype=np.intc)
    sense[n:n + m_eq] = 5
    return (p.P, p.q, np.vstack([p.A, p.G]), np.concatenate([p.ub, p.b, p.h]),
            np.concatenate([p.lb, np.full(m_in + m_eq, -1e30)]), sense)


def _stacked(p: QPProblem) -> StackedQP:
    e = p.n_eq
    m = p.n_eq + p.n_ineq
    return StackedQP(np.ascontiguousarray(p.P), p.q.copy(), np.vstack([p.A, p.G]),
                     np.concatenate([p.ub, p.b, p.h]),
                     np.concatenate([p.lb, np.full(m, -STACKED_INF)]),
                     np.concatenate([p.lb, p.b, np.full(p.n_ineq, -np.inf)]), e)


def test_stacked_views_and_residual_equal_the_problem():
    rng = np.random.default_rng(6)
    p = _problem(rng)
    st = _stacked(p)
    q = st.problem()
    assert stacked_of(q) is st
    for name in ("P", "q", "A", "b", "G", "h", "lb", "ub"):
        np.testing.assert_array_equal(getattr(q, name), getattr(p, name))
    for _ in range(50):
        x = rng.normal(size=p.n) * rng.choice([0.01, 1.0, 3.0])
        # the same maximum; the stacked matrix product may round the last bit otherwise
        assert st.primal_residual(x) == pytest.approx(p.primal_residual(x), rel=1e-14, abs=1e-15)
    for bad in (np.nan, np.inf, -np.inf):
        x = np.zeros(p.n)
        x[3] = bad
        with np.errstate(invalid="ignore"):  # inf - inf on the way to the inf answer
            assert st.primal_residual(x) == np.inf == p.primal_residual(x)


def test_a_stacked_problem_solves_as_its_copy():
    rng = np.random.default_rng(7)
    p = _problem(rng)
    a = make_solver("direct:daqp").solve(_stacked(p).problem())
    b = make_solver("direct:daqp").solve(p)
    assert a.found and b.found
    np.testing.assert_allclose(a.x, b.x, atol=1e-12)
    assert a.primal_residual == pytest.approx(b.primal_residual, abs=1e-14)
    np.testing.assert_allclose(a.duals.y, b.duals.y, atol=1e-9)
    np.testing.assert_allclose(a.duals.z, b.duals.z, atol=1e-9)
