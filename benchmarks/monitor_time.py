"""Time of the closed loop's own work: monitoring, the time-series row, the runner's overhead.

Two measures, both through APIs that every version of the package has (so the script, run
with ``PYTHONPATH`` at another checkout, times that checkout: before/after comparable):

* ``own work per loop step``: one unprofiled run of ``--scenario`` x ``--formulation`` in
  which every call the loop makes into *other* parts (the plant's step and measurement, the
  control step, the gait and the mode switcher, the path's progress, the clearances, the
  support-plane attitude, the arm tasks) is timed; a step's own work is its wall time (from
  one ``ProgressBar.update`` to the next) minus those calls. What is left is the runner's
  loop body: the tip-over margin and force angle on the carrying contacts (and the next
  support's margin the gait is given), the leg-end poses, the attitude, the body jump, the
  row and the writer. Median and mean over the steps (the mean carries the writer's chunk
  flushes); the timing wrappers add about 0.2 us per wrapped call to it.
* ``per call``: the monitoring of one support as the loop does it (:func:`monitoring`), and
  ``tip_over`` and ``force_angle`` on their own, on the supports the run judged; and
  ``RunWriter.append`` of the run's rows into a fresh run directory (per row: the appends
  and the closing flush over the number of rows).

Usage::

    python benchmarks/monitor_time.py [--scenario short_bump] \\
        [--formulation paper_pinv_generated] [--duration 12] [--rounds 3]
"""

from __future__ import annotations

import argparse
import functools
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import hybrid_qp
import hybrid_qp.sim.runner as runner
from hybrid_qp import stability
from hybrid_qp.control.formulation import load_formulation
from hybrid_qp.rundir import RunHeader, RunWriter, StepRecord
from hybrid_qp.sim.scenario import load_scenario

#: The loop's calls into other parts: (attribute of the Simulation, method name).
FOREIGN_METHODS = (("plant", "step"), ("plant", "measure"), ("gait", "at"), ("gait", "start"),
                   ("gait", "next_swing"), ("switcher", "update"))
#: Functions of other modules the runner calls through its own namespace.
FOREIGN_FUNCTIONS = ("leg_clearance", "support_plane_attitude", "arm_task_errors")


