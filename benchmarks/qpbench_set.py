"""Build the curated qpbenchmark test set of hybrid_qp's QPs (issue 15 part 2).

    python benchmarks/qpbench_set.py [--out benchmarks/qpbench/hybrid_qp_set.parquet]
                                     [--max-problems 50]

Runs each source of :data:`SOURCES` (scenario, pinv-equivalent QP formulation, duration) in
the closed loop (:class:`hybrid_qp.sim.runner.Simulation`, unchanged) and records, at every
control step, the QP handed to the backend with the step's mode, phase, active rows and
bounds (``StepResult.active``), largest slack and status. Steps are grouped by
``(scenario, formulation, mode, phase, pattern)``, where ``pattern`` is the step's active
set (bound and row names, ``slack`` when the largest slack exceeds 1e-7, ``failed`` when the
backend failed); the first step of each group is kept, and when there are more groups than
``--max-problems``, a round-robin over the sources keeps the set balanced.

Every kept problem gets a **certified reference solution**: solved by clarabel, piqp and
proxqp at tight tolerances, the candidate with the smallest KKT residuals is kept and must
have primal residual, dual residual and duality gap (qpsolvers' definitions, the same
qpbenchmark grades solvers with) all below :data:`CERT_TOL`; a problem none certifies is
dropped and reported (none is, on this commit's set).

The set is one Parquet file in qpbenchmark's :class:`~qpbenchmark.ParquetTestSet` layout
(columns ``P q G h A b lb ub name``, matrices flattened row-major) plus, per problem: the
metadata ``scenario, formulation, step, t, mode, phase, active`` (JSON list), ``slack_max``,
``recorded_solver, recorded_status, commit``, and the reference ``x_ref, y_ref, z_ref,
z_box_ref``, its ``ref_solver`` and residuals ``ref_primal, ref_dual, ref_gap``. Written
atomically (:mod:`hybrid_qp.atomic`); an existing file is replaced only when it is one this
script wrote (its ``hybrid_qp_qpbench_set`` Parquet metadata key), otherwise refused.
``benchmarks/qpbench/hybrid_qp_set.py`` is the qpbenchmark test-set class reading it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as spa

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from hybrid_qp.control.base import ControlProblem, StepResult  # noqa: E402
from hybrid_qp.control.formulation import load_formulation  # noqa: E402
from hybrid_qp.control.solvers import QPProblem, QPSolution  # noqa: E402
from hybrid_qp.sim.runner import Simulation  # noqa: E402
from hybrid_qp.sim.scenario import load_scenario  # noqa: E402

SCEN = ROOT / "benchmarks" / "scenarios"
SOURCES: list[tuple[str, str, float | None]] = [
    ("short_bump", "qp_qpsolvers_daqp", None),
    ("short_bump", "qp_tipover_daqp", None),
    (str(SCEN / "paper_circle.toml"), "qp_qpsolvers_daqp", 60.0),
    (str(SCEN / "paper_circle.toml"), "qp_tipover_daqp", 60.0),
    (str(SCEN / "tip_walk.toml"), "qp_qpsolvers_daqp", None),
    (str(SCEN / "tip_walk.toml"), "qp_tipover_daqp", None),
]
"""(scenario name or path, formulation, duration [s] or None for the scenario's)."""

CERT_TOL = 1e-9
"""Largest primal residual, dual residual and duality gap of a certified reference."""

SLACK_ACTIVE = 1e-7
"""A step's slack counts as active above this [rad/s or m/s]."""

DEFAULT_OUT = ROOT / "benchmarks" / "qpbench" / "hybrid_qp_set.parquet"
MARKER = b"hybrid_qp_qpbench_set"

#: Reference solvers and their tight settings (qpsolvers keyword arguments).
REFERENCE_SOLVERS: dict[str, dict[str, Any]] = {
    "clarabel": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12,
                 "tol_ktratio": 1e-10, "max_iter": 500},
    "piqp": {"eps_abs": 1e-12, "eps_rel": 0.0, "eps_duality_gap_abs": 1e-12,
             "eps_duality_gap_rel": 0.0, "check_duality_gap": True},
    "proxqp": {"eps_abs": 1e-12, "eps_rel": 0.0, "check_duality_gap": True,
               "eps_duality_gap_abs": 1e-12, "eps_duality_gap_rel": 0.0},
}


