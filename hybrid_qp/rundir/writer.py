"""Writing a run directory: :class:`RunWriter` (``run.json`` as it changes, rows as they come).

The directory is built in ``<out>.partial/`` and renamed to ``<out>/`` by
:meth:`RunWriter.close`, so a finished directory is always complete; an interrupted or
failed run leaves ``<out>.partial/`` with a readable time series (flushed about every
:data:`FLUSH_PERIOD` seconds) and ``run.json`` with its status. JSON is written atomically.

Output safety (the rules of :mod:`hybrid_qp.output`): ``out`` and ``out.partial``
may not exist, except as empty directories or as run directories of this program
(``run.json`` holding :data:`RUN_MARKER`) that the caller asks to replace with ``force``;
only the files a run writes are ever removed. The partial directory is locked while the
run writes it, so a second run into the same ``out`` is refused.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from hybrid_qp.atomic import write_json_atomic
from hybrid_qp.exceptions import OutputError
from hybrid_qp.output import (
    DirectoryLock,
    check_output_path,
    check_replaceable,
    made_by_us,
    own_names,
    remove_own_directory,
)
from hybrid_qp.rundir.columns import Column, RunHeader, StepRecord
from hybrid_qp.rundir.files import METRICS_JSON, PARTIAL_SUFFIX, RUN_JSON, TIMESERIES_CSV

__all__ = ["RunWriter", "FLUSH_PERIOD", "RUN_MARKER", "RUN_FORMAT", "is_run_directory"]

FLUSH_PERIOD = 1.0  # [s] of wall time between flushes of the time series
RUN_MARKER = "hybrid_qp_run"  # run.json key that marks a directory as a run of this program
RUN_FORMAT = 1  # its value: the run-directory format version
_LEGACY_KEYS = ("scenario", "formulation", "robot", "status")  # run.json before the marker

#: The entries a run directory may hold: what the writer and the metrics write (and the
#: temporary files of their atomic writes, left behind by a kill).
OWN_ENTRY = own_names((RUN_JSON, TIMESERIES_CSV, METRICS_JSON),
                      (f".{RUN_JSON}.", f".{METRICS_JSON}."))


def _is_run_json(p: Path) -> bool:
    obj = json.loads(p.read_text(encoding="utf-8"))
    return isinstance(obj, dict) and (RUN_MARKER in obj or all(k in obj for k in _LEGACY_KEYS))


def is_run_directory(path: str | Path) -> bool:
    """True when ``path`` is a run directory this program wrote (not a link)."""
    return made_by_us(Path(path), RUN_JSON, _is_run_json)


def _cell(c: Column, i: int | None, precise: bool) -> Callable[[StepRecord], str]:
    """A function that renders column ``c`` (joint/leg index ``i``) of a record as text."""
    if c.per:
        if c.index is None:
            def get(r: StepRecord) -> Any:
                v = getattr(r, c.field)
                return math.nan if v is None else v[i]  # None: not measured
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
                 precise: bool = False, force: bool = False) -> None:
        self.out_dir = check_output_path(out_dir, "write the run directory")
        self.partial_dir = self.out_dir.with_name(self.out_dir.name + PARTIAL_SUFFIX)
        self.force = force
        self._check_replaceable(self.out_dir, "an earlier run")
        self._lock = self._make_partial()
        try:
            self.header = header
            cols = header.expand()
            self._cells = [_cell(c, i, precise) for c, _, i in cols]
            self.write_info(info)
            self._fh: IO[str] | None = open(self.partial_dir / TIMESERIES_CSV, "w",
                                            newline="")
            self._csv = csv.writer(self._fh)
            self._csv.writerow([name for _, name, _ in cols])
        except OSError as exc:
            self._lock.release()
            raise OutputError(self.partial_dir, "write the run directory",
                              exc.strerror or str(exc)) from None
        self._last_flush = time.perf_counter()
        self.rows = 0

    def _check_replaceable(self, path: Path, what: str) -> bool:
        """Refuse an existing ``path`` unless it is a run directory that ``force`` replaces."""
        return check_replaceable(path, "write the run directory", ours=is_run_directory,
                                 own=OWN_ENTRY, force=self.force, kind="run directory",
                                 writer="run", what=what)

    def _make_partial(self) -> DirectoryLock:
        """Create and lock ``<out>.partial`` (replacing a stale one only with ``force``)."""
        action = "write the run directory"
        p = self.partial_dir
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise OutputError(p.parent, "create the parent of the run directory",
                              "a file of that name is in the way (not a directory)") from None
        except OSError as exc:
            raise OutputError(p.parent, "create the parent of the run directory",
                              exc.strerror or str(exc)) from None
        for _attempt in range(2):
            try:
                p.mkdir()
            except FileExistsError:
                if self._check_replaceable(p, "the partial files of an interrupted run"):
                    remove_own_directory(p, OWN_ENTRY, action)
                else:  # an empty directory
                    p.rmdir()
                continue
            except OSError as exc:
                raise OutputError(p, action, exc.strerror or str(exc)) from None
            lock = DirectoryLock(p, action)
            return lock
        raise OutputError(p, action, "another run created it at the same time")

    def write_info(self, info: dict[str, Any]) -> None:
        """Replace ``run.json`` (atomically), marked as a run of this program."""
        write_json_atomic(self.partial_dir / RUN_JSON, {RUN_MARKER: RUN_FORMAT, **info})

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
        """Close the time series, write ``info`` (``interrupted``, ``failed:...``), keep partial.

        Best effort: an OS error here (a full disk) does not hide the error that caused the
        abort; the lock is released in any case.
        """
        try:
            self._close_csv()
            self.write_info(info)
        except OSError:
            pass
        finally:
            self._lock.release()
        return self.partial_dir

    def close(self, info: dict[str, Any]) -> Path:
        """Close the time series, write the final ``info`` and publish the directory.

        Raises:
            OutputError: the final directory cannot be published (the run stays, complete,
                in the partial directory, which the message names).
        """
        try:
            self._close_csv()
            self.write_info(info)
            if self._check_replaceable(self.out_dir, "an earlier run"):
                remove_own_directory(self.out_dir, OWN_ENTRY, "replace the run directory")
            os.replace(self.partial_dir, self.out_dir)
        except OSError as exc:
            reason = exc.reason if isinstance(exc, OutputError) else exc.strerror or str(exc)
            raise OutputError(self.out_dir, "publish the run directory",
                              f"{reason}; the run is kept in {self.partial_dir}") from None
        finally:
            self._lock.release()
        return self.out_dir

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self._close_csv()
        except OSError:
            pass
