"""Writing a run directory: :class:`RunWriter` (``run.json`` as it changes, rows as they come).

The directory is built in ``<out>.partial/`` and renamed to ``<out>/`` by
:meth:`RunWriter.close`, so a finished directory is always complete; an interrupted or
failed run leaves ``<out>.partial/`` with a readable time series and ``run.json`` with its
status. JSON is written atomically.

Rows are kept as lists of values and written in chunks (:data:`CHUNK_ROWS` rows, or what has
come in :data:`FLUSH_PERIOD` seconds, whichever is first), one printf-style format per row:
the same bytes as the ``csv`` module writing each value formatted on its own, for a
fraction of the time. :meth:`RunWriter.close`, :meth:`RunWriter.abort` and the context
manager's exit write the rows still pending, so an interrupted or failed run keeps every
row appended before it stopped; a killed process loses at most the last chunk (about
:data:`FLUSH_PERIOD` seconds).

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
import operator
import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import numpy as np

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

__all__ = ["RunWriter", "CHUNK_ROWS", "FLUSH_PERIOD", "RUN_MARKER", "RUN_FORMAT",
           "is_run_directory"]

FLUSH_PERIOD = 1.0  # [s] of wall time between flushes of the time series (at most, about)
CHUNK_ROWS = 500  # rows formatted and written at once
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


_PRINTF_SPEC = re.compile(r"[-+ #0]*[0-9]*(\.[0-9]+)?[eEfFgG]")


def _quoted(s: str) -> str:
    """``s`` as the ``csv`` module's default (excel, ``QUOTE_MINIMAL``) dialect writes it."""
    if '"' in s:
        return '"' + s.replace('"', '""') + '"'
    if "," in s or "\r" in s or "\n" in s:
        return '"' + s + '"'
    return s


def _listed(v: Any, n: int) -> list[Any]:
    """``v`` (an array or a sequence of at least ``n`` items) as a list of its items."""
    lst = v.tolist() if isinstance(v, np.ndarray) else list(v)
    if len(lst) < n:
        raise IndexError(f"expected {n} values, got {len(lst)}")
    return lst


def _vector_getter(n: int, comps: tuple[int, ...]) -> Callable[[Any], list[Any]]:
    """A function of a vector field's value that lists its columns' values.

    ``n > 0`` items (joints, legs or arms): ``v[i]`` for ``i < n`` when ``comps`` is empty
    (``None`` -> NaN: not measured), else ``v[i][c]`` for ``i < n``, ``c`` in ``comps``;
    ``n == 0``: a plain vector, ``v[c]`` for ``c`` in ``comps``.
    """
    if not n:
        return lambda v: [lst[c] for lst in (_listed(v, 0),) for c in comps]
    if not comps:
        nans = [math.nan] * n
        return lambda v: nans if v is None else _listed(v, n)[:n]
    k = len(comps)
    leading = comps == tuple(range(k))  # the first k components: a slice of each item

    def get(v: Any) -> list[Any]:
        if leading and isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[1] >= k:
            return _listed(v[:n, :k].ravel(), n * k)
        out: list[Any] = []
        for item in _listed(v, n)[:n]:
            row = _listed(item, k)
            out += row[:k] if leading else [row[c] for c in comps]
        return out
    return get


