"""Arm-end tasks of a scenario: hold a pose in the world, or follow a straight line.

A scenario gives one table per tasked arm, keyed by the arm's name::

    [arm_task.arm]
    kind = "hold"                 # "hold" | "line"
    position = [x, y, z]          # [m] in W, optional: the arm-end position at the start
    rpy_deg = [roll, pitch, yaw]  # [deg] in W (R = Rz Ry Rx), optional: the start attitude
    velocity = [vx, vy, vz]       # [m/s] in W, "line" only (required there)

``hold``: the arm-end pose is fixed in the world (the robot moves under it). ``line``: the
position moves at a constant world velocity from ``position``, the attitude is held. Time
is the run's clock ``t`` [s] from the start of the run. A pose left out is the arm-end pose
of the settled initial state (:meth:`ArmTask.resolve`).

The reference of the arm-end quantities (:mod:`hybrid_qp.partition`: world-aligned at the
arm end) is ``Y' = (v_W, w_W) = (velocity, 0)`` and the error ``E = (p_des - p,
log3(R_des R^T))``, both in world axes, so that with ``Y_cmd = Y' + kappa E`` the pose
error decays as ``exp(-kappa t)`` (the sign of :mod:`hybrid_qp.control.base`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hybrid_qp.config import Fields
from hybrid_qp.robot.description import RobotDescription

__all__ = ["ARM_TASK_KINDS", "MAX_ARM_SPEED", "ArmTask", "ArmTarget", "parse_arm_tasks"]

ARM_TASK_KINDS = ("hold", "line")
"""The kinds of arm-end task."""
MAX_ARM_SPEED = 10.0
"""Largest speed [m/s] of a ``line`` task per component."""
_MAX_POSITION = 1e4  # [m]


@dataclass(frozen=True)
class ArmTarget:
    """The desired arm-end pose and twist at one time, all in W.

    Attributes:
        position: (3,) [m]. rotation: (3, 3) ``R_W_A``.
        velocity: (3,) [m/s]. angular_velocity: (3,) [rad/s].
    """

    position: np.ndarray
    rotation: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray

    def errors(self, T_W_A: pin.SE3) -> tuple[np.ndarray, np.ndarray]:
        """``(p_des - p [m], log3(R_des R^T) [rad])`` of the measured pose, in W."""
        return (self.position - T_W_A.translation,
                np.asarray(pin.log3(self.rotation @ T_W_A.rotation.T)))


@dataclass(frozen=True)
class ArmTask:
    """One arm's task (module docstring).

    Attributes:
        arm: The arm's name.
        kind: One of :data:`ARM_TASK_KINDS`.
        position: (3,) [m] in W, or None (the start position).
        rpy: (3,) [rad] in W, or None (the start attitude).
        velocity: (3,) [m/s] in W (zero for ``hold``).
    """

    arm: str
    kind: str
    position: tuple[float, float, float] | None
    rpy: tuple[float, float, float] | None
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def resolve(self, start: pin.SE3) -> ArmTask:
        """This task with the pose it leaves out taken from ``start`` (the arm-end pose in W
        at the start of the run)."""
        pos = self.position if self.position is not None else \
            tuple(float(v) for v in start.translation)
        rpy = self.rpy if self.rpy is not None else \
            tuple(float(v) for v in pin.rpy.matrixToRpy(start.rotation))
        return ArmTask(self.arm, self.kind, pos, rpy, self.velocity)  # type: ignore[arg-type]

    def target(self, t: float) -> ArmTarget:
        """The desired pose and twist at clock time ``t`` [s] (a resolved task)."""
        if self.position is None or self.rpy is None:
            raise ValueError(f"arm task of {self.arm!r} is not resolved (call resolve)")
        v = np.asarray(self.velocity, dtype=float)
        return ArmTarget(position=np.asarray(self.position, dtype=float) + v * float(t),
                         rotation=pin.rpy.rpyToMatrix(*np.asarray(self.rpy, dtype=float)),
                         velocity=v, angular_velocity=np.zeros(3))

    def as_dict(self) -> dict[str, object]:
        return {"arm": self.arm, "kind": self.kind,
                "position": list(self.position) if self.position is not None else None,
                "rpy": list(self.rpy) if self.rpy is not None else None,
                "velocity": list(self.velocity)}


def _vector(f: Fields, key: str, lo: float, hi: float, unit: str) -> tuple[float, float, float]:
    v = f.data[key]
    if not (isinstance(v, list) and len(v) == 3):
        raise f.fail(key, f"expected a list of 3 numbers [{unit}], got {v!r}", v)
    out = []
    for k, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) \
                or not lo <= x <= hi:
            raise f.fail(f"{key}[{k}]", f"expected a finite number in [{lo}, {hi}] {unit}, "
                         f"got {x!r}", x)
        out.append(float(x))
    return (out[0], out[1], out[2])


def parse_arm_tasks(f: Fields, desc: RobotDescription) -> tuple[ArmTask, ...]:
    """The ``[arm_task]`` table of a scenario (module docstring) for robot ``desc``.

    Raises:
        ScenarioError (``f``'s error): an unknown arm, kind or field, a value out of range.
    """
    arms = [lb.name for lb in desc.arms]
    out = []
    for name in f.data:
        if name not in arms:
            raise f.fail(name, f"{name!r} is not an arm of robot {desc.name!r}; arms: "
                         + (", ".join(arms) or "(none)"), name)
        t = f.table(name)
        kind = t.str("kind", "hold", choices=ARM_TASK_KINDS)
        pos = _vector(t, "position", -_MAX_POSITION, _MAX_POSITION, "m") \
            if t.has("position") else None
        rpy = None
        if t.has("rpy_deg"):
            deg = _vector(t, "rpy_deg", -360.0, 360.0, "deg")
            rpy = (math.radians(deg[0]), math.radians(deg[1]), math.radians(deg[2]))
        if kind == "line":
            if not t.has("velocity"):
                raise t.fail("velocity", "a line task needs velocity = [vx, vy, vz] [m/s]")
            vel = _vector(t, "velocity", -MAX_ARM_SPEED, MAX_ARM_SPEED, "m/s")
        else:
            if t.has("velocity"):
                raise t.fail("velocity", "a hold task has no velocity (use kind = \"line\")",
                             t.data["velocity"])
            vel = (0.0, 0.0, 0.0)
        t.check_unknown(["kind", "position", "rpy_deg", "velocity"])
        out.append(ArmTask(name, kind, pos, rpy, vel))
    return tuple(out)
