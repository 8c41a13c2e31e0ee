"""Time the loop's reference side per step: reference, gait, path progress, clearances.

Runs ``--scenario`` with ``--formulation`` for ``--duration`` seconds (after a short warm-up
run that compiles or loads the generated functions) with the runner's calls of

* ``build_reference`` (the reference ``Y'``, ``E``; it includes its own contact clearances),
* ``leg_clearance`` (the row's logged clearances of the new state),
* ``gait.at`` (walking steps), ``support_plane_attitude`` (the switching criterion),
* ``path.progress_time`` (walking steps)

wrapped by a timer (outermost calls only: a call made inside another timed one counts in
that one). Prints, over the recorded steps of each mode, the median time per call of each
and the median per step of their sum [us]. The wrapping names exist before and after the
reference's optimisation, so the figures are comparable across commits (same machine); the
runner's leg-end positions are no longer the reference's (``KinematicsModel.frame_positions``
since the monitoring's rewrite) and are not timed here.

Usage::

    python benchmarks/reference_time.py [--scenario short_bump] [--formulation
        paper_pinv_generated] [--duration 30]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hybrid_qp.sim import runner
from hybrid_qp.sim.gait import CrawlGait
from hybrid_qp.sim.scenario import load_scenario

RUNNER_NAMES = ("build_reference", "leg_clearance", "support_plane_attitude")


class StepTimer:
    """Per-step, per-name wall times [s] of the wrapped calls (outermost calls only)."""

    def __init__(self) -> None:
        self.steps: list[dict[str, float]] = []
        self.calls: dict[str, list[float]] = defaultdict(list)
        self.modes: list[str] = []
        self._depth = 0

    def new_step(self, mode: str) -> None:
        self.steps.append(defaultdict(float))
        self.modes.append(mode)

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            if self._depth or not self.steps:
                return fn(*args, **kwargs)
            self._depth += 1
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                dt = time.perf_counter() - t0
                self._depth -= 1
                self.steps[-1][name] += dt
                self.calls[name].append(dt)
        return timed


def timed_run(scenario: str, formulation: str, duration: float, out: Path) -> StepTimer:
    """Run once with the reference side's calls timed (:class:`StepTimer`)."""
    timer = StepTimer()
    saved = {n: getattr(runner, n) for n in RUNNER_NAMES}
    saved_at = CrawlGait.at
    sc = load_scenario(scenario)
    path_cls = type(sc.path)
    saved_prog = path_cls.progress_time
    control_step = runner.Simulation.control_step

    def step(self: runner.Simulation, state: Any, t: float, mode: str, *a: Any,
             **k: Any) -> Any:
        out = control_step(self, state, t, mode, *a, **k)
        timer.new_step(mode)  # the next step's calls (the row's clearance is this one's)
        return out

    try:
        for n in RUNNER_NAMES:
            setattr(runner, n, timer.wrap(n, saved[n]))
        CrawlGait.at = timer.wrap("gait.at", saved_at)  # type: ignore[method-assign]
        path_cls.progress_time = timer.wrap("progress_time", saved_prog)  # type: ignore
        runner.Simulation.control_step = step  # type: ignore[method-assign]
        runner.run(sc, formulation, out, duration=duration, progress=False)
    finally:
        for n in RUNNER_NAMES:
            setattr(runner, n, saved[n])
        CrawlGait.at = saved_at  # type: ignore[method-assign]
        path_cls.progress_time = saved_prog  # type: ignore[method-assign]
        runner.Simulation.control_step = control_step  # type: ignore[method-assign]
    return timer


def _median_us(x: list[float]) -> float:
    return 1e6 * statistics.median(x) if x else float("nan")


def report(timer: StepTimer) -> str:
    """Medians per call and per step [us], by mode (the step's mode: its control step's)."""
    names = sorted({n for s in timer.steps for n in s})
    lines = []
    # a step's entries are the calls after its control step: the row's clearance, then the
    # next step's gait and criterion, then the next control step's reference
    for mode in ("rolling", "walking"):
        idx = [i for i, m in enumerate(timer.modes[:-1]) if m == mode]
        if not idx:
            continue
        steps = [timer.steps[i] for i in idx]
        lines.append(f"{mode}: {len(idx)} steps")
        for n in names:
            per = [s[n] for s in steps if n in s]
            lines.append(f"  {n:24s} per step median {_median_us(per):8.1f} us "
                         f"({len(per)} steps)")
        lines.append(f"  {'sum':24s} per step median "
                     f"{_median_us([sum(s.values()) for s in steps]):8.1f} us")
    lines.append("per call (all steps):")
    for n in names:
        lines.append(f"  {n:24s} median {_median_us(timer.calls[n]):8.1f} us "
                     f"({len(timer.calls[n])} calls)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="short_bump")
    ap.add_argument("--formulation", default="paper_pinv_generated")
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="hybrid_qp_reference_time_") as d:
        runner.run(args.scenario, args.formulation, Path(d) / "warm", duration=1.0,
                   progress=False)
        timer = timed_run(args.scenario, args.formulation, args.duration, Path(d) / "run")
    print(f"{args.scenario} / {args.formulation}, {args.duration:g} s")
    print(report(timer))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
