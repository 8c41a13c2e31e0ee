"""A logged run's robot configurations: its model, joint vectors, body poses, limb points.

What the figures and the animation need to redraw the robot from a run directory's time
series (:mod:`hybrid_qp.rundir`). Frames and units as in :mod:`hybrid_qp.robot.model`:
world W with z up, body B; positions [m], angles [rad].
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from hybrid_qp.exceptions import ConfigError, HybridQPError
from hybrid_qp.robot.description import load_description
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.rundir import RUN_JSON, TIMESERIES_CSV, RunData

__all__ = ["load_run_model", "model_joints", "base_pose", "limb_points"]


def load_run_model(run: RunData) -> KinematicsModel:
    """The kinematics model of ``run.json["robot"]`` (a shipped name or a TOML path).

    Raises:
        ConfigError: no ``robot`` key, the robot cannot be loaded, or a ``q:`` column of
            the run names a joint the model does not have.
    """
    src = run.run_dir / RUN_JSON
    robot = run.info.get("robot")
    if not isinstance(robot, str) or not robot:
        raise ConfigError("missing robot name", source=src, field="robot", value=robot)
    try:
        model = KinematicsModel(load_description(robot))
    except HybridQPError as exc:
        raise ConfigError(f"cannot load robot {robot!r}: {exc}", source=src, field="robot",
                          value=robot) from None
    unknown = [j for j in run.joint_names if j not in model.joint_names]
    if unknown:
        raise ConfigError(f"joint columns not in robot {robot!r}: " + ", ".join(unknown),
                          source=run.run_dir / TIMESERIES_CSV, field="header")
    return model


def model_joints(run: RunData, model: KinematicsModel) -> np.ndarray:
    """The model's joint vectors ``(T, model.n_joints)``; joints not logged stay at ``q0``."""
    qj = np.tile(model.q0, (run.n_steps, 1))
    for c, name in enumerate(run.joint_names):
        qj[:, model.joint_names.index(name)] = run.q[:, c]
    return qj


def base_pose(run: RunData, k: int) -> pin.SE3:
    """``T_world_B`` at row ``k`` from the base position and roll, pitch, yaw."""
    R = pin.rpy.rpyToMatrix(*(float(v) for v in run.rpy[k]))
    return pin.SE3(R, run.base[k].astype(float))


def limb_points(model: KinematicsModel, qj: np.ndarray,
                T_world_B: pin.SE3) -> dict[str, np.ndarray]:
    """World positions of each limb's frames ``(m, 3)`` [m], from the body outwards.

    The points are the limb's mount frame, the distal D-H frame of every joint that moves
    the leg-end (not the wheel spin) and the leg-end frame ``"<limb>/end"``. For a wheel the
    last joint frame is the hub (the wheel's carrier) and the end is the contact point.
    """
    model.update(qj, T_world_B)
    out: dict[str, np.ndarray] = {}
    for li in model.limbs:
        name = li.limb.name
        frames = [f"{name}/mount"] + [f"{name}/{j.name}" for j in li.limb.joints
                                      if j.role != "wheel"] + [f"{name}/end"]
        out[name] = np.array([model.data.oMf[model.model.getFrameId(f)].translation
                              for f in frames])
    return out
