"""Output safety: no run, export, URDF or codegen deletes or overwrites what it did not write.

Each CLI case asserts the exit code, the one-line message (naming the path and why) and that
nothing outside the new output changed (a snapshot of the tree before and after).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybrid_qp.bench.config import run_dir_name
from hybrid_qp.cli import main
from hybrid_qp.control import load_formulation
from hybrid_qp.exceptions import OutputError
from hybrid_qp.output import DirectoryLock, check_output_path
from hybrid_qp.rundir import (
    PARTIAL_SUFFIX,
    RUN_MARKER,
    RunHeader,
    RunWriter,
    StepRecord,
    is_run_directory,
    load_run,
)
from hybrid_qp.sim.runner import Simulation
from hybrid_qp.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
HEADER = RunHeader(joints=("a/j",), legs=("l1",))


def snapshot(root: Path) -> dict[str, bytes | str]:
    """Every entry below ``root``: file bytes, ``"<dir>"`` or ``"-> target"`` for links."""
    out: dict[str, bytes | str] = {}
    for dirpath, dirnames, filenames in os.walk(root, followlinks=False):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = "-> " + os.readlink(p)
            elif p.is_dir():
                out[rel] = "<dir>"
            else:
                out[rel] = p.read_bytes()
    return out


def outside(snap: dict[str, bytes | str], *dirs: str) -> dict[str, bytes | str]:
    """The snapshot without the entries in (or equal to) ``dirs``."""
    return {k: v for k, v in snap.items()
            if not any(k == d or k.startswith(d + "/") for d in dirs)}


def record(k: int = 0) -> StepRecord:
    return StepRecord(t=0.01 * (k + 1), mode="rolling", phase=-1, base=(0, 0, 0.3),
                      rpy=(0, 0, 0), q=(0.1,), contact=(True,), end=((0, 0, 0),),
                      des=((0, 0),), margin=0.2, Lambda_to=0.5, force_angle=1.0,
                      status="solved", solver="x", fallback="", step_time=1e-3,
                      solve_time=1e-4, eq_residual=0.0, contact_residual=0.0,
                      height_error=0.0, max_gap=0.0, plant_converged=True,
                      limit_violations=0, limit_worst=0.0, jump_m=0.0, jump_rad=0.0,
                      slack_max=0.0, clearance=(0.0,), terrain_z=(0.0,))


def write_run(out: Path, force: bool = False, status: str = "completed") -> Path:
    w = RunWriter(out, HEADER, {"status": "running", "legs": ["l1"]}, force=force)
    w.append(record())
    return w.close({"status": status, "legs": ["l1"]})


def cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str]:
    code = main(list(argv))
    err = capsys.readouterr().err.strip()
    return code, err


# --------------------------------------------------------------------------- paths
@pytest.mark.parametrize("bad", ["", "a\0b", "/", ".", "..", "../.."])
def test_refused_outright(bad: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sub = tmp_path / "x" / "y"
    sub.mkdir(parents=True)
    monkeypatch.chdir(sub)
    with pytest.raises(OutputError) as ei:
        check_output_path(bad, "write")
    assert ei.value.action == "write" and ei.value.reason


def test_working_directory_by_its_absolute_path_is_refused(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match="working directory"):
        check_output_path(str(tmp_path), "write")
    with pytest.raises(OutputError, match="ancestor"):
        check_output_path(str(tmp_path.parent), "write")
    assert check_output_path("new/run", "write") == Path("new/run")


# --------------------------------------------------------------------------- the writer
def test_new_run_directory_is_marked_and_published(tmp_path: Path) -> None:
    out = write_run(tmp_path / "r")
    assert is_run_directory(out) and not (tmp_path / ("r" + PARTIAL_SUFFIX)).exists()
    assert json.loads((out / "run.json").read_text())[RUN_MARKER] == 1
    assert load_run(out).n_steps == 1


def test_a_users_directory_is_never_touched(tmp_path: Path) -> None:
    d = tmp_path / "mine"
    d.mkdir()
    (d / "thesis.tex").write_text("years of work")
    before = snapshot(tmp_path)
    for force in (False, True):
        with pytest.raises(OutputError, match="not a run directory"):
            write_run(d, force=force)
    assert snapshot(tmp_path) == before


def test_an_existing_file_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "notes.txt"
    f.write_text("keep")
    with pytest.raises(OutputError, match="not a directory"):
        write_run(f, force=True)
    assert f.read_text() == "keep" and sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]


def test_a_symlink_is_refused_and_its_target_kept(tmp_path: Path) -> None:
    target = write_run(tmp_path / "target")
    (tmp_path / "link").symlink_to(target)
    before = snapshot(tmp_path)
    with pytest.raises(OutputError, match="symbolic link"):
        write_run(tmp_path / "link", force=True)
    assert snapshot(tmp_path) == before


def test_an_earlier_run_needs_force_and_is_then_replaced(tmp_path: Path) -> None:
    out = write_run(tmp_path / "r", status="first")
    with pytest.raises(OutputError, match="pass --force"):
        write_run(out)
    assert json.loads((out / "run.json").read_text())["status"] == "first"
    write_run(out, force=True, status="second")
    assert json.loads((out / "run.json").read_text())["status"] == "second"


def test_a_run_directory_holding_a_users_file_is_not_replaced(tmp_path: Path) -> None:
    out = write_run(tmp_path / "r")
    (out / "my_analysis.ipynb").write_text("{}")
    before = snapshot(tmp_path)
    with pytest.raises(OutputError, match="my_analysis.ipynb"):
        write_run(out, force=True)
    assert snapshot(tmp_path) == before


def test_an_empty_directory_is_used(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    assert load_run(write_run(tmp_path / "empty")).n_steps == 1


def test_a_stale_partial_needs_force(tmp_path: Path) -> None:
    out = tmp_path / "r"
    w = RunWriter(out, HEADER, {"status": "running", "legs": ["l1"]})
    w.append(record())
    part = w.abort({"status": "interrupted", "legs": ["l1"]})
    with pytest.raises(OutputError, match="interrupted run; pass --force"):
        write_run(out)
    assert json.loads((part / "run.json").read_text())["status"] == "interrupted"
    write_run(out, force=True)
    assert not part.exists() and is_run_directory(out)


def test_a_foreign_partial_is_refused(tmp_path: Path) -> None:
    part = tmp_path / ("r" + PARTIAL_SUFFIX)
    part.mkdir()
    (part / "data.csv").write_text("1,2")
    before = snapshot(tmp_path)
    with pytest.raises(OutputError, match="not a run directory"):
        write_run(tmp_path / "r", force=True)
    assert snapshot(tmp_path) == before


def test_a_second_writer_is_refused_while_the_first_writes(tmp_path: Path) -> None:
    out = tmp_path / "r"
    first = RunWriter(out, HEADER, {"status": "running", "legs": ["l1"]})
    first.append(record(0))
    with pytest.raises(OutputError, match="another run is writing it"):
        RunWriter(out, HEADER, {"status": "running", "legs": ["l1"]}, force=True)
    first.append(record(1))
    first.close({"status": "completed", "legs": ["l1"]})
    run = load_run(out)
    assert run.n_steps == 2 and run.info["status"] == "completed"
    assert not DirectoryLock.is_locked(out)


def test_two_concurrent_runs_into_one_out(tmp_path: Path) -> None:
    """A real second process: one run refuses, the other's results are intact."""
    out = tmp_path / "shared"
    cmd = [sys.executable, "-m", "hybrid_qp.cli", "run", "--scenario", "short_bump",
           "--formulation", "paper_pinv", "--duration", "20", "--out", str(out),
           "--no-progress"]
    first = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    part = tmp_path / ("shared" + PARTIAL_SUFFIX)
    deadline = time.monotonic() + 120
    while not (part / "timeseries.csv").exists():
        assert first.poll() is None and time.monotonic() < deadline, first.communicate()
        time.sleep(0.05)
    second = subprocess.run(cmd + ["--force"], cwd=tmp_path, capture_output=True, text=True,
                            timeout=300)
    assert second.returncode == 2
    assert second.stderr.strip().count("\n") == 0
    assert "another run is writing it" in second.stderr and str(part) in second.stderr
    stdout, stderr = first.communicate(timeout=300)
    run = load_run(out)
    # short_bump's plant penetrates the terrain: completed:violations, exit code 1
    assert run.info["status"].startswith("completed") and run.n_steps == 2000
    assert first.returncode == (0 if run.info["status"] == "completed" else 1), stderr
    assert json.loads((out / "metrics.json").read_text())["n_steps"] == 2000


