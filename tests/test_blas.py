"""hybrid_qp/blas.py: the closed loop's BLAS runs on one thread, restored afterwards."""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_info

from hybrid_qp.blas import one_blas_thread


def _blas_threads() -> list[int]:
    return [int(i["num_threads"]) for i in threadpool_info() if i["user_api"] == "blas"]


def test_one_blas_thread_inside_and_restored_after():
    np.linalg.svd(np.eye(3))  # numpy's BLAS is loaded
    before = _blas_threads()
    assert before

    @one_blas_thread
    def inside(x: int) -> tuple[int, list[int]]:
        return x + 1, _blas_threads()

    value, during = inside(1)
    assert value == 2 and set(during) == {1}
    assert _blas_threads() == before


def test_simulation_run_is_wrapped():
    from hybrid_qp.sim.runner import Simulation

    assert getattr(Simulation.run, "__wrapped__", None) is not None
