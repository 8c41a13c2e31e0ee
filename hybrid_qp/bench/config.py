"""The bench file: a scenario x formulation (x repeat) matrix, validated into a BenchConfig.

A bench file (TOML) names the matrix::

    name = "short"                      # [A-Za-z0-9_.-]+ without '..', at most 128
                                        # characters; names the results and the markers
    description = "..."                 # optional, printed in summary.md (<= 10000 chars)
    scenarios = ["short_bump"]          # scenario names or paths to scenario TOMLs
    scenarios_glob = "scenarios/faults/*.toml"   # optional, added after ``scenarios``
    formulations = ["paper_pinv", "qp_qpsolvers_daqp"]   # names or paths
    duration = 2.0                      # optional override of every scenario's duration [s]:
                                        # a whole multiple of each scenario's dt, at most
                                        # 1e7 steps (hybrid_qp.sim.scenario.planned_steps)
    jobs = 2                            # worker processes (default 2), [1, MAX_JOBS = 256]
    repeat = 1                          # runs per (scenario, formulation) (default 1),
                                        # [1, MAX_RUNS]; the whole matrix (scenarios x
                                        # formulations x repeat) has at most MAX_RUNS =
                                        # 10000 runs
    out = "results/short"               # results directory (default results/<name>)
    results_md = "RESULTS.md"           # optional: splice the table into this file ...
    section = "short_bump, 20 s"        # ... under this heading (default: the name; one
                                        # line of at most 200 characters, without '-->')
    [[sweep]]                           # optional, any number: grids of dotted overrides
    scenario = "paper_circle"           # (hybrid_qp.bench.sweep); with sweeps, scenarios
    formulations = ["paper_pinv"]       # and formulations above are optional
    [sweep.grid]
    "scenario.terrain.seed" = [0, 1, 2]

Relative paths in a bench file (``scenarios`` entries that are paths, ``scenarios_glob``,
``out``, ``results_md``) are resolved against **the bench file's directory**, so a bench
runs the same from any working directory; ``--out`` on the command line is relative to the
working directory, as usual. Every scenario and formulation is loaded (and so validated)
before any run starts: an unknown name or a malformed file is a
:class:`~hybrid_qp.exceptions.ScenarioError` naming the bench file and the field.

A shipped bench file can be named by its stem (``bench_short`` for
``benchmarks/bench_short.toml``, found through :mod:`hybrid_qp.shipped`). So named, its
outputs are the caller's, not the package's (a wheel's copy lies in site-packages): a
relative ``out`` (and the default ``results/<name>``) resolves against the working directory
and ``results_md`` is not spliced; its inputs still resolve against its own directory.

The matrix (:meth:`BenchConfig.runs`) is the ``scenarios`` x ``formulations`` product, then
each sweep's cells (:mod:`hybrid_qp.bench.sweep`), each scenario-major, then formulation,
then repeat; a cell listed twice is an error. The run directory of a cell is
``OUT/runs/<scenario>-<formulation>-r<repeat>`` (characters outside ``[A-Za-z0-9_.-]``
replaced by ``_``).
"""

from __future__ import annotations

import glob
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from hybrid_qp.bench.sweep import (
    Override,
    format_overrides,
    load_variant,
    parse_sweep,
    variant_name,
    variants,
)
from hybrid_qp.config import Fields, bare_message, read_toml, resolve_named_file
from hybrid_qp.exceptions import ConfigError, ScenarioError
from hybrid_qp.shipped import BENCH_PATTERN, BENCHMARKS_DIR, shipped_names

__all__ = ["MAX_JOBS", "MAX_RUNS", "BenchConfig", "BenchRun", "bench_path", "load_bench",
           "parse_bench", "run_dir_name"]

MAX_RUNS = 10_000
"""Most runs in a bench matrix (scenarios x formulations x repeat)."""
MAX_JOBS = 256
"""Most worker processes."""
MAX_SECTION_LENGTH = 200
"""Longest ``section`` heading [characters]."""

_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
_T = TypeVar("_T")


