"""Silencing C-level stdout: backends whose banners bypass Python's ``sys.stdout``.

qpOASES and HiGHS print a banner from C/C++ when an instance is created; a Python-level
redirect does not catch it. :func:`stdout_silenced` points file descriptor 1 at
``/dev/null`` for the duration of a ``with`` block and flushes the C stdio buffers before
restoring it, so nothing printed inside leaks out later. The adapters use it around
creation (and a first evaluation) only: redirecting a descriptor costs a few system calls.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator

__all__ = ["stdout_silenced"]

try:
    _LIBC: ctypes.CDLL | None = ctypes.CDLL(None)
except OSError:  # no C runtime handle (Windows): C stdio buffers cannot be flushed here
    _LIBC = None


def _flush_c_stdout() -> None:
    if _LIBC is not None:
        _LIBC.fflush(None)


@contextlib.contextmanager
def stdout_silenced() -> Iterator[None]:
    """Send file descriptor 1 to /dev/null (catches C/C++ printf too)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no usable fd 1 (closed or replaced): nothing to silence
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        _flush_c_stdout()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
