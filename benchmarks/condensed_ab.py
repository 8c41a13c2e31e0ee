"""The condensed QP against the full QP through daqp, on the same recorded steps, one process.

Records ``short_bump``'s control steps once (``step_time.record_problems``), then times
``qp_direct_daqp_generated`` and ``qp_condensed_daqp_generated`` on them in alternating
rounds (``step_time.time_formulation``: kin / build / solve / other per step), and prints per
formulation the median over rounds of each round's median, and the ratio of the step medians.

Usage::

    python benchmarks/condensed_ab.py [--scenario short_bump] [--duration 12] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from step_time import record_problems, time_formulation  # noqa: E402

PAIR = ("qp_direct_daqp_generated", "qp_condensed_daqp_generated")
PARTS = ("kin", "build", "solve", "other", "total")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="short_bump")
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args(argv)
    sim, rec = record_problems(a.scenario, a.duration)
    for name in PAIR:  # warm-up: build/compile/load the step functions
        time_formulation(sim, rec[:50], name)
    got: dict[str, dict[str, list[float]]] = {n: {p: [] for p in PARTS} for n in PAIR}
    fails: dict[str, int] = dict.fromkeys(PAIR, 0)
    for k in range(a.rounds):
        for name in (PAIR if k % 2 == 0 else PAIR[::-1]):
            r = time_formulation(sim, rec, name)
            fails[name] += r["failures"]
            for p in PARTS:
                got[name][p].append(r[p]["median_us"])
    print(f"{a.scenario}, {len(rec)} steps, {a.rounds} alternating rounds; medians [us]")
    print(f"{'formulation':32s}" + "".join(f"{p:>8s}" for p in PARTS) + "  failures")
    for name in PAIR:
        print(f"{name:32s}" + "".join(f"{statistics.median(got[name][p]):8.1f}"
                                      for p in PARTS) + f"  {fails[name]}")
    d, c = (statistics.median(got[n]["total"]) for n in PAIR)
    print(f"step ratio condensed / direct: {c / d:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