@dataclass(frozen=True)
class BenchRun:
    """One cell of the matrix.

    Attributes:
        scenario, formulation: Names (the ``name`` of the loaded files): the row key.
        repeat: 1-based repeat index.
        scenario_file, formulation_file: Files the worker loads.
        solver: QP backend name, or ``pinv`` for the pseudo-inverse law.
        duration: Override passed to the runner [s], or None (the scenario's own).
        planned_duration: The duration the run is asked for [s].
        run_dir: The run directory.
        scenario_overrides, formulation_overrides: A sweep cell's dotted overrides of its
            files (:mod:`hybrid_qp.bench.sweep`); () for a plain cell.
    """

    scenario: str
    formulation: str
    repeat: int
    scenario_file: str
    formulation_file: str
    solver: str
    duration: float | None
    planned_duration: float
    run_dir: Path
    scenario_overrides: tuple[Override, ...] = ()
    formulation_overrides: tuple[Override, ...] = ()

    @property
    def key(self) -> tuple[str, str, int]:
        """``(scenario, formulation, repeat)``: identifies the run's row."""
        return (self.scenario, self.formulation, self.repeat)


@dataclass(frozen=True)
class BenchConfig:
    """A validated bench file (see the module docstring)."""

    name: str
    scenarios: tuple[tuple[str, str, float], ...]   # (name, file, scenario duration [s])
    formulations: tuple[tuple[str, str, str], ...]  # (name, file, solver)
    duration: float | None
    jobs: int
    repeat: int
    out: Path
    results_md: Path | None
    section: str
    description: str = ""
    source: str = "<dict>"
    #: ``(kind, name, overrides)`` of every sweep variant (kind "scenario"/"formulation")
    overrides: tuple[tuple[str, str, tuple[Override, ...]], ...] = ()
    #: the matrix's ``(scenario index, formulation index)`` cells in order; None: the
    #: full ``scenarios`` x ``formulations`` product
    cells: tuple[tuple[int, int], ...] | None = None

    def pairs(self) -> list[tuple[int, int]]:
        """``(scenario index, formulation index)`` of every cell, in matrix order."""
        if self.cells is not None:
            return list(self.cells)
        return [(i, j) for i in range(len(self.scenarios))
                for j in range(len(self.formulations))]

    def runs(self, out: Path | None = None) -> list[BenchRun]:
        """The matrix in order: cell by cell (:meth:`pairs`), then repeat."""
        root = self.out if out is None else Path(out)
        ov = {(kind, name): o for kind, name, o in self.overrides}
        cells = []
        for i, j in self.pairs():
            sc_name, sc_file, sc_duration = self.scenarios[i]
            fo_name, fo_file, solver = self.formulations[j]
            for rep in range(1, self.repeat + 1):
                d = run_dir_name(sc_name, fo_name, rep)
                cells.append(BenchRun(
                    scenario=sc_name, formulation=fo_name, repeat=rep,
                    scenario_file=sc_file, formulation_file=fo_file, solver=solver,
                    duration=self.duration,
                    planned_duration=self.duration if self.duration is not None
                    else sc_duration, run_dir=root / "runs" / d,
                    scenario_overrides=ov.get(("scenario", sc_name), ()),
                    formulation_overrides=ov.get(("formulation", fo_name), ())))
        return cells


def _escape(name: str) -> str:
    """``name`` with every character outside ``[A-Za-z0-9_.]`` as ``%XX`` (UTF-8 bytes)."""
    return "".join(ch if re.fullmatch(r"[A-Za-z0-9_.]", ch)
                   else "".join(f"%{b:02X}" for b in ch.encode("utf-8")) for ch in name)


def run_dir_name(scenario: str, formulation: str, repeat: int) -> str:
    """``<scenario>-<formulation>-r<repeat>``, each name escaped (:func:`_escape`).

    Injective by construction: an escaped name holds no ``-``, so the two separators are
    where the names end, and distinct names escape to distinct strings. Plain names
    (letters, digits, ``_``, ``.``) keep their spelling.
    """
    return f"{_escape(scenario)}-{_escape(formulation)}-r{repeat}"


def _is_path(spec: str) -> bool:
    return spec.endswith(".toml") or "/" in spec or os.sep in spec


def _resolve(base: Path, spec: str) -> Path:
    p = Path(spec).expanduser()
    return p if p.is_absolute() else base / p


