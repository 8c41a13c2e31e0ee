"""Gait planning and mode switching for a legged hybrid robot.

Nothing here knows a particular robot: the swing order comes from the scenario (by default
the robot file's ``gait_order``), the nominal leg-ends from the model at ``q0``, and the
parameters' defaults are the scenario file's (:mod:`hybrid_qp.sim.scenario`).

* **Crawl gait** (McGhee & Frank 1968; paper Section 5): legs swing one at a time in the
  order of ``GaitConfig.order`` (``n`` legs). Each leg slot of ``cycle / n`` seconds is a
  **shift** phase with all feet down (phase ``none``), in which the body moves so that the
  CoM lies inside the support polygon of the feet that will stay down (a triangle for a
  quadruped), followed by the **swing** of that leg.
* **Swing** (:mod:`hybrid_qp.sim.swing`): up, across at an apex that clears the planner's
  terrain map under the step by ``clearance`` (and both ends by ``swing_height``), then
  vertically down onto the foothold; the segments last as long as a peak foot speed of
  ``foot_speed`` needs (at least the slot's swing time). A swing ends **on contact**: the
  plant reports a swing foot that meets the ground (``touching``) and, once the foot has
  left the ground (past the up segment), the swing ends there and then, with the foothold
  updated to where the foot touched; a foot that has not touched by the planned end keeps
  descending (``descent_speed``, by up to ``max_descent``). The next slot starts when the
  swing ends, so a long swing postpones the schedule instead of being cut short.
* **Footholds**: on the leg's own track (the side track of its nominal lateral offset,
  :meth:`hybrid_qp.sim.path.Path.side_point`), half a cycle of path time ahead of where the
  robot is (the path progress of the centre of the feet,
  :meth:`hybrid_qp.sim.path.Path.progress_time`, not the
  clock: a walk slower than the path does not stretch the steps), and at most ``max_step``
  from the lift-off point (re-projected onto the track); the height comes from the terrain
  map the planner is given (possibly erroneous). On the track, a walk -> roll transition
  leaves each locked wheel on its side track.
* **Defaults from the geometry** (when neither the scenario nor the robot file gives
  them): the swing order is :func:`wave_order` of the nominal footholds (each side back
  to front, the left side first: for SILO4 the paper's crawl order, for a hexapod a
  one-leg-at-a-time wave gait, not a tripod: the crawl swings one leg per slot);
  ``com_shift`` is :func:`default_com_shift` of the nominal footholds.
* **Body**: follows the feet ("the swing leg is the leader and the body the follower"):
  it moves only in the shift phases (a discontinuous crawl), from the centre of the feet
  towards the centroid of the next support polygon (``com_shift`` of the way), and
  holds during the swing. Targets come from the *measured* feet, not the nominal stance:
  after a stretch of rolling the legs are no longer at their nominal offsets, and a target
  computed from the nominal geometry left the CoM outside the next support (paper_circle,
  t = 83 s). Moving the body during a swing carried the CoM towards the support edge of the
  front-leg swings (the margin fell from 0.16 to 0.02 in one swing on short_bump).
* **Mode switching with hysteresis** (paper Section 5): rolling -> walking when
  ``roll^2 + pitch^2 > a + eps``; walking -> rolling at the end of a cycle (all feet down)
  when ``roll^2 + pitch^2 < a - eps``. ``roll``/``pitch`` are those of the **support plane**
  (the least-squares plane through the leg-ends) by default, because the controllers
  level the body in both modes so the body attitude itself no longer reflects the terrain
  (``criterion = "body"`` uses the body attitude, as printed; ``"lookahead"`` the terrain map
  ahead: the height range within ``lookahead`` metres of the body along the path).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybrid_qp.geometry import convex_hull
from hybrid_qp.sim.path import Path
from hybrid_qp.sim.swing import SwingTrajectory, plan_swing, smooth_step
from hybrid_qp.sim.terrain import Terrain

__all__ = [
    "COM_DEPTH_FRACTION",
    "GaitConfig",
    "default_com_shift",
    "wave_order",
    "SwitchConfig",
    "ModeSwitcher",
    "CrawlGait",
    "GaitPhase",
    "smooth_step",
    "support_plane_attitude",
]


def support_plane_attitude(points_W: np.ndarray, yaw: float) -> tuple[float, float]:
    """Roll and pitch [rad] of the least-squares plane through ``points_W`` (m, 3).

    The plane ``z = a x + b y + c`` is expressed in the heading frame of yaw ``yaw``: pitch is
    the slope along the heading (nose up positive for ``R = Rz Ry Rx``: pitch = -atan(slope)),
    roll the slope across it. The slopes ``(a, b)`` solve the normal equations in centred
    coordinates (2 x 2, closed form); points that leave them (nearly) singular (collinear,
    fewer than three) take numpy's minimum-norm least squares.
    """
    P = np.asarray(points_W, dtype=float)
    a, b = _plane_slopes(P)
    cy, sy = math.cos(yaw), math.sin(yaw)
    slope_fwd = a * cy + b * sy
    slope_left = -a * sy + b * cy
    pitch = -math.atan(slope_fwd)
    roll = math.atan(slope_left * math.cos(pitch))
    return roll, pitch


def _plane_slopes(P: np.ndarray) -> tuple[float, float]:
    """``(a, b)`` of the least-squares plane ``z = a x + b y + c`` through ``P`` (m, 3)."""
    xs, ys, zs = P[:, 0].tolist(), P[:, 1].tolist(), P[:, 2].tolist()
    m = len(xs)
    if m >= 3:
        xm, ym, zm = sum(xs) / m, sum(ys) / m, sum(zs) / m
        sxx = sxy = syy = sxz = syz = 0.0
        for x, y, z in zip(xs, ys, zs):
            dx, dy, dz = x - xm, y - ym, z - zm
            sxx += dx * dx
            sxy += dx * dy
            syy += dy * dy
            sxz += dx * dz
            syz += dy * dz
        det = sxx * syy - sxy * sxy
        if det > 1e-12 * sxx * syy:
            return (syy * sxz - sxy * syz) / det, (sxx * syz - sxy * sxz) / det
    M = np.column_stack([P[:, 0], P[:, 1], np.ones(m)])
    (a, b, _), *_ = np.linalg.lstsq(M, P[:, 2], rcond=None)
    return float(a), float(b)


@dataclass(frozen=True)
class GaitConfig:
    """Crawl gait parameters (their defaults are the scenario file's ``[gait]`` table's).

    Attributes:
        order: Leg names in swing order.
        cycle: Duration of one cycle (every leg swings once) [s].
        shift_fraction: Fraction of each leg slot spent shifting the body (all feet down).
        com_shift: Fraction of the way from the body centre to the next support
            polygon's centroid the CoM is moved before a swing.
        swing_height: Least height of the swing apex above each end of the step [m].
        lift_margin: Tip-over margin the next support must have before a foot lifts.
        max_wait: Longest postponement of one swing [s]; then the foot lifts anyway.
        wait_boost: While waiting the CoM shift grows by up to this fraction (over a slot).
        clearance: Height of the swing apex above the highest map point under the step [m].
        foot_speed: Peak swing-foot speed [m/s] (sets the swing's duration).
        max_step: Longest horizontal step from lift-off to foothold [m].
        descent_speed: Speed of the continued descent of a foot not yet down [m/s].
        max_descent: Longest continued descent below the planned foothold [m].
        com_offset: (2,) the CoM's offset from the body origin in B's x, y at ``q0`` [m]
            that the shift targets correct for (scenario ``[gait] target = "com"``: the
            CoM, not the body origin, is put at :meth:`CrawlGait.support_target`'s point;
            ``(0, 0)``, the default ``"body"``, leaves the targets as they were).
    """

    order: tuple[str, ...]
    cycle: float
    shift_fraction: float
    com_shift: float
    swing_height: float
    lift_margin: float
    max_wait: float
    wait_boost: float
    clearance: float
    foot_speed: float
    max_step: float
    descent_speed: float
    max_descent: float
    com_offset: tuple[float, float] = (0.0, 0.0)


COM_DEPTH_FRACTION = 0.3
"""The default CoM shift puts the body target at least this fraction of the way from the
edge of each support polygon to the depth of its feet's centroid (:func:`default_com_shift`)."""


def _depth(poly: np.ndarray, x: np.ndarray) -> float:
    """Signed distance [m] of ``x`` (2,) inside the convex polygon ``poly`` (k, 2) (counter-
    clockwise hull): the least distance to an edge line, negative outside."""
    d = np.inf
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        e = b - a
        n = float(np.hypot(*e))
        if n > 0.0:
            d = min(d, float(e[0] * (x[1] - a[1]) - e[1] * (x[0] - a[0])) / n)
    return float(d)


def wave_order(feet_xy: dict[str, np.ndarray]) -> tuple[str, ...]:
    """The wave gait order of legs whose nominal feet are at ``feet_xy`` (x, y) in B [m]
    (x forward, y left; in the robot's leg order).

    Each side back to front, the left side (``y > 0``) first, then the right (``y <= 0``);
    legs at equal ``x`` keep their order. For four legs at the corners it is the classic
    crawl (left-back, left-front, right-back, right-front: SILO4's order, started one leg
    earlier); for six, the one-leg-at-a-time wave gait (McGhee & Frank 1968).
    """
    xy = {k: np.asarray(v, dtype=float) for k, v in feet_xy.items()}
    left = sorted((k for k in xy if xy[k][1] > 0.0), key=lambda k: float(xy[k][0]))
    right = sorted((k for k in xy if xy[k][1] <= 0.0), key=lambda k: float(xy[k][0]))
    return tuple(left + right)


def default_com_shift(feet_xy: dict[str, np.ndarray], order: tuple[str, ...] | list[str]
                      ) -> float:
    """The CoM shift implied by the support polygons of the nominal footholds.

    For each swing leg ``k`` of ``order``: the support polygon ``P_k`` of the other legs'
    feet (x, y) in B [m], the centre ``c`` of all feet and the centroid ``c_k`` of the
    others. The shift of leg ``k`` is the least ``f`` in [0, 1] that puts ``c + f (c_k - c)``
    at a depth inside ``P_k`` of at least :data:`COM_DEPTH_FRACTION` times the depth of
    ``c_k``; the default is the largest over the legs (0.3 for a rectangle of four feet,
    where ``c`` lies on the diagonal; 0 when ``c`` is already that deep, as for a hexapod's
    five-foot supports). With fewer than three supporting feet there is no polygon: 0.
    """
    xy = {k: np.asarray(v, dtype=float)[:2] for k, v in feet_xy.items()}
    c = np.mean([xy[k] for k in order], axis=0)
    worst = 0.0
    for leg in order:
        others = [xy[k] for k in order if k != leg]
        if len(others) < 3:
            return 0.0
        poly = np.array(convex_hull(np.array(others)))
        if len(poly) < 3:
            continue
        ck = np.mean(others, axis=0)
        target = COM_DEPTH_FRACTION * _depth(poly, ck)
        if _depth(poly, c) >= target:
            continue
        lo, hi = 0.0, 1.0   # the depth is concave along the segment: bisection
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if _depth(poly, c + mid * (ck - c)) >= target:
                hi = mid
            else:
                lo = mid
        worst = max(worst, hi)
    return float(worst)


def _centre(points: list[np.ndarray]) -> np.ndarray:
    """(2,) mean of the points' (x, y): ``np.mean(axis=0)``'s sums (in order, for fewer
    than 8 points) in floats."""
    if len(points) >= 8:
        return np.mean([np.asarray(p, dtype=float)[:2] for p in points], axis=0)
    n = len(points)
    return np.array([sum(float(p[0]) for p in points) / n,
                     sum(float(p[1]) for p in points) / n])


@dataclass(frozen=True)
class SwitchConfig:
    """Mode switching (defaults: the scenario file's ``[switching]`` table's).

    Attributes:
        a, eps: Threshold and hysteresis half-width on ``roll^2 + pitch^2`` [rad^2].
        criterion: ``support_plane``, ``body`` or ``lookahead`` (module docstring).
        lookahead: Distance ahead along the path the ``lookahead`` criterion scans [m].
        lookahead_threshold: Height range within it that means rough terrain [m].
        enabled: False keeps the initial mode.
        initial_mode: ``rolling`` or ``walking``.
    """

    a: float
    eps: float
    criterion: str
    lookahead: float
    lookahead_threshold: float
    enabled: bool
    initial_mode: str


class ModeSwitcher:
    """Rolling/walking decision with hysteresis; walking ends only at a cycle end."""

    def __init__(self, cfg: SwitchConfig) -> None:
        self.cfg = cfg
        self.mode = cfg.initial_mode
        self.switches: list[tuple[float, str]] = []

    def measure(self, roll: float, pitch: float) -> float:
        return roll * roll + pitch * pitch

    def update(self, t: float, roll: float, pitch: float, cycle_end: bool,
               rough_ahead: bool | None = None) -> str:
        """New mode given the criterion value; ``cycle_end``: all feet down after a cycle."""
        if not self.cfg.enabled:
            return self.mode
        c = self.cfg
        if c.criterion == "lookahead" and rough_ahead is not None:
            go_walk, go_roll = rough_ahead, not rough_ahead
        else:
            m = self.measure(roll, pitch)
            go_walk, go_roll = m > c.a + c.eps, m < c.a - c.eps
        if self.mode == "rolling" and go_walk:
            self.mode = "walking"
            self.switches.append((t, "walking"))
        elif self.mode == "walking" and cycle_end and go_roll:
            self.mode = "rolling"
            self.switches.append((t, "rolling"))
        return self.mode


@dataclass
class GaitPhase:
    """The gait's output at one instant.

    Attributes:
        phase: Swing leg name, or ``none`` (all feet down).
        swing: Swing leg name or None.
        foot_p, foot_v: Desired swing-foot position/velocity in W (3,) (None when no swing).
        body_p, body_v: Desired body position/velocity in W, horizontal (2,).
        cycle_end: True at the first instant of a new cycle (all feet down).
        slot: Index of the leg slot in the cycle; cycle: number of completed cycles.
        target: The swing foot's foothold (3,) in W.
        touched: Set on the first call after a swing ended on contact: that leg.
        next_swing: In a shift phase, the leg that lifts next (its support polygon is the
            one the CoM must enter).
    """

    phase: str
    swing: str | None
    foot_p: np.ndarray | None
    foot_v: np.ndarray | None
    body_p: np.ndarray
    body_v: np.ndarray
    cycle_end: bool
    slot: int
    cycle: int
    target: np.ndarray | None = None
    next_swing: str | None = None
    touched: str | None = None


@dataclass
class CrawlGait:
    """Crawl gait over a path. Call :meth:`start` when walking begins, then :meth:`at`.

    Args:
        path: The reference path.
        terrain_map: The terrain the planner believes (heights of footholds).
        nominal_B: {leg: (3,) leg-end position in B at the nominal pose}.
        cfg: Gait parameters.
        foot_extent: Half-size of a foot along the step [m] (a wheel's radius): the terrain
            under the swing is sampled that far beyond both ends.
    """

    path: Path
    terrain_map: Terrain
    nominal_B: dict[str, np.ndarray]
    cfg: GaitConfig
    foot_extent: float = 0.0

    def __post_init__(self) -> None:
        self.t0 = 0.0
        self.t_start = 0.0
        self.liftoff: dict[str, np.ndarray] = {}
        self.targets: dict[str, np.ndarray] = {}
        self._slot_seen = -1
        self._shift_from = np.zeros(2)
        self._swing_slot = -1
        self._waited = 0.0
        self._boost = 1.0
        self._yaw = 0.0  # the body yaw of the last at() call [rad]
        self.waits: list[float] = []
        self._next: str | None = None
        self._body_from: np.ndarray | None = None
        self._body_to: np.ndarray | None = None
        self._settle_target: np.ndarray | None = None
        self._swing: SwingTrajectory | None = None
        self._swing_leg = ""
        self._swing_t0 = 0.0
        self.touchdowns: list[tuple[float, str, float]] = []  # (t, leg, s past the plan)

    # ----------------------------------------------------------------- geometry
    def foothold(self, leg: str, t_ref: float, p0: np.ndarray | None = None) -> np.ndarray:
        """Next foothold of ``leg`` (3,) in W: on its track at path time ``t_ref`` + half a
        cycle, at most ``max_step`` from the lift-off point ``p0`` (module docstring)."""
        off = self.nominal_B[leg]
        lat = float(off[1])
        xy = np.asarray(self.path.side_point(t_ref + 0.5 * self.cfg.cycle, lat, float(off[0])),
                        dtype=float)
        if p0 is not None:
            d = xy - np.asarray(p0, dtype=float)[:2]
            n = float(np.linalg.norm(d))
            if n > self.cfg.max_step:
                xy = np.asarray(self.path.side_closest(
                    np.asarray(p0, dtype=float)[:2] + d * (self.cfg.max_step / n), lat,
                    t_ref + float(off[0]) / self.path.speed))
        return np.array([xy[0], xy[1], float(self.terrain_map.height(xy[0], xy[1]))])

    def progress(self, feet_W: dict[str, np.ndarray], t_near: float) -> float:
        """Path time [s] of the robot's position: of the centre of the feet (near ``t_near``)."""
        c = np.mean([np.asarray(v, dtype=float)[:2] for v in feet_W.values()], axis=0)
        return self.path.progress_time(c, t_near)

    # ----------------------------------------------------------------- timing
    def start(self, t: float, feet_W: dict[str, np.ndarray]) -> None:
        """Begin walking at ``t`` with the feet where they are (world positions).

        The first leg slot is preceded by one extra slot with all feet down in which the body
        moves from wherever rolling left it (possibly tilted, off-centre) to the first swing's
        CoM shift: a single shift phase was not enough after a tilted rolling stretch.
        """
        self.t_start = t
        self.t0 = t + self.slot_time()
        self.liftoff = {k: np.asarray(v, dtype=float).copy() for k, v in feet_W.items()}
        self.targets = {}
        self._slot_seen = -1
        self._swing_slot = -1
        self._waited, self._boost = 0.0, 1.0
        self._body_from = None
        self._body_to = None
        self._settle_target = None
        self._swing = None

    def next_swing(self) -> str | None:
        """The leg whose swing comes next (or is under way), from the last :meth:`at` call."""
        return self._next

    def slot_time(self) -> float:
        return self.cfg.cycle / len(self.cfg.order)

    def support_target(self, leg: str, feet_W: dict[str, np.ndarray]) -> np.ndarray:
        """Body target (2,) before ``leg`` lifts: from the centre of the feet, the fraction
        ``com_shift`` (times the waiting boost) of the way to the centroid of the others;
        less the CoM offset (``cfg.com_offset``, turned by the body yaw of the last
        :meth:`at` call) when there is one."""
        c_all = _centre([feet_W[k] for k in self.cfg.order])
        c_support = _centre([feet_W[k] for k in self.cfg.order if k != leg])
        target = c_all + self.cfg.com_shift * self._boost * (c_support - c_all)
        if self.cfg.com_offset != (0.0, 0.0):  # put the CoM there, not the body origin
            c, s = math.cos(self._yaw), math.sin(self._yaw)
            ox, oy = self.cfg.com_offset
            target = target - np.array([c * ox - s * oy, s * ox + c * oy])
        return target

    def at(self, t: float, feet_W: dict[str, np.ndarray],
           margin_next: float | None = None, base_xy: np.ndarray | None = None,
           touching: frozenset[str] | set[str] = frozenset(),
           t_path: float | None = None, yaw: float = 0.0) -> GaitPhase:
        """Gait output at ``t`` given the current (measured) leg-end positions in W.

        ``touching``: the legs the plant has in contact now (a swing foot in it has touched
        down); ``t_path``: the robot's path progress as a time (default ``t``), near which the
        footholds' :meth:`progress` is sought; ``yaw``: the measured body yaw [rad] (turns
        ``cfg.com_offset`` into W).

        The body follows the feet (the paper's "the swing leg is the leader and the body the
        follower"): in each shift phase it moves, with all feet down, from where the last one
        left it to :meth:`support_target` of the next swing, and it holds during the swing.
        ``base_xy`` (the measured body position) starts the first, settling slot.

        ``margin_next`` is the measured tip-over margin (min lambda_i) of the support that the
        next swing leaves. A swing starts only when it is at least ``cfg.lift_margin`` (or after
        ``cfg.max_wait`` seconds): until then the shift phase is extended, the schedule
        postponed, and the CoM shift grows towards the support's centroid (a statically
        stable crawl checks stability before lift-off).
        """
        self._yaw = float(yaw)
        T_slot = self.slot_time()
        touched: str | None = None
        if self._swing is not None:  # a swing under way ends on contact, not on the clock
            out = self._swing_phase(t, feet_W, touching)
            if out is not None:
                return out
            touched = self._swing_leg
        if t < self.t0:  # the settling slot before the first swing
            self._next = leg0 = self.cfg.order[0]
            if self._body_from is None:
                self._body_from = (np.asarray(base_xy, dtype=float)[:2].copy()
                                   if base_xy is not None else
                                   np.mean([np.asarray(v)[:2] for v in feet_W.values()], axis=0))
            S, dS = smooth_step((t - self.t_start) / T_slot)
            target = self.support_target(leg0, feet_W)
            self._slot_seen = -1
            self._settle_target = target
            return GaitPhase("none", None, None, None,
                             self._body_from + S * (target - self._body_from),
                             (target - self._body_from) * dS / T_slot, False, -1, -1,
                             next_swing=leg0)
        tau = t - self.t0
        k_total = int(math.floor(tau / T_slot + 1e-9))
        cycle, slot = divmod(k_total, len(self.cfg.order))
        u = tau - k_total * T_slot
        leg = self.cfg.order[slot]
        self._next = leg
        T_shift = self.cfg.shift_fraction * T_slot
        T_swing = T_slot - T_shift
        new_slot = k_total != self._slot_seen
        cycle_end = new_slot and slot == 0 and k_total > 0
        if new_slot:
            if self._settle_target is not None:
                self._body_from = self._settle_target
                self._settle_target = None
            elif self._body_to is not None:
                self._body_from = self._body_to
            self._slot_seen = k_total
        if u < T_shift or self._swing_slot != k_total:
            self._body_to = self.support_target(leg, feet_W)
        if self._body_from is None:  # started without the settling slot (tests, resets)
            self._body_from = self._body_to
        b_from, b_to = self._body_from, self._body_to
        if b_from is None or b_to is None:  # unreachable: the target was just computed
            raise RuntimeError("gait body target not set")
        S, dS = smooth_step(u / T_shift) if T_shift > 0 else (1.0, 0.0)
        body_p = b_from + S * (b_to - b_from)
        body_v = (b_to - b_from) * dS / T_shift if T_shift > 0 else np.zeros(2)
        if u < T_shift or self._swing_slot == k_total:
            return GaitPhase("none", None, None, None, body_p, body_v, cycle_end, slot, cycle,
                             next_swing=leg, touched=touched)
        if (margin_next is not None and margin_next < self.cfg.lift_margin
                and self._waited < self.cfg.max_wait):
            delay = (u - T_shift) + 1e-6  # not stable enough to lift: postpone the swing
            self.t0 += delay
            self._waited += delay
            self._boost = 1.0 + min(self._waited / T_slot, 1.0) * self.cfg.wait_boost
            return self.at(t, feet_W, margin_next, base_xy, touching, t_path, yaw)
        # lift off: plan the swing of `leg`
        self.waits.append(self._waited)
        self._waited, self._boost = 0.0, 1.0
        p0 = np.asarray(feet_W[leg], dtype=float).copy()
        self.liftoff[leg] = p0
        t_ref = self.progress(feet_W, t if t_path is None else t_path)
        self.targets[leg] = self.foothold(leg, t_ref, p0)
        c = self.cfg
        self._swing = plan_swing(p0, self.targets[leg], self.terrain_map,
                                 clearance=c.clearance, lift=c.swing_height,
                                 extent=self.foot_extent, peak_speed=c.foot_speed,
                                 min_duration=T_swing - (u - T_shift),
                                 descent_speed=c.descent_speed, max_descent=c.max_descent)
        self._swing_leg, self._swing_t0 = leg, t
        self._swing_slot = k_total
        out = self._swing_phase(t, feet_W, frozenset())
        if out is None:  # unreachable: a swing does not end at its first instant
            raise RuntimeError("swing ended at lift-off")
        return out

    def _swing_phase(self, t: float, feet_W: dict[str, np.ndarray],
                     touching: frozenset[str] | set[str]) -> GaitPhase | None:
        """The swing under way at ``t``, or None when it ends now (then the next slot starts
        at ``t``: the schedule is moved so that it does)."""
        traj, leg = self._swing, self._swing_leg
        if traj is None:
            return None
        tau = t - self._swing_t0
        landed = leg in touching and tau >= traj.lift_time
        if landed or tau >= traj.descent_exhausted_at:
            self._swing = None
            self.targets[leg] = np.asarray(feet_W[leg], dtype=float).copy()
            self.touchdowns.append((t, leg, tau - traj.duration if landed else math.inf))
            self.t0 = t - (self._swing_slot + 1) * self.slot_time()
            return None
        p, v = traj.at(tau)
        b_to = self._body_to if self._body_to is not None else np.zeros(2)
        cycle, slot = divmod(self._swing_slot, len(self.cfg.order))
        return GaitPhase(leg, leg, p, v, b_to.copy(), np.zeros(2), False, slot, cycle,
                         target=traj.p1)
