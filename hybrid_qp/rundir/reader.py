"""Reading a run directory: :func:`load_run` -> :class:`RunData`, :func:`read_run_info`.

A run that was killed may end in a half-written line: :func:`load_run` drops an incomplete
**last** line and records it in :attr:`RunData.truncated`; any other malformed line is an
error naming the file, the line and the column. Columns are parsed by their declared kind
(:data:`~hybrid_qp.rundir.columns.COLUMNS`).
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_qp.config import read_text
from hybrid_qp.exceptions import ConfigError
from hybrid_qp.rundir.columns import COLUMNS, Column
from hybrid_qp.rundir.files import RUN_JSON, TIMESERIES_CSV

__all__ = ["RunData", "load_run", "read_run_info"]

_TRUE = {"1", "1.0", "true", "True", "TRUE", "yes"}
_FALSE = {"0", "0.0", "false", "False", "FALSE", "no", ""}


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
            as float when possible and str otherwise for a column :data:`COLUMNS` lacks;
            a declared per-leg column without an attribute here is ``(T, L)`` under its
            field name (e.g. ``extra["clearance"]``; NaN where not logged).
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
    per_leg: dict[str, np.ndarray] = {}  # per-leg fields RunData has no attribute for
    for c in COLUMNS:
        if c.per == "leg":
            if c.field not in vectors:
                per_leg[c.field] = vectors[c.field] = np.full((T, L), math.nan)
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
    for name in per_leg:
        extra[name] = vectors.pop(name)
    return RunData(
        run_dir=rd, info=info, mode=mode, phase=phase_f.astype(int), joint_names=joint_names,
        q=q, legs=legs, truncated=truncated, extra=extra,
        fallback=np.array([s not in _FALSE for s in fallback_text], dtype=bool),
        fallback_name=np.array([("" if s in _FALSE else s) for s in fallback_text], dtype=str),
        **vectors, **scalars)
