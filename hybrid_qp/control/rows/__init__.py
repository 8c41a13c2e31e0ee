"""Constraint rows of the QP: one row type per module, symbolic first (see ``base``).

Built-in kinds: ``joint_velocity``, ``joint_position`` (bounds on joint rates) and
``tip_over`` (inequality rows). A new kind is one module here (or anywhere) defining a
:class:`ConstraintRow` (:class:`JointSetRow` for a bound row over a joint set) and calling
:func:`register_row`; a formulation file lists it in ``[[qp.rows]]``. Importing this
package registers the built-in kinds.
"""

from __future__ import annotations

from hybrid_qp.control.rows.base import (
    Bounds,
    ConstraintRow,
    Inequality,
    RowContext,
    RowLayout,
    RowStep,
    RowSymbols,
    register_row,
    row_class,
    row_from_table,
    row_kinds,
)
from hybrid_qp.control.rows.joint_position import MAX_LIMIT_MARGIN, JointPositionRow
from hybrid_qp.control.rows.joint_set import JOINT_SETS, JointSetRow
from hybrid_qp.control.rows.joint_velocity import JointVelocityRow
from hybrid_qp.control.rows.tip_over import MAX_RECOVERY, TipOverRow

__all__ = [
    "JOINT_SETS",
    "MAX_LIMIT_MARGIN",
    "MAX_RECOVERY",
    "Bounds",
    "ConstraintRow",
    "Inequality",
    "JointPositionRow",
    "JointSetRow",
    "JointVelocityRow",
    "RowContext",
    "RowLayout",
    "RowStep",
    "RowSymbols",
    "TipOverRow",
    "register_row",
    "row_class",
    "row_from_table",
    "row_kinds",
]
