"""Faults injected from scenario files: each is applied, nothing crashes, every failure is
counted."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from control_problems import random_problem, silo4_partitions

from hybrid_qp.control import load_formulation, make_controller, status_ok
from hybrid_qp.exceptions import HybridQPError
from hybrid_qp.experiment import run_experiment
from hybrid_qp.metrics import write_metrics
from hybrid_qp.rundir import load_run
from hybrid_qp.sim.faults import SolverFault, inject_solver_faults
from hybrid_qp.sim.runner import Simulation
from hybrid_qp.sim.scenario import FaultConfig, load_scenario


def _with_faults(name: str, duration: float, **faults) -> object:
    sc = load_scenario(name)
    return dataclasses.replace(sc, duration=duration,
                               faults=dataclasses.replace(FaultConfig(), **faults))


# ---------------------------------------------------------------- the hook, one step
@pytest.mark.parametrize("kind", ["fail", "nan", "max_iter"])
@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_the_fault_hook_is_realised_at_the_solve_point(silo4_model, formulation, kind):
    ctrl = make_controller(silo4_model, load_formulation(formulation))
    pb = random_problem(silo4_model, silo4_partitions(silo4_model), np.random.default_rng(0),
                        "rolling", "rolling", spread=0.05, rate=0.01)
    assert ctrl.step(pb).status == "solved"
    ctrl.set_fault(lambda: kind)
    r = ctrl.step(pb)
    if formulation == "paper_pinv":  # NaN caught after the solve; fail / max_iter raised in it
        expected = "failed:nan_in_solution" if kind == "nan" else f"failed:injected:{kind}"
        assert (r.status, r.fallback) == (expected, "stop")
        assert not r.x_act.any() and not r.qj_dot.any()
    else:  # the backend's result replaced: the QP falls back on the (unfaulted) pinv law
        assert (r.status, r.fallback) == (f"failed:injected:{kind}", "pinv")
        assert r.extras["solver_status"] == f"injected:{kind}"
        assert np.all(np.isfinite(r.x_act)) and r.x_act.any()
    assert not r.ok
    ctrl.set_fault(None)
    assert ctrl.step(pb).status == "solved"


def test_inject_solver_faults_installs_a_hook_drawing_once_per_solve(silo4_model):
    ctrl = make_controller(silo4_model, load_formulation("qp_qpsolvers_daqp"))
    rng = np.random.default_rng(5)
    inject_solver_faults(ctrl, FaultConfig(), rng)
    assert ctrl.fault is None
    inject_solver_faults(ctrl, dataclasses.replace(FaultConfig(), solver_rate=0.3,
                                                   solver_kind="max_iter"), rng)
    hook = ctrl.fault
    assert isinstance(hook, SolverFault)
    draws = np.random.default_rng(5).random(1000) < 0.3
    got = [hook() for _ in range(1000)]
    assert got == ["max_iter" if d else None for d in draws]
    assert hook.injected == int(draws.sum())


# ---------------------------------------------------------------- in closed loop
def _failures(out_dir):
    data = load_run(out_dir)
    bad = np.array([not status_ok(str(s)) for s in data.status])
    return data, bad


@pytest.mark.parametrize("kind", ["fail", "nan", "max_iter"])
def test_qp_solver_faults_fall_back_and_are_counted(tmp_path, kind):
    sc = _with_faults("short_bump", 2.0, solver_rate=0.25, solver_kind=kind, seed=1)
    sim = Simulation(sc, load_formulation("qp_qpsolvers_daqp"))
    hook = sim.controller.fault
    assert isinstance(hook, SolverFault) and hook.kind == kind
    res = sim.run(tmp_path / kind, progress=False)
    metrics = write_metrics(res.out_dir)
    assert res.status == "completed"
    data, bad = _failures(res.out_dir)
    assert 20 <= hook.injected <= 90  # ~25 % of 200 steps
    assert int(bad.sum()) == hook.injected == metrics["solver_failures"]
    assert set(data.status[bad]) == {f"failed:injected:{kind}"}
    assert set(data.fallback_name[bad]) == {"pinv"} and set(data.fallback_name[~bad]) == {""}
    assert metrics["fallback_steps"] == hook.injected
    assert np.all(np.isfinite(data.q)) and np.all(np.isfinite(data.base))


def test_pinv_solver_faults_stop_safely_and_continue(tmp_path):
    sc = _with_faults("short_bump", 2.0, solver_rate=0.2, solver_kind="nan", seed=2)
    sim = Simulation(sc, load_formulation("paper_pinv"))
    hook = sim.controller.fault
    res = sim.run(tmp_path / "pinv", progress=False)
    metrics = write_metrics(res.out_dir)
    assert res.status == "completed"
    data, bad = _failures(res.out_dir)
    assert hook.injected > 10
    assert int(bad.sum()) == hook.injected == metrics["solver_failures"]
    assert set(data.status[bad]) == {"failed:nan_in_solution"}
    assert set(data.fallback_name[bad]) == {"stop"} and set(data.fallback_name[~bad]) == {""}
    assert metrics["fallback_steps"] == hook.injected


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


@pytest.fixture(scope="module")
def clean_run(tmp_path_factory):
    """short_bump for 3 s without any fault: what a fault must change."""
    res = run_experiment(_with_faults("short_bump", 3.0), "qp_qpsolvers_daqp",
              tmp_path_factory.mktemp("clean") / "run", progress=False)
    assert res.status == "completed"
    return load_run(res.out_dir)


@pytest.mark.parametrize("faults", [dict(imu_noise=np.radians(0.5), seed=3),
                                    dict(wheel_slip=0.15, wheel_slip_noise=0.05, seed=4),
                                    dict(stuck_joint="leg3/knee", stuck_start=0.5,
                                         stuck_end=2.0)],
                         ids=["imu", "slip", "stuck"])
def test_plant_faults_are_applied_and_survived(tmp_path, clean_run, faults):
    sc = _with_faults("short_bump", 3.0, **faults)
    res = run_experiment(sc, "qp_qpsolvers_daqp", tmp_path / "f", progress=False)
    assert res.status == "completed"
    assert res.metrics["path_error_max_m"] < 0.1
    assert res.metrics["min_margin"] > 0.0
    data = load_run(res.out_dir)
    assert len(data.t) == len(clean_run.t)
    assert np.max(np.abs(data.base - clean_run.base)) > 1e-4  # the fault changed the run
    if "stuck_joint" in faults:
        j = data.joint_names.index(faults["stuck_joint"])
        window = (data.t > faults["stuck_start"] + 0.02) & (data.t < faults["stuck_end"])
        assert np.ptp(data.q[window, j]) < 1e-9  # held while stuck
        assert np.ptp(clean_run.q[window, j]) > 1e-3  # where it moves without the fault


def test_shipped_fault_scenarios_load_and_name_their_fault():
    from hybrid_qp.sim.scenario import SCENARIOS_DIR

    files = sorted((SCENARIOS_DIR / "faults").glob("*.toml"))
    assert len(files) >= 7
    for f in files:
        sc = load_scenario(f)
        # every one injects something: a fault, or a terrain map that differs from the truth
        assert sc.faults != FaultConfig() or sc.terrain.planned is not sc.terrain.true, f.name


def test_an_unknown_fault_kind_is_refused():
    with pytest.raises(HybridQPError, match="unknown solver fault kind 'hang'"):
        SolverFault(0.5, "hang", np.random.default_rng(0))
