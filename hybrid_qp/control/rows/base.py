"""The constraint-row extension point: a row type, its two symbolic forms, the registry.

A row type is one class deriving from :class:`ConstraintRow`, in its own module of this
package, registered with :func:`register_row` and listed by name in a formulation file::

    [[qp.rows]]
    kind = "tip_over"
    lambda_min = 0.02

**Symbolic first.** Each step the QP calls every row's numeric path :meth:`~ConstraintRow.numeric`,
which returns a :class:`RowStep`: the row's :class:`RowLayout` at this step (its size, 0
when inactive; the names and shapes of its parameters; for a bound row the decision
variables it bounds), the parameter values, and the names of its rows. The layout fixes the
CasADi structure of the step: the first time a layout is seen, the QP calls
:meth:`~ConstraintRow.symbolic` with CasADi symbols of the decision ``X`` (n_X,) and of the
row's parameters and stacks the expressions it returns into one function of the whole step;
later steps only fill in the parameter values.

**Generated steps.** A row that also implements :meth:`~ConstraintRow.parameters` (its
parameters as CasADi expressions of the step's symbolic inputs, :class:`RowSymbols`) can be
compiled into the whole control step (:mod:`hybrid_qp.control.generated_step`); such a row
promises that its layout depends only on the mode/phase and the legs in contact, not on the
rest of the state. A row without it keeps a formulation on the Python path.

**Two forms** (mink's ``Constraint(G, h)`` and pink's limits are the models):

* :class:`Inequality` ``expr <= upper``, ``expr`` linear in ``X``: rows ``G w <= h`` of the
  backend's problem, in the order the formulation lists the rows.
* :class:`Bounds` ``lower <= X[columns] <= upper``: variable bounds ``lb``/``ub``. Bound rows
  stack in the listed order, each clipped into the interval the rows before it left, so an
  earlier row takes priority where two conflict (``joint_velocity`` before
  ``joint_position``: a joint beyond its position limit moves back at its velocity limit).

Parameters are 2-D (vectors are ``(n, 1)``) and packed column-major, as ``casadi.vec``.
The QP checks each row's expressions once, when it stacks them: an inequality must be linear
in ``X``, and right-hand sides and bounds must depend on the parameters only.
"""

from __future__ import annotations

import abc
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hybrid_qp.config import Fields
from hybrid_qp.control.base import ControlProblem
from hybrid_qp.control.objective import ObjectiveValue
from hybrid_qp.exceptions import HybridQPError
from hybrid_qp.robot.model import KinematicsModel

__all__ = [
    "Bounds",
    "ConstraintRow",
    "Inequality",
    "RowContext",
    "RowLayout",
    "RowStep",
    "RowSymbols",
    "register_row",
    "row_class",
    "row_from_table",
    "row_kinds",
]


@dataclass(frozen=True)
class RowContext:
    """What a row's numeric path may read at one step.

    Attributes:
        model: The robot.
        problem: The step's control problem (partitioned system, measured state, dt).
        objective: (17) at the measured state (tip-over measures and rate rows ``D_z``).
        Y_cmd: (n_d + n_k,) commanded rates ``Y' + kappa E`` of ``Y = (Y_des, Y_kno)``.
    """

    model: KinematicsModel
    problem: ControlProblem
    objective: ObjectiveValue
    Y_cmd: np.ndarray


@dataclass(frozen=True)
class RowSymbols:
    """What a row's symbolic parameter path may read: the generated step's inputs and the
    tip-over quantities as CasADi expressions of them.

    Attributes:
        qj: (n_joints,) joint positions; dt: (1,) control period [s];
        Y_cmd: (n_d + n_k,) commanded rates ``Y' + kappa E``.
        lambdas: (m,) edge measures, D_z: (m, n_z) their rate rows (None with fewer than
            three legs in contact).
        X, Y: Index arrays into ``z`` of ``X`` and ``Y`` (numbers, not symbols).
    """

    qj: ca.SX
    dt: ca.SX
    Y_cmd: ca.SX
    lambdas: ca.SX | None
    D_z: ca.SX | None
    X: np.ndarray
    Y: np.ndarray


