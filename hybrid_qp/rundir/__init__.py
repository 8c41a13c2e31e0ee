"""The run directory, its one owner: the columns (declared once), writing and reading.

A run directory holds::

    RUN_DIR/
      run.json          scenario, formulation, robot, dt, duration, status, path, ... (JSON)
      timeseries.csv    one row per control step, header line first
      metrics.json      written by the caller after the run (:mod:`hybrid_qp.metrics`)

:class:`RunWriter` builds it in ``<out>.partial/`` and renames it to ``<out>/`` when the run
ends, so a finished directory is always complete; an interrupted run leaves
``<out>.partial/`` with a readable time series (rows written in chunks, at least about every
second, and the pending ones when the run stops) and ``run.json``
saying ``interrupted``.

Files: ``files`` (names), ``columns`` (the declaration), ``writer`` (:class:`RunWriter`),
``reader`` (:func:`load_run`). The writer follows :mod:`hybrid_qp.output` (a run never
deletes or overwrites anything it did not write).

**Columns.** :data:`COLUMNS` declares every column once, in file order, with its kind,
format, unit and meaning; ``python -m hybrid_qp.rundir`` prints them as a table. Per-joint
columns (``q:{joint}``) repeat for every joint of ``KinematicsModel.joint_names``; a run of
consecutive per-leg columns (``contact:{leg}`` ... ``des_y:{leg}``) repeats, as one block,
for every leg. A new column is one :class:`Column` line plus the :class:`StepRecord` field
it reads; :func:`load_run` parses it by its kind into :attr:`RunData.extra` unless
:class:`RunData` names it.

**Rows.** Row ``k`` is one control step: ``t[k]`` is the **end** of its control interval
``(t[k] - dt, t[k]]``, the state columns are the state reached at ``t[k]``, and ``mode``,
``phase``, ``status``, timing... describe the step taken over that interval (the runner's
first row is ``t = dt``; the initial state at ``t = 0`` is not logged). Time spent in a mode
is the sum of its rows' interval lengths. A run that was killed may end in a half-written
line: :func:`load_run` drops an incomplete **last** line and records it in
:attr:`RunData.truncated`; any other malformed line is an error.

Units are SI and radians.
"""

from __future__ import annotations

from hybrid_qp.rundir.columns import COLUMNS, Column, RunHeader, StepRecord, describe_columns
from hybrid_qp.rundir.files import METRICS_JSON, PARTIAL_SUFFIX, RUN_JSON, TIMESERIES_CSV
from hybrid_qp.rundir.reader import RunData, load_run, read_run_info
from hybrid_qp.rundir.writer import FLUSH_PERIOD, RUN_MARKER, RunWriter, is_run_directory

__all__ = [
    "Column",
    "COLUMNS",
    "RunHeader",
    "StepRecord",
    "RunWriter",
    "FLUSH_PERIOD",
    "RUN_MARKER",
    "is_run_directory",
    "RunData",
    "load_run",
    "read_run_info",
    "describe_columns",
    "RUN_JSON",
    "TIMESERIES_CSV",
    "METRICS_JSON",
    "PARTIAL_SUFFIX",
]
