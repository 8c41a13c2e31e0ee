"""Scenario files (sim/scenario.py): defaults that come from the robot file."""

from __future__ import annotations

import pytest

from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.robot.description import load_description, robot_path, shipped_robots
from hybrid_qp.sim.scenario import load_scenario, parse_scenario


def test_gait_order_defaults_to_the_robot_files():
    sc = parse_scenario({"duration": 1.0, "robot": "silo4"})
    assert sc.gait.order == load_description("silo4").gait_order


@pytest.mark.parametrize(("robot", "order"), [
    ("rover", ("lr", "lm", "lf", "rr", "rm", "rf")),
    ("hexapod", ("l3", "l2", "l1", "r3", "r2", "r1"))])
def test_without_a_gait_order_the_wave_gait_of_the_footholds(robot, order):
    """Neither the scenario nor the robot file gives it: each side back to front, left first
    (the rover's mounts all sit at two pivots: the order comes from its wheel contacts)."""
    assert load_description(robot).gait_order is None
    sc = parse_scenario({"duration": 1.0, "robot": robot,
                         "initial_mode": "walking" if robot == "hexapod" else "rolling"})
    assert sc.gait.order == order


def test_a_given_gait_order_wins():
    sc = parse_scenario({"duration": 1.0, "gait": {"order": ["leg2", "leg1"]}})
    assert sc.gait.order == ("leg2", "leg1")


def test_the_gait_order_names_legs_of_the_robot(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('duration = 1.0\n[gait]\norder = ["leg1", "leg9"]\n')
    with pytest.raises(ScenarioError, match="'leg9' is not a leg; legs: leg1") as info:
        load_scenario(path)
    assert (info.value.source, info.value.field) == (str(path), "gait.order[1]")


@pytest.mark.parametrize("gait", ["", '[gait]\norder = ["x"]\n'], ids=["default", "given"])
def test_an_unknown_robot_names_the_scenario_file_and_field(tmp_path, gait):
    """The robot is loaded with the scenario, whether or not it gives the gait order."""
    path = tmp_path / "s.toml"
    path.write_text('duration = 1.0\nrobot = "no_such_robot"\n' + gait)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    err = info.value
    assert (err.source, err.field, err.value) == (str(path), "robot", "no_such_robot")
    assert str(err) == (f"{path}: robot: unknown robot 'no_such_robot'; shipped robots: "
                        + ", ".join(shipped_robots()))


def test_a_robot_path_resolves_against_the_scenario_file(tmp_path):
    robots = tmp_path / "robots"
    robots.mkdir()
    (robots / "mine.toml").write_text(robot_path("silo4").read_text(encoding="utf-8"))
    sub = tmp_path / "scenarios"
    sub.mkdir()
    (sub / "s.toml").write_text('duration = 1.0\nrobot = "../robots/mine.toml"\n')
    sc = load_scenario(sub / "s.toml")
    assert sc.robot == str(sub / "../robots/mine.toml")
    assert sc.gait.order == load_description("silo4").gait_order


@pytest.mark.parametrize("name", ["short_bump", "paper_circle", "fault_stuck_joint"])
def test_shipped_scenarios_crawl_in_the_papers_order(name):
    """Left-front, right-back, right-front, left-back (paper Section 5), from silo4.toml."""
    sc = load_scenario(name)
    assert sc.robot == "silo4"
    assert sc.gait.order == ("leg1", "leg4", "leg2", "leg3")


def test_wheel_slip_must_be_a_fraction_below_one() -> None:
    """The loader rejects what the plant would reject later (a wheel that never rolls)."""
    base = {"name": "x", "duration": 1.0, "dt": 0.01}
    with pytest.raises(ScenarioError) as ei:
        parse_scenario({**base, "faults": {"wheel_slip": 1.0}}, "x.toml")
    assert ei.value.field == "faults.wheel_slip" and ei.value.value == 1.0
    sc = parse_scenario({**base, "faults": {"wheel_slip": 0.5}}, "x.toml")
    assert sc.faults.wheel_slip == 0.5


def test_a_footed_robot_starts_walking_and_cannot_roll(tmp_path):
    sc = parse_scenario({"duration": 1.0, "robot": "hexapod"})
    assert sc.switching.initial_mode == "walking" and not sc.switching.enabled
    path = tmp_path / "s.toml"
    path.write_text('duration = 1.0\nrobot = "hexapod"\ninitial_mode = "rolling"\n')
    with pytest.raises(ScenarioError, match=r"legs without wheels \(l1, l2, l3, r1, r2, r3\)"
                       r": it cannot roll") as info:
        load_scenario(path)
    assert (info.value.source, info.value.field) == (str(path), "initial_mode")
    path.write_text('duration = 1.0\nrobot = "hexapod"\n[switching]\nenabled = true\n')
    with pytest.raises(ScenarioError, match="cannot switch to rolling") as info:
        load_scenario(path)
    assert info.value.field == "switching.enabled"
    # a wheeled robot still starts rolling and switches by default
    sc = parse_scenario({"duration": 1.0, "robot": "silo4"})
    assert sc.switching.initial_mode == "rolling" and sc.switching.enabled


def test_com_shift_and_body_height_from_the_robot_file_or_the_geometry(tmp_path):
    # silo4: the geometry's default (its feet form a rectangle: 0.3, the shipped value)
    assert parse_scenario({"duration": 1.0}).gait.com_shift == pytest.approx(0.3, abs=1e-12)
    assert parse_scenario({"duration": 1.0}).body_height is None   # the nominal one, later
    assert parse_scenario({"duration": 1.0, "robot": "hexapod"}).gait.com_shift == 0.0
    text = robot_path("silo4").read_text(encoding="utf-8").replace(
        'gait_order = ', 'com_shift = 0.45\nbody_height = 0.3\ngait_order = ', 1)
    (tmp_path / "mine.toml").write_text(text)
    sc = parse_scenario({"duration": 1.0, "robot": str(tmp_path / "mine.toml")})
    assert (sc.gait.com_shift, sc.body_height) == (0.45, 0.3)
    sc = parse_scenario({"duration": 1.0, "robot": str(tmp_path / "mine.toml"),
                         "gait": {"com_shift": 0.2}, "reference": {"body_height": 0.25}})
    assert (sc.gait.com_shift, sc.body_height) == (0.2, 0.25)   # the scenario wins
    (tmp_path / "bad.toml").write_text(text.replace("com_shift = 0.45", "com_shift = 1.5"))
    with pytest.raises(ScenarioError, match=r"com_shift: .*<= 1"):
        parse_scenario({"duration": 1.0, "robot": str(tmp_path / "bad.toml")})
