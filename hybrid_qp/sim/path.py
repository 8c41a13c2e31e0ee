"""The reference path: a circle traversed at constant speed (paper, Section 5).

Conventions (owned here):

* Positions are horizontal (x, y) [m] in the world frame W; angles [rad]; time [s].
* The path point at time ``t`` sits at polar angle ``angle(t) = start_angle + direction *
  omega * t`` about ``center``, ``omega = 2 pi / period``. ``direction = +1`` is
  counter-clockwise seen from above (a left turn), ``-1`` clockwise.
* The **path frame** at ``t`` has its origin on the circle, x along the direction of travel
  (the tangent, yaw ``heading(t)``), y to the left. A robot whose body frame coincides with
  it has its left side (lateral offset ``+b/2``) on the circle of radius
  ``r - direction * b/2``: for the default counter-clockwise run the **left side is the
  inner circle** ``r - b/2`` and the right side the outer circle ``r + b/2``.
* The paper's run: ``r = 2.5 m`` in ``400 s``, i.e. ``2 pi 2.5 / 400 = 0.0393 m/s`` (the
  printed "2.35 m/s" is a misprint; see READING_NOTES.md).
* ``[path]`` TOML tables are read by :func:`path_from_config`; ``start_angle`` is in
  radians unless the table says ``angle_unit = "deg"``. Ranges: ``radius`` (0, 1e3] m
  (:data:`MAX_RADIUS`), ``period`` (0, 1e6] s (:data:`MAX_PERIOD`), ``center`` entries
  ``|.| <= 1e4`` m (:data:`MAX_COORD`), ``direction`` +1 or -1, ``start_angle``
  [-2 pi, 2 pi] rad ([-360, 360] deg).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hybrid_qp.config import Fields
from hybrid_qp.exceptions import ScenarioError

__all__ = ["CirclePath", "path_from_config", "PATH_KINDS", "MAX_COORD", "MAX_PERIOD",
           "MAX_RADIUS", "wrap_angle"]

PATH_KINDS: tuple[str, ...] = ("circle",)
MAX_RADIUS = 1e3
"""Largest path radius [m]."""
MAX_PERIOD = 1e6
"""Longest lap period [s] (the paper's: 400 s)."""
MAX_COORD = 1e4
"""Largest ``|x|``, ``|y|`` of the circle centre [m]."""
FloatOrArray = float | NDArray[np.float64]


def wrap_angle(a: ArrayLike) -> FloatOrArray:
    """Wrap angles [rad] to ``[-pi, pi)``."""
    w = (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi
    return float(w) if w.ndim == 0 else w


def _scalar_or(a: NDArray[np.float64]) -> FloatOrArray:
    return float(a) if a.ndim == 0 else a


def _is_real(v: object) -> bool:
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            and math.isfinite(float(v)))


def _points(points: ArrayLike, name: str) -> NDArray[np.float64]:
    p = np.asarray(points, dtype=float)
    if p.ndim < 1 or p.shape[-1] != 2:
        raise ValueError(f"{name}: expected points of shape (..., 2), got {p.shape}")
    return p


@dataclass(frozen=True)
class CirclePath:
    """A circle traversed at constant speed, starting at ``start_angle`` at ``t = 0``.

    Attributes:
        center: (x, y) of the circle centre in W [m].
        radius: Radius ``r`` [m] (> 0).
        period: Time of one lap [s] (> 0).
        start_angle: Polar angle of the path point at ``t = 0`` [rad] (default ``-pi/2``:
            the bottom of the circle, heading +x for a counter-clockwise run).
        direction: ``+1`` counter-clockwise, ``-1`` clockwise.
    """

    center: tuple[float, float] = (0.0, 0.0)
    radius: float = 2.5
    period: float = 400.0
    start_angle: float = -math.pi / 2.0
    direction: int = 1

    def __post_init__(self) -> None:
        def bad(field: str, message: str, value: object) -> ScenarioError:
            return ScenarioError(message, "CirclePath", field, value)

        c = self.center
        if (not isinstance(c, (tuple, list, np.ndarray)) or len(c) != 2
                or not all(_is_real(v) for v in c)):
            raise bad("center", f"expected (x, y) [m], got {c!r}", c)
        object.__setattr__(self, "center", (float(c[0]), float(c[1])))
        for name in ("radius", "period"):
            v = getattr(self, name)
            if not _is_real(v) or v <= 0.0:
                raise bad(name, f"must be a finite number > 0, got {v!r}", v)
        if not _is_real(self.start_angle):
            raise bad("start_angle", f"must be a finite number, got {self.start_angle!r}",
                      self.start_angle)
        if isinstance(self.direction, bool) or self.direction not in (1, -1):
            raise bad("direction", f"must be +1 (counter-clockwise) or -1 (clockwise), got "
                      f"{self.direction!r}", self.direction)
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "period", float(self.period))
        object.__setattr__(self, "start_angle", float(self.start_angle))
        object.__setattr__(self, "direction", int(self.direction))

    # -- constants ------------------------------------------------------------------------
    @property
    def omega(self) -> float:
        """Magnitude of the angular rate about the centre, ``2 pi / period`` [rad/s]."""
        return 2.0 * math.pi / self.period

    @property
    def angular_rate(self) -> float:
        """Signed angular rate ``direction * omega`` [rad/s] (= the body's yaw rate)."""
        return self.direction * self.omega

    @property
    def speed(self) -> float:
        """Speed of the path point, ``r omega`` [m/s]."""
        return self.radius * self.omega

    @property
    def curvature(self) -> float:
        """Signed curvature ``direction / r`` [1/m] (positive for a left turn)."""
        return self.direction / self.radius

    # -- the path point -----------------------------------------------------------------
    def angle(self, t: ArrayLike) -> FloatOrArray:
        """Polar angle [rad] of the path point about the centre at time ``t`` [s] (unwrapped)."""
        return _scalar_or(self.start_angle + self.angular_rate * np.asarray(t, dtype=float))

    def _radial(self, t: ArrayLike) -> NDArray[np.float64]:
        """Outward unit vector (..., 2) at time ``t``."""
        a = np.asarray(self.angle(t))
        return np.stack([np.cos(a), np.sin(a)], axis=-1)

    def point(self, t: ArrayLike) -> NDArray[np.float64]:
        """Path point (x, y) [m] at time ``t`` [s]: shape (2,) or (..., 2)."""
        return np.asarray(self.center) + self.radius * self._radial(t)

    def tangent(self, t: ArrayLike) -> NDArray[np.float64]:
        """Unit vector along the direction of travel (path-frame x), (2,) or (..., 2)."""
        u = self._radial(t)
        return self.direction * np.stack([-u[..., 1], u[..., 0]], axis=-1)

    def left(self, t: ArrayLike) -> NDArray[np.float64]:
        """Unit vector to the left of travel (path-frame y), (2,) or (..., 2).

        Points to the centre for ``direction = +1``, away from it for ``-1``.
        """
        return -self.direction * self._radial(t)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Velocity (dx/dt, dy/dt) [m/s] of the path point, (2,) or (..., 2)."""
        return self.speed * self.tangent(t)

    def heading(self, t: ArrayLike, *, wrap: bool = True) -> FloatOrArray:
        """Yaw [rad] of the tangent (direction of travel) at time ``t``.

        Args:
            t: Time [s].
            wrap: Wrap to ``[-pi, pi)`` (default); ``False`` gives the continuous heading
                ``angle(t) + direction pi/2``.
        """
        h = np.asarray(self.angle(t)) + self.direction * math.pi / 2.0
        return wrap_angle(h) if wrap else _scalar_or(h)

    def body_pose(self, t: ArrayLike) -> NDArray[np.float64]:
        """Planar pose (x [m], y [m], yaw [rad]) of the path frame: (3,) or (..., 3)."""
        p = self.point(t)
        yaw = np.asarray(self.heading(t))
        return np.concatenate([p, yaw[..., None]], axis=-1)

    def progress_time(self, point: ArrayLike, t_near: float) -> float:
        """The path time [s] whose path point lies on the radial line through ``point``.

        Of the candidates one period apart, the one nearest ``t_near`` [s] (the progress of
        a robot that lags or leads the clock: its position along the path, as a time).

        Args:
            point: (2,) horizontal position [m].
            t_near: A time near the answer [s] (e.g. the previous progress).
        """
        p = _points(np.asarray(point, dtype=float)[:2], "progress_time") - np.asarray(self.center)
        a = math.atan2(float(p[1]), float(p[0]))
        d = float(wrap_angle(a - float(self.angle(t_near))))
        return float(t_near) + d / self.angular_rate

    def arc_length(self, t: ArrayLike, lateral_offset: float = 0.0) -> FloatOrArray:
        """Distance [m] travelled by time ``t`` [s] along the circle of ``lateral_offset``
        (default: the path itself, ``speed * t``)."""
        return _scalar_or(self.side_radius(lateral_offset) * self.omega
                          * np.asarray(t, dtype=float))

    def time_at_angle(self, angle: ArrayLike, *, wrap: bool = True) -> FloatOrArray:
        """Time [s] at which the path point reaches polar angle ``angle`` [rad].

        Args:
            angle: Polar angle about the centre [rad].
            wrap: ``True`` (default): the first time in ``[0, period)``, ``angle`` taken
                modulo ``2 pi``. ``False``: ``angle`` is unwrapped (as returned by
                :meth:`angle`) and the result may be negative or exceed ``period``.
        """
        swept = self.direction * (np.asarray(angle, dtype=float) - self.start_angle)
        if wrap:
            swept = swept % (2.0 * math.pi)
        return _scalar_or(swept / self.omega)

    # -- the two sides --------------------------------------------------------------------
    def side_radius(self, lateral_offset: float) -> float:
        """Radius [m] of the circle followed by a point ``lateral_offset`` [m] to the left
        of the path (``+b/2`` = left side): ``r - direction * lateral_offset``.

        Raises:
            ScenarioError: if that radius is not positive (offset wider than the circle).
        """
        r = self.radius - self.direction * float(lateral_offset)
        if not r > 0.0:
            raise ScenarioError(f"lateral offset {lateral_offset!r} m gives a side circle of "
                                f"radius {r!r} m (must be > 0)", "CirclePath",
                                "lateral_offset", lateral_offset)
        return r

    def offset_point(self, t: ArrayLike, lateral_offset: float,
                     longitudinal_offset: float = 0.0) -> NDArray[np.float64]:
        """A point fixed in the path frame: ``point + lon * tangent + lat * left`` [m].

        With ``longitudinal_offset = 0`` it lies on the side circle of radius
        :meth:`side_radius`; otherwise at distance ``sqrt(side_radius^2 + lon^2)`` from the
        centre (see :meth:`side_point` for the matching point on the side circle).

        Returns:
            (2,) or (..., 2) [m].
        """
        lon = float(longitudinal_offset)
        lat = float(lateral_offset)
        return self.point(t) + lon * self.tangent(t) + lat * self.left(t)

    def closest_point(self, points: ArrayLike, lateral_offset: float = 0.0
                      ) -> NDArray[np.float64]:
        """Radial projection of ``points`` (..., 2) [m] on the side circle of
        ``lateral_offset`` (a point at the centre maps to angle 0)."""
        p = _points(points, "closest_point")
        d = p - np.asarray(self.center)
        rho = np.linalg.norm(d, axis=-1, keepdims=True)
        u = np.where(rho > 0.0, d / np.where(rho > 0.0, rho, 1.0), np.array([1.0, 0.0]))
        return np.asarray(self.center) + self.side_radius(lateral_offset) * u

    def side_point(self, t: ArrayLike, lateral_offset: float,
                   longitudinal_offset: float = 0.0) -> NDArray[np.float64]:
        """The point of the side circle on the radial line through
        :meth:`offset_point` ``(t, lateral, longitudinal)``: the desired position of a
        wheel/foot mounted ``longitudinal_offset`` ahead of the body centre. (2,) or (..., 2)."""
        return self.closest_point(self.offset_point(t, lateral_offset, longitudinal_offset),
                                  lateral_offset)

    def radial_error(self, points: ArrayLike, lateral_offset: float = 0.0, *,
                     signed: bool = False) -> FloatOrArray:
        """Distance [m] of ``points`` (..., 2) from the side circle of ``lateral_offset``.

        Args:
            points: Horizontal positions [m], shape (..., 2).
            lateral_offset: Offset of the side to the left of the path [m] (0: the path).
            signed: Return ``|p - c| - side_radius`` (positive outside the circle) instead
                of its absolute value.

        Returns:
            Shape ``points.shape[:-1]`` (a float for a single point).
        """
        p = _points(points, "radial_error")
        e = np.linalg.norm(p - np.asarray(self.center), axis=-1) - self.side_radius(
            lateral_offset)
        return _scalar_or(e if signed else np.abs(e))

    def fraction_completed(self, xy: ArrayLike) -> float:
        """Fraction of a lap swept by a trajectory, in the path's direction.

        The polar angle of each sample about the centre is unwrapped; the result is
        ``direction * (phi[-1] - phi[0]) / (2 pi)``, clipped below at 0 but **not** above:
        a run of several laps gives a value > 1 (two laps: 2). Samples must be dense
        enough that consecutive ones are less than ``pi`` apart in angle.

        Args:
            xy: Samples (N, 2) [m] in time order (e.g. the body or a wheel trajectory).

        Returns:
            Laps completed, ``>= 0`` (0 for fewer than two samples).
        """
        p = np.asarray(xy, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2:
            raise ValueError(f"fraction_completed: expected samples of shape (N, 2), got "
                             f"{p.shape}")
        if p.shape[0] < 2:
            return 0.0
        d = p - np.asarray(self.center)
        phi = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        return max(0.0, float(self.direction * (phi[-1] - phi[0]) / (2.0 * math.pi)))


def path_from_config(fields: Fields) -> CirclePath:
    """Build the reference path from a ``[path]`` table.

    Keys: ``kind = "circle"`` (default), ``radius`` [m] (default 2.5), ``period`` [s]
    (default 400), ``center = [x, y]`` [m] (default [0, 0]), ``direction`` (+1
    counter-clockwise, -1 clockwise; default +1), ``start_angle`` (default -90 deg),
    ``angle_unit = "rad" | "deg"`` (default "rad").

    Args:
        fields: The ``[path]`` table (e.g. ``scenario_fields.table("path")``); re-read with
            ``error=ScenarioError`` so every error names the file and the field.

    Raises:
        ScenarioError: on a missing, unknown or bad field.
    """
    f = Fields(fields.data, fields.source, fields.path, ScenarioError)
    f.str("kind", "circle", choices=PATH_KINDS)
    scale = math.pi / 180.0 if f.str("angle_unit", "rad", choices=("rad", "deg")) == "deg" \
        else 1.0
    radius = f.float("radius", 2.5, min=0.0, strict_min=True, max=MAX_RADIUS, unit="m")
    period = f.float("period", 400.0, min=0.0, strict_min=True, max=MAX_PERIOD, unit="s")
    center: Sequence[float] = f.vector("center", [0.0, 0.0], length=2, min=-MAX_COORD,
                                       max=MAX_COORD, unit="m")
    direction = f.int("direction", 1)
    if direction not in (1, -1):
        raise f.fail("direction", f"must be 1 (counter-clockwise) or -1 (clockwise), got "
                     f"{direction!r}", direction)
    turn = 360.0 if scale != 1.0 else 2.0 * math.pi   # one turn, in the table's unit
    start = f.float("start_angle", -math.pi / 2.0 / scale, min=-turn, max=turn,
                    unit="deg" if scale != 1.0 else "rad") * scale
    f.check_unknown()
    return CirclePath((center[0], center[1]), radius, period, start, direction)
