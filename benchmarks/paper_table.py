"""The paper's Section 5 figures beside ours, from the paper_circle bench runs.

Reads the runs' metrics from ``benchmarks/results/paper/results.csv`` (written by
``hybrid-qp bench benchmarks/bench_paper.toml``; committed, so the table is rebuilt from a
clean checkout) and writes the comparison table. Its last row says what the paper's tip-over
optimisation adds, from ``benchmarks/results/tip_circle/results.csv`` (``hybrid-qp bench
benchmarks/bench_tip_circle.toml``): the same circle with the ``tipover`` sets (the body's
horizontal position in the null space), without (k_to = 0) and with it (k_to = 10).

Usage::

    python benchmarks/paper_table.py --results-md benchmarks/RESULTS.md
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from step_time import splice  # noqa: E402

RESULTS = Path(__file__).parent / "results"
TIP_BASE = {"pinv": "pinv_tipover", "qp": "qp_tipover_daqp"}
"""The tipover-set formulation of the tip-over ablation per kind of formulation."""


def _number(x: str) -> object:
    if x == "":
        return None
    for cast in (int, float):
        try:
            return cast(x)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(x.lower(), x)


def read_metrics(bench: str, scenario: str = "paper_circle") -> dict[str, dict]:
    """``{formulation: metrics}`` of one bench's rows for ``scenario`` (results.csv, un-flattened:
    dotted keys back to dicts, ``;``-lists back to lists)."""
    out: dict[str, dict] = {}
    path = RESULTS / bench / "results.csv"
    if not path.exists():
        return out
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if row["scenario"] != scenario or row.get("repeat", "1") != "1":
                continue
            m: dict = {}
            for k, v in row.items():
                head, _, tail = k.partition(".")
                if tail:
                    m.setdefault(head, {})[tail] = _number(v)
                else:
                    m[k] = _number(v)
            m["violations"] = [x for x in (row.get("violations") or "").split(";") if x]
            out[row["formulation"]] = m
    return out


def tip_row(formulation: str, tip: dict[str, dict]) -> str:
    """``k_to = 0: <min margin>, <events> -> k_to = 10: ...`` for the formulation's kind."""
    base = TIP_BASE["pinv" if "pinv" in formulation else "qp"]
    parts = []
    for k in ("0", "10"):
        m = tip.get(f"{base}-kto{k}-kns1")
        if m is None:
            return "n/a (bench_tip_circle not run)"
        t = m.get("first_tip_over_t_s")
        end = f", tipped at {t:.0f} s" if m.get("tipped_over") and t is not None else ""
        parts.append(f"k_to {k}: {m['min_margin']:.3f}, {m['tip_over_events']}{end}")
    return " -> ".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--formulations", nargs="*", default=["paper_pinv", "qp_qpsolvers_daqp"])
    ap.add_argument("--results-md", default=None)
    args = ap.parse_args(argv)
    have = read_metrics("paper")
    missing = [f for f in args.formulations if f not in have]
    if missing:
        print(f"paper_table: no paper_circle row for {', '.join(missing)} in "
              f"{RESULTS / 'paper' / 'results.csv'}", file=sys.stderr)
        return 2
    ms = {f: have[f] for f in args.formulations}
    tip = read_metrics("tip_circle")
    def mm(x: float | None) -> str:
        return "n/a" if x is None else f"{1000 * x:.1f}"

    def high(m: dict) -> str:
        h = m.get("highest_terrain_m") or {}
        return " / ".join("n/a" if h.get(s) is None else f"{100 * h[s]:.1f}"
                          for s in ("left", "right"))

    rows = [
        ("run status (validity checks)", "-",
         lambda m: m["status"] + (f": {', '.join(m['violations'])}" if m.get("violations")
                                  else ""), "completed"),
        ("circle completed (laps)", "yes", lambda m: f"{m['circle_fraction']:.3f}", "1"),
        ("max path error of the wheels/feet [cm]", "~5",
         lambda m: f"{100 * m['path_error_max_m']:.1f}", "<= 5"),
        ("RMS path error [cm]", "-", lambda m: f"{100 * m['path_error_rms_m']:.1f}", "-"),
        ("max body roll / pitch [deg]", "~10 / ~5",
         lambda m: f"{m['max_roll_deg']:.1f} / {m['max_pitch_deg']:.1f}", "<= 10 / <= 5"),
        ("walking cycle [s] (min / mean)", "~3.5",
         lambda m: f"{m['min_cycle_s']:.2f} / {m['mean_cycle_s']:.2f}", "-"),
        ("time walking [s], mode switches", "-",
         lambda m: f"{m['time_walking_s']:.1f}, {m['mode_switches']}", "-"),
        ("joint-limit violations (steps)", "-", lambda m: f"{m['limit_violation_steps']}", "0"),
        ("min tip-over margin (min lambda_i), tip-overs", "-",
         lambda m: f"{m['min_margin']:.3f}, {m['tip_over_events']}", "> 0, 0"),
        ("joint-rate saturations (steps), worst commanded / limit", "-",
         lambda m: f"{m.get('rate_violation_steps')}, {m.get('rate_worst_ratio') or 0:.2f}",
         "0"),
        ("max penetration / max hover of carrying contacts [mm]", "-",
         lambda m: f"{mm(m.get('max_penetration_m'))} / {mm(m.get('max_hover_m'))}",
         "<= 2 / <= 2"),
        ("max one-step body jump beyond commanded [mm], [deg]", "-",
         lambda m: f"{mm(m.get('max_body_jump_m'))}, {m.get('max_body_jump_deg') or 0:.2f}",
         "<= 5, <= 0.5"),
        ("highest terrain met by carrying contacts, left / right track [cm]", "~20",
         high, ">= 15"),
    ]
    tip_rows = [("what the tip-over optimisation adds: min margin, tip-over events with the "
                 "tipover sets, without -> with it (bench_tip_circle)", "-",
                 lambda m: tip_row(m["formulation"], tip), "> 0, 0")]
    cmd = "python benchmarks/paper_table.py " + " ".join(argv if argv is not None
                                                         else sys.argv[1:])
    head = "| quantity | paper | " + " | ".join(f"{f} (ours)" for f in ms) + " | QP target |"
    lines = [f"Command: `{cmd}` (after `hybrid-qp bench benchmarks/bench_paper.toml` and "
             "`hybrid-qp bench benchmarks/bench_tip_circle.toml`); "
             "validity metrics and thresholds: `hybrid_qp/metrics.py`, `hybrid_qp/validity.py`",
             "",
             head, "|---|---:|" + "---:|" * len(ms) + "---:|"]
    for name, paper, fmt, target in rows + tip_rows:
        lines.append(f"| {name} | {paper} | " + " | ".join(fmt(m) for m in ms.values())
                     + f" | {target} |")
    md = "\n".join(lines)
    print(md)
    if args.results_md:
        splice(Path(args.results_md), "paper_table", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
