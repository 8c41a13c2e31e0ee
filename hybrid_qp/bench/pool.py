"""The worker processes: one run per task, a dying worker isolated, Ctrl-C or a kill clean.

Process model: one :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn``
start method (no state inherited from the parent: safe with CasADi/Pinocchio and threads);
the worker calls the bench's run function (by default
:func:`hybrid_qp.experiment.run_experiment`: the closed loop, then its metrics). Workers
ignore SIGINT (Ctrl-C interrupts the parent, which terminates them) and exit by themselves
when the parent disappears (``kill -9``), so no orphan keeps writing into a run directory
that a restarted bench will redo.

A run that raises becomes an outcome with status ``error:<ExceptionType>: <message>`` and
its traceback; a worker process that dies (segfault, out of memory) breaks the pool: the
runs it held are then retried one at a time in a fresh single-worker pool, and the one that
kills its worker again is recorded as ``error:WorkerDied: ...``. The matrix itself never
crashes on a run. Only the parent process records outcomes (``record``).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Protocol

from hybrid_qp.bench.config import BenchRun
from hybrid_qp.bench.results import RunOutcome, error_status
from hybrid_qp.bench.sweep import load_variant

__all__ = ["WORKER_DIED", "Record", "RunFunction", "execute", "run_in_pool"]

#: Status of a run whose worker process died twice (in the shared pool, then alone).
WORKER_DIED = ("error:WorkerDied: the worker process died during the run (killed, crashed "
               "or out of memory)")

#: ``record(run, outcome)``: called in the parent process for every finished run.
Record = Callable[[BenchRun, RunOutcome], None]


class RunFunction(Protocol):
    """``run(scenario, formulation, out_dir, *, duration, progress)`` (as run_experiment's).

    ``scenario``/``formulation`` are file paths, or for a sweep cell the loaded
    :class:`~hybrid_qp.sim.scenario.Scenario` / ``FormulationConfig`` variant.

    Must be picklable (a module-level function) to run in a worker process; it returns an
    object with ``status`` (str), ``wall_time`` [s], ``steps`` (int) and ``metrics`` (dict).
    """

    def __call__(self, scenario: str, formulation: str, out_dir: Path, *,
                 duration: float | None, progress: bool) -> Any: ...


def execute(run: BenchRun, run_fn: RunFunction) -> RunOutcome:
    """Worker body: one run; an exception becomes an ``error:`` outcome.

    The run function gets the cell's files, or for a sweep cell
    (:mod:`hybrid_qp.bench.sweep`) the variant built from them here, in the worker.
    This is the one body of both engines (this pool and :mod:`hybrid_qp.bench.ray_engine`).
    """
    t0 = time.perf_counter()
    try:
        scenario: Any = run.scenario_file
        formulation: Any = run.formulation_file
        if run.scenario_overrides:
            scenario = load_variant("scenario", scenario, run.scenario_overrides, run.scenario)
        if run.formulation_overrides:
            formulation = load_variant("formulation", formulation, run.formulation_overrides,
                                       run.formulation)
        res = run_fn(scenario, formulation, run.run_dir, duration=run.duration,
                     progress=False)
    except Exception as exc:  # any failure of one run is that run's row, never the matrix's
        return RunOutcome(status=error_status(exc), wall_time=time.perf_counter() - t0,
                          traceback=traceback.format_exc())
    steps = getattr(res, "steps", None)
    return RunOutcome(status=str(res.status), wall_time=float(res.wall_time),
                      steps=int(steps) if steps is not None else None,
                      metrics=dict(res.metrics or {}))


def _watch_parent(parent_pid: int) -> None:
    while True:
        if os.getppid() != parent_pid:
            os._exit(3)  # the bench was killed: do not keep writing into its run directory
        time.sleep(0.5)


def _worker_init(parent_pid: int) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True,
                     name="hybrid_qp-bench-parent-watch").start()


def _abort(ex: ProcessPoolExecutor) -> None:
    """Cancel pending runs and terminate running workers (their runs stay unrecorded)."""
    procs = list((getattr(ex, "_processes", None) or {}).values())
    ex.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5.0)
        if p.is_alive():
            p.kill()
            p.join(timeout=5.0)


def _pool(jobs: int) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_worker_init, initargs=(os.getpid(),))


def _run_batch(runs: Sequence[BenchRun], jobs: int, run_fn: RunFunction,
               record: Record) -> list[BenchRun]:
    """Run ``runs`` in one pool; returns the runs lost to a broken pool (not recorded)."""
    broken: list[BenchRun] = []
    ex = _pool(jobs)
    try:
        futs: dict[Future[RunOutcome], BenchRun] = {
            ex.submit(execute, r, run_fn): r for r in runs}
        for fut in as_completed(futs):
            r = futs[fut]
            try:
                outcome = fut.result()
            except BrokenProcessPool:
                broken.append(r)
                continue
            except Exception as exc:  # e.g. an unpicklable result: still that run's row
                outcome = RunOutcome(status=error_status(exc), wall_time=float("nan"))
            record(r, outcome)
    except BaseException:
        _abort(ex)
        raise
    ex.shutdown(wait=True)
    order = {r.key: i for i, r in enumerate(runs)}
    return sorted(broken, key=lambda r: order[r.key])


def run_in_pool(runs: Sequence[BenchRun], jobs: int, run_fn: RunFunction,
                record: Record) -> None:
    """Run ``runs`` (at least one) in up to ``jobs`` workers, recording every outcome.

    The runs of a broken pool are retried alone; one that breaks its pool again is recorded
    with status :data:`WORKER_DIED`.

    Raises:
        KeyboardInterrupt: after cancelling the pending runs and terminating the workers
            (the runs they held stay unrecorded).
    """
    broken = _run_batch(runs, min(jobs, len(runs)), run_fn, record)
    for r in broken:  # isolate: who killed the pool?
        lost = _run_batch([r], 1, run_fn, record)
        if lost:
            record(r, RunOutcome(status=WORKER_DIED, wall_time=float("nan")))
