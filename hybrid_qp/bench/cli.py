"""``hybrid-qp bench CONFIG [--out DIR] [--jobs N] [--engine pool|ray] [--address ADDR]
[--no-progress]``: the command's body.

The argument parser lives in :mod:`hybrid_qp.cli`; this module loads the bench file, turns
SIGTERM into a clean stop (as Ctrl-C), runs the matrix and prints where the results went.
"""

from __future__ import annotations

import argparse
import shlex
import signal
import threading
from pathlib import Path
from typing import Any

from hybrid_qp.bench.config import load_bench
from hybrid_qp.bench.matrix import run_bench
from hybrid_qp.bench.report import SUMMARY_MD
from hybrid_qp.bench.results import RESULTS_CSV

__all__ = ["cli_bench"]


def cli_bench(args: argparse.Namespace) -> int:
    """``hybrid-qp bench CONFIG [--out DIR] [--jobs N] [--engine E] [--address A] [--no-progress]``.

    Returns:
        0 when every run of the matrix has a row and none is an error, 1 otherwise.
    """
    config = load_bench(args.config)
    cmd = ["hybrid-qp", "bench", str(args.config)]
    if args.out:
        cmd += ["--out", str(args.out)]
    if args.jobs is not None:
        cmd += ["--jobs", str(args.jobs)]
    engine = getattr(args, "engine", "pool")
    address = getattr(args, "address", None)
    if engine != "pool":
        cmd += ["--engine", engine]
    if address is not None:
        cmd += ["--address", address]
    if args.no_progress:
        cmd.append("--no-progress")
    previous = None
    if threading.current_thread() is threading.main_thread():
        def _term(signum: int, frame: Any) -> None:
            raise KeyboardInterrupt(f"signal {signum}")

        previous = signal.signal(signal.SIGTERM, _term)  # kill <pid>: stop like Ctrl-C
    try:
        rows = run_bench(config, out=args.out, jobs=args.jobs, progress=not args.no_progress,
                         command=shlex.join(cmd), engine=engine, address=address)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    root = Path(args.out) if args.out else config.out
    n_err = sum(1 for r in rows if r["status"].startswith("error"))
    print(f"{config.name}: {len(rows)} runs, {n_err} error(s) -> {root / RESULTS_CSV}, "
          f"{root / SUMMARY_MD}" + (f", {config.results_md}" if config.results_md else ""))
    return 1 if n_err else 0
