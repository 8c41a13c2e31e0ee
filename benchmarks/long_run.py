"""Long-run benchmark: several laps of paper_circle without growth in residual, error or memory.

Runs the closed loop for ``--laps`` laps (400 s each), records the resident set size at the
start and the end, and reports per-lap metrics (max / RMS path error of the contacts, max
contact residual, max height error, time walking) from the run's time series, so that any
growth over the laps is visible.

Usage::

    python benchmarks/long_run.py --laps 10 --formulation paper_pinv \\
        --out benchmarks/results/long_run --results-md benchmarks/RESULTS.md
"""

from __future__ import annotations

import argparse
import resource
import sys
from pathlib import Path

import numpy as np

from hybrid_qp.atomic import write_json_atomic
from hybrid_qp.control import load_formulation
from hybrid_qp.metrics import write_metrics
from hybrid_qp.rundir import load_run
from hybrid_qp.sim.path import CirclePath
from hybrid_qp.sim.runner import Simulation
from hybrid_qp.sim.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).parent))
from step_time import machine, splice  # noqa: E402


def rss_mb() -> float:
    """Current resident set size [MB] (from /proc; ru_maxrss as a fallback)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def per_lap(run_dir: Path, period: float) -> list[dict[str, float]]:
    run = load_run(run_dir)
    p = CirclePath(radius=2.5, period=period)
    out = []
    lap = np.floor((run.t - 1e-9) / period).astype(int)
    for k in range(int(lap.max()) + 1):
        sel = lap == k
        errs = []
        for i, leg in enumerate(run.legs):
            lat = 0.445 if run.leg_side(leg) == "left" else -0.445
            c = run.contact[sel, i].astype(bool)
            e = p.radial_error(run.end[sel, i, :2][c], lat)
            errs.append(np.asarray(e))
        e = np.concatenate(errs)
        out.append(dict(lap=k + 1, path_error_max_m=float(e.max()),
                        path_error_rms_m=float(np.sqrt(np.mean(e * e))),
                        contact_residual_max_m=float(np.max(run.contact_residual[sel])),
                        margin_min=float(np.min(run.margin[sel])),
                        walking_s=float(np.sum(run.walking[sel]) * run.dt)))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--laps", type=int, default=10)
    ap.add_argument("--scenario", default="paper_circle")
    ap.add_argument("--formulation", default="paper_pinv")
    ap.add_argument("--out", default="benchmarks/results/long_run")
    ap.add_argument("--results-md", default=None)
    args = ap.parse_args(argv)
    sc = load_scenario(args.scenario)
    sim = Simulation(sc, load_formulation(args.formulation))
    rss0 = rss_mb()
    res = sim.run(Path(args.out) / "run", duration=args.laps * sc.path.period, progress=True)
    write_metrics(res.out_dir)
    rss1 = rss_mb()
    laps = per_lap(res.out_dir, sc.path.period)
    result = dict(scenario=sc.name, formulation=args.formulation, laps=args.laps,
                  status=res.status, steps=res.steps, wall_time_s=res.wall_time,
                  rss_start_mb=rss0, rss_end_mb=rss1, per_lap=laps, machine=machine())
    write_json_atomic(Path(args.out) / "long_run.json", result)
    cmd = "python benchmarks/long_run.py " + " ".join(argv if argv is not None else sys.argv[1:])
    lines = [f"Command: `{cmd}`  ", f"Machine: {result['machine']}  ",
             f"{args.formulation} on {sc.name}, {args.laps} laps "
             f"({args.laps * sc.path.period:.0f} s simulated): status {res.status}, "
             f"{res.steps} steps in {res.wall_time:.0f} s; "
             f"RSS {rss0:.0f} MB at start, {rss1:.0f} MB at the end.", "",
             "| lap | max path error [cm] | RMS path error [cm] | max contact residual [mm] | "
             "min margin | walking [s] |", "|---:|---:|---:|---:|---:|---:|"]
    for r in laps:
        lines.append(f"| {r['lap']} | {100 * r['path_error_max_m']:.2f} | "
                     f"{100 * r['path_error_rms_m']:.2f} | "
                     f"{1000 * r['contact_residual_max_m']:.2f} | "
                     f"{r['margin_min']:.3f} | {r['walking_s']:.1f} |")
    md = "\n".join(lines)
    print(md)
    if args.results_md:
        splice(Path(args.results_md), "long_run", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
