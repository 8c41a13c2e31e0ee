"""Reference values ``Y'`` and errors ``E`` of every quantity, from the gait and the path.

The controller only sees numbers per quantity name (:mod:`hybrid_qp.partition`); this module
computes them from the measured state, the path and the gait, in each quantity's own
coordinates: body quantities in W / Euler angles, leg-end quantities in E_i (a desired world
velocity ``v_W`` of a leg-end becomes ``R_W_Ei^T v_W``).

Rolling (wheels): each wheel's contact point moves with the path frame (a rigid motion at the
path speed and yaw rate); its height follows the terrain map (feed-forward ``v_z`` from the
map's slope; ``E`` = minus the gap of its contact above the map, the contact being the disc's
lowest point, the one the plant has (:mod:`hybrid_qp.sim.plant.clearance`), not the leg-end
origin, which on a slope sits off the rim contact; the same height feedback holds walking's
stance feet on the ground); its heading
follows the tangent of its own side track (:meth:`hybrid_qp.sim.path.Path.track`: the
track's tangent at the foot of the normal through the wheel) with a lateral correction
``atan(k_lat * steer)``, ``steer`` the track's offset to the left of the wheel
(steering through the shoulders: no lateral wheel slip is commanded); the heading error fed
back is clipped to ``max_heading_error`` so that a wheel left misaligned by a walk is
steered onto its tangent at ``kappa * max_heading_error`` rather than at a rate beyond the
shoulders' limits (which made the QP's known rows infeasible at walk -> roll switches with
kappa = 8). Walking: stance feet
have zero rates and their contact's gap above the map (a wheel's lowest disc point, the
contact the plant has too) as the height error; the swing foot follows the gait's swing
trajectory; the body follows the gait's body reference. Body roll and pitch are levelled
(reference 0) when they are desired quantities.

Arms: a tasked arm's end quantities (world-aligned at the arm end) get the task's world
twist as ``Y'`` and its pose error in W as ``E`` (:mod:`hybrid_qp.sim.arm_task`), at the
run's clock time (not the path time, which walking re-times); an arm without a task gets
no reference (its defaults, joints held and end twist unknown, need none).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from hybrid_qp.partition import (
    END_COMPONENTS,
    PartitionedSystem,
    PhasePartition,
    body_quantity,
    end_quantity,
)
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.arm_task import ArmTask
from hybrid_qp.sim.gait import GaitPhase
from hybrid_qp.sim.path import Path, wrap_angle
from hybrid_qp.sim.plant.clearance import leg_clearance
from hybrid_qp.sim.terrain import Terrain

__all__ = ["ReferenceContext", "leg_end_poses", "arm_end_poses", "arm_task_errors",
           "build_reference"]


@dataclass
class ReferenceContext:
    """What the reference needs besides the measured state.

    Attributes:
        path: Reference path.
        terrain_map: The controller's terrain map.
        lateral: {leg: lateral offset of its side circle [m], +left}.
        longitudinal: {leg: longitudinal offset of its nominal point from the body [m]}.
        body_height: Desired body height above the mean contact height [m] (used when
            ``body.z`` is desired/known): the scenario's, or the robot's nominal one.
        k_lat: Lateral-error steering gain [1/m].
        max_heading_error: Largest wheel heading error fed back [rad].
        arm_tasks: {arm: its resolved task} (:meth:`ArmTask.resolve`).
    """

    path: Path
    terrain_map: Terrain
    lateral: dict[str, float]
    longitudinal: dict[str, float]
    body_height: float
    k_lat: float = 5.0
    max_heading_error: float = 0.1
    arm_tasks: dict[str, ArmTask] = field(default_factory=dict)


def leg_end_poses(model: KinematicsModel, qj: np.ndarray, T_world_B: pin.SE3) -> list[pin.SE3]:
    """World poses of every leg's end frame."""
    return [model.frame_pose(li.end_frame, qj, T_world_B) for li in model.legs]


def arm_end_poses(model: KinematicsModel, qj: np.ndarray, T_world_B: pin.SE3) -> list[pin.SE3]:
    """World poses of every arm's end frame (``model.arms`` order)."""
    return [model.frame_pose(li.end_frame, qj, T_world_B) for li in model.arms]


def arm_task_errors(model: KinematicsModel, qj: np.ndarray, T_world_B: pin.SE3,
                    tasks: dict[str, ArmTask], t: float
                    ) -> tuple[list[pin.SE3], list[float], list[float]]:
    """``(arm-end poses in W, |position error| [m], |rotation error| [rad])`` per arm at
    clock time ``t`` (NaN errors for an arm without a task)."""
    poses = arm_end_poses(model, qj, T_world_B)
    ep, er = [], []
    for li, T in zip(model.arms, poses):
        task = tasks.get(li.limb.name)
        if task is None:
            ep.append(math.nan)
            er.append(math.nan)
            continue
        e, w = task.target(t).errors(T)
        ep.append(float(np.linalg.norm(e)))
        er.append(float(np.linalg.norm(w)))
    return poses, ep, er


def _set_leg(rates: dict[str, float], errors: dict[str, float], leg: str, R_WE: np.ndarray,
             v_W: np.ndarray, e_W: np.ndarray, w_W: np.ndarray, ew_W: np.ndarray) -> None:
    v, e, w, ew = R_WE.T @ v_W, R_WE.T @ e_W, R_WE.T @ w_W, R_WE.T @ ew_W
    for k, c in enumerate(END_COMPONENTS[:3]):
        rates[end_quantity(leg, c)] = float(v[k])
        errors[end_quantity(leg, c)] = float(e[k])
    for k, c in enumerate(END_COMPONENTS[3:]):
        rates[end_quantity(leg, c)] = float(w[k])
        errors[end_quantity(leg, c)] = float(ew[k])


