"""The shipped rover: partitions, and a run over its bumps (the suspension conforms)."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from hybrid_qp.experiment import run_experiment
from hybrid_qp.partition import analyze, load_partitions, partitions_path


def test_rover_partition_is_consistent_for_any_known_rates(rover_model):
    """Rank(A) = rows: every known/desired rate vector has an exact solution (no
    inconsistent rows for the QP's equalities), and the two-dimensional null space is the
    suspension's own (passive swings and wheel pitch), with no actuated component. Rows:
    6 per wheel leg and 6 of the arm's eq. (9) (its joints held, its end twist unknown)."""
    parts = load_partitions(partitions_path("rover"), rover_model)
    [row] = analyze(rover_model, parts)
    assert (row["n_a"], row["rows"], row["rank_A"], row["rank_AB"]) == (4, 42, 42, 42)
    assert row["nullity"] == 2 and row["kind"] == "under-determined"


@pytest.fixture(scope="module")
def rover_runs(tmp_path_factory):
    """The first 12 s of rover_bumps (the left wheels over the first bump) with both laws."""
    out = tmp_path_factory.mktemp("rover")
    return {f: run_experiment("rover_bumps", f, out / f, duration=12.0, progress=False)
            for f in ("paper_pinv", "qp_qpsolvers_daqp")}


@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_rover_rolls_over_a_bump_on_its_suspension(rover_runs, formulation):
    res = rover_runs[formulation]
    assert res.status == "completed", res.metrics
    m = res.metrics
    assert m["solver_failures"] == 0 and m["fallback_steps"] == 0
    with open(res.out_dir / "timeseries.csv") as fh:
        rows = list(csv.DictReader(fh))
    col = lambda k: np.array([float(r[k]) for r in rows])  # noqa: E731
    # the left wheels meet a 5 cm bump: their swings conform (the wheel stays on the ground
    # instead of the body lifting it), the right side stays near its nominal angle
    swing_left = max(np.max(np.abs(col(f"q:{lg}/swing"))) for lg in ("lf", "lm", "lr"))
    assert swing_left > 0.1
    assert np.max(col("terrain_z:lf")) > 0.04  # the front-left wheel did cross the bump
    for lg in ("lf", "lm", "lr", "rf", "rm", "rr"):
        assert np.max(np.abs(col(f"clearance:{lg}"))) <= 1e-3, lg
    # steering through the steering joints onto the circle's tangents (Ackermann-like:
    # the front wheels turn left, the rear ones right, on a left turn)
    assert np.median(col("q:lf/steer")) > 0.05 and np.median(col("q:lr/steer")) < -0.05
    assert m["path_error_max_m"] < 0.03
