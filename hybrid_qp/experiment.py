"""One experiment: a closed-loop run, then its metrics, the unit that ``run`` and ``bench`` use.

The simulator (:mod:`hybrid_qp.sim.runner`) writes the run directory and knows nothing of
metrics; :mod:`hybrid_qp.metrics` reads a finished run directory. This module, downstream
of both, runs one scenario x formulation and measures it, then judges it: a run the
simulator ended ``completed`` gets the status of :func:`hybrid_qp.validity.verdict` against
the scenario's thresholds (``completed``, ``completed:degraded`` or
``completed:violations``), written with ``violations`` (the names of the failed checks),
``violation_details`` (``{check: {metric, value, limit}}``) and ``not_checked`` to
``run.json`` and ``metrics.json``; any other status (``tip_over``, ``failed:...``) stays.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hybrid_qp.atomic import write_json_atomic
from hybrid_qp.control.formulation import FormulationConfig, load_formulation
from hybrid_qp.metrics import compute_metrics
from hybrid_qp.rundir import METRICS_JSON, RUN_JSON, load_run, read_run_info
from hybrid_qp.sim.runner import run
from hybrid_qp.sim.scenario import Scenario, load_scenario
from hybrid_qp.validity import verdict

__all__ = ["ExperimentResult", "run_experiment", "cli_run"]


@dataclass
class ExperimentResult:
    """Where a run wrote, how it ended (run.json's status), its step count and metrics."""

    out_dir: Path
    status: str
    steps: int
    wall_time: float
    metrics: dict[str, Any]


def run_experiment(scenario: str | Path | Scenario,
                   formulation: str | Path | FormulationConfig,
                   out_dir: str | Path, *, duration: float | None = None,
                   progress: bool = True, force: bool = False) -> ExperimentResult:
    """Run ``scenario`` with ``formulation`` into ``out_dir``, then write ``metrics.json``.

    A metrics failure never loses the finished run: it is recorded as
    ``{"metrics_error": "..."}`` in ``metrics.json`` and in the returned metrics (the
    status is then ``completed:violations`` with the check ``metrics``). ``force``
    replaces an existing run directory of this program (never anything else).
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    res = run(sc, formulation, out_dir, duration=duration, progress=progress, force=force)
    status = res.status
    try:
        metrics = compute_metrics(load_run(res.out_dir))
    except Exception as exc:  # noqa: BLE001 - a metrics bug must not lose a finished run
        metrics = {"metrics_error": f"{type(exc).__name__}: {exc}"}
    if status == "completed":
        judged: dict[str, Any]
        if "metrics_error" in metrics:
            judged = {"status": "completed:violations", "violations": ["metrics"],
                      "violation_details": {"metrics": {"error": metrics["metrics_error"]}},
                      "not_checked": []}
        else:
            v = verdict(metrics, sc.validity)
            judged = {"status": v.status, "violations": [d["check"] for d in v.violations],
                      "violation_details": {d["check"]: {"metric": d["metric"],
                                                         "value": d["value"],
                                                         "limit": d["limit"]}
                                            for d in v.violations},
                      "not_checked": list(v.not_checked)}
            metrics.update(judged)
        info = read_run_info(res.out_dir)
        info.update(judged)
        write_json_atomic(res.out_dir / RUN_JSON, info)
        status = judged["status"]
    write_json_atomic(res.out_dir / METRICS_JSON, metrics)
    return ExperimentResult(res.out_dir, status, res.steps, res.wall_time, metrics)


def cli_run(args: argparse.Namespace) -> int:
    """``hybrid-qp run --scenario S --formulation F --out DIR``."""
    sc = load_scenario(args.scenario)
    fc = load_formulation(args.formulation)
    out = Path(args.out) if args.out else Path("runs") / f"{sc.name}-{fc.name}"
    res = run_experiment(sc, fc, out, duration=args.duration, progress=not args.no_progress,
                         force=getattr(args, "force", False))
    mt = res.metrics
    print(f"{sc.name} / {fc.name}: {res.status}, {res.steps} steps in {res.wall_time:.1f} s "
          f"-> {res.out_dir}")
    keys = ["circle_fraction", "path_fraction", "path_error_max_m", "path_error_rms_m",
            "max_roll_deg", "max_pitch_deg", "min_margin", "limit_violation_steps",
            "max_contact_residual_m",
            "time_walking_s", "mean_cycle_s", "solver_failures", "fallback_steps",
            "step_time_median_s", "step_time_p99_s", "real_time_factor"]
    for key in keys:
        if key in mt:
            v = mt[key]
            print(f"  {key:<22} {v:.4g}" if isinstance(v, float) else f"  {key:<22} {v}")
    return 0 if res.status == "completed" else 1

