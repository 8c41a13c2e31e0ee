"""Export every QP of a closed-loop run as a test set of :class:`qpsolvers.Problem` files.

``export_qps(scenario, formulation, out_dir)`` runs the closed loop of
:class:`hybrid_qp.sim.runner.Simulation` unchanged and records, at every control step, the
QP the controller handed to its backend and the solution the backend returned, so that
anyone can benchmark QP solvers on hybrid_qp's real problems::

    OUT/step_000123.npz            the QP of control step 123 (t = 123 dt), written by
                                   QPProblem.save: qpsolvers.Problem.load(path) reads it
    OUT/step_000123.solution.npz   x (n,), found, status, solver, primal_residual,
                                   solve_time [s], iterations (-1: not reported), t [s],
                                   and when present: warm_start (n,), y, z, z_box (duals,
                                   qpsolvers convention)
    OUT/index.json                 scenario, formulation, solver, dt, and per step: file,
                                   step, t, mode, phase, n, n_eq, n_ineq, found, status,
                                   objective (1/2 x'Px + q'x of the recorded x, or null)
    OUT/run/                       the run directory of the same run (sim/runner.py)

Recording does not modify the controller: the backend object ``controller.solver`` is
replaced by a :class:`RecordingSolver` that delegates every call, and
``Simulation.controller`` by a thin proxy that notes the step's time, mode and phase before
delegating ``step``. A step whose QP reaches no backend is not in the set: the pinv
fallback calls none, and a scenario's injected solver fault (``[faults.solver]``, through
the controller's fault hook) replaces the backend call. A failed backend solve is in the
set (``found`` False, ``x`` NaN), which is also a useful test case.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_qp.control.base import ControlProblem, StepResult
from hybrid_qp.control.formulation import FormulationConfig, load_formulation
from hybrid_qp.control.solvers import QPProblem, QPSolution
from hybrid_qp.exceptions import FormulationError, OutputError
from hybrid_qp.output import (
    DirectoryLock,
    check_output_path,
    check_replaceable,
    json_marker,
    made_by_us,
    remove_own_directory,
)
from hybrid_qp.rundir.writer import OWN_ENTRY
from hybrid_qp.sim.scenario import Scenario, load_scenario, planned_steps

__all__ = ["RecordingSolver", "ExportedStep", "export_qps", "cli_export", "INDEX_JSON"]

INDEX_JSON = "index.json"


@dataclass
class ExportedStep:
    """One recorded QP (an entry of ``index.json``)."""

    file: str
    step: int
    t: float
    mode: str
    phase: str
    n: int
    n_eq: int
    n_ineq: int
    found: bool
    status: str
    objective: float | None


@dataclass
class _Clock:
    """What the controller proxy knows about the current step."""

    t: float = 0.0
    mode: str = ""
    phase: str = ""
    solves_this_step: int = 0


class _ControllerProxy:
    """Delegates to the controller; notes ``t``, mode and phase of each step first."""

    def __init__(self, inner: Any, clock: _Clock) -> None:
        self._inner = inner
        self._clock = clock
        self.name = getattr(inner, "name", "controller")

    def step(self, problem: ControlProblem) -> StepResult:
        part = problem.system.part
        self._clock.t, self._clock.mode, self._clock.phase = problem.t, part.mode, part.phase
        self._clock.solves_this_step = 0
        return self._inner.step(problem)

    def reset(self) -> None:
        self._inner.reset()

    def __getattr__(self, item: str) -> Any:
        return getattr(self._inner, item)


@dataclass
class RecordingSolver:
    """Wraps a QP backend: every :meth:`solve` is delegated, then saved to ``out_dir``.

    Attributes:
        inner: The wrapped backend (a :class:`~hybrid_qp.control.solvers.QPSolver` or any
            object with ``solve(problem, warm_start=None)``).
        out_dir: Where the files go.
        dt: Control period [s] (step index = round(t / dt)).
        every: Record every ``every``-th control step.
        steps: The recorded steps so far.
    """

    inner: Any
    out_dir: Path
    dt: float
    every: int = 1
    clock: _Clock = field(default_factory=_Clock)
    steps: list[ExportedStep] = field(default_factory=list)

    @property
    def name(self) -> str:
        return str(getattr(self.inner, "name", "solver"))

    def __getattr__(self, item: str) -> Any:
        # only reached for attributes the dataclass does not have (options, primal_tol, ...)
        if item == "inner":
            raise AttributeError(item)
        return getattr(self.inner, item)

    def solve(self, problem: QPProblem, warm_start: np.ndarray | None = None) -> QPSolution:
        sol = self.inner.solve(problem, warm_start=warm_start)
        k = int(round(self.clock.t / self.dt))
        self.clock.solves_this_step += 1
        if k % self.every == 0:
            self._save(k, problem, warm_start, sol)
        return sol

    def _save(self, k: int, problem: QPProblem, warm_start: np.ndarray | None,
              sol: QPSolution) -> None:
        stem = f"step_{k:06d}" + ("" if self.clock.solves_this_step == 1
                                  else f"_{self.clock.solves_this_step}")
        path = problem.save(self.out_dir / f"{stem}.npz")
        x = np.asarray(sol.x, dtype=float)
        data: dict[str, Any] = {  # (n,) arrays and 0-d scalars
            "x": x, "found": np.array(bool(sol.found)), "status": np.array(str(sol.status)),
            "solver": np.array(str(sol.solver)),
            "primal_residual": np.array(float(sol.primal_residual)),
            "solve_time": np.array(float(sol.solve_time)),
            "iterations": np.array(-1 if sol.iterations is None else int(sol.iterations)),
            "t": np.array(float(self.clock.t)),
        }
        if warm_start is not None:
            data["warm_start"] = np.asarray(warm_start, dtype=float)
        if sol.duals is not None:
            for key in ("y", "z", "z_box"):
                v = getattr(sol.duals, key)
                if v is not None:
                    data[key] = np.asarray(v, dtype=float)
        np.savez(self.out_dir / f"{stem}.solution.npz", **data)
        obj = problem.objective(x) if np.all(np.isfinite(x)) else None
        self.steps.append(ExportedStep(
            file=path.name, step=k, t=float(self.clock.t), mode=self.clock.mode,
            phase=self.clock.phase, n=problem.n, n_eq=problem.n_eq, n_ineq=problem.n_ineq,
            found=bool(sol.found), status=str(sol.status), objective=obj))


def _own_entry(name: str) -> bool:
    """An entry an export writes: its index, step files, and its run directory's files."""
    top, _, rest = name.partition("/")
    if top in ("run", "run.partial"):
        return not rest or OWN_ENTRY(rest)
    return (not rest and (name == INDEX_JSON or name.startswith(f".{INDEX_JSON}.")
                          or (name.startswith("step_") and name.endswith(".npz"))))


