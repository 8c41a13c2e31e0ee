"""The MuJoCo plant (issue 13): MJCF of every shipped robot, physics checks on flat ground,
the walking stance, the [plant] table, and short_bump closed loops on the MuJoCo plant.

Real physics checks: each compares a MuJoCo measurement with the kinematics it should
reproduce (rolling speed ``omega r``, a still robot, planted feet), so a wrong gain, contact
parameter, frame or sign fails it.
"""

from __future__ import annotations

import json
import math
import tomllib

import mujoco  # the dev extra installs it
import numpy as np
import pinocchio as pin
import pytest

from hybrid_qp.exceptions import ConfigError, ScenarioError
from hybrid_qp.robot.description import load_description, shipped_robots
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.shipped import SCENARIOS_DIR
from hybrid_qp.sim.mujoco.mjcf import compile_model, to_mjcf, write_mjcf
from hybrid_qp.sim.mujoco.options import MujocoOptions
from hybrid_qp.sim.mujoco.plant import MujocoPlant
from hybrid_qp.sim.scenario import load_scenario, parse_scenario
from hybrid_qp.sim.terrain import FlatTerrain

ROBOTS = shipped_robots()


@pytest.mark.parametrize("robot", ROBOTS)
def test_mjcf_of_every_shipped_robot_compiles_and_matches_the_kinematics(robot, tmp_path):
    desc = load_description(robot)
    km = KinematicsModel(desc)
    mj = to_mjcf(desc)
    m = compile_model(mj)
    d = mujoco.MjData(m)
    assert m.nu == sum(j is not None for j in mj.joints)
    assert math.isclose(float(np.sum(m.body_mass)), km.total_mass, rel_tol=1e-6)
    rng = np.random.default_rng(3)
    qj = np.clip(km.q0 + rng.uniform(-0.3, 0.3, km.n_joints), km.lower, km.upper)
    T = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.7), np.array([0.3, -0.2, 0.5]))
    q = pin.Quaternion(T.rotation)
    d.qpos[:7] = [*T.translation, q.w, q.x, q.y, q.z]
    for i, name in enumerate(mj.joints):
        if name is not None:
            d.qpos[m.jnt_qposadr[m.joint(name).id]] = qj[i]
        else:
            qj[i] = km.q0[i]
    mujoco.mj_kinematics(m, d)
    for li in km.limbs:  # the wheel hubs and axles where the kinematics puts them
        C = km.frame_pose(li.carrier_frame, qj, T)
        if li.wheel is not None:
            b = m.body(km.joint_names[li.wheel]).id
            np.testing.assert_allclose(d.xpos[b], C.translation, atol=1e-12)
            np.testing.assert_allclose(d.xmat[b].reshape(3, 3)[:, 2], C.rotation[:, 2],
                                       atol=1e-12)
    out = write_mjcf(desc, tmp_path / f"{robot}.xml")
    assert mujoco.MjModel.from_xml_path(str(out)).nu == m.nu


def _forward_rates(km: KinematicsModel, w: float) -> np.ndarray:
    """Wheel rates that roll every wheel forward (+x of B) at ``w`` [rad/s]."""
    qd = np.zeros(km.n_joints)
    for li in km.legs:
        E = km.T_B_E(km.limbs.index(li), km.q0)
        assert li.wheel is not None
        qd[li.wheel] = w * np.sign(E.rotation[0, 0])
    return qd


@pytest.fixture(scope="module")
def flat_silo4():
    km = KinematicsModel(load_description("silo4"))
    plant = MujocoPlant(km, FlatTerrain(0.0), MujocoOptions(extent=(-3, 3, -3, 3)))
    return km, plant


def _settle(km, plant):
    T0 = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.33]))
    return plant.settle(T0, km.q0.copy(), "rolling")


def test_constant_wheel_rate_moves_the_body_at_omega_r(flat_silo4):
    km, plant = flat_silo4
    s = _settle(km, plant)
    assert all(s.support)
    w, r, dt = 2.0, 0.06, 0.01
    qd = _forward_rates(km, w)
    for _ in range(200):  # 2 s to reach the steady speed
        s = plant.step(s, qd, dt).state
    x0, t0 = s.T_world_B.translation.copy(), s.t
    for _ in range(200):
        ps = plant.step(s, qd, dt)
        s = ps.state
    v = (s.T_world_B.translation - x0) / (s.t - t0)
    assert abs(v[0] - w * r) <= 0.05 * w * r, v
    assert abs(v[1]) < 0.01 * w * r
    assert ps.converged and all(s.support)
    # the physics sample: four loaded wheels carrying the robot's weight, little slip
    np.testing.assert_allclose(ps.physics.normal_force.sum(), km.total_mass * 9.81, rtol=0.05)
    assert np.nanmax(ps.physics.slip) < 0.05 * w * r


