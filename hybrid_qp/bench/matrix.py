"""Running the matrix: resume, recover, run what is pending, then write the summaries.

``run_bench`` holds the results directory's lock (:mod:`hybrid_qp.bench.lock`), reads
``results.csv``, skips every run whose ``(scenario, formulation, repeat)`` row exists,
records from their files the runs a killed bench finished without writing their row
(:func:`~hybrid_qp.bench.results.recover`), and runs the rest in worker processes
(:mod:`hybrid_qp.bench.pool`, the default engine), on a Ray cluster
(:mod:`hybrid_qp.bench.ray_engine`, ``engine="ray"``) or inline. So an interrupted matrix
loses no finished run and redoes none; delete a row to redo it. Only this (parent) process
writes ``results.csv``, ``errors/<run>.txt`` (the traceback of a run that raised),
``summary.md`` and, once the whole matrix has finished, the RESULTS.md splice.

Results directory::

    OUT/results.csv     one row per finished run
    OUT/summary.md      the Markdown table, the command and the machine
    OUT/runs/<scenario>-<formulation>-r<repeat>/    the run directories (sim/runner.py)
    OUT/errors/<scenario>-<formulation>-r<repeat>.txt   traceback of a run that raised
"""

from __future__ import annotations

import shlex
import sys
import threading
from dataclasses import replace
from pathlib import Path
from typing import Any

from hybrid_qp.atomic import write_text_atomic
from hybrid_qp.bench.config import BenchConfig, BenchRun
from hybrid_qp.bench.lock import LOCK_FILE, exclusive_lock
from hybrid_qp.bench.machine import machine_info
from hybrid_qp.bench.pool import RunFunction, execute, run_in_pool
from hybrid_qp.bench.report import SUMMARY_MD, report_body, splice_results_md, summary_markdown
from hybrid_qp.bench.results import (
    RESULTS_CSV,
    RunOutcome,
    matrix_rows,
    read_results,
    recover,
    result_row,
    row_key,
    write_results,
)
from hybrid_qp.exceptions import HybridQPError, OutputError
from hybrid_qp.output import check_output_path, own_names
from hybrid_qp.progress import ProgressBar

__all__ = ["ENGINES", "default_run", "run_bench"]

ENGINES = ("pool", "ray")
"""Where the runs go: local worker processes (default) or Ray tasks."""


def default_run(scenario: str, formulation: str, out_dir: Path, *, duration: float | None,
                progress: bool) -> Any:
    """The run function of a bench: :func:`hybrid_qp.experiment.run_experiment`.

    Imported on the first call, in the worker process that makes it.
    """
    from hybrid_qp.experiment import run_experiment

    # the bench owns its runs/ directory: a cell re-run after a kill replaces that cell's own
    # earlier run directory (the writer never removes anything it did not write)
    return run_experiment(scenario, formulation, out_dir, duration=duration, progress=progress,
                          force=True)


#: What a bench writes in its results directory (top level); anything else there is a user's.
_OWN_TOP = own_names((RESULTS_CSV, SUMMARY_MD, LOCK_FILE, "runs", "errors"),
                     (f".{RESULTS_CSV}.", f".{SUMMARY_MD}."))


def _results_dir(root: Path) -> Path:
    """The results directory, created, or an existing one holding only a bench's files.

    Raises:
        OutputError: a refused path (:func:`hybrid_qp.output.check_output_path`), a file, or
            a directory holding something a bench does not write (named).
    """
    action = "write bench results into"
    root = check_output_path(root, action)
    if root.is_symlink() or (root.exists() and not root.is_dir()):
        raise OutputError(root, action, "it exists and is not a directory")
    if root.exists():
        foreign = sorted(e.name for e in root.iterdir() if not _OWN_TOP(e.name))
        if foreign:
            raise OutputError(root, action, f"it holds {foreign[0]!r}, which a bench does not "
                                            "write; name a new directory")
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(root, action, exc.strerror or str(exc)) from None
    return root


def _check_overrides(csv_path: Path, rows: list[dict[str, str]], runs: list[BenchRun]) -> None:
    """A row resumed for a run must have been made with the run's overrides.

    A sweep variant is named by its varying values only, so editing a single-valued grid key
    keeps the names; without this check the old rows would be taken as done.

    Raises:
        HybridQPError: naming the row and both override sets.
    """
    want = {r.key: result_row(r, RunOutcome(status="", wall_time=0.0)).get("overrides", "")
            for r in runs}
    for row in rows:
        k = row_key(row)
        if k in want and row.get("overrides", "") != want[k]:
            raise HybridQPError(
                f"{csv_path}: the row of {k} was made with overrides "
                f"{row.get('overrides', '') or '(none)'!r}, the bench file now asks for "
                f"{want[k] or '(none)'!r}; delete that row (or the results) to redo it, or "
                "give a new --out")


