"""Reference paths: circle, line, polyline, figure-eight, traversed at constant speed.

Conventions (owned here):

* Positions are horizontal (x, y) [m] in the world frame W; angles [rad]; time [s].
* Every path is a :class:`Path`: its point moves at a constant ``speed`` along its arc
  length (``s = speed * t``, ``s = 0`` at ``t = 0``); the **path frame** at ``t`` has its
  origin on the path, x along the direction of travel (the tangent, yaw ``heading(t)``:
  the robot's heading follows the path), y to the left. ``heading_rate(t) = speed *
  curvature_at(t)`` (curvature > 0 turning left). A robot whose body frame coincides with
  the path frame has its left side (lateral offset ``+b/2``) on the **side track**
  ``point(t) + (b/2) left(t)``, offset exactly along the normal (the parallel curve; it
  exists while ``b/2 < min_radius``).
* **circle** (:class:`CirclePath`, the paper's Section 5): polar angle ``angle(t) =
  start_angle + direction * omega * t`` about ``center``, ``omega = 2 pi / period``;
  ``direction = +1`` is counter-clockwise seen from above (a left turn), ``-1`` clockwise.
  For the counter-clockwise run the **left side is the inner circle** ``r - b/2``. The
  paper's run: ``r = 2.5 m`` in ``400 s``, i.e. ``2 pi 2.5 / 400 = 0.0393 m/s`` (the
  printed "2.35 m/s" is a misprint; see READING_NOTES.md).
* **line** (:class:`LinePath`): from ``start`` with yaw ``heading``; heading constant.
* **polyline** (:class:`PolylinePath`): straight segments through ``waypoints`` joined by
  **circular fillets** of radius ``fillet_radius`` tangent to both segments at each inner
  waypoint (a robot cannot turn on the spot: the heading is continuous, the yaw rate
  ``speed / fillet_radius`` on a fillet); it continues straight past the last waypoint.
* **figure_eight** (:class:`FigureEightPath`): two lobe circles of ``radius`` whose
  centres lie ``separation`` either side of ``center`` along ``axis_heading``, joined by the
  two tangent lines that cross at ``center`` (lines and arcs: exact arc length, constant
  speed); ``separation = radius`` gives two touching circles.
* :meth:`Path.frame` gives the path frame at one time as floats (:class:`PathFrame`: point,
  heading, tangent, left, velocity, yaw rate) and :meth:`Path.side_point_xy` one side point:
  the per-step reference's queries. The circle answers them in closed form with ``math``
  (the operations of its array methods, hence their values to the bit).
* A point's **progress** (:meth:`Path.progress_time`) is the path time of the foot of its
  normal on the path: closed form on the circle; on the piecewise paths the nearest foot
  within :data:`PROJECT_WINDOW` of arc length of an estimate (so that near the crossing of
  a figure-eight a robot keeps its own branch).
* ``[path]`` TOML tables are read by :func:`path_from_config`; angles (``start_angle``,
  ``heading``, ``axis_heading``) are in radians unless the table says ``angle_unit =
  "deg"``, each in [-2 pi, 2 pi] rad ([-360, 360] deg). Keys and ranges per kind:

  - ``circle``: ``radius`` (0, 1e3] m (:data:`MAX_RADIUS`, default 2.5), ``period``
    (0, 1e6] s (:data:`MAX_PERIOD`, default 400), ``center`` entries ``|.| <= 1e4`` m
    (:data:`MAX_COORD`), ``direction`` +1 or -1, ``start_angle`` (default -pi/2);
  - ``line``: ``start = [x, y]`` (``|.| <= 1e4`` m), ``heading`` (0), ``speed``
    (0, 10] m/s (:data:`MAX_SPEED`, default :data:`DEFAULT_SPEED`);
  - ``polyline``: ``waypoints`` 2 to :data:`MAX_WAYPOINTS` points ``[x, y]`` (consecutive
    ones distinct, each turn at most :data:`MAX_TURN`), ``fillet_radius`` (0, 1e3] m
    (0.5; the fillets of each segment must fit on it), ``speed``;
  - ``figure_eight``: ``center``, ``radius`` (0, 1e3] m (1.5), ``separation`` [radius,
    1e3] m (default max(2, radius)), ``axis_heading`` (0), ``direction`` (+1: the first
    lobe turns left), ``speed``.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol, overload, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hybrid_qp.config import Fields, bare_message
from hybrid_qp.exceptions import ScenarioError

__all__ = ["Path", "PathFrame", "CirclePath", "PiecewisePath", "LinePath", "PolylinePath",
           "FigureEightPath", "Segment", "path_from_config", "path_from_dict", "PATH_KINDS",
           "MAX_COORD", "MAX_PERIOD", "MAX_RADIUS", "MAX_SPEED", "MAX_WAYPOINTS", "MAX_TURN",
           "DEFAULT_SPEED", "PROJECT_WINDOW", "wrap_angle"]

PATH_KINDS: tuple[str, ...] = ("circle", "line", "polyline", "figure_eight")
MAX_RADIUS = 1e3
"""Largest path radius [m]."""
MAX_PERIOD = 1e6
"""Longest lap period [s] (the paper's: 400 s)."""
MAX_COORD = 1e4
"""Largest ``|x|``, ``|y|`` of a centre, start or waypoint [m]."""
MAX_SPEED = 10.0
"""Largest speed along a line, polyline or figure-eight [m/s]."""
DEFAULT_SPEED = 0.04
"""Default speed of a line, polyline or figure-eight [m/s] (about the paper's circle's)."""
MAX_WAYPOINTS = 1000
"""Most waypoints of a polyline."""
MAX_TURN = math.radians(170.0)
"""Largest heading change at a polyline waypoint [rad] (a reversal has no fillet)."""
FloatOrArray = float | NDArray[np.float64]


@overload
def wrap_angle(a: float) -> float: ...
@overload
def wrap_angle(a: ArrayLike) -> FloatOrArray: ...
def wrap_angle(a: ArrayLike) -> FloatOrArray:
    """Wrap angles [rad] to ``[-pi, pi)`` (a float: the same operations in ``math``)."""
    if type(a) is float:
        return (a + math.pi) % (2.0 * math.pi) - math.pi
    w = (np.asarray(a, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi
    return float(w) if w.ndim == 0 else w


class PathFrame(NamedTuple):
    """The path frame at one time, as floats (:meth:`Path.frame`): the values of
    ``point``, ``heading`` (wrapped), ``tangent``, ``left``, ``velocity`` and
    ``heading_rate`` at that time [m, rad, m/s, rad/s], in W."""

    x: float
    y: float
    heading: float
    tx: float
    ty: float
    lx: float
    ly: float
    vx: float
    vy: float
    yaw_rate: float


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

    def frame(self, t: float) -> PathFrame:
        """The path frame at one time ``t`` [s] (:class:`PathFrame`), in closed form with
        ``math``: the same operations as the array methods, so the same values. The last
        time's frame is kept (the reference asks for it once per leg)."""
        t = float(t)
        last = self.__dict__.get("_last_frame")
        if last is not None and last[0] == t:
            return last[1]
        a = self.start_angle + self.angular_rate * t
        ux, uy = math.cos(a), math.sin(a)
        d = self.direction
        tx, ty = d * -uy, d * ux
        v = self.speed
        cx, cy = self.center
        f = PathFrame(cx + self.radius * ux, cy + self.radius * uy,
                      wrap_angle(a + self.direction * math.pi / 2.0), tx, ty, -d * ux, -d * uy,
                      v * tx, v * ty, self.angular_rate)
        object.__setattr__(self, "_last_frame", (t, f))  # frozen: not a field, not compared
        return f

    def side_point_xy(self, t: float, lateral_offset: float,
                      longitudinal_offset: float = 0.0) -> tuple[float, float]:
        """:meth:`side_point` at one time ``t`` [s], as floats ``(x, y)`` [m]."""
        f = self.frame(t)
        lon, lat = float(longitudinal_offset), float(lateral_offset)
        qx = f.x + lon * f.tx + lat * f.lx
        qy = f.y + lon * f.ty + lat * f.ly
        return self._closest_xy(qx, qy, lat)

    def _closest_xy(self, qx: float, qy: float, lateral_offset: float) -> tuple[float, float]:
        """:meth:`closest_point` of one point, as floats."""
        cx, cy = self.center
        dx, dy = qx - cx, qy - cy
        rho = math.sqrt(dx * dx + dy * dy)
        ux, uy = (dx / rho, dy / rho) if rho > 0.0 else (1.0, 0.0)
        r = self.side_radius(lateral_offset)
        return cx + r * ux, cy + r * uy

    def progress_time(self, point: ArrayLike, t_near: float) -> float:
        """The path time [s] whose path point lies on the radial line through ``point``.

        Of the candidates one period apart, the one nearest ``t_near`` [s] (the progress of
        a robot that lags or leads the clock: its position along the path, as a time).

        Args:
            point: (2,) horizontal position [m].
            t_near: A time near the answer [s] (e.g. the previous progress).
        """
        if not (type(point) is np.ndarray and point.ndim == 1 and point.shape[0] >= 2):
            point = _points(np.asarray(point, dtype=float)[:2], "progress_time")
        a = math.atan2(float(point[1]) - self.center[1], float(point[0]) - self.center[0])
        t0 = float(t_near)
        d = wrap_angle(a - (self.start_angle + self.angular_rate * t0))
        return t0 + d / self.angular_rate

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
        if isinstance(t, (float, int)):
            return np.array(self.side_point_xy(t, lateral_offset, longitudinal_offset))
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

    # -- the Path protocol (shared with the piecewise paths) -----------------------------
    kind = "circle"

    @property
    def min_radius(self) -> float:
        """Smallest radius of curvature of the path [m] (a side track needs ``|b/2|`` less)."""
        return self.radius

    @property
    def lap_length(self) -> float | None:
        """Length of one lap [m] (the circumference)."""
        return 2.0 * math.pi * self.radius

    def heading_rate(self, t: ArrayLike) -> FloatOrArray:
        """Yaw rate [rad/s] of the path frame at ``t``: ``direction * omega`` (constant)."""
        return _scalar_or(np.full(np.shape(t), self.angular_rate))

    def curvature_at(self, t: ArrayLike) -> FloatOrArray:
        """Signed curvature [1/m] at ``t``: ``direction / r`` (constant)."""
        return _scalar_or(np.full(np.shape(t), self.curvature))

    def side_track(self, t: ArrayLike, lateral_offset: float) -> NDArray[np.float64]:
        """Point (2,) or (..., 2) [m] of the side track ``lateral_offset`` to the left at
        ``t``: ``point(t) + lateral_offset * left(t)`` (on the side circle)."""
        return self.offset_point(t, lateral_offset)

    def side_closest(self, points: ArrayLike, lateral_offset: float,
                     t_near: float | None = None) -> NDArray[np.float64]:
        """Closest point of the side track (the radial projection; ``t_near`` unused)."""
        return self.closest_point(points, lateral_offset)

    def track(self, point: ArrayLike, lateral_offset: float, t_near: float
              ) -> tuple[float, float]:
        """``(heading [rad], steer [m])`` of a wheel at ``point`` (2,) on its side track.

        ``heading``: yaw of the tangent of the side circle through ``point``'s radial line;
        ``steer``: how far the track lies to the left of the point, ``direction *
        (|p - c| - side_radius)`` (positive: steer left). ``t_near`` unused.
        """
        p = np.asarray(point, dtype=float)
        rx, ry = float(p[0]) - self.center[0], float(p[1]) - self.center[1]
        dist = float(np.hypot(rx, ry))  # numpy's hypot (math.hypot rounds differently)
        m = max(dist, 1e-9)
        d = self.direction
        radial_err = dist - self.side_radius(lateral_offset)
        return math.atan2(d * rx / m, d * -ry / m), d * radial_err

    def bounds(self, t_end: float) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` [m] of the whole circle (``t_end`` unused)."""
        cx, cy = self.center
        r = self.radius
        return (cx - r, cx + r, cy - r, cy + r)

    def as_dict(self) -> dict[str, object]:
        """The ``[path]`` table that rebuilds this path (run.json's ``path``)."""
        return dict(kind="circle", center=list(self.center), radius=self.radius,
                    period=self.period, direction=self.direction,
                    start_angle=self.start_angle)


@dataclass(frozen=True)
class Segment:
    """One piece of a piecewise path: a straight line (``kappa = 0``) or a circular arc.

    Attributes:
        s0: Arc length at its start [m].
        p0: Start point (x, y) in W [m].
        h0: Heading (yaw of the tangent) at its start [rad], unwrapped along the path.
        length: Its length [m] (>= 0).
        kappa: Signed curvature [1/m] (> 0 turns left).
    """

    s0: float
    p0: tuple[float, float]
    h0: float
    length: float
    kappa: float

    @property
    def end(self) -> tuple[tuple[float, float], float]:
        """``(end point, end heading)``."""
        p = _segment_point(self.p0, self.h0, self.kappa, np.asarray(self.length))
        return (float(p[0]), float(p[1])), self.h0 + self.kappa * self.length


def _segment_point(p0: tuple[float, float], h0: float, kappa: float | NDArray[np.float64],
                   u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Point (..., 2) at arc length ``u`` from ``p0`` with start heading ``h0``."""
    kappa = np.asarray(kappa, dtype=float)
    h = h0 + kappa * u
    small = np.abs(kappa * u) < 1e-9
    k = np.where(small, 1.0, kappa)
    # the arc's chord (exact); a straight line (or a vanishing turn) by its first terms
    dx = np.where(small, u * np.cos(h0 + 0.5 * kappa * u), (np.sin(h) - math.sin(h0)) / k)
    dy = np.where(small, u * np.sin(h0 + 0.5 * kappa * u), (math.cos(h0) - np.cos(h)) / k)
    return np.stack([p0[0] + dx, p0[1] + dy], axis=-1)


PROJECT_WINDOW = 2.0
"""Half-width [m] of arc length around the estimate that a projection on a piecewise path
searches (a robot near a crossing of a figure-eight keeps its own branch)."""
PROJECT_STEP = 0.05
"""Spacing [m] of the projection's coarse samples (refined by Newton steps)."""


class PiecewisePath:
    """A path made of lines and circular arcs, traversed at constant ``speed`` along its arc
    length ``s = speed * t`` (``s = 0`` at ``t = 0``): the base of the line, polyline and
    figure-eight paths (module docstring). Heading and position are continuous; the
    curvature is piecewise constant.

    An open path (``periodic`` False) continues beyond its ends along the tangent there
    (straight, for ``s < 0`` and ``s > length``); a periodic one repeats every ``length``.

    Args:
        kind: Its ``[path] kind``.
        segments: The pieces in order, each starting where the last ends.
        speed: Speed along the path [m/s] (> 0).
        periodic: Whether the path closes on itself (position and heading mod 2 pi).
        params: The ``[path]`` table that rebuilds it (:meth:`as_dict`).
    """

    def __init__(self, kind: str, segments: Sequence[Segment], speed: float, periodic: bool,
                 params: dict[str, object]) -> None:
        self.kind = kind
        self.segments = tuple(segments)
        self.speed = float(speed)
        self.periodic = bool(periodic)
        self._params = dict(params)
        self._s0 = np.array([sg.s0 for sg in self.segments])
        self._s0_list = [sg.s0 for sg in self.segments]
        self._p0 = np.array([sg.p0 for sg in self.segments])
        self._h0 = np.array([sg.h0 for sg in self.segments])
        self._k = np.array([sg.kappa for sg in self.segments])
        last = self.segments[-1]
        self.length = float(last.s0 + last.length)
        self._end_p, self._end_h = last.end
        self.turn = self._end_h - self.segments[0].h0   # heading gained over the whole path

    # -- arc length ---------------------------------------------------------------------
    @property
    def min_radius(self) -> float:
        """Smallest radius of curvature [m] (inf for straight paths)."""
        k = [abs(sg.kappa) for sg in self.segments if sg.kappa != 0.0 and sg.length > 0.0]
        return 1.0 / max(k) if k else math.inf

    @property
    def lap_length(self) -> float | None:
        """Length of one lap [m] of a periodic path (None for an open one)."""
        return self.length if self.periodic else None

    def s_of(self, t: ArrayLike) -> NDArray[np.float64]:
        """Arc length [m] at time ``t`` [s]: ``speed * t``."""
        return self.speed * np.asarray(t, dtype=float)

    def _locate(self, s: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.intp],
                                                      NDArray[np.float64],
                                                      NDArray[np.float64]]:
        """``(u, idx, laps, extra)``: the segment ``idx`` and the arc length ``u`` in it
        of ``s``; ``laps`` the whole laps before (periodic), ``extra`` the straight
        continuation beyond an open path's ends (< 0 before the start, > 0 after the end)."""
        s = np.asarray(s, dtype=float)
        laps = np.zeros_like(s)
        extra = np.zeros_like(s)
        if self.periodic:
            laps = np.floor(s / self.length)
            s = s - laps * self.length
        else:
            extra = np.where(s < 0.0, s, np.where(s > self.length, s - self.length, 0.0))
            s = np.clip(s, 0.0, self.length)
        idx = np.clip(np.searchsorted(self._s0, s, side="right") - 1, 0, len(self.segments) - 1)
        return s - self._s0[idx], idx, laps, extra

    def _heading_s(self, s: ArrayLike) -> NDArray[np.float64]:
        u, idx, laps, _ = self._locate(np.asarray(s, dtype=float))
        return self._h0[idx] + self._k[idx] * u + laps * self.turn

    def _point_s(self, s: ArrayLike) -> NDArray[np.float64]:
        u, idx, _, extra = self._locate(np.asarray(s, dtype=float))
        h0, kap = self._h0[idx], self._k[idx]
        h = h0 + kap * u
        small = np.abs(kap * u) < 1e-9
        k = np.where(small, 1.0, kap)
        hm = h0 + 0.5 * kap * u
        # the arc's chord (exact); a straight line (or a vanishing turn) by its first terms
        dx = np.where(small, u * np.cos(hm), (np.sin(h) - np.sin(h0)) / k)
        dy = np.where(small, u * np.sin(hm), (np.cos(h0) - np.cos(h)) / k)
        p = self._p0[idx] + np.stack([dx, dy], axis=-1)
        return p + extra[..., None] * np.stack([np.cos(h), np.sin(h)], axis=-1)

    def _kappa_s(self, s: ArrayLike) -> NDArray[np.float64]:
        u, idx, _, extra = self._locate(np.asarray(s, dtype=float))
        return np.where(extra != 0.0, 0.0, self._k[idx])

    # -- the path point (the Path protocol) ---------------------------------------------
    def point(self, t: ArrayLike) -> NDArray[np.float64]:
        """Path point (x, y) [m] at time ``t`` [s]: (2,) or (..., 2)."""
        return self._point_s(self.s_of(t))

    def heading(self, t: ArrayLike, *, wrap: bool = True) -> FloatOrArray:
        """Yaw [rad] of the tangent at ``t`` (``wrap``: to ``[-pi, pi)``; else continuous)."""
        h = self._heading_s(self.s_of(t))
        return wrap_angle(h) if wrap else _scalar_or(h)

    def tangent(self, t: ArrayLike) -> NDArray[np.float64]:
        """Unit vector along the direction of travel, (2,) or (..., 2)."""
        h = self._heading_s(self.s_of(t))
        return np.stack([np.cos(h), np.sin(h)], axis=-1)

    def left(self, t: ArrayLike) -> NDArray[np.float64]:
        """Unit vector to the left of travel (the tangent turned by +90 deg)."""
        h = self._heading_s(self.s_of(t))
        return np.stack([-np.sin(h), np.cos(h)], axis=-1)

    def velocity(self, t: ArrayLike) -> NDArray[np.float64]:
        """Velocity [m/s] of the path point: ``speed * tangent``."""
        return self.speed * self.tangent(t)

    def curvature_at(self, t: ArrayLike) -> FloatOrArray:
        """Signed curvature [1/m] at ``t`` (> 0 turning left; 0 on lines and beyond the
        ends of an open path)."""
        return _scalar_or(self._kappa_s(self.s_of(t)))

    def heading_rate(self, t: ArrayLike) -> FloatOrArray:
        """Yaw rate [rad/s] of the path frame: ``speed * curvature``."""
        return _scalar_or(self.speed * self._kappa_s(self.s_of(t)))

    def body_pose(self, t: ArrayLike) -> NDArray[np.float64]:
        """Planar pose (x [m], y [m], yaw [rad]) of the path frame: (3,) or (..., 3)."""
        p = self.point(t)
        yaw = np.asarray(self.heading(t))
        return np.concatenate([p, yaw[..., None]], axis=-1)

    def offset_point(self, t: ArrayLike, lateral_offset: float,
                     longitudinal_offset: float = 0.0) -> NDArray[np.float64]:
        """A point fixed in the path frame: ``point + lon * tangent + lat * left`` [m]."""
        return (self.point(t) + float(longitudinal_offset) * self.tangent(t)
                + float(lateral_offset) * self.left(t))

    def side_track(self, t: ArrayLike, lateral_offset: float) -> NDArray[np.float64]:
        """Point of the side track ``lateral_offset`` [m] to the left at ``t``: ``point(t) +
        lateral_offset * left(t)``, exactly normal to the tangent (the parallel curve)."""
        return self.offset_point(t, lateral_offset)

    def arc_length(self, t: ArrayLike, lateral_offset: float = 0.0) -> FloatOrArray:
        """Distance [m] along the path by ``t`` (``speed * t``; the side tracks of a
        curved path are longer or shorter: only ``lateral_offset = 0`` is supported)."""
        if lateral_offset != 0.0:
            raise ValueError("arc_length of a side track of a piecewise path is not defined "
                             "in closed form; use lateral_offset = 0")
        return _scalar_or(self.s_of(t))

    # -- projection -----------------------------------------------------------------------
    def _eval(self, s: float) -> tuple[float, float, float, float]:
        """``(x, y, heading, curvature)`` at one arc length ``s`` (scalar, no arrays)."""
        laps = 0.0
        extra = 0.0
        if self.periodic:
            laps = math.floor(s / self.length)
            s -= laps * self.length
        elif s < 0.0:
            extra, s = s, 0.0
        elif s > self.length:
            extra, s = s - self.length, self.length
        k = min(max(bisect.bisect_right(self._s0_list, s) - 1, 0), len(self.segments) - 1)
        sg = self.segments[k]
        u = s - sg.s0
        h = sg.h0 + sg.kappa * u
        if abs(sg.kappa * u) < 1e-9:
            hm = sg.h0 + 0.5 * sg.kappa * u
            x, y = sg.p0[0] + u * math.cos(hm), sg.p0[1] + u * math.sin(hm)
        else:
            x = sg.p0[0] + (math.sin(h) - math.sin(sg.h0)) / sg.kappa
            y = sg.p0[1] + (math.cos(sg.h0) - math.cos(h)) / sg.kappa
        if extra != 0.0:
            return x + extra * math.cos(h), y + extra * math.sin(h), h, 0.0
        return x, y, h + laps * self.turn, sg.kappa

    def _project_s(self, q: NDArray[np.float64], s_near: float) -> float:
        """Arc length of the foot of the normal from ``q`` (2,), the nearest within
        :data:`PROJECT_WINDOW` of ``s_near`` (coarse samples :data:`PROJECT_STEP` apart,
        then Newton steps on ``(q - c(s)) . T(s) = 0`` within the samples' bracket)."""
        w = PROJECT_WINDOW if not self.periodic else min(PROJECT_WINDOW, 0.5 * self.length)
        n = 2 * int(math.ceil(w / PROJECT_STEP)) + 1
        ss = s_near + np.linspace(-w, w, n)
        d = self._point_s(ss) - q
        k = int(np.argmin(np.einsum("ij,ij->i", d, d)))
        s = float(ss[k])
        lo, hi = float(ss[max(k - 1, 0)]), float(ss[min(k + 1, n - 1)])
        qx, qy = float(q[0]), float(q[1])
        for _ in range(8):
            x, y, h, kap = self._eval(s)
            c, sn = math.cos(h), math.sin(h)
            rx, ry = qx - x, qy - y
            f = rx * c + ry * sn
            df = -1.0 + kap * (-rx * sn + ry * c)
            if df > -1e-6:
                break
            s_new = min(max(s - f / df, lo), hi)
            if abs(s_new - s) < 1e-13:
                s = s_new
                break
            s = s_new
        return s

    def progress_time(self, point: ArrayLike, t_near: float) -> float:
        """The path time [s] whose path normal passes through ``point`` (the nearest such
        time within :data:`PROJECT_WINDOW` / ``speed`` of ``t_near``)."""
        q = _points(np.asarray(point, dtype=float)[:2], "progress_time")
        return self._project_s(q, float(self.s_of(t_near))) / self.speed

    def side_closest(self, points: ArrayLike, lateral_offset: float, t_near: float
                     ) -> NDArray[np.float64]:
        """The point (2,) of the side track ``lateral_offset`` nearest ``points`` (2,),
        searched near path time ``t_near``."""
        t = self.progress_time(points, t_near)
        return np.asarray(self.side_track(t, lateral_offset))

    def frame(self, t: float) -> PathFrame:
        """The path frame at one time ``t`` [s] (:class:`PathFrame`)."""
        (x, y), (tx, ty), (lx, ly) = self.point(t), self.tangent(t), self.left(t)
        vx, vy = self.velocity(t)
        return PathFrame(float(x), float(y), float(self.heading(t)), float(tx), float(ty),
                         float(lx), float(ly), float(vx), float(vy),
                         float(self.heading_rate(t)))

    def side_point_xy(self, t: float, lateral_offset: float,
                      longitudinal_offset: float = 0.0) -> tuple[float, float]:
        """:meth:`side_point` at one time ``t`` [s], as floats ``(x, y)`` [m]."""
        x, y = self.side_point(t, lateral_offset, longitudinal_offset)
        return float(x), float(y)

    def side_point(self, t: ArrayLike, lateral_offset: float,
                   longitudinal_offset: float = 0.0) -> NDArray[np.float64]:
        """The point of the side track on the path normal through :meth:`offset_point`: the
        desired position of a wheel/foot ``longitudinal_offset`` ahead of the body centre.
        (2,) (scalar ``t`` only)."""
        t = float(np.asarray(t))
        q = np.asarray(self.offset_point(t, lateral_offset, longitudinal_offset))
        return self.side_closest(q, lateral_offset, t + float(longitudinal_offset) / self.speed)

    def track(self, point: ArrayLike, lateral_offset: float, t_near: float
              ) -> tuple[float, float]:
        """``(heading [rad], steer [m])`` of a wheel at ``point`` on its side track: the
        tangent's yaw at the foot of the normal through ``point`` and ``lateral_offset -
        d``, ``d`` the point's offset to the left of the path (positive: steer left)."""
        q = np.asarray(point, dtype=float)[:2]
        x, y, h, _ = self._eval(self._project_s(q, float(self.s_of(t_near))))
        d = -(float(q[0]) - x) * math.sin(h) + (float(q[1]) - y) * math.cos(h)
        return h, float(lateral_offset) - d

    def lateral_errors(self, points: ArrayLike, lateral_offset: float, t0: float = 0.0
                       ) -> NDArray[np.float64]:
        """Signed distance [m] of each of ``points`` (N, 2), a trajectory in time order, to
        the left of its side track (projections followed from path time ``t0``)."""
        p = _points(points, "lateral_errors")
        out = np.empty(p.shape[0])
        s = float(self.s_of(t0))
        for i, q in enumerate(p):
            s = self._project_s(q, s)
            x, y, h, _ = self._eval(s)
            out[i] = (-(float(q[0]) - x) * math.sin(h) + (float(q[1]) - y) * math.cos(h)
                      - float(lateral_offset))
        return out

    def progress(self, points: ArrayLike, t0: float = 0.0) -> NDArray[np.float64]:
        """Arc length [m] of the projection of each of ``points`` (N, 2) (a trajectory in
        time order, followed from path time ``t0``)."""
        p = _points(points, "progress")
        out = np.empty(p.shape[0])
        s = float(self.s_of(t0))
        for i, q in enumerate(p):
            s = out[i] = self._project_s(q, s)
        return out

    def bounds(self, t_end: float) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` [m] of the path points over ``[0, t_end]`` s."""
        n = max(int(float(self.s_of(t_end)) / 0.05), 1) + 1
        p = self.point(np.linspace(0.0, float(t_end), min(n, 200001)))
        return (float(p[:, 0].min()), float(p[:, 0].max()), float(p[:, 1].min()),
                float(p[:, 1].max()))

    def as_dict(self) -> dict[str, object]:
        """The ``[path]`` table that rebuilds this path (run.json's ``path``)."""
        return dict(self._params)


def _bad(cls: str, field: str, message: str, value: object) -> ScenarioError:
    return ScenarioError(message, cls, field, value)


def _check_speed(cls: str, speed: object) -> float:
    if not _is_real(speed) or not 0.0 < float(speed) <= MAX_SPEED:  # type: ignore[arg-type]
        raise _bad(cls, "speed", f"must be a finite number in (0, {MAX_SPEED}] m/s, got "
                   f"{speed!r}", speed)
    return float(speed)  # type: ignore[arg-type]


def _check_xy(cls: str, field: str, p: object) -> tuple[float, float]:
    if (not isinstance(p, (tuple, list, np.ndarray)) or len(p) != 2
            or not all(_is_real(v) and abs(float(v)) <= MAX_COORD for v in p)):
        raise _bad(cls, field, f"expected (x, y) [m] with |x|, |y| <= {MAX_COORD}, got {p!r}",
                   p)
    return (float(p[0]), float(p[1]))


class LinePath(PiecewisePath):
    """A straight line from ``start`` with yaw ``heading`` [rad], at ``speed`` [m/s]
    (an open path: it continues without end; heading constant, curvature 0)."""

    def __init__(self, start: Sequence[float] = (0.0, 0.0), heading: float = 0.0,
                 speed: float = DEFAULT_SPEED) -> None:
        p0 = _check_xy("LinePath", "start", start)
        if not _is_real(heading) or abs(float(heading)) > 2.0 * math.pi:
            raise _bad("LinePath", "heading", f"must be a finite angle in [-2 pi, 2 pi] rad, "
                       f"got {heading!r}", heading)
        v = _check_speed("LinePath", speed)
        super().__init__("line", [Segment(0.0, p0, float(heading), 0.0, 0.0)], v, False,
                         dict(kind="line", start=list(p0), heading=float(heading), speed=v))


class PolylinePath(PiecewisePath):
    """Straight segments through ``waypoints`` joined by circular fillets of radius
    ``fillet_radius`` [m] tangent to both segments at each inner waypoint (the heading is
    continuous: the robot turns on an arc, never on the spot; the path passes inside each
    inner waypoint, by ``r (1/cos(phi/2) - 1)`` for a turn of ``phi``). It starts at the
    first waypoint heading to the second and continues straight past the last one."""

    def __init__(self, waypoints: Sequence[Sequence[float]], fillet_radius: float = 0.5,
                 speed: float = DEFAULT_SPEED) -> None:
        cls = "PolylinePath"
        if not isinstance(waypoints, (list, tuple, np.ndarray)) or not (
                2 <= len(waypoints) <= MAX_WAYPOINTS):
            raise _bad(cls, "waypoints", f"expected 2 to {MAX_WAYPOINTS} points (x, y), got "
                       f"{waypoints!r}", waypoints)
        pts = [_check_xy(cls, f"waypoints[{k}]", w) for k, w in enumerate(waypoints)]
        if not _is_real(fillet_radius) or not 0.0 < float(fillet_radius) <= MAX_RADIUS:
            raise _bad(cls, "fillet_radius", f"must be a finite number in (0, {MAX_RADIUS}] m, "
                       f"got {fillet_radius!r}", fillet_radius)
        r = float(fillet_radius)
        v = _check_speed(cls, speed)
        P = np.array(pts)
        d = np.diff(P, axis=0)
        lens = np.hypot(d[:, 0], d[:, 1])
        for k, n in enumerate(lens):
            if n < 1e-6:
                raise _bad(cls, f"waypoints[{k + 1}]", f"repeats waypoints[{k}] {pts[k]}: "
                           "consecutive waypoints must differ", pts[k + 1])
        head = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        turn = np.diff(head)
        tan_len = np.zeros(len(pts))           # fillet tangent length at each waypoint
        for k, phi in enumerate(turn, start=1):
            if abs(phi) > MAX_TURN:
                raise _bad(cls, f"waypoints[{k}]", f"turns by {math.degrees(phi):.1f} deg "
                           f"(at most {math.degrees(MAX_TURN):.0f} deg: a path cannot "
                           "reverse)", pts[k])
            tan_len[k] = r * math.tan(0.5 * abs(phi))
        for k, n in enumerate(lens):
            if tan_len[k] + tan_len[k + 1] > n * (1.0 + 1e-12):
                raise _bad(cls, "fillet_radius", f"fillets of radius {r!r} m do not fit on "
                           f"the segment waypoints[{k}] -> waypoints[{k + 1}] ({n:.4g} m long, "
                           f"the fillets need {tan_len[k] + tan_len[k + 1]:.4g} m)", r)
        segs: list[Segment] = []
        s = 0.0
        p: tuple[float, float] = pts[0]
        for k in range(len(lens)):
            h = float(head[k])
            straight = float(lens[k] - tan_len[k] - tan_len[k + 1])
            segs.append(Segment(s, p, h, max(straight, 0.0), 0.0))
            p, _ = segs[-1].end
            s += segs[-1].length
            if k + 1 < len(lens) and turn[k] != 0.0:
                phi = float(turn[k])
                segs.append(Segment(s, p, h, r * abs(phi), math.copysign(1.0 / r, phi)))
                p, _ = segs[-1].end
                s += segs[-1].length
        super().__init__("polyline", segs, v, False,
                         dict(kind="polyline", waypoints=[list(w) for w in pts],
                              fillet_radius=r, speed=v))


class FigureEightPath(PiecewisePath):
    """A figure-eight: two lobe circles of radius ``radius`` [m] whose centres lie
    ``separation`` [m] (>= radius) either side of ``center`` along the axis of yaw
    ``axis_heading`` [rad], joined by the two straight lines through ``center`` tangent to
    both (they cross at ``center`` at the angle ``2 asin(radius / separation)``;
    ``separation = radius`` gives two circles touching at ``center``).

    It starts at ``center`` heading along the axis rotated by ``-direction * asin(r/d)``;
    ``direction = +1`` turns left (counter-clockwise) round the first lobe (the one ahead on
    the axis), then right round the other. One lap: ``4 l + 2 r (pi + 2 beta)`` with ``l =
    sqrt(d^2 - r^2)``, ``beta = asin(r/d)``; the net heading change per lap is 0."""

    def __init__(self, center: Sequence[float] = (0.0, 0.0), radius: float = 1.5,
                 separation: float = 2.0, axis_heading: float = 0.0, direction: int = 1,
                 speed: float = DEFAULT_SPEED) -> None:
        cls = "FigureEightPath"
        c = _check_xy(cls, "center", center)
        if not _is_real(radius) or not 0.0 < float(radius) <= MAX_RADIUS:
            raise _bad(cls, "radius", f"must be a finite number in (0, {MAX_RADIUS}] m, got "
                       f"{radius!r}", radius)
        R = float(radius)
        if not _is_real(separation) or not R <= float(separation) <= MAX_RADIUS:
            raise _bad(cls, "separation", f"must be a finite number in [radius = {R!r}, "
                       f"{MAX_RADIUS}] m (the lobes may touch, not overlap), got "
                       f"{separation!r}", separation)
        D = float(separation)
        if not _is_real(axis_heading) or abs(float(axis_heading)) > 2.0 * math.pi:
            raise _bad(cls, "axis_heading", f"must be a finite angle in [-2 pi, 2 pi] rad, "
                       f"got {axis_heading!r}", axis_heading)
        if isinstance(direction, bool) or direction not in (1, -1):
            raise _bad(cls, "direction", f"must be +1 (first lobe to the left) or -1, got "
                       f"{direction!r}", direction)
        v = _check_speed(cls, speed)
        beta = math.asin(min(R / D, 1.0))
        half = math.sqrt(max(D * D - R * R, 0.0))      # centre -> tangent point
        arc = R * (math.pi + 2.0 * beta)
        k = direction / R
        segs: list[Segment] = []
        s, p, h = 0.0, c, float(axis_heading) - direction * beta
        for length, kap in ((half, 0.0), (arc, k), (2.0 * half, 0.0), (arc, -k), (half, 0.0)):
            segs.append(Segment(s, p, h, length, kap))
            p, h = segs[-1].end
            s += length
        super().__init__("figure_eight", segs, v, True,
                         dict(kind="figure_eight", center=list(c), radius=R, separation=D,
                              axis_heading=float(axis_heading), direction=int(direction),
                              speed=v))
        self.center = c
        self.radius = R
        self.separation = D
        self.direction = int(direction)
        self.crossing_angle = 2.0 * beta
        """Angle [rad] between the two straight lines at the crossing."""


@runtime_checkable
class Path(Protocol):
    """What a reference path offers (implemented by :class:`CirclePath` and the
    :class:`PiecewisePath` kinds). Times [s], lengths [m], angles [rad], in W; the path
    point moves at constant ``speed`` along its arc length; ``left`` is the tangent turned
    by +90 deg; a side track ``lateral_offset`` to the left is ``point + lat * left``."""

    kind: str

    @property
    def speed(self) -> float: ...
    @property
    def min_radius(self) -> float: ...
    @property
    def lap_length(self) -> float | None: ...
    def point(self, t: ArrayLike) -> NDArray[np.float64]: ...
    def heading(self, t: ArrayLike, *, wrap: bool = True) -> FloatOrArray: ...
    def heading_rate(self, t: ArrayLike) -> FloatOrArray: ...
    def curvature_at(self, t: ArrayLike) -> FloatOrArray: ...
    def tangent(self, t: ArrayLike) -> NDArray[np.float64]: ...
    def left(self, t: ArrayLike) -> NDArray[np.float64]: ...
    def velocity(self, t: ArrayLike) -> NDArray[np.float64]: ...
    def body_pose(self, t: ArrayLike) -> NDArray[np.float64]: ...
    def frame(self, t: float) -> PathFrame: ...
    def side_point_xy(self, t: float, lateral_offset: float,
                      longitudinal_offset: float = 0.0) -> tuple[float, float]: ...
    def offset_point(self, t: ArrayLike, lateral_offset: float,
                     longitudinal_offset: float = 0.0) -> NDArray[np.float64]: ...
    def side_track(self, t: ArrayLike, lateral_offset: float) -> NDArray[np.float64]: ...
    def side_point(self, t: ArrayLike, lateral_offset: float,
                   longitudinal_offset: float = 0.0) -> NDArray[np.float64]: ...
    def side_closest(self, points: ArrayLike, lateral_offset: float,
                     t_near: float) -> NDArray[np.float64]: ...
    def progress_time(self, point: ArrayLike, t_near: float) -> float: ...
    def track(self, point: ArrayLike, lateral_offset: float, t_near: float
              ) -> tuple[float, float]: ...
    def bounds(self, t_end: float) -> tuple[float, float, float, float]: ...
    def as_dict(self) -> dict[str, object]: ...


def path_from_config(fields: Fields) -> Path:
    """Build the reference path from a ``[path]`` table (keys and ranges: module docstring).

    Args:
        fields: The ``[path]`` table (e.g. ``scenario_fields.table("path")``); re-read with
            ``error=ScenarioError`` so every error names the file and the field.

    Raises:
        ScenarioError: on a missing, unknown or bad field, or a polyline whose fillets do
            not fit (naming ``path.fillet_radius`` or the waypoint).
    """
    f = Fields(fields.data, fields.source, fields.path, ScenarioError)
    kind = f.str("kind", "circle", choices=PATH_KINDS)
    scale = math.pi / 180.0 if f.str("angle_unit", "rad", choices=("rad", "deg")) == "deg" \
        else 1.0
    unit = "deg" if scale != 1.0 else "rad"
    turn = 360.0 if scale != 1.0 else 2.0 * math.pi   # one turn, in the table's unit
    path: Path
    try:
        if kind == "circle":
            radius = f.float("radius", 2.5, min=0.0, strict_min=True, max=MAX_RADIUS, unit="m")
            period = f.float("period", 400.0, min=0.0, strict_min=True, max=MAX_PERIOD,
                             unit="s")
            center: Sequence[float] = f.vector("center", [0.0, 0.0], length=2,
                                               min=-MAX_COORD, max=MAX_COORD, unit="m")
            direction = _direction(f)
            start = f.float("start_angle", -math.pi / 2.0 / scale, min=-turn, max=turn,
                            unit=unit) * scale
            path = CirclePath((center[0], center[1]), radius, period, start, direction)
        elif kind == "line":
            start_p = f.vector("start", [0.0, 0.0], length=2, min=-MAX_COORD, max=MAX_COORD,
                               unit="m")
            heading = f.float("heading", 0.0, min=-turn, max=turn, unit=unit) * scale
            path = LinePath(start_p, heading, _speed(f))
        elif kind == "polyline":
            raw = f.data.get("waypoints")
            n = len(raw) if isinstance(raw, list) else 0
            if not isinstance(raw, list) or not 2 <= n <= MAX_WAYPOINTS:
                raise f.fail("waypoints", f"expected a list of 2 to {MAX_WAYPOINTS} points "
                             f"[x, y] [m], got {raw!r}", raw)
            wps = f.matrix("waypoints", (n, 2), min=-MAX_COORD, max=MAX_COORD, unit="m")
            fillet = f.float("fillet_radius", 0.5, min=0.0, strict_min=True, max=MAX_RADIUS,
                             unit="m")
            path = PolylinePath(wps, fillet, _speed(f))
        else:  # figure_eight
            center = f.vector("center", [0.0, 0.0], length=2, min=-MAX_COORD, max=MAX_COORD,
                              unit="m")
            radius = f.float("radius", 1.5, min=0.0, strict_min=True, max=MAX_RADIUS, unit="m")
            sep = f.float("separation", max(2.0, radius), min=radius, max=MAX_RADIUS, unit="m")
            axis = f.float("axis_heading", 0.0, min=-turn, max=turn, unit=unit) * scale
            path = FigureEightPath(center, radius, sep, axis, _direction(f), _speed(f))
    except ScenarioError as exc:
        if exc.source in ("LinePath", "PolylinePath", "FigureEightPath", "CirclePath"):
            raise f.fail(exc.field or "kind", bare_message(exc), exc.value) from None
        raise
    f.check_unknown()
    return path


def path_from_dict(data: dict[str, object], source: str = "run.json") -> Path:
    """Rebuild a path from its :meth:`Path.as_dict` table (e.g. ``run.json["path"]``;
    other keys, such as ``track_width``, are ignored)."""
    keep = {k: v for k, v in data.items() if k in _PATH_KEYS}
    return path_from_config(Fields(keep, source, "path", ScenarioError))


def _direction(f: Fields) -> int:
    direction = f.int("direction", 1)
    if direction not in (1, -1):
        raise f.fail("direction", f"must be 1 (counter-clockwise) or -1 (clockwise), got "
                     f"{direction!r}", direction)
    return direction


def _speed(f: Fields) -> float:
    return f.float("speed", DEFAULT_SPEED, min=0.0, strict_min=True, max=MAX_SPEED, unit="m/s")


_PATH_KEYS = ("kind", "angle_unit", "radius", "period", "center", "direction", "start_angle",
              "start", "heading", "speed", "waypoints", "fillet_radius", "separation",
              "axis_heading")