# --------------------------------------------------------------------------- failures
def test_a_failure_inside_the_loop_is_recorded(tmp_path: Path) -> None:
    sim = Simulation(load_scenario("short_bump"), load_formulation("paper_pinv"))
    inner = sim.plant.step
    calls = {"n": 0}

    def step(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 30:
            raise RuntimeError("contact solver exploded")
        return inner(*args, **kwargs)

    sim.plant.step = step  # type: ignore[method-assign]
    with pytest.raises(RuntimeError):
        sim.run(tmp_path / "r", duration=1.0, progress=False)
    part = tmp_path / ("r" + PARTIAL_SUFFIX)
    run = load_run(part)
    assert run.info["status"] == "failed:RuntimeError: contact solver exploded"
    assert run.n_steps == 29 and run.info["steps"] == 29 and not (tmp_path / "r").exists()
    assert not DirectoryLock.is_locked(part)


def test_sigterm_records_interrupted(tmp_path: Path) -> None:
    out = tmp_path / "r"
    proc = subprocess.Popen([sys.executable, "-m", "hybrid_qp.cli", "run", "--scenario",
                             "short_bump", "--formulation", "paper_pinv", "--out", str(out),
                             "--no-progress"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    part = tmp_path / ("r" + PARTIAL_SUFFIX)
    deadline = time.monotonic() + 120
    while not (part / "timeseries.csv").exists():
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and err.strip().endswith("terminated")
    run = load_run(part)
    assert run.info["status"] == "interrupted" and run.n_steps == run.info["steps"] > 0


# --------------------------------------------------------------------------- the CLI
def test_cli_run_into_a_users_directory(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "x.csv").write_text("1")
    before = snapshot(tmp_path)
    code, err = cli(capsys, "run", "--scenario", "short_bump", "--duration", "0.1", "--out",
                    "data", "--force", "--no-progress")
    assert code == 2 and "\n" not in err and "data" in err and "not a run directory" in err
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("out, why", [(".", "working directory"),
                                      ("..", "ancestor of the working directory"),
                                      ("/", "root directory")])
def test_cli_run_refuses_cwd_and_ancestors(out, why, tmp_path, capsys, monkeypatch) -> None:
    work = tmp_path / "w"
    work.mkdir()
    (work / "keep.txt").write_text("k")
    monkeypatch.chdir(work)
    before = snapshot(tmp_path)
    code, err = cli(capsys, "run", "--scenario", "short_bump", "--duration", "0.1", "--out",
                    out, "--force", "--no-progress")
    assert code == 2 and "\n" not in err and why in err
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("make, expect", [
    (lambda d: (d / "f").write_text("x") and d / "f", "not a directory"),
    (lambda d: (d / "f").write_text("x") and d / "f" / "sub", "not a directory"),
    (lambda d: d / ("n" * 300), "File name too long"),
])
def test_cli_run_os_level_refusals(make, expect, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    out = make(tmp_path)
    before = snapshot(tmp_path)
    code, err = cli(capsys, "run", "--scenario", "short_bump", "--duration", "0.1", "--out",
                    str(out), "--no-progress")
    assert code == 2 and "\n" not in err and expect in err
    assert snapshot(tmp_path) == before


def test_cli_run_then_rerun_needs_force(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    args = ("run", "--scenario", "short_bump", "--duration", "0.1", "--out", "r",
            "--no-progress")
    assert cli(capsys, *args)[0] == 0
    before = snapshot(tmp_path)
    code, err = cli(capsys, *args)
    assert code == 2 and "pass --force" in err and snapshot(tmp_path) == before
    assert cli(capsys, *args, "--force")[0] == 0
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == [
        "metrics.json", "run.json", "timeseries.csv"]


def test_cli_urdf_never_overwrites_a_foreign_file(tmp_path: Path, capsys) -> None:
    f = tmp_path / "robot.urdf"
    f.write_text("<robot name='mine'/>")
    code, err = cli(capsys, "urdf", "--out", str(f), "--force")
    assert code == 2 and "not written by hybrid_qp" in err and "\n" not in err
    assert f.read_text() == "<robot name='mine'/>"
    g = tmp_path / "silo4.urdf"
    assert cli(capsys, "urdf", "--out", str(g))[0] == 0
    code, err = cli(capsys, "urdf", "--out", str(g))
    assert code == 2 and "pass --force" in err
    assert cli(capsys, "urdf", "--out", str(g), "--force")[0] == 0
    code, err = cli(capsys, "urdf", "--out", str(tmp_path))
    assert code == 2 and "is a directory" in err


def test_cli_codegen_onto_a_file_is_one_line(tmp_path: Path, capsys) -> None:
    f = tmp_path / "code"
    f.write_text("x")
    code, err = cli(capsys, "equations", "--codegen", str(f))
    assert code == 2 and "\n" not in err and str(f) in err and f.read_text() == "x"


# --------------------------------------------------------------------------- properties
_names = st.sampled_from(["a", "b", "run", "r.partial", "deep/x", "link", "file.txt"])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(existing=st.lists(st.tuples(_names, st.sampled_from(["dir", "file", "run", "link",
                                                            "userfile_in_run", "empty"])),
                         max_size=5),
       out=st.sampled_from([".", "..", "a", "b", "run", "r", "deep/x", "link", "file.txt",
                            "new/child", "a/../b"]),
       force=st.booleans())
def test_no_file_outside_the_run_directory_is_ever_touched(existing, out, force) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        work = root / "work"
        work.mkdir()
        for name, kind in existing:
            p = work / name
            if p.exists() or p.is_symlink():
                continue
            p.parent.mkdir(parents=True, exist_ok=True)
            if kind == "dir":
                p.mkdir()
                (p / "user.dat").write_text(name)
            elif kind == "empty":
                p.mkdir()
            elif kind == "file":
                p.write_text(name)
            elif kind in ("run", "userfile_in_run"):
                write_run(p)
                if kind == "userfile_in_run":
                    (p / "notes.md").write_text("mine")
            else:
                p.symlink_to(root)
        (root / "outside.txt").write_text("never touch")
        cwd = os.getcwd()
        os.chdir(work)
        try:
            before = snapshot(root)
            try:
                write_run(Path(out), force=force)
                ok = True
            except OutputError:
                ok = False
            after = snapshot(root)
        finally:
            os.chdir(cwd)
        rel = os.path.relpath(os.path.normpath(work / out), root)
        mine = (rel, rel + PARTIAL_SUFFIX)
        parents = {str(q) for q in Path(rel).parents}  # new parents of out may be created
        new = set(outside(after, *mine)) - set(before)
        assert new <= parents and all(after[k] == "<dir>" for k in new)
        assert {k: v for k, v in outside(after, *mine).items() if k not in new} == \
            outside(before, *mine)
        if not ok:
            assert outside(after, *mine, *new) == outside(before, *mine) and \
                {k: v for k, v in after.items() if k.startswith(mine)} == \
                {k: v for k, v in before.items() if k.startswith(mine)}
        else:
            assert is_run_directory(root / rel)
            old = {k: v for k, v in before.items() if k.startswith(rel + "/")}
            assert all(Path(k).name in ("run.json", "timeseries.csv", "metrics.json")
                       for k in old), old  # only an own run directory was replaced


@given(st.lists(st.tuples(st.text(min_size=1, max_size=6), st.text(min_size=1, max_size=6),
                          st.integers(1, 3)), min_size=2, max_size=6, unique=True))
def test_bench_run_directory_names_are_unique(cells) -> None:
    names = [run_dir_name(*c) for c in cells]
    assert len(set(names)) == len(names)
    assert all("/" not in n and "\0" not in n and n not in (".", "..") for n in names)


def test_bench_names_that_used_to_collide() -> None:
    assert run_dir_name("f-α", "x", 1) != run_dir_name("f-β", "x", 1)
    assert run_dir_name("s", "x-f", 1) != run_dir_name("s-x", "f", 1)
    assert run_dir_name("short_bump", "paper_pinv", 1) == "short_bump-paper_pinv-r1"


def test_cli_bench_into_a_users_directory(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "plan.md").write_text("mine")
    before = snapshot(tmp_path)
    code, err = cli(capsys, "bench", str(ROOT / "benchmarks" / "bench_short.toml"), "--out",
                    "res", "--no-progress")
    assert code == 2 and "\n" not in err and "'plan.md'" in err
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("command", ["run", "export-qps"])
@pytest.mark.parametrize("duration, why", [("nan", "finite"), ("inf", "finite"),
                                           ("1e308", "more than"), ("0.005", "at least one"),
                                           ("0.015", "multiple"), ("-1", "> 0")])
def test_cli_duration_is_checked_before_anything_is_written(command, duration, why, tmp_path,
                                                            capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, err = cli(capsys, command, "--scenario", "short_bump", "--formulation",
                    "qp_qpsolvers_daqp", "--duration", duration, "--out", "o",
                    "--no-progress")
    assert code == 2 and "\n" not in err and "--duration" in err and why in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("key, make, why", [
    ("results_md", lambda d: (d / "mdir").mkdir() or "mdir", "is a directory"),
    ("out", lambda d: (d / "f.txt").write_text("x") and "f.txt", "not a directory"),
])
def test_cli_bench_output_paths_checked_up_front(key, make, why, tmp_path, capsys,
                                                monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    value = make(tmp_path)
    (tmp_path / "b.toml").write_text(
        'name = "tiny"\nscenarios = ["short_bump"]\nformulations = ["paper_pinv"]\n'
        f'duration = 0.1\njobs = 1\n{key} = "{value}"\n')
    before = snapshot(tmp_path)
    code, err = cli(capsys, "bench", "b.toml", "--no-progress")
    assert code == 2 and "\n" not in err and f"b.toml: {key}" in err and why in err
    assert snapshot(tmp_path) == before
