"""Per-run metrics from a run directory's time series (works on partial runs).

Definitions (all SI; angles in [rad] unless a key says ``_deg``):

* **Row intervals.** Row ``k`` is the control step over ``(t[k] - dt, t[k]]`` and the
  state at its end (:mod:`hybrid_qp.rundir`). Time in a mode is the sum of its rows'
  interval lengths, so the modes add up to ``duration_s = t[-1] - t[0] + dt``.
* **Path error.** The reference circle (centre ``c``, radius ``r``, direction ``d = +1``
  counter-clockwise) defines one circle per side of the robot, of radius
  ``r - d * lateral``, ``lateral`` the leg's own side offset the controller tracks
  (``run.json["leg_lateral"]``: its nominal leg end's ``y`` in B, + left); a run.json
  without it (written before it existed) gives ``+b/2`` to left legs and ``-b/2`` to right
  legs (``b`` = ``path.track_width``): counter-clockwise, the left side runs on the inner
  circle ``r - b/2``. A leg's error at a row where it is in contact is the signed radial distance
  ``|p_xy - c| - r_leg`` of its world leg-end position; ``max`` is of ``|error|``, ``rms``
  of the error, per leg and over all legs' samples pooled. On a line, polyline or
  figure-eight (:mod:`hybrid_qp.sim.path`) a leg's error is its signed offset to the left
  of its side track ``point + lateral * left`` at the foot of its normal on the path (the
  projection followed along the run, so that near a figure-eight's crossing a leg keeps
  its branch).
* **Walking cycle.** Within one walking period, a cycle starts where the period or the
  previous cycle starts and ends when the last of the legs completes its first swing of
  the cycle (the end of that swing's last row; the touch-down must be observed, i.e. a
  later row must leave that leg's ``phase``). Leading all-feet-down (body shift) phases
  belong to the cycle. A cycle cut by the end of the period or of the series is not
  counted.
* **Circle fraction** (``circle_fraction``, laps swept). Unwrapped polar angle of the base
  about the path centre, from the first logged state to the last, times ``direction``, over
  ``2 pi`` (negative when the robot went backwards). Not to be confused with
  ``fraction_completed``: the simulated time over the planned ``run.json["duration"]``
  (1 for a run that ran to its end, less for a tip-over or an interruption).
* **Tip-over.** A row with ``margin = min_i lambda_i < 0``; an event is a maximal run of
  such rows. ``mean_margin``: the mean of the finite margins; ``time_below_margin_s``: the
  time [s] with ``margin < MARGIN_REPORT`` (0.02, the shipped formulations' ``lambda_min``).
* **Null space** (``null_space_norm_max``, ``null_space_norm_mean``): the largest and mean
  ``|(I - A# A) X0|`` (:mod:`hybrid_qp.control.null_space`) over the rows that log it (None
  when no row does); ``null_space_tip_norm_max``: the largest tip-over part ``|X_to|``.
* **Solver status.** A step is OK when its status starts with ``"solved"`` (OSQP,
  proxsuite, CasADi: ``solved``, ``solved_inaccurate``) or equals one of
  :data:`hybrid_qp.control.base.OK_STATUSES` (:func:`~hybrid_qp.control.base.status_ok`)
  (case-insensitive); anything else (``primal_infeasible``, ``max_iter_reached``, ``error``,
  an empty status...) is a failure. Steps that used a fallback command are counted apart
  (``fallback_steps``, and ``fallback_counts`` per fallback name).
* **Timing.** Median and 99th percentile (linear interpolation, ``numpy.percentile``) of
  ``step_time`` and ``solve_time`` over the rows where they are finite.
* **Actuator saturation.** The plant saturates a commanded joint rate beyond its velocity
  limit ``v (1 + RATE_TOL)`` (:mod:`hybrid_qp.sim.plant.plant`, columns
  ``rate_violations``, ``rate_worst``, ``rate_saturated``). ``rate_violation_steps``: rows
  with at least one saturated joint; ``rate_violations_total``: saturated joints summed over
  the rows; ``rate_worst_ratio``: the largest ``|commanded rate| / v`` of the run (1 when a
  controller runs at a limit, above 1 when it asks more); ``rate_violation_steps_per_joint``:
  per joint of the time series, the rows where it was saturated (passive and locked joints
  are never commanded, so 0). None when the run did not log these columns. The
  position-limit keys (``limit_violation_steps`` ...) are the plant's position clamps.
* **Arm-end task** (:func:`arm_metrics`, runs with an ``[arm_task]`` only). From the
  ``arm_err:{arm}`` / ``arm_rot_err:{arm}`` columns (position and rotation error of the
  arm end to its task, :mod:`hybrid_qp.sim.arm_task`): ``arm_end_error_max_m`` and
  ``arm_end_error_rms_m`` over every row of every tasked arm, ``arm_end_rot_error_max_rad``,
  and ``arm_end_error_per_arm``. The arm joints' limits are in the position-limit keys.
* **Real-time factor.** Simulated time over ``run.json["wall_time"]``; for an interrupted
  run without ``wall_time``, over the sum of ``step_time`` (key
  ``real_time_factor_basis`` says which).

* **Validity** (judged by :func:`hybrid_qp.validity.verdict`). From the
  ``clearance:{leg}`` columns (the leg end's, or for a wheel its disc's lowest point's,
  height above the true terrain, :mod:`hybrid_qp.sim.plant.clearance`):
  ``max_penetration_m`` = the largest ``-clearance`` of any leg in any state (0 when
  nothing penetrates); ``max_hover_m`` = the largest ``clearance`` of a carrying leg
  (``contact = 1``; 0 when none hovers). ``max_body_jump_m`` / ``max_body_jump_rad``
  (``_deg``) = the largest ``jump_m`` / ``jump_rad`` (one step's body motion beyond the
  commanded one, :func:`hybrid_qp.sim.runner.body_jump`), ``t_max_body_jump_s`` the time
  of the row of the largest translation. ``fallback_fraction`` = ``fallback_steps /
  n_steps``. ``slack_steps`` = rows whose ``slack_max`` exceeds :data:`SLACK_USE_TOL`,
  ``slack_max`` its largest value (None when no row has a finite one: the formulation has
  no slack). Joint-rate saturation: see **Actuator saturation** above. ``path_fraction`` =
  the arc length covered by the base's projection on the reference circle (``radius``
  times the unwrapped polar angle from the path's ``start_angle`` at ``t = 0`` to the last
  row, times ``direction``) over the planned distance (``radius * 2 pi *
  run.json["duration"] / period``); on another path, the arc length of the projection of
  the last row's base on the path (followed along the run) over ``speed * duration``.
  ``highest_terrain_m`` = per side (``left`` /
  ``right``, :meth:`~hybrid_qp.rundir.RunData.leg_side`) the largest ``terrain_z`` under a
  carrying leg (None for a side without one).

* **Physics** (a physics plant's columns, :mod:`hybrid_qp.sim.mujoco`; None for the
  kinematic plant, whose columns are NaN): ``torque_peak_Nm`` the largest ``|torque|`` of
  any joint at any row (a row's torque is its step's substep mean), ``torque_rms_Nm`` the
  largest per-joint RMS over the rows, with ``torque_peak_per_joint`` /
  ``torque_rms_per_joint``; ``slip_max_mps`` / ``slip_median_mps`` the largest and median
  tangential contact speed of a carrying leg (``contact = 1``) over its rows;
  ``normal_force_max_N`` / ``normal_force_mean_N`` of the carrying legs' normal forces.
  ``rocking_steps``: rows with fewer than three carrying legs (a physics robot rocking on a
  diagonal; always 0 for the kinematic plant).

A metric that cannot be computed (no rows, a column not logged, no path in run.json) is
None; :func:`write_metrics` stores it as JSON ``null``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_qp.atomic import write_json_atomic
from hybrid_qp.control.base import status_ok
from hybrid_qp.exceptions import HybridQPError
from hybrid_qp.rundir import METRICS_JSON, RunData, load_run
from hybrid_qp.sim.path import Path as ReferencePath
from hybrid_qp.sim.path import path_from_dict
from hybrid_qp.tolerances import LOGGED_LIMIT_TOL

__all__ = [
    "SLACK_USE_TOL",
    "Cycle",
    "arm_metrics",
    "compute_metrics",
    "physics_metrics",
    "write_metrics",
    "walking_periods",
    "walking_cycles",
    "leg_circle_radius",
    "path_errors",
    "path_fraction",
    "validity_metrics",
]

SLACK_USE_TOL = 1e-6
"""A row uses slack when its ``slack_max`` exceeds this [-] (solver round-off below it)."""

MARGIN_REPORT = 0.02
"""The margin below which ``time_below_margin_s`` counts [-] (the shipped ``lambda_min``)."""


@dataclass(frozen=True)
class Cycle:
    """One complete walking cycle.

    Attributes:
        start, end: Start of its first row's interval and end of its last row's [s].
        i0, i1: Its rows, ``[i0, i1)``; the state at ``start`` is row ``i0 - 1`` (when
            ``i0 > 0``), the state at ``end`` row ``i1 - 1``.
        order: Leg indices (into ``RunData.legs``) in the order of their first swing.
    """

    start: float
    end: float
    i0: int
    i1: int
    order: tuple[int, ...]

    @property
    def duration(self) -> float:
        """``end - start`` [s]."""
        return self.end - self.start


def _segments(values: np.ndarray, i0: int = 0, i1: int | None = None
              ) -> list[tuple[Any, int, int]]:
    """Maximal runs of equal values in ``values[i0:i1]``: ``(value, start, end_exclusive)``."""
    i1 = len(values) if i1 is None else i1
    out: list[tuple[Any, int, int]] = []
    if i1 <= i0:
        return out
    v = values[i0:i1]
    cut = np.flatnonzero(v[1:] != v[:-1]) + 1
    starts = np.concatenate([[0], cut]) + i0
    ends = np.concatenate([cut, [len(v)]]) + i0
    return [(values[s], int(s), int(e)) for s, e in zip(starts, ends)]


def walking_periods(run: RunData) -> list[tuple[int, int]]:
    """Row ranges ``[i0, i1)`` of the maximal runs of walking rows."""
    return [(s, e) for v, s, e in _segments(run.walking) if v]


def walking_cycles(run: RunData) -> list[Cycle]:
    """Complete walking cycles, in time order (definition in the module docstring)."""
    L = len(run.legs)
    T = run.n_steps
    cycles: list[Cycle] = []
    for a, b in walking_periods(run):
        start = a
        order: list[int] = []
        for v, _s, e in _segments(run.phase, a, b):
            v = int(v)
            if 0 <= v < L and v not in order:
                order.append(v)
            if len(order) == L:
                if e >= T:  # touch-down not in the series
                    break
                cycles.append(Cycle(run.interval_start(start), float(run.t[e - 1]), start, e,
                                    tuple(order)))
                start, order = e, []
    return cycles


def _path(run: RunData) -> dict[str, Any] | None:
    p = run.info.get("path")
    if not isinstance(p, dict) or p.get("kind", "circle") != "circle":
        return None
    try:
        cx, cy = (float(v) for v in p["center"])
        radius = float(p["radius"])
    except (KeyError, TypeError, ValueError):
        return None
    direction = float(p.get("direction", 1.0))
    b = p.get("track_width")
    return {"center": (cx, cy), "radius": radius, "direction": 1.0 if direction >= 0 else -1.0,
            "track_width": float(b) if isinstance(b, (int, float)) else None}


def leg_circle_radius(run: RunData, leg: str) -> float | None:
    """Radius [m] of the circle leg ``leg`` should follow: ``r - direction * lateral``.

    Returns None when run.json has no circular path, no track width, or the leg's side is
    unknown.
    """
    p = _path(run)
    if p is None or p["track_width"] is None:
        return None
    lateral = _side_offset(run, leg, p["track_width"])
    if lateral is None:
        return None
    return float(p["radius"] - p["direction"] * lateral)


def _other_path(run: RunData) -> tuple[ReferencePath, float | None] | None:
    """The run's path rebuilt from run.json when it is not a circle (line, polyline,
    figure-eight: :func:`hybrid_qp.sim.path.path_from_dict`), with its track width; None
    when run.json has a circle, no path or one that does not rebuild."""
    p = run.info.get("path")
    if not isinstance(p, dict) or p.get("kind", "circle") == "circle":
        return None
    try:
        path = path_from_dict(p)
    except HybridQPError:
        return None
    b = p.get("track_width")
    return path, (float(b) if isinstance(b, (int, float)) else None)


def _side_offset(run: RunData, leg: str, track_width: float | None) -> float | None:
    """The leg's side offset [m, + left]: run.json's ``leg_lateral``, else ``+b/2`` for a
    left leg and ``-b/2`` for a right one (None when unknown)."""
    own = run.info.get("leg_lateral")
    if isinstance(own, dict) and isinstance(own.get(leg), (int, float)) \
            and not isinstance(own.get(leg), bool) and math.isfinite(own[leg]):
        return float(own[leg])
    side = run.leg_side(leg)
    if track_width is None or side is None:
        return None
    return 0.5 * track_width * (1.0 if side == "left" else -1.0)


def _error_stats(err: np.ndarray) -> dict[str, float]:
    """``max`` of ``|err|``, ``rms`` and ``mean`` of signed path errors [m]."""
    return {"max_m": float(np.max(np.abs(err))), "rms_m": float(np.sqrt(np.mean(err**2))),
            "mean_m": float(np.mean(err))}


def _pooled_errors(per_leg: dict[str, dict[str, Any]], pooled: list[np.ndarray]
                   ) -> dict[str, Any]:
    """:func:`path_errors`' result: ``max``/``rms`` over every leg's samples pooled."""
    if not pooled:
        return {"max_m": None, "rms_m": None, "per_leg": per_leg}
    st = _error_stats(np.concatenate(pooled))
    return {"max_m": st["max_m"], "rms_m": st["rms_m"], "per_leg": per_leg}


def _track_errors(run: RunData, path: ReferencePath, track_width: float | None
                  ) -> dict[str, Any]:
    """:func:`path_errors` of a line, polyline or figure-eight: each leg's signed offset
    to the left of its side track (:meth:`~hybrid_qp.sim.path.PiecewisePath.lateral_errors`,
    the projection followed along the run from the first contact row's time)."""
    per_leg: dict[str, dict[str, Any]] = {}
    pooled: list[np.ndarray] = []
    for i, leg in enumerate(run.legs):
        lat = _side_offset(run, leg, track_width)
        mask = run.contact[:, i] & np.all(np.isfinite(run.end[:, i, :2]), axis=1)
        entry: dict[str, Any] = {"radius_m": None, "lateral_m": lat,
                                 "n_samples": int(mask.sum()),
                                 "max_m": None, "rms_m": None, "mean_m": None}
        if lat is not None and mask.any():
            err = path.lateral_errors(run.end[mask, i, :2], lat, float(run.t[mask][0]))
            entry.update(_error_stats(err))
            pooled.append(err)
        per_leg[leg] = entry
    return _pooled_errors(per_leg, pooled)


def path_errors(run: RunData) -> dict[str, Any]:
    """Path errors of the legs in contact (module docstring): radial on a circle, lateral to
    the side track on the other paths.

    Returns:
        ``{"max_m", "rms_m", "per_leg": {leg: {"max_m", "rms_m", "mean_m", "n_samples",
        "radius_m"}}}`` (``radius_m`` None and ``lateral_m`` the side offset on a path that
        is not a circle); values None when not computable.
    """
    other = _other_path(run)
    if other is not None:
        return _track_errors(run, *other)
    p = _path(run)
    per_leg: dict[str, dict[str, Any]] = {}
    pooled: list[np.ndarray] = []
    for i, leg in enumerate(run.legs):
        r_leg = leg_circle_radius(run, leg)
        mask = run.contact[:, i] & np.all(np.isfinite(run.end[:, i, :2]), axis=1)
        entry: dict[str, Any] = {"radius_m": r_leg, "n_samples": int(mask.sum()),
                                 "max_m": None, "rms_m": None, "mean_m": None}
        if p is not None and r_leg is not None and mask.any():
            c = np.asarray(p["center"])
            err = np.hypot(*(run.end[mask, i, :2] - c).T) - r_leg
            entry.update(_error_stats(err))
            pooled.append(err)
        per_leg[leg] = entry
    return _pooled_errors(per_leg, pooled)


def _finite(x: np.ndarray) -> np.ndarray:
    return x[np.isfinite(x)]


def _max(x: np.ndarray) -> float | None:
    f = _finite(x)
    return float(f.max()) if f.size else None


def _min(x: np.ndarray) -> float | None:
    f = _finite(x)
    return float(f.min()) if f.size else None


def _pct(x: np.ndarray, q: float) -> float | None:
    f = _finite(x)
    return float(np.percentile(f, q)) if f.size else None


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to ``[-pi, pi)``."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _num(info: dict[str, Any], key: str) -> float | None:
    v = info.get(key)
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        return float(v)
    return None


def _joint_limit_check(run: RunData) -> tuple[int | None, float | None]:
    """Rows with a joint more than :data:`~hybrid_qp.tolerances.LOGGED_LIMIT_TOL` beyond its
    limits, and the worst excess.

    An independent check of the runner's own ``limit_violations`` column, from ``q`` and
    the limits of ``run.json["robot"]``; the worst excess is reported even below the
    tolerance (0 when every joint is inside). ``(None, None)`` when the robot cannot be loaded
    or no joint column matches.
    """
    robot = run.info.get("robot")
    if not isinstance(robot, str) or run.n_steps == 0:
        return None, None
    from hybrid_qp.robot.description import load_description

    try:
        desc = load_description(robot)
    except HybridQPError:
        return None, None
    lo: list[float] = []
    hi: list[float] = []
    cols: list[int] = []
    for limb in desc.limbs:
        for j in limb.joints:
            name = f"{limb.name}/{j.name}"
            if name in run.joint_names:
                cols.append(run.joint_names.index(name))
                lo.append(j.lower)
                hi.append(j.upper)
    if not cols:
        return None, None
    q = run.q[:, cols]
    excess = np.maximum(np.asarray(lo) - q, q - np.asarray(hi))
    excess = np.where(np.isfinite(excess), excess, -np.inf)
    worst_row = excess.max(axis=1)
    return int(np.sum(worst_row > LOGGED_LIMIT_TOL)), float(max(worst_row.max(), 0.0))


def _column(run: RunData, name: str) -> np.ndarray | None:
    """``run.extra[name]`` as floats, None when the column is not logged."""
    x = run.extra.get(name)
    if x is None or x.dtype.kind not in "fiub":
        return None
    return np.asarray(x, dtype=float)


def path_fraction(run: RunData) -> float | None:
    """Distance covered along the path over the planned distance (module docstring)."""
    p = _path(run)
    info = run.info.get("path")
    planned = _num(run.info, "duration")
    other = _other_path(run)
    if other is not None:
        if run.n_steps == 0 or not planned:
            return None
        path = other[0]
        base = run.base[:, :2]
        step = max(1, run.n_steps // 5000)   # the base moves little per row: every k-th
        s = path.progress(base[::step] if (run.n_steps - 1) % step == 0
                          else np.vstack([base[::step], base[-1:]]), 0.0)
        return float(s[-1] / (path.speed * planned))
    if p is None or run.n_steps == 0 or not planned or not isinstance(info, dict):
        return None
    try:
        period, start = float(info["period"]), float(info["start_angle"])
    except (KeyError, TypeError, ValueError):
        return None
    if not (math.isfinite(period) and period > 0 and math.isfinite(start)):
        return None
    rel = run.base[:, :2] - np.asarray(p["center"])
    ang = np.unwrap(np.concatenate([[start], np.arctan2(rel[:, 1], rel[:, 0])]))
    covered = p["direction"] * (ang[-1] - ang[0]) * p["radius"]
    return float(covered / (p["radius"] * 2.0 * math.pi * planned / period))


def validity_metrics(run: RunData) -> dict[str, Any]:
    """The validity metrics of a run (definitions in the module docstring)."""
    m: dict[str, Any] = {}
    T = run.n_steps
    clear = _column(run, "clearance")
    m["max_penetration_m"] = m["max_hover_m"] = None
    if clear is not None and np.isfinite(clear).any():
        m["max_penetration_m"] = max(float(np.nanmax(-clear)), 0.0)
        hover = _max(np.where(run.contact, clear, np.nan))
        m["max_hover_m"] = max(hover, 0.0) if hover is not None else 0.0
    jm, jr = _column(run, "jump_m"), _column(run, "jump_rad")
    m["max_body_jump_m"] = _max(jm) if jm is not None else None
    m["t_max_body_jump_s"] = (float(run.t[np.nanargmax(jm)])
                              if m["max_body_jump_m"] is not None and jm is not None else None)
    m["max_body_jump_rad"] = _max(jr) if jr is not None else None
    m["max_body_jump_deg"] = (math.degrees(m["max_body_jump_rad"])
                              if m["max_body_jump_rad"] is not None else None)
    m["fallback_fraction"] = float(run.fallback.sum() / T) if T else None
    slack = _column(run, "slack_max")
    has_slack = slack is not None and np.isfinite(slack).any()
    m["slack_steps"] = int(np.sum(np.nan_to_num(slack) > SLACK_USE_TOL)) \
        if slack is not None and has_slack else None
    m["slack_max"] = _max(slack) if slack is not None and has_slack else None
    m["path_fraction"] = path_fraction(run)
    tz = _column(run, "terrain_z")
    high: dict[str, float | None] = {"left": None, "right": None}
    if tz is not None:
        for side in high:
            cols = [i for i, lg in enumerate(run.legs) if run.leg_side(lg) == side]
            if cols:
                high[side] = _max(np.where(run.contact[:, cols], tz[:, cols], np.nan))
    m["highest_terrain_m"] = high
    return m


def _rate_saturation(run: RunData) -> dict[str, Any]:
    """The actuator saturation metrics (definitions in the module docstring)."""
    keys = ("rate_violation_steps", "rate_violations_total", "rate_worst_ratio",
            "rate_violation_steps_per_joint")
    x = run.extra
    if not all(c in x for c in ("rate_violations", "rate_worst", "rate_saturated")):
        return dict.fromkeys(keys)
    per_joint = dict.fromkeys(run.joint_names, 0)
    for cell in x["rate_saturated"]:
        for name in str(cell).split():
            per_joint[name] = per_joint.get(name, 0) + 1
    worst = _max(x["rate_worst"])
    return {"rate_violation_steps": int(np.sum(x["rate_violations"] > 0)),
            "rate_violations_total": int(np.sum(x["rate_violations"])),
            "rate_worst_ratio": max(worst, 0.0) if worst is not None else None,
            "rate_violation_steps_per_joint": per_joint}


def arm_metrics(run: RunData) -> dict[str, Any]:
    """Arm-end task errors (``arm_err:<arm>``, ``arm_rot_err:<arm>`` columns) over every
    tasked arm and row: ``arm_end_error_max_m``, ``arm_end_error_rms_m``,
    ``arm_end_rot_error_max_rad`` and per arm; empty (the keys absent, the validity check
    skipped) when no arm has a task."""
    per: dict[str, dict[str, float | None]] = {}
    errs, rots = [], []
    for name in sorted(run.extra):
        if not name.startswith("arm_err:"):
            continue
        e = _column(run, name)
        if e is None or not np.isfinite(e).any():
            continue  # an arm without a task
        arm = name.split(":", 1)[1]
        r = _column(run, f"arm_rot_err:{arm}")
        ef = _finite(e)
        errs.append(ef)
        if r is not None:
            rots.append(_finite(r))
        per[arm] = {"max_m": float(ef.max()), "rms_m": float(np.sqrt(np.mean(ef ** 2))),
                    "rot_max_rad": _max(r) if r is not None else None}
    if not errs:
        return {}
    e_all = np.concatenate(errs)
    r_all = np.concatenate(rots) if rots else np.zeros(0)
    return {"arm_end_error_max_m": float(e_all.max()),
            "arm_end_error_rms_m": float(np.sqrt(np.mean(e_all ** 2))),
            "arm_end_rot_error_max_rad": float(r_all.max()) if r_all.size else None,
            "arm_end_error_per_arm": per}


def compute_metrics(run: RunData) -> dict[str, Any]:
    """All metrics of a run (definitions in the module docstring).

    Args:
        run: A loaded run, possibly partial or empty.

    Returns:
        A JSON-ready dict (floats, ints, str, None, nested dicts).
    """
    info = run.info
    T = run.n_steps
    m: dict[str, Any] = {
        "scenario": info.get("scenario"),
        "formulation": info.get("formulation"),
        "robot": info.get("robot"),
        "status": info.get("status"),
        "n_steps": T,
        "truncated_csv": run.truncated,
    }
    duration = float(run.interval_durations().sum())
    m["duration_s"] = duration
    planned = _num(info, "duration")
    m["planned_duration_s"] = planned
    m["fraction_completed"] = duration / planned if planned else None
    wall = _num(info, "wall_time")
    step_sum = float(np.sum(_finite(run.step_time))) if T else 0.0
    if wall is not None and wall > 0:
        m["wall_time_s"], m["real_time_factor"] = wall, duration / wall
        m["real_time_factor_basis"] = "wall_time"
    elif step_sum > 0:
        m["wall_time_s"], m["real_time_factor"] = wall, duration / step_sum
        m["real_time_factor_basis"] = "step_time"
    else:
        m["wall_time_s"], m["real_time_factor"], m["real_time_factor_basis"] = wall, None, None

    # -- path
    pe = path_errors(run)
    m["path_error_max_m"] = pe["max_m"]
    m["path_error_rms_m"] = pe["rms_m"]
    m["path_error_per_leg"] = pe["per_leg"]
    p = _path(run)
    if p is not None and T >= 1:
        rel = run.base[:, :2] - np.asarray(p["center"])
        ang = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
        m["circle_fraction"] = float(p["direction"] * (ang[-1] - ang[0]) / (2.0 * math.pi))
    else:
        m["circle_fraction"] = None

    # -- attitude
    for k, name in ((0, "roll"), (1, "pitch")):
        mx = _max(np.abs(_wrap(run.rpy[:, k])))
        m[f"max_{name}_rad"] = mx
        m[f"max_{name}_deg"] = math.degrees(mx) if mx is not None else None

    # -- stability
    m["min_margin"] = _min(run.margin)
    fin = np.isfinite(run.margin)
    m["t_min_margin_s"] = (float(run.t[np.flatnonzero(fin)[np.argmin(run.margin[fin])]])
                           if fin.any() else None)
    m["mean_margin"] = float(np.mean(run.margin[fin])) if fin.any() else None
    m["time_below_margin_s"] = float(run.dt * np.sum(np.where(fin, run.margin, np.inf)
                                                      < MARGIN_REPORT))
    ns = _column(run, "null_space_norm")
    m["null_space_norm_max"] = _max(ns) if ns is not None else None
    ns_f = _finite(ns) if ns is not None else np.zeros(0)
    m["null_space_norm_mean"] = float(ns_f.mean()) if ns_f.size else None
    nt = _column(run, "null_space_tip_norm")
    m["null_space_tip_norm_max"] = _max(nt) if nt is not None else None
    m["min_force_angle"] = _min(run.force_angle)
    m["max_Lambda_to"] = _max(run.Lambda_to)
    tip = fin & (np.where(fin, run.margin, 0.0) < 0.0)
    m["tip_over_steps"] = int(tip.sum())
    m["tip_over_events"] = sum(1 for v, _s, _e in _segments(tip) if v)
    m["first_tip_over_t_s"] = float(run.t[np.argmax(tip)]) if tip.any() else None
    m["tipped_over"] = info.get("status") == "tip_over"

    # -- limits and residuals
    m["limit_violation_steps"] = int(np.sum(run.limit_violations > 0))
    m["limit_violations_total"] = int(np.sum(run.limit_violations))
    worst = _max(run.limit_worst)
    m["limit_worst_rad"] = max(worst, 0.0) if worst is not None else None
    m["q_limit_violation_steps"], m["q_limit_worst_rad"] = _joint_limit_check(run)
    m.update(_rate_saturation(run))
    m["max_contact_residual_m"] = _max(np.abs(run.contact_residual))
    m["max_eq_residual"] = _max(np.abs(run.eq_residual))

    # -- modes and gait
    dur = run.interval_durations()
    m["time_rolling_s"] = float(dur[~run.walking].sum())
    m["time_walking_s"] = float(dur[run.walking].sum())
    m["mode_switches"] = max(len(_segments(run.mode)) - 1, 0)
    m["walking_periods"] = len(walking_periods(run))
    cyc = [c.duration for c in walking_cycles(run)]
    m["walking_cycles"] = len(cyc)
    m["mean_cycle_s"] = float(np.mean(cyc)) if cyc else None
    m["min_cycle_s"] = float(np.min(cyc)) if cyc else None
    m["max_cycle_s"] = float(np.max(cyc)) if cyc else None

    # -- solver
    ok = np.array([status_ok(s) for s in run.status], dtype=bool)
    m["solver_failures"] = int(T - ok.sum())
    m["solver_failure_rate"] = float((T - ok.sum()) / T) if T else None
    m["fallback_steps"] = int(run.fallback.sum())
    names, counts = np.unique(run.fallback_name[run.fallback], return_counts=True)
    m["fallback_counts"] = {str(s): int(c) for s, c in zip(names, counts)}
    statuses, counts = np.unique(run.status, return_counts=True)
    m["status_counts"] = {str(s): int(c) for s, c in zip(statuses, counts)}
    m["solvers"] = sorted({str(s) for s in run.solver if s})

    # -- timing
    for name, x in (("step_time", run.step_time), ("solve_time", run.solve_time)):
        m[f"{name}_median_s"] = _pct(x, 50.0)
        m[f"{name}_p99_s"] = _pct(x, 99.0)
        m[f"{name}_max_s"] = _max(x)

    m.update(arm_metrics(run))

    # -- validity
    m.update(validity_metrics(run))
    m.update(physics_metrics(run))
    return m


def physics_metrics(run: RunData) -> dict[str, Any]:
    """The physics plant's torque, slip and normal-force metrics (module docstring)."""
    m: dict[str, Any] = {"rocking_steps": int(np.sum(run.contact.sum(axis=1) < 3))
                         if run.n_steps else None}
    cols = [f"torque:{j}" for j in run.joint_names]
    tq = [(j, _column(run, c)) for j, c in zip(run.joint_names, cols)]
    peak: dict[str, float] = {}
    rms: dict[str, float] = {}
    for j, x in tq:
        f = _finite(x) if x is not None else np.zeros(0)
        if f.size:
            peak[j] = float(np.max(np.abs(f)))
            rms[j] = float(np.sqrt(np.mean(f * f)))
    m["torque_peak_Nm"] = max(peak.values()) if peak else None
    m["torque_rms_Nm"] = max(rms.values()) if rms else None
    m["torque_peak_per_joint"] = peak or None
    m["torque_rms_per_joint"] = rms or None
    for name, key in (("slip", "slip"), ("normal_force", "normal_force")):
        x = _column(run, name)
        vals = (x[run.contact] if x is not None and x.shape == run.contact.shape
                else np.zeros(0))
        vals = vals[np.isfinite(vals)]
        if key == "slip":
            m["slip_max_mps"] = float(vals.max()) if vals.size else None
            m["slip_median_mps"] = float(np.median(vals)) if vals.size else None
        else:
            m["normal_force_max_N"] = float(vals.max()) if vals.size else None
            m["normal_force_mean_N"] = float(vals.mean()) if vals.size else None
    return m


def write_metrics(run_dir: str | Path) -> dict[str, Any]:
    """Load a run directory, compute its metrics and write ``metrics.json`` atomically.

    Returns:
        The metrics dict (as written, before NaN -> null conversion).

    Raises:
        ConfigError: the run directory is missing or corrupt.
    """
    run = load_run(run_dir)
    m = compute_metrics(run)
    write_json_atomic(Path(run_dir) / METRICS_JSON, m)
    return m
