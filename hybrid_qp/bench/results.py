"""``results.csv``: one row per finished run of the matrix, and the runs a killed bench left.

Columns: :data:`FIXED_COLUMNS` (``scenario, formulation, solver, repeat, status, run_dir,
wall_time, steps, fraction_completed``), ``error_log`` (the traceback file of a run that
raised), ``overrides`` (a sweep cell's dotted overrides, ``key=value;...``), then the run's
metrics flattened (the keys of ``metrics.json``; nested dicts joined
with ``.``, lists with ``;``, None as an empty cell). A row is keyed by
``(scenario, formulation, repeat)``. The file is rewritten whole after every finished run
(:func:`hybrid_qp.atomic.write_text_atomic`), so a reader or a kill at any moment sees a
valid CSV holding every run finished so far.

Fraction completed: ``steps / round(planned duration / dt)`` with ``dt`` from the run's
``run.json`` (1.0 for a run that ran its whole duration, less for a tip-over or a stop),
unless the metrics give ``fraction_completed`` themselves.

Recovery (:func:`recover`): a run whose directory is complete (``metrics.json`` written,
``run.json`` of the same scenario, formulation and duration, status final) but whose row was
not yet written when the bench was killed is recorded from its files without running it
again.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hybrid_qp.atomic import write_text_atomic
from hybrid_qp.bench.config import BenchConfig, BenchRun
from hybrid_qp.bench.sweep import format_overrides
from hybrid_qp.exceptions import ScenarioError

__all__ = [
    "FIXED_COLUMNS",
    "RESULTS_CSV",
    "RunOutcome",
    "error_status",
    "flatten_metrics",
    "matrix_rows",
    "read_results",
    "recover",
    "result_row",
    "row_key",
    "write_results",
]

RESULTS_CSV = "results.csv"
FIXED_COLUMNS = ("scenario", "formulation", "solver", "repeat", "status", "run_dir",
                 "wall_time", "steps", "fraction_completed")
_FINAL_STATUSES_EXCLUDED = ("running", "interrupted")


def _cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    if hasattr(v, "item") and callable(v.item):  # numpy scalar
        return _cell(v.item())
    return " ".join(str(v).split("\n"))


def flatten_metrics(metrics: dict[str, Any], prefix: str = "") -> dict[str, str]:
    """Metrics as CSV cells: nested dicts joined with ``.``, lists with ``;``, None -> ``""``.

    Floats keep full precision (``repr``); NaN and inf become ``""``.
    """
    out: dict[str, str] = {}
    for k, v in metrics.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten_metrics(v, key + "."))
        elif isinstance(v, (list, tuple)):
            out[key] = ";".join(_cell(x) for x in v)
        else:
            out[key] = _cell(v)
    return out


@dataclass
class RunOutcome:
    """What a worker sends back for one run."""

    status: str
    wall_time: float
    steps: int | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    traceback: str = ""


def error_status(exc: BaseException) -> str:
    """The status of a run that raised: ``error:<ExceptionType>: <message on one line>``."""
    msg = " ".join(str(exc).split())
    return f"error:{type(exc).__name__}: {msg}" if msg else f"error:{type(exc).__name__}"


def _fraction_completed(metrics: dict[str, Any], steps: int | None, run_dir: Path,
                        planned: float) -> float | None:
    v = metrics.get("fraction_completed")
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v)
    n = metrics.get("n_steps", steps)
    if not isinstance(n, int) or isinstance(n, bool):
        return None
    info = _read_json(run_dir / "run.json")
    dt = info.get("dt") if info else None
    if not isinstance(dt, (int, float)) or dt <= 0 or planned <= 0:
        return None
    return n / max(round(planned / dt), 1)


def _read_json(p: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def result_row(run: BenchRun, outcome: RunOutcome, error_log: Path | None = None
               ) -> dict[str, str]:
    """The ``results.csv`` row of ``run``: the fixed columns, ``error_log``, the metrics."""
    row = {
        "scenario": run.scenario, "formulation": run.formulation, "solver": run.solver,
        "repeat": str(run.repeat), "status": _cell(outcome.status),
        "run_dir": str(run.run_dir), "wall_time": _cell(float(outcome.wall_time)),
        "steps": _cell(outcome.steps),
        "fraction_completed": _cell(_fraction_completed(
            outcome.metrics, outcome.steps, run.run_dir, run.planned_duration)),
    }
    if error_log is not None:
        row["error_log"] = str(error_log)
    if run.scenario_overrides or run.formulation_overrides:
        row["overrides"] = format_overrides(
            [(f"scenario.{k}", v) for k, v in run.scenario_overrides]
            + [(f"formulation.{k}", v) for k, v in run.formulation_overrides])
    for k, v in flatten_metrics(outcome.metrics).items():
        row.setdefault(k, v)  # the bench's own columns win over same-named metrics
    return row


def row_key(row: dict[str, str]) -> tuple[str, str, int]:
    """``(scenario, formulation, repeat)`` of a row (:attr:`BenchRun.key` of its run)."""
    return (row["scenario"], row["formulation"], int(row["repeat"]))


def read_results(path: str | Path) -> list[dict[str, str]]:
    """Rows of a ``results.csv`` ([] when the file does not exist).

    Raises:
        ScenarioError: the file is not a results CSV (missing key columns, a short line, a
            non-integer ``repeat``, a duplicate run key), naming the file and the line.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"cannot read results ({exc})", p) from None
    reader = csv.DictReader(io.StringIO(text, newline=""))
    header = reader.fieldnames or []
    for col in ("scenario", "formulation", "repeat", "status"):
        if col not in header:
            raise ScenarioError("missing column (not a bench results file?)", p, col)
    rows: list[dict[str, str]] = []
    seen: set[tuple[str, str, int]] = set()
    for row in reader:
        line = reader.line_num
        if None in row or any(v is None for v in row.values()):
            raise ScenarioError(f"expected {len(header)} fields", p, f"line {line}")
        try:
            k = row_key(row)
        except ValueError:
            raise ScenarioError(f"repeat must be an integer, got {row['repeat']!r}", p,
                                f"line {line}, repeat", row["repeat"]) from None
        if k in seen:
            raise ScenarioError(f"duplicate run {k}", p, f"line {line}")
        seen.add(k)
        rows.append(row)
    return rows