def test_standing_still_for_5_s_drifts_at_most_2_mm(flat_silo4):
    km, plant = flat_silo4
    s = _settle(km, plant)
    p0 = s.T_world_B.translation.copy()
    for _ in range(500):
        ps = plant.step(s, np.zeros(km.n_joints), 0.01)
        s = ps.state
    assert np.linalg.norm(s.T_world_B.translation - p0) <= 0.002
    assert ps.converged and ps.height_error < 0.002


def test_the_state_must_be_the_last_one_returned(flat_silo4):
    km, plant = flat_silo4
    s0 = _settle(km, plant)
    s1 = plant.step(s0, np.zeros(km.n_joints), 0.01).state
    with pytest.raises(ConfigError, match="last state"):
        plant.step(s0, np.zeros(km.n_joints), 0.01)
    assert plant.step(s1, np.zeros(km.n_joints), 0.01).state.t == pytest.approx(0.02)


def test_a_blown_up_physics_step_is_reported_not_propagated(flat_silo4, tmp_path,
                                                            monkeypatch, caplog):
    km, plant = flat_silo4
    s = _settle(km, plant)
    monkeypatch.chdir(tmp_path)
    plant.mj_data.qvel[7] = np.nan   # a diverged joint velocity
    ps = plant.step(s, np.zeros(km.n_joints), 0.01)
    assert not ps.converged
    assert "unstable" in caplog.text and not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert np.isfinite(ps.state.qj).all() and np.isfinite(ps.state.T_world_B.translation).all()
    ps = plant.step(ps.state, np.zeros(km.n_joints), 0.01)   # and the run goes on
    assert ps.converged and all(ps.state.support)


def test_rate_limits_saturate_and_count_like_the_kinematic_plant(flat_silo4):
    km, plant = flat_silo4
    s = _settle(km, plant)
    qd = np.zeros(km.n_joints)
    j = km.joint_names.index("leg1/shoulder")
    qd[j] = 3.0 * km.velocity[j]
    ps = plant.step(s, qd, 0.01)
    assert ps.rate_violations == 1 and ps.rate_saturated == ("leg1/shoulder",)
    assert ps.rate_worst == pytest.approx(3.0)


def _flat_walk(duration: float) -> dict:
    return {"name": "mujoco_flat_walk", "robot": "silo4", "duration": duration, "dt": 0.01,
            "initial_mode": "walking", "path": {"kind": "circle", "radius": 2.5,
                                                "period": 400.0,
                                                "start_angle": -math.pi / 2},
            "terrain": {"kind": "flat"}, "gait": {"cycle": 3.5},
            "switching": {"enabled": False}, "plant": {"kind": "mujoco"}}


def test_a_walking_cycle_on_flat_ground_keeps_stance_feet_within_5_mm(tmp_path):
    from hybrid_qp.metrics import compute_metrics
    from hybrid_qp.rundir import load_run
    from hybrid_qp.sim.runner import run

    sc = parse_scenario(_flat_walk(9.0))
    summary = run(sc, "paper_pinv", tmp_path / "walk", progress=False)
    assert summary.status == "completed"
    data = load_run(tmp_path / "walk")
    m = compute_metrics(data)
    assert m["walking_cycles"] >= 1, m["walking_cycles"]
    # a loaded stance foot: not the swing leg, terrain normal force > 10 N (MuJoCo's own);
    # the foot does not move while it carries (landing and unloading included at > 10 N)
    fn = data.extra["normal_force"]
    assert np.isfinite(fn).all()
    worst, periods = 0.0, 0
    for i in range(len(data.legs)):
        loaded = (data.phase != i) & (fn[:, i] > 10.0)
        k = 0
        while k < data.n_steps:
            if not loaded[k]:
                k += 1
                continue
            e = k
            while e < data.n_steps and loaded[e]:
                e += 1
            seg = data.end[k:e, i]
            worst = max(worst, float(np.max(np.linalg.norm(seg - seg[0], axis=1))))
            periods += 1
            k = e
    assert periods >= 8  # every foot planted at least twice
    assert worst <= 0.005, worst


