"""SILO4 on the paths that are not circles (hybrid_qp.sim.path), end to end: short runs
that must end ``completed`` with every validity check holding, and the path metrics."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hybrid_qp.control import load_formulation
from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.experiment import run_experiment
from hybrid_qp.rundir import load_run
from hybrid_qp.sim.runner import Simulation, path_extent
from hybrid_qp.sim.scenario import parse_scenario

LINE = {"kind": "line", "start": [0.5, -1.0], "heading": 0.3, "speed": 0.05}
# lobes of 1 m, 1.2 m apart: 0.66 m of straight from the centre, then the first lobe (the
# side tracks, +-0.445 m, stay clear of the lobe's centre)
EIGHT = {"kind": "figure_eight", "radius": 1.0, "separation": 1.2, "speed": 0.15}
# 0.72 m straight, then a fillet of 1 m into the second segment (a 51 deg left turn)
POLY = {"kind": "polyline", "waypoints": [[0.0, 0.0], [1.2, 0.0], [2.0, 1.0]],
        "fillet_radius": 1.0, "speed": 0.15}


def _scenario(path, duration, name):
    return parse_scenario({"name": name, "robot": "silo4", "duration": duration, "dt": 0.01,
                           "path": path, "terrain": {"kind": "flat"}}, f"{name}.toml")


@pytest.mark.parametrize(("path", "duration", "formulation"), [
    (LINE, 3.0, "paper_pinv"), (LINE, 3.0, "qp_qpsolvers_daqp"),
    (EIGHT, 7.0, "paper_pinv"), (EIGHT, 7.0, "qp_qpsolvers_daqp"),
    (POLY, 7.0, "qp_qpsolvers_daqp")],
    ids=["line-pinv", "line-qp", "eight-pinv", "eight-qp", "polyline-qp"])
def test_silo4_rolls_a_line_and_a_figure_eight(tmp_path, path, duration, formulation):
    sc = _scenario(path, duration, path["kind"])
    res = run_experiment(sc, formulation, tmp_path / "run", progress=False)
    m = res.metrics
    info = json.loads((res.out_dir / "run.json").read_text())
    assert res.status == info["status"] == m["status"] == "completed"
    assert info["violations"] == [] and info["not_checked"] == []
    assert info["path"]["kind"] == path["kind"]
    assert info["path"]["track_width"] == pytest.approx(0.89, abs=1e-3)
    assert m["time_walking_s"] == 0.0 and m["fallback_steps"] == 0
    assert m["rate_violation_steps"] == 0 and m["limit_violation_steps"] == 0
    # the wheels on their side tracks, the base keeps the path's pace
    assert m["path_error_max_m"] < (0.002 if path is LINE else 0.02)
    assert m["path_fraction"] == pytest.approx(1.0, abs=0.01)
    run = load_run(res.out_dir)
    # the heading follows the path's tangent
    yaw_ref = np.asarray(sc.path.heading(run.t))
    yaw = np.arctan2(np.sin(run.rpy[:, 2] - yaw_ref), np.cos(run.rpy[:, 2] - yaw_ref))
    assert np.max(np.abs(yaw)) < math.radians(1.0)
    if path is not LINE:   # into the first lobe / the fillet: turning left at its yaw rate
        assert sc.path.heading_rate(run.t[-1]) == pytest.approx(0.15)
        assert run.rpy[-1, 2] - run.rpy[0, 2] > (0.3 if path is EIGHT else 0.2)


def test_the_side_tracks_must_exist_on_the_path():
    """SILO4's wheels run 0.445 m to either side: a figure-eight of lobes of 0.4 m has no
    inner side track (the parallel curve folds over): refused before the run, naming path."""
    sc = _scenario({"kind": "figure_eight", "radius": 0.4, "separation": 1.0}, 1.0, "tight")
    with pytest.raises(ScenarioError, match=r"needs a radius of curvature above 0\.44") as e:
        Simulation(sc, load_formulation("paper_pinv"))
    assert (e.value.source, e.value.field) == ("tight.toml", "path")


def test_path_extent_covers_the_run():
    sc = _scenario(LINE, 3.0, "line")
    x0, x1, y0, y1 = path_extent(sc.path, 1.0, 3.0)
    end = sc.path.point(3.0)
    assert (x0, y0) == pytest.approx((0.5 - 1.0, -1.0 - 1.0))
    assert (x1, y1) == pytest.approx((end[0] + 1.0, end[1] + 1.0))
    circle = _scenario({"kind": "circle", "radius": 2.0}, 1.0, "c").path
    assert path_extent(circle, 1.5) == (-3.5, 3.5, -3.5, 3.5)