@dataclass
class Recorded:
    """One control step's QP and what the step said about it."""

    source: int
    scenario: str
    formulation: str
    step: int
    t: float
    mode: str
    phase: str
    problem: QPProblem
    solver: str
    found: bool
    status: str
    active: list[str]
    slack_max: float

    def pattern(self) -> tuple[str, ...]:
        extra = ["slack"] if self.slack_max > SLACK_ACTIVE else []
        extra += [] if self.found else ["failed"]
        return tuple(sorted(self.active)) + tuple(extra)


class _Recorder:
    """Wraps the backend (notes the last QP and solution) and the controller (notes the
    step's result); delegates everything."""

    def __init__(self, ctrl: Any, source: int, scenario: str, formulation: str, dt: float,
                 out: list[Recorded]) -> None:
        self._ctrl, self._solver = ctrl, ctrl.solver
        self.source, self.scenario, self.formulation, self.dt = source, scenario, formulation, dt
        self.out = out
        self._last: tuple[QPProblem, QPSolution] | None = None
        self.name = getattr(ctrl, "name", "controller")
        ctrl.solver = self  # the controller calls self.solve

    # backend side
    def solve(self, problem: QPProblem, warm_start: np.ndarray | None = None) -> QPSolution:
        sol = self._solver.solve(problem, warm_start=warm_start)
        self._last = (problem, sol)
        return sol

    # controller side
    def step(self, problem: ControlProblem) -> StepResult:
        self._last = None
        res = self._ctrl.step(problem)
        if self._last is not None:
            qp, sol = self._last
            part = problem.system.part
            self.out.append(Recorded(
                self.source, self.scenario, self.formulation, int(round(problem.t / self.dt)),
                float(problem.t), part.mode, part.phase, qp, str(sol.solver), bool(sol.found),
                str(sol.status), list(res.active), float(res.extras.get("slack_max", 0.0))))
        return res

    def reset(self) -> None:
        self._ctrl.reset()

    def __getattr__(self, item: str) -> Any:
        if item in ("_ctrl", "_solver"):
            raise AttributeError(item)
        return getattr(self._ctrl, item) if hasattr(self._ctrl, item) else \
            getattr(self._solver, item)


def record(source: int, scenario: str, formulation: str, duration: float | None,
           work: Path) -> list[Recorded]:
    """Every backend-solved control step of one closed-loop run."""
    sc = load_scenario(scenario)
    sim = Simulation(sc, load_formulation(formulation))
    out: list[Recorded] = []
    rec = _Recorder(sim.controller, source, sc.name, formulation, sc.dt, out)
    sim.controller = rec  # type: ignore[assignment]
    sim.run(work / f"run{source}", duration=duration, progress=False)
    return out


def curate(steps: list[Recorded], n_sources: int, max_problems: int) -> list[Recorded]:
    """The first step of each (source, mode, phase, pattern) group, balanced over sources."""
    groups: dict[tuple[Any, ...], Recorded] = {}
    for s in steps:
        groups.setdefault((s.source, s.mode, s.phase, s.pattern()), s)
    per_source: dict[int, list[Recorded]] = defaultdict(list)
    for s in groups.values():
        per_source[s.source].append(s)
    for lst in per_source.values():  # rarer patterns (more active entries) first
        lst.sort(key=lambda r: (-len(r.pattern()), r.step))
    kept: list[Recorded] = []
    while len(kept) < max_problems and any(per_source.values()):
        for k in range(n_sources):
            if per_source.get(k) and len(kept) < max_problems:
                kept.append(per_source[k].pop(0))
    return sorted(kept, key=lambda r: (r.source, r.step))


def kkt(problem: qpsolvers.Problem, sol: qpsolvers.Solution) -> tuple[float, float, float]:
    """(primal residual, dual residual, duality gap) of ``sol`` (qpsolvers' definitions)."""
    if not sol.found or sol.x is None or not np.all(np.isfinite(sol.x)):
        return (np.inf, np.inf, np.inf)
    sol.problem = problem
    return (float(sol.primal_residual()), float(sol.dual_residual()),
            float(sol.duality_gap()))


