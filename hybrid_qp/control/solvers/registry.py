"""The solver registry: name -> factory, availability checked lazily; one entry function.

:func:`make_solver` is how everything else obtains a :class:`~hybrid_qp.control.solvers.
base.QPSolver`; an unknown or uninstalled name raises
:class:`~hybrid_qp.exceptions.SolverNotFound` listing the available ones. Two ways in:

* :func:`register_backend` -- a :class:`~hybrid_qp.control.solvers.spec.BackendSpec`,
  served by the adapter of its interface (:data:`ADAPTERS`); the shipped specs
  (``backends.SHIPPED``) are registered this way at import.
* :func:`register_solver` -- any factory returning a ``QPSolver`` (a new adapter).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from hybrid_qp.control.solvers.backends import SHIPPED
from hybrid_qp.control.solvers.base import DEFAULT_PRIMAL_TOL, QPSolver
from hybrid_qp.control.solvers.casadi_interface import CasadiConicSolver
from hybrid_qp.control.solvers.direct_interface import DirectSolver
from hybrid_qp.control.solvers.qpsolvers_interface import QpsolversSolver
from hybrid_qp.control.solvers.spec import BackendSpec, Interface
from hybrid_qp.exceptions import SolverError, SolverNotFound

__all__ = ["ADAPTERS", "UNAVAILABLE_REASONS", "SolverFactory", "available_solvers",
           "backend_spec", "make_solver", "register_backend", "register_solver"]

SolverFactory = Callable[[str, Mapping[str, Any] | None, float], QPSolver]
"""``factory(name, options, primal_tol) -> QPSolver``."""

ADAPTERS: dict[Interface, type[QpsolversSolver] | type[CasadiConicSolver] | type[DirectSolver]
               ] = {
    "qpsolvers": QpsolversSolver,
    "casadi": CasadiConicSolver,
    "direct": DirectSolver,
}
"""The adapter serving each interface of a :class:`BackendSpec`."""


@dataclass(frozen=True)
class _Registration:
    factory: SolverFactory
    is_available: Callable[[], bool]
    spec: BackendSpec | None


_REGISTRY: dict[str, _Registration] = {}
_AVAILABLE: dict[str, bool] = {}
UNAVAILABLE_REASONS: dict[str, str] = {}
"""Why a registered solver is not available (filled by :func:`available_solvers`)."""


def _register(name: str, registration: _Registration, replace: bool) -> None:
    if not isinstance(name, str) or not name:
        raise SolverError(str(name), "solver name must be a non-empty string")
    if name in _REGISTRY and not replace:
        raise SolverError(name, "already registered (pass replace=True to override)")
    _REGISTRY[name] = registration
    _AVAILABLE.pop(name, None)
    UNAVAILABLE_REASONS.pop(name, None)


def register_solver(name: str, factory: SolverFactory, *,
                    is_available: Callable[[], bool] | None = None,
                    replace: bool = False) -> None:
    """Register a backend under ``name``.

    Args:
        name: Registry name, conventionally ``"<family>:<backend>"``.
        factory: ``factory(name, options, primal_tol) -> QPSolver``.
        is_available: Returns True when the backend is installed and loadable (called once,
            lazily; an exception counts as unavailable). None means always available.
        replace: Allow replacing an existing registration.

    Raises:
        SolverError: ``name`` is already registered and ``replace`` is False.
    """
    _register(name, _Registration(factory, is_available or (lambda: True), None), replace)


def register_backend(spec: BackendSpec, *, replace: bool = False) -> None:
    """Register ``spec`` as ``spec.registry_name``, served by its interface's adapter.

    Availability is the adapter's check on ``spec.name`` (installed in qpsolvers / a
    loadable CasADi conic plugin).

    Raises:
        SolverError: The name is already registered and ``replace`` is False.
    """
    adapter = ADAPTERS[spec.interface]

    def factory(name: str, options: Mapping[str, Any] | None, primal_tol: float) -> QPSolver:
        return adapter(name, options, primal_tol, spec=spec)

    def is_available() -> bool:
        return adapter.is_available(spec)

    _register(spec.registry_name, _Registration(factory, is_available, spec), replace)


def _is_available(name: str) -> bool:
    if name not in _AVAILABLE:
        try:
            ok = bool(_REGISTRY[name].is_available())
            if not ok:
                UNAVAILABLE_REASONS[name] = "backend not installed or not loadable"
        except Exception as exc:  # a broken install: record why, report as unavailable
            ok = False
            UNAVAILABLE_REASONS[name] = f"{type(exc).__name__}: {exc}"
        _AVAILABLE[name] = ok
    return _AVAILABLE[name]


def available_solvers() -> list[str]:
    """Registered solver names whose backend is installed and loadable, in registry order."""
    return [name for name in _REGISTRY if _is_available(name)]


def backend_spec(name: str) -> BackendSpec:
    """The spec registered as ``name`` (installed or not).

    Raises:
        SolverNotFound: ``name`` is not registered.
        SolverError: ``name`` was registered with :func:`register_solver` (no spec).
    """
    if name not in _REGISTRY:
        raise SolverNotFound(name, available_solvers())
    spec = _REGISTRY[name].spec
    if spec is None:
        raise SolverError(name, "registered by a factory, not by a BackendSpec")
    return spec


def make_solver(name: str, options: Mapping[str, Any] | None = None, *,
                primal_tol: float = DEFAULT_PRIMAL_TOL) -> QPSolver:
    """Create a configured solver.

    Args:
        name: Registry name, e.g. ``"qpsolvers:daqp"`` or ``"casadi:qpoases"``.
        options: Backend options, passed through untouched (see the adapters).
        primal_tol: Absolute primal-residual tolerance for ``QPSolution.found``.

    Raises:
        SolverNotFound: ``name`` is unknown or its backend is not installed; the message
            lists the available names.
        SolverError: The options are rejected up front (not a dict, reserved or unknown
            names where the backend exposes its settings).
    """
    if name not in _REGISTRY or not _is_available(name):
        raise SolverNotFound(name, available_solvers())
    return _REGISTRY[name].factory(name, options, primal_tol)


for _spec in SHIPPED:
    register_backend(_spec)
del _spec
