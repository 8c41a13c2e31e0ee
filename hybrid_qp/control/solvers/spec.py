"""BackendSpec: every fact about one backend behind one interface, in one frozen record.

The two adapters (:mod:`~hybrid_qp.control.solvers.qpsolvers_interface`,
:mod:`~hybrid_qp.control.solvers.casadi_interface`) are generic: whatever differs between
backends -- the matrix format it is given, whether it takes a warm start, how its status
reads, its default options, hooks for its quirks -- is a field here, read by the adapter.
The tests read the same record for the options that drive a backend to a tight solution and
the accuracy it then reaches (:class:`Accuracy`), so each tolerance is written once, beside
the backend it describes.

Options are in the backend's registry format: keyword arguments of
:func:`qpsolvers.solve_problem` for ``"qpsolvers"``, the conic plugin's ``opts`` dict
(nested plugin dicts such as ``{"osqp": {...}}``) for ``"casadi"``.

A new backend is one module in ``backends/`` defining its spec(s) plus one entry in
``backends.SHIPPED``; a spec can also be registered at run time with
:func:`~hybrid_qp.control.solvers.registry.register_backend`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal, TypeAlias

from hybrid_qp.exceptions import SolverError

__all__ = ["INTERFACES", "MATRIX_FORMATS", "Accuracy", "BackendSpec", "Interface",
           "MatrixFormat", "StatusReader"]

Interface: TypeAlias = Literal["qpsolvers", "casadi", "direct"]
MatrixFormat: TypeAlias = Literal["dense", "sparse", "either"]
StatusReader: TypeAlias = Callable[[Any], tuple[str, int | None]]
"""``read(solution: qpsolvers.Solution) -> (status, iterations or None)``."""

INTERFACES: tuple[Interface, ...] = ("qpsolvers", "casadi", "direct")
MATRIX_FORMATS: tuple[MatrixFormat, ...] = ("dense", "sparse", "either")

# Fields that only one interface reads: setting one on a spec of the other interface would
# be silently ignored, so it is rejected.
_INTERFACE_ONLY: dict[str, Interface] = {
    "read_status": "qpsolvers",
    "verified_statuses": "qpsolvers",
    "option_names": "qpsolvers",
    "prepare": "qpsolvers",
    "status_map": "casadi",
    "structure_options": "casadi",
    "rebind_results": "casadi",
    "reset_after_failure": "casadi",
}


@dataclass(frozen=True)
class Accuracy:
    """How tightly a backend can be driven, and how close it then gets (the tests' values).

    Attributes:
        tight_options: Options under which the backend converges to ~1e-9 both on the small
            closed-form QPs of ``tests/test_solvers.py`` and on the SILO4 control QPs of
            ``tests/test_control.py`` (QP == pinv law).
        x_tol: Max-abs error in ``x`` expected under ``tight_options`` on the closed-form
            QPs, cold or warm-started (the multipliers get ``100 * x_tol``): the worst
            error measured there, times about 100, to a power of ten. Active-set and
            direct methods end on an exact KKT solve of the final active set (round-off
            only: ~1e-15, hence the default); interior-point, proximal and first-order
            methods stop at their own tolerances, so each spec states its measured value.
    """

    tight_options: Mapping[str, Any] = field(default_factory=dict)
    x_tol: float = 1e-10


@dataclass(frozen=True)
class BackendSpec:
    """One backend reached through one interface; registered as ``"<interface>:<name>"``.

    Attributes:
        name: The backend's name in its interface: the qpsolvers solver name or the CasADi
            conic plugin name.
        interface: ``"qpsolvers"``, ``"casadi"`` or ``"direct"`` (the backend's own API,
            :mod:`hybrid_qp.control.solvers.direct_interface`).
        matrix_format: Storage the qpsolvers adapter hands over: ``"dense"``, ``"sparse"``
            (CSC, converted once per problem and cached on it), or ``"either"`` (the
            problem's own storage unless the ``backend="dense"|"sparse"`` option says
            otherwise). CasADi conics take either: a dense problem gets a dense pattern.
        warm_start: The adapter passes a warm start on (qpsolvers ``initvals``, CasADi
            ``x0``); False: it is dropped and ``extras["warm_start"]`` says so.
        default_options: Options set before the user's (which are merged over them, nested
            dicts one level deep); the interface adds its own (``verbose=False`` /
            ``error_on_fail=False``) underneath.
        read_status: qpsolvers only: reads ``(status, iterations)`` from the
            ``qpsolvers.Solution``; None: ``"solved"``/``"failed"`` and no count.
        verified_statuses: qpsolvers only: statuses (as ``read_status`` names them) that count
            as a backend success although qpsolvers' ``found`` says no; the solution is then
            accepted only if it passes the primal-residual check (``QPSolver.solve``), as
            every solution is (e.g. ProxQP's ``PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE`` with
            ``primal_infeasibility_solving``: on a feasible problem it is the solution).
        option_names: qpsolvers only: returns the option names the backend accepts, for a
            backend that would silently ignore unknown ones (checked in ``make_solver``);
            None: the backend rejects unknown names itself.
        prepare: qpsolvers only: called when a solver is created (e.g. to swallow a
            once-per-process banner).
        status_map: CasADi only: the plugin's integer ``return_status`` -> name.
        structure_options: CasADi only: ``f(n, m) -> opts`` describing the problem's
            structure (``n`` variables, ``m`` rows of ``[A; G]``), added when the user set
            none of these options.
        rebind_results: CasADi only: rebind the FunctionBuffer's result arrays before every
            call (a plugin that leaves them unusable after one evaluation).
        reset_after_failure: CasADi only: drop the cached conic after a failed solve (a
            plugin that hot-starts from a working set a failure leaves broken).
        single_iteration_options: Options capping the backend at one iteration (the tests'
            iteration-limit case); None when it has no such option.
        accuracy: The tests' tight options and expected accuracy.

    Raises:
        SolverError: Unknown interface or matrix format, a CasADi spec with a matrix format
            other than ``"either"``, or a field the spec's interface does not read.
    """

    name: str
    interface: Interface
    matrix_format: MatrixFormat = "either"
    warm_start: bool = False
    default_options: Mapping[str, Any] = field(default_factory=dict)
    read_status: StatusReader | None = None
    verified_statuses: frozenset[str] = frozenset()
    option_names: Callable[[], frozenset[str]] | None = None
    prepare: Callable[[], None] | None = None
    status_map: Mapping[int, str] = field(default_factory=dict)
    structure_options: Callable[[int, int], dict[str, Any]] | None = None
    rebind_results: bool = False
    reset_after_failure: bool = False
    single_iteration_options: Mapping[str, Any] | None = None
    accuracy: Accuracy = field(default_factory=Accuracy)

    def __post_init__(self) -> None:
        if self.interface not in INTERFACES:
            raise SolverError(self.registry_name, f"unknown interface {self.interface!r}; "
                                                  f"expected one of {INTERFACES}")
        if self.matrix_format not in MATRIX_FORMATS:
            raise SolverError(self.registry_name, f"unknown matrix format "
                                                  f"{self.matrix_format!r}; expected one of "
                                                  f"{MATRIX_FORMATS}")
        if self.interface == "casadi" and self.matrix_format != "either":
            raise SolverError(self.registry_name, "a CasADi conic takes either storage "
                                                  "(matrix_format must be 'either')")
        for f in dataclasses.fields(self):
            owner = _INTERFACE_ONLY.get(f.name)
            if owner is None or owner == self.interface:
                continue
            default = f.default if f.default_factory is dataclasses.MISSING else (
                f.default_factory())
            if getattr(self, f.name) != default:
                raise SolverError(self.registry_name, f"{f.name} is read by the {owner} "
                                                      "interface only")

    @property
    def registry_name(self) -> str:
        """The name :func:`~hybrid_qp.control.solvers.registry.make_solver` knows it by."""
        return f"{self.interface}:{self.name}"
