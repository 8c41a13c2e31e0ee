"""The run directory: the one column declaration, the writer and the reader agree."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hybrid_qp.rundir import (
    COLUMNS,
    PARTIAL_SUFFIX,
    RunHeader,
    RunWriter,
    StepRecord,
    describe_columns,
    load_run,
)

HEADER = RunHeader(joints=("a/j1", "a/j2"), legs=("left", "right"))


def record(k: int) -> StepRecord:
    rng = np.random.default_rng(k)
    return StepRecord(
        t=0.01 * (k + 1), mode="walking" if k % 2 else "rolling", phase=k % 3 - 1,
        base=rng.normal(size=3), rpy=rng.normal(size=3) * 0.1, q=rng.normal(size=2),
        contact=(True, k % 2 == 0), end=rng.normal(size=(2, 3)), des=rng.normal(size=(2, 2)),
        margin=0.1 + k, Lambda_to=0.5, force_angle=1.25, status="solved", solver="s, with comma",
        fallback="" if k % 2 else "pinv", step_time=1e-3, solve_time=5e-4, eq_residual=1e-12,
        contact_residual=2e-9, height_error=3e-6, max_gap=0.0, plant_converged=k != 1,
        limit_violations=k, limit_worst=1e-3 * k, jump_m=1e-4 * k, jump_rad=2e-4 * k,
        slack_max=0.5, clearance=rng.normal(size=2), terrain_z=rng.normal(size=2))


def test_header_expands_per_joint_and_per_leg_blocks() -> None:
    names = HEADER.names()
    assert names[:9] == ["t", "mode", "phase", "base_x", "base_y", "base_z", "roll", "pitch",
                         "yaw"]
    assert names[9:11] == ["q:a/j1", "q:a/j2"]
    first = next(k for k, c in enumerate(COLUMNS) if c.per == "leg")
    end = next(k for k in range(first, len(COLUMNS)) if COLUMNS[k].per != "leg")
    leg_block = [c.name for c in COLUMNS[first:end]]
    assert names[11:11 + 2 * len(leg_block)] == (
        [n.format(leg="left") for n in leg_block] + [n.format(leg="right") for n in leg_block])
    last_leg = [c for c in COLUMNS if c.per == "leg"][-1]
    assert names[-1] == last_leg.name.format(leg="right") and len(names) == len(set(names))
    assert not any(":{arm}" in n or n.startswith("arm_") for n in names)  # no arms, no columns
    assert names.index("clearance:left") < names.index("terrain_z:left") \
        < names.index("clearance:right")
    assert describe_columns().count("\n") == len(COLUMNS) + 1


def test_header_expands_per_arm_block_for_every_arm() -> None:
    names = RunHeader(joints=("a/j1",), legs=("left",), arms=("a", "b")).names()
    arm_block = [c.name for c in COLUMNS if c.per == "arm"]
    assert arm_block and names[-2 * len(arm_block):] == (
        [n.format(arm="a") for n in arm_block] + [n.format(arm="b") for n in arm_block])


@pytest.mark.parametrize("precise", [False, True])
def test_written_rows_read_back(tmp_path: Path, precise: bool) -> None:
    out = tmp_path / "run"
    info = {"legs": list(HEADER.legs), "dt": 0.01, "status": "running"}
    w = RunWriter(out, HEADER, info, precise=precise)
    assert (tmp_path / ("run" + PARTIAL_SUFFIX)).is_dir() and not out.exists()
    recs = [record(k) for k in range(4)]
    for r in recs:
        w.append(r)
    assert w.close({**info, "status": "completed"}) == out
    assert not (tmp_path / ("run" + PARTIAL_SUFFIX)).exists()
    run = load_run(out)
    tol = 1e-15 if precise else 6e-7  # the columns' own formats: 6 decimals for poses
    assert run.info["status"] == "completed" and run.n_steps == 4 and not run.truncated
    np.testing.assert_allclose(run.base, [r.base for r in recs], atol=tol)
    np.testing.assert_allclose(run.q, [r.q for r in recs], atol=tol)
    np.testing.assert_allclose(run.end, [r.end for r in recs], atol=tol)
    np.testing.assert_allclose(run.des, [r.des for r in recs], atol=tol)
    assert run.contact.tolist() == [list(r.contact) for r in recs]
    assert run.phase.tolist() == [r.phase for r in recs]
    assert run.solver.tolist() == ["s, with comma"] * 4
    assert run.fallback_name.tolist() == ["pinv", "", "pinv", ""]
    assert run.limit_violations.tolist() == [0, 1, 2, 3]
    # columns RunData does not name land in `extra`, parsed by their declared kind
    assert run.extra["plant_converged"].tolist() == [True, False, True, True]
    np.testing.assert_allclose(run.extra["height_error"], 3e-6)
    # a declared per-leg column RunData does not name: (T, L) under its field name
    np.testing.assert_allclose(run.extra["clearance"], [r.clearance for r in recs], atol=tol)


def test_abort_keeps_the_partial_directory_with_its_status(tmp_path: Path) -> None:
    out = tmp_path / "run"
    w = RunWriter(out, HEADER, {"legs": list(HEADER.legs), "status": "running"})
    w.append(record(0))
    part = w.abort({"legs": list(HEADER.legs), "status": "interrupted"})
    assert not out.exists() and part.name == "run" + PARTIAL_SUFFIX
    assert json.loads((part / "run.json").read_text())["status"] == "interrupted"
    assert load_run(part).n_steps == 1


def _reference_csv(header: RunHeader, recs: list[StepRecord], precise: bool) -> bytes:
    """The time series as ``csv.writer`` writes each value formatted on its own (the
    writer's format before rows were buffered): the bytes the writer must reproduce."""
    import csv
    import io
    import math

    def cell(c, i, r):  # noqa: ANN001, ANN202
        if c.per:
            v = getattr(r, c.field)
            v = (math.nan if v is None else v[i]) if c.index is None else v[i][c.index]
        else:
            v = getattr(r, c.field) if c.index is None else getattr(r, c.field)[c.index]
        if c.kind == "float":
            return format(float(v), ".17g" if precise else c.fmt)
        return str(int(v)) if c.kind in ("int", "bool") else str(v or "")

    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    cols = header.expand()
    w.writerow([name for _, name, _ in cols])
    for r in recs:
        w.writerow([cell(c, i, r) for c, _, i in cols])
    return buf.getvalue().encode()


def awkward_record(k: int, arms: int) -> StepRecord:
    """Special floats, text that needs quoting, every container type, physics and arms."""
    r = record(k)
    odd = [np.nan, np.inf, -np.inf, -0.0, 1e300, 5e-324, 0.0078125, 2.5e-7, np.float32(0.1)]
    r.margin, r.Lambda_to, r.force_angle = odd[k % 9], odd[(k + 1) % 9], odd[(k + 2) % 9]
    r.step_time, r.eq_residual = odd[(k + 3) % 9], odd[(k + 4) % 9]
    r.base = list(r.base) if k % 2 else tuple(r.base)
    r.end = [np.asarray(e) for e in r.end] if k % 3 else np.asarray(r.end)
    r.status = ['say "hi"', "two\nlines", "a,b", "", "plain"][k % 5]
    r.rate_saturated = "a/j1 a/j2" if k % 2 else ""
    r.phase, r.limit_violations = np.int64(k - 1), np.float64(k)
    r.plant_converged = np.bool_(k % 2)
    if k % 2:
        r.slip, r.normal_force, r.torque = [0.1, np.nan], np.array([3.0, 4.5]), (1.5, -2.0)
    r.arm_end = np.arange(3.0 * arms).reshape(arms, 3) * (k + 1)
    r.arm_rpy = [np.array([0.1, -0.2, 0.3]) * k] * arms
    r.arm_err, r.arm_rot_err = [np.nan] * arms, np.full(arms, 1e-3 * k)
    return r


@pytest.mark.parametrize(("precise", "arms", "chunk"), [(False, (), 500), (True, (), 3),
                                                        (False, ("arm",), 1),
                                                        (True, ("a", "b"), 4)])
def test_rows_are_the_bytes_of_csv_writer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          precise: bool, arms: tuple[str, ...], chunk: int
                                          ) -> None:
    import hybrid_qp.rundir.writer as writer

    monkeypatch.setattr(writer, "CHUNK_ROWS", chunk)
    header = RunHeader(HEADER.joints, HEADER.legs, arms)
    recs = [awkward_record(k, len(arms)) for k in range(11)]
    w = RunWriter(tmp_path / "run", header, {"status": "running"}, precise=precise)
    for r in recs:
        w.append(r)
    out = w.close({"status": "completed"})
    assert (out / "timeseries.csv").read_bytes() == _reference_csv(header, recs, precise)
    run = load_run(out)
    assert run.n_steps == 11 and run.mode.tolist()[:2] == ["rolling", "walking"]


