"""QP solvers: one problem type, one result type, one adapter per interface, one spec per backend.

This is one of hybrid_qp's two extension points (the other is the ``Controller``
protocol). A controller builds a :class:`QPProblem` (inspectable, validated once, savable)
and hands it to a :class:`QPSolver` obtained from :func:`make_solver`; the solver returns a
:class:`QPSolution`. Problem (qpsolvers conventions)::

    minimize    1/2 x' P x + q' x
    subject to  G x <= h,   A x = b,   lb <= x <= ub

Layout (qpsolvers' ``solvers/<name>_.py`` is the model):

* ``problem.py`` -- :class:`QPProblem`: validation, residuals, conversions, ``.npz`` I/O;
* ``result.py`` -- :class:`QPDuals`, :class:`QPSolution`, :class:`BackendResult`;
* ``base.py`` -- :class:`QPSolver`, the interface every adapter implements, and the error
  policy (``solve`` never raises for numerical failure);
* ``options.py`` -- user options merged over defaults; ``silence.py`` -- C-level stdout;
* ``spec.py`` -- :class:`BackendSpec`, every per-backend fact, and :class:`Accuracy`, the
  tolerances the tests use;
* ``qpsolvers_interface.py`` (``"qpsolvers:<b>"``) and ``casadi_interface.py``
  (``"casadi:<p>"``) -- the two generic adapters, reading the spec; ``direct_interface.py``
  (``"direct:<b>"``) -- a backend's own API on reused arrays, the thin path of a control
  step (daqp);
* ``backends/<name>.py`` -- one module per backend with its spec(s); ``backends.SHIPPED``
  lists what is registered;
* ``registry.py`` -- :func:`register_backend`, :func:`register_solver`,
  :func:`available_solvers`, :func:`make_solver`.

A new backend behind an existing interface is one module in ``backends/`` plus its entry in
``backends.SHIPPED`` (or :func:`register_backend` at run time); a new interface is one
:class:`QPSolver` subclass registered with :func:`register_solver`. Every backend is silent
on stdout by default.
"""

from hybrid_qp.control.solvers.backends import CASADI_PLUGINS, QPSOLVERS_BACKENDS
from hybrid_qp.control.solvers.base import DEFAULT_PRIMAL_TOL, QPSolver
from hybrid_qp.control.solvers.casadi_interface import CasadiConicSolver
from hybrid_qp.control.solvers.direct_interface import DirectSolver
from hybrid_qp.control.solvers.problem import QPProblem
from hybrid_qp.control.solvers.qpsolvers_interface import QpsolversSolver
from hybrid_qp.control.solvers.registry import (
    UNAVAILABLE_REASONS,
    SolverFactory,
    available_solvers,
    backend_spec,
    make_solver,
    register_backend,
    register_solver,
)
from hybrid_qp.control.solvers.result import BackendResult, QPDuals, QPSolution
from hybrid_qp.control.solvers.spec import Accuracy, BackendSpec
from hybrid_qp.exceptions import QPProblemError

__all__ = [
    "CASADI_PLUGINS",
    "DEFAULT_PRIMAL_TOL",
    "QPSOLVERS_BACKENDS",
    "UNAVAILABLE_REASONS",
    "Accuracy",
    "BackendResult",
    "BackendSpec",
    "CasadiConicSolver",
    "DirectSolver",
    "QPDuals",
    "QPProblem",
    "QPProblemError",
    "QPSolution",
    "QPSolver",
    "QpsolversSolver",
    "SolverFactory",
    "available_solvers",
    "backend_spec",
    "make_solver",
    "register_backend",
    "register_solver",
]