class _RowFormat:
    """How a :class:`StepRecord` becomes a line of ``timeseries.csv``.

    :meth:`values` lists a record's values in a fixed *gather order* (the scalar fields,
    the text fields, then each vector field's columns); :meth:`lines` puts rows of them in
    file order and renders them with one printf-style format per row, the same text as the
    columns' ``format`` specs (``.17g`` when ``precise``), ``str(int(v))`` for ints and
    bools, and the ``csv`` module's quoting for text.
    """

    def __init__(self, cols: list[tuple[Column, str, int | None]], precise: bool) -> None:
        scalars: list[str] = []
        texts: list[str] = []
        vectors: dict[str, tuple[int, list[int]]] = {}  # field -> (items, components)
        for c, _, i in cols:
            if c.kind == "str":
                texts.append(c.field)
            elif not c.per and c.index is None:
                scalars.append(c.field)
            else:
                n, comps = vectors.setdefault(c.field, (0, []))
                if c.index is not None and c.index not in comps:
                    comps.append(c.index)
                vectors[c.field] = (max(n, (i or 0) + 1), comps)
        where: dict[tuple[str, int, int | None], int] = {}
        for k, f in enumerate(scalars):
            where[(f, 0, None)] = k
        for k, f in enumerate(texts):
            where[(f, 0, None)] = len(scalars) + k
        pos = len(scalars) + len(texts)
        self._vectors = []
        for f, (n, comps) in vectors.items():
            per = any(c.per for c, _, _ in cols if c.field == f)
            for i in range(n):
                for c in (comps or [None]):
                    where[(f, i, c)] = pos
                    pos += 1
            self._vectors.append(_vector_getter(n if per else 0, tuple(comps)))
        self._scalars = operator.attrgetter(*scalars) if scalars else (lambda r: ())
        self._texts = operator.attrgetter(*texts) if texts else (lambda r: ())
        self._vector_fields = operator.attrgetter(*vectors) if vectors else (lambda r: ())
        self._n_scalars, self._n_texts, self._n_vectors = len(scalars), len(texts), len(vectors)
        order = [where[(c.field, i or 0, c.index)] for c, _, i in cols]
        self._in_file_order = operator.itemgetter(*order) if len(order) > 1 else \
            (lambda v: (v[order[0]],))
        self._format = ",".join(_printf(c, precise) for c, _, _ in cols) + "\r\n"

    def values(self, r: StepRecord) -> list[Any]:
        """The record's values in gather order (text already quoted for the CSV)."""
        out = _as_list(self._scalars(r), self._n_scalars)
        out += [_quoted(str(s or "")) for s in _as_list(self._texts(r), self._n_texts)]
        for get, v in zip(self._vectors, _as_list(self._vector_fields(r), self._n_vectors)):
            out += get(v)
        return out

    def lines(self, rows: list[list[Any]]) -> str:
        """The CSV lines (CRLF-terminated, as ``csv.writer``) of rows of :meth:`values`."""
        fmt, order = self._format, self._in_file_order
        return "".join([fmt % order(v) for v in rows])


def _as_list(values: Any, n: int) -> list[Any]:
    """An ``attrgetter``'s result as a list (it returns the value itself for one name)."""
    return [values] if n == 1 else list(values)


def _printf(c: Column, precise: bool) -> str:
    """The printf-style format of column ``c``'s text (``format(float(v), c.fmt)``)."""
    if c.kind == "float":
        spec = ".17g" if precise else c.fmt
        if not _PRINTF_SPEC.fullmatch(spec):
            raise ValueError(f"column {c.name}: format {spec!r} has no printf equivalent")
        return "%" + spec
    return "%d" if c.kind in ("int", "bool") else "%s"


class RunWriter:
    """Writes one run directory: ``run.json`` as it changes, the time series in chunks.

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
            self._format = _RowFormat(cols, precise)
            self.write_info(info)
            self._fh: IO[str] | None = open(self.partial_dir / TIMESERIES_CSV, "w",
                                            newline="")
            csv.writer(self._fh).writerow([name for _, name, _ in cols])
            self._fh.flush()
        except OSError as exc:
            self._lock.release()
            raise OutputError(self.partial_dir, "write the run directory",
                              exc.strerror or str(exc)) from None
        self._pending: list[list[Any]] = []  # rows appended, not yet written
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
        """Add one row; rows are written (and the file flushed) in chunks of
        :data:`CHUNK_ROWS`, at least about every :data:`FLUSH_PERIOD` seconds, and by
        :meth:`close`, :meth:`abort` and the context manager's exit."""
        assert self._fh is not None, "append after close"
        self._pending.append(self._format.values(record))
        self.rows += 1
        if len(self._pending) >= CHUNK_ROWS or \
                time.perf_counter() - self._last_flush > FLUSH_PERIOD:
            self._write_pending()

    def _write_pending(self) -> None:
        """Write the pending rows and flush the file.

        Rows stay pending until their text is made (an interrupt while formatting leaves
        them to the exit's or :meth:`abort`'s write); a failed write is not retried, which
        could write rows twice."""
        assert self._fh is not None
        text = self._format.lines(self._pending)
        self._pending.clear()
        self._fh.write(text)
        self._fh.flush()
        self._last_flush = time.perf_counter()

    def _close_csv(self) -> None:
        if self._fh is not None:
            try:
                self._write_pending()
            finally:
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
