"""Per-step controller cost of the 6-legged rover against the 4-legged SILO4, one process.

Records the control steps of ``short_bump`` (SILO4) and ``rover_bumps`` (the rover: six
wheel legs with steering, passive suspension) once each (``step_time.record_problems``, the
paper law in the loop), then replays both through each formulation in alternating rounds
(``step_time.time_formulation``: eq. (10), the QP's data, the solve and the rest of the
step), and prints per formulation and robot the median over rounds of each round's step
median, and the ratio rover / SILO4 (issue 12: <= 1.5).

Usage::

    python benchmarks/robot_step_ratio.py [--duration 12] [--rounds 5] \\
        [--results-md benchmarks/RESULTS.md]
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from step_time import machine, record_problems, splice, time_formulation  # noqa: E402

ROBOTS = (("silo4", "short_bump"), ("rover", "rover_bumps"))
FORMULATIONS = ("paper_pinv_generated", "qp_direct_daqp_generated", "paper_pinv",
                "qp_qpsolvers_daqp")
TARGET = 1.5


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--formulations", nargs="*", default=list(FORMULATIONS))
    ap.add_argument("--results-md", default=None)
    a = ap.parse_args(argv)
    recs = {robot: record_problems(sc, a.duration) for robot, sc in ROBOTS}
    for name in a.formulations:  # warm-up: build/compile/load the step functions
        for sim, rec in recs.values():
            time_formulation(sim, rec, name)
    med: dict[tuple[str, str], list[float]] = {}
    fails: dict[tuple[str, str], int] = {}
    for k in range(a.rounds):
        for name in a.formulations:
            for robot, _ in (ROBOTS if k % 2 == 0 else ROBOTS[::-1]):
                sim, rec = recs[robot]
                r = time_formulation(sim, rec, name)
                med.setdefault((name, robot), []).append(r["total"]["median_us"])
                fails[(name, robot)] = fails.get((name, robot), 0) + r["failures"]
    steps = {robot: len(rec) for robot, (_, rec) in recs.items()}
    lines = [f"Recorded steps: SILO4 `short_bump` {steps['silo4']}, rover `rover_bumps` "
             f"{steps['rover']} ({a.duration:g} s each); {a.rounds} alternating rounds in one "
             "process; step = eq. (10) + the whole controller step; medians over rounds of "
             "each round's median [us].", "",
             "| formulation | SILO4 step [us] | rover step [us] | rover / SILO4 | "
             f"target <= {TARGET} | failures (SILO4 / rover) |",
             "|---|---:|---:|---:|---|---:|"]
    for name in a.formulations:
        s, r = (statistics.median(med[(name, robot)]) for robot, _ in ROBOTS)
        ratio = r / s
        lines.append(f"| {name} | {s:.1f} | {r:.1f} | {ratio:.2f} | "
                     f"{'met' if ratio <= TARGET else 'not met'} | "
                     f"{fails[(name, 'silo4')]} / {fails[(name, 'rover')]} |")
    cmd = "python benchmarks/robot_step_ratio.py " + " ".join(argv or sys.argv[1:])
    body = "\n".join([f"Command: `{cmd.strip()}`  ", f"Machine: {machine()}  ", "", *lines])
    print(body)
    if a.results_md:
        splice(Path(a.results_md), "robot_step_ratio", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
