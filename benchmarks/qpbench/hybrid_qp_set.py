"""qpbenchmark test set: hybrid_qp's curated closed-loop QPs (issue 15 part 2).

The problems are in ``hybrid_qp_set.parquet`` beside this file, written by
``python benchmarks/qpbench_set.py`` (which documents how they are chosen and certified);
``python benchmarks/qpbench_run.py`` runs qpbenchmark on them. qpbenchmark loads this file
by path and instantiates the class named after it (``HybridQpSet``), so it is also usable
with qpbenchmark's own command line::

    qpbenchmark benchmarks/qpbench/hybrid_qp_set.py run

Tolerances and solver settings are qpbenchmark's own (``TestSet.define_tolerances`` /
``define_solver_settings``: default, low_accuracy 1e-3, mid_accuracy 1e-6, high_accuracy 1e-9
on primal residual, dual residual and duality gap), so the results compare with qpbenchmark's
published test sets.
"""

from __future__ import annotations

from pathlib import Path

from qpbenchmark.parquet_test_set import ParquetTestSet

PARQUET = Path(__file__).with_name("hybrid_qp_set.parquet")


class HybridQpSet(ParquetTestSet):
    """hybrid_qp's curated QPs: one per scenario, formulation, mode, phase and active set."""

    @property
    def description(self) -> str:
        return ("QPs of the closed-loop control of a hybrid wheeled-legged robot (SILO4, "
                "hybrid_qp): one per scenario, formulation, mode, phase and active-constraint "
                "pattern, recorded from short_bump, paper_circle (60 s) and tip_walk with the "
                "formulations qp_qpsolvers_daqp and qp_tipover_daqp; built by "
                "benchmarks/qpbench_set.py, each with a KKT-certified reference solution.")

    @property
    def title(self) -> str:
        return "hybrid_qp closed-loop QPs"

    @property
    def sparse_only(self) -> bool:
        return False

    def __init__(self, path: Path | str = PARQUET) -> None:
        super().__init__(path)