class _Clock:
    """Sums the time spent in outermost wrapped calls, and marks the ends of the steps."""

    def __init__(self) -> None:
        self.depth = 0
        self.foreign = 0.0
        self.steps: list[tuple[float, float]] = []  # (end of step [s], foreign time in it [s])

    def wrap(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def timed(*args: Any, **kwargs: Any) -> Any:
            if self.depth:
                return fn(*args, **kwargs)
            self.depth = 1
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.foreign += time.perf_counter() - t0
                self.depth = 0
        return timed

    def step_done(self) -> None:
        self.steps.append((time.perf_counter(), self.foreign))
        self.foreign = 0.0

    def own_times(self) -> list[float]:
        """Per step after the first: wall time minus the wrapped calls [s]."""
        s = self.steps
        return [s[k][0] - s[k - 1][0] - s[k][1] for k in range(1, len(s))]


def _simulation(scenario: str, formulation: str) -> runner.Simulation:
    return runner.Simulation(load_scenario(scenario), load_formulation(formulation))


def own_work(scenario: str, formulation: str, duration: float, out: Path) -> list[float]:
    """Per-step own work [s] of one run (see the module docstring)."""
    sim = _simulation(scenario, formulation)
    clock = _Clock()
    for owner, name in FOREIGN_METHODS:
        obj = getattr(sim, owner)
        setattr(obj, name, clock.wrap(getattr(obj, name)))
    sim.control_step = clock.wrap(sim.control_step)  # type: ignore[method-assign]
    path = sim.scenario.path
    object.__setattr__(path, "progress_time", clock.wrap(path.progress_time))
    saved = {name: getattr(runner, name) for name in FOREIGN_FUNCTIONS + ("ProgressBar",)}

    class Bar:
        enabled = True  # the loop may skip update() of a bar that draws nothing

        def __init__(self, *args: Any, **kwargs: Any) -> None:
            pass

        def update(self, k: int, extra: str = "") -> None:
            clock.step_done()

    try:
        for name in FOREIGN_FUNCTIONS:
            setattr(runner, name, clock.wrap(saved[name]))
        runner.ProgressBar = Bar  # type: ignore[assignment, misc]
        sim.run(out, duration=duration, progress=False)
    finally:
        for name, fn in saved.items():
            setattr(runner, name, fn)
    return clock.own_times()


def recorded_inputs(scenario: str, formulation: str, duration: float, out: Path
                    ) -> tuple[list[tuple[Any, ...]], list[StepRecord], RunHeader, float]:
    """``(monitoring inputs (contacts_B, com_B, up_B), rows, header, total mass)`` of one
    run: the supports the loop judged (``Simulation._contact_points_B``) and its rows."""
    supports: list[tuple[Any, ...]] = []
    rows: list[StepRecord] = []
    headers: list[RunHeader] = []
    sim = _simulation(scenario, formulation)
    points = sim._contact_points_B

    def contact_points_B(state: Any, legs: list[int]) -> Any:
        P, c = points(state, legs)
        supports.append((P, c, state.T_world_B.rotation.T @ np.array([0.0, 0.0, 1.0])))
        return P, c

    class Writer(RunWriter):
        def __init__(self, out_dir: Any, header: RunHeader, *args: Any, **kw: Any) -> None:
            headers.append(header)
            super().__init__(out_dir, header, *args, **kw)

        def append(self, record: StepRecord) -> None:
            rows.append(record)
            super().append(record)

    sim._contact_points_B = contact_points_B  # type: ignore[method-assign]
    saved = runner.RunWriter
    try:
        runner.RunWriter = Writer  # type: ignore[misc]
        sim.run(out, duration=duration, progress=False)
    finally:
        runner.RunWriter = saved  # type: ignore[misc]
    return supports, rows, headers[0], sim.model.total_mass


def monitoring(mass: float) -> Callable[..., Any]:
    """The loop's monitoring of one support: ``support_margins`` where the package has it,
    else (before it) ``up_in_body``'s check, ``tip_over`` and ``force_angle``."""
    fast = getattr(stability, "support_margins", None)
    if fast is not None:
        return lambda P, c, up: fast(P, c, up, mass)

    def old(P: Any, c: Any, up: Any) -> Any:
        R = np.eye(3)  # up_in_body's rotation check, on a matrix of the same size
        stability.up_in_body(R)
        tip = stability.tip_over(P, c, up)
        return tip.margin, tip.Lambda_to, stability.force_angle(P, c, up, mass).margin
    return old


def per_call(fn: Callable[..., Any], inputs: list[tuple[Any, ...]], reps: int = 3) -> float:
    """Median over the inputs of the best of ``reps`` calls [s]."""
    times = []
    for args in inputs:
        best = float("inf")
        for _ in range(reps):
            t0 = time.perf_counter()
            fn(*args)
            best = min(best, time.perf_counter() - t0)
        times.append(best)
    return statistics.median(times)


def row_time(rows: list[StepRecord], header: RunHeader, out: Path) -> tuple[float, float]:
    """``(median append [s], (all appends + close) / rows [s])`` into a fresh run directory."""
    w = RunWriter(out, header, {"status": "running"})
    times = []
    t_all = time.perf_counter()
    for r in rows:
        t0 = time.perf_counter()
        w.append(r)
        times.append(time.perf_counter() - t0)
    w.close({"status": "completed"})
    return statistics.median(times), (time.perf_counter() - t_all) / len(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="short_bump")
    ap.add_argument("--formulation", default="paper_pinv_generated")
    ap.add_argument("--duration", type=float, default=12.0)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
    us = 1e6
    print(f"package: {Path(hybrid_qp.__file__).parent}")
    with tempfile.TemporaryDirectory(prefix="hybrid_qp_monitor_time_") as d:
        supports, rows, header, mass = recorded_inputs(args.scenario, args.formulation,
                                                       args.duration, Path(d) / "rec")
        for r in range(args.rounds):
            own = own_work(args.scenario, args.formulation, args.duration, Path(d) / f"o{r}")
            t_mon = per_call(monitoring(mass), supports)
            t_tip = per_call(stability.tip_over, supports)
            t_fa = per_call(lambda P, c, up: stability.force_angle(P, c, up, mass), supports)
            t_row, t_row_all = row_time(rows, header, Path(d) / f"w{r}")
            print(f"round {r}: own work per loop step median {us * statistics.median(own):.1f}"
                  f" us, mean {us * statistics.mean(own):.1f} us ({len(own)} steps); "
                  f"monitoring {us * t_mon:.1f} us/step (tip_over {us * t_tip:.1f} us/call, "
                  f"force_angle {us * t_fa:.1f} us/call; {len(supports)} supports); row: "
                  f"append median {us * t_row:.1f} us, (appends + close) / rows "
                  f"{us * t_row_all:.1f} us ({len(rows)} rows)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
