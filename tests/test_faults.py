"""Faults injected from scenario files: nothing crashes, every failure is counted."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from hybrid_qp.control import load_formulation
from hybrid_qp.experiment import run_experiment
from hybrid_qp.rundir import load_run
from hybrid_qp.sim.runner import Simulation
from hybrid_qp.sim.scenario import FaultConfig, load_scenario


def _with_faults(name: str, duration: float, **faults) -> object:
    sc = load_scenario(name)
    return dataclasses.replace(sc, duration=duration,
                               faults=dataclasses.replace(FaultConfig(), **faults))


@pytest.mark.parametrize("kind", ["fail", "nan", "max_iter"])
def test_qp_solver_faults_fall_back_and_are_counted(tmp_path, kind):
    sc = _with_faults("short_bump", 2.0, solver_rate=0.25, solver_kind=kind, seed=1)
    res = run_experiment(sc, "qp_qpsolvers_daqp", tmp_path / kind, progress=False)
    m = res.metrics
    assert res.status == "completed"
    assert 20 <= m["solver_failures"] <= 90  # ~25 % of 200 steps
    assert m["fallback_steps"] == m["solver_failures"]
    data = load_run(res.out_dir)
    fails = [s for s in data.status if not str(s).startswith("solved")]
    assert len(fails) == m["solver_failures"]
    assert all(f"injected:{kind}" in str(s) for s in fails)
    assert np.all(np.isfinite(data.q)) and np.all(np.isfinite(data.base))


def test_pinv_solver_faults_stop_safely_and_continue(tmp_path):
    sc = _with_faults("short_bump", 2.0, solver_rate=0.2, solver_kind="nan", seed=2)
    res = run_experiment(sc, "paper_pinv", tmp_path / "pinv", progress=False)
    assert res.status == "completed"
    assert res.metrics["solver_failures"] > 10
    assert res.metrics["fallback_steps"] == res.metrics["solver_failures"]
    data = load_run(res.out_dir)
    assert set(data.fallback_name[data.fallback_name != ""]) == {"stop"}


def test_nan_command_stops_the_run_with_a_status_and_keeps_the_files(tmp_path):
    sim = Simulation(load_scenario("short_bump"), load_formulation("paper_pinv"))
    inner = sim.controller.step
    calls = {"n": 0}

    def step(problem):
        r = inner(problem)
        calls["n"] += 1
        if calls["n"] == 50:
            r.qj_dot[:] = np.nan
        return r

    sim.controller.step = step  # type: ignore[method-assign]
    res = sim.run(tmp_path / "nan", duration=2.0, progress=False)
    assert res.status == "stopped:nan_command"
    info = json.loads((res.out_dir / "run.json").read_text())
    assert info["status"] == "stopped:nan_command"
    data = load_run(res.out_dir)
    assert len(data.t) == 49 and np.all(np.isfinite(data.q))


@pytest.mark.parametrize("faults", [dict(imu_noise=np.radians(0.5), seed=3),
                                    dict(wheel_slip=0.15, wheel_slip_noise=0.05, seed=4),
                                    dict(stuck_joint="leg3/knee", stuck_start=0.5,
                                         stuck_end=2.0)],
                         ids=["imu", "slip", "stuck"])
def test_plant_faults_are_survived(tmp_path, faults):
    sc = _with_faults("short_bump", 3.0, **faults)
    res = run_experiment(sc, "qp_qpsolvers_daqp", tmp_path / "f", progress=False)
    assert res.status == "completed"
    assert res.metrics["path_error_max_m"] < 0.1
    assert res.metrics["min_margin"] > 0.0


def test_shipped_fault_scenarios_load_and_name_their_fault():
    from hybrid_qp.sim.scenario import SCENARIOS_DIR

    files = sorted((SCENARIOS_DIR / "faults").glob("*.toml"))
    assert len(files) >= 7
    for f in files:
        sc = load_scenario(f)
        # every one injects something: a fault, or a terrain map that differs from the truth
        assert sc.faults != FaultConfig() or sc.terrain.planned is not sc.terrain.true, f.name
