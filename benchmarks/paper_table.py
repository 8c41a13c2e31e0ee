"""The paper's Section 5 figures beside ours, from the paper_circle bench runs.

Reads ``benchmarks/results/paper/runs/paper_circle-<formulation>-r1/metrics.json`` (written by
``hybrid-qp bench benchmarks/bench_paper.toml``) and writes the comparison table.

Usage::

    python benchmarks/paper_table.py --results-md benchmarks/RESULTS.md
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from step_time import splice  # noqa: E402

RUNS = Path(__file__).parent / "results" / "paper" / "runs"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--formulations", nargs="*", default=["paper_pinv", "qp_qpsolvers_daqp"])
    ap.add_argument("--results-md", default=None)
    args = ap.parse_args(argv)
    ms = {f: json.loads((RUNS / f"paper_circle-{f}-r1" / "metrics.json").read_text())
          for f in args.formulations}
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
    cmd = "python benchmarks/paper_table.py " + " ".join(argv if argv is not None
                                                         else sys.argv[1:])
    head = "| quantity | paper | " + " | ".join(f"{f} (ours)" for f in ms) + " | QP target |"
    lines = [f"Command: `{cmd}` (after `hybrid-qp bench benchmarks/bench_paper.toml`); "
             "validity metrics and thresholds: `hybrid_qp/metrics.py`, `hybrid_qp/validity.py`",
             "",
             head, "|---|---:|" + "---:|" * len(ms) + "---:|"]
    for name, paper, fmt, target in rows:
        lines.append(f"| {name} | {paper} | " + " | ".join(fmt(m) for m in ms.values())
                     + f" | {target} |")
    md = "\n".join(lines)
    print(md)
    if args.results_md:
        splice(Path(args.results_md), "paper_table", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
