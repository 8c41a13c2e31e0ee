"""The machine a bench ran on: platform, CPU model, cores, Python, package versions, commit.

Everything is read, never guessed: a package that is not installed is ``"n/a"``, a CPU
model missing from ``/proc/cpuinfo`` is ``platform.processor()`` (or ``"unknown"``), and the
commit (``git describe --always --dirty`` of the checkout holding this package) is left out
when the package is not run from a git checkout.
"""

from __future__ import annotations

import importlib.metadata
import os
import platform
import subprocess
from pathlib import Path

__all__ = ["PACKAGES", "machine_info"]

#: Distributions whose versions a summary quotes, in this order (hybrid_qp itself aside).
PACKAGES = ("numpy", "pin", "casadi", "qpsolvers", "osqp", "proxsuite", "daqp", "quadprog")


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "n/a"


def _cpu_model() -> str:
    try:
        text = Path("/proc/cpuinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return platform.processor() or "unknown"
    for line in text.splitlines():
        if line.lower().startswith(("model name", "hardware", "cpu model")):
            return " ".join(line.split(":", 1)[1].split())
    return platform.processor() or "unknown"


def _git_commit() -> str | None:
    repo = Path(__file__).resolve().parents[2]  # hybrid_qp/bench/machine.py -> checkout
    if not (repo / ".git").exists():
        return None
    try:
        res = subprocess.run(["git", "-C", str(repo), "describe", "--always", "--dirty"],
                             capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    if res.returncode != 0:
        return None
    return res.stdout.strip() or None


def machine_info() -> dict[str, str]:
    """Platform, CPU model (``/proc/cpuinfo``), cores, Python and package versions, commit."""
    info = {"platform": platform.platform(), "cpu": _cpu_model(),
            "cores": str(os.cpu_count() or "unknown"),
            "python": platform.python_version()}
    for dist in ("hybrid_qp", *PACKAGES):
        info[dist] = _version(dist)
    commit = _git_commit()
    if commit:
        info["commit"] = commit
    return info

