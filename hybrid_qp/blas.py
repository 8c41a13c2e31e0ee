"""One BLAS thread for the closed loop and the control-step benchmarks.

Every matrix of a control step or a plant step is small (eq. (10) of the 6-legged rover is
42 x 60 at most), and on these OpenBLAS's worker threads only cost: they spin and wait for a
core. Measured on the 2-core development machine under load (load average ~6): an SVD of a
42 x 60 matrix (the Pinocchio engine's pseudo-inverse of the rover's ``A``) takes 0.45 ms on
one thread and 62-92 ms with OpenBLAS's default two; a 24 x 29 (SILO4) 0.07 ms against 0.48
ms. :func:`one_blas_thread` limits the BLAS libraries loaded in this process to one thread
(``threadpoolctl``) for the duration of a call: :meth:`hybrid_qp.sim.runner.Simulation.run`
is wrapped with it, so every run, bench worker and the CLI gets it, whatever the caller set.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

from threadpoolctl import threadpool_limits

__all__ = ["one_blas_thread"]

_P = ParamSpec("_P")
_R = TypeVar("_R")


def one_blas_thread(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """``fn`` run with the process's BLAS libraries limited to one thread (restored after)."""

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with threadpool_limits(limits=1, user_api="blas"):
            return fn(*args, **kwargs)

    return wrapper