def _load_file(kind: str, spec: str, base: Path, src: str, fld: str,
               path_of: Callable[[str], Path], load: Callable[[Path], _T]) -> tuple[_T, Path]:
    """Load the ``kind`` file ``spec`` (a path, resolved against ``base``, or a shipped name).

    Returns:
        The loaded object and its resolved path.

    Raises:
        ScenarioError: naming the bench file ``src`` and its field ``fld``, quoting the
            file's own error.
    """
    try:
        p = _resolve(base, spec) if _is_path(spec) else path_of(spec)
        obj = load(p)
    except ConfigError as exc:
        # a bad name is the bench file's error; a bad file's error names that file
        why = (bare_message(exc) if exc.source == "<cli>"
               else f"cannot load {kind} {spec!r}: {exc}")
        raise ScenarioError(why, src, fld, spec) from None
    return obj, p.resolve()


def parse_bench(data: dict[str, Any], source: str | Path = "<dict>",
                shipped: bool = False) -> BenchConfig:
    """Validate a bench table and load every scenario and formulation it names.

    Args:
        data: The parsed TOML.
        source: The bench file (relative paths are resolved against its directory; the
            working directory for ``"<dict>"``).
        shipped: The bench file is a shipped one named by its name: ``out`` resolves against
            the working directory and ``results_md`` is ignored (module docstring).

    Raises:
        ScenarioError: naming the bench file and the field: missing or mistyped fields,
            unknown keys, an unknown scenario/formulation name, a file that fails to load
            (its own error quoted), a glob matching nothing, duplicates.
    """
    from hybrid_qp.control.formulation import formulation_path, load_formulation
    from hybrid_qp.sim.scenario import load_scenario, planned_steps, scenario_path

    src = str(source)
    base = Path(src).resolve().parent if src != "<dict>" else Path.cwd()
    f = Fields(data, src, "", ScenarioError)
    name = f.name("name", Path(src).stem if src != "<dict>" else "bench")
    if not _NAME_RE.match(name):
        raise f.fail("name", f"must match [A-Za-z0-9_.-]+ (it names a directory and the "
                     f"RESULTS.md markers), got {name!r}", name)
    description = f.text("description")
    specs = [(f"scenarios[{k}]", s) for k, s in enumerate(f.str_list("scenarios", []))]
    pattern = f.file_path("scenarios_glob", "")
    if pattern:
        hits = sorted(glob.glob(str(_resolve(base, pattern))))
        if not hits:
            raise f.fail("scenarios_glob", f"matches no file (resolved against {base})",
                         pattern)
        specs += [("scenarios_glob", h) for h in hits]
    sweeps = [parse_sweep(t) for t in f.tables("sweep", [])]
    if not specs and not sweeps:
        raise f.fail("scenarios", "no scenario: give scenarios = [...], scenarios_glob or "
                     "[[sweep]] tables")
    fo_specs = f.str_list("formulations", [] if sweeps else None)
    if sweeps and bool(specs) != bool(fo_specs):
        raise f.fail("formulations" if specs else "scenarios",
                     "give both scenarios and formulations, or neither (the [[sweep]] "
                     "tables alone)")
    if not fo_specs and not sweeps:
        raise f.fail("formulations", "the list is empty", [])
    duration = f.float("duration") if f.has("duration") else None
    jobs = f.int("jobs", 2, min=1, max=MAX_JOBS)
    repeat = f.int("repeat", 1, min=1, max=MAX_RUNS)
    out_s = f.file_path("out", "")
    out_base = Path.cwd() if shipped else base
    out = _resolve(out_base, out_s) if out_s else out_base / "results" / name
    md_s = f.file_path("results_md", "")
    if md_s and not shipped and _resolve(base, md_s).is_dir():
        raise f.fail("results_md", f"{_resolve(base, md_s)} is a directory; name the Markdown "
                                   "file to splice the table into", md_s)
    if out_s and _resolve(out_base, out_s).exists() and not _resolve(out_base, out_s).is_dir():
        raise f.fail("out", f"{_resolve(out_base, out_s)} exists and is not a directory", out_s)
    section = f.str("section", name, max_length=MAX_SECTION_LENGTH)
    if "\n" in section or "-->" in section:
        raise f.fail("section", "must be one line without '-->'", section)
    f.check_unknown()

    n_runs = len(specs) * len(fo_specs) * repeat
    if n_runs > MAX_RUNS and not sweeps:
        raise f.fail("repeat", f"the matrix has up to {len(specs)} scenario(s) x "
                     f"{len(fo_specs)} formulation(s) x repeat {repeat} = {n_runs} runs; at "
                     f"most {MAX_RUNS}", repeat)
    scenarios: list[tuple[str, str, float]] = []
    seen_files: set[Path] = set()
    seen_names: dict[str, str] = {}
    for fld, spec in specs:
        sc, rp = _load_file("scenario", spec, base, src, fld, scenario_path, load_scenario)
        if rp in seen_files:
            if fld == "scenarios_glob":
                continue  # listed explicitly and matched by the glob: once is enough
            raise ScenarioError(f"scenario {spec!r} is listed twice", src, fld, spec)
        if sc.name in seen_names:
            raise ScenarioError(f"scenario name {sc.name!r} of {rp} is also the name of "
                                f"{seen_names[sc.name]}: rows would collide", src, fld, spec)
        seen_files.add(rp)
        seen_names[sc.name] = str(rp)
        if duration is not None:  # the override must suit every scenario's dt
            try:
                planned_steps(duration, sc.dt, src, "duration")
            except ScenarioError as exc:
                raise ScenarioError(f"{bare_message(exc)} (scenario {sc.name!r} of {rp})",
                                    src, "duration", duration) from None
        scenarios.append((sc.name, str(rp), float(sc.duration)))

    formulations: list[tuple[str, str, str]] = []
    seen_fo: dict[str, str] = {}
    for k, spec in enumerate(fo_specs):
        fld = f"formulations[{k}]"
        fc, rp = _load_file("formulation", spec, base, src, fld, formulation_path,
                            load_formulation)
        if fc.name in seen_fo:
            raise ScenarioError(f"formulation {fc.name!r} ({rp}) is listed twice "
                                f"(also {seen_fo[fc.name]})", src, fld, spec)
        seen_fo[fc.name] = str(rp)
        formulations.append((fc.name, str(rp), fc.solver_label))

    overrides: list[tuple[str, str, tuple[Override, ...]]] = []
    cells: tuple[tuple[int, int], ...] | None = None
    if sweeps:
        cells = _sweep_cells(sweeps, scenarios, formulations, overrides, base, src, duration,
                             repeat)
    return BenchConfig(name=name, scenarios=tuple(scenarios),
                       formulations=tuple(formulations), duration=duration, jobs=jobs,
                       repeat=repeat, out=out,
                       results_md=_resolve(base, md_s) if md_s and not shipped else None,
                       section=section,
                       description=description, source=src, overrides=tuple(overrides),
                       cells=cells)


