"""The results directory's lock: one bench at a time writes ``OUT/results.csv``.

An exclusive, non-blocking ``flock`` on ``OUT/.bench.lock``, held for the whole bench and
released by the kernel when the process ends (even by ``kill -9``), so a stale lock file
never blocks a restart. Without ``fcntl`` (Windows) there is no lock.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path

from hybrid_qp.exceptions import HybridQPError

__all__ = ["LOCK_FILE", "exclusive_lock"]

LOCK_FILE = ".bench.lock"


@contextlib.contextmanager
def exclusive_lock(out: Path) -> Iterator[None]:
    """Hold the lock of results directory ``out`` (which must exist) for the ``with`` block.

    Raises:
        HybridQPError: another bench holds it.
    """
    if sys.platform == "win32":  # no fcntl: rely on the user not running two benches at once
        yield
        return
    import fcntl

    fh = open(out / LOCK_FILE, "a+")  # held (and locked) for the whole bench
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise HybridQPError(f"{out}: another `hybrid-qp bench` is writing this results "
                                f"directory ({out / LOCK_FILE} is locked)") from None
        yield
    finally:
        fh.close()
