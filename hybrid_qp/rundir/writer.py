"""Writing a run directory: :class:`RunWriter` (``run.json`` as it changes, rows as they come).

The directory is built in ``<out>.partial/`` and renamed to ``<out>/`` by
:meth:`RunWriter.close`, so a finished directory is always complete; an interrupted run
leaves ``<out>.partial/`` with a readable time series (flushed about every
:data:`FLUSH_PERIOD` seconds) and ``run.json`` with its status. JSON is written atomically.
"""

from __future__ import annotations

import csv
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from hybrid_qp.atomic import write_json_atomic
from hybrid_qp.rundir.columns import Column, RunHeader, StepRecord
from hybrid_qp.rundir.files import PARTIAL_SUFFIX, RUN_JSON, TIMESERIES_CSV

__all__ = ["RunWriter", "FLUSH_PERIOD"]

FLUSH_PERIOD = 1.0  # [s] of wall time between flushes of the time series


def _cell(c: Column, i: int | None, precise: bool) -> Callable[[StepRecord], str]:
    """A function that renders column ``c`` (joint/leg index ``i``) of a record as text."""
    if c.per:
        if c.index is None:
            def get(r: StepRecord) -> Any:
                return getattr(r, c.field)[i]
        else:
            def get(r: StepRecord) -> Any:
                return getattr(r, c.field)[i][c.index]
    elif c.index is not None:
        def get(r: StepRecord) -> Any:
            return getattr(r, c.field)[c.index]
    else:
        def get(r: StepRecord) -> Any:
            return getattr(r, c.field)
    if c.kind == "float":
        spec = ".17g" if precise else c.fmt
        return lambda r: format(float(get(r)), spec)
    if c.kind in ("int", "bool"):
        return lambda r: str(int(get(r)))
    return lambda r: str(get(r) or "")


class RunWriter:
    """Writes one run directory: ``run.json`` as it changes, the time series row by row.

    Built in ``<out_dir>.partial`` and renamed to ``out_dir`` by :meth:`close`;
    :meth:`abort` leaves the partial directory (with its status) in place. Use as a context
    manager or call :meth:`close` / :meth:`abort` yourself.

    Args:
        out_dir: The final run directory.
        header: Joints and legs the columns expand over.
        info: The first ``run.json`` (its ``status`` is usually ``"running"``).
        precise: Write floats in round-trip precision (17 significant digits) instead of
            the columns' formats, for exact replays (and tests of closed forms).
    """

    def __init__(self, out_dir: str | Path, header: RunHeader, info: dict[str, Any], *,
                 precise: bool = False) -> None:
        self.out_dir = Path(out_dir)
        self.partial_dir = self.out_dir.with_name(self.out_dir.name + PARTIAL_SUFFIX)
        if self.partial_dir.exists():
            shutil.rmtree(self.partial_dir)
        self.partial_dir.mkdir(parents=True)
        self.header = header
        cols = header.expand()
        self._cells = [_cell(c, i, precise) for c, _, i in cols]
        self.write_info(info)
        self._fh: IO[str] | None = open(self.partial_dir / TIMESERIES_CSV, "w", newline="")
        self._csv = csv.writer(self._fh)
        self._csv.writerow([name for _, name, _ in cols])
        self._last_flush = time.perf_counter()
        self.rows = 0

    def write_info(self, info: dict[str, Any]) -> None:
        """Replace ``run.json`` (atomically)."""
        write_json_atomic(self.partial_dir / RUN_JSON, info)

    def append(self, record: StepRecord) -> None:
        """Write one row; the file is flushed about every :data:`FLUSH_PERIOD` seconds."""
        assert self._fh is not None, "append after close"
        self._csv.writerow([cell(record) for cell in self._cells])
        self.rows += 1
        now = time.perf_counter()
        if now - self._last_flush > FLUSH_PERIOD:
            self._fh.flush()
            self._last_flush = now

    def _close_csv(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def abort(self, info: dict[str, Any]) -> Path:
        """Close the time series, write ``info`` (e.g. status ``interrupted``), keep partial."""
        self._close_csv()
        self.write_info(info)
        return self.partial_dir

    def close(self, info: dict[str, Any]) -> Path:
        """Close the time series, write the final ``info`` and publish the directory."""
        self._close_csv()
        self.write_info(info)
        if self.out_dir.exists():
            shutil.rmtree(self.out_dir)
        os.replace(self.partial_dir, self.out_dir)
        return self.out_dir

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self._close_csv()
