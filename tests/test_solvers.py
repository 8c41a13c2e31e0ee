"""QP solvers (hybrid_qp/control/solvers/) against closed-form and constructed KKT solutions.

Every installed backend (``available_solvers()``) is run on QPs whose solution is known
without any solver: an equality-only QP (one KKT linear solve), a box-constrained QP with
diagonal ``P`` (the solution is the clipped unconstrained minimiser), and a QP with
equalities, inequalities and bounds built backwards from a chosen primal-dual point with a
strictly complementary active set (so ``x`` *and* the multipliers are known exactly).

The options that make a backend converge tightly and the accuracy then expected of it come
from its spec (``backend_spec(name).accuracy``), as does its iteration-limit option.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import casadi
import numpy as np
import pytest
import qpsolvers
import scipy.sparse as spa

from hybrid_qp.control import solvers
from hybrid_qp.control.solvers import (
    Accuracy,
    BackendResult,
    BackendSpec,
    QPDuals,
    QPProblem,
    QPProblemError,
    QPSolver,
    available_solvers,
    backend_spec,
    make_solver,
    register_backend,
    register_solver,
    registry,
)
from hybrid_qp.control.solvers.options import merge_options
from hybrid_qp.exceptions import HybridQPError, SolverError, SolverNotFound

SOLVERS = available_solvers()


def x_tol(name: str) -> float:
    """Accuracy expected of ``name`` on the small test QPs (max-abs error in x; its spec's)."""
    return backend_spec(name).accuracy.x_tol


def tight_solver(name: str) -> QPSolver:
    return make_solver(name, backend_spec(name).accuracy.tight_options)


def iteration_limit(name: str) -> dict[str, Any] | None:
    """Options capping ``name`` at one iteration, or None (no such option)."""
    options = backend_spec(name).single_iteration_options
    return None if options is None else dict(options)


ITERATION_LIMITED = [s for s in SOLVERS if iteration_limit(s) is not None]


# ----------------------------------------------------------------------------------------
# Problems with known solutions
# ----------------------------------------------------------------------------------------
@dataclass
class Known:
    problem: QPProblem
    x: np.ndarray
    duals: QPDuals


def _spd(rng: np.random.Generator, n: int) -> np.ndarray:
    M = rng.standard_normal((n, n))
    return M @ M.T / n + np.eye(n)


def equality_qp() -> Known:
    """min 1/2 x'Px + q'x s.t. Ax = b: x, y from the KKT system [[P, A'], [A, 0]]."""
    rng = np.random.default_rng(11)
    n, m = 5, 2
    P, q = _spd(rng, n), rng.standard_normal(n)
    A, b = rng.standard_normal((m, n)), rng.standard_normal(m)
    K = np.block([[P, A.T], [A, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.concatenate([-q, b]))
    return Known(QPProblem(P, q, A=A, b=b), sol[:n], QPDuals(y=sol[n:]))


def box_qp() -> Known:
    """Diagonal P: x* = clip(-q/d, lb, ub) coordinate-wise, z_box = -(d x* + q)."""
    d = np.array([1.0, 2.0, 0.5, 4.0, 3.0])
    x_free = np.array([2.0, -3.0, -1.0, 0.5, 1.2])
    q = -d * x_free
    lb = np.array([-1.0, -np.inf, 0.0, -2.0, -1.0])
    ub = np.array([1.0, 1.0, np.inf, 2.0, 0.5])
    x = np.clip(x_free, lb, ub)  # [1, -3, 0, 0.5, 0.5]: upper, free, lower, free, upper
    return Known(QPProblem(np.diag(d), q, lb=lb, ub=ub), x, QPDuals(z_box=-(d * x + q)))


def general_qp(sparse: bool = False) -> Known:
    """Equalities, inequalities and bounds, built from a chosen strictly complementary point.

    Chosen: x*, y (free), z >= 0 with rows 0 and 2 of G active (z > 0, G x* = h) and rows
    1, 3 inactive (slack 0.3, 0.7; z = 0), lower bound of x[3] active (z_box[3] < 0) and
    every other bound inactive. q = -(P x* + A'y + G'z + z_box) makes the point a KKT
    point; P is positive definite, so it is the unique minimiser.
    """
    rng = np.random.default_rng(7)
    n = 6
    P = _spd(rng, n)
    A = rng.standard_normal((2, n))
    G = rng.standard_normal((4, n))
    x = np.array([0.3, -0.2, 0.5, -1.0, 0.1, 0.4])
    y = np.array([0.7, -0.4])
    z = np.array([1.5, 0.0, 0.8, 0.0])
    z_box = np.array([0.0, 0.0, 0.0, -0.9, 0.0, 0.0])
    b = A @ x
    h = G @ x + np.array([0.0, 0.3, 0.0, 0.7])
    lb = np.array([-2.0, -2.0, -np.inf, -1.0, -2.0, -2.0])
    ub = np.array([2.0, np.inf, 2.0, 2.0, 2.0, 2.0])
    q = -(P @ x + A.T @ y + G.T @ z + z_box)
    if sparse:
        P, A, G = spa.csc_matrix(P), spa.csc_matrix(A), spa.csc_matrix(G)
    return Known(QPProblem(P, q, G, h, A, b, lb, ub), x, QPDuals(y=y, z=z, z_box=z_box))


def unconstrained_qp() -> Known:
    """No constraints: x* = -P^-1 q."""
    rng = np.random.default_rng(5)
    P, q = _spd(rng, 4), rng.standard_normal(4)
    return Known(QPProblem(P, q), -np.linalg.solve(P, q), QPDuals())


def random_qp(seed: int = 3, n: int = 32, n_eq: int = 24, n_ineq: int = 40) -> QPProblem:
    """Random dense feasible QP of the size of a control step (many active inequalities)."""
    rng = np.random.default_rng(seed)
    P, q = _spd(rng, n), rng.standard_normal(n)
    A, b = rng.standard_normal((n_eq, n)), rng.standard_normal(n_eq)
    G = rng.standard_normal((n_ineq, n))
    x_feasible = np.linalg.lstsq(A, b, rcond=None)[0]
    h = G @ x_feasible + rng.uniform(0.0, 1.0, n_ineq)
    return QPProblem(P, q, G, h, A, b)


def infeasible_qp() -> QPProblem:
    """x0 + x1 <= -1 and x0 + x1 >= 1."""
    G = np.array([[1.0, 1.0, 0.0], [-1.0, -1.0, 0.0]])
    return QPProblem(np.eye(3), np.ones(3), G=G, h=np.array([-1.0, -1.0]))


KNOWN = {"equality": equality_qp, "box": box_qp, "general": general_qp,
         "general_sparse": lambda: general_qp(sparse=True), "unconstrained": unconstrained_qp}


def test_reference_points_satisfy_kkt() -> None:
    """The constructed references are KKT points (guards the fixtures themselves)."""
    for make in KNOWN.values():
        k = make()
        p = k.problem
        assert p.primal_residual(k.x) < 1e-12
        assert p.dual_residual(k.x, k.duals) < 1e-12
    k = general_qp()
    G, h, z = k.problem.G, k.problem.h, k.duals.z
    assert G is not None and h is not None and z is not None
    slack = h - G @ k.x
    assert np.all((z > 0) != (slack > 1e-9))  # strict complementarity
    assert np.all(z >= 0)


# ----------------------------------------------------------------------------------------
# Every backend on the known problems
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("case", list(KNOWN))
@pytest.mark.parametrize("name", SOLVERS)
def test_known_solution(name: str, case: str) -> None:
    k = KNOWN[case]()
    sol = tight_solver(name).solve(k.problem)
    tol = x_tol(name)
    assert sol.found, (sol.status, sol.primal_residual)
    assert sol.solver == name
    assert isinstance(sol.status, str) and sol.status
    np.testing.assert_allclose(sol.x, k.x, rtol=0, atol=tol)
    assert sol.primal_residual == pytest.approx(k.problem.primal_residual(sol.x))
    assert sol.primal_residual <= solvers.DEFAULT_PRIMAL_TOL
    assert sol.solve_time > 0 and sol.build_time >= 0
    # multipliers in the qpsolvers convention (P x + q + A'y + G'z + z_box = 0)
    assert sol.duals is not None
    for attr in ("y", "z", "z_box"):
        expected = getattr(k.duals, attr)
        got = getattr(sol.duals, attr)
        if expected is None:
            assert got is None
        else:
            np.testing.assert_allclose(got, expected, rtol=0, atol=100 * tol, err_msg=attr)


@pytest.mark.parametrize("name", SOLVERS)
def test_warm_start_accepted(name: str) -> None:
    k = general_qp()
    solver = tight_solver(name)
    rng = np.random.default_rng(0)
    for x0 in (k.x, k.x + 0.1 * rng.standard_normal(k.problem.n), np.zeros(k.problem.n)):
        sol = solver.solve(k.problem, warm_start=x0)
        assert sol.found, sol.status
        np.testing.assert_allclose(sol.x, k.x, rtol=0, atol=x_tol(name))
        assert sol.extras["warm_start"] in ("passed", "ignored by backend")
    sol = solver.solve(k.problem)  # a later cold call is not affected by the earlier x0
    assert sol.found and sol.extras["warm_start"] == "none"
    np.testing.assert_allclose(sol.x, k.x, rtol=0, atol=x_tol(name))


@pytest.mark.parametrize("name", SOLVERS)
def test_warm_start_malformed(name: str) -> None:
    solver = make_solver(name)
    p = general_qp().problem
    with pytest.raises(QPProblemError) as info:
        solver.solve(p, warm_start=np.zeros(p.n + 1))
    assert info.value.field == "warm_start"
    with pytest.raises(QPProblemError, match="warm_start"):
        solver.solve(p, warm_start=np.full(p.n, np.nan))


@pytest.mark.parametrize("name", SOLVERS)
def test_infeasible_not_found(name: str) -> None:
    sol = make_solver(name).solve(infeasible_qp())
    assert sol.found is False
    assert isinstance(sol.status, str) and sol.status
    assert sol.status not in ("solved", "Solved", "PROXQP_SOLVED", "PIQP_SOLVED")


def test_proxqp_closest_feasible_counts_only_when_it_is_feasible() -> None:
    """``primal_infeasibility_solving``: on an infeasible QP ProxQP returns the closest
    feasible problem's solution with the CLOSEST_PRIMAL_FEASIBLE status, a verified status
    (its spec): the primal-residual check still fails it. On a feasible QP it is the QP's
    solution."""
    opts = {"eps_abs": 1e-10, "eps_rel": 0.0, "primal_infeasibility_solving": True}
    # x0 <= -1 inside the box [0, 1]^3: the closest feasible point is 0.5 away
    infeasible = QPProblem(np.eye(3), np.ones(3), G=np.array([[1.0, 0.0, 0.0]]),
                           h=np.array([-1.0]), lb=np.zeros(3), ub=np.ones(3))
    sol = make_solver("qpsolvers:proxqp", opts).solve(infeasible)
    assert sol.status == "PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE"
    assert sol.extras["backend_success"] is True and sol.found is False
    assert sol.primal_residual == pytest.approx(0.5, abs=1e-6)
    ok = make_solver("qpsolvers:proxqp", opts).solve(box_qp().problem)
    assert ok.found and np.max(np.abs(ok.x - box_qp().x)) < 1e-7


@pytest.mark.parametrize("name", ITERATION_LIMITED)
def test_iteration_limit_passthrough(name: str) -> None:
    """One iteration cannot solve the random QP (quadprog, exact, can): found=False."""
    problem = random_qp()
    assert make_solver("qpsolvers:quadprog").solve(problem).found
    limited = make_solver(name, iteration_limit(name)).solve(problem)
    assert limited.found is False, limited.status
    assert limited.status
    assert limited.extras["backend_success"] is False
    assert limited.iterations is None or limited.iterations <= 1


def test_found_requires_small_residual() -> None:
    """A backend claiming success with a residual above primal_tol is not found."""

    class Sloppy(QPSolver):
        def _solve(self, problem: QPProblem, warm_start: np.ndarray | None) -> BackendResult:
            x = box_qp().x + 1e-4  # violates the active bounds by 1e-4
            return BackendResult(x=x, success=True, status="solved")

    p = box_qp().problem
    assert Sloppy("sloppy").solve(p).found is False
    sol = Sloppy("sloppy", primal_tol=1e-3).solve(p)
    assert sol.found is True
    assert sol.primal_residual == pytest.approx(1e-4)


# ----------------------------------------------------------------------------------------
# Registry
# ----------------------------------------------------------------------------------------
@pytest.fixture
def scratch_registry(monkeypatch: pytest.MonkeyPatch) -> None:
    """Registrations made by the test are dropped afterwards."""
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_AVAILABLE", dict(registry._AVAILABLE))


def test_expected_backends_registered() -> None:
    names = set(registry._REGISTRY)
    for b in ("osqp", "proxqp", "daqp", "quadprog", "clarabel", "piqp", "highs"):
        assert f"qpsolvers:{b}" in names
    for p in ("osqp", "proxqp", "qpoases", "daqp", "highs", "qrqp", "hpipm"):
        assert f"casadi:{p}" in names
    assert "casadi:clarabel" not in names
    assert set(SOLVERS) <= names


@pytest.mark.parametrize("name", ["qpsolvers:gurobi", "casadi:clarabel", "osqp", ""])
def test_unknown_solver(name: str) -> None:
    with pytest.raises(SolverNotFound) as info:
        make_solver(name)
    err = info.value
    assert isinstance(err, HybridQPError)
    assert err.name == name
    assert err.available == SOLVERS
    for s in SOLVERS:
        assert s in str(err)


@pytest.mark.usefixtures("scratch_registry")
def test_uninstalled_solver_not_available() -> None:
    def factory(name: str, options: Any, primal_tol: float) -> QPSolver:
        raise AssertionError("an unavailable solver must never be built")

    def broken() -> bool:
        raise ImportError("libfoo.so: cannot open shared object file")

    register_solver("test:missing", factory, is_available=lambda: False)
    register_solver("test:broken", factory, is_available=broken)
    assert "test:missing" not in available_solvers()
    assert "test:broken" not in available_solvers()
    assert "libfoo" in solvers.UNAVAILABLE_REASONS["test:broken"]
    with pytest.raises(SolverNotFound, match="available: "):
        make_solver("test:broken")


@pytest.mark.usefixtures("scratch_registry")
def test_register_custom_solver() -> None:
    """A new adapter: a QPSolver solving equality-only QPs by one KKT solve."""

    class KKT(QPSolver):
        def _solve(self, problem: QPProblem, warm_start: np.ndarray | None) -> BackendResult:
            P, A, b = problem.P, problem.A, problem.b
            assert A is not None and b is not None  # equality-only QPs in this test
            m = problem.n_eq
            K = np.block([[P, A.T], [A, np.zeros((m, m))]])
            s = np.linalg.solve(K, np.concatenate([-problem.q, b]))
            return BackendResult(x=s[:problem.n], success=True, status="solved",
                                 duals=QPDuals(y=s[problem.n:]))

    register_solver("test:kkt", lambda name, options, tol: KKT(name, options, tol))
    assert "test:kkt" in available_solvers()
    k = equality_qp()
    sol = make_solver("test:kkt").solve(k.problem)
    assert sol.found and sol.solver == "test:kkt"
    np.testing.assert_allclose(sol.x, k.x, atol=1e-12)
    with pytest.raises(SolverError, match="already registered"):
        register_solver("test:kkt", lambda name, options, tol: KKT(name, options, tol))
    register_solver("test:kkt", lambda name, options, tol: KKT(name, options, 1e-3),
                    replace=True)
    assert make_solver("test:kkt").primal_tol == 1e-3


# A backend this project does not ship, described by one spec in this module: SCS (the
# first-order conic solver, as CasADi's superscs plugin), silenced, tightened.
SUPERSCS = BackendSpec(
    name="superscs", interface="casadi",
    default_options={"superscs": {"verbose": 0, "eps": 1e-10, "max_iters": 100_000}},
    accuracy=Accuracy(x_tol=1e-7),
)


@pytest.mark.usefixtures("scratch_registry")
def test_register_backend_from_a_spec() -> None:
    """A new backend = one spec + one registration: usable through make_solver."""
    if not casadi.has_conic("superscs"):
        pytest.skip("this CasADi build has no superscs plugin")
    assert "casadi:superscs" not in available_solvers()
    register_backend(SUPERSCS)
    assert "casadi:superscs" in available_solvers()
    assert backend_spec("casadi:superscs") is SUPERSCS
    solver = make_solver("casadi:superscs")
    assert isinstance(solver, registry.ADAPTERS["casadi"])
    for k in (general_qp(), general_qp(sparse=True)):
        sol = solver.solve(k.problem, warm_start=k.x)
        assert sol.found and sol.solver == "casadi:superscs", sol.status
        np.testing.assert_allclose(sol.x, k.x, rtol=0, atol=SUPERSCS.accuracy.x_tol)
        assert sol.extras["warm_start"] == "ignored by backend"  # the spec's warm_start
    with pytest.raises(SolverError, match="already registered"):
        register_backend(SUPERSCS)


@pytest.mark.usefixtures("scratch_registry")
def test_spec_of_uninstalled_backend_not_available() -> None:
    for interface in ("qpsolvers", "casadi"):
        register_backend(BackendSpec(name="no_such_backend", interface=interface))
        name = f"{interface}:no_such_backend"
        assert name not in available_solvers()
        with pytest.raises(SolverNotFound):
            make_solver(name)


@pytest.mark.parametrize("spec", solvers.backends.SHIPPED, ids=lambda s: s.registry_name)
def test_shipped_spec_served_by_its_interface(spec: BackendSpec) -> None:
    assert backend_spec(spec.registry_name) is spec
    if spec.registry_name in SOLVERS:
        solver = make_solver(spec.registry_name)
        assert isinstance(solver, registry.ADAPTERS[spec.interface])
        assert solver.spec is spec


@pytest.mark.usefixtures("scratch_registry")
def test_backend_spec_lookup_errors() -> None:
    with pytest.raises(SolverNotFound):
        backend_spec("qpsolvers:gurobi")
    register_solver("test:factory", lambda name, options, tol: make_solver("qpsolvers:daqp"))
    with pytest.raises(SolverError, match="not by a BackendSpec"):
        backend_spec("test:factory")


@pytest.mark.parametrize("fields, match", [
    ({"interface": "cvxpy"}, "unknown interface"),
    ({"matrix_format": "banded"}, "unknown matrix format"),
    ({"interface": "casadi", "matrix_format": "dense"}, "either"),
    ({"status_map": {0: "OK"}}, "status_map is read by the casadi interface only"),
    ({"rebind_results": True}, "casadi interface only"),
    ({"interface": "casadi", "read_status": lambda sol: ("solved", None)},
     "read_status is read by the qpsolvers interface only"),
    ({"interface": "casadi", "prepare": lambda: None}, "qpsolvers interface only"),
])
def test_malformed_spec(fields: dict[str, Any], match: str) -> None:
    with pytest.raises(SolverError, match=match):
        BackendSpec(**{"name": "x", "interface": "qpsolvers", **fields})


@pytest.mark.parametrize("name", SOLVERS)
def test_unknown_option_is_solver_error(name: str) -> None:
    """Option names the backend rejects are programming errors: SolverError, never found=False.

    piqp and highs would silently ignore them, so make_solver checks; the others raise from
    the backend on the first solve (CasADi when the conic is created).
    """
    with pytest.raises(SolverError) as info:
        make_solver(name, {"definitely_not_an_option": 1}).solve(general_qp().problem)
    assert info.value.solver == name


def test_bad_options_argument() -> None:
    name = SOLVERS[0]
    with pytest.raises(SolverError, match="options must be a dict"):
        make_solver(name, ["eps_abs", 1e-6])  # type: ignore[arg-type]
    with pytest.raises(SolverError, match="primal_tol"):
        make_solver(name, primal_tol=-1.0)
    with pytest.raises(SolverError, match="QPProblem"):
        make_solver(name).solve((np.eye(2), np.ones(2)))  # type: ignore[arg-type]
    qps = [s for s in SOLVERS if s.startswith("qpsolvers:")]
    for s in qps:
        with pytest.raises(SolverError, match="initvals"):
            make_solver(s, {"initvals": np.zeros(2)})


def test_casadi_options_merge_over_silent_defaults() -> None:
    merged = merge_options({"osqp": {"verbose": False}, "error_on_fail": False},
                                    {"osqp": {"eps_abs": 1e-8}, "error_on_fail": True})
    assert merged == {"osqp": {"verbose": False, "eps_abs": 1e-8}, "error_on_fail": True}


@pytest.mark.parametrize("name", [s for s in SOLVERS if s.startswith("casadi:")])
def test_casadi_conic_built_once_per_structure(name: str) -> None:
    solver = tight_solver(name)
    assert isinstance(solver, solvers.CasadiConicSolver)
    k = general_qp()
    first = solver.solve(k.problem)
    assert first.build_time > 0
    G, h = k.problem.G, k.problem.h
    assert G is not None and h is not None
    conic = solver._cache[next(iter(solver._cache))].conic
    # same structure, new numbers: reuses the conic, no build time
    p2 = QPProblem(2.0 * k.problem.P, k.problem.q, G, h + 0.1,
                   k.problem.A, k.problem.b, k.problem.lb, k.problem.ub)
    second = solver.solve(p2)
    assert second.build_time == 0.0 and len(solver._cache) == 1
    assert solver._cache[next(iter(solver._cache))].conic is conic
    ref = make_solver("qpsolvers:quadprog").solve(p2)
    assert second.found and ref.found
    np.testing.assert_allclose(second.x, ref.x, atol=x_tol(name))
    for attr in ("y", "z", "z_box"):  # outputs are rewritten, not left from the first call
        np.testing.assert_allclose(getattr(second.duals, attr), getattr(ref.duals, attr),
                                   atol=100 * x_tol(name), err_msg=attr)
    # new structure (one inequality fewer), then the sparse variant: new conics
    p3 = QPProblem(k.problem.P, k.problem.q, G[:3], h[:3], k.problem.A,
                   k.problem.b, k.problem.lb, k.problem.ub)
    assert solver.solve(p3).build_time > 0
    assert solver.solve(general_qp(sparse=True).problem).build_time > 0
    assert len(solver._cache) == 3
    solver.clear_cache()
    assert solver.solve(k.problem).build_time > 0


# ----------------------------------------------------------------------------------------
# QPProblem validation
# ----------------------------------------------------------------------------------------
def _good() -> dict[str, Any]:
    p = general_qp().problem
    return {"P": p.P, "q": p.q, "G": p.G, "h": p.h, "A": p.A, "b": p.b, "lb": p.lb, "ub": p.ub}


def _with(**changes: Any) -> dict[str, Any]:
    d = _good()
    d.update(changes)
    return d


def _nan_at(a: np.ndarray, idx: tuple[int, ...], value: float = np.nan) -> np.ndarray:
    a = np.array(a, dtype=float)
    a[idx] = value
    return a


G0, P0 = _good()["G"], _good()["P"]
MALFORMED: dict[str, tuple[dict[str, Any], str]] = {
    "P not square": (_with(P=np.ones((6, 5))), "P"),
    "P 3-D": (_with(P=np.ones((6, 6, 1))), "P"),
    "P nan": (_with(P=_nan_at(P0, (1, 2))), "P"),
    "P not symmetric": (_with(P=P0 + np.triu(np.ones((6, 6)), 1)), "P"),
    "P complex": (_with(P=P0 + 0j), "P"),
    "P sparse inf": (_with(P=spa.csc_matrix(_nan_at(P0, (0, 0), np.inf))), "P"),
    "q length": (_with(q=np.ones(5)), "q"),
    "q inf": (_with(q=_nan_at(np.ones(6), (2,), np.inf)), "q"),
    "G columns": (_with(G=np.ones((4, 5))), "G"),
    "G nan": (_with(G=_nan_at(G0, (3, 1))), "G"),
    "h length": (_with(h=np.ones(3)), "h"),
    "h inf": (_with(h=_nan_at(np.ones(4), (0,), np.inf)), "h"),
    "h without G": (_with(G=None), "G"),
    "G without h": (_with(h=None), "h"),
    "A columns": (_with(A=np.ones((2, 7))), "A"),
    "b length": (_with(b=np.ones(3)), "b"),
    "b without A": (_with(A=None), "A"),
    "b nan": (_with(b=np.array([0.0, np.nan])), "b"),
    "lb length": (_with(lb=np.zeros(5)), "lb"),
    "lb nan": (_with(lb=_nan_at(np.zeros(6), (4,))), "lb"),
    "lb +inf": (_with(lb=_nan_at(np.zeros(6), (4,), np.inf)), "lb"),
    "ub -inf": (_with(ub=_nan_at(np.ones(6), (1,), -np.inf)), "ub"),
    "lb > ub": (_with(lb=np.full(6, 3.0), ub=np.full(6, 2.0)), "lb"),
    "q strings": (_with(q=["a"] * 6), "q"),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_malformed_problem(case: str) -> None:
    kwargs, field = MALFORMED[case]
    with pytest.raises(QPProblemError) as info:
        QPProblem(**kwargs)
    err = info.value
    assert isinstance(err, HybridQPError) and isinstance(err, ValueError)
    assert err.field == field
    assert f"QPProblem: {field}: " in str(err)


def test_problem_normalisation() -> None:
    """1-D G/A are single rows, column vectors are flattened, sparse input becomes CSC."""
    p = QPProblem(np.eye(2), np.ones((2, 1)), G=np.array([1.0, 1.0]), h=np.array([1.0]),
                  A=spa.coo_matrix(np.array([[1.0, -1.0]])), b=[0.0])  # type: ignore[arg-type]
    assert p.G is not None and p.G.shape == (1, 2) and p.q.shape == (2,)
    assert isinstance(p.A, spa.csc_matrix) and p.is_sparse
    assert (p.n, p.n_eq, p.n_ineq) == (2, 1, 1)
    assert p.objective(np.array([1.0, 2.0])) == pytest.approx(0.5 * 5 + 3)


# ----------------------------------------------------------------------------------------
# Save / load in the qpsolvers layout
# ----------------------------------------------------------------------------------------
def _same(a: Any, b: Any) -> bool:
    if a is None or b is None:
        return a is None and b is None
    a = a.toarray() if spa.issparse(a) else a
    b = b.toarray() if spa.issparse(b) else b
    return bool(np.array_equal(a, b))


@pytest.mark.parametrize("case", ["general", "general_sparse", "equality", "box"])
def test_save_load_round_trip(tmp_path: Path, case: str) -> None:
    k = KNOWN[case]()
    path = k.problem.save(tmp_path / "problem")
    assert path == tmp_path / "problem.npz" and path.exists()
    theirs = qpsolvers.Problem.load(str(path))
    ours = QPProblem.load(path)
    for key in ("P", "q", "G", "h", "A", "b", "lb", "ub"):
        original = getattr(k.problem, key)
        assert _same(getattr(theirs, key), original), key
        assert _same(getattr(ours, key), original), key
    name = "qpsolvers:quadprog" if "qpsolvers:quadprog" in SOLVERS else SOLVERS[0]
    solver = tight_solver(name)
    x_orig = solver.solve(k.problem).x
    np.testing.assert_array_equal(solver.solve(ours).x, x_orig)
    np.testing.assert_array_equal(solver.solve(QPProblem.from_qpsolvers(theirs)).x, x_orig)
    # a file written by qpsolvers itself loads too
    theirs.save(str(tmp_path / "by_qpsolvers"))
    again = QPProblem.load(tmp_path / "by_qpsolvers.npz")
    assert all(_same(getattr(again, key), getattr(k.problem, key))
               for key in ("P", "q", "G", "h", "A", "b", "lb", "ub"))


def test_load_errors_name_file(tmp_path: Path) -> None:
    with pytest.raises(QPProblemError, match="missing.npz"):
        QPProblem.load(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    np.savez(bad, P=np.eye(2), q=np.ones(3))
    with pytest.raises(QPProblemError) as info:
        QPProblem.load(bad)
    assert info.value.field == "q" and "bad.npz" in str(info.value)


def test_to_qpsolvers_formats() -> None:
    k = general_qp()
    p = k.problem
    dense, sparse = p.to_qpsolvers(sparse=False), p.to_qpsolvers(sparse=True)
    assert isinstance(dense.P, np.ndarray) and isinstance(sparse.G, spa.csc_matrix)
    assert isinstance(sparse.A, spa.csc_matrix) and isinstance(p.A, np.ndarray)
    assert np.array_equal(sparse.A.toarray(), p.A)
    assert p.to_qpsolvers(sparse=True) is sparse  # converted once, cached
    sol = qpsolvers.solve_problem(dense, "quadprog")
    assert sol.x is not None
    np.testing.assert_allclose(sol.x, k.x, atol=1e-10)


# ----------------------------------------------------------------------------------------
# Silence (fresh interpreter: banners are printed once per process)
# ----------------------------------------------------------------------------------------
def test_no_backend_prints_to_stdout() -> None:
    script = textwrap.dedent("""
        import sys
        import numpy as np
        sys.path.insert(0, {tests!r})
        from test_solvers import general_qp, infeasible_qp, box_qp, iteration_limit
        from hybrid_qp.control.solvers import available_solvers, make_solver
        count = 0
        for name in available_solvers():
            for problem in (general_qp().problem, box_qp().problem, infeasible_qp(),
                            general_qp(sparse=True).problem):
                for options in (None, iteration_limit(name)):
                    solver = make_solver(name, options)
                    solver.solve(problem)
                    solver.solve(problem, warm_start=np.zeros(problem.n))
                    count += 1
        sys.stderr.write(f"SOLVES {{count}}\\n")
    """).format(tests=str(Path(__file__).parent))
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr
    assert f"SOLVES {8 * len(SOLVERS)}" in run.stderr
    assert run.stdout == ""


# ---------------------------------------------------------------------------- direct daqp
def test_direct_daqp_equals_qpsolvers_daqp_on_controller_qps(silo4_model):
    """The thin path hands DAQP the same numbers as qpsolvers: the same solutions."""
    from control_problems import PHASES, random_problem, silo4_partitions

    from hybrid_qp.control import load_formulation, make_controller

    ctrl = make_controller(silo4_model, load_formulation("qp_qpsolvers_daqp"))
    parts = silo4_partitions(silo4_model)
    rng = np.random.default_rng(4)
    via, direct = make_solver("qpsolvers:daqp"), make_solver("direct:daqp")
    for mode, phase in PHASES:
        for _ in range(4):
            built, _, _ = ctrl.build(random_problem(silo4_model, parts, rng, mode, phase))
            a, b = via.solve(built.problem), direct.solve(built.problem)
            assert a.found and b.found, (a.status, b.status)
            np.testing.assert_allclose(b.x, a.x, rtol=0, atol=1e-12)
            assert b.status == "EXIT_OPTIMAL" and b.iterations is not None
    assert b.duals is not None and b.duals.y is not None


def test_direct_daqp_rejects_unknown_and_reserved_options():
    with pytest.raises(SolverError, match="unknown option"):
        make_solver("direct:daqp", {"max_iter": 3})
    with pytest.raises(SolverError, match="set by hybrid_qp"):
        make_solver("direct:daqp", {"primal_start": [0.0]})
    assert make_solver("direct:daqp", {"iter_limit": 50}).options == {"iter_limit": 50}


def test_direct_daqp_reports_infeasible():
    prob = QPProblem(P=np.eye(1), q=np.zeros(1), G=np.array([[1.0], [-1.0]]),
                     h=np.array([-1.0, -1.0]))
    sol = make_solver("direct:daqp").solve(prob)
    assert not sol.found and sol.status == "EXIT_INFEASIBLE"
