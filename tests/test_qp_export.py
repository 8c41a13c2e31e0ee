"""QP export: every control step's QP reloads with qpsolvers and re-solves to the recorded x.

Reference: the recorded problems are re-solved with quadprog through qpsolvers directly
(not through hybrid_qp's adapters), an active-set method independent of the run's daqp.

Tolerance ``TOL = 1e-12`` on ``max |x_rec - x_ref|``: the problem (formulations/
qp_qpsolvers_daqp.toml) is ``1/2 |X - X0|^2 + rho 1'(s+ + s-) + 1/2 (rho / s_ref) |s|^2``
with ``rho = 1e3``, ``s_ref = 1`` (hybrid_qp/control/qp.py, "Scaling"): an exact L1 penalty
whose optimum has the slacks on their bounds ``s = 0``, and a strictly convex problem whose
solution two exact active-set methods find to round-off. Measured: 3.3e-15 (under the former
``eps = 1e-4``, whose slack minimum at -1e7 daqp rounds, it was 3e-8 and this tolerance 1e-6).
The tolerance is far below what a wrong record would show: consecutive steps' solutions
differ by at least 6.7e-4 (median 2e-3), which the test asserts too (an off-by-one step would
fail).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np
import pytest
import qpsolvers

from hybrid_qp.control.solvers import QPDuals, QPProblem
from hybrid_qp.exceptions import FormulationError, OutputError
from hybrid_qp.qp_export import INDEX_JSON, cli_export, export_qps
from hybrid_qp.sim.runner import run

DT = 0.01
DURATION = 1.0
TOL = 1e-12


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    out = tmp_path_factory.mktemp("qps")
    files = export_qps("short_bump", "qp_qpsolvers_daqp", out, duration=DURATION)
    return out, files


def test_one_problem_per_step_and_index(exported: tuple[Path, list[Path]]) -> None:
    out, files = exported
    n_steps = int(round(DURATION / DT))
    assert [p.name for p in files] == [f"step_{k:06d}.npz" for k in range(n_steps)]
    index = json.loads((out / INDEX_JSON).read_text())
    assert index["scenario"] == "short_bump" and index["solver"] == "qpsolvers:daqp"
    assert index["run_status"] == "completed" and index["dt"] == DT
    steps = index["steps"]
    assert [s["step"] for s in steps] == list(range(n_steps))
    assert all(abs(s["t"] - s["step"] * DT) < 1e-12 for s in steps)
    # the run directory of the same loop: one time-series row per exported QP, and the
    # solver status of each row matches the recorded solution
    with open(out / "run" / "timeseries.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == n_steps
    for s, r in zip(steps, rows):
        assert r["solver"] == "qpsolvers:daqp" and s["mode"] == r["mode"]
        assert (r["status"] == "solved") == s["found"]
    assert all(s["found"] for s in steps)


def test_reload_and_resolve_with_another_backend(exported: tuple[Path, list[Path]]) -> None:
    out, files = exported
    index = {s["file"]: s for s in json.loads((out / INDEX_JSON).read_text())["steps"]}
    worst = 0.0
    xs: list[np.ndarray] = []
    for f in files:
        prob = qpsolvers.Problem.load(str(f))
        rec = np.load(f.with_name(f.stem + ".solution.npz"))
        x_rec = rec["x"]
        assert str(rec["solver"]) == "qpsolvers:daqp" and bool(rec["found"])
        assert prob.P.shape == (x_rec.size, x_rec.size)
        assert prob.A is not None and prob.G is not None and prob.lb is not None
        ref = qpsolvers.solve_problem(prob, "quadprog")
        assert ref.found, f
        err = float(np.max(np.abs(ref.x - x_rec)))
        worst = max(worst, err)
        assert err <= TOL, (f, err)
        qp = QPProblem.load(f)
        assert qp.primal_residual(x_rec) <= 1e-6
        assert index[f.name]["objective"] == pytest.approx(qp.objective(x_rec), abs=1e-12)
        # the recorded duals satisfy stationarity P x + q + A'y + G'z + z_box = 0
        duals = QPDuals(y=rec["y"], z=rec["z"], z_box=rec["z_box"])
        assert qp.dual_residual(x_rec, duals) <= 1e-6
        assert np.all(rec["z"] >= -1e-9)
        xs.append(x_rec)
    assert worst <= TOL
    # the tolerance discriminates: a record from the neighbouring step would be far off
    gaps = [float(np.max(np.abs(a - b))) for a, b in zip(xs, xs[1:])]
    assert min(gaps) > 100 * TOL


def test_recording_does_not_change_the_run(exported: tuple[Path, list[Path]],
                                           tmp_path: Path) -> None:
    out, _ = exported
    plain = run("short_bump", "qp_qpsolvers_daqp", tmp_path / "plain", duration=DURATION,
                progress=False)
    with open(plain.out_dir / "timeseries.csv", newline="") as fh:
        a = list(csv.DictReader(fh))
    with open(out / "run" / "timeseries.csv", newline="") as fh:
        b = list(csv.DictReader(fh))
    timing = {"step_time", "solve_time"}
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert {k: v for k, v in ra.items() if k not in timing} == \
            {k: v for k, v in rb.items() if k not in timing}


def test_every_and_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "e"
    args = argparse.Namespace(scenario="short_bump", formulation="qp_qpsolvers_daqp",
                              out=str(out), duration=0.3, every=5, no_progress=True,
                              force=False)
    assert cli_export(args) == 0
    assert sorted(p.name for p in out.glob("step_*[0-9].npz")) == \
        [f"step_{k:06d}.npz" for k in (0, 5, 10, 15, 20, 25)]
    assert "6 QPs (0 not solved by qpsolvers:daqp)" in capsys.readouterr().out
    # an earlier export is replaced only with force, and then holds only the new steps
    args.duration = 0.2
    with pytest.raises(OutputError, match="pass --force"):
        cli_export(args)
    args.force = True
    assert cli_export(args) == 0
    assert sorted(p.name for p in out.glob("step_*[0-9].npz")) == \
        [f"step_{k:06d}.npz" for k in (0, 5, 10, 15)]


def test_export_never_touches_a_foreign_directory(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "step_999999.npz").write_bytes(b"a user's file")
    with pytest.raises(OutputError, match="not a QP export"):
        export_qps("short_bump", "qp_qpsolvers_daqp", out, duration=0.1, force=True)
    assert [p.name for p in out.iterdir()] == ["step_999999.npz"]
    assert (out / "step_999999.npz").read_bytes() == b"a user's file"


def test_export_needs_a_qp_formulation(tmp_path: Path) -> None:
    with pytest.raises(FormulationError, match="needs a 'qp' formulation"):
        export_qps("short_bump", "paper_pinv", tmp_path)
    with pytest.raises(FormulationError, match="every must be"):
        export_qps("short_bump", "qp_qpsolvers_daqp", tmp_path, every=0)
