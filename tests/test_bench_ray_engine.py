"""The Ray engine (hybrid_qp/bench/ray_engine.py) against the process pool: the same rows, a
dying worker retried or recorded, a stopped or killed bench resumed without duplicates.

One local 2-CPU Ray cluster serves the module (``ray.init(num_cpus=2)``); the stop/kill test
starts its benches in subprocesses, each with its own local cluster, as the CLI does.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from test_bench import (
    FORMULATIONS,
    SCENARIOS,
    FakeRun,
    FakeSummary,
    _alive,
    _wait_rows,
    calls,
    csv_keys,
    fake_metrics,
    write_bench,
)

from hybrid_qp.bench import load_bench, read_results, run_bench
from hybrid_qp.bench.pool import WORKER_DIED
from hybrid_qp.bench.ray_engine import RETRIES

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent

#: row cells that measure the machine, not the run (wall clock, step timings)
_TIMED = ("wall_time", "real_time_factor", "step_time_", "solve_time_")


@pytest.fixture(scope="module")
def ray_cluster() -> Iterator[Any]:
    import ray  # the ray extra (pyproject.toml); CI installs it with .[dev,bench]

    pp = os.pathsep.join(p for p in [str(TESTS), str(REPO), os.environ.get("PYTHONPATH", "")]
                         if p)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=100 * 1024 * 1024,
             runtime_env={"env_vars": {"PYTHONPATH": pp}},
             _system_config={"worker_niceness": 0})
    try:
        yield ray
    finally:
        ray.shutdown()


def _comparable(row: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in row.items()
            if k != "run_dir" and not any(t in k for t in _TIMED)}


def _by_key(rows: list[dict[str, str]]) -> dict[tuple[str, str, str], dict[str, str]]:
    return {(r["scenario"], r["formulation"], r["repeat"]): _comparable(r) for r in rows}


def test_ray_gives_the_process_pool_rows_on_real_runs(tmp_path: Path, ray_cluster: Any) -> None:
    bench = tmp_path / "b.toml"
    bench.write_text(f"name = \"r\"\nscenarios = {json.dumps(SCENARIOS)}\n"
                     f"formulations = {json.dumps(FORMULATIONS)}\nduration = 0.3\n")
    cfg = load_bench(bench)
    pool_rows = run_bench(cfg, out=tmp_path / "pool", jobs=2, progress=False, command="c")
    ray_rows = run_bench(cfg, out=tmp_path / "ray", engine="ray", progress=False, command="c")
    assert len(pool_rows) == len(ray_rows) == 4
    assert all(r["status"] == "completed" for r in pool_rows), [r["status"] for r in pool_rows]
    assert _by_key(ray_rows) == _by_key(pool_rows)
    assert all(r["run_dir"].startswith(str(tmp_path / "ray" / "runs")) for r in ray_rows)
    # the files agree too: the same columns, every run's row once
    pool_csv = read_results(tmp_path / "pool" / "results.csv")
    ray_csv = read_results(tmp_path / "ray" / "results.csv")
    assert set(pool_csv[0]) == set(ray_csv[0]) and len(ray_csv) == 4
    assert _by_key(ray_csv) == _by_key(pool_csv)
    assert float(ray_rows[0]["steps"]) == 30 and ray_rows[0]["fraction_completed"] == "1.0"


@dataclass
class DieOnce:
    """Fake run that kills its worker process (os._exit) on the first attempt of the cells in
    ``once`` and on every attempt of those in ``always``; logs every call."""

    log: Path
    marks: Path
    once: list[tuple[str, str]] = field(default_factory=list)
    always: list[tuple[str, str]] = field(default_factory=list)

    def __call__(self, scenario: str, formulation: str, out_dir: Path, *,
                 duration: float | None, progress: bool) -> FakeSummary:
        sc, fo = Path(scenario).stem, Path(formulation).stem
        with open(self.log, "a") as fh:
            fh.write(json.dumps({"key": [sc, fo, out_dir.name], "pid": os.getpid()}) + "\n")
        if (sc, fo) in [tuple(p) for p in self.always]:
            os._exit(9)
        mark = self.marks / out_dir.name
        if (sc, fo) in [tuple(p) for p in self.once] and not mark.exists():
            mark.write_text("died here once\n")
            os._exit(9)
        return FakeSummary(out_dir, "completed", 200, 0.5, fake_metrics(sc, fo, out_dir))


@pytest.mark.parametrize("case", ["dies_once", "dies_always"])
def test_dying_worker_is_retried_or_recorded_as_the_pool_does(tmp_path: Path, case: str,
                                                             ray_cluster: Any) -> None:
    # one dying cell per bench: the pool retries every run of a broken pool once alone, so
    # a second dying cell would take the first one's retry (hybrid_qp/bench/pool.py)
    cfg = load_bench(write_bench(tmp_path))
    cell = ("short_bump", "qp_qpsolvers_daqp")
    out: dict[str, list[dict[str, str]]] = {}
    logs: dict[str, list[dict[str, Any]]] = {}
    for engine in ("pool", "ray"):
        d = tmp_path / engine
        (d / "marks").mkdir(parents=True)
        fn = DieOnce(d / "calls.log", d / "marks", once=[cell] if case == "dies_once" else [],
                     always=[cell] if case == "dies_always" else [])
        out[engine] = run_bench(cfg, out=d / "out", jobs=2, run_fn=fn, engine=engine,
                                progress=False, command="c")
        logs[engine] = calls(d / "calls.log")
    for engine, rows in out.items():
        st = {(r["scenario"], r["formulation"]): r["status"] for r in rows}
        # retried, then finished; or recorded as WORKER_DIED: never lost
        assert st[cell] == ("completed" if case == "dies_once" else WORKER_DIED), engine
        assert all(v == "completed" for k, v in st.items() if k != cell), (engine, st)
        assert sorted(csv_keys(tmp_path / engine / "out" / "results.csv")) == \
            sorted((s, f, 1) for s in SCENARIOS for f in FORMULATIONS)
    keys = [c["key"][:2] for c in logs["ray"]]
    assert keys.count(list(cell)) == (2 if case == "dies_once" else 1 + RETRIES)
    assert all(keys.count([s, f]) == 1 for s in SCENARIOS for f in FORMULATIONS
               if (s, f) != cell)
    assert os.getpid() not in {c["pid"] for c in logs["ray"]}
    assert _by_key(out["ray"]) == _by_key(out["pool"])


def _start(script: str) -> subprocess.Popen[bytes]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in [str(TESTS), str(REPO), os.environ.get("PYTHONPATH", "")] if p))
    return subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env, cwd=str(REPO))


def _ray_pids_of(pid: int) -> list[int]:
    """Processes whose parent chain reaches ``pid`` (the local cluster the bench started)."""
    out = subprocess.run(["ps", "-eo", "pid=,ppid="], capture_output=True, text=True).stdout
    parent = {int(a): int(b) for a, b in (line.split() for line in out.splitlines())}
    found = []
    for p in parent:
        q = p
        while q in parent and q > 1:
            q = parent[q]
            if q == pid:
                found.append(p)
                break
    return found


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


def test_stopped_or_killed_ray_bench_resumes_without_duplicates(tmp_path: Path,
                                                                ray_cluster: Any) -> None:
    cfg = load_bench(write_bench(tmp_path))
    results = cfg.out / "results.csv"
    log = tmp_path / "calls.log"
    script = (
        "import sys\nfrom pathlib import Path\nimport test_bench\n"
        "from hybrid_qp.bench import matrix\n"
        f"matrix.default_run = test_bench.FakeRun(Path({str(log)!r}), Path({str(results)!r}),"
        " sleep=1.0)\n"
        "from hybrid_qp.cli import main\n"
        f"sys.exit(main(['bench', {cfg.source!r}, '--jobs', '1', '--engine', 'ray', "
        "'--no-progress']))\n")
    # 1. SIGTERM: a clean stop (the bench's handler, not ray.init's abort), summary written
    proc = _start(script)
    try:
        _wait_rows(proc, results, 1, 120)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130 and b"interrupted" in err, err[-2000:]
    n1 = len(read_results(results))
    assert 1 <= n1 < 4
    md = (cfg.out / "summary.md").read_text()
    assert f"{n1} finished (0 error(s)), {4 - n1} pending" in md
    # 2. resumed, then killed (SIGKILL) after one more row: its cluster goes with it
    proc = _start(script)
    try:
        _wait_rows(proc, results, n1 + 1, 120)
        cluster = _ray_pids_of(proc.pid)
        proc.kill()
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    before = csv_keys(results)
    assert len(before) == len(set(before)) >= n1 + 1
    # its workers, raylet and GCS die with it (no orphan keeps writing a run directory); Ray
    # leaves its per-node agents (DashboardAgent, RuntimeEnvAgent) behind: ended here
    agents = [p for p in cluster if "Agent" in _cmdline(p)]
    try:
        t0 = time.monotonic()
        while any(_alive(p) for p in cluster if p not in agents) and time.monotonic() - t0 < 30:
            time.sleep(0.2)
        assert not [(p, _cmdline(p)) for p in cluster if p not in agents and _alive(p)]
    finally:
        for p in agents:
            if _alive(p):
                os.kill(p, signal.SIGKILL)
    n_calls = len(calls(log))
    # 3. resumed here (the module's cluster): only the runs without a row, no duplicates
    rows = run_bench(cfg, engine="ray", run_fn=FakeRun(log, results), progress=False,
                     command="c")
    after = csv_keys(results)
    assert len(after) == len(set(after)) == 4 and after[:len(before)] == before
    redone = {tuple(c["key"][:2]) for c in calls(log)[n_calls:]}
    assert redone == {(s, f) for s, f, _ in set(after) - set(before)}
    assert all(r["status"] == "completed" for r in rows)


def test_the_package_imports_without_ray() -> None:
    code = ("import sys\nimport hybrid_qp, hybrid_qp.cli, hybrid_qp.bench.matrix, "
            "hybrid_qp.bench.ray_engine\nprint('ray' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=str(REPO)).stdout
    assert out.strip() == "False"


def test_without_ray_and_bad_engine_arguments_are_clear_errors(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from hybrid_qp.exceptions import HybridQPError

    cfg = load_bench(write_bench(tmp_path))
    with pytest.raises(HybridQPError, match="engine must be one of pool, ray, got 'dask'"):
        run_bench(cfg, engine="dask", progress=False, command="c")
    with pytest.raises(HybridQPError, match="address 'auto' is for engine 'ray'"):
        run_bench(cfg, address="auto", progress=False, command="c")
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(HybridQPError, match=r"--engine ray needs Ray: pip install"):
        run_bench(cfg, engine="ray", run_fn=FakeRun(tmp_path / "l", cfg.out / "results.csv"),
                  progress=False, command="c")
    assert read_results(cfg.out / "results.csv") == []  # nothing recorded, nothing lost
