"""Shipped data through :mod:`hybrid_qp.shipped`: the same names as the checkout's folders.

These tests run against a checkout (a source tree on ``sys.path`` or an editable install):
every directory of :mod:`hybrid_qp.shipped` is the checkout's own folder, reached through the
``hybrid_qp/_shipped`` links, and every shipped name resolves to the checkout's file. The
wheel's side is ``tests/test_install.py`` and the non-editable install in ``.ci/run``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hybrid_qp import shipped
from hybrid_qp.bench.config import bench_path, load_bench
from hybrid_qp.control.formulation import formulation_path
from hybrid_qp.exceptions import DescriptionError, FormulationError, ScenarioError
from hybrid_qp.robot.description import robot_path, shipped_robots
from hybrid_qp.sim.scenario import scenario_path

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = REPO / "benchmarks" / "scenarios"
SCENARIO_DIRS = (SCENARIOS, SCENARIOS / "faults", SCENARIOS / "mujoco")


def _stems(*dirs: Path, pattern: str = "*.toml") -> list[str]:
    return sorted({p.stem for d in dirs for p in d.glob(pattern)})


def test_the_links_are_relative_and_reach_the_top_level_folders():
    for link, target in (("formulations", REPO / "formulations"),
                         ("benchmarks", REPO / "benchmarks")):
        path = REPO / "hybrid_qp" / "_shipped" / link
        assert path.is_symlink()
        assert not Path(os.readlink(path)).is_absolute()
        assert path.resolve() == target


def test_directories_are_the_checkout_folders():
    assert shipped.PACKAGE_DIR == REPO / "hybrid_qp"
    assert shipped.FORMULATIONS_DIR == REPO / "formulations"
    assert shipped.BENCHMARKS_DIR == REPO / "benchmarks"
    assert shipped.SCENARIO_DIRS == SCENARIO_DIRS
    assert shipped.ROBOTS_DIR == REPO / "hybrid_qp" / "robot" / "robots"


@pytest.mark.parametrize("name", _stems(*SCENARIO_DIRS))
def test_every_scenario_resolves_to_the_checkout_file(name):
    first = next(d for d in SCENARIO_DIRS if (d / f"{name}.toml").exists())
    assert scenario_path(name) == first / f"{name}.toml"


@pytest.mark.parametrize("name", _stems(REPO / "formulations"))
def test_every_formulation_resolves_to_the_checkout_file(name):
    assert formulation_path(name) == REPO / "formulations" / f"{name}.toml"


@pytest.mark.parametrize("name", _stems(REPO / "benchmarks", pattern="bench_*.toml"))
def test_every_bench_resolves_to_the_checkout_file(name):
    assert bench_path(name) == REPO / "benchmarks" / f"{name}.toml"


def test_robots_are_the_checkout_descriptions():
    robots = REPO / "hybrid_qp" / "robot" / "robots"
    names = [n for n in _stems(robots) if "." not in n]
    assert shipped_robots() == names
    assert all(robot_path(n) == robots / f"{n}.toml" for n in names)


@pytest.mark.parametrize("resolve, error, names", [
    (scenario_path, ScenarioError, _stems(*SCENARIO_DIRS)),
    (formulation_path, FormulationError, _stems(REPO / "formulations")),
    (bench_path, ScenarioError, _stems(REPO / "benchmarks", pattern="bench_*.toml")),
    (robot_path, DescriptionError, ["anymal", "centauro", "hexapod", "mobile_manipulator",
                                    "rover", "silo4", "solo12"]),
], ids=["scenario", "formulation", "bench", "robot"])
def test_an_unknown_name_lists_every_shipped_name(resolve, error, names):
    with pytest.raises(error) as info:
        resolve("no_such_name")
    listed = str(info.value).rsplit(": ", 1)[1].split(", ")
    assert listed == names


def test_a_bench_named_by_its_name_writes_under_the_working_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = load_bench("bench_faults")
    assert config.out == tmp_path / "results" / "faults"
    assert config.results_md is None
    # its inputs still resolve against its own directory: scenarios_glob finds the faults
    assert sorted(Path(f).stem for _, f, _ in config.scenarios) == \
        _stems(SCENARIOS / "faults")
    assert list(tmp_path.iterdir()) == []


def test_a_bench_given_by_its_path_writes_beside_the_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    config = load_bench(REPO / "benchmarks" / "bench_short.toml")
    assert config.out == REPO / "benchmarks" / "results" / "short"
    assert config.results_md == REPO / "benchmarks" / "RESULTS.md"
