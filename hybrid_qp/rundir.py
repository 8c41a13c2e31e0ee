"""The run directory, its one owner: the columns (declared once), writing and reading.

A run directory holds::

    RUN_DIR/
      run.json          scenario, formulation, robot, dt, duration, status, path, ... (JSON)
      timeseries.csv    one row per control step, header line first
      metrics.json      written by the caller after the run (:mod:`hybrid_qp.metrics`)

:class:`RunWriter` builds it in ``<out>.partial/`` and renames it to ``<out>/`` when the run
ends, so a finished directory is always complete; an interrupted run leaves
``<out>.partial/`` with a readable time series (flushed about every second) and ``run.json``
saying ``interrupted``.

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

import csv
import io
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import IO, Any

import numpy as np

from hybrid_qp.atomic import write_json_atomic
from hybrid_qp.config import read_text
from hybrid_qp.exceptions import ConfigError

__all__ = [
    "Column",
    "COLUMNS",
    "RunHeader",
    "StepRecord",
    "RunWriter",
    "RunData",
    "load_run",
    "read_run_info",
    "describe_columns",
    "RUN_JSON",
    "TIMESERIES_CSV",
    "METRICS_JSON",
    "PARTIAL_SUFFIX",
]

RUN_JSON = "run.json"
TIMESERIES_CSV = "timeseries.csv"
METRICS_JSON = "metrics.json"
PARTIAL_SUFFIX = ".partial"
FLUSH_PERIOD = 1.0  # [s] of wall time between flushes of the time series


@dataclass(frozen=True)
class Column:
    """One ``timeseries.csv`` column.

    Attributes:
        name: CSV name; ``{joint}`` / ``{leg}`` in per-joint / per-leg columns.
        field: The :class:`StepRecord` attribute it is written from.
        kind: ``"float"``, ``"int"``, ``"bool"`` (written 1/0) or ``"str"``.
        unit: SI unit, ``"rad"``, ``"-"`` or ``""`` for text.
        doc: Meaning.
        fmt: Format spec of a float (e.g. ``".6f"``).
        index: Component of a vector field (``base[0]``), or None.
        per: ``""``, ``"joint"`` (field indexed by joint) or ``"leg"`` (indexed by leg).
        required: :func:`load_run` rejects a time series without it.
    """

    name: str
    field: str
    kind: str
    unit: str
    doc: str
    fmt: str = ""
    index: int | None = None
    per: str = ""
    required: bool = False


#: Every column, in file order (the one declaration of the format).
COLUMNS: tuple[Column, ...] = (
    Column("t", "t", "float", "s", "end of the row's control interval", ".4f", required=True),
    Column("mode", "mode", "str", "", "rolling | walking", required=True),
    Column("phase", "phase", "int", "", "-1 rolling; swing leg index 0..L-1; L all feet down",
           required=True),
    Column("base_x", "base", "float", "m", "body origin in the world", ".6f", 0, required=True),
    Column("base_y", "base", "float", "m", "body origin in the world", ".6f", 1, required=True),
    Column("base_z", "base", "float", "m", "body origin in the world", ".6f", 2, required=True),
    Column("roll", "rpy", "float", "rad", "body roll (Rz(yaw) Ry(pitch) Rx(roll))", ".6f", 0,
           required=True),
    Column("pitch", "rpy", "float", "rad", "body pitch", ".6f", 1, required=True),
    Column("yaw", "rpy", "float", "rad", "body yaw", ".6f", 2, required=True),
    Column("q:{joint}", "q", "float", "rad or m", "joint position (model.joint_names order)",
           ".6f", per="joint"),
    Column("contact:{leg}", "contact", "bool", "", "leg-end in stance", per="leg",
           required=True),
    Column("end_x:{leg}", "end", "float", "m", "world leg-end position", ".6f", 0, per="leg",
           required=True),
    Column("end_y:{leg}", "end", "float", "m", "world leg-end position", ".6f", 1, per="leg",
           required=True),
    Column("end_z:{leg}", "end", "float", "m", "world leg-end position", ".6f", 2, per="leg",
           required=True),
    Column("des_x:{leg}", "des", "float", "m", "desired point on the leg's circle", ".6f", 0,
           per="leg"),
    Column("des_y:{leg}", "des", "float", "m", "desired point on the leg's circle", ".6f", 1,
           per="leg"),
    Column("margin", "margin", "float", "-", "min lambda_i of the stance legs (14)", ".6f"),
    Column("Lambda_to", "Lambda_to", "float", "-", "1 - prod lambda_i (16)", ".6f"),
    Column("force_angle", "force_angle", "float", "N rad",
           "min beta_i, force-angle measure (Papadopoulos & Rey)", ".4f"),
    Column("status", "status", "str", "", "solver status of the step"),
    Column("solver", "solver", "str", "", "solver that produced the command"),
    Column("fallback", "fallback", "str", "", "name of the fallback used, empty if none"),
    Column("step_time", "step_time", "float", "s", "wall time of the control step", ".6e"),
    Column("solve_time", "solve_time", "float", "s", "wall time of the solve", ".6e"),
    Column("eq_residual", "eq_residual", "float", "-", "residual of the equality rows (10)",
           ".3e"),
    Column("contact_residual", "contact_residual", "float", "m", "plant contact closure residual",
           ".3e"),
    Column("height_error", "height_error", "float", "m",
           "max |contact z - h| of the carrying contacts", ".3e"),
    Column("max_gap", "max_gap", "float", "m", "largest lift of a stance wheel", ".3e"),
    Column("plant_converged", "plant_converged", "bool", "", "plant contact solve converged"),
    Column("limit_violations", "limit_violations", "int", "", "joints beyond a limit this step"),
    Column("limit_worst", "limit_worst", "float", "rad", "worst limit excess this step", ".3e"),
)

_TRUE = {"1", "1.0", "true", "True", "TRUE", "yes"}
_FALSE = {"0", "0.0", "false", "False", "FALSE", "no", ""}


@dataclass(frozen=True)
class RunHeader:
    """What the per-joint and per-leg columns expand over."""

    joints: tuple[str, ...]
    legs: tuple[str, ...]

    def expand(self) -> list[tuple[Column, str, int | None]]:
        """``(column, csv name, joint or leg index)`` in file order."""
        out: list[tuple[Column, str, int | None]] = []
        k = 0
        while k < len(COLUMNS):
            c = COLUMNS[k]
            if c.per == "joint":
                out += [(c, c.name.format(joint=j), i) for i, j in enumerate(self.joints)]
                k += 1
            elif c.per == "leg":
                block = []
                while k < len(COLUMNS) and COLUMNS[k].per == "leg":
                    block.append(COLUMNS[k])
                    k += 1
                out += [(b, b.name.format(leg=lg), i) for i, lg in enumerate(self.legs)
                        for b in block]
            else:
                out.append((c, c.name, None))
                k += 1
        return out

    def names(self) -> list[str]:
        """The header line."""
        return [name for _, name, _ in self.expand()]


@dataclass
class StepRecord:
    """One row: the state reached at ``t`` and the step taken over ``(t - dt, t]``.

    Shapes: ``n`` joints, ``L`` legs. Units as in :data:`COLUMNS`.
    """

    t: float
    mode: str
    phase: int
    base: Sequence[float]                # (3,) [m]
    rpy: Sequence[float]                 # (3,) [rad]
    q: Sequence[float]                   # (n,)
    contact: Sequence[bool]              # (L,)
    end: Sequence[Sequence[float]]       # (L, 3) [m]
    des: Sequence[Sequence[float]]       # (L, 2) [m]
    margin: float
    Lambda_to: float
    force_angle: float
    status: str
    solver: str
    fallback: str
    step_time: float
    solve_time: float
    eq_residual: float
    contact_residual: float
    height_error: float
    max_gap: float
    plant_converged: bool
    limit_violations: int
    limit_worst: float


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


# --------------------------------------------------------------------------- reading
@dataclass
class RunData:
    """A loaded run: ``run.json`` plus the time series as arrays (``T`` rows, ``L`` legs).

    Attributes:
        run_dir: The run directory.
        info: ``run.json`` as a dict.
        t: Time of each row ``(T,)`` [s].
        mode: ``"rolling"`` / ``"walking"`` per row ``(T,)`` (numpy str array).
        phase: ``(T,)`` int: -1 rolling, ``0..L-1`` index (in :attr:`legs`) of the swing
            leg, ``L`` all feet down.
        base: Body origin in the world ``(T, 3)`` [m].
        rpy: Body roll, pitch, yaw ``(T, 3)`` [rad] (``Rz(yaw) Ry(pitch) Rx(roll)``).
        joint_names: ``"<limb>/<joint>"`` in the column order of :attr:`q`.
        q: Joint positions ``(T, n)`` [rad or m].
        legs: Leg names, in the order of the per-leg arrays.
        contact: ``(T, L)`` bool, leg-end in contact.
        end: World leg-end positions ``(T, L, 3)`` [m].
        des: Desired points on each leg's circle ``(T, L, 2)`` [m] (NaN when not logged).
        margin: ``min_i lambda_i`` ``(T,)`` (tip-over when < 0).
        Lambda_to: The paper's ``1 - prod(lambda_i)`` ``(T,)``.
        force_angle: Force-angle stability measure ``(T,)``.
        status: Solver status string per row ``(T,)``.
        solver: Solver name per row ``(T,)``.
        fallback: ``(T,)`` bool, the step used a fallback command.
        fallback_name: The fallback used per row (e.g. ``"pinv"``, ``"stop"``; ``"1"`` from a
            writer that logs a flag), ``""`` when none (``""``, ``0`` or ``false`` in the CSV).
        step_time, solve_time: Wall time of the control step and of the solve ``(T,)`` [s].
        eq_residual: Residual of the equality constraints ``(T,)``.
        contact_residual: Contact closure residual ``(T,)`` [m].
        limit_violations: Number of joints outside their limits ``(T,)`` int.
        limit_worst: Worst limit excess ``(T,)`` [rad].
        truncated: True when an incomplete last CSV line was dropped.
        extra: Every other column (e.g. ``height_error``), parsed by its declared kind, or
            as float when possible and str otherwise for a column :data:`COLUMNS` lacks.
    """

    run_dir: Path
    info: dict[str, Any]
    t: np.ndarray
    mode: np.ndarray
    phase: np.ndarray
    base: np.ndarray
    rpy: np.ndarray
    joint_names: list[str]
    q: np.ndarray
    legs: list[str]
    contact: np.ndarray
    end: np.ndarray
    des: np.ndarray
    margin: np.ndarray
    Lambda_to: np.ndarray
    force_angle: np.ndarray
    status: np.ndarray
    solver: np.ndarray
    fallback: np.ndarray
    fallback_name: np.ndarray
    step_time: np.ndarray
    solve_time: np.ndarray
    eq_residual: np.ndarray
    contact_residual: np.ndarray
    limit_violations: np.ndarray
    limit_worst: np.ndarray
    truncated: bool = False
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        """Number of rows ``T``."""
        return int(self.t.shape[0])

    @property
    def dt(self) -> float:
        """Control period [s]: ``run.json["dt"]``, else the median row spacing (NaN if none)."""
        dt = self.info.get("dt")
        if isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0:
            return float(dt)
        if self.n_steps >= 2:
            return float(np.median(np.diff(self.t)))
        return math.nan

    @property
    def walking(self) -> np.ndarray:
        """``(T,)`` bool, the row is in walking mode."""
        return self.mode == "walking"

    @property
    def label(self) -> str:
        """Short name for legends: the formulation, else the directory name."""
        f = self.info.get("formulation")
        return str(f) if f else self.run_dir.name

    def interval_durations(self) -> np.ndarray:
        """Length of each row's control interval ``(t[k-1], t[k]]`` ``(T,)`` [s].

        The first row's interval is :attr:`dt` (0 when unknown), so that the sum,
        ``t[-1] - t[0] + dt``, is the simulated time the series covers.
        """
        if self.n_steps == 0:
            return np.zeros(0)
        d = np.empty(self.n_steps)
        d[1:] = np.diff(self.t)
        d[0] = self.dt if math.isfinite(self.dt) else 0.0
        return d

    def interval_start(self, k: int) -> float:
        """Start time of row ``k``'s control interval [s]."""
        if k > 0:
            return float(self.t[k - 1])
        return float(self.t[0] - (self.dt if math.isfinite(self.dt) else 0.0))

    def leg_side(self, leg: str) -> str | None:
        """``"left"``/``"right"`` from ``run.json["leg_sides"]``, else from the first row.

        The fallback uses the sign of the leg-end's lateral offset in the body's heading
        frame at row 0 (y left). Returns None when neither is available.
        """
        sides = self.info.get("leg_sides")
        if isinstance(sides, dict) and sides.get(leg) in ("left", "right"):
            return str(sides[leg])
        if self.n_steps == 0 or leg not in self.legs:
            return None
        i = self.legs.index(leg)
        d = self.end[0, i, :2] - self.base[0, :2]
        yaw = self.rpy[0, 2]
        lateral = -math.sin(yaw) * d[0] + math.cos(yaw) * d[1]
        return "left" if lateral > 0 else "right"

    def joint_index(self, name: str) -> int:
        """Column of joint ``name`` in :attr:`q`.

        Raises:
            ConfigError: the run has no such joint.
        """
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ConfigError(f"no joint column q:{name}; joints: " + ", ".join(self.joint_names),
                              self.run_dir / TIMESERIES_CSV, f"q:{name}") from None


