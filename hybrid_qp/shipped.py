"""Where the shipped data files live, the same in a checkout and in an installed wheel.

Shipped data, each file named by its stem (``short_bump``, ``paper_pinv``, ``bench_short``):

* formulation files: ``formulations/*.toml``;
* scenarios: ``benchmarks/scenarios/*.toml``, ``benchmarks/scenarios/faults/*.toml`` and
  ``benchmarks/scenarios/mujoco/*.toml`` (the MuJoCo twins)
  (every file under ``benchmarks/scenarios/`` ships, so a file that a scenario names by a
  relative path ships beside it);
* bench files: ``benchmarks/bench_*.toml`` (their relative paths, e.g.
  ``scenarios_glob = "scenarios/faults/*.toml"``, hold in both installs: the layout below
  ``benchmarks/`` is kept);
* robot descriptions and their partitions: ``hybrid_qp/robot/robots/*.toml``.

The repository keeps ``formulations/`` and ``benchmarks/`` at the top level, where users
read, edit and swap the files. ``hybrid_qp/_shipped/formulations`` and
``hybrid_qp/_shipped/benchmarks`` are relative symlinks to those two folders, so one lookup
through the package (:func:`importlib.resources.files`) finds the files in every kind of
install: a source tree on ``sys.path`` and an editable install read the checkout's own files
through the links; a wheel holds copies of them at the same place
(``[tool.setuptools.package-data]`` in ``pyproject.toml``). Links rather than a
``package-dir`` mapping: ``benchmarks/`` also holds scripts, which a package mapped onto it
would install as modules, and the bench files must keep ``scenarios/`` beside them.

Every directory here is an absolute, resolved :class:`pathlib.Path` (in a checkout: the real
top-level folder, so that messages and run records name the file a user edits); the package
must be installed as files (as pip installs it), not zipped.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib.resources import files
from pathlib import Path

__all__ = [
    "PACKAGE_DIR",
    "FORMULATIONS_DIR",
    "BENCHMARKS_DIR",
    "SCENARIOS_DIR",
    "SCENARIO_DIRS",
    "ROBOTS_DIR",
    "BENCH_PATTERN",
    "shipped_names",
]


def _package_dir() -> Path:
    root = files("hybrid_qp")
    if not isinstance(root, Path):
        raise ImportError(f"hybrid_qp is installed as {root!r}, not as files: its shipped "
                          f"data (formulations, scenarios, robots) cannot be read")
    return root.resolve()


PACKAGE_DIR = _package_dir()
"""The ``hybrid_qp`` package directory."""
FORMULATIONS_DIR = (PACKAGE_DIR / "_shipped" / "formulations").resolve()
"""Shipped formulation files (``formulations/`` of the checkout)."""
BENCHMARKS_DIR = (PACKAGE_DIR / "_shipped" / "benchmarks").resolve()
"""Shipped bench files, :data:`BENCH_PATTERN` (``benchmarks/`` of the checkout)."""
SCENARIOS_DIR = BENCHMARKS_DIR / "scenarios"
"""Shipped scenarios (``benchmarks/scenarios/`` of the checkout)."""
SCENARIO_DIRS: tuple[Path, ...] = (SCENARIOS_DIR, SCENARIOS_DIR / "faults",
                                   SCENARIOS_DIR / "mujoco")
"""Where a scenario name is looked up, first match wins."""
ROBOTS_DIR = PACKAGE_DIR / "robot" / "robots"
"""Shipped robot descriptions (``<name>.toml``) and partitions (``<name>*.partitions.toml``)."""
BENCH_PATTERN = "bench_*.toml"
"""The file names of the shipped bench files in :data:`BENCHMARKS_DIR`."""


def shipped_names(dirs: Sequence[Path], pattern: str = "*.toml") -> list[str]:
    """The shipped names (file stems) of the files matching ``pattern`` in ``dirs``.

    Returns:
        The names, sorted, each once.
    """
    return sorted({p.stem for d in dirs for p in d.glob(pattern)})
