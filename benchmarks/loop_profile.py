"""Where a closed-loop step's time goes: a cProfile of one run, grouped by component.

Runs ``--scenario`` with ``--formulation`` for ``--duration`` seconds under cProfile (after an
unprofiled warm-up run of the same length, which compiles or loads the generated functions
it needs) and prints the cumulative time
per loop step of the loop's parts: the controller's step (and inside it the objective with
the tip-over rates, the QP's data, the backend's solve), eq. (10), the reference (and the
contact clearances it feeds back), the plant's step (its contact solve), the run's own
monitoring (tip-over margin and force angle on the plant's carrying contacts, the next
support's margin) and the time-series row. cProfile slows Python calls, so the absolute
figures are above an unprofiled run's; the shares are what the table is for.

Usage::

    python benchmarks/loop_profile.py --formulation qp_direct_daqp_generated \\
        [--scenario short_bump --duration 12] [--results-md benchmarks/RESULTS.md]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from step_time import machine, splice  # noqa: E402

from hybrid_qp.experiment import run_experiment  # noqa: E402

#: (label, file suffix, function name) of the parts, outermost first; times are cumulative.
PARTS = (
    ("whole loop (runner)", "hybrid_qp/sim/runner.py", "run"),
    ("control step: measure, (10), reference, controller", "hybrid_qp/sim/runner.py",
     "control_step"),
    ("  eq. (10) from the engine (generated)", "hybrid_qp/engine/generated.py", "system"),
    ("  eq. (10) from the engine (Pinocchio)", "hybrid_qp/partition.py", "build"),
    ("  reference (Y', E)", "hybrid_qp/sim/reference.py", "build_reference"),
    ("  controller step (QP)", "hybrid_qp/control/qp.py", "step"),
    ("  controller step (pinv)", "hybrid_qp/control/pinv.py", "step"),
    ("    QP data (objective, rows, CasADi data function)", "hybrid_qp/control/qp.py", "build"),
    ("      objective with the tip-over rates", "hybrid_qp/control/objective.py",
     "evaluate_objective"),
    ("    QP data from the compiled step (generated)", "hybrid_qp/control/qp.py",
     "generated_qp"),
    ("    the compiled step's function call (generated)",
     "hybrid_qp/control/generated_step.py", "__call__"),
    ("    backend solve", "hybrid_qp/control/solvers/base.py", "solve"),
    ("plant step (contact solve)", "hybrid_qp/sim/plant/plant.py", "step"),
    ("monitoring: tip-over margin and force angle of the carrying contacts",
     "hybrid_qp/stability.py", "support_margins"),
    ("monitoring: the next support's margin", "hybrid_qp/stability.py", "tip_margins"),
    ("time-series row", "hybrid_qp/rundir/writer.py", "append"),
    ("contact clearances (terrain queries: the reference's feedback and each row's log)",
     "hybrid_qp/sim/plant/clearance.py", "leg_clearance"),
)


def profile(scenario: str, formulation: str, duration: float
            ) -> tuple[dict[str, float], int, dict[str, float]]:
    """``({label: cumulative seconds}, steps, unprofiled)`` of one profiled run, with
    ``unprofiled`` the wall time per step [s] and the real-time factor of the same run
    without the profiler (after the warm-up)."""
    with tempfile.TemporaryDirectory(prefix="hybrid_qp_loop_profile_") as d:
        # the warm-up meets every mode/phase the profiled run meets, so that compiling or
        # loading generated functions (once per process) falls outside the profile
        run_experiment(scenario, formulation, Path(d) / "warm", progress=False,
                       duration=duration)
        plain = run_experiment(scenario, formulation, Path(d) / "plain", progress=False,
                               duration=duration).metrics
        unprofiled = {"wall_per_step_s": plain["wall_time_s"] / plain["n_steps"],
                      "real_time_factor": plain["real_time_factor"],
                      "step_time_median_s": plain["step_time_median_s"]}
        prof = cProfile.Profile()
        prof.enable()
        res = run_experiment(scenario, formulation, Path(d) / "run", progress=False,
                             duration=duration)
        prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    out: dict[str, float] = {}
    for label, suffix, fn in PARTS:
        # max, not sum: same-named functions of one file nest (the module's run() calls
        # Simulation.run); one function's calls from several places are one entry already
        out[label] = max((v[3] for (file, _, name), v in stats.items()
                          if name == fn and file.replace("\\", "/").endswith(suffix)),
                         default=0.0)
    return out, int(res.metrics["n_steps"]), unprofiled


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="short_bump")
    ap.add_argument("--formulation", default="qp_direct_daqp_generated")
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--results-md", default=None)
    args = ap.parse_args(argv)
    parts, steps, plain = profile(args.scenario, args.formulation, args.duration)
    total = parts[PARTS[0][0]]
    cmd = "python benchmarks/loop_profile.py " + " ".join(argv if argv is not None
                                                          else sys.argv[1:])
    lines = [f"Command: `{cmd}`  ", f"Machine: {machine()}  ",
             f"`{args.scenario}` with `{args.formulation}`, {steps} steps. Without the "
             f"profiler (the same run after a warm-up): {1e6 * plain['wall_per_step_s']:.0f} "
             f"us per loop step, real-time factor {plain['real_time_factor']:.1f}, control "
             f"step median {1e6 * plain['step_time_median_s']:.0f} us (metrics.json). Under "
             "cProfile (cumulative time per loop step; indented rows are parts of the row "
             "above them; the last row's calls fall in several rows above):", "",
             "| part | per step [us] (profiled) | share of the loop |", "|---|---:|---:|"]
    for label, _, _ in PARTS:
        t = parts[label]
        if t == 0.0:
            continue
        name = label.replace("  ", "&nbsp;&nbsp;")
        lines.append(f"| {name} | {1e6 * t / steps:.0f} | {100 * t / total:.0f} % |")
    md = "\n".join(lines)
    print(md)
    if args.results_md:
        splice(Path(args.results_md), f"loop_profile:{args.scenario}:{args.formulation}", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
