"""Import a script of ``benchmarks/`` (a folder of scripts, not a package) from a test."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def bench_module(name: str, folder: Path = BENCH) -> ModuleType:
    """The module ``folder/name.py``, imported with ``folder`` on ``sys.path`` only while
    it (and the sibling scripts it imports) load."""
    sys.path.insert(0, str(folder))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(folder))
