"""hybrid_qp.progress.ProgressBar: the exact line (the closed loop's format) and a resumed ETA."""

from __future__ import annotations

import pytest

from hybrid_qp import progress
from hybrid_qp.progress import ProgressBar


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> list[float]:
    """``clock[0]`` is what ``time.perf_counter`` returns inside hybrid_qp.progress."""
    now = [100.0]
    monkeypatch.setattr(progress.time, "perf_counter", lambda: now[0])
    return now


def test_line_format(clock: list[float], capsys: pytest.CaptureFixture[str]) -> None:
    bar = ProgressBar(4, True, "sc/fo")
    clock[0] = 102.0
    bar.update(0, "x")
    clock[0] = 108.0
    bar.update(3)
    # not a terminal (captured): one line per update, no carriage return
    assert capsys.readouterr().err.splitlines() == [
        "sc/fo [#######.......................]  25.0%    2.0s eta    6.0s " + "x".ljust(24),
        "sc/fo [##############################] 100.0%    8.0s eta    0.0s " + " " * 24,
    ]


def test_eta_counts_only_units_done_since_start(clock: list[float],
                                                capsys: pytest.CaptureFixture[str]) -> None:
    bar = ProgressBar(4, True, "m", start=2)
    bar.update(1)  # the starting bar: nothing done yet in this session, no estimate
    clock[0] = 103.0
    bar.update(2)  # one unit in 3 s, one left
    lines = capsys.readouterr().err.splitlines()
    assert lines[0].startswith("m [###############...............]  50.0%    0.0s eta      ?s")
    assert lines[1].startswith("m [######################........]  75.0%    3.0s eta    3.0s")


def test_disabled_writes_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    ProgressBar(3, False, "off").update(2, "x")
    assert capsys.readouterr().err == ""
