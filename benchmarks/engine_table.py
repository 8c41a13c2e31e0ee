"""Every closed-loop metric of paper_circle, generated engine against Pinocchio.

Reads ``benchmarks/results/engines/results.csv`` (``hybrid-qp bench
benchmarks/bench_engines.toml``) and ``benchmarks/results/paper/results.csv`` (``hybrid-qp
bench benchmarks/bench_paper.toml``, the Pinocchio-engine runs) and writes, per pair, both
statuses, how many numeric metrics were compared (timing and wall-clock entries excluded, as
``compare_runs.py`` excludes them),
and the largest difference ``|a - b| / max(1, |a|, |b|)`` and where it is. (Timing is not
compared here: the two benches ran at different times; ``benchmarks/step_time.py`` times the
engines in one run.)

Usage::

    python benchmarks/engine_table.py [--results-md benchmarks/RESULTS.md]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from compare_runs import _flat, _timing  # noqa: E402
from paper_table import read_metrics  # noqa: E402
from step_time import splice  # noqa: E402

PAIRS = (("paper_pinv", "paper_pinv_generated"),
         ("qp_qpsolvers_daqp", "qp_qpsolvers_daqp_generated"),
         ("qp_qpsolvers_daqp", "qp_direct_daqp_generated"))
"""(reference run in bench_paper, run in bench_engines)."""

def compare(a: dict, b: dict) -> tuple[int, float, str]:
    """(metrics compared, largest relative difference, its key)."""
    fa, fb = _flat(a), _flat(b)
    n, worst, where = 0, 0.0, "-"
    for k, va in fa.items():
        if _timing(k) or isinstance(va, bool):
            continue
        vb = fb.get(k)
        if not isinstance(va, (int, float)) or not isinstance(vb, (int, float)):
            continue
        if math.isnan(va) and math.isnan(vb):
            continue
        d = abs(va - vb) / max(1.0, abs(va), abs(vb))
        n += 1
        if d > worst:
            worst, where = d, k
    return n, worst, where


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results-md", default=None)
    args = ap.parse_args(argv)
    ref, gen = read_metrics("paper"), read_metrics("engines")
    cmd = "python benchmarks/engine_table.py " + " ".join(argv if argv is not None
                                                          else sys.argv[1:])
    lines = [f"Command: `{cmd}` (after `hybrid-qp bench benchmarks/bench_paper.toml` and "
             "`hybrid-qp bench benchmarks/bench_engines.toml`)", "",
             "| reference (Pinocchio) | compared run | statuses | metrics compared "
             "| largest difference (relative) | where |", "|---|---|---|---:|---:|---|"]
    for a_name, b_name in PAIRS:
        a, b = ref.get(a_name), gen.get(b_name)
        if a is None or b is None:
            lines.append(f"| {a_name} | {b_name} | not run | | | |")
            continue
        n, worst, where = compare(a, b)
        lines.append(f"| {a_name} | {b_name} | {a['status']} / {b['status']} | {n} "
                     f"| {worst:.1e} | {where} |")
    md = "\n".join(lines)
    print(md)
    if args.results_md:
        splice(Path(args.results_md), "engine_table", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
