"""Arm-end tasks (hybrid_qp/sim/arm_task.py) and the arm in the closed loop: the scenario
table, the targets and their error sign, the run's checks, the QP's bounds on the arm
joints, and a short run of the shipped mobile manipulator holding a pose over a bump."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from control_problems import random_problem

from hybrid_qp.control import load_formulation, make_controller
from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.experiment import run_experiment
from hybrid_qp.partition import PartitionedSystem, load_partitions, partitions_path
from hybrid_qp.rundir import load_run
from hybrid_qp.sim.arm_task import ArmTask
from hybrid_qp.sim.runner import Simulation
from hybrid_qp.sim.scenario import load_scenario, parse_scenario

BASE = {"name": "mm", "robot": "mobile_manipulator", "duration": 1.0, "dt": 0.01,
        "terrain": {"kind": "flat"}, "switching": {"enabled": False}}


def _scenario(**extra):
    return parse_scenario({**BASE, **extra}, "mm.toml")


@pytest.mark.parametrize("table, field, text", [
    ({"hand": {}}, "arm_task.hand", "not an arm of robot 'mobile_manipulator'; arms: arm"),
    ({"arm": {"kind": "circle"}}, "arm_task.arm.kind", "circle"),
    ({"arm": {"kind": "line"}}, "arm_task.arm.velocity", "a line task needs velocity"),
    ({"arm": {"velocity": [0.1, 0, 0]}}, "arm_task.arm.velocity", "a hold task has no"),
    ({"arm": {"position": [0.1, 0.0]}}, "arm_task.arm.position", "a list of 3 numbers"),
    ({"arm": {"kind": "line", "velocity": [0, 0, 11.0]}}, "arm_task.arm.velocity[2]",
     "[-10.0, 10.0] m/s"),
    ({"arm": {"rpy_deg": [0, "x", 0]}}, "arm_task.arm.rpy_deg[1]", "finite number"),
    ({"arm": {"speed": 1}}, "arm_task.arm.speed", ""),
])
def test_bad_arm_task_names_the_field(table, field, text):
    with pytest.raises(ScenarioError) as info:
        _scenario(arm_task=table)
    assert info.value.field == field and text in str(info.value)


def test_targets_hold_and_line_and_the_error_sign():
    start = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([1.0, 2.0, 0.5]))
    hold = ArmTask("arm", "hold", None, None).resolve(start)
    tgt = hold.target(7.0)
    np.testing.assert_allclose(tgt.position, start.translation, atol=1e-15)
    np.testing.assert_allclose(tgt.rotation, start.rotation, atol=1e-12)
    assert not tgt.velocity.any() and not tgt.angular_velocity.any()
    line = ArmTask("arm", "line", (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.1, -0.2, 0.0))
    np.testing.assert_allclose(line.target(2.0).position, [0.2, -0.4, 1.0])
    # E = target - measured: moving the arm end by E (and rotating by exp(e_w)) reaches it
    meas = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.05, -0.1), np.array([0.1, 0.0, 0.9]))
    e, ew = line.target(0.0).errors(meas)
    np.testing.assert_allclose(meas.translation + e, [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(pin.exp3(ew) @ meas.rotation, np.eye(3), atol=1e-12)
    with pytest.raises(ValueError, match="not resolved"):
        ArmTask("arm", "hold", None, None).target(0.0)


def test_an_arm_end_desired_without_a_task_is_refused():
    fc = load_formulation("paper_pinv")
    with pytest.raises(ScenarioError) as info:
        Simulation(_scenario(), fc)
    assert info.value.field == "arm_task" and "arm.end quantities desired" in str(info.value)


def test_a_task_whose_arm_end_is_not_desired_is_refused(tmp_path):
    p = tmp_path / "held.partitions.toml"
    p.write_text('[modes.rolling]\nactuated = ["*.shoulder", "*.hip", "*.knee"]\n'
                 'desired = ["body.x", "body.y", "body.yaw", "body.roll", "body.pitch"]\n'
                 'unknown = ["body.z", "*.end.vx", "*.end.wx", "*.end.wy"]\nknown = "rest"\n')
    fc = dataclasses.replace(load_formulation("paper_pinv"), partitions=str(p))
    with pytest.raises(ScenarioError, match="the task would be ignored") as info:
        Simulation(_scenario(arm_task={"arm": {}}), fc)
    assert info.value.field == "arm_task.arm"
    # without a task the arm is carried rigidly: a run keeps its joints at q0
    sim = Simulation(_scenario(), fc)
    res = sim.run(tmp_path / "held", progress=False, duration=0.2)
    run = load_run(res.out_dir)
    arm = [k for k, n in enumerate(run.joint_names) if n.startswith("arm/")]
    np.testing.assert_allclose(run.q[:, arm], sim.model.q0[arm][None].repeat(run.n_steps, 0),
                               atol=5e-7)  # the time series' 6 decimals
    assert np.isnan(run.extra["arm_err:arm"]).all()


def test_qp_bounds_cover_the_arm_joints(mm_model):
    """The position and velocity limits of the QP bound the arm's actuated joints: at its
    upper limit a joint may only move back."""
    parts = load_partitions(partitions_path("mobile_manipulator"), mm_model)
    ctrl = make_controller(mm_model, load_formulation("qp_qpsolvers_daqp"))
    pb = random_problem(mm_model, parts, np.random.default_rng(2), "rolling", "rolling")
    act = pb.system.joints_of(pb.system.part.act)
    arm_cols = [i for i, j in enumerate(act) if mm_model.joint_names[j].startswith("arm/")]
    assert len(arm_cols) == 6
    built = ctrl.build(pb)[0]
    v = mm_model.velocity[act[arm_cols]]
    np.testing.assert_allclose(built.problem.ub[arm_cols], v)
    q = pb.qj.copy()
    j = act[arm_cols[1]]
    q[j] = mm_model.upper[j]
    sys = PartitionedSystem.build(mm_model, pb.system.part, q, pb.R_world_B)
    built = ctrl.build(dataclasses.replace(pb, system=sys, qj=q))[0]
    assert built.problem.ub[arm_cols[1]] <= 1e-12 < built.problem.ub[arm_cols[0]]


@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_mobile_manipulator_holds_its_arm_end_over_a_bump(tmp_path, formulation):
    """CI version of arm_hold_bumps: 4 s, the right rear wheel climbs 4 cm of its bump."""
    sc = load_scenario("arm_hold_bumps")
    res = run_experiment(sc, formulation, tmp_path / formulation, progress=False,
                         duration=4.0)
    m = res.metrics
    assert res.status == "completed", (res.status, m.get("violations"))
    assert m["arm_end_error_max_m"] <= 0.01 and m["fallback_steps"] == 0
    assert m["highest_terrain_m"]["right"] > 0.035  # it is on the bump
    run = load_run(res.out_dir)
    arm = [k for k, n in enumerate(run.joint_names) if n.startswith("arm/")]
    assert np.ptp(run.q[:, arm], axis=0).max() > 0.05  # the arm moved to hold the pose
    ends = np.column_stack([run.extra[f"arm_{c}:arm"] for c in "xyz"])
    assert np.ptp(ends, axis=0).max() < 0.02 < np.ptp(run.base[:, 0])
    rpy = np.column_stack([run.extra[f"arm_{c}:arm"] for c in ("roll", "pitch", "yaw")])
    assert np.ptp(np.unwrap(rpy, axis=0), axis=0).max() < 0.01  # the attitude held too


def test_a_line_task_moves_the_arm_end_along_its_world_velocity(tmp_path):
    sc = _scenario(duration=2.0, path={"kind": "circle", "radius": 10.0,
                                       "period": 1256.6370614359173,
                                       "start_angle": -1.5707963267948966},
                   arm_task={"arm": {"kind": "line", "velocity": [0.05, 0.0, 0.03]}})
    res = run_experiment(sc, "qp_qpsolvers_daqp", tmp_path / "line", progress=False)
    assert res.status == "completed" and res.metrics["arm_end_error_max_m"] < 1e-3
    run = load_run(res.out_dir)
    ends = np.column_stack([run.extra[f"arm_{c}:arm"] for c in "xyz"])
    np.testing.assert_allclose(ends[-1] - ends[0], [0.05 * 1.99, 0.0, 0.03 * 1.99], atol=1e-3)
