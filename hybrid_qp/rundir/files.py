"""The run directory's file names."""

from __future__ import annotations

__all__ = ["RUN_JSON", "TIMESERIES_CSV", "METRICS_JSON", "PARTIAL_SUFFIX"]

RUN_JSON = "run.json"
TIMESERIES_CSV = "timeseries.csv"
METRICS_JSON = "metrics.json"
PARTIAL_SUFFIX = ".partial"  # a run directory under construction (or interrupted)