@dataclass(frozen=True)
class RowLayout:
    """The shape of a row at one step; equal layouts share one CasADi structure.

    Attributes:
        size: Number of rows (0: the row is inactive at this step).
        params: ``(name, (rows, cols))`` of each parameter, in packing order.
        columns: For a bound row, the indices into ``X`` it bounds (``size`` of them).
    """

    size: int
    params: tuple[tuple[str, tuple[int, int]], ...] = ()
    columns: tuple[int, ...] = ()

    @property
    def inactive(self) -> bool:
        return self.size == 0


@dataclass(frozen=True)
class RowStep:
    """A row's numeric path at one step: its layout, parameter values and row names."""

    layout: RowLayout
    values: Mapping[str, np.ndarray]
    names: list[str]

    def packed(self) -> np.ndarray:
        """The parameter values stacked in layout order, each column-major."""
        parts = []
        for name, shape in self.layout.params:
            v = np.asarray(self.values[name], dtype=float)
            if v.size != shape[0] * shape[1]:
                raise HybridQPError(f"row parameter {name!r} has {v.size} values, its layout "
                                    f"says {shape[0]}x{shape[1]}")
            parts.append(v.reshape(shape, order="F").ravel(order="F"))
        return np.concatenate(parts) if parts else np.zeros(0)


@dataclass(frozen=True)
class Inequality:
    """Rows ``expr <= upper``: expr (m,) linear in X, upper (m,) of the parameters only."""

    expr: ca.SX
    upper: ca.SX


@dataclass(frozen=True)
class Bounds:
    """Variable bounds ``lower <= X[columns] <= upper`` (lower, upper (m,) of the parameters)."""

    columns: tuple[int, ...]
    lower: ca.SX
    upper: ca.SX


class ConstraintRow(abc.ABC):
    """One kind of constraint row of the QP (see the module docstring)."""

    @classmethod
    @abc.abstractmethod
    def from_options(cls, f: Fields) -> ConstraintRow:
        """The row from its ``[[qp.rows]]`` table (``kind`` already read); read every option
        through ``f`` so that bad values name the file and the field."""

    @abc.abstractmethod
    def numeric(self, ctx: RowContext) -> RowStep:
        """This step's layout, parameter values and row names."""

    @abc.abstractmethod
    def symbolic(self, X: ca.SX, p: Mapping[str, ca.SX], layout: RowLayout
                 ) -> Inequality | Bounds:
        """The row's expressions of the decision ``X`` (n_X,) and parameter symbols ``p``
        (one per ``layout.params`` entry, of its shape)."""

    def parameters(self, ctx: RowContext, sym: RowSymbols, step: RowStep
                   ) -> Mapping[str, ca.SX | ca.DM | np.ndarray]:
        """The parameters of :meth:`numeric` as expressions of ``sym`` (one per
        ``step.layout.params`` entry, of its shape), for a generated step.

        ``ctx`` and ``step`` are a numeric step of the same mode/phase and support: read the
        structure (columns, joints) from them, never state values. Optional: the default
        raises NotImplementedError, and the formulation keeps its Python path.
        """
        raise NotImplementedError(f"row {type(self).__name__} has no symbolic parameter path")


_ROWS: dict[str, type[ConstraintRow]] = {}


def register_row(name: str, cls: type[ConstraintRow]) -> None:
    """Register a row type under the ``kind`` a formulation file names it by."""
    _ROWS[name] = cls


def row_kinds() -> list[str]:
    """The registered row kinds, sorted."""
    return sorted(_ROWS)


def row_class(name: str) -> type[ConstraintRow]:
    return _ROWS[name]


def row_from_table(f: Fields) -> ConstraintRow:
    """Build the row a ``[[qp.rows]]`` table describes.

    Raises:
        FormulationError (``f``'s error class): unknown kind (listing the registered ones),
            a bad option or an unknown field, naming the file and the field.
    """
    kind = f.str("kind")
    if kind not in _ROWS:
        raise f.fail("kind", f"unknown row kind {kind!r}; registered: "
                     + ", ".join(row_kinds()), kind)
    row = _ROWS[kind].from_options(f)
    f.check_unknown()
    return row