def build_reference(model: KinematicsModel, system: PartitionedSystem, ctx: ReferenceContext,
                    t: float, T_world_B: pin.SE3, rpy: np.ndarray, qj: np.ndarray,
                    mode: str, gait: GaitPhase | None, t_clock: float | None = None
                    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """``(Y_rate, E, desired_points)`` for the partition of ``system``.

    ``t`` is the path time, ``t_clock`` the run's clock (arm tasks; default ``t``).
    ``desired_points`` maps each leg to its desired (2,) point on its side track (for logs).
    """
    part: PhasePartition = system.part
    rates: dict[str, float] = {}
    errors: dict[str, float] = {}
    path = ctx.path
    base = T_world_B.translation
    poses = leg_end_poses(model, qj, T_world_B)
    yaw_rate = float(path.heading_rate(t))
    zero = np.zeros(3)
    des_pts: dict[str, np.ndarray] = {}
    clear: np.ndarray | None = None  # contact clearances above the map, when needed
    # body
    if mode == "walking" and gait is not None:
        bp, bv = gait.body_p, gait.body_v
    else:
        bp, bv = path.point(t), path.velocity(t)
    bx, by, bz = body_quantity("x"), body_quantity("y"), body_quantity("z")
    roll, pitch, yaw = body_quantity("roll"), body_quantity("pitch"), body_quantity("yaw")
    rates[bx], rates[by] = float(bv[0]), float(bv[1])
    errors[bx], errors[by] = float(bp[0] - base[0]), float(bp[1] - base[1])
    zc = np.mean([p.translation[2] for p in poses])
    rates[bz], errors[bz] = 0.0, float(zc + ctx.body_height - base[2])
    rates[roll], errors[roll] = 0.0, float(-rpy[0])
    rates[pitch], errors[pitch] = 0.0, float(-rpy[1])
    rates[yaw] = yaw_rate
    errors[yaw] = float(wrap_angle(path.heading(t) - rpy[2]))
    x_p, y_p, yaw_p = path.body_pose(t)
    for i, (li, T) in enumerate(zip(model.legs, poses)):
        leg = li.limb.name
        lat = ctx.lateral[leg]
        p = T.translation
        R = T.rotation
        des_pts[leg] = np.asarray(path.side_point(t, lat, ctx.longitudinal[leg]))
        stance_leg = mode == "rolling" or gait is None or gait.swing != leg
        if mode == "rolling":
            # rigid motion of the path frame carried to the contact point
            r = p - np.array([x_p, y_p, p[2]])
            v = np.array([path.velocity(t)[0] - yaw_rate * r[1],
                          path.velocity(t)[1] + yaw_rate * r[0], 0.0])
            gx, gy = ctx.terrain_map.gradient(p[0], p[1])
            v[2] = gx * v[0] + gy * v[1]
            if clear is None:
                clear = leg_clearance(model, ctx.terrain_map, qj, T_world_B).clearance
            e = np.array([0.0, 0.0, -float(clear[i])])
            # heading of the rolling axis x_E towards the tangent of its side track
            psi_track, steer = path.track(p[:2], lat, t + ctx.longitudinal[leg] / path.speed)
            psi_t = psi_track + math.atan(ctx.k_lat * steer)
            xE = R[:, 0]
            psi_E = math.atan2(xE[1], xE[0])
            err = float(wrap_angle(psi_t - psi_E))
            if abs(err) > math.pi / 2:  # x_E points backwards on this leg
                err = float(wrap_angle(err + math.pi))
            err = min(max(err, -ctx.max_heading_error), ctx.max_heading_error)
            w = np.array([0.0, 0.0, yaw_rate])
            ew = np.array([0.0, 0.0, err])
            _set_leg(rates, errors, leg, R, v, e, w, ew)
        elif stance_leg:
            # a stance foot does not move; the gap of its contact (a wheel's lowest disc
            # point, a point foot's origin) above the map is fed back so that the four-foot
            # phases stay consistent (otherwise the rigid robot rocks onto one support
            # triangle and the gap opens when a foot of that triangle lifts)
            if clear is None:
                clear = leg_clearance(model, ctx.terrain_map, qj, T_world_B).clearance
            e = np.array([0.0, 0.0, -float(clear[i])])
            _set_leg(rates, errors, leg, R, zero, e, zero, zero)
        elif gait is not None and gait.foot_p is not None and gait.foot_v is not None:
            _set_leg(rates, errors, leg, R, gait.foot_v, gait.foot_p - p, zero, zero)
    if ctx.arm_tasks:
        tc = t if t_clock is None else t_clock
        for li, T in zip(model.arms, arm_end_poses(model, qj, T_world_B)):
            task = ctx.arm_tasks.get(li.limb.name)
            if task is None:
                continue
            target = task.target(tc)
            e, ew = target.errors(T)
            comp = np.concatenate([target.velocity, target.angular_velocity])
            err = np.concatenate([e, ew])
            for k, c in enumerate(END_COMPONENTS):  # world-aligned (hybrid_qp.partition)
                rates[end_quantity(li.limb.name, c)] = float(comp[k])
                errors[end_quantity(li.limb.name, c)] = float(err[k])
    Y_rate = part.vector(rates, "Y")
    E = part.vector(errors, "Y")
    return Y_rate, E, des_pts
