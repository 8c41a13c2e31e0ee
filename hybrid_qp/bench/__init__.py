"""``hybrid-qp bench``: a resumable scenario x formulation (x repeat) matrix of closed-loop runs.

One concept per module, upstream first:

- :mod:`~hybrid_qp.bench.sweep`: the ``[[sweep]]`` syntax: grids of dotted scenario and
  formulation overrides, their variants and names.
- :mod:`~hybrid_qp.bench.config`: the bench file -> :class:`BenchConfig`, its cells
  :class:`BenchRun` and their run directories.
- :mod:`~hybrid_qp.bench.results`: ``results.csv`` (columns, rows, atomic rewrite, reading
  it back) and the recovery of runs a killed bench finished without writing their row.
- :mod:`~hybrid_qp.bench.machine`: platform, CPU, package versions, commit.
- :mod:`~hybrid_qp.bench.report`: the Markdown table, ``summary.md``, the RESULTS.md splice.
- :mod:`~hybrid_qp.bench.lock`: one bench at a time per results directory.
- :mod:`~hybrid_qp.bench.pool`: the spawned worker processes, dying workers, Ctrl-C; and
  ``execute``, the one run body of both engines.
- :mod:`~hybrid_qp.bench.ray_engine`: the same runs as Ray tasks (``--engine ray``; ``ray``
  imported there only, on use).
- :mod:`~hybrid_qp.bench.matrix`: :func:`run_bench`, which runs or resumes the matrix.
- :mod:`~hybrid_qp.bench.cli`: :func:`cli_bench`, the ``hybrid-qp bench`` command.

Each run is :func:`hybrid_qp.experiment.run_experiment` (the closed loop, then its metrics)
in a worker process or a Ray task; the parent alone writes the results directory's files.
"""

from hybrid_qp.bench.cli import cli_bench
from hybrid_qp.bench.config import BenchConfig, BenchRun, load_bench, parse_bench
from hybrid_qp.bench.machine import machine_info
from hybrid_qp.bench.matrix import run_bench
from hybrid_qp.bench.pool import RunFunction
from hybrid_qp.bench.report import (
    SUMMARY_MD,
    results_table,
    splice_results_md,
    summary_markdown,
)
from hybrid_qp.bench.results import (
    FIXED_COLUMNS,
    RESULTS_CSV,
    RunOutcome,
    flatten_metrics,
    read_results,
    write_results,
)

__all__ = [
    "BenchConfig",
    "BenchRun",
    "RunOutcome",
    "RunFunction",
    "RESULTS_CSV",
    "SUMMARY_MD",
    "FIXED_COLUMNS",
    "load_bench",
    "parse_bench",
    "run_bench",
    "cli_bench",
    "read_results",
    "write_results",
    "flatten_metrics",
    "results_table",
    "summary_markdown",
    "splice_results_md",
    "machine_info",
]
