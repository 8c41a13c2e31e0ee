"""The swing-foot trajectory: up, across, down, over the terrain the planner believes.

A swing from the lift-off point ``p0`` to the foothold ``p1`` (W, [m]) runs in three
segments, each a quintic smoothstep (zero velocity and acceleration at both ends, so the
foot stops at the two corners):

1. **up**: vertically from ``p0`` to the apex height ``z_top``;
2. **across**: horizontally, at ``z_top``, from above ``p0`` to above ``p1``;
3. **down**: vertically onto ``p1`` (the final descent is exactly vertical).

``z_top`` clears the highest point of the planner's terrain map under the chord (the segment
``p0 -> p1`` extended by ``extent`` at both ends: the foot's size, e.g. a wheel's radius) by
``clearance``, and both ends by ``lift``. The segment durations are proportional to their
lengths so that the foot's peak speed is ``peak_speed`` (a quintic smoothstep over a length
``L`` in time ``T`` peaks at ``1.875 L / T``); when that takes less than ``min_duration``
all three are stretched to it.

Past its planned end the foot keeps descending vertically at ``descent_speed`` by up to
``max_descent`` (a foothold lower than the map said): a swing ends on contact, which the
plant detects (:mod:`hybrid_qp.sim.plant`), not on the clock (:mod:`hybrid_qp.sim.gait`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybrid_qp.sim.terrain import Terrain

__all__ = ["PEAK", "SwingTrajectory", "highest_under", "plan_swing", "smooth_step"]

PEAK = 1.875  # peak of the quintic smoothstep's derivative: max speed = PEAK * L / T
_SAMPLE = 0.01  # [m] spacing of the terrain samples under the chord


def smooth_step(s: float) -> tuple[float, float]:
    """Quintic smoothstep ``(S(s), dS/ds)`` on [0, 1]: zero velocity and acceleration at ends."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


@dataclass(frozen=True)
class SwingTrajectory:
    """One planned swing (module docstring).

    Attributes:
        p0, p1: (3,) lift-off point and foothold in W [m].
        z_top: Apex height [m].
        durations: ``(T_up, T_across, T_down)`` [s].
        descent_speed: Speed of the continued descent past the planned end [m/s].
        max_descent: Longest continued descent below ``p1`` [m].
    """

    p0: np.ndarray
    p1: np.ndarray
    z_top: float
    durations: tuple[float, float, float]
    descent_speed: float
    max_descent: float

    @property
    def duration(self) -> float:
        """Planned duration ``T_up + T_across + T_down`` [s]."""
        return float(sum(self.durations))

    @property
    def lift_time(self) -> float:
        """End of the up segment [s]: before it the foot is leaving the ground."""
        return float(self.durations[0])

    @property
    def descent_exhausted_at(self) -> float:
        """Time [s] after which the continued descent has reached ``max_descent``."""
        if self.descent_speed <= 0.0:
            return self.duration
        return self.duration + self.max_descent / self.descent_speed

    def at(self, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """Foot position (3,) [m] and velocity (3,) [m/s] in W at ``tau`` [s] after lift-off
        (in floats: the same operations as elementwise numpy)."""
        T_up, T_ac, T_dn = self.durations
        (x0, y0, z0), (x1, y1, z1) = self.p0.tolist(), self.p1.tolist()
        top = self.z_top
        if tau < T_up:
            S, dS = smooth_step(tau / T_up)
            p, v = (x0, y0, z0 + S * (top - z0)), (0.0, 0.0, dS * (top - z0) / T_up)
        elif tau < T_up + T_ac:
            S, dS = smooth_step((tau - T_up) / T_ac)
            p = (x0 + S * (x1 - x0), y0 + S * (y1 - y0), top)
            v = (dS * (x1 - x0) / T_ac, dS * (y1 - y0) / T_ac, 0.0)
        elif tau < T_up + T_ac + T_dn:
            S, dS = smooth_step((tau - T_up - T_ac) / T_dn)
            p, v = (x1, y1, top + S * (z1 - top)), (0.0, 0.0, dS * (z1 - top) / T_dn)
        else:  # past the planned end: keep going down until contact (or max_descent)
            extra = (tau - self.duration) * self.descent_speed
            if extra < self.max_descent:
                p, v = (x1, y1, z1 - extra), (0.0, 0.0, -self.descent_speed)
            else:
                p, v = (x1, y1, z1 - self.max_descent), (0.0, 0.0, 0.0)
        return np.array(p), np.array(v)


def highest_under(terrain: Terrain, p0: np.ndarray, p1: np.ndarray, extent: float) -> float:
    """Highest terrain height [m] on the horizontal segment ``p0 -> p1`` extended by
    ``extent`` [m] at both ends (sampled every 1 cm)."""
    a, b = np.asarray(p0, dtype=float)[:2], np.asarray(p1, dtype=float)[:2]
    d = b - a
    n = float(np.linalg.norm(d))
    e = d / n if n > 1e-12 else np.zeros(2)
    s = np.linspace(-extent, n + extent, max(2, int(math.ceil((n + 2 * extent) / _SAMPLE)) + 1))
    pts = a[None, :] + s[:, None] * e[None, :]
    return float(np.max(terrain.height(pts[:, 0], pts[:, 1])))


def plan_swing(p0: np.ndarray, p1: np.ndarray, terrain: Terrain, *, clearance: float,
               lift: float, extent: float, peak_speed: float, min_duration: float,
               descent_speed: float, max_descent: float) -> SwingTrajectory:
    """Plan the swing ``p0 -> p1`` (module docstring; lengths [m], speeds [m/s], times [s]).

    Args:
        p0, p1: (3,) lift-off point and foothold in W.
        terrain: The planner's terrain map.
        clearance: Height of the apex above the highest map point under the chord.
        lift: Least height of the apex above each end.
        extent: The foot's half-size along the chord (terrain sampled that far beyond it).
        peak_speed: Peak foot speed in each segment (> 0).
        min_duration: Least duration of the whole swing.
        descent_speed, max_descent: The continued descent past the planned end.
    """
    p0 = np.asarray(p0, dtype=float).copy()
    p1 = np.asarray(p1, dtype=float).copy()
    z_top = max(highest_under(terrain, p0, p1, extent) + clearance,
                float(max(p0[2], p1[2])) + lift)
    lengths = (z_top - p0[2], float(np.linalg.norm(p1[:2] - p0[:2])), z_top - p1[2])
    times = [PEAK * max(L, 1e-4) / peak_speed for L in lengths]
    total = sum(times)
    if total < min_duration:
        times = [t * min_duration / total for t in times]
    return SwingTrajectory(p0, p1, float(z_top), (times[0], times[1], times[2]),
                           float(descent_speed), float(max_descent))
