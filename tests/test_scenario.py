"""Scenario files (sim/scenario.py): defaults that come from the robot file."""

from __future__ import annotations

import pytest

from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.robot.description import load_description, robot_path, shipped_robots
from hybrid_qp.sim.scenario import load_scenario, parse_scenario


@pytest.mark.parametrize("robot", ["silo4", "rover"])
def test_gait_order_defaults_to_the_robot_files(robot):
    sc = parse_scenario({"duration": 1.0, "robot": robot})
    assert sc.gait.order == load_description(robot).gait_order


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
