"""Are two run directories the same run? Every logged value and metric, timing aside.

    python benchmarks/compare_runs.py RUN_A RUN_B [--tol 1e-9]

Compares every ``timeseries.csv`` column the two runs share (wall-clock columns excluded:
``step_time``, ``solve_time``), every ``metrics.json`` entry (timing and real-time entries
excluded) and ``run.json``'s ``status``, ``steps`` and ``mode_switches``; numbers agree when
``|a - b| <= tol * max(1, |a|, |b|)``. Prints the first differences and ``IDENTICAL`` or
``N DIFFERENCES``; exits 0 when identical, 1 otherwise. This is the check behind "behaviour
unchanged" in a refactoring (run the same scenario and formulation before and after).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path
from typing import Any

TIMING = ("step_time", "solve_time", "wall", "real_time", "started", "finished", "rss",
          "scenario_file", "formulation_file")


def _timing(key: str) -> bool:
    return any(s in key for s in TIMING)


def _rows(run: Path) -> tuple[list[str], list[list[str]]]:
    with open(run / "timeseries.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def _flat(m: dict[str, Any], pre: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in m.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{pre}{k}."))
        else:
            out[pre + k] = v
    return out


def _close(a: Any, b: Any, tol: float) -> bool:
    if isinstance(a, list) or isinstance(b, list):
        return (isinstance(a, list) and isinstance(b, list) and len(a) == len(b)
                and all(_close(x, y, tol) for x, y in zip(a, b)))
    try:
        fa, fb = float(a), float(b)
    except (TypeError, ValueError):
        return bool(a == b)
    if math.isnan(fa) and math.isnan(fb):
        return True
    return abs(fa - fb) <= tol * max(1.0, abs(fa), abs(fb))


def compare(a: Path, b: Path, tol: float, show: int = 10) -> list[str]:
    """The differences between runs ``a`` and ``b`` (empty when they are the same run)."""
    diffs: list[str] = []
    ha, ra = _rows(a)
    hb, rb = _rows(b)
    if len(ra) != len(rb):
        diffs.append(f"rows: {len(ra)} != {len(rb)}")
    if set(ha) != set(hb):
        diffs.append(f"columns only in one run: {sorted(set(ha) ^ set(hb))}")
    ia = {h: i for i, h in enumerate(ha)}
    ib = {h: i for i, h in enumerate(hb)}
    common = [h for h in ha if h in ib and not _timing(h)]
    for k, (x, y) in enumerate(zip(ra, rb)):
        diffs += [f"row {k} {h}: {x[ia[h]]} != {y[ib[h]]}" for h in common
                  if not _close(x[ia[h]], y[ib[h]], tol)]
    ma = _flat(json.loads((a / "metrics.json").read_text(encoding="utf-8")))
    mb = _flat(json.loads((b / "metrics.json").read_text(encoding="utf-8")))
    for key in sorted(set(ma) | set(mb)):
        if _timing(key):
            continue
        if key not in ma or key not in mb:
            diffs.append(f"metric only in one run: {key}")
        elif not _close(ma[key], mb[key], tol):
            diffs.append(f"metric {key}: {ma[key]} != {mb[key]}")
    ja = json.loads((a / "run.json").read_text(encoding="utf-8"))
    jb = json.loads((b / "run.json").read_text(encoding="utf-8"))
    diffs += [f"run.json {k}: {ja.get(k)} != {jb.get(k)}"
              for k in ("status", "steps", "mode_switches") if ja.get(k) != jb.get(k)]
    return diffs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_a", type=Path)
    ap.add_argument("run_b", type=Path)
    ap.add_argument("--tol", type=float, default=1e-9)
    args = ap.parse_args(argv)
    diffs = compare(args.run_a, args.run_b, args.tol)
    for d in diffs[:10]:
        print(d)
    print(f"IDENTICAL (to {args.tol:g}, timing excluded)" if not diffs
          else f"{len(diffs)} DIFFERENCES")
    return 0 if not diffs else 1


if __name__ == "__main__":
    sys.exit(main())
