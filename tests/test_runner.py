"""The closed loop end to end (short runs; the paper's circle is a benchmark)."""

from __future__ import annotations

import csv
import dataclasses
import json
import math

import numpy as np
import pinocchio as pin
import pytest

from hybrid_qp.control import load_formulation
from hybrid_qp.experiment import run_experiment
from hybrid_qp.rundir import load_run
from hybrid_qp.sim.plant import PlantOptions
from hybrid_qp.sim.runner import Simulation, body_jump
from hybrid_qp.sim.scenario import load_scenario, parse_scenario


@pytest.fixture(scope="module")
def short_runs(tmp_path_factory):
    """short_bump (30 s: rolling, one bump, walking, rolling again) with both formulations."""
    out = tmp_path_factory.mktemp("runs")
    return {f: run_experiment("short_bump", f, out / f, progress=False)
            for f in ("paper_pinv", "qp_qpsolvers_daqp")}


@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_short_bump_metrics_within_bounds(short_runs, formulation):
    res = short_runs[formulation]
    m = res.metrics
    # honest status, and on short_bump every validity check holds: no leg end in the
    # ground, no carrying contact hovering, no one-step jump, no position violation; the QP
    # bounds the joint rates, the paper's law does not (at kappa = 8 its knee asks up to
    # ~1.03x its limit in a few steps of the body shift, which the actuator saturates)
    info = json.loads((res.out_dir / "run.json").read_text())
    if formulation.startswith("qp"):
        assert res.status == info["status"] == m["status"] == "completed"
        assert info["violations"] == [] and m["violations"] == []
        assert m["rate_violation_steps"] == 0
    else:
        assert res.status == info["status"] == m["status"] in ("completed",
                                                                "completed:violations")
        assert set(info["violations"]) == set(m["violations"]) <= {"rate_violations"}
        assert m["rate_violation_steps"] <= 30 and m["rate_worst_ratio"] <= 1.2
    assert info["not_checked"] == []
    assert (res.out_dir / "metrics.json").exists()
    assert not res.out_dir.with_name(res.out_dir.name + ".partial").exists()
    assert m["max_penetration_m"] <= 0.002 and m["max_hover_m"] <= 0.002
    assert m["max_body_jump_m"] <= 0.005 and m["max_body_jump_rad"] <= math.radians(0.5)
    assert m["limit_violation_steps"] == 0
    # the walk sets its own pace (swings as long as the foot speed needs): it covers the path
    # more slowly than the rolling reference would
    assert 0.4 * 30.0 / 400.0 <= m["circle_fraction"] <= 1.05 * 30.0 / 400.0
    assert m["mode_switches"] >= 2 and m["time_walking_s"] >= 3.5  # walked over the bump
    assert m["time_rolling_s"] >= 5.0
    # a cycle is four slots of a shift (0.4375 s) and a swing that lasts at least the
    # slot's swing time (0.4375 s), longer when the step needs it at 0.3 m/s
    assert 3.5 - 0.01 <= m["min_cycle_s"] <= m["mean_cycle_s"] <= 12.0
    assert m["path_error_max_m"] < 0.10
    assert m["path_error_rms_m"] < 0.05
    assert m["max_roll_deg"] < 6.0 and m["max_pitch_deg"] < 4.0
    assert m["min_margin"] > 0.0 and not m["tipped_over"]
    assert m["max_contact_residual_m"] < 5e-3
    assert m["solver_failures"] == 0 and m["fallback_steps"] == 0
    assert m["fallback_fraction"] == 0.0 and m["path_fraction"] > 0.4
    assert 0.0 < m["max_body_jump_m"] and 0.0 < m["max_body_jump_rad"]
    assert m["highest_terrain_m"]["left"] > 0.05  # the bump lies under the left track
    if formulation.startswith("qp"):
        assert m["limit_violation_steps"] == 0


