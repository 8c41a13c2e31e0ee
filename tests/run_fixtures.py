"""A synthetic run directory written by the runner's own writer, from the real SILO4 model.

The body moves uniformly along the reference circle (centre ``CENTER``, radius 2.5 m,
period 400 s, counter-clockwise, start angle -pi/2, heading along the tangent), the legs
stand at ``q0`` and the leg-end world positions come from forward kinematics. Inside the
walking window the ``phase`` column cycles through the gait order leg1, leg4, leg2, leg3,
one swing of ``SWING`` seconds each; the swing leg's hip rises by ``LIFT sin(pi u)``
(``u`` in [0, 1] along the swing) and its contact flag is 0. A swing that would not end
inside the window is not started (phase 4, all feet down, instead).

The other columns hold simple known values (see :func:`make_synthetic_run`), so that tests
can compute the metrics by hand. Validity columns: the terrain is flat (``terrain_z`` 0,
``clearance`` = the leg end's height), except that leg1 penetrates by ``PENETRATION`` at
step ``PENETRATION_AT`` and leg3, carrying, hovers by ``HOVER`` at step ``HOVER_AT``; the
body jump is ``JUMP_M`` / ``JUMP_RAD`` every step and ``JUMP_PEAK`` times that at step
``JUMP_AT``; ``slack_max`` is ``SLACK`` in the steps ``SLACK_ROWS`` and 0 elsewhere.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from hybrid_qp.robot import KinematicsModel, load_description
from hybrid_qp.rundir import RunHeader, RunWriter, StepRecord

CENTER = (0.0, 2.5)
RADIUS = 2.5
PERIOD = 400.0
START_ANGLE = -math.pi / 2
GAIT_ORDER = ("leg1", "leg4", "leg2", "leg3")
SWING = 0.875
LIFT = 0.25  # hip rise during a swing [rad]
MARGIN = {"rolling": 0.35, "stance": 0.2, "swing": 0.08, "tip": -0.02}
FORCE_ANGLE = {"rolling": 0.6, "stance": 0.4, "swing": 0.3}
FAIL_EVERY = 400  # step k with k % FAIL_EVERY == FAIL_AT: status max_iter_reached, fallback
FALLBACK = "pinv"  # ... the fallback command named as the runner does ("" when none)
FAIL_AT = 200
INACCURATE_AT = 300  # k % FAIL_EVERY == INACCURATE_AT: solved_inaccurate (an OK status)
LIMIT_ROWS = (1000, 1005)  # steps k in [a, b) with one joint-limit violation of LIMIT_WORST
LIMIT_WORST = 0.01
WALL_FACTOR = 5.0  # wall_time = duration / WALL_FACTOR
PENETRATION, PENETRATION_AT = 0.003, 150  # leg1 (rolling) 3 mm into the ground at step 150
HOVER, HOVER_AT = 0.0015, 160  # leg3 (carrying, rolling) 1.5 mm above it at step 160
JUMP_M, JUMP_RAD, JUMP_PEAK, JUMP_AT = 1e-4, 1e-4, 30.0, 500
SLACK, SLACK_ROWS = 0.25, (1500, 1510)

_model: KinematicsModel | None = None


def silo4() -> KinematicsModel:
    """The SILO4 model (built once per test session)."""
    global _model
    if _model is None:
        _model = KinematicsModel(load_description("silo4"))
    return _model


def step_time(k: ArrayLike) -> np.ndarray:
    """The synthetic step time of row ``k`` [s]: ``1e-4 (1 + k mod 100)``."""
    return 1e-4 * (1 + np.asarray(k) % 100)


def make_synthetic_run(tmp_path: Path, duration: float = 20.0, dt: float = 0.01,
                       walking_window: tuple[float, float] | None = (6.0, 14.0), *,
                       name: str = "run", formulation: str = "synthetic",
                       track_width: float = 0.89, pitch_amplitude: float = 0.0,
                       tip_window: tuple[float, float] | None = None,
                       terrain: dict[str, Any] | None = None,
                       status: str = "completed") -> Path:
    """Write a synthetic run directory and return its path.

    Args:
        tmp_path: Parent directory.
        duration: Simulated time [s]; rows at ``t = k dt``, ``k = 1..round(duration/dt)``
            (as the runner writes them: row k is the step over ``(t - dt, t]``).
        dt: Control period [s].
        walking_window: ``(t0, t1)`` [s] of the walking mode (rows with ``t0 < t <= t1``),
            or None for a rolling-only run.
        name: Directory name.
        formulation: ``run.json["formulation"]`` (legend label).
        track_width: ``path.track_width`` b [m].
        pitch_amplitude: Body pitch ``A sin(2 pi t / 5 s)`` [rad] (roll is always 0).
        tip_window: ``(t0, t1)`` [s] where ``margin = -0.02`` (a tip-over event).
        terrain: ``run.json["terrain"]``, a scenario ``[terrain]`` table (default flat).
        status: ``run.json["status"]``.
    """
    model = silo4()
    legs = [li.limb.name for li in model.legs]
    run_dir = tmp_path / name
    n = int(round(duration / dt))
    k = np.arange(n + 1)
    t = k * dt
    q0 = model.q0.copy()
    h0 = -float(model.T_B_E(0, q0).translation[2])
    theta = START_ANGLE + 2.0 * math.pi * t / PERIOD
    yaw = theta + math.pi / 2.0
    pitch = pitch_amplitude * np.sin(2.0 * math.pi * t / 5.0)
    base = np.column_stack([CENTER[0] + RADIUS * np.cos(theta),
                            CENTER[1] + RADIUS * np.sin(theta), np.full(n + 1, h0)])
    hip = {leg: model.joint_names.index(f"{leg}/hip") for leg in legs}
    sides = {leg: ("left" if model.T_B_E(i, q0).translation[1] > 0 else "right")
             for i, leg in enumerate(legs)}
    radius_leg = {leg: RADIUS - (0.5 if sides[leg] == "left" else -0.5) * track_width
                  for leg in legs}

    k0, k1 = ((int(round(walking_window[0] / dt)), int(round(walking_window[1] / dt)))
              if walking_window else (n + 1, n + 1))
    window = (k1 - k0) * dt

    rows = []
    for kk in range(1, n + 1):
        # row kk: the step over (t[kk] - dt, t[kk]] and the state at t[kk]
        walking = k0 < kk <= k1
        q = q0.copy()
        swing_leg = None
        if walking:
            s = int(math.floor((kk - 0.5 - k0) * dt / SWING))  # swing of the interval
            if (s + 1) * SWING <= window + 1e-9:
                swing_leg = GAIT_ORDER[s % len(GAIT_ORDER)]
                u = min(max((kk - k0) * dt / SWING - s, 0.0), 1.0)  # at the state
                q[hip[swing_leg]] += LIFT * math.sin(math.pi * u)
            phase = legs.index(swing_leg) if swing_leg else len(legs)
        else:
            phase = -1
        T_world_B = pin.SE3(pin.rpy.rpyToMatrix(0.0, float(pitch[kk]), float(yaw[kk])),
                            base[kk])
        ends, dess = [], []
        for i in range(len(legs)):
            p = model.frame_pose(model.legs[i].end_frame, q, T_world_B).translation
            d = p[:2] - np.asarray(CENTER)
            ends.append(p)
            dess.append(np.asarray(CENTER) + radius_leg[legs[i]] * d / np.linalg.norm(d))
        key = "rolling" if not walking else ("swing" if swing_leg else "stance")
        margin = MARGIN[key]
        if tip_window and tip_window[0] <= t[kk] < tip_window[1]:
            margin = MARGIN["tip"]
        fail = kk % FAIL_EVERY == FAIL_AT
        st = ("max_iter_reached" if fail
              else "solved_inaccurate" if kk % FAIL_EVERY == INACCURATE_AT else "solved")
        viol = LIMIT_ROWS[0] <= kk < LIMIT_ROWS[1]
        stime = float(step_time(kk))
        clearance = [float(p[2]) for p in ends]
        if kk == PENETRATION_AT:
            clearance[legs.index("leg1")] = -PENETRATION
        if kk == HOVER_AT:
            clearance[legs.index("leg3")] = HOVER
        peak = JUMP_PEAK if kk == JUMP_AT else 1.0
        rows.append(StepRecord(
            t=float(t[kk]), mode="walking" if walking else "rolling", phase=phase,
            base=base[kk], rpy=(0.0, float(pitch[kk]), float(yaw[kk])), q=q,
            contact=[leg != swing_leg for leg in legs], end=ends, des=dess, margin=margin,
            Lambda_to=0.9 if walking else 0.5, force_angle=FORCE_ANGLE[key], status=st,
            solver="osqp", fallback=FALLBACK if fail else "", step_time=stime,
            solve_time=0.5 * stime, eq_residual=1e-10,
            contact_residual=3e-4 if walking else 1e-4, height_error=0.0, max_gap=0.0,
            plant_converged=True, limit_violations=int(viol),
            limit_worst=LIMIT_WORST if viol else 0.0, rate_violations=0, rate_worst=0.0,
            jump_m=JUMP_M * peak, jump_rad=JUMP_RAD * peak,
            slack_max=SLACK if SLACK_ROWS[0] <= kk < SLACK_ROWS[1] else 0.0,
            clearance=clearance, terrain_z=[0.0] * len(legs)))

    info = {
        "scenario": "synthetic",
        "formulation": formulation,
        "robot": "silo4",
        "dt": dt,
        "duration": duration,
        "status": status,
        "legs": legs,
        "leg_sides": sides,
        "path": {"kind": "circle", "center": list(CENTER), "radius": RADIUS, "period": PERIOD,
                 "direction": 1, "start_angle": START_ANGLE, "track_width": track_width},
        "gait_order": list(GAIT_ORDER),
        "started": "2024-01-01T00:00:00",
        "finished": "2024-01-01T00:00:04",
        "wall_time": duration / WALL_FACTOR,
        "faults": {},
        "terrain": terrain if terrain is not None else {"kind": "flat"},
    }
    writer = RunWriter(run_dir, RunHeader(tuple(model.joint_names), tuple(legs)), info,
                       precise=True)
    for rec in rows:
        writer.append(rec)
    return writer.close(info)


def set_cells(run_dir: Path, column: str, values: dict[int, str]) -> None:
    """Overwrite cells of ``timeseries.csv``: ``values[row] = text`` (row 0 = first data row)."""
    p = run_dir / "timeseries.csv"
    with p.open(encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh))
    c = rows[0].index(column)
    for k, v in values.items():
        rows[k + 1][c] = v
    with p.open("w", encoding="utf-8", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(rows)


def edit_info(run_dir: Path, **changes: Any) -> None:
    """Update keys of ``run.json`` (a value of None deletes the key)."""
    p = run_dir / "run.json"
    info = json.loads(p.read_text(encoding="utf-8"))
    for key, v in changes.items():
        if v is None:
            info.pop(key, None)
        else:
            info[key] = v
    p.write_text(json.dumps(info, indent=2), encoding="utf-8")