def test_plant_table_errors_name_the_field():
    base = _flat_walk(1.0)
    for plant, field in (({"kind": "bullet"}, "plant.kind"),
                         ({"kind": "mujoco", "kp": -1.0}, "plant.kp"),
                         ({"kind": "mujoco", "stiffnes": 1.0}, "plant.stiffnes"),
                         ({"kind": "kinematic", "kp": 10.0}, "plant.kp"),
                         ({"kind": "mujoco", "solref": [0.001, 1.0]}, "plant.solref"),
                         ({"kind": "mujoco", "solimp": [0.9, 0.8, 0.001]}, "plant.solimp")):
        with pytest.raises(ScenarioError) as exc:
            parse_scenario({**base, "plant": plant})
        assert exc.value.field == field, (plant, exc.value)
    with pytest.raises(ScenarioError) as exc:
        parse_scenario({**base, "faults": {"wheel_slip": 0.1}})
    assert exc.value.field == "faults.wheel_slip"
    sc = parse_scenario({**base, "plant": {"kind": "mujoco", "kp": 500.0, "substep": 0.002}})
    assert sc.plant.mujoco.kp == 500.0 and sc.plant.mujoco.substep == 0.002
    assert parse_scenario({**base, "plant": {}}).plant.kind == "kinematic"


@pytest.mark.parametrize("name", ["short_bump", "paper_circle"])
def test_mujoco_twins_differ_from_their_scenario_only_in_name_and_plant(name):
    a = tomllib.loads((SCENARIOS_DIR / f"{name}.toml").read_text())
    b = tomllib.loads((SCENARIOS_DIR / "mujoco" / f"mujoco_{name}.toml").read_text())
    assert b.pop("name") == f"mujoco_{name}" and b.pop("plant")["kind"] == "mujoco"
    a.pop("name")
    assert a == b
    assert load_scenario(f"mujoco_{name}").plant.kind == "mujoco"


@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_short_bump_completes_in_mujoco(formulation, tmp_path):
    """The MuJoCo twin of short_bump, shortened to 14 s (the full 30 s run is in the
    benchmark table, benchmarks/mujoco_table.py): rolling, the switch to walking at the bump,
    walking steps; every validity check holds (status ``completed``)."""
    from hybrid_qp.experiment import run_experiment

    out = tmp_path / formulation
    m = run_experiment("mujoco_short_bump", formulation, out, duration=14.0,
                       progress=False).metrics
    info = json.loads((out / "run.json").read_text())
    assert info["plant"]["kind"] == "mujoco"
    assert m["status"] == "completed", m.get("violation_details")
    assert m["mode_switches"] >= 1 and m["time_walking_s"] > 5.0
    assert m["torque_peak_Nm"] is not None and m["slip_max_mps"] is not None
    assert m["normal_force_mean_N"] > 0.0


def test_the_package_imports_and_runs_kinematic_scenarios_without_mujoco(tmp_path):
    """``mujoco`` is imported by the MuJoCo modules only when a model is compiled."""
    import subprocess
    import sys

    code = ("import sys; sys.modules['mujoco'] = None\n"
            "import hybrid_qp.cli, hybrid_qp.sim.runner, hybrid_qp.sim.mujoco.plant\n"
            "from hybrid_qp.sim.runner import run\n"
            f"s = run('short_bump', 'paper_pinv', {str(tmp_path / 'k')!r}, duration=0.05,"
            " progress=False)\n"
            "assert s.status.startswith('completed'), s.status\n"
            "from hybrid_qp.sim.scenario import load_scenario\n"
            "from hybrid_qp.sim.runner import Simulation\n"
            "from hybrid_qp.control import load_formulation\n"
            "from hybrid_qp.exceptions import ScenarioError\n"
            "try:\n"
            "    Simulation(load_scenario('mujoco_short_bump'), load_formulation('paper_pinv'))\n"
            "except ScenarioError as exc:\n"
            "    assert exc.field == 'plant.kind', exc\n"
            "    print('needs mujoco:', exc)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert "needs mujoco" in out.stdout


def test_the_height_field_is_the_terrain_within_a_quarter_millimetre():
    from hybrid_qp.sim.runner import path_extent

    sc = load_scenario("short_bump")
    ter = sc.terrain.true
    mj = to_mjcf(load_description("silo4"), MujocoOptions(extent=path_extent(sc.path)), ter)
    m = compile_model(mj)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    g = m.geom("terrain").id
    rng = np.random.default_rng(0)
    xy = np.column_stack([rng.uniform(0.25, 0.75, 500), rng.uniform(-2.3, -1.75, 500)])
    top = 5.0
    z = np.array([top - mujoco.mj_rayHfield(m, d, g, np.array([x, y, top]),
                                            np.array([0.0, 0.0, -1.0])) for x, y in xy])
    h = np.asarray(ter.height(xy[:, 0], xy[:, 1]))
    assert h.max() > 0.07   # the samples cover the 8 cm bump
    assert np.max(np.abs(z - h)) <= 2.5e-4
