"""The bench matrix: rows, atomic CSV, resume, error rows, summary.md, RESULTS.md splice.

Most tests inject a fake run function (:class:`FakeRun`, picklable so that it also runs
in the spawned worker processes) that logs every call to a file, so that "no run redone"
is a count of calls and not a guess. One end-to-end test runs the real closed loop in a
subprocess, kills it after its first row and resumes it.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest

from hybrid_qp import bench
from hybrid_qp.bench import (
    FIXED_COLUMNS,
    load_bench,
    read_results,
    run_bench,
    splice_results_md,
)
from hybrid_qp.bench import cli as bench_cli
from hybrid_qp.bench.lock import exclusive_lock
from hybrid_qp.bench.results import row_key
from hybrid_qp.exceptions import HybridQPError, ScenarioError

REPO = Path(__file__).resolve().parents[1]
SCENARIOS = ["short_bump", "paper_circle"]
FORMULATIONS = ["paper_pinv", "qp_qpsolvers_daqp"]


@dataclass
class FakeSummary:
    out_dir: Path
    status: str
    steps: int
    wall_time: float
    metrics: dict[str, Any]


def fake_metrics(scenario: str, formulation: str, out_dir: Path) -> dict[str, Any]:
    """Deterministic metrics in the shape of hybrid_qp/metrics.py (nested dict, list, None)."""
    i = SCENARIOS.index(scenario) * 10 + FORMULATIONS.index(formulation) + 1
    return {
        "scenario": scenario, "formulation": formulation, "status": "completed",
        "n_steps": 200, "path_error_max_m": 0.0123 * i, "path_error_rms_m": 0.004 * i,
        "path_error_per_leg": {"leg1": {"max_m": 0.001 * i, "n_samples": 7}},
        "max_roll_deg": 1.5 * i, "max_pitch_deg": 0.25, "min_margin": 0.1 / i,
        "limit_violation_steps": i, "solver_failures": 2 * i, "fallback_steps": i,
        "time_walking_s": 3.25, "mean_cycle_s": None, "step_time_median_s": 250e-6,
        "step_time_p99_s": 1.5e-3, "real_time_factor": 4.0, "solvers": ["pinv", "x"],
        "truncated_csv": False, "run_dir_name": out_dir.name,
    }


@dataclass
class FakeRun:
    """A run function that logs each call (one JSON line, appended) and fakes the metrics.

    ``interrupt_at``: raise KeyboardInterrupt at that call number (1-based, counted over
    the log, so across processes). ``fail``/``die``: (scenario, formulation) pairs that
    raise ValueError / kill their worker process.
    """

    log: Path
    results: Path
    interrupt_at: int | None = None
    fail: list[tuple[str, str]] = field(default_factory=list)
    die: list[tuple[str, str]] = field(default_factory=list)
    sleep: float = 0.0

    def __call__(self, scenario: str, formulation: str, out_dir: Path, *,
                 duration: float | None, progress: bool) -> FakeSummary:
        sc, fo = Path(scenario).stem, Path(formulation).stem
        n_before = len(self.log.read_text().splitlines()) if self.log.exists() else 0
        # the results file must be a valid CSV whenever a run starts
        rows = read_results(self.results)
        entry = {"key": [sc, fo, out_dir.name], "rows_seen": len(rows), "pid": os.getpid(),
                 "duration": duration, "progress": progress}
        with open(self.log, "a") as fh:
            fh.write(json.dumps(entry) + "\n")
        if self.interrupt_at is not None and n_before + 1 == self.interrupt_at:
            raise KeyboardInterrupt
        if [sc, fo] in [list(p) for p in self.die]:
            os._exit(7)
        if [sc, fo] in [list(p) for p in self.fail]:
            raise ValueError("boom | with a pipe\nand a newline")
        time.sleep(self.sleep)
        return FakeSummary(out_dir, "completed", 200, 0.5, fake_metrics(sc, fo, out_dir))


def calls(log: Path) -> list[dict[str, Any]]:
    return [json.loads(s) for s in log.read_text().splitlines()] if log.exists() else []


def write_bench(tmp_path: Path, *, repeat: int = 1, extra: str = "",
                scenarios: list[str] | None = None) -> Path:
    p = tmp_path / "bench.toml"
    sc = scenarios or SCENARIOS
    p.write_text(f'name = "t"\nscenarios = {json.dumps(sc)}\n'
                 f"formulations = {json.dumps(FORMULATIONS)}\nduration = 2.0\n"
                 f'repeat = {repeat}\nout = "out"\n' + extra)
    return p


def all_keys(repeat: int = 1) -> set[tuple[str, str, int]]:
    return {(s, f, r) for s in SCENARIOS for f in FORMULATIONS for r in range(1, repeat + 1)}


def csv_keys(path: Path) -> list[tuple[str, str, int]]:
    return [(r["scenario"], r["formulation"], int(r["repeat"])) for r in read_results(path)]


# --------------------------------------------------------------------------- bench/config.py
def test_load_bench_resolves_relative_to_the_file(tmp_path: Path) -> None:
    cfg = load_bench(write_bench(tmp_path, repeat=2, extra='results_md = "R.md"\n'))
    assert cfg.name == "t" and cfg.duration == 2.0 and cfg.jobs == 2 and cfg.repeat == 2
    assert cfg.out == tmp_path.resolve() / "out"
    assert cfg.results_md == tmp_path.resolve() / "R.md"
    assert [s[0] for s in cfg.scenarios] == SCENARIOS
    assert [(f[0], f[2]) for f in cfg.formulations] == [("paper_pinv", "pinv"),
                                                       ("qp_qpsolvers_daqp", "qpsolvers:daqp")]
    runs = cfg.runs()
    assert [r.key for r in runs[:3]] == [("short_bump", "paper_pinv", 1),
                                         ("short_bump", "paper_pinv", 2),
                                         ("short_bump", "qp_qpsolvers_daqp", 1)]
    assert len({r.run_dir for r in runs}) == 8
    assert runs[0].run_dir == cfg.out / "runs" / "short_bump-paper_pinv-r1"
    assert all(r.planned_duration == 2.0 for r in runs)


def test_default_out_and_scenario_duration(tmp_path: Path) -> None:
    p = tmp_path / "b.toml"
    p.write_text('scenarios = ["short_bump"]\nformulations = ["paper_pinv"]\n')
    cfg = load_bench(p)
    assert cfg.name == "b" and cfg.out == tmp_path.resolve() / "results" / "b"
    assert cfg.duration is None and cfg.runs()[0].planned_duration == 30.0
    assert cfg.section == "b" and cfg.results_md is None


def test_glob_and_paths(tmp_path: Path) -> None:
    sdir = tmp_path / "sc"
    sdir.mkdir()
    base = (REPO / "benchmarks/scenarios/short_bump.toml").read_text()
    for k in (2, 1):
        (sdir / f"s{k}.toml").write_text(base.replace('name = "short_bump"', f'name = "s{k}"'))
    p = tmp_path / "b.toml"
    p.write_text('scenarios = ["sc/s1.toml"]\nscenarios_glob = "sc/*.toml"\n'
                 f'formulations = ["{REPO / "formulations/paper_pinv.toml"}"]\n')
    cfg = load_bench(p)
    # explicit first, then the glob in sorted order, s1 not repeated
    assert [s[0] for s in cfg.scenarios] == ["s1", "s2"]


@pytest.mark.parametrize("text, field, words", [
    ('scenarios = ["short_bump", "no_such"]\nformulations = ["paper_pinv"]',
     "scenarios[1]", "unknown scenario 'no_such'"),
    ('scenarios = ["short_bump"]\nformulations = ["paper_pinv", "nope"]',
     "formulations[1]", "unknown formulation 'nope'"),
    ('scenarios = ["short_bump"]\nformulations = ["paper_pinv"]\njbos = 3',
     "jbos", "unknown field"),
    ('scenarios = ["short_bump"]\nformulations = ["paper_pinv"]\nduration = -1.0',
     "duration", "must be > 0"),
    ('scenarios = ["short_bump"]\nformulations = ["paper_pinv"]\njobs = 0',
     "jobs", "must be >= 1"),
    ('scenarios = ["short_bump"]\nformulations = ["paper_pinv"]\nrepeat = "2"',
     "repeat", "expected an integer"),
    ('scenarios = ["short_bump"]\nformulations = []', "formulations", "empty"),
    ('formulations = ["paper_pinv"]', "scenarios", "no scenario"),
    ('scenarios_glob = "nowhere/*.toml"\nformulations = ["paper_pinv"]',
     "scenarios_glob", "matches no file"),
    ('scenarios = ["short_bump", "short_bump"]\nformulations = ["paper_pinv"]',
     "scenarios[1]", "listed twice"),
    ('scenarios = ["short_bump"]\nformulations = ["paper_pinv", "paper_pinv"]',
     "formulations[1]", "listed twice"),
    ('name = "a b"\nscenarios = ["short_bump"]\nformulations = ["paper_pinv"]',
     "name", "must match"),
    ('scenarios = ["bad.toml"]\nformulations = ["paper_pinv"]',
     "scenarios[0]", "bad.toml: dt: must be <= 1.0"),
])
def test_bench_errors_name_file_and_field(tmp_path: Path, text: str, field: str,
                                          words: str) -> None:
    (tmp_path / "bad.toml").write_text((REPO / "benchmarks/scenarios/short_bump.toml")
                                       .read_text().replace("dt = 0.01", "dt = 5.0"))
    p = tmp_path / "b.toml"
    p.write_text(text + "\n")
    with pytest.raises(ScenarioError) as ei:
        load_bench(p)
    assert ei.value.source == str(p) and ei.value.field == field
    assert words in str(ei.value)


@pytest.mark.parametrize("name, n_runs", [("short", 4), ("paper", 5)])
def test_shipped_bench_files(name: str, n_runs: int) -> None:
    cfg = load_bench(REPO / "benchmarks" / f"bench_{name}.toml")
    assert cfg.name == name and len(cfg.runs()) == n_runs
    assert cfg.out == REPO / "benchmarks" / "results" / name
    assert cfg.results_md == REPO / "benchmarks" / "RESULTS.md"


def test_shipped_faults_bench_covers_every_fault_scenario() -> None:
    files = sorted(str(p.resolve()) for p in (REPO / "benchmarks/scenarios/faults")
                   .glob("*.toml"))
    if not files:  # no fault scenario shipped (yet): the glob must say so, naming the field
        with pytest.raises(ScenarioError) as ei:
            load_bench(REPO / "benchmarks" / "bench_faults.toml")
        assert ei.value.field == "scenarios_glob" and "matches no file" in str(ei.value)
        return
    cfg = load_bench(REPO / "benchmarks" / "bench_faults.toml")
    assert sorted(s[1] for s in cfg.scenarios) == files
    assert [f[0] for f in cfg.formulations] == ["paper_pinv", "qp_qpsolvers_daqp"]


# ------------------------------------------- bench/results.py, matrix.py, pool.py, lock.py
def test_every_row_written_and_csv_valid_after_each(tmp_path: Path) -> None:
    cfg = load_bench(write_bench(tmp_path, repeat=2))
    fake = FakeRun(tmp_path / "calls.log", cfg.out / "results.csv")
    rows = run_bench(cfg, run_fn=fake, inline=True, progress=False, command="cmd")
    log = calls(fake.log)
    assert len(log) == 8
    # run k started with exactly the k - 1 rows of the runs before it in a valid file
    assert [c["rows_seen"] for c in log] == list(range(8))
    assert all(c["duration"] == 2.0 and c["progress"] is False for c in log)
    assert set(csv_keys(cfg.out / "results.csv")) == all_keys(2)
    assert [row_key(r) for r in rows] == [r.key for r in cfg.runs()]
    with open(cfg.out / "results.csv", newline="") as fh:
        header = next(csv.reader(fh))
    assert tuple(header[:len(FIXED_COLUMNS)]) == FIXED_COLUMNS
    row = read_results(cfg.out / "results.csv")[0]
    assert row["status"] == "completed" and row["solver"] == "pinv" and row["repeat"] == "1"
    assert row["run_dir"] == str(cfg.out / "runs" / "short_bump-paper_pinv-r1")
    assert float(row["path_error_max_m"]) == 0.0123  # full precision round trip
    assert row["path_error_per_leg.leg1.max_m"] == "0.001"
    assert row["path_error_per_leg.leg1.n_samples"] == "7"
    assert row["solvers"] == "pinv;x" and row["mean_cycle_s"] == ""
    assert row["truncated_csv"] == "false" and row["wall_time"] == "0.5"
    assert row["steps"] == "200" and row["run_dir_name"] == "short_bump-paper_pinv-r1"
    # no run.json in the fake's run dir: the fraction cannot be computed -> empty
    assert row["fraction_completed"] == ""
    assert not list(cfg.out.glob(".results.csv.*.tmp"))


def test_resume_after_interrupt_inline(tmp_path: Path) -> None:
    cfg = load_bench(write_bench(tmp_path, repeat=2))
    log = tmp_path / "calls.log"
    fake = FakeRun(log, cfg.out / "results.csv", interrupt_at=4)
    with pytest.raises(KeyboardInterrupt):
        run_bench(cfg, run_fn=fake, inline=True, progress=False, command="cmd")
    first = csv_keys(cfg.out / "results.csv")
    assert len(first) == 3
    summary = (cfg.out / "summary.md").read_text()
    assert summary.count("| pending |") == 5 and "3 finished (0 error(s)), 5 pending" in summary
    n1 = len(calls(log))
    assert n1 == 4
    run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv"), inline=True,
              progress=False, command="cmd")
    second = calls(log)[n1:]
    second_dirs = [c["key"][2] for c in second]
    assert len(second_dirs) == 5 == len(set(second_dirs))
    finished_dirs = {f"{s}-{f}-r{r}" for s, f, r in first}
    assert not finished_dirs & set(second_dirs)  # no finished run redone
    final = csv_keys(cfg.out / "results.csv")
    assert sorted(final) == sorted(all_keys(2)) and len(final) == 8  # none lost, none twice
    assert final[:3] == first  # the earlier rows are kept as they were
    assert "8 finished (0 error(s)), 0 pending" in (cfg.out / "summary.md").read_text()
    # a third invocation has nothing to do
    run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv"), inline=True,
              progress=False, command="cmd")
    assert len(calls(log)) == n1 + 5


def test_progress_counts_runs_and_errors_and_resumes(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = load_bench(write_bench(tmp_path))
    log = tmp_path / "calls.log"
    with pytest.raises(KeyboardInterrupt):
        run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv", interrupt_at=3,
                                      fail=[("short_bump", "qp_qpsolvers_daqp")]),
                  inline=True, command="cmd")
    # stderr is not a terminal here: one line per update (each run is 25 % of the matrix)
    lines = capsys.readouterr().err.splitlines()
    assert [ln.split("] ")[0] for ln in lines] == ["t [" + "." * 30, "t [" + "#" * 7 + "." * 23,
                                                  "t [" + "#" * 15 + "." * 15]
    assert "0/4 runs (0 err)" in lines[0] and "eta      ?s" in lines[0]
    assert "1/4 runs (0 err) short_bump/paper_pinv: completed" in lines[1]
    assert "2/4 runs (1 err) short_bump/qp_qpsolvers_daqp: error:" in lines[2]
    run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv"), inline=True, command="cmd")
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 3
    # resumed: starts at the rows found, no estimate before a run of this session finishes
    assert " 50.0% " in lines[0] and "eta      ?s 2/4 runs (0 err)" in lines[0]
    assert " 100.0% " in lines[2] and "4/4 runs (0 err) paper_circle/qp_qpsolvers_daqp" in \
        lines[2]


def test_resume_after_interrupt_in_worker_pool(tmp_path: Path) -> None:
    cfg = load_bench(write_bench(tmp_path))
    log = tmp_path / "calls.log"
    with pytest.raises(KeyboardInterrupt):
        run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv", interrupt_at=3),
                  jobs=1, progress=False, command="cmd")
    first = csv_keys(cfg.out / "results.csv")
    n1 = len(calls(log))
    # results arrive in order from the one worker: runs 1 and 2 are recorded, run 3 raised;
    # the worker may have started run 4 before the pool was torn down (never recorded)
    assert len(first) == 2 and n1 in (3, 4)
    assert len({c["pid"] for c in calls(log)} - {os.getpid()}) == 1  # one worker, not us
    run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv"), jobs=2, progress=False,
              command="cmd")
    second = calls(log)[n1:]
    assert len(second) == 2
    assert not {f"{s}-{f}-r{r}" for s, f, r in first} & {c["key"][2] for c in second}
    assert sorted(csv_keys(cfg.out / "results.csv")) == sorted(all_keys())
    assert os.getpid() not in {c["pid"] for c in calls(log)}


def test_error_rows_and_worker_death(tmp_path: Path) -> None:
    cfg = load_bench(write_bench(tmp_path))
    log = tmp_path / "calls.log"
    fake = FakeRun(log, cfg.out / "results.csv", fail=[("short_bump", "qp_qpsolvers_daqp")],
                   die=[("paper_circle", "paper_pinv")])
    rows = run_bench(cfg, run_fn=fake, jobs=2, progress=False, command="cmd")
    st = {(r["scenario"], r["formulation"]): r["status"] for r in rows}
    assert st[("short_bump", "qp_qpsolvers_daqp")] == \
        "error:ValueError: boom | with a pipe and a newline"
    assert st[("paper_circle", "paper_pinv")].startswith("error:WorkerDied:")
    assert st[("short_bump", "paper_pinv")] == "completed"
    assert st[("paper_circle", "qp_qpsolvers_daqp")] == "completed"
    err = next(r for r in rows if r["formulation"] == "qp_qpsolvers_daqp"
               and r["scenario"] == "short_bump")
    tb = Path(err["error_log"]).read_text()
    assert Path(err["error_log"]).parent == cfg.out / "errors"
    assert tb.startswith("Traceback") and "in __call__" in tb and "ValueError: boom" in tb
    assert len(read_results(cfg.out / "results.csv")) == 4
    # the dying run was tried twice: in the shared pool, then alone (which attributes it)
    assert [c["key"][:2] for c in calls(log)].count(["paper_circle", "paper_pinv"]) == 2
    md = (cfg.out / "summary.md").read_text()
    assert "error:ValueError: boom \\| with a pipe and a newline" in md
    assert "4 finished (2 error(s)), 0 pending" in md


def test_finished_run_dir_without_row_is_recorded_not_rerun(tmp_path: Path) -> None:
    cfg = load_bench(write_bench(tmp_path, scenarios=["short_bump"]))
    runs = cfg.runs()
    done = runs[1]
    done.run_dir.mkdir(parents=True)
    (done.run_dir / "run.json").write_text(json.dumps(
        {"scenario": done.scenario, "formulation": done.formulation, "status": "tip_over",
         "duration": 2.0, "dt": 0.01, "wall_time": 3.5, "steps": 150}))
    (done.run_dir / "metrics.json").write_text(json.dumps(
        {"n_steps": 150, "path_error_max_m": 0.02}))
    # same names but another duration: stale, must be rerun
    stale = runs[0]
    stale.run_dir.mkdir(parents=True)
    (stale.run_dir / "run.json").write_text(json.dumps(
        {"scenario": stale.scenario, "formulation": stale.formulation, "status": "completed",
         "duration": 20.0, "dt": 0.01}))
    (stale.run_dir / "metrics.json").write_text("{}")
    log = tmp_path / "calls.log"
    rows = run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv"), inline=True,
                     progress=False, command="cmd")
    assert [c["key"][2] for c in calls(log)] == [stale.run_dir.name]
    rec = next(r for r in rows if r["formulation"] == done.formulation)
    assert rec["status"] == "tip_over" and rec["wall_time"] == "3.5"
    assert float(rec["fraction_completed"]) == 0.75  # 150 of round(2.0 / 0.01) steps
    assert rec["path_error_max_m"] == "0.02"


def test_locked_results_dir_and_bad_results_csv(tmp_path: Path) -> None:
    cfg = load_bench(write_bench(tmp_path, scenarios=["short_bump"]))
    cfg.out.mkdir(parents=True)
    fake = FakeRun(tmp_path / "calls.log", cfg.out / "results.csv")
    with exclusive_lock(cfg.out), pytest.raises(HybridQPError, match="another"):
        run_bench(cfg, run_fn=fake, inline=True, progress=False)
    (cfg.out / "results.csv").write_text("scenario,formulation,repeat,status\na,b,x,ok\n")
    with pytest.raises(ScenarioError) as ei:
        run_bench(cfg, run_fn=fake, inline=True, progress=False)
    assert ei.value.field == "line 2, repeat"
    (cfg.out / "results.csv").write_text("scenario,formulation\na,b\n")
    with pytest.raises(ScenarioError, match="missing column"):
        read_results(cfg.out / "results.csv")
    assert not (tmp_path / "calls.log").exists()


# --------------------------------------------------- bench/report.py, machine.py, cli.py
def test_summary_contents(tmp_path: Path) -> None:
    cfg = load_bench(write_bench(tmp_path))
    run_bench(cfg, run_fn=FakeRun(tmp_path / "c.log", cfg.out / "results.csv"), inline=True,
              progress=False, command="hybrid-qp bench x.toml --jobs 1")
    md = (cfg.out / "summary.md").read_text()
    assert md.startswith("# Bench `t`\n")
    assert "Command: `hybrid-qp bench x.toml --jobs 1`" in md
    m = bench.machine_info()
    for k in ("cpu", "cores", "python", "numpy", "pin", "casadi", "qpsolvers"):
        assert m[k] and m[k] != "n/a"
        assert m[k] in md
    assert m["cpu"] != "unknown" or not Path("/proc/cpuinfo").exists()
    if (REPO / ".git").exists():  # the checkout holding hybrid_qp, found from bench/
        assert m["commit"] and f"hybrid_qp {m['hybrid_qp']} ({m['commit']})." in md
    lines = [ln for ln in md.splitlines() if ln.startswith("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    assert head == ["scenario", "formulation", "status", "validity violations",
                    "fraction completed", "path covered",
                    "max path error [cm]", "RMS path error [cm]", "max roll / pitch [deg]",
                    "min tip-over margin", "max penetration / hover [mm]",
                    "max body jump [mm] / [deg]", "limit violations",
                    "solver failures / fallbacks",
                    "time in walking [s]", "mean cycle [s]", "step time median / p99 [us]",
                    "real-time factor"]
    assert len(lines) == 2 + 4
    # paper_circle / qp_qpsolvers_daqp: i = 12 in fake_metrics
    cells = [c.strip() for c in lines[-1].strip("|").split("|")]
    assert cells == ["paper_circle", "qp_qpsolvers_daqp", "completed", "-", "n/a", "n/a",
                     f"{1.23 * 12:.2f}", f"{0.4 * 12:.2f}", "18.00 / 0.25",
                     f"{0.1 / 12:.3f}", "n/a", "n/a", "12", "24 / 12", "3.2", "n/a",
                     "250 / 1500", "4.00"]


def test_results_md_splice_idempotent(tmp_path: Path) -> None:
    p = tmp_path / "RESULTS.md"
    splice_results_md(p, "a", "Section A", "| x |\n")
    text1 = p.read_text()
    assert text1.startswith("# hybrid_qp benchmark results\n")
    assert "<!-- bench:a:start -->\n### Section A\n\n| x |\n<!-- bench:a:end -->" in text1
    splice_results_md(p, "a", "Section A", "| x |\n")
    assert p.read_text() == text1
    p.write_text("# Mine\n\nintro kept\n\n" + text1.split("\n\n", 2)[2] + "\ntail kept\n")
    splice_results_md(p, "b", "Section B", "| b |")
    splice_results_md(p, "a", "Section A", "| y |")
    t = p.read_text()
    assert t.startswith("# Mine\n\nintro kept\n") and "tail kept\n" in t
    assert "| y |" in t and "| x |" not in t and t.index("bench:a:end") < t.index("tail kept")
    assert t.count("bench:b:start") == 1 and t.index("bench:b:start") > t.index("tail kept")
    again = p.read_text()
    splice_results_md(p, "a", "Section A", "| y |")
    splice_results_md(p, "b", "Section B", "| b |")
    assert p.read_text() == again
    p.write_text(again.replace("<!-- bench:a:end -->", ""))
    with pytest.raises(ScenarioError, match="found 1 start and 0 end"):
        splice_results_md(p, "a", "Section A", "| z |")


def test_bench_splices_results_md_when_complete(tmp_path: Path) -> None:
    bench_file = write_bench(tmp_path, scenarios=["short_bump"],
                             extra='results_md = "R.md"\nsection = "Short one"\n')
    cfg = load_bench(bench_file)
    log = tmp_path / "c.log"
    with pytest.raises(KeyboardInterrupt):
        run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv", interrupt_at=2),
                  inline=True, progress=False, command="cmd")
    assert not (tmp_path / "R.md").exists()  # a partial matrix is not published
    run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv"), inline=True,
              progress=False, command="cmd")
    t = (tmp_path / "R.md").read_text()
    assert "<!-- bench:t:start -->\n### Short one\n\nCommand: `cmd`" in t
    assert t.count("| short_bump |") == 2
    run_bench(cfg, run_fn=FakeRun(log, cfg.out / "results.csv"), inline=True,
              progress=False, command="cmd")
    assert (tmp_path / "R.md").read_text() == t


def test_cli_bench_exit_status(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                               capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    bench_file = write_bench(tmp_path, scenarios=["short_bump"])
    log = tmp_path / "c.log"
    out = tmp_path / "cli_out"

    def fake_default(scenario: str, formulation: str, out_dir: Path, *,
                     duration: float | None, progress: bool) -> FakeSummary:
        return FakeRun(log, out / "results.csv",
                       fail=[("short_bump", "qp_qpsolvers_daqp")])(
            scenario, formulation, out_dir, duration=duration, progress=progress)

    orig = bench_cli.run_bench
    monkeypatch.setattr(bench_cli, "run_bench",
                        lambda *a, **k: orig(*a, **k, run_fn=fake_default, inline=True))
    args = argparse.Namespace(config=str(bench_file), out=str(out), jobs=1, no_progress=True)
    assert bench.cli_bench(args) == 1
    assert "2 runs, 1 error(s)" in capsys.readouterr().out
    md = (out / "summary.md").read_text()
    assert f"Command: `hybrid-qp bench {bench_file} --out {out} --jobs 1 --no-progress`" in md


# --------------------------------------------------------------------------- end to end
def _wait_rows(proc: subprocess.Popen[bytes], results: Path, n: int, timeout: float) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if results.exists() and len(read_results(results)) >= n:
            return
        if proc.poll() is not None:
            raise AssertionError(f"bench ended early: {proc.communicate()}")
        time.sleep(0.05)
    raise AssertionError(f"no {n} row(s) in {results} after {timeout} s")


def test_sigterm_stops_the_bench_cleanly(tmp_path: Path) -> None:
    cfg = load_bench(write_bench(tmp_path))
    results = cfg.out / "results.csv"
    log = tmp_path / "calls.log"
    script = (
        "import sys\n"
        f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from pathlib import Path\n"
        "import test_bench\n"
        "from hybrid_qp.bench import matrix\n"
        f"matrix.default_run = test_bench.FakeRun(Path({str(log)!r}), Path({str(results)!r}),"
        " sleep=0.4)\n"
        "from hybrid_qp.cli import main\n"
        f"sys.exit(main(['bench', {cfg.source!r}, '--jobs', '1', '--no-progress']))\n")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    try:
        _wait_rows(proc, results, 1, 60)
        workers = _children(proc.pid)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130 and b"interrupted" in err
    n_rows = len(read_results(results))
    assert 1 <= n_rows < 4
    assert len(calls(log)) in (n_rows, n_rows + 1)  # at most the one running was cut
    md = (cfg.out / "summary.md").read_text()
    assert f"{n_rows} finished (0 error(s)), {4 - n_rows} pending" in md
    assert workers and _all_gone(workers, 10)  # terminated, not orphaned


def _all_gone(pids: list[int], timeout: float) -> bool:
    """True once none of ``pids`` is a live process (waits up to ``timeout`` [s])."""
    t0 = time.monotonic()
    while any(_alive(p) for p in pids):
        if time.monotonic() - t0 > timeout:
            return False
        time.sleep(0.1)
    return True


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_real_bench_killed_and_resumed(tmp_path: Path) -> None:
    bench_file = tmp_path / "e2e.toml"
    bench_file.write_text('name = "e2e"\nscenarios = ["short_bump"]\n'
                          'formulations = ["paper_pinv", "qp_qpsolvers_daqp"]\n'
                          'duration = 1.0\njobs = 1\nout = "out"\n')
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hybrid_qp.cli", "bench", str(bench_file), "--no-progress"]
    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    try:
        _wait_rows(proc, out / "results.csv", 1, 240)
        workers = _children(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    first = read_results(out / "results.csv")
    assert len(first) == 1 and first[0]["formulation"] == "paper_pinv"
    assert first[0]["status"] == "completed" and float(first[0]["fraction_completed"]) == 1.0
    done_dir = Path(first[0]["run_dir"])
    started = json.loads((done_dir / "run.json").read_text())["started"]
    mtime = (done_dir / "metrics.json").stat().st_mtime_ns
    # the orphaned worker notices that the bench is gone and exits by itself
    assert workers and _all_gone(workers, 10)
    res = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    rows = read_results(out / "results.csv")
    assert [(r["formulation"], r["status"]) for r in rows] == [
        ("paper_pinv", "completed"), ("qp_qpsolvers_daqp", "completed")]
    assert rows[0] == first[0]  # the finished run's row is untouched ...
    assert json.loads((done_dir / "run.json").read_text())["started"] == started
    assert (done_dir / "metrics.json").stat().st_mtime_ns == mtime  # ... and not rerun
    for r in rows:
        assert float(r["fraction_completed"]) == 1.0 and int(r["n_steps"]) == 100
        assert Path(r["run_dir"]).is_dir() and not Path(r["run_dir"] + ".partial").exists()
    assert "| short_bump | qp_qpsolvers_daqp | completed | - | 1.000 |" in \
        (out / "summary.md").read_text()
