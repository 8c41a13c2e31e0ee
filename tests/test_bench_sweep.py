"""The sweep syntax (hybrid_qp/bench/sweep.py): expansion, names, overrides, errors. Pure and
fast: bench files are parsed and variants loaded, nothing runs."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hybrid_qp.bench import load_bench
from hybrid_qp.bench.pool import execute
from hybrid_qp.bench.results import RunOutcome, result_row
from hybrid_qp.bench.sweep import apply_overrides, load_variant, variants
from hybrid_qp.config import read_toml
from hybrid_qp.control.formulation import FormulationConfig, formulation_path
from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.sim.scenario import Scenario, load_scenario, scenario_path

REPO = Path(__file__).resolve().parents[1]

SWEEP = '''name = "sw"
duration = 2.0
[[sweep]]
scenario = "paper_circle"
formulations = ["paper_pinv", "qp_qpsolvers_daqp"]
[sweep.grid]
"scenario.terrain.seed" = [0, 1, 2]
"scenario.path.start_angle" = [5.1487]
"formulation.gains.kappa" = [4.0, 8.0]
'''


def bench(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "b.toml"
    p.write_text(text)
    return p


def test_grid_expands_to_named_cells_in_order(tmp_path: Path) -> None:
    cfg = load_bench(bench(tmp_path, SWEEP))
    runs = cfg.runs()
    assert len(runs) == 3 * 2 * 2
    assert [r.key for r in runs[:4]] == [
        ("paper_circle_seed0", "paper_pinv_kappa4", 1),
        ("paper_circle_seed0", "paper_pinv_kappa8", 1),
        ("paper_circle_seed0", "qp_qpsolvers_daqp_kappa4", 1),
        ("paper_circle_seed0", "qp_qpsolvers_daqp_kappa8", 1)]
    assert runs[-1].key == ("paper_circle_seed2", "qp_qpsolvers_daqp_kappa8", 1)
    assert len({r.run_dir for r in runs}) == len(runs)
    assert runs[0].run_dir.name == "paper_circle_seed0-paper_pinv_kappa4-r1"
    # the single-valued key is applied but does not name the variant
    assert runs[5].scenario_overrides == (("terrain.seed", 1), ("path.start_angle", 5.1487))
    assert runs[5].formulation_overrides == (("gains.kappa", 8.0),)
    assert runs[0].scenario_file == str(scenario_path("paper_circle").resolve())
    assert runs[0].formulation_file == str(formulation_path("paper_pinv").resolve())
    assert all(r.planned_duration == 2.0 for r in runs)
    assert [f[2] for f in cfg.formulations] == ["pinv", "pinv", "qpsolvers:daqp",
                                               "qpsolvers:daqp"]


def test_variant_is_the_file_with_the_fields_replaced(tmp_path: Path) -> None:
    run = load_bench(bench(tmp_path, SWEEP)).runs()[5]
    sc = load_variant("scenario", run.scenario_file, run.scenario_overrides, run.scenario)
    base = load_scenario("paper_circle")
    assert isinstance(sc, Scenario) and sc.name == "paper_circle_seed1"
    # independent reference: the same table edited by hand, parsed by the scenario parser
    from hybrid_qp.sim.scenario import parse_scenario

    data = read_toml(scenario_path("paper_circle"))
    data["terrain"]["seed"] = 1
    data["path"]["start_angle"] = 5.1487
    data["name"] = "paper_circle_seed1"
    ref = parse_scenario(data, scenario_path("paper_circle"))
    assert repr(sc.path) == repr(ref.path) and repr(sc.path) != repr(base.path)
    xy = [(0.3 * k, 2.0 + 0.1 * k) for k in range(-30, 30)]
    h = [sc.terrain.true.height(x, y) for x, y in xy]
    assert h == [ref.terrain.true.height(x, y) for x, y in xy]
    fc = load_variant("formulation", run.formulation_file, run.formulation_overrides,
                      run.formulation)
    assert isinstance(fc, FormulationConfig) and fc.name == "paper_pinv_kappa8"
    assert fc.kappa == 8.0
    fc4 = load_variant("formulation", run.formulation_file, (("gains.kappa", 4.0),), "x")
    assert fc4.kappa == 4.0 and fc4.null_space_gain == fc.null_space_gain


def test_terrain_seed_changes_the_terrain(tmp_path: Path) -> None:
    runs = load_bench(bench(tmp_path, SWEEP)).runs()
    s0 = load_variant("scenario", runs[0].scenario_file, runs[0].scenario_overrides, "a")
    s1 = load_variant("scenario", runs[4].scenario_file, runs[4].scenario_overrides, "b")
    # the bumps lie on the wheel tracks (paper_circle.toml: track_radii)
    xy = [(r * math.cos(t), r * math.sin(t)) for t in [k * 0.005 for k in range(1257)]
          for r in (2.05507684, 2.94492316)]
    assert any(s0.terrain.true.height(x, y) != s1.terrain.true.height(x, y) for x, y in xy)


def test_row_records_the_overrides(tmp_path: Path) -> None:
    run = load_bench(bench(tmp_path, SWEEP)).runs()[5]
    row = result_row(run, RunOutcome(status="completed", wall_time=1.0, steps=3))
    assert row["scenario"] == "paper_circle_seed1" and row["formulation"] == "paper_pinv_kappa8"
    assert row["overrides"] == ("scenario.terrain.seed=1;scenario.path.start_angle=5.1487;"
                                "formulation.gains.kappa=8")


def _seen(scenario: object, formulation: object, out_dir: Path, *, duration: float | None,
          progress: bool) -> object:
    raise RuntimeError(f"{type(scenario).__name__} {scenario.name} "  # type: ignore[attr-defined]
                       f"{type(formulation).__name__} {formulation.kappa}")  # type: ignore


def test_worker_gets_the_variant_objects(tmp_path: Path) -> None:
    run = load_bench(bench(tmp_path, SWEEP)).runs()[3]
    out = execute(run, _seen)
    assert out.status == ("error:RuntimeError: Scenario paper_circle_seed0 FormulationConfig "
                          "8.0")


def test_variants_labels_and_suffixes() -> None:
    v = variants([("terrain.seed", (1, 2)), ("gait.seed", (5, 6)), ("dt", (0.01,))])
    assert [s for _, s in v] == ["_terrain.seed1_gait.seed5", "_terrain.seed1_gait.seed6",
                                 "_terrain.seed2_gait.seed5", "_terrain.seed2_gait.seed6"]
    assert v[1][0] == (("terrain.seed", 1), ("gait.seed", 6), ("dt", 0.01))
    assert variants([]) == [((), "")]
    assert [s for _, s in variants([("a.flag", (True, False)), ("b", ("x", "y"))])][:2] == \
        ["_flagtrue_bx", "_flagtrue_by"]


def test_apply_overrides_copies_and_creates_tables() -> None:
    data = {"a": {"b": 1}, "c": 2}
    out = apply_overrides(data, [("a.b", 3), ("d.e.f", 4)])
    assert out == {"a": {"b": 3}, "c": 2, "d": {"e": {"f": 4}}}
    assert data == {"a": {"b": 1}, "c": 2}
    with pytest.raises(KeyError, match="c is a int, not a table"):
        apply_overrides(data, [("c.x", 1)])


def test_sweep_beside_the_plain_matrix(tmp_path: Path) -> None:
    text = ('name = "m"\nscenarios = ["short_bump"]\nformulations = ["paper_pinv"]\n'
            '[[sweep]]\nscenarios = ["short_bump"]\nformulation = "paper_pinv"\n'
            '[sweep.grid]\n"formulation.gains.kappa" = [2.0, 3.0]\n')
    cfg = load_bench(bench(tmp_path, text))
    assert [r.key for r in cfg.runs()] == [("short_bump", "paper_pinv", 1),
                                           ("short_bump", "paper_pinv_kappa2", 1),
                                           ("short_bump", "paper_pinv_kappa3", 1)]
    assert cfg.runs()[0].formulation_overrides == ()


@pytest.mark.parametrize("body, field, words", [
    ('[sweep.grid]\n"terrain.seed" = [1]', "sweep[0].grid.terrain.seed",
     "'scenario.<field>' or 'formulation.<field>'"),
    ('[sweep.grid]\n"scenario.terrain.seed" = 3', "sweep[0].grid.scenario.terrain.seed",
     "non-empty list"),
    ('[sweep.grid]\n"scenario.terrain.seed" = []', "sweep[0].grid.scenario.terrain.seed",
     "non-empty list"),
    ('[sweep.grid]\n"scenario.terrain.seed" = [1, 1]', "sweep[0].grid.scenario.terrain.seed",
     "listed twice"),
    ('[sweep.grid]\n"scenario.terrain.seed" = [[1]]', "sweep[0].grid.scenario.terrain.seed",
     "finite numbers, strings or booleans"),
    ('[sweep.grid]\n"scenario..seed" = [1]', "sweep[0].grid.scenario..seed", "empty segment"),
    ('[sweep.grid]\n"scenario.name" = ["x"]', "sweep[0].grid.scenario.name", "cannot be swept"),
    ('[sweep.grid]\n"scenario.terrain.sed" = [1, 2]', "sweep[0].grid",
     "'paper_circle_sed1' (scenario.terrain.sed=1)"),
    ('[sweep.grid]\n"scenario.dt.x" = [1, 2]', "sweep[0].grid", "dt is a float, not a table"),
    ('[sweep.grid]\n"formulation.gains.kappa" = [-1.0, 2.0]', "sweep[0].grid",
     "formulation variant 'paper_pinv_kappa-1'"),
    ('[sweep.grid]\n"scenario.terrain.kind" = ["a/b", "c"]', "sweep[0].grid",
     "path separator"),
    ('typo = 1', "sweep[0].typo", "unknown field"),
])
def test_sweep_errors_name_the_field(tmp_path: Path, body: str, field: str, words: str) -> None:
    p = bench(tmp_path, 'name = "e"\n[[sweep]]\nscenario = "paper_circle"\n'
                        'formulation = "paper_pinv"\n' + body + "\n")
    with pytest.raises(ScenarioError) as ei:
        load_bench(p)
    assert ei.value.source == str(p) and ei.value.field == field, str(ei.value)
    assert words in str(ei.value)


def test_unknown_field_error_quotes_the_parser(tmp_path: Path) -> None:
    p = bench(tmp_path, 'name = "e"\n[[sweep]]\nscenario = "paper_circle"\n'
                        'formulation = "paper_pinv"\n[sweep.grid]\n'
                        '"scenario.terrain.sed" = [1, 2]\n')
    with pytest.raises(ScenarioError, match=r"terrain\.sed: unknown field"):
        load_bench(p)


@pytest.mark.parametrize("text, field, words", [
    ('[[sweep]]\nscenario = "short_bump"\nscenarios = ["short_bump"]\n'
     'formulation = "paper_pinv"', "sweep[0].scenario", "not both"),
    ('[[sweep]]\nscenario = "nope"\nformulation = "paper_pinv"', "sweep[0].scenario",
     "nope"),
    ('[[sweep]]\nscenario = "short_bump"\nformulations = ["nope"]',
     "sweep[0].formulations[0]", "nope"),
    ('[[sweep]]\nscenario = "short_bump"', "sweep[0].formulations", "missing"),
    ('scenarios = ["short_bump"]\n[[sweep]]\nscenario = "short_bump"\n'
     'formulation = "paper_pinv"', "formulations", "both scenarios and formulations"),
    # the same cell twice: from the plain matrix and from a sweep without a varying key
    ('scenarios = ["short_bump"]\nformulations = ["paper_pinv"]\n[[sweep]]\n'
     'scenario = "short_bump"\nformulation = "paper_pinv"', "sweep[0]", "already in"),
    # one name, two variants: a single-valued key does not name the variant
    ('[[sweep]]\nscenario = "short_bump"\nformulation = "paper_pinv"\n[sweep.grid]\n'
     '"formulation.gains.kappa" = [2.0]\n[[sweep]]\nscenario = "short_bump"\n'
     'formulation = "paper_pinv"\n[sweep.grid]\n"formulation.gains.kappa" = [3.0]',
     "sweep[1].formulation", "would mean two variants"),
])
def test_bench_level_sweep_errors(tmp_path: Path, text: str, field: str, words: str) -> None:
    p = bench(tmp_path, 'name = "e"\n' + text + "\n")
    with pytest.raises(ScenarioError) as ei:
        load_bench(p)
    assert ei.value.source == str(p) and ei.value.field == field, str(ei.value)
    assert words in str(ei.value)


def test_shipped_sweep_has_100_unique_runs() -> None:
    cfg = load_bench(REPO / "benchmarks" / "bench_sweep.toml")
    runs = cfg.runs()
    assert len(runs) == 100 and len({r.key for r in runs}) == 100
    assert len({r.scenario for r in runs}) == 10 and len({r.formulation for r in runs}) == 10
    assert {dict(r.scenario_overrides)["terrain.seed"] for r in runs} == set(range(10))
    assert cfg.out == REPO / "benchmarks" / "results" / "sweep"


def test_summary_counts_the_sweep_cells(tmp_path: Path) -> None:
    from hybrid_qp.bench.report import report_body
    from hybrid_qp.bench.results import matrix_rows

    cfg = load_bench(bench(tmp_path, SWEEP))
    rows, n = matrix_rows(cfg, [])
    body = report_body(cfg, rows, "cmd", {}, n)
    assert ("Matrix: 12 cells of 3 scenario and 4 formulation variant(s) (sweeps: each row's "
            "overrides in results.csv) x 1 repeat(s) = 12 runs, duration override 2 s; "
            "0 finished (0 error(s)), 12 pending.") in body


def _fake(scenario: object, formulation: object, out_dir: Path, *, duration: float | None,
          progress: bool) -> object:
    from test_bench import FakeSummary

    return FakeSummary(out_dir, "completed", 1, 0.0, {"n_steps": 1})


def test_resume_refuses_rows_made_with_other_overrides(tmp_path: Path) -> None:
    from hybrid_qp.bench import read_results, run_bench
    from hybrid_qp.exceptions import HybridQPError

    text = ('name = "o"\nduration = 1.0\n[[sweep]]\nscenario = "short_bump"\n'
            'formulation = "paper_pinv"\n[sweep.grid]\n"formulation.gains.kappa" = [2.0, 3.0]\n'
            '"formulation.gains.null_space" = [1.0]\n')
    p = bench(tmp_path, text)
    rows = run_bench(load_bench(p), run_fn=_fake, inline=True, progress=False, command="c")
    assert [r["overrides"] for r in rows] == [
        "formulation.gains.kappa=2;formulation.gains.null_space=1",
        "formulation.gains.kappa=3;formulation.gains.null_space=1"]
    # the same grid: resumed, nothing to redo
    again = run_bench(load_bench(p), run_fn=_seen, inline=True, progress=False, command="c")
    assert [r["status"] for r in again] == ["completed", "completed"]
    # the single-valued key changed: same names, other runs; refused, rows kept
    p.write_text(text.replace("null_space\" = [1.0]", "null_space\" = [0.5]"))
    with pytest.raises(HybridQPError, match=r"made with overrides 'formulation.gains.kappa=2;"
                       r"formulation.gains.null_space=1', the bench file now asks for "
                       r"'formulation.gains.kappa=2;formulation.gains.null_space=0.5'"):
        run_bench(load_bench(p), run_fn=_seen, inline=True, progress=False, command="c")
    assert len(read_results(tmp_path / "results" / "o" / "results.csv")) == 2
