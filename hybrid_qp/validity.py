"""Validity of a run: the thresholds its checks use, and the verdict of its metrics.

The one documented place of the thresholds (:class:`ValidityThresholds`; a scenario
overrides any of them in its optional ``[validity]`` table, :mod:`hybrid_qp.sim.scenario`)
and of the final status of a run that reached its end (:func:`verdict`):

* ``completed``: every check of :data:`CHECKS` held;
* ``completed:degraded``: the fallback served more than ``degraded_fallback_fraction`` of
  the steps (the other violated checks are listed too);
* ``completed:violations``: some other check failed (listed in ``violations``).

A check whose metric is None (its column not logged) is neither held nor violated: it is
listed in ``not_checked``. The discontinuity thresholds are not a check of the metrics:
the runner ends a run ``failed:discontinuity`` on the first step beyond them. Units: [m],
[rad], fractions in [0, 1], counts of steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["CHECKS", "Check", "ValidityThresholds", "Verdict", "verdict"]


@dataclass(frozen=True)
class ValidityThresholds:
    """The limits of the validity checks (defaults: issue #10's acceptance).

    Attributes:
        penetration_m: Largest penetration of any leg end / wheel disc [m].
        hover_m: Largest hover of a carrying leg end / wheel disc [m].
        jump_m, jump_rad: Largest one-step body motion beyond the commanded one
            (translation [m], rotation [rad]).
        discontinuity_m, discontinuity_rad: A step beyond either ends the run
            ``failed:discontinuity`` [m], [rad].
        degraded_fallback_fraction: Largest fraction of steps served by a fallback.
        rate_violations: Most steps with a joint rate beyond its velocity limit.
        limit_violations: Most steps with a joint commanded beyond its position limit.
        tip_over_events: Most tip-over events (margin < 0) in a run that was not stopped.
        arm_end_error_m: Largest arm-end position error of a tasked arm [m] (a run without
            an arm task does not log it: not checked).
    """

    penetration_m: float = 0.002
    hover_m: float = 0.002
    jump_m: float = 0.005
    jump_rad: float = math.radians(0.5)
    discontinuity_m: float = 0.02
    discontinuity_rad: float = math.radians(5.0)
    degraded_fallback_fraction: float = 0.05
    rate_violations: int = 0
    limit_violations: int = 0
    tip_over_events: int = 0
    arm_end_error_m: float = 0.01

    def as_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Check:
    """One validity check: ``metrics[metric] <= thresholds.<limit>``.

    ``applies_if_present``: the check belongs to a kind of run only (the arm-end error: runs
    with an arm task); a metrics dict without the key at all skips it (neither held nor
    listed in ``not_checked``); a key present with None is not checked, as for the others.
    """

    name: str
    metric: str
    limit: str
    applies_if_present: bool = False


#: The checks of :func:`verdict`, in report order.
CHECKS: tuple[Check, ...] = (
    Check("penetration", "max_penetration_m", "penetration_m"),
    Check("hover", "max_hover_m", "hover_m"),
    Check("body_jump", "max_body_jump_m", "jump_m"),
    Check("body_jump_rotation", "max_body_jump_rad", "jump_rad"),
    Check("fallback_fraction", "fallback_fraction", "degraded_fallback_fraction"),
    Check("rate_violations", "rate_violation_steps", "rate_violations"),
    Check("limit_violations", "limit_violation_steps", "limit_violations"),
    Check("tip_over_events", "tip_over_events", "tip_over_events"),
    Check("arm_end_error", "arm_end_error_max_m", "arm_end_error_m", applies_if_present=True),
)


@dataclass(frozen=True)
class Verdict:
    """The final status of a run that reached its end.

    Attributes:
        status: ``completed``, ``completed:degraded`` or ``completed:violations``.
        violations: ``{"check", "metric", "value", "limit"}`` of each failed check.
        not_checked: Names of the checks whose metric was not logged (None).
    """

    status: str
    violations: tuple[dict[str, Any], ...]
    not_checked: tuple[str, ...]


def verdict(metrics: dict[str, Any], thresholds: ValidityThresholds) -> Verdict:
    """Judge a run's metrics against ``thresholds`` (module docstring)."""
    violations: list[dict[str, Any]] = []
    not_checked: list[str] = []
    for c in CHECKS:
        if c.applies_if_present and c.metric not in metrics:
            continue
        value = metrics.get(c.metric)
        limit = getattr(thresholds, c.limit)
        if not isinstance(value, (int, float)) or isinstance(value, bool) \
                or not math.isfinite(value):
            not_checked.append(c.name)
        elif value > limit:
            violations.append({"check": c.name, "metric": c.metric, "value": value,
                               "limit": limit})
    names = {v["check"] for v in violations}
    status = ("completed:degraded" if "fallback_fraction" in names
              else "completed:violations" if names else "completed")
    return Verdict(status, tuple(violations), tuple(not_checked))