#: RunData attributes filled from one scalar column of the same name.
_SCALAR_FIELDS = frozenset(f.name for f in fields(RunData)) - {"fallback"}


def read_run_info(run_dir: str | Path) -> dict[str, Any]:
    """Read ``run_dir/run.json``.

    Raises:
        ConfigError: the directory or file is missing, unreadable, not JSON or not an object.
    """
    rd = Path(run_dir)
    p = rd / RUN_JSON
    if not rd.is_dir():
        raise ConfigError("run directory not found", source=rd)
    text = read_text(p)
    try:
        info = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"invalid JSON: {exc}", source=p) from None
    if not isinstance(info, dict):
        raise ConfigError(f"expected a JSON object, got {type(info).__name__}", source=p)
    return info


def _read_rows(p: Path) -> tuple[list[str], list[list[str]], list[int], bool]:
    """Header, complete rows, the file line of each row and whether a cut last row was dropped.

    The writer uses :mod:`csv` (fields with commas or newlines are quoted, lines end in
    ``"\r\n"`` or ``"\n"``): a complete file ends in a newline, so a file that does not ends
    in a partial row.
    """
    try:
        with p.open("r", encoding="utf-8", newline="") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise ConfigError("file not found", source=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read file ({exc})", source=p) from None
    truncated = not text.endswith("\n")
    reader = csv.reader(io.StringIO(text))
    parsed: list[list[str]] = []
    lines: list[int] = []
    try:
        for row in reader:
            parsed.append(row)
            lines.append(reader.line_num)
    except csv.Error as exc:
        raise ConfigError(f"CSV syntax error: {exc}", source=p,
                          field=f"line {reader.line_num}") from None
    if truncated and parsed:
        parsed.pop()
        lines.pop()
    if not parsed or not any(h.strip() for h in parsed[0]):
        raise ConfigError("no complete header line", source=p, field="line 1")
    header = [h.strip() for h in parsed[0]]
    rows, lines = parsed[1:], lines[1:]
    for r, ln in zip(rows, lines):
        if len(r) != len(header):
            raise ConfigError(f"expected {len(header)} fields, got {len(r)}", source=p,
                              field=f"line {ln}")
    return header, rows, lines, truncated


class _Columns:
    """The parsed text columns of one time series, with errors that name file, line, column."""

    def __init__(self, p: Path, header: list[str], rows: list[list[str]], lines: list[int]):
        self.p, self.lines = p, lines
        self.T = len(rows)
        self.text: dict[str, list[str]] = {h: [r[k] for r in rows] for k, h in enumerate(header)}

    def floats(self, name: str) -> np.ndarray:
        """A column of numbers (empty field = NaN; an absent column is all NaN)."""
        if name not in self.text:
            return np.full(self.T, math.nan)
        col = self.text[name]
        try:
            return np.asarray(col, dtype=float) if col else np.zeros(0)
        except ValueError:
            pass
        out = np.empty(len(col))
        for k, s in enumerate(col):
            s = s.strip()
            if not s:
                out[k] = math.nan
                continue
            try:
                out[k] = float(s)
            except ValueError:
                raise ConfigError(f"not a number: {s!r}", source=self.p,
                                  field=f"line {self.lines[k]}, {name}", value=s) from None
        return out

    def bools(self, name: str) -> np.ndarray:
        out = np.zeros(self.T, dtype=bool)
        for k, s in enumerate(self.text.get(name, [])):
            s = s.strip()
            if s in _TRUE:
                out[k] = True
            elif s not in _FALSE:
                raise ConfigError(f"expected 0/1, got {s!r}", source=self.p,
                                  field=f"line {self.lines[k]}, {name}", value=s)
        return out

    def strings(self, name: str) -> np.ndarray:
        return np.array([s.strip() for s in self.text.get(name, [""] * self.T)], dtype=str)

    def ints(self, name: str) -> np.ndarray:
        v = self.floats(name)
        return np.where(np.isfinite(v), v, 0).astype(int)

    def parse(self, c: Column | None, name: str) -> np.ndarray:
        """Column ``name`` by its declared kind (float, else str, when undeclared)."""
        if c is None:
            try:
                return self.floats(name)
            except ConfigError:
                return np.array(self.text[name], dtype=str)
        return {"float": self.floats, "int": self.ints, "bool": self.bools,
                "str": self.strings}[c.kind](name)


def load_run(run_dir: str | Path) -> RunData:
    """Load ``run.json`` and ``timeseries.csv`` of a run directory.

    Legs come from ``run.json["legs"]`` when given (else from the ``contact:<leg>``
    columns, in column order); joints from the ``q:<joint>`` columns, in column order.
    A header-only CSV gives ``T = 0`` rows.

    Raises:
        ConfigError: ``run.json`` or ``timeseries.csv`` missing or corrupt (naming the file,
            the line and the column), or a required column missing.
    """
    rd = Path(run_dir)
    info = read_run_info(rd)
    p = rd / TIMESERIES_CSV
    header, rows, lines, truncated = _read_rows(p)
    dup = {h for h in header if header.count(h) > 1}
    if dup:
        raise ConfigError("duplicate columns: " + ", ".join(sorted(dup)), source=p,
                          field="header")
    for c in COLUMNS:
        if c.required and not c.per and c.name not in header:
            raise ConfigError("missing required column", source=p, field=c.name)
    cols = _Columns(p, header, rows, lines)

    legs_info = info.get("legs")
    if isinstance(legs_info, list) and legs_info and all(isinstance(s, str) for s in legs_info):
        legs = list(legs_info)
    else:
        legs = [h.split(":", 1)[1] for h in header if h.startswith("contact:")]
    if not legs:
        raise ConfigError("no legs: neither run.json 'legs' nor contact:<leg> columns",
                          source=p, field="header")
    for leg in legs:
        for c in COLUMNS:
            if c.per == "leg" and c.required and c.name.format(leg=leg) not in header:
                raise ConfigError("missing required column", source=p,
                                  field=c.name.format(leg=leg))

    mode = cols.strings("mode")
    bad = set(mode.tolist()) - {"rolling", "walking"}
    if bad:
        k = next(k for k, m in enumerate(mode) if m in bad)
        raise ConfigError(f"unknown mode {mode[k]!r}; expected rolling or walking", source=p,
                          field=f"line {lines[k]}, mode", value=str(mode[k]))
    phase_f = cols.floats("phase")
    if np.any(~np.isfinite(phase_f)) or np.any(phase_f != np.round(phase_f)):
        k = int(np.flatnonzero(~np.isfinite(phase_f) | (phase_f != np.round(phase_f)))[0])
        raise ConfigError("phase must be an integer", source=p, field=f"line {lines[k]}, phase",
                          value=cols.text["phase"][k])

    T, L = cols.T, len(legs)
    joint_names = [h[2:] for h in header if h.startswith("q:")]
    q = (np.column_stack([cols.floats(f"q:{j}") for j in joint_names]) if joint_names
         else np.zeros((T, 0)))
    vectors: dict[str, np.ndarray] = {"base": np.zeros((T, 3)), "rpy": np.zeros((T, 3)),
                                      "contact": np.zeros((T, L), dtype=bool),
                                      "end": np.zeros((T, L, 3)),
                                      "des": np.full((T, L, 2), math.nan)}
    scalars: dict[str, np.ndarray] = {}
    known = {"mode", "phase"} | {f"q:{j}" for j in joint_names}
    for c in COLUMNS:
        if c.per == "leg":
            for i, leg in enumerate(legs):
                name = c.name.format(leg=leg)
                known.add(name)
                col = cols.parse(c, name)
                if c.index is None:
                    vectors[c.field][:, i] = col
                else:
                    vectors[c.field][:, i, c.index] = col
        elif c.index is not None and not c.per:
            known.add(c.name)
            vectors[c.field][:, c.index] = cols.parse(c, c.name)
        elif not c.per and c.field in _SCALAR_FIELDS and c.name not in known:
            known.add(c.name)
            scalars[c.field] = cols.parse(c, c.name)

    fallback_text = [s.strip() for s in cols.text.get("fallback", [""] * T)]
    known.add("fallback")
    declared = {c.name: c for c in COLUMNS if not c.per}
    extra = {h: cols.parse(declared.get(h), h) for h in header if h not in known}
    return RunData(
        run_dir=rd, info=info, mode=mode, phase=phase_f.astype(int), joint_names=joint_names,
        q=q, legs=legs, truncated=truncated, extra=extra,
        fallback=np.array([s not in _FALSE for s in fallback_text], dtype=bool),
        fallback_name=np.array([("" if s in _FALSE else s) for s in fallback_text], dtype=str),
        **vectors, **scalars)


def describe_columns() -> str:
    """The column declaration as a Markdown table (``python -m hybrid_qp.rundir``)."""
    lines = ["| column | kind | unit | meaning |", "|---|---|---|---|"]
    lines += [f"| `{c.name}` | {c.kind} | {c.unit} | {c.doc} |" for c in COLUMNS]
    return "\n".join(lines)


if __name__ == "__main__":
    print(describe_columns())
