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
    # body x, y, yaw, roll, pitch, z desired; 12 no-slip rows known (vy, vz, wz per wheel)
    assert (roll["n_a"], roll["n_u"], roll["n_d"], roll["n_k"]) == (20, 12, 6, 12)
    assert (roll["rows"], roll["rank_A"], roll["rank_AB"], roll["nullity"]) == (24, 24, 24, 8)
    for phase in ("leg1", "leg2", "leg3", "leg4", "none"):
        r = rows[phase]
        assert r["rank_A"] == r["rank_AB"] == 24, phase  # consistent at the homing pose
        assert r["nullity"] == (1 if phase == "none" else 3)
    issue = _analysis("centauro", "issue")["rolling"]  # issue 14's set: x, y, yaw desired
    assert (issue["n_d"], issue["n_k"], issue["rank_A"], issue["nullity"]) == (3, 8, 24, 15)


@pytest.mark.parametrize("robot", ["anymal", "solo12"])
def test_point_foot_analysis(robot):
    rows = _analysis(robot)
    assert "rolling" not in rows  # no wheels: walking only
    assert len(rows) == 5
    for r in rows.values():
        assert (r["n_a"], r["rows"], r["rank_A"], r["rank_AB"], r["nullity"]) == (
            12, 24, 24, 24, 1)


@pytest.mark.parametrize("scenario,formulation,duration,walking", [
    ("centauro_roll", "qp_qpsolvers_daqp_no_posture", 2.0, False),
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
