"""Atomic file writes: a reader, or a kill at any moment, sees the old file or the new one.

The text goes to a temporary file in the same directory, is flushed and fsync'ed, then
replaces the target with ``os.replace`` (atomic on POSIX within one file system). JSON is
written strictly: NaN and infinities become ``null`` (:func:`jsonable`).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_atomic", "write_text_atomic", "write_json_atomic", "jsonable"]


def write_atomic(path: str | Path, write: Callable[[Path], None], *,
                 suffix: str = ".tmp") -> Path:
    """Call ``write(tmp)`` on a temporary file beside ``path`` (named ``.<name>.*<suffix>``:
    give the target's suffix to a writer that infers the format from it), fsync it, then
    rename it onto ``path``; on any error the temporary file is removed. Returns the path."""
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=p.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8, newlines untranslated) to ``path`` atomically; returns the path."""

    def put(tmp: Path) -> None:
        with tmp.open("w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    return write_atomic(path, put)


def jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, tuples and Paths to JSON types; NaN/inf become None.

    JSON has no NaN: strict readers reject it, so a missing or undefined value is ``null``.
    """
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` (through :func:`jsonable`) as indented JSON to ``path`` atomically."""
    text = json.dumps(jsonable(obj), indent=2, allow_nan=False) + "\n"
    return write_text_atomic(Path(path), text)