@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_carrying_contacts_on_terrain_after_every_step(short_runs, formulation):
    with open(short_runs[formulation].out_dir / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    herr = np.array([float(r["height_error"]) for r in rows])
    assert np.max(herr) <= PlantOptions().carry_tol  # carrying: on the ground within 1 mm
    assert all(r["plant_converged"] == "1" for r in rows)  # converged and continuous


def test_gait_order_in_the_run(short_runs):
    run_data = load_run(short_runs["paper_pinv"].out_dir)
    legs = json.loads((short_runs["paper_pinv"].out_dir / "run.json").read_text())["legs"]
    seq = []
    for ph in run_data.phase:
        if 0 <= ph < len(legs) and (not seq or seq[-1] != legs[int(ph)]):
            seq.append(legs[int(ph)])
    assert len(seq) >= 4
    order = ["leg1", "leg4", "leg2", "leg3"]
    k = order.index(seq[0])
    assert seq == [order[(k + i) % 4] for i in range(len(seq))]


def _flat_scenario(duration=6.0):
    sc = load_scenario("short_bump")
    data = {"name": "flat", "robot": "silo4", "duration": duration, "dt": 0.01,
            "path": {"kind": "circle", "radius": 2.5, "period": 400.0},
            "terrain": {"kind": "flat"}}
    del sc
    return parse_scenario(data, "flat.toml")


@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_flat_ground_rolling_is_level_and_follows_the_circle(tmp_path, formulation):
    res = run_experiment(_flat_scenario(), formulation, tmp_path / "flat", progress=False)
    m = res.metrics
    assert res.status == "completed"
    assert m["time_walking_s"] == 0.0 and m["mode_switches"] == 0
    # level: < 3.5e-5 rad (the pinv law's one-step-old unknown estimate (19)-(20) tilts the
    # body by 1.0e-3 deg at kappa = 8, 0.46e-3 deg at kappa = 2)
    assert m["max_roll_deg"] < 2e-3 and m["max_pitch_deg"] < 2e-3
    assert m["path_error_max_m"] < 0.02
    assert m["circle_fraction"] == pytest.approx(6.0 / 400.0, rel=0.05)


def test_interrupted_run_keeps_a_readable_partial_time_series(tmp_path):
    sim = Simulation(_flat_scenario(3.0), load_formulation("paper_pinv"))
    inner = sim.controller.step
    calls = {"n": 0}

    def step(problem):
        calls["n"] += 1
        if calls["n"] > 120:
            raise KeyboardInterrupt
        return inner(problem)

    sim.controller.step = step  # type: ignore[method-assign]
    out = tmp_path / "run"
    with pytest.raises(KeyboardInterrupt):
        sim.run(out, progress=False)
    partial = out.with_name("run.partial")
    assert not out.exists() and partial.exists()
    info = json.loads((partial / "run.json").read_text())
    assert info["status"] == "interrupted"
    data = load_run(partial)
    assert len(data.t) >= 100 and math.isfinite(float(data.t[-1]))
    # every step finished before the interrupt is in the file (the rows are written in
    # chunks; the exit writes the pending ones)
    assert len(data.t) == info["steps"] == 120 and not data.truncated


def test_body_jump_is_the_motion_beyond_the_commanded_twist() -> None:
    T0 = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([1.0, 2.0, 0.3]))
    twist = np.array([0.1, 0.0, 0.02, 0.0, 0.0, 0.5])
    T_cmd = T0 * pin.exp6(pin.Motion(twist * 0.01))
    assert body_jump(T0, T_cmd, twist, 0.01) == pytest.approx((0.0, 0.0), abs=1e-15)
    T_pop = pin.SE3(T_cmd.rotation @ pin.rpy.rpyToMatrix(0.0, 0.01, 0.0),
                    T_cmd.translation + [0.0, 0.003, -0.004])
    assert body_jump(T0, T_pop, twist, 0.01) == pytest.approx((0.005, 0.01), rel=1e-9)


def test_forced_discontinuity_ends_the_run_failed_with_its_rows(tmp_path):
    sim = Simulation(_flat_scenario(2.0), load_formulation("paper_pinv"))
    inner = sim.plant.step
    calls = {"n": 0}

    def step(state, qj_dot, dt, **kw):
        ps = inner(state, qj_dot, dt, **kw)
        calls["n"] += 1
        if calls["n"] == 40:  # the body pops 3 cm up in one step
            T = pin.SE3(ps.state.T_world_B.rotation,
                        ps.state.T_world_B.translation + [0.0, 0.0, 0.03])
            ps = dataclasses.replace(ps, state=dataclasses.replace(ps.state, T_world_B=T))
        return ps

    sim.plant.step = step  # type: ignore[method-assign]
    out = tmp_path / "run"
    summary = sim.run(out, progress=False)
    assert summary.status == "failed:discontinuity" and out.is_dir()
    info = json.loads((out / "run.json").read_text())
    assert info["status"] == "failed:discontinuity"
    assert info["discontinuity"]["row"] == 39
    assert info["discontinuity"]["jump_m"] == pytest.approx(0.03, abs=1e-3)
    data = load_run(out)
    assert data.n_steps == 40  # the rows up to and with the discontinuity are kept
    jump = data.extra["jump_m"]
    assert np.max(jump[:39]) < 1e-3 and jump[39] == pytest.approx(0.03, abs=1e-3)


def test_discontinuity_threshold_from_the_scenario_keeps_the_failed_status(tmp_path):
    data = {"name": "flat", "robot": "silo4", "duration": 1.0, "dt": 0.01,
            "path": {"kind": "circle", "radius": 2.5, "period": 400.0},
            "terrain": {"kind": "flat"}, "validity": {"discontinuity_m": 1e-9}}
    res = run_experiment(parse_scenario(data, "flat.toml"), "paper_pinv", tmp_path / "r",
                         progress=False)
    assert res.status == "failed:discontinuity" and res.steps == 1
    info = json.loads((res.out_dir / "run.json").read_text())
    assert info["status"] == "failed:discontinuity" and "violations" not in info
    assert res.metrics["n_steps"] == 1 and res.metrics["status"] == "failed:discontinuity"
