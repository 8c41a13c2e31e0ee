"""The actuation rules every plant applies, and the controller's measured view of a state.

One rule for the kinematic plant (:class:`~hybrid_qp.sim.plant.Plant`) and a physics plant
(:mod:`hybrid_qp.sim.mujoco`), so that rate and limit violations count the same on both:

* :func:`commanded_joints`: which joints a controller commands per mode (active joints;
  wheels too while rolling);
* :func:`saturate`: a command beyond ``v (1 + RATE_TOL)`` is clipped to ``+-v`` and counted;
* :func:`clamp_to_limits`: ``q + rate dt`` clamped to ``[lower, upper]``, a clamp beyond
  ``LIMIT_TOL`` counted with its excess;
* :func:`measure`: the state with roll/pitch IMU noise when that fault is on.

Units: [rad] or [m], [rad/s] or [m/s], [s]; vectors in ``model.joint_names`` order.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.plant.arguments import check_state
from hybrid_qp.sim.plant.options import PlantOptions
from hybrid_qp.sim.plant.state import Measurement, PlantState, copy_pose
from hybrid_qp.tolerances import LIMIT_TOL, RATE_TOL

__all__ = ["clamp_to_limits", "commanded_joints", "measure", "saturate"]


def commanded_joints(model: KinematicsModel) -> dict[str, np.ndarray]:
    """Per mode, the (n_joints,) mask of the joints a controller commands."""
    roles = np.array(model.roles)
    return {"rolling": (roles == "active") | (roles == "wheel"), "walking": roles == "active"}


def saturate(model: KinematicsModel, commanded: np.ndarray, qd: np.ndarray
             ) -> tuple[np.ndarray, tuple[str, ...], float]:
    """The rates the actuators execute: ``(rates, saturated joint names, worst ratio)``.

    Joints not ``commanded`` get 0. A command beyond ``v (1 + RATE_TOL)`` is clipped to
    ``+-v`` (``model.velocity``); the others are returned unchanged (bit for bit). The worst
    ratio is ``max |q_dot_cmd| / v`` over the commanded joints (0 when none is).
    """
    rate = np.where(commanded, qd, 0.0)
    v = model.velocity  # > 0 for every joint (the description checks it)
    ratio = np.abs(rate) / v
    sat = ratio > 1.0 + RATE_TOL
    worst = float(np.max(ratio[commanded])) if commanded.any() else 0.0
    if not sat.any():
        return rate, (), worst
    names = tuple(model.joint_names[j] for j in np.flatnonzero(sat))
    return np.where(sat, np.clip(rate, -v, v), rate), names, worst


def clamp_to_limits(model: KinematicsModel, q: np.ndarray, rate: np.ndarray, dt: float
                    ) -> tuple[np.ndarray, int, float]:
    """``q + rate dt`` within the limits: ``(q_new, limit violations, worst excess)``.

    A moving joint whose command passes a limit by more than ``LIMIT_TOL`` (a solver's
    round-off is not a violation) is clamped there and counted.
    """
    cmd = q + rate * dt
    lo, hi = model.lower, model.upper
    excess = np.maximum(np.maximum(cmd - hi, lo - cmd), 0.0)  # 0 for unbounded joints
    viol = (rate != 0.0) & (excess > LIMIT_TOL)
    if not viol.any():
        return cmd, 0, 0.0
    return np.where(viol, np.clip(cmd, lo, hi), cmd), int(np.count_nonzero(viol)), \
        float(np.max(excess[viol]))


def measure(state: PlantState, faults: PlantOptions, imu_rng: np.random.Generator,
            source: str) -> Measurement:
    """The controller's view of ``state``: roll and pitch with IMU noise (when ``faults``
    enable it, drawn from ``imu_rng``); position, yaw, joints, stance and footholds exact.

    Raises:
        ConfigError: When ``state`` is not a PlantState (``source`` names the caller).
    """
    state = check_state(state, source)
    roll, pitch, yaw = (float(v) for v in pin.rpy.matrixToRpy(state.T_world_B.rotation))
    if faults.faults and faults.imu_noise > 0.0:
        dr, dp = imu_rng.normal(0.0, faults.imu_noise, size=2)
        roll += float(dr)
        pitch += float(dp)
    T = pin.SE3(pin.rpy.rpyToMatrix(roll, pitch, yaw), state.T_world_B.translation.copy())
    return Measurement(t=state.t, mode=state.mode, T_world_B=T, qj=state.qj.copy(),
                       stance=state.stance,
                       footholds=tuple(copy_pose(F) for F in state.footholds),
                       roll=roll, pitch=pitch, yaw=yaw)
