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
from collections.abc import Sequence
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

_ZERO = (0.0, 0.0, 0.0)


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
    """World poses of every leg's end frame (``model.legs`` order)."""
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


@dataclass(frozen=True)
class _Slots:
    """Where each quantity of a partition sits in its ``Y`` vector
    (:meth:`PhasePartition.vector`): by name, and the six ``<leg>.end.*`` of each leg (-1:
    not in ``Y``)."""

    index: dict[str, int]
    end: dict[str, tuple[int, ...]]
    size: int


_SLOTS: dict[int, tuple[PhasePartition, _Slots]] = {}


def _slots(part: PhasePartition, legs: Sequence[str]) -> _Slots:
    hit = _SLOTS.get(id(part))
    if hit is None or hit[0] is not part or not set(legs) <= hit[1].end.keys():
        if len(_SLOTS) > 256:
            _SLOTS.clear()
        index = {part.names[i]: k for k, i in enumerate(part.Y)}
        end = {leg: tuple(index.get(end_quantity(leg, c), -1) for c in END_COMPONENTS)
               for leg in legs}
        hit = _SLOTS[id(part)] = (part, _Slots(index, end, len(part.Y)))
    return hit[1]


_BODY = tuple(body_quantity(c) for c in ("x", "y", "z", "roll", "pitch", "yaw"))


class _Vectors:
    """``Y_rate`` and ``E`` of one partition, filled by quantity name (others stay 0)."""

    def __init__(self, part: PhasePartition, legs: Sequence[str]) -> None:
        self.slots = _slots(part, legs)
        self.rate = [0.0] * self.slots.size
        self.error = [0.0] * self.slots.size

    def set(self, name: str, rate: float, error: float) -> None:
        k = self.slots.index.get(name)
        if k is not None:
            self.rate[k] = rate
            self.error[k] = error

    def set_end(self, leg: str, v: Sequence[float], e: Sequence[float],
                w: Sequence[float], ew: Sequence[float]) -> None:
        """A leg end's (v, w) rates and errors, each (3,) in E_i axes."""
        for k, a, b in zip(self.slots.end[leg], (*v, *w), (*e, *ew)):
            if k >= 0:
                self.rate[k] = a
                self.error[k] = b

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.rate, dtype=float), np.array(self.error, dtype=float)


def _mean(values: list[float]) -> float:
    """``np.mean`` of a few floats (numpy sums fewer than 8 in order)."""
    return sum(values) / len(values) if len(values) < 8 else float(np.mean(values))


def build_reference(model: KinematicsModel, system: PartitionedSystem, ctx: ReferenceContext,
                    t: float, T_world_B: pin.SE3, rpy: np.ndarray, qj: np.ndarray,
                    mode: str, gait: GaitPhase | None, t_clock: float | None = None
                    ) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """``(Y_rate, E, desired_points)`` for the partition of ``system``.

    ``t`` is the path time, ``t_clock`` the run's clock (arm tasks; default ``t``).
    ``desired_points`` maps each leg to its desired (2,) point on its side track (for logs).

    A world vector ``(0, 0, z)`` is ``z R[2, :]`` in E_i axes exactly (``R^T`` times it,
    whatever the order of the sum); only the general ones go through ``R.T @``.
    """
    names = [li.limb.name for li in model.legs]
    out = _Vectors(system.part, names)
    path = ctx.path
    t = float(t)
    f = path.frame(t)
    base = T_world_B.translation
    poses = leg_end_poses(model, qj, T_world_B)
    des_pts: dict[str, np.ndarray] = {}
    clear: np.ndarray | None = None  # contact clearances above the map, when needed
    # body
    if mode == "walking" and gait is not None:
        (bpx, bpy), (bvx, bvy) = gait.body_p, gait.body_v
    else:
        bpx, bpy, bvx, bvy = f.x, f.y, f.vx, f.vy
    bx, by, bz, roll, pitch, yaw = _BODY
    out.set(bx, float(bvx), float(bpx - base[0]))
    out.set(by, float(bvy), float(bpy - base[1]))
    zc = _mean([float(p.translation[2]) for p in poses])
    out.set(bz, 0.0, float(zc + ctx.body_height - base[2]))
    out.set(roll, 0.0, float(-rpy[0]))
    out.set(pitch, 0.0, float(-rpy[1]))
    out.set(yaw, f.yaw_rate, wrap_angle(f.heading - float(rpy[2])))
    for i, (leg, T) in enumerate(zip(names, poses)):
        lat, lon = ctx.lateral[leg], ctx.longitudinal[leg]
        des_pts[leg] = np.array(path.side_point_xy(t, lat, lon))
        if mode == "rolling":
            p = T.translation
            R = T.rotation
            (r00, _, _), (r10, _, _), z = R.tolist()
            # rigid motion of the path frame carried to the contact point
            px, py = float(p[0]), float(p[1])
            vx = f.vx - f.yaw_rate * (py - f.y)
            vy = f.vy + f.yaw_rate * (px - f.x)
            gx, gy = ctx.terrain_map.gradient(px, py)
            v = np.array([vx, vy, gx * vx + gy * vy])
            if clear is None:
                clear = leg_clearance(model, ctx.terrain_map, qj, T_world_B).clearance
            # heading of the rolling axis x_E towards the tangent of its side track
            psi_track, steer = path.track(p, lat, t + lon / path.speed)
            psi_t = psi_track + math.atan(ctx.k_lat * steer)
            err = wrap_angle(psi_t - math.atan2(r10, r00))
            if abs(err) > math.pi / 2:  # x_E points backwards on this leg
                err = wrap_angle(err + math.pi)
            err = min(max(err, -ctx.max_heading_error), ctx.max_heading_error)
            c = -float(clear[i])
            out.set_end(leg, R.T @ v, (z[0] * c, z[1] * c, z[2] * c),
                        (z[0] * f.yaw_rate, z[1] * f.yaw_rate, z[2] * f.yaw_rate),
                        (z[0] * err, z[1] * err, z[2] * err))
        elif gait is None or gait.swing != leg:
            # a stance foot does not move; the gap of its contact (a wheel's lowest disc
            # point, a point foot's origin) above the map is fed back so that the four-foot
            # phases stay consistent (otherwise the rigid robot rocks onto one support
            # triangle and the gap opens when a foot of that triangle lifts)
            if clear is None:
                clear = leg_clearance(model, ctx.terrain_map, qj, T_world_B).clearance
            z = T.rotation[2].tolist()
            c = -float(clear[i])
            out.set_end(leg, _ZERO, (z[0] * c, z[1] * c, z[2] * c), _ZERO, _ZERO)
        elif gait.foot_p is not None and gait.foot_v is not None:
            R = T.rotation
            out.set_end(leg, R.T @ gait.foot_v, R.T @ (gait.foot_p - T.translation), _ZERO,
                        _ZERO)
    if ctx.arm_tasks:
        tc = t if t_clock is None else t_clock
        for li, T in zip(model.arms, arm_end_poses(model, qj, T_world_B)):
            task = ctx.arm_tasks.get(li.limb.name)
            if task is None:
                continue
            target = task.target(tc)
            e, ew = target.errors(T)
            twist = np.concatenate([target.velocity, target.angular_velocity])
            pose_err = np.concatenate([e, ew])
            for k, comp in enumerate(END_COMPONENTS):  # world-aligned (hybrid_qp.partition)
                out.set(end_quantity(li.limb.name, comp), float(twist[k]), float(pose_err[k]))
    Y_rate, E = out.arrays()
    return Y_rate, E, des_pts