def certify(qp: QPProblem) -> tuple[str, qpsolvers.Solution, tuple[float, float, float]]:
    """The reference solution with the smallest largest KKT residual, over
    :data:`REFERENCE_SOLVERS`."""
    prob = qpsolvers.Problem(qp.P, qp.q, qp.G, qp.h, qp.A, qp.b, qp.lb, qp.ub)
    csc = [None if M is None else spa.csc_matrix(M) for M in (qp.P, qp.G, qp.A)]
    sparse = qpsolvers.Problem(csc[0], qp.q, csc[1], qp.h, csc[2], qp.b, qp.lb, qp.ub)
    best: tuple[str, Any, tuple[float, float, float]] | None = None
    for name, opts in REFERENCE_SOLVERS.items():
        try:
            sol = qpsolvers.solve_problem(sparse if name == "clarabel" else prob, name,
                                          verbose=False, **opts)
        except Exception as exc:  # a backend error is a failed candidate, reported
            print(f"  reference {name} raised {type(exc).__name__}: {exc}", file=sys.stderr)
            continue
        res = kkt(prob, sol)
        if best is None or max(res) < max(best[2]):
            best = (name, sol, res)
    assert best is not None
    return best


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], check=True,
                             capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain",
                                "hybrid_qp", "formulations"], check=True,
                               capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out + ("+dirty" if dirty else "")


def _flat(M: np.ndarray | None) -> np.ndarray | None:
    return None if M is None else np.asarray(M, dtype=float).flatten()


def problem_name(r: Recorded) -> str:
    scen = Path(r.scenario).stem
    form = r.formulation.replace("qp_", "").replace("_daqp", "")
    return f"{scen}-{form}-{r.mode}-{r.phase}-s{r.step:+06d}"  # a scenario may start at t < 0


def write_set(rows: list[dict[str, Any]], out: Path) -> None:
    """The Parquet file, atomically; refuses to replace a file it did not write."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from hybrid_qp.atomic import write_atomic

    if out.exists():
        try:
            meta = pq.read_schema(out).metadata or {}
        except (OSError, pa.ArrowInvalid):
            meta = {}
        if MARKER not in meta:
            raise SystemExit(f"{out} exists and was not written by {Path(__file__).name}: "
                             "refusing to replace it")
    table = pa.Table.from_pylist(rows)
    table = table.replace_schema_metadata({MARKER: b"1", b"cert_tol": str(CERT_TOL).encode()})
    out.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(out, lambda tmp: pq.write_table(table, tmp, compression="zstd"))
    out.chmod(0o644)  # mkstemp's 0600 otherwise


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--max-problems", type=int, default=50)
    args = ap.parse_args(argv)
    commit = git_commit()
    steps: list[Recorded] = []
    with tempfile.TemporaryDirectory(prefix="qpbench_set_") as tmp:
        for k, (scen, form, dur) in enumerate(SOURCES):
            got = record(k, scen, form, dur, Path(tmp))
            print(f"{Path(scen).stem} / {form}: {len(got)} QPs recorded")
            steps += got
    kept = curate(steps, len(SOURCES), args.max_problems)
    rows: list[dict[str, Any]] = []
    names: set[str] = set()
    dropped = 0
    for r in kept:
        name = problem_name(r)
        assert name not in names, name
        names.add(name)
        ref_solver, sol, (rp, rd, gap) = certify(r.problem)
        if max(rp, rd, gap) >= CERT_TOL:
            print(f"  {name}: not certified (best {ref_solver}: primal {rp:.1e}, dual "
                  f"{rd:.1e}, gap {gap:.1e}); dropped", file=sys.stderr)
            dropped += 1
            continue
        p = r.problem
        rows.append({
            "P": _flat(p.P), "q": p.q, "G": _flat(p.G), "h": p.h, "A": _flat(p.A), "b": p.b,
            "lb": p.lb, "ub": p.ub, "name": name,
            "scenario": Path(r.scenario).stem, "formulation": r.formulation, "step": r.step,
            "t": r.t, "mode": r.mode, "phase": r.phase, "active": json.dumps(r.active),
            "slack_max": r.slack_max, "recorded_solver": r.solver,
            "recorded_status": r.status, "recorded_found": r.found, "commit": commit,
            "x_ref": sol.x, "y_ref": sol.y, "z_ref": sol.z, "z_box_ref": sol.z_box,
            "ref_solver": ref_solver, "ref_primal": rp, "ref_dual": rd, "ref_gap": gap})
    write_set(rows, args.out)
    n_groups = len({(r.source, r.mode, r.phase, r.pattern()) for r in steps})
    worst = max(max(r["ref_primal"], r["ref_dual"], r["ref_gap"]) for r in rows)
    print(f"{len(steps)} QPs recorded, {n_groups} (source, mode, phase, active pattern) "
          f"groups, {len(kept)} kept, {dropped} not certified; {len(rows)} problems -> "
          f"{args.out} (worst reference KKT residual {worst:.1e} < {CERT_TOL:g})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
