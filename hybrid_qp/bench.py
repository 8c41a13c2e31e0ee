"""``hybrid-qp bench``: a resumable scenario x formulation (x repeat) matrix of closed-loop runs.

A bench file (TOML) names the matrix::

    name = "short"                      # [A-Za-z0-9_.-]+, names the results and the markers
    description = "..."                 # optional, printed in summary.md
    scenarios = ["short_bump"]          # scenario names or paths to scenario TOMLs
    scenarios_glob = "scenarios/faults/*.toml"   # optional, added after ``scenarios``
    formulations = ["paper_pinv", "qp_qpsolvers_daqp"]   # names or paths
    duration = 2.0                      # optional override of every scenario's duration [s]
    jobs = 2                            # worker processes (default 2)
    repeat = 1                          # runs per (scenario, formulation) (default 1)
    out = "results/short"               # results directory (default results/<name>)
    results_md = "RESULTS.md"           # optional: splice the table into this file ...
    section = "short_bump, 20 s"        # ... under this heading (default: the name)

Relative paths in a bench file (``scenarios`` entries that are paths, ``scenarios_glob``,
``out``, ``results_md``) are resolved against **the bench file's directory**, so a bench
runs the same from any working directory; ``--out`` on the command line is relative to the
working directory, as usual. Every scenario and formulation is loaded (and so validated)
before any run starts: an unknown name or a malformed file is a
:class:`~hybrid_qp.exceptions.ScenarioError` naming the bench file and the field.

Results directory::

    OUT/results.csv     one row per finished run (written by the parent process only)
    OUT/summary.md      the Markdown table, the command and the machine
    OUT/runs/<scenario>-<formulation>-r<repeat>/    the run directories (sim/runner.py)
    OUT/errors/<scenario>-<formulation>-r<repeat>.txt   traceback of a run that raised

``results.csv`` columns: ``scenario, formulation, solver, repeat, status, run_dir,
wall_time, steps, fraction_completed`` (and ``error_log``, the traceback file of a run
that raised) then the run's metrics flattened (the keys of
``metrics.json``; nested dicts joined with ``.``, lists with ``;``, None as an empty cell).
The file is rewritten whole after every finished run (temp file in the same directory,
fsync, ``os.replace``), so a reader or a kill at any moment sees a valid CSV holding every
run finished so far. On a restart, runs whose ``(scenario, formulation, repeat)`` row exists
are skipped; a run whose directory is complete (``metrics.json`` written, ``run.json`` of
the same scenario, formulation and duration, status final) but whose row was not yet
written when the bench was killed is recorded from its files without running it again.
So an interrupted matrix loses no finished run and redoes none. Delete a row to redo it.

A run that raises becomes a row with status ``error:<ExceptionType>: <message>``; a worker
process that dies (segfault, out of memory) breaks the process pool: the runs it held are
then retried one at a time in a fresh single-worker pool, and the one that kills its worker
again is recorded as ``error:WorkerDied: ...``. The matrix itself never crashes on a run.

Process model: one :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn``
start method (no state inherited from the parent: safe with CasADi/Pinocchio and threads);
the worker imports :mod:`hybrid_qp.sim.runner` and calls :func:`~hybrid_qp.sim.runner.run`.
Workers ignore SIGINT (Ctrl-C interrupts the parent, which terminates them) and exit by
themselves when the parent disappears (``kill -9``), so no orphan keeps writing into a run
directory that a restarted bench will redo. An exclusive lock on ``OUT/.bench.lock`` keeps
two benches from writing one results directory at once.

Fraction completed: ``steps / round(planned duration / dt)`` with ``dt`` from the run's
``run.json`` (1.0 for a run that ran its whole duration, less for a tip-over or a stop),
unless the metrics give ``fraction_completed`` themselves.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import glob
import importlib.metadata
import io
import math
import multiprocessing
import os
import platform
import re
import shlex
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

from hybrid_qp.atomic import write_text_atomic
from hybrid_qp.config import Fields, read_toml
from hybrid_qp.exceptions import ConfigError, HybridQPError, ScenarioError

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

RESULTS_CSV = "results.csv"
SUMMARY_MD = "summary.md"
LOCK_FILE = ".bench.lock"
FIXED_COLUMNS = ("scenario", "formulation", "solver", "repeat", "status", "run_dir",
                 "wall_time", "steps", "fraction_completed")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_FINAL_STATUSES_EXCLUDED = ("running", "interrupted")


class RunFunction(Protocol):
    """``run(scenario, formulation, out_dir, *, duration, progress)`` (as sim/runner.py's).

    Must be picklable (a module-level function) to run in a worker process; it returns an
    object with ``status`` (str), ``wall_time`` [s], ``steps`` (int) and ``metrics`` (dict).
    """

    def __call__(self, scenario: str, formulation: str, out_dir: Path, *,
                 duration: float | None, progress: bool) -> Any: ...


# --------------------------------------------------------------------------- config
@dataclass(frozen=True)
class BenchRun:
    """One cell of the matrix.

    Attributes:
        scenario, formulation: Names (the ``name`` of the loaded files): the row key.
        repeat: 1-based repeat index.
        scenario_file, formulation_file: Files the worker loads.
        solver: QP backend name, or ``pinv`` for the pseudo-inverse law.
        duration: Override passed to the runner [s], or None (the scenario's own).
        planned_duration: The duration the run is asked for [s].
        run_dir: The run directory.
    """

    scenario: str
    formulation: str
    repeat: int
    scenario_file: str
    formulation_file: str
    solver: str
    duration: float | None
    planned_duration: float
    run_dir: Path

    @property
    def key(self) -> tuple[str, str, int]:
        """``(scenario, formulation, repeat)``: identifies the run's row."""
        return (self.scenario, self.formulation, self.repeat)


@dataclass(frozen=True)
class BenchConfig:
    """A validated bench file (see the module docstring)."""

    name: str
    scenarios: tuple[tuple[str, str, float], ...]   # (name, file, scenario duration [s])
    formulations: tuple[tuple[str, str, str], ...]  # (name, file, solver)
    duration: float | None
    jobs: int
    repeat: int
    out: Path
    results_md: Path | None
    section: str
    description: str = ""
    source: str = "<dict>"

    def runs(self, out: Path | None = None) -> list[BenchRun]:
        """The matrix in order: scenario-major, then formulation, then repeat."""
        root = self.out if out is None else Path(out)
        cells = []
        for sc_name, sc_file, sc_duration in self.scenarios:
            for fo_name, fo_file, solver in self.formulations:
                for rep in range(1, self.repeat + 1):
                    d = _safe(f"{sc_name}-{fo_name}-r{rep}")
                    cells.append(BenchRun(
                        scenario=sc_name, formulation=fo_name, repeat=rep,
                        scenario_file=sc_file, formulation_file=fo_file, solver=solver,
                        duration=self.duration,
                        planned_duration=self.duration if self.duration is not None
                        else sc_duration, run_dir=root / "runs" / d))
        return cells


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def _is_path(spec: str) -> bool:
    return spec.endswith(".toml") or "/" in spec or os.sep in spec


def _resolve(base: Path, spec: str) -> Path:
    p = Path(spec).expanduser()
    return p if p.is_absolute() else base / p


def parse_bench(data: dict[str, Any], source: str | Path = "<dict>") -> BenchConfig:
    """Validate a bench table and load every scenario and formulation it names.

    Args:
        data: The parsed TOML.
        source: The bench file (relative paths are resolved against its directory; the
            working directory for ``"<dict>"``).

    Raises:
        ScenarioError: naming the bench file and the field: missing or mistyped fields,
            unknown keys, an unknown scenario/formulation name, a file that fails to load
            (its own error quoted), a glob matching nothing, duplicates.
    """
    from hybrid_qp.control.formulation import formulation_path, load_formulation
    from hybrid_qp.sim.scenario import load_scenario, scenario_path

    src = str(source)
    base = Path(src).resolve().parent if src != "<dict>" else Path.cwd()
    f = Fields(data, src, "", ScenarioError)
    name = f.str("name", Path(src).stem if src != "<dict>" else "bench")
    if not _NAME_RE.match(name):
        raise f.fail("name", f"must match [A-Za-z0-9_.-]+ (it names a directory and the "
                     f"RESULTS.md markers), got {name!r}", name)
    description = f.str("description", "")
    specs = [(f"scenarios[{k}]", s) for k, s in enumerate(f.str_list("scenarios", []))]
    pattern = f.str("scenarios_glob", "")
    if pattern:
        hits = sorted(glob.glob(str(_resolve(base, pattern))))
        if not hits:
            raise f.fail("scenarios_glob", f"matches no file (resolved against {base})",
                         pattern)
        specs += [("scenarios_glob", h) for h in hits]
    if not specs:
        raise f.fail("scenarios", "no scenario: give scenarios = [...] or scenarios_glob")
    fo_specs = f.str_list("formulations")
    if not fo_specs:
        raise f.fail("formulations", "the list is empty", [])
    duration = f.float("duration", min=0.0, strict_min=True) if f.has("duration") else None
    jobs = f.int("jobs", 2, min=1)
    repeat = f.int("repeat", 1, min=1)
    out_s = f.str("out", "")
    out = _resolve(base, out_s) if out_s else base / "results" / name
    md_s = f.str("results_md", "")
    section = f.str("section", name)
    if "\n" in section or "-->" in section:
        raise f.fail("section", "must be one line without '-->'", section)
    f.check_unknown()

    scenarios: list[tuple[str, str, float]] = []
    seen_files: set[Path] = set()
    seen_names: dict[str, str] = {}
    for fld, spec in specs:
        try:
            p = _resolve(base, spec) if _is_path(spec) else scenario_path(spec)
            sc = load_scenario(p)
        except ConfigError as exc:
            raise ScenarioError(f"cannot load scenario {spec!r}: {exc}", src, fld,
                                spec) from None
        rp = Path(p).resolve()
        if rp in seen_files:
            if fld == "scenarios_glob":
                continue  # listed explicitly and matched by the glob: once is enough
            raise ScenarioError(f"scenario {spec!r} is listed twice", src, fld, spec)
        if sc.name in seen_names:
            raise ScenarioError(f"scenario name {sc.name!r} of {rp} is also the name of "
                                f"{seen_names[sc.name]}: rows would collide", src, fld, spec)
        seen_files.add(rp)
        seen_names[sc.name] = str(rp)
        scenarios.append((sc.name, str(rp), float(sc.duration)))

    formulations: list[tuple[str, str, str]] = []
    seen_fo: dict[str, str] = {}
    for k, spec in enumerate(fo_specs):
        fld = f"formulations[{k}]"
        try:
            p = _resolve(base, spec) if _is_path(spec) else formulation_path(spec)
            fc = load_formulation(p)
        except ConfigError as exc:
            raise ScenarioError(f"cannot load formulation {spec!r}: {exc}", src, fld,
                                spec) from None
        rp = Path(p).resolve()
        if fc.name in seen_fo:
            raise ScenarioError(f"formulation {fc.name!r} ({rp}) is listed twice "
                                f"(also {seen_fo[fc.name]})", src, fld, spec)
        seen_fo[fc.name] = str(rp)
        formulations.append((fc.name, str(rp), fc.solver_label))

    return BenchConfig(name=name, scenarios=tuple(scenarios),
                       formulations=tuple(formulations), duration=duration, jobs=jobs,
                       repeat=repeat, out=out,
                       results_md=_resolve(base, md_s) if md_s else None, section=section,
                       description=description, source=src)


def load_bench(path: str | Path) -> BenchConfig:
    """Read and validate a bench TOML (see :func:`parse_bench`)."""
    return parse_bench(read_toml(path, ScenarioError), path)


# --------------------------------------------------------------------------- rows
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


def _error_status(exc: BaseException) -> str:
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
    import json

    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _row(run: BenchRun, outcome: RunOutcome, error_log: Path | None = None
         ) -> dict[str, str]:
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
    for k, v in flatten_metrics(outcome.metrics).items():
        row.setdefault(k, v)  # the bench's own columns win over same-named metrics
    return row


def _key(row: dict[str, str]) -> tuple[str, str, int]:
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
            k = _key(row)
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


# --------------------------------------------------------------------------- summary
def _num(row: dict[str, str], key: str) -> float | None:
    s = row.get(key, "")
    try:
        v = float(s)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _fmt(v: float | None, spec: str, scale: float = 1.0) -> str:
    return "n/a" if v is None else format(v * scale, spec)


def _pair(row: dict[str, str], a: str, b: str, spec: str, scale: float = 1.0) -> str:
    va, vb = _num(row, a), _num(row, b)
    if va is None and vb is None:
        return "n/a"
    return f"{_fmt(va, spec, scale)} / {_fmt(vb, spec, scale)}"


def _md(s: str, limit: int = 100) -> str:
    s = " ".join(s.split())
    if len(s) > limit:
        s = s[:limit - 3] + "..."
    return s.replace("|", "\\|")


#: (column title, formatter of a results row). Keys follow hybrid_qp/metrics.py.
_TABLE: tuple[tuple[str, Callable[[dict[str, str]], str]], ...] = (
    ("scenario", lambda r: _md(r.get("scenario", ""))),
    ("formulation", lambda r: _md(r.get("formulation", ""))),
    ("status", lambda r: _md(r.get("status", "") or "n/a")),
    ("fraction completed", lambda r: _fmt(_num(r, "fraction_completed"), ".3f")),
    ("max path error [cm]", lambda r: _fmt(_num(r, "path_error_max_m"), ".2f", 100.0)),
    ("RMS path error [cm]", lambda r: _fmt(_num(r, "path_error_rms_m"), ".2f", 100.0)),
    ("max roll / pitch [deg]", lambda r: _pair(r, "max_roll_deg", "max_pitch_deg", ".2f")),
    ("min tip-over margin", lambda r: _fmt(_num(r, "min_margin"), ".3f")),
    ("limit violations", lambda r: _fmt(_num(r, "limit_violation_steps"), ".0f")),
    ("solver failures / fallbacks",
     lambda r: _pair(r, "solver_failures", "fallback_steps", ".0f")),
    ("time in walking [s]", lambda r: _fmt(_num(r, "time_walking_s"), ".1f")),
    ("mean cycle [s]", lambda r: _fmt(_num(r, "mean_cycle_s"), ".2f")),
    ("step time median / p99 [us]",
     lambda r: _pair(r, "step_time_median_s", "step_time_p99_s", ".0f", 1e6)),
    ("real-time factor", lambda r: _fmt(_num(r, "real_time_factor"), ".2f")),
)


def results_table(rows: Sequence[dict[str, str]], with_repeat: bool = False) -> str:
    """The Markdown table of :data:`_TABLE` columns, one line per row ("n/a" where missing)."""
    cols = list(_TABLE)
    if with_repeat:
        cols.insert(2, ("repeat", lambda r: _md(r.get("repeat", ""))))
    lines = ["| " + " | ".join(c for c, _ in cols) + " |",
             "|" + "|".join("---" if i < 3 else "---:" for i in range(len(cols))) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(fn(r) for _, fn in cols) + " |")
    return "\n".join(lines) + "\n"


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "n/a"


def _cpu_model() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return platform.processor() or "unknown"
    for line in text.splitlines():
        if line.lower().startswith(("model name", "hardware", "cpu model")):
            return " ".join(line.split(":", 1)[1].split())
    return platform.processor() or "unknown"


def _git_commit() -> str | None:
    repo = Path(__file__).resolve().parents[1]
    if not (repo / ".git").exists():
        return None
    try:
        res = subprocess.run(["git", "-C", str(repo), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    if res.returncode != 0:
        return None
    return res.stdout.strip() or None


def machine_info() -> dict[str, str]:
    """Platform, CPU model (``/proc/cpuinfo``), cores, Python and package versions, commit."""
    info = {"platform": platform.platform(), "cpu": _cpu_model(),
            "cores": str(os.cpu_count() or "unknown"),
            "python": platform.python_version()}
    for dist in ("hybrid_qp", "numpy", "pin", "casadi", "qpsolvers", "osqp", "proxsuite",
                 "daqp", "quadprog"):
        info[dist] = _version(dist)
    commit = _git_commit()
    if commit:
        info["commit"] = commit
    return info


def _body(config: BenchConfig, rows: Sequence[dict[str, str]], command: str,
          machine: dict[str, str], n_pending: int) -> str:
    n_err = sum(1 for r in rows if r.get("status", "").startswith("error"))
    n_runs = len(config.runs())
    dur = (f"duration override {config.duration:g} s" if config.duration is not None
           else "each scenario's own duration")
    pk = ("numpy", "pin", "casadi", "qpsolvers", "osqp", "proxsuite", "daqp", "quadprog")
    lines = [
        f"Command: `{command}`",
        "",
        f"Matrix: {len(config.scenarios)} scenario(s) x {len(config.formulations)} "
        f"formulation(s) x {config.repeat} repeat(s) = {n_runs} runs, {dur}; "
        f"{n_runs - n_pending} finished ({n_err} error(s)), {n_pending} pending.",
        "",
        f"Machine: {machine.get('platform', '?')}; CPU {machine.get('cpu', '?')}, "
        f"{machine.get('cores', '?')} cores; Python {machine.get('python', '?')}; "
        + ", ".join(f"{p} {machine.get(p, 'n/a')}" for p in pk)
        + (f"; hybrid_qp {machine.get('hybrid_qp', 'n/a')}"
           + (f" ({machine['commit']})" if "commit" in machine else "")) + ".",
        "",
        results_table(rows, with_repeat=config.repeat > 1),
        "Metrics as defined in hybrid_qp/metrics.py: path errors are radial distances of the "
        "legs in contact from their circles; limit violations count steps with a joint "
        "beyond its limits; step time is one whole control step (measure, build, solve); "
        "real-time factor = simulated / wall time.",
    ]
    return "\n".join(lines) + "\n"


def summary_markdown(config: BenchConfig, rows: Sequence[dict[str, str]], command: str,
                     machine: dict[str, str] | None = None) -> str:
    """``summary.md``: one table line per run of the matrix (pending runs say ``pending``).

    Args:
        config: The bench.
        rows: ``results.csv`` rows (rows of runs outside the matrix are left out).
        command: The command line that produced the results.
        machine: :func:`machine_info` (computed when None).
    """
    ordered, n_pending = _matrix_rows(config, rows)
    title = f"# Bench `{config.name}`"
    head = [title, "", f"Bench file: `{config.source}`"]
    if config.description:
        head += ["", config.description]
    return "\n".join(head) + "\n\n" + _body(config, ordered, command,
                                             machine or machine_info(), n_pending)


def _matrix_rows(config: BenchConfig, rows: Sequence[dict[str, str]]
                 ) -> tuple[list[dict[str, str]], int]:
    by_key = {_key(r): r for r in rows}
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


def _markers(name: str) -> tuple[str, str]:
    return f"<!-- bench:{name}:start -->", f"<!-- bench:{name}:end -->"


def splice_results_md(path: str | Path, name: str, section: str, body: str) -> Path:
    """Put ``### section`` and ``body`` between the bench's markers in ``path`` (atomically).

    The block ``<!-- bench:NAME:start -->`` ... ``<!-- bench:NAME:end -->`` is replaced when
    present, appended otherwise; a missing file is created with a heading. Text outside the
    markers is kept byte for byte, so splicing the same body twice leaves the file unchanged.

    Raises:
        ScenarioError: the file has a start marker without its end marker (or two blocks).
    """
    p = Path(path)
    start, end = _markers(name)
    block = f"{start}\n### {section}\n\n{body.rstrip()}\n{end}"
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        text = "# hybrid_qp benchmark results\n\nTables written by `hybrid-qp bench`.\n"
    n_start, n_end = text.count(start), text.count(end)
    if n_start == 0 and n_end == 0:
        new = text.rstrip("\n") + "\n\n" + block + "\n"
    elif n_start == 1 and n_end == 1 and text.index(start) < text.index(end):
        i = text.index(start)
        j = text.index(end) + len(end)
        new = text[:i] + block + text[j:]
    else:
        raise ScenarioError(f"expected one {start} ... {end} block, found {n_start} start "
                            f"and {n_end} end marker(s)", p, "markers")
    p.parent.mkdir(parents=True, exist_ok=True)
    if new != text or not p.exists():
        write_text_atomic(p, new)
    return p


# --------------------------------------------------------------------------- workers
def _default_run(scenario: str, formulation: str, out_dir: Path, *, duration: float | None,
                 progress: bool) -> Any:
    from hybrid_qp.experiment import run_experiment

    return run_experiment(scenario, formulation, out_dir, duration=duration, progress=progress)


@dataclass(frozen=True)
class _Task:
    run: BenchRun
    run_fn: Any


def _execute(task: _Task) -> RunOutcome:
    """Worker body: one run; an exception becomes an ``error:`` outcome."""
    r = task.run
    t0 = time.perf_counter()
    try:
        res = task.run_fn(r.scenario_file, r.formulation_file, r.run_dir, duration=r.duration,
                          progress=False)
    except Exception as exc:  # any failure of one run is that run's row, never the matrix's
        return RunOutcome(status=_error_status(exc), wall_time=time.perf_counter() - t0,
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


def _run_in_pool(runs: Sequence[BenchRun], jobs: int, run_fn: Any,
                 record: Callable[[BenchRun, RunOutcome], None]) -> list[BenchRun]:
    """Run ``runs`` in a pool; returns the runs lost to a broken pool (not recorded)."""
    broken: list[BenchRun] = []
    ex = _pool(jobs)
    try:
        futs: dict[Future[RunOutcome], BenchRun] = {
            ex.submit(_execute, _Task(r, run_fn)): r for r in runs}
        for fut in as_completed(futs):
            r = futs[fut]
            try:
                outcome = fut.result()
            except BrokenProcessPool:
                broken.append(r)
                continue
            except Exception as exc:  # e.g. an unpicklable result: still that run's row
                outcome = RunOutcome(status=_error_status(exc), wall_time=float("nan"))
            record(r, outcome)
    except BaseException:
        _abort(ex)
        raise
    ex.shutdown(wait=True)
    order = {r.key: i for i, r in enumerate(runs)}
    return sorted(broken, key=lambda r: order[r.key])


# --------------------------------------------------------------------------- the matrix
class _MatrixProgress:
    def __init__(self, total: int, done: int, enabled: bool, label: str) -> None:
        self.total, self.done0, self.enabled, self.label = total, done, enabled, label
        self.t0 = time.perf_counter()
        self.errors = 0

    def update(self, done: int, last: str = "") -> None:
        if not self.enabled:
            return
        frac = done / self.total if self.total else 1.0
        n = int(30 * frac)
        el = time.perf_counter() - self.t0
        new = done - self.done0
        left = self.total - done
        eta = f"eta {el / new * left:6.0f}s" if new > 0 and left else " " * 10
        sys.stderr.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {done}/{self.total} runs"
                         f" ({self.errors} err) {el:6.0f}s {eta} {last[:40]:<40}")
        if done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()


@contextlib.contextmanager
def _exclusive(out: Path) -> Iterator[None]:
    if sys.platform == "win32":  # no fcntl: rely on the user not running two benches at once
        yield
        return
    import fcntl

    fh = open(out / LOCK_FILE, "a+")  # held (and locked) for the whole bench
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise HybridQPError(f"{out}: another `hybrid-qp bench` is writing this results "
                                f"directory ({out / LOCK_FILE} is locked)") from None
        yield
    finally:
        fh.close()


def _recover(run: BenchRun) -> RunOutcome | None:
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


def run_bench(config: BenchConfig, *, out: str | Path | None = None, jobs: int | None = None,
              progress: bool = True, run_fn: RunFunction | None = None, inline: bool = False,
              command: str | None = None) -> list[dict[str, str]]:
    """Run (or resume) the matrix; write ``results.csv``, ``summary.md`` and RESULTS.md.

    Args:
        config: The bench.
        out: Results directory (default ``config.out``).
        jobs: Worker processes (default ``config.jobs``).
        progress: Progress bar on stderr.
        run_fn: The run function (default :func:`hybrid_qp.sim.runner.run`); a module-level
            function so that it pickles into the workers.
        inline: Run in this process, one after another, without a pool (debugging,
            profiling, tests).
        command: The command line quoted in summary.md (default: this process's argv).

    Returns:
        The rows of the matrix, in matrix order (``status == "pending"`` for runs not
        finished, which happens only when the bench is interrupted).

    Raises:
        KeyboardInterrupt: re-raised after cancelling the pending runs, terminating the
            workers and writing summary.md of what finished (results.csv is always current).
        HybridQPError: the results directory is locked by another bench, or results.csv
            there is malformed.
    """
    root = Path(out) if out is not None else config.out
    root.mkdir(parents=True, exist_ok=True)
    n_jobs = config.jobs if jobs is None else jobs
    if n_jobs < 1:
        raise HybridQPError(f"jobs must be >= 1, got {n_jobs}")
    fn: Any = run_fn if run_fn is not None else _default_run
    cmd = command if command is not None else shlex.join(["hybrid-qp", *sys.argv[1:]])
    csv_path = root / RESULTS_CSV
    runs = config.runs(root)
    lock = threading.Lock()
    with _exclusive(root):
        rows = read_results(csv_path)
        done = {_key(r) for r in rows}
        bar = _MatrixProgress(len(runs), sum(r.key in done for r in runs), progress,
                              config.name)

        def record(run: BenchRun, outcome: RunOutcome) -> None:
            with lock:  # only this (parent) process writes results.csv
                log = None
                if outcome.traceback:
                    log = root / "errors" / f"{run.run_dir.name}.txt"
                    log.parent.mkdir(exist_ok=True)
                    write_text_atomic(log, outcome.traceback)
                rows.append(_row(run, outcome, log))
                done.add(run.key)
                write_results(csv_path, rows)
                if outcome.status.startswith("error"):
                    bar.errors += 1
                bar.update(sum(r.key in done for r in runs),
                           f"{run.scenario}/{run.formulation}: {outcome.status}")

        pending = []
        for r in runs:
            if r.key in done:
                continue
            rec = _recover(r)
            if rec is not None:
                record(r, rec)
            else:
                pending.append(r)
        bar.update(len(runs) - len(pending))
        interrupted = False
        try:
            if inline:
                for r in pending:
                    record(r, _execute(_Task(r, fn)))
            elif pending:
                broken = _run_in_pool(pending, min(n_jobs, len(pending)), fn, record)
                for r in broken:  # isolate: who killed the pool?
                    lost = _run_in_pool([r], 1, fn, record)
                    if lost:
                        record(r, RunOutcome(
                            status="error:WorkerDied: the worker process died during the "
                                   "run (killed, crashed or out of memory)",
                            wall_time=float("nan")))
        except KeyboardInterrupt:
            interrupted = True
            raise
        finally:
            cfg_here = replace(config, out=root)
            ordered, n_pending = _matrix_rows(cfg_here, rows)
            machine = machine_info()
            write_text_atomic(root / SUMMARY_MD, summary_markdown(cfg_here, rows, cmd,
                                                                   machine))
            if config.results_md is not None and n_pending == 0 and not interrupted:
                splice_results_md(config.results_md, config.name, config.section,
                                  _body(cfg_here, ordered, cmd, machine, 0))
    return ordered


def cli_bench(args: argparse.Namespace) -> int:
    """``hybrid-qp bench CONFIG [--out DIR] [--jobs N] [--no-progress]``.

    Returns:
        0 when every run of the matrix has a row and none is an error, 1 otherwise.
    """
    config = load_bench(args.config)
    cmd = ["hybrid-qp", "bench", str(args.config)]
    if args.out:
        cmd += ["--out", str(args.out)]
    if args.jobs is not None:
        cmd += ["--jobs", str(args.jobs)]
    if args.no_progress:
        cmd.append("--no-progress")
    previous = None
    if threading.current_thread() is threading.main_thread():
        def _term(signum: int, frame: Any) -> None:
            raise KeyboardInterrupt(f"signal {signum}")

        previous = signal.signal(signal.SIGTERM, _term)  # kill <pid>: stop like Ctrl-C
    try:
        rows = run_bench(config, out=args.out, jobs=args.jobs, progress=not args.no_progress,
                         command=shlex.join(cmd))
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    root = Path(args.out) if args.out else config.out
    n_err = sum(1 for r in rows if r["status"].startswith("error"))
    print(f"{config.name}: {len(rows)} runs, {n_err} error(s) -> {root / RESULTS_CSV}, "
          f"{root / SUMMARY_MD}" + (f", {config.results_md}" if config.results_md else ""))
    return 1 if n_err else 0
