"""One experiment: a closed-loop run, then its metrics, the unit that ``run`` and ``bench`` use.

The simulator (:mod:`hybrid_qp.sim.runner`) writes the run directory and knows nothing of
metrics; :mod:`hybrid_qp.metrics` reads a finished run directory. This module, downstream
of both, runs one scenario x formulation and measures it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hybrid_qp.control.formulation import FormulationConfig
from hybrid_qp.metrics import write_metrics
from hybrid_qp.sim.runner import run
from hybrid_qp.sim.scenario import Scenario

__all__ = ["ExperimentResult", "run_experiment"]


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
                   progress: bool = True) -> ExperimentResult:
    """Run ``scenario`` with ``formulation`` into ``out_dir``, then write ``metrics.json``.

    A metrics failure never loses the finished run: it is recorded as
    ``{"metrics_error": "..."}`` in ``metrics.json`` and in the returned metrics.
    """
    res = run(scenario, formulation, out_dir, duration=duration, progress=progress)
    metrics = write_metrics(res.out_dir)
    return ExperimentResult(res.out_dir, res.status, res.steps, res.wall_time, metrics)
