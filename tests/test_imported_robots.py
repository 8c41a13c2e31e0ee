"""The robots imported from example-robot-data (Centauro, ANYmal B, Solo12): their shipped
descriptions and partitions analyse as stated in the partitions files, and short runs of
their scenarios complete with every validity check passing.

These need only the shipped TOML files, not example-robot-data (tests/test_urdf_import.py
checks that the importer regenerates the files from the package's URDFs).
"""

from __future__ import annotations

import json

import pytest

from hybrid_qp.experiment import run_experiment
from hybrid_qp.partition import analyze, load_partitions, partitions_path
from hybrid_qp.robot import KinematicsModel, load_description


def _analysis(robot: str, suffix: str = "") -> dict[str, dict]:
    model = KinematicsModel(load_description(robot))
    path = partitions_path(robot)
    if suffix:
        path = path.with_name(f"{robot}.{suffix}.partitions.toml")
    return {r["phase"]: r for r in analyze(model, load_partitions(path, model))}


def test_centauro_analysis():
    rows = _analysis("centauro")
    roll = rows["rolling"]
    # body x, y, yaw, roll, pitch, z and both arm ends (2 x 6) desired; 12 no-slip rows known
    # (vy, vz, wz per wheel); 20 leg + 12 arm joints actuated
    assert (roll["n_a"], roll["n_u"], roll["n_d"], roll["n_k"]) == (32, 12, 18, 12)
    assert (roll["rows"], roll["rank_A"], roll["rank_AB"], roll["nullity"]) == (36, 36, 36, 8)
    for phase in ("leg1", "leg2", "leg3", "leg4", "none"):
        r = rows[phase]
        assert r["n_a"] == 32, phase  # the arm joints actuated walking too
        assert r["rank_A"] == r["rank_AB"] == r["rows"] == 36, phase  # consistent at q0
        assert r["nullity"] == (1 if phase == "none" else 3)
    # issue 14's set (x, y, yaw desired): its arms are held (joints known at rate 0, end
    # twists unknown: 12 more known and unknown quantities than the legs' 8 and 19)
    issue = _analysis("centauro", "issue")["rolling"]
    assert (issue["n_d"], issue["n_k"], issue["n_u"]) == (3, 20, 31)
    assert (issue["rows"], issue["rank_A"], issue["nullity"]) == (36, 36, 15)


@pytest.mark.parametrize("robot", ["anymal", "solo12"])
def test_point_foot_analysis(robot):
    rows = _analysis(robot)
    assert "rolling" not in rows  # no wheels: walking only
    assert len(rows) == 5
    for r in rows.values():
        assert (r["n_a"], r["rows"], r["rank_A"], r["rank_AB"], r["nullity"]) == (
            12, 24, 24, 24, 1)


@pytest.mark.parametrize("scenario,formulation,duration,walking", [
    ("centauro_roll", "qp_qpsolvers_daqp_no_posture", 2.5, False),
    ("anymal_walk", "qp_qpsolvers_daqp", 4.0, True),
    ("solo12_walk", "qp_qpsolvers_daqp", 4.0, True),
])
def test_short_run_completes(tmp_path, scenario, formulation, duration, walking):
    res = run_experiment(scenario, formulation, tmp_path / scenario, duration=duration,
                         progress=False)
    info = json.loads((res.out_dir / "run.json").read_text())
    m = res.metrics
    assert res.status == info["status"] == "completed", (info["status"],
                                                         info.get("violation_details"))
    assert info["violations"] == [] and info["not_checked"] == []
    assert m["solver_failures"] == 0 and m["fallback_steps"] == 0
    assert m["path_error_max_m"] <= 0.03
    assert m["max_roll_deg"] <= 1.0 and m["max_pitch_deg"] <= 1.0
    if walking:
        assert m["time_walking_s"] == pytest.approx(duration)
        with open(res.out_dir / "timeseries.csv") as fh:
            header = fh.readline().strip().split(",")
            col = header.index("phase")
            phases = {line.split(",")[col] for line in fh}
        assert len(phases) >= 2  # a foot swung: a phase other than all-feet-down
    else:
        assert m["time_walking_s"] == 0.0


def test_centauro_arms_hold_while_rolling(tmp_path):
    """Both arms in the loop (centauro.partitions.toml): each arm end holds its start pose in
    the world to <= 1 cm (the validity default) while the base rolls 0.12 m under it; the arm
    joints move (they are not held at q0) and stay inside their limits."""
    res = run_experiment("centauro_roll", "qp_qpsolvers_daqp_no_posture",
                         tmp_path / "centauro_roll", progress=False)
    info = json.loads((res.out_dir / "run.json").read_text())
    m = res.metrics
    assert res.status == "completed", info.get("violation_details")
    assert "arm_end_error" not in info["not_checked"]
    assert set(m["arm_end_error_per_arm"]) == {"arm1", "arm2"}
    assert m["arm_end_error_max_m"] <= 0.01
    assert m["arm_end_rot_error_max_rad"] <= 0.01
    assert m["q_limit_violation_steps"] == 0
    with open(res.out_dir / "timeseries.csv") as fh:
        header = fh.readline().strip().split(",")
        rows = [line.strip().split(",") for line in fh]
    bx = header.index("base_x")
    assert float(rows[-1][bx]) - float(rows[0][bx]) > 0.1  # the base moved under the hands
    for arm in ("arm1", "arm2"):
        i = header.index(f"q:{arm}/j_{arm}_4")  # the elbow folds as the body advances
        assert abs(float(rows[-1][i]) - float(rows[0][i])) > 0.01, arm
        ex = header.index(f"arm_x:{arm}")
        assert abs(float(rows[-1][ex]) - float(rows[0][ex])) <= 0.01, arm


def test_centauro_rolls_then_walks_with_its_arms_held(tmp_path):
    """The first 4 s of centauro_bump: rolling onto the bump, the switch to walking (the first
    all-feet-down shift, with stance_point = contact and the CoM as the gait's target) while
    both arm ends hold their start poses in the world to <= 1 cm."""
    res = run_experiment("centauro_bump", "qp_qpsolvers_daqp_no_posture",
                         tmp_path / "centauro_bump", duration=4.0, progress=False)
    info = json.loads((res.out_dir / "run.json").read_text())
    m = res.metrics
    assert res.status == "completed", info.get("violation_details")
    assert [s[1] for s in info["mode_switches"]] == ["walking"]
    assert 0.5 < info["mode_switches"][0][0] < 3.0  # it rolled first
    assert m["time_walking_s"] > 1.0
    assert m["arm_end_error_max_m"] <= 0.01
    assert m["solver_failures"] == 0 and m["fallback_steps"] == 0