def _sweep_cells(sweeps: list[Any], scenarios: list[tuple[str, str, float]],
                 formulations: list[tuple[str, str, str]],
                 overrides: list[tuple[str, str, tuple[Override, ...]]], base: Path, src: str,
                 duration: float | None, repeat: int) -> tuple[tuple[int, int], ...]:
    """The cells of the plain matrix then of every sweep; appends the sweep variants to
    ``scenarios``, ``formulations`` and ``overrides`` (in place).

    Raises:
        ScenarioError: naming the bench file and the sweep's field: a variant its parser
            rejects (quoted), a name meaning two variants, a cell listed twice, too many runs.
    """
    from hybrid_qp.control.formulation import formulation_path, load_formulation
    from hybrid_qp.sim.scenario import load_scenario, planned_steps, scenario_path

    # (kind, name) -> (file, overrides, index): a name means one variant
    known: dict[tuple[str, str], tuple[str, tuple[Override, ...], int]] = {}
    for k, (nm, fl, _) in enumerate(scenarios):
        known[("scenario", nm)] = (fl, (), k)
    for k, (nm, fl, _) in enumerate(formulations):
        known[("formulation", nm)] = (fl, (), k)
    cells = [(i, j) for i in range(len(scenarios)) for j in range(len(formulations))]
    seen = set(cells)

    def register(kind: str, nm: str, fl: str, ov: tuple[Override, ...], entry: Any,
                 fld: str) -> int:
        had = known.get((kind, nm))
        if had is not None:
            if (had[0], had[1]) != (fl, ov):
                raise ScenarioError(f"{kind} name {nm!r} would mean two variants ({had[0]} "
                                    f"{list(had[1])} and {fl} {list(ov)}): rows would "
                                    "collide; vary a value so that the names differ", src,
                                    fld, nm)
            return had[2]
        table = scenarios if kind == "scenario" else formulations
        table.append(entry)
        known[(kind, nm)] = (fl, ov, len(table) - 1)
        if ov:
            overrides.append((kind, nm, ov))
        return len(table) - 1

    for sw in sweeps:
        sc_idx: list[int] = []
        for k, spec in enumerate(sw.scenarios):
            fld = sw.spec_field("scenario", k)
            sc, rp = _load_file("scenario", spec, base, src, fld, scenario_path, load_scenario)
            for ov, suffix in variants(sw.grid["scenario"]):
                nm = variant_name(sc.name, suffix, src, f"{sw.field}.grid")
                var = sc
                if ov:
                    try:
                        var = load_variant("scenario", rp, ov, nm)
                    except ConfigError as exc:
                        shown = _shown_ov("scenario", ov)
                        raise ScenarioError(f"scenario variant {nm!r} ({shown}): {exc}", src,
                                            f"{sw.field}.grid", shown) from None
                if duration is not None:
                    try:
                        planned_steps(duration, var.dt, src, "duration")
                    except ScenarioError as exc:
                        raise ScenarioError(f"{bare_message(exc)} (scenario {nm!r} of "
                                            f"{sw.field})", src, "duration", duration) from None
                sc_idx.append(register("scenario", nm, str(rp), ov,
                                       (nm, str(rp), float(var.duration)), fld))
        fo_idx: list[int] = []
        for k, spec in enumerate(sw.formulations):
            fld = sw.spec_field("formulation", k)
            fc, rp = _load_file("formulation", spec, base, src, fld, formulation_path,
                                load_formulation)
            for ov, suffix in variants(sw.grid["formulation"]):
                nm = variant_name(fc.name, suffix, src, f"{sw.field}.grid")
                var = fc
                if ov:
                    try:
                        var = load_variant("formulation", rp, ov, nm)
                    except ConfigError as exc:
                        shown = _shown_ov("formulation", ov)
                        raise ScenarioError(f"formulation variant {nm!r} ({shown}): {exc}",
                                            src, f"{sw.field}.grid", shown) from None
                fo_idx.append(register("formulation", nm, str(rp), ov,
                                       (nm, str(rp), var.solver_label), fld))
        for i in sc_idx:
            for j in fo_idx:
                if (i, j) in seen:
                    raise ScenarioError(f"the cell ({scenarios[i][0]}, {formulations[j][0]}) "
                                        "is already in the matrix", src, sw.field)
                seen.add((i, j))
                cells.append((i, j))
                if len(cells) * repeat > MAX_RUNS:
                    raise ScenarioError(f"the matrix with its sweeps has more than "
                                        f"{MAX_RUNS} runs (repeat {repeat})", src, sw.field)
    return tuple(cells)


def _shown_ov(kind: str, ov: tuple[Override, ...]) -> str:
    """``scenario.terrain.seed=3;...``: the overrides as the grid keys spell them."""
    return format_overrides([(f"{kind}.{k}", v) for k, v in ov])


def bench_path(name_or_path: str | Path) -> Path:
    """Resolve a shipped bench name (``bench_short``) or a path to a bench file."""
    return resolve_named_file(name_or_path, [BENCHMARKS_DIR], "bench",
                              shipped_names([BENCHMARKS_DIR], BENCH_PATTERN), ScenarioError,
                              listing="shipped benches")


def load_bench(name_or_path: str | Path) -> BenchConfig:
    """Read and validate a bench file, by path or shipped name (see :func:`parse_bench`)."""
    path = bench_path(name_or_path)
    named = path != Path(name_or_path)  # found as a shipped name, not given as a path
    return parse_bench(read_toml(path, ScenarioError), path, shipped=named)