def write_results(path: str | Path, rows: Sequence[dict[str, str]]) -> Path:
    """Write every row to ``path`` atomically (temp file in the same directory + os.replace).

    Columns: :data:`FIXED_COLUMNS` first, then every other key in order of first appearance;
    a row without a column gets an empty cell.
    """
    p = Path(path)
    cols = list(FIXED_COLUMNS)
    known = set(cols)
    for r in rows:
        for k in r:
            if k not in known:
                known.add(k)
                cols.append(k)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, restval="", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return write_text_atomic(p, buf.getvalue())


def recover(run: BenchRun) -> RunOutcome | None:
    """A finished run directory of this very run whose row was not written (killed bench)."""
    info = _read_json(run.run_dir / "run.json")
    metrics = _read_json(run.run_dir / "metrics.json")
    if info is None or metrics is None:
        return None
    status = info.get("status")
    dur = info.get("duration")
    if (info.get("scenario") != run.scenario or info.get("formulation") != run.formulation
            or not isinstance(status, str) or status in _FINAL_STATUSES_EXCLUDED
            or not isinstance(dur, (int, float))
            or abs(float(dur) - run.planned_duration) > 1e-9 * max(1.0, run.planned_duration)):
        return None
    wall = info.get("wall_time")
    steps = info.get("steps")
    return RunOutcome(status=status,
                      wall_time=float(wall) if isinstance(wall, (int, float)) else float("nan"),
                      steps=steps if isinstance(steps, int) else None, metrics=metrics)


def matrix_rows(config: BenchConfig, rows: Sequence[dict[str, str]]
                ) -> tuple[list[dict[str, str]], int]:
    """The matrix's rows in matrix order and how many are pending.

    A run without a row gets ``{scenario, formulation, repeat, status: "pending"}``; rows of
    runs outside the matrix are left out.
    """
    by_key = {row_key(r): r for r in rows}
    ordered: list[dict[str, str]] = []
    pending = 0
    for run in config.runs():
        r = by_key.get(run.key)
        if r is None:
            pending += 1
            r = {"scenario": run.scenario, "formulation": run.formulation,
                 "repeat": str(run.repeat), "status": "pending"}
        ordered.append(r)
    return ordered, pending
