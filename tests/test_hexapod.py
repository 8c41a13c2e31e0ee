"""A robot that is not SILO4: six point-footed legs (issue 14's acceptance).

Two robots: the shipped ``hexapod`` (hybrid_qp/robot/robots/hexapod.toml, its partitions and
the short ``hexapod_line`` scenario, run here for CI with both laws) and one written from
scratch in ``tmp_path`` (other dimensions, D-H rows without a template, its own partitions
file beside it), taken through load, ``analyze`` and a short run. Neither gives a gait order,
a CoM shift, a body height or an initial mode: the defaults come from the geometry.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hybrid_qp.cli import main
from hybrid_qp.experiment import run_experiment
from hybrid_qp.partition import analyze, load_partitions, partitions_path
from hybrid_qp.robot.description import load_description
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.rundir import load_run
from hybrid_qp.sim.scenario import load_scenario

LEG_ROWS = """
[[limbs.joints]]
name = "coxa"
role = "active"
dh = [0.0, 0.0, 0.05, 1.5707963267948966]
lower = -0.7
upper = 0.7
q0 = 0.0
velocity = 6.0
mass = 0.1
[[limbs.joints]]
name = "femur"
role = "active"
dh = [0.0, 0.0, 0.12, 0.0]
lower = -0.7
upper = 1.4
q0 = 0.3
velocity = 6.0
mass = 0.15
[[limbs.joints]]
name = "tibia"
role = "active"
dh = [0.0, 0.0, 0.17, 0.0]
lower = -2.8
upper = -0.5
q0 = -1.8707963267948966
velocity = 6.0
mass = 0.1
[limbs.end]
kind = "foot"
xyz = [0.0, 0.0, 0.0]
rpy = [0.0, -1.5707963267948966, 0.0]
"""


def _scratch_robot(tmp_path):
    """``bug.toml``: six legs of three active joints (radians), mounts on an oval body."""
    mounts = {"fl": (0.25, 0.12, 1.2), "ml": (0.0, 0.15, 1.5707963267948966),
              "bl": (-0.25, 0.12, 1.9), "fr": (0.25, -0.12, -1.2),
              "mr": (0.0, -0.15, -1.5707963267948966), "br": (-0.25, -0.12, -1.9)}
    text = 'name = "bug"\n[body]\nmass = 3.0\nsize = [0.55, 0.26, 0.06]\n'
    for name, (x, y, yaw) in mounts.items():
        text += (f'\n[[limbs]]\nname = "{name}"\nkind = "leg"\n'
                 f'mount = {{ xyz = [{x}, {y}, 0.0], rpy = [0.0, 0.0, {yaw}] }}\n' + LEG_ROWS)
    (tmp_path / "bug.toml").write_text(text)
    (tmp_path / "bug.partitions.toml").write_text(
        '[modes.walking]\nphases = ["bl", "ml", "fl", "br", "mr", "fr"]\n'
        'actuated = ["*.coxa", "*.femur", "*.tibia"]\n'
        'desired = ["{swing}.end.vx", "{swing}.end.vy", "{swing}.end.vz", "body.x", '
        '"body.y", "body.yaw", "body.roll", "body.pitch"]\n'
        'unknown = ["body.z", "*.end.wx", "*.end.wy", "*.end.wz"]\nknown = "rest"\n')
    return tmp_path / "bug.toml"


def test_a_six_legged_robot_written_from_scratch_loads_analyzes_and_walks(tmp_path, capsys):
    robot = _scratch_robot(tmp_path)
    desc = load_description(str(robot))
    assert [lb.name for lb in desc.legs] == ["fl", "ml", "bl", "fr", "mr", "br"]
    assert not desc.can_roll and desc.gait_order is None
    model = KinematicsModel(desc)
    # the feet at q0: below the mounts, the tibia vertical (independent of the model: the
    # planar chain coxa + femur cos(q1) in the mount's direction, femur sin(q1) - tibia down)
    for li in model.legs:
        x, y, _ = li.limb.mount_xyz
        yaw = li.limb.mount_rpy[2]
        reach = 0.05 + 0.12 * math.cos(0.3)
        foot = model.T_B_E(model.limbs.index(li), model.q0)
        np.testing.assert_allclose(foot.translation, [x + reach * math.cos(yaw),
                                                      y + reach * math.sin(yaw),
                                                      0.12 * math.sin(0.3) - 0.17], atol=1e-12)
        np.testing.assert_allclose(foot.rotation[:, 2], [0, 0, 1], atol=1e-12)  # z up
    # analyze: every phase (the six swings and the default phase none) is consistent,
    # 36 rows of rank 36 in 37 unknowns: the body height is the null space
    parts = load_partitions(partitions_path(str(robot)), model)
    rows = analyze(model, parts)
    assert [r["phase"] for r in rows] == ["bl", "ml", "fl", "br", "mr", "fr", "none"]
    for r in rows:
        assert (r["rows"], r["rank_A"], r["rank_AB"], r["nullity"]) == (36, 36, 36, 1), r
    assert main(["analyze", "--robot", str(robot)]) == 0
    assert "walking   none" in capsys.readouterr().out
    # a short walk on a straight line with every gait default from the geometry
    (tmp_path / "walk.toml").write_text(
        'name = "bug_walk"\nrobot = "bug.toml"\nduration = 4.0\n'
        '[path]\nkind = "line"\nspeed = 0.02\n[gait]\ncycle = 3.0\n')
    sc = load_scenario(tmp_path / "walk.toml")
    assert sc.gait.order == ("bl", "ml", "fl", "br", "mr", "fr")    # the wave gait
    assert sc.gait.com_shift == 0.0 and sc.switching.initial_mode == "walking"
    res = run_experiment(sc, "paper_pinv", tmp_path / "run", progress=False)
    m = res.metrics
    assert res.status == m["status"] == "completed", m["violations"]
    assert m["time_walking_s"] == pytest.approx(4.0) and m["min_margin"] > 0.1
    swung = {res_leg for res_leg, ph in _swings(res.out_dir)}
    assert len(swung) >= 3                       # legs lifted one at a time, in wave order
    # each leg is measured against its own side track (run.json's leg_lateral): the corner
    # feet of this robot sit 4 cm nearer the centre line than the middle ones, which a
    # mean track width for every leg showed as a 2 cm "error"
    info = json.loads((res.out_dir / "run.json").read_text())
    assert info["leg_lateral"]["fl"] == pytest.approx(info["leg_lateral"]["ml"] - 0.041,
                                                      abs=1e-3)
    assert m["path_error_max_m"] < 0.005


def _swings(run_dir):
    run = load_run(run_dir)
    legs = json.loads((run_dir / "run.json").read_text())["legs"]
    seq = []
    for ph in run.phase:
        if 0 <= ph < len(legs) and (not seq or seq[-1][0] != legs[int(ph)]):
            seq.append((legs[int(ph)], int(ph)))
    return seq


@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_shipped_hexapod_line_short(tmp_path, formulation):
    """CI's short run of the shipped hexapod (the scenario's first 8 s)."""
    res = run_experiment("hexapod_line", formulation, tmp_path / formulation, duration=8.0,
                         progress=False)
    m = res.metrics
    info = json.loads((res.out_dir / "run.json").read_text())
    assert res.status == info["status"] == m["status"] == "completed"
    assert info["violations"] == [] and info["not_checked"] == []
    assert info["path"]["kind"] == "line"
    assert m["rate_violation_steps"] == 0 and m["limit_violation_steps"] == 0
    assert m["fallback_steps"] == 0 and m["solver_failures"] == 0
    assert m["min_margin"] > 0.1 and m["max_penetration_m"] <= 0.002
    assert m["path_error_max_m"] < 0.01
    order = list(load_scenario("hexapod_line").gait.order)
    seq = [leg for leg, _ in _swings(res.out_dir)]
    assert len(seq) >= 4
    k = order.index(seq[0])
    assert seq == [order[(k + i) % 6] for i in range(len(seq))]