def test_rows_are_written_in_chunks_and_on_exit(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    import hybrid_qp.rundir.writer as writer

    monkeypatch.setattr(writer, "CHUNK_ROWS", 3)
    out = tmp_path / "run"
    csv_path = tmp_path / ("run" + PARTIAL_SUFFIX) / "timeseries.csv"
    with pytest.raises(RuntimeError), RunWriter(out, HEADER, {"status": "running"}) as w:
        for k in range(5):
            w.append(record(k))
            lines = csv_path.read_text().count("\n")
            assert lines == 1 + 3 * ((k + 1) // 3)  # the header, then whole chunks
        raise RuntimeError("the loop fails")
    assert csv_path.read_text().count("\n") == 6  # the exit wrote the pending rows
    part = w.abort({"status": "failed:RuntimeError"})
    assert load_run(part).n_steps == 5


def test_rows_are_written_at_least_every_flush_period(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    import hybrid_qp.rundir.writer as writer

    monkeypatch.setattr(writer, "FLUSH_PERIOD", 0.0)
    w = RunWriter(tmp_path / "run", HEADER, {"status": "running"})
    w.append(record(0))
    part = tmp_path / ("run" + PARTIAL_SUFFIX)
    assert load_run(part).n_steps == 1  # readable while the run goes on
    w.append(record(1))
    assert w.abort({"status": "interrupted"}) == part and load_run(part).n_steps == 2
