"""The Ray engine: the bench's runs as Ray tasks, on a local or a remote Ray cluster.

``hybrid-qp bench FILE --engine ray [--address ADDR]``. Without an address, ``ray.init``
starts a local cluster of ``jobs`` CPUs for this bench (and stops it at the end); with one
(``auto``, ``ray://host:10001``, ``host:6379``) it joins that cluster, whose CPUs then set how
many runs go at once (each run asks for one CPU). When Ray is already initialised in this
process (a test, a notebook) that session is used and left running.

Each run is one task calling :func:`hybrid_qp.bench.pool.execute` (the same body as the
process pool's, so the same outcome and the same row: :func:`hybrid_qp.bench.results.result_row`
in the parent). A run that raises is an ``error:`` outcome inside the task, never a Ray
error. A worker process that dies mid-run (killed, segfault, out of memory) makes Ray run
the task again (``max_retries`` = :data:`RETRIES`, as the process pool retries a run once
alone); one that dies on every attempt is recorded with status
:data:`~hybrid_qp.bench.pool.WORKER_DIED`, and any other Ray failure of a task (node lost,
unschedulable...) as ``error:<RayErrorType>: ...``. Only this (parent) process records
outcomes, as they finish; Ctrl-C (and SIGTERM, kept as the bench's clean stop over
the handler ``ray.init`` installs) cancels the pending tasks (their runs stay unrecorded,
so a resumed bench runs them). A local cluster's workers run at normal priority
(``worker_niceness = 0``, not Ray's 15), as the process pool's do. Nodes of a remote
cluster need hybrid_qp installed and the bench's scenario and formulation files at the same
paths.

``ray`` is imported only here, on the first call: the package imports without it
(``pip install "hybrid_qp[ray]"``).
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Sequence
from typing import Any

from hybrid_qp.bench.config import BenchRun
from hybrid_qp.bench.pool import WORKER_DIED, Record, RunFunction, execute
from hybrid_qp.bench.results import RunOutcome, error_status
from hybrid_qp.exceptions import HybridQPError

__all__ = ["RETRIES", "run_on_ray"]

RETRIES = 1
"""Times Ray re-runs a task whose worker process died (``max_retries``)."""

_OBJECT_STORE_BYTES = 100 * 1024 * 1024
"""Object store of a local cluster [bytes]: outcomes are small (metrics dicts)."""


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        raise HybridQPError("--engine ray needs Ray: pip install 'hybrid_qp[ray]' (or "
                            "pip install ray)") from None
    return ray


def run_on_ray(runs: Sequence[BenchRun], jobs: int, run_fn: RunFunction, record: Record, *,
               address: str | None = None) -> None:
    """Run ``runs`` as Ray tasks, recording every outcome as it finishes.

    Args:
        runs: The pending runs.
        jobs: CPUs of the local cluster started when Ray is not initialised and no
            ``address`` is given (ignored otherwise).
        run_fn: The run function (picklable, importable on the workers).
        record: Called here, in the parent, once per run.
        address: A Ray cluster to join (``ray.init(address=...)``), or None.

    Raises:
        HybridQPError: Ray is not installed, or ``ray.init`` failed (its message quoted).
        KeyboardInterrupt: after cancelling the pending tasks.
    """
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                  "configure_logging": False}
        if address is None and not os.environ.get("RAY_ADDRESS"):
            # Ray's default worker niceness (15) lets every other process of a shared
            # machine go first; the process pool's workers run at the bench's own priority
            kwargs.update(num_cpus=jobs, object_store_memory=_OBJECT_STORE_BYTES,
                          _system_config={"worker_niceness": 0})
            # local workers see the modules the driver sees (a checkout, a test module)
            pp = os.pathsep.join(p for p in [os.getcwd(), os.environ.get("PYTHONPATH", "")]
                                 if p)
            kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": pp}}
        main = threading.current_thread() is threading.main_thread()
        term = signal.getsignal(signal.SIGTERM) if main else None
        try:
            ray.init(address=address, **kwargs)
            if main and term is not None:
                # ray.init installs its own SIGTERM handler (abort); keep the bench's (a
                # clean stop, as Ctrl-C: hybrid_qp.bench.cli)
                signal.signal(signal.SIGTERM, term)
        except Exception as exc:  # noqa: BLE001 - any Ray start failure is one clear error
            where = f"the Ray cluster at {address!r}" if address else "a local Ray cluster"
            raise HybridQPError(f"cannot start or join {where}: {type(exc).__name__}: "
                                f"{' '.join(str(exc).split())}") from None
        started = True
    waiting: list[Any] = []
    try:
        task = ray.remote(num_cpus=1, max_retries=RETRIES, retry_exceptions=False)(execute)
        refs = {task.remote(r, run_fn): r for r in runs}
        waiting = list(refs)
        while waiting:
            ready, waiting = ray.wait(waiting, num_returns=1)
            for ref in ready:
                record(refs[ref], _outcome(ray, ref))
    except BaseException:
        for ref in waiting:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def _outcome(ray: Any, ref: Any) -> RunOutcome:
    """The task's outcome, or the error outcome of a task Ray could not finish."""
    try:
        out = ray.get(ref)
    except ray.exceptions.WorkerCrashedError:
        return RunOutcome(status=WORKER_DIED, wall_time=float("nan"))
    except ray.exceptions.RayError as exc:
        cause = getattr(exc, "cause", None)
        return RunOutcome(status=error_status(cause if isinstance(cause, BaseException)
                                              else exc), wall_time=float("nan"))
    if not isinstance(out, RunOutcome):  # execute always returns one; be explicit if not
        return RunOutcome(status=f"error:TypeError: the task returned {type(out).__name__}",
                          wall_time=float("nan"))
    return out