def _prepare_out(out_dir: str | Path, force: bool) -> Path:
    """The export directory, new or (with ``force``) an earlier export emptied of its files."""
    action = "write the QP export"
    out = check_output_path(out_dir, action)
    if check_replaceable(out, action, ours=lambda d: made_by_us(d, INDEX_JSON,
                                                                 json_marker("steps")),
                         own=_own_entry, force=force, kind="QP export", writer="export",
                         what="an earlier export"):
        remove_own_directory(out, _own_entry, action)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(out, action, exc.strerror or str(exc)) from None
    return out


def export_qps(scenario: str | Path | Scenario, formulation: str | Path | FormulationConfig,
               out_dir: str | Path, duration: float | None = None, every: int = 1, *,
               progress: bool = False, force: bool = False) -> list[Path]:
    """Run the closed loop and save each control step's QP and its recorded solution.

    Args:
        scenario: Scenario name, path or object.
        formulation: A ``qp`` formulation (name, path or object).
        out_dir: Output directory: new or empty, or an earlier export that ``force`` replaces (only
            the files an export writes are removed; anything else is refused).
        duration: Override of the scenario duration [s].
        every: Keep every ``every``-th control step (>= 1).
        progress: Progress bar of the run on stderr.

    Returns:
        The problem files (``step_NNNNNN.npz``) in step order.

    Raises:
        FormulationError: the formulation is not a QP one, or ``every < 1``.
    """
    from hybrid_qp.atomic import write_json_atomic
    from hybrid_qp.metrics import write_metrics
    from hybrid_qp.sim.runner import Simulation

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    fc = formulation if isinstance(formulation, FormulationConfig) else \
        load_formulation(formulation)
    if fc.kind != "qp":
        raise FormulationError(f"QP export needs a 'qp' formulation, {fc.name!r} is "
                               f"{fc.kind!r}", fc.source, "formulation", fc.kind)
    if not isinstance(every, int) or isinstance(every, bool) or every < 1:
        raise FormulationError(f"every must be an integer >= 1, got {every!r}", "<cli>",
                               "every", every)
    if duration is not None:  # checked before anything is written
        planned_steps(duration, sc.dt, "<cli>", "--duration")
    sim = Simulation(sc, fc)
    ctrl = sim.controller
    if not hasattr(ctrl, "solver"):
        raise FormulationError(f"the controller of {fc.name!r} has no QP backend to record",
                               fc.source, "formulation", fc.kind)
    out = _prepare_out(out_dir, force)
    lock = DirectoryLock(out, "write the QP export")
    clock = _Clock()
    rec = RecordingSolver(ctrl.solver, out, sc.dt, every, clock)
    ctrl.solver = rec  # type: ignore[attr-defined]
    sim.controller = _ControllerProxy(ctrl, clock)  # type: ignore[assignment]
    status = "interrupted"
    try:
        summary = sim.run(out / "run", duration=duration, progress=progress)
        status = summary.status
        write_metrics(summary.out_dir)
    except Exception as exc:  # recorded in index.json (what was exported is kept), re-raised
        status = f"error:{type(exc).__name__}: {exc}"
        raise
    finally:
        write_json_atomic(out / INDEX_JSON, {
            "scenario": sc.name, "formulation": fc.name, "solver": fc.solver, "dt": sc.dt,
            "duration": sc.duration if duration is None else duration, "every": every,
            "run_status": status, "run_dir": "run",
            "format": "step_NNNNNN.npz: qpsolvers.Problem.save layout (P q G h A b lb ub); "
                      "step_NNNNNN.solution.npz: x found status solver primal_residual "
                      "solve_time iterations t [warm_start y z z_box]",
            "steps": [s.__dict__ for s in rec.steps]})
        lock.release()
    return [out / s.file for s in rec.steps]


def cli_export(args: argparse.Namespace) -> int:
    """``hybrid-qp export-qps --scenario S --formulation F --out DIR [--duration T]
    [--every N] [--no-progress]``."""
    files = export_qps(args.scenario, args.formulation, args.out, duration=args.duration,
                       every=args.every, progress=not args.no_progress,
                       force=getattr(args, "force", False))
    index = json.loads((Path(args.out) / INDEX_JSON).read_text(encoding="utf-8"))
    n_fail = sum(1 for s in index["steps"] if not s["found"])
    sizes = sorted({(s["n"], s["n_eq"], s["n_ineq"]) for s in index["steps"]})
    print(f"{len(files)} QPs ({n_fail} not solved by {index['solver']}) -> {args.out}; "
          "sizes (n, n_eq, n_ineq): " + ", ".join(map(str, sizes)))
    return 0