def run_bench(config: BenchConfig, *, out: str | Path | None = None, jobs: int | None = None,
              progress: bool = True, run_fn: RunFunction | None = None, inline: bool = False,
              command: str | None = None, engine: str = "pool",
              address: str | None = None) -> list[dict[str, str]]:
    """Run (or resume) the matrix; write ``results.csv``, ``summary.md`` and RESULTS.md.

    Args:
        config: The bench.
        out: Results directory (default ``config.out``).
        jobs: Worker processes (default ``config.jobs``).
        progress: Progress bar on stderr.
        run_fn: The run function (default :func:`default_run`); a module-level function so
            that it pickles into the workers.
        inline: Run in this process, one after another, without a pool (debugging,
            profiling, tests).
        command: The command line quoted in summary.md (default: this process's argv).
        engine: ``"pool"`` (local worker processes, :mod:`hybrid_qp.bench.pool`) or
            ``"ray"`` (Ray tasks, :mod:`hybrid_qp.bench.ray_engine`); both record the same
            rows through the same ``record``.
        address: The Ray cluster to join (``engine="ray"`` only; None: a local one).

    Returns:
        The rows of the matrix, in matrix order (``status == "pending"`` for runs not
        finished, which happens only when the bench is interrupted).

    Raises:
        KeyboardInterrupt: re-raised after cancelling the pending runs, terminating the
            workers and writing summary.md of what finished (results.csv is always current).
        HybridQPError: the results directory is locked by another bench, or results.csv
            there is malformed.
    """
    root = _results_dir(Path(out) if out is not None else config.out)
    n_jobs = config.jobs if jobs is None else jobs
    if n_jobs < 1:
        raise HybridQPError(f"jobs must be >= 1, got {n_jobs}")
    if engine not in ENGINES:
        raise HybridQPError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if address is not None and engine != "ray":
        raise HybridQPError(f"address {address!r} is for engine 'ray', not {engine!r}")
    fn: RunFunction = run_fn if run_fn is not None else default_run
    cmd = command if command is not None else shlex.join(["hybrid-qp", *sys.argv[1:]])
    csv_path = root / RESULTS_CSV
    runs = config.runs(root)
    lock = threading.Lock()
    with exclusive_lock(root):
        rows = read_results(csv_path)
        _check_overrides(csv_path, rows, runs)
        done = {row_key(r) for r in rows}
        bar = ProgressBar(len(runs), progress, config.name,
                          start=sum(r.key in done for r in runs))
        errors = 0

        def show(last: str = "") -> None:
            n_done = sum(r.key in done for r in runs)
            bar.update(n_done - 1, f"{n_done}/{len(runs)} runs ({errors} err) {last[:40]:<40}")

        def record(run: BenchRun, outcome: RunOutcome) -> None:
            nonlocal errors
            with lock:  # only this (parent) process writes results.csv
                log = None
                if outcome.traceback:
                    log = root / "errors" / f"{run.run_dir.name}.txt"
                    log.parent.mkdir(exist_ok=True)
                    write_text_atomic(log, outcome.traceback)
                rows.append(result_row(run, outcome, log))
                done.add(run.key)
                write_results(csv_path, rows)
                if outcome.status.startswith("error"):
                    errors += 1
                show(f"{run.scenario}/{run.formulation}: {outcome.status}")

        pending = []
        for r in runs:
            if r.key in done:
                continue
            rec = recover(r)
            if rec is not None:
                record(r, rec)
            else:
                pending.append(r)
        show()
        interrupted = False
        try:
            if inline:
                for r in pending:
                    record(r, execute(r, fn))
            elif pending and engine == "ray":
                from hybrid_qp.bench.ray_engine import run_on_ray  # ray: imported lazily

                run_on_ray(pending, n_jobs, fn, record, address=address)
            elif pending:
                run_in_pool(pending, n_jobs, fn, record)
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            cfg_here = replace(config, out=root)
            ordered, n_pending = matrix_rows(cfg_here, rows)
            machine = machine_info()
            write_text_atomic(root / SUMMARY_MD, summary_markdown(cfg_here, rows, cmd,
                                                                   machine))
            if config.results_md is not None and n_pending == 0 and not interrupted:
                splice_results_md(config.results_md, config.name, config.section,
                                  report_body(cfg_here, ordered, cmd, machine, 0))
    return ordered
