"""The controller extension point: Controller, ControlProblem, StepResult.

Both formulations receive the same :class:`ControlProblem` each control step: the
partitioned equation (10) at the measured configuration, the reference rates ``Y'`` of the
desired and known quantities and their position errors ``E`` (eq. 18), and what the
objective and the tip-over constraints need (joint positions, attitude, contacts). A new
formulation implements :class:`Controller` and registers a name with
:func:`register_formulation`.

Success. A step succeeded when :func:`status_ok` says so: its status starts with
``solved`` (``solved``, ``solved:ill_conditioned``, and backends' ``solved_inaccurate``) or
is one of :data:`OK_STATUSES` (case-insensitive). The run's metrics count failures with the
same function.

Solver faults. A scenario can inject solver faults (:mod:`hybrid_qp.sim.faults`) through
:meth:`Controller.set_fault`: the hook is called once at each solve point of the
controller and returns the kind of fault to inject there (one of :data:`FAULT_KINDS`) or
None. The controller realises the fault where its real solver would fail, so that its own
failure handling is exercised (the pinv law: ``nan`` makes its solution NaN, ``fail`` and
``max_iter`` raise ``LinAlgError``; the QP: its backend's result is replaced by a failed one,
``injected:<kind>``, or for ``nan`` by a "found" NaN solution the controller must catch).

Error feedback (resolves the reading note on eq. 20). With ``E = Y_des - Y_msd`` (18), the
reference fed to (10) is ``Y_cmd' = Y' + kappa E``; if (10) holds, ``Y_msd' = Y_cmd'`` and
``E' = Y_des' - Y_msd' = -kappa E``: the error decays as ``exp(-kappa t)``. The printed
``B1 Y_msd' - kappa B1 E`` would give ``E' = +kappa E`` with the paper's own E.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hybrid_qp.partition import PartitionedSystem

__all__ = [
    "FAULT_KINDS",
    "OK_STATUSES",
    "ControlProblem",
    "StepResult",
    "Controller",
    "SolverFaultHook",
    "status_ok",
    "register_formulation",
    "formulation_names",
    "formulation_factory",
]

#: Statuses counted as a successful solve besides those starting with "solved".
OK_STATUSES: frozenset[str] = frozenset({"ok", "optimal", "success", "succeeded"})

#: Kinds of injected solver fault a :data:`SolverFaultHook` returns.
FAULT_KINDS = ("fail", "nan", "max_iter")

#: Called once at each solve point; returns the fault kind to inject there or None.
SolverFaultHook = Callable[[], str | None]


def status_ok(status: str) -> bool:
    """True when a step's (or a backend's) status counts as a success (module docstring)."""
    s = status.strip().lower()
    return s.startswith("solved") or s in OK_STATUSES


@dataclass
class ControlProblem:
    """One control step's data.

    Attributes:
        system: Eq. (10) at the measured configuration.
        Y_rate: (n_d + n_k,) feed-forward rates of ``Y = (Y_des, Y_kno)``.
        E: (n_d + n_k,) position errors ``Y_ref - Y_msd`` (0 where a quantity has none).
        qj: (n_joints,) measured joint positions [rad, m].
        R_world_B: (3, 3) measured body attitude.
        contact_legs: Indices (into ``model.legs``) of the legs in contact.
        dt: Control period [s].
        t: Time [s].
    """

    system: PartitionedSystem
    Y_rate: np.ndarray
    E: np.ndarray
    qj: np.ndarray
    R_world_B: np.ndarray
    contact_legs: list[int]
    dt: float
    t: float = 0.0


@dataclass
class StepResult:
    """What a controller returns for one step.

    Attributes:
        x_act: (n_a,) actuated rates.
        x_unk: (n_u,) estimated unknown rates.
        z: (n_z,) every quantity rate (X from the solve, Y as commanded).
        qj_dot: (n_joints,) joint rate command: actuated joints and wheel spins
            (``end.vx / r``), zero elsewhere.
        body_twist: (6,) the body twist the command implies, LOCAL ``(v, w)`` in B
            [m/s, rad/s]: ``T_b`` of (10) times the body rates of ``z``; zeros for the
            ``stop`` fallback (the runner measures the plant's motion beyond it).
        status: ``solved`` on success (see :func:`status_ok`); otherwise ``failed:`` and
            the backend's status or an error tag.
        solver: Name of the backend (``pinv`` for the pseudo-inverse law).
        fallback: The fallback command used (``""`` when none), e.g. ``pinv`` or ``stop``.
        build_time, solve_time: [s].
        active: Names of the active inequality rows.
        eq_residual: ``max |A X - B Y_cmd|``.
        extras: Formulation-specific data (objective value, tip-over margin, ...).
    """

    x_act: np.ndarray
    x_unk: np.ndarray
    z: np.ndarray
    qj_dot: np.ndarray
    body_twist: np.ndarray
    status: str
    solver: str
    fallback: str = ""
    build_time: float = 0.0
    solve_time: float = 0.0
    active: list[str] = field(default_factory=list)
    eq_residual: float = 0.0
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """Whether the step succeeded (:func:`status_ok` of ``status``)."""
        return status_ok(self.status)


class Controller(Protocol):
    """A control formulation: turns a :class:`ControlProblem` into a :class:`StepResult`."""

    name: str

    def step(self, problem: ControlProblem) -> StepResult: ...

    def reset(self) -> None: ...

    def set_fault(self, hook: SolverFaultHook | None) -> None:
        """Install (None: remove) the solver fault hook (see the module docstring)."""


_REGISTRY: dict[str, Callable[..., Controller]] = {}


def register_formulation(name: str, factory: Callable[..., Controller]) -> None:
    """Register ``factory(model, formulation_config) -> Controller`` under ``name``."""
    _REGISTRY[name] = factory


def formulation_names() -> list[str]:
    return sorted(_REGISTRY)


def formulation_factory(name: str) -> Callable[..., Controller]:
    return _REGISTRY[name]
