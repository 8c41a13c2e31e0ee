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
#: the solver's accepted primal residual, up to ``primal_tol = 1e-5`` [rad/s] in the shipped
#: formulations (CasADi's daqp; 6e-6 relative to the 90 deg/s limits; on paper_circle it
#: left 8 steps at 1.000002-1.000003 x the limit); it is executed as commanded and not
#: counted as a violation.
RATE_TOL = 1e-5

#: Metrics recomputed from a run's log: joint positions are logged with 6 decimals
#: (:data:`hybrid_qp.rundir.COLUMNS`) and integrators land on a limit with round-off (about
#: 1e-7 rad seen), so an excess below this is rounding, not a violation.
LOGGED_LIMIT_TOL = 1e-6
