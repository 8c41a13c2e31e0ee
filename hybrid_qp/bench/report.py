"""The bench in Markdown: the results table, ``summary.md`` and the RESULTS.md splice.

``summary.md`` is a title, the bench file, its description, then the body that is also
spliced into a RESULTS.md file: the command, the matrix (finished, errors, pending), the
machine, one table line per run (``pending`` for a run without a row) and what the metrics
mean. Cells come from ``results.csv`` rows (:mod:`hybrid_qp.bench.results`); a missing or
non-finite value is ``n/a``. Lengths are shown in [cm], angles in [deg], step times in [us].

The splice puts ``### section`` and the body between ``<!-- bench:NAME:start -->`` and
``<!-- bench:NAME:end -->``, keeping every byte outside the markers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

from hybrid_qp.atomic import write_text_atomic
from hybrid_qp.bench.config import BenchConfig
from hybrid_qp.bench.machine import PACKAGES, machine_info
from hybrid_qp.bench.results import matrix_rows
from hybrid_qp.exceptions import ScenarioError

__all__ = ["SUMMARY_MD", "report_body", "results_table", "splice_results_md",
           "summary_markdown"]

SUMMARY_MD = "summary.md"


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


def _jump(row: dict[str, str]) -> str:
    """``max_body_jump_m`` [mm] / ``max_body_jump_deg`` [deg] (n/a where missing)."""
    m, d = _num(row, "max_body_jump_m"), _num(row, "max_body_jump_deg")
    if m is None and d is None:
        return "n/a"
    return f"{_fmt(m, '.1f', 1e3)} / {_fmt(d, '.2f')}"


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
    ("validity violations", lambda r: _md(", ".join(
        v for v in r.get("violations", "").split(";") if v) or "-")),
    ("fraction completed", lambda r: _fmt(_num(r, "fraction_completed"), ".3f")),
    ("path covered", lambda r: _fmt(_num(r, "path_fraction"), ".3f")),
    ("max path error [cm]", lambda r: _fmt(_num(r, "path_error_max_m"), ".2f", 100.0)),
    ("RMS path error [cm]", lambda r: _fmt(_num(r, "path_error_rms_m"), ".2f", 100.0)),
    ("max roll / pitch [deg]", lambda r: _pair(r, "max_roll_deg", "max_pitch_deg", ".2f")),
    ("min tip-over margin", lambda r: _fmt(_num(r, "min_margin"), ".3f")),
    ("max penetration / hover [mm]",
     lambda r: _pair(r, "max_penetration_m", "max_hover_m", ".1f", 1e3)),
    ("max body jump [mm] / [deg]", lambda r: _jump(r)),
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


def report_body(config: BenchConfig, rows: Sequence[dict[str, str]], command: str,
                machine: dict[str, str], n_pending: int) -> str:
    """The command, the matrix, the machine, the table of ``rows`` and what the metrics mean.

    Args:
        config: The bench.
        rows: The matrix's rows in order (:func:`~hybrid_qp.bench.results.matrix_rows`).
        command: The command line that produced the results.
        machine: :func:`~hybrid_qp.bench.machine.machine_info`.
        n_pending: How many runs of the matrix have no row yet.
    """
    n_err = sum(1 for r in rows if r.get("status", "").startswith("error"))
    n_runs = len(config.runs())
    dur = (f"duration override {config.duration:g} s" if config.duration is not None
           else "each scenario's own duration")
    shape = (f"{len(config.scenarios)} scenario(s) x {len(config.formulations)} "
             "formulation(s)" if config.cells is None else
             f"{len(config.pairs())} cells of {len(config.scenarios)} scenario and "
             f"{len(config.formulations)} formulation variant(s) (sweeps: each row's "
             "overrides in results.csv)")
    lines = [
        f"Command: `{command}`",
        "",
        f"Matrix: {shape} x {config.repeat} repeat(s) = {n_runs} runs, {dur}; "
        f"{n_runs - n_pending} finished ({n_err} error(s)), {n_pending} pending.",
        "",
        f"Machine: {machine.get('platform', '?')}; CPU {machine.get('cpu', '?')}, "
        f"{machine.get('cores', '?')} cores; Python {machine.get('python', '?')}; "
        + ", ".join(f"{p} {machine.get(p, 'n/a')}" for p in PACKAGES)
        + (f"; hybrid_qp {machine.get('hybrid_qp', 'n/a')}"
           + (f" ({machine['commit']})" if "commit" in machine else "")) + ".",
        "",
        results_table(rows, with_repeat=config.repeat > 1),
        "Metrics as defined in hybrid_qp/metrics.py: path errors are the sideways distances of "
        "the legs in contact from their side tracks (radial on a circle); limit violations "
        "count steps with a joint beyond its limits; step time is one whole control step "
        "(measure, build, solve); real-time factor = simulated / wall time.",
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
    ordered, n_pending = matrix_rows(config, rows)
    title = f"# Bench `{config.name}`"
    head = [title, "", f"Bench file: `{config.source}`"]
    if config.description:
        head += ["", config.description]
    return "\n".join(head) + "\n\n" + report_body(config, ordered, command,
                                                   machine or machine_info(), n_pending)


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
