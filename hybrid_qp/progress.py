"""A one-line progress bar on stderr, shared by the closed loop and the benchmark matrix.

On a terminal the line is redrawn in place (``\\r``) about every 1 % of the work; otherwise
(a log file, CI) one line is written every 10 %, so logs stay short.
"""

from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar"]

_WIDTH = 30


class ProgressBar:
    """``label [#####.....] 42.0% 12.3s eta 17.0s extra`` for ``total`` units of work.

    Args:
        total: Number of units (steps, runs).
        enabled: False turns every call into a no-op.
        label: Text before the bar.
        start: Units already done when the bar starts (a resumed bench matrix): the ETA is
            estimated from the units done since, and shown as ``?`` until there is one.
    """

    def __init__(self, total: int, enabled: bool, label: str, start: int = 0) -> None:
        self.total, self.enabled, self.label, self.start = total, enabled, label, start
        self.last = -1.0
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()

    def update(self, k: int, extra: str = "") -> None:
        """Report that unit ``k`` (0-based) is done; ``extra`` is shown after the times.

        ``k + 1`` is the number of units done, so ``k = start - 1`` draws the starting bar.
        """
        if not self.enabled:
            return
        frac = (k + 1) / self.total
        if frac - self.last < (0.01 if self.tty else 0.1) and k + 1 < self.total:
            return
        self.last = frac
        n = int(_WIDTH * frac)
        el = time.perf_counter() - self.t0
        new = (k + 1 - self.start) / self.total
        eta = f"{el * (1.0 - frac) / new:6.1f}" if new > 0 else f"{'?':>6}"
        head = "\r" if self.tty else ""
        sys.stderr.write(f"{head}{self.label} [{'#' * n}{'.' * (_WIDTH - n)}] {100 * frac:5.1f}% "
                         f"{el:6.1f}s eta {eta}s {extra:<24}")
        if k + 1 >= self.total or not self.tty:
            sys.stderr.write("\n")
        sys.stderr.flush()
