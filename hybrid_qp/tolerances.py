"""The project's numeric tolerances, in one place, each with the reason for its size.

Units: [rad] for revolute joints, [m] for prismatic ones.
"""

from __future__ import annotations

__all__ = ["LIMIT_TOL", "LOGGED_LIMIT_TOL", "RATE_TOL"]

#: Plant: a command that ends this close beyond a joint limit is a solver's round-off; it is
#: executed as commanded (not clamped) and not counted as a violation.
LIMIT_TOL = 1e-9

#: Plant: a commanded joint rate within this RELATIVE margin of its velocity limit
#: (``|q_dot| <= v (1 + RATE_TOL)``) is a solver's round-off: the QP's velocity rows hold to
#: the solver tolerance (``eps = 1e-8`` in the shipped OSQP settings, round-off for the
#: active-set solvers); it is executed as commanded and not counted as a violation.
RATE_TOL = 1e-6

#: Metrics recomputed from a run's log: joint positions are logged with 6 decimals
#: (:data:`hybrid_qp.rundir.COLUMNS`) and integrators land on a limit with round-off (about
#: 1e-7 rad seen), so an excess below this is rounding, not a violation.
LOGGED_LIMIT_TOL = 1e-6
