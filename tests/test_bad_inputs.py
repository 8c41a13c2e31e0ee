"""The bad-input corpus: every malformed file is rejected by its loader with a clear error.

tests/bad_inputs/ holds one directory per loader. Each file of formulations/, scenarios/ and
partitions/ is a valid input with one defect; :data:`CASES` gives, per file, the exception
class, the dotted field the message must name, phrases of the message, and a text
replacement that undoes the defect. Each case checks that loading raises exactly that class,
with the file and the field in the message (so the CLI's one line says where to look), and
that the repaired file loads, so the error is the one intended and not an accident of the
file. robots/ and terrain/ have their own tables in test_description.py and test_terrain.py;
here they only count towards the corpus and must be listed in tests/bad_inputs/README.md.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from hybrid_qp.control.formulation import load_formulation
from hybrid_qp.control.solvers import available_solvers
from hybrid_qp.exceptions import (
    ConfigError,
    FormulationError,
    HybridQPError,
    PartitionError,
    ScenarioError,
    TerrainError,
)
from hybrid_qp.partition import load_partitions, partitions_path
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.scenario import load_scenario

BAD = Path(__file__).parent / "bad_inputs"
OWN_DIRS = {"formulations": 8, "scenarios": 8, "partitions": 5}   # dir -> minimum file count
OTHER_DIRS = ("robots", "terrain")                                # tested elsewhere
MIN_CORPUS = 30
DEEP = 3000                                                        # nesting of deep_nesting.toml
HUGE = "1" + "0" * 400                                             # > 1.8e308: overflows float()


@dataclass(frozen=True)
class Case:
    """One malformed file.

    Attributes:
        error: The exact exception class expected.
        field: Dotted field path the error names (None: the file as a whole, e.g. syntax).
        words: Phrases the message must contain.
        defect: Text in the file that holds the defect (appears exactly once).
        repair: Replacement for ``defect`` that gives a valid file.
        stage: ``load`` (the loader raises) or ``K_act`` (the file loads; sizing K_act for
            SILO4's actuated joints raises).
    """

    error: type[ConfigError]
    field: str | None
    words: tuple[str, ...]
    defect: str
    repair: str
    stage: str = "load"


F, S, T, P = FormulationError, ScenarioError, TerrainError, PartitionError
ROLLING_UNKNOWN = '["body.z", "body.yaw", "*.end.vx", "*.end.wx", "*.end.wy"'

CASES: dict[str, Case] = {
    # ---------------------------------------------------------------- formulations
    "formulations/syntax_error": Case(F, None, ("TOML syntax error", "line 9"),
                                      "[objective\n", "[objective]\n"),
    "formulations/missing_kind": Case(F, "formulation", ("missing required field",),
                                      'partitions = "default"',
                                      'formulation = "pinv"\npartitions = "default"'),
    "formulations/unknown_kind": Case(F, "formulation",
                                      ("unknown value 'mpc'", "expected one of: pinv, qp"),
                                      'formulation = "mpc"', 'formulation = "pinv"'),
    "formulations/unknown_solver": Case(F, "solver.name",
                                        ("unknown or uninstalled solver 'qpsolvers:gurobi'",
                                         "available: "),
                                        '"qpsolvers:gurobi"', '"qpsolvers:daqp"'),
    "formulations/unknown_field": Case(F, "qp.weigth", ("unknown field",),
                                       "weigth = 1.0", "weight = 1.0"),
    "formulations/unknown_table": Case(F, "mpc", ("unknown field",),
                                       "[mpc]\nhorizon = 10\n", ""),
    "formulations/negative_gain": Case(F, "gains.kappa", ("must be >= 0.0", "-2.0"),
                                       "kappa = -2.0", "kappa = 2.0"),
    "formulations/negative_weight": Case(F, "qp.weight", ("must be > 0.0", "-1.0"),
                                         "weight = -1.0", "weight = 1.0"),
    "formulations/nan_weight": Case(F, "objective.k_to", ("must be finite", "nan"),
                                    "k_to = nan", "k_to = 1.0"),
    "formulations/inf_slack_weight": Case(F, "qp.slack_weight", ("must be finite", "inf"),
                                          "slack_weight = inf", "slack_weight = 1e6"),
    "formulations/wrong_type_bool": Case(F, "qp.tip_over", ("expected true or false", "'yes'"),
                                         '"yes"', "true"),
    "formulations/lambda_min_above_one": Case(F, "qp.lambda_min", ("must be <= 1.0", "1.5"),
                                              "lambda_min = 1.5", "lambda_min = 0.02"),
    "formulations/unknown_fallback": Case(F, "solver.fallback",
                                          ("unknown value 'retry'", "pinv, stop"),
                                          '"retry"', '"stop"'),
    "formulations/K_act_bool": Case(F, "objective.K_act",
                                    ("expected a number, a list or a matrix", "True"),
                                    "K_act = true", "K_act = 2.0"),
    "formulations/K_act_negative_entry": Case(F, "objective.K_act[5]",
                                              ("must be >= 0.0", "-1.0"),
                                              "1.0, -1.0, 1.0", "1.0, 0.5, 1.0"),
    "formulations/K_act_wrong_size": Case(F, "objective.K_act",
                                          ("8 entries", "n_a = 12"),
                                          "1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]",
                                          "1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, "
                                          "1.0, 1.0]", stage="K_act"),
    "formulations/K_act_matrix_wrong_size": Case(F, "objective.K_act",
                                                 ("3x3", "expected 12x12"),
                                                 "K_act = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], "
                                                 "[0.0, 0.0, 1.0]]", "K_act = 1.0",
                                                 stage="K_act"),
    "formulations/kappa_huge": Case(F, "gains.kappa", ("got 1e+300", "range [0.0, 1000.0] 1/s"),
                                    "kappa = 1e300", "kappa = 2.0"),
    "formulations/damping_huge": Case(F, "pinv.damping", ("got 1e+200", "range [0.0, 100.0]"),
                                      "damping = 1e200", "damping = 0.0"),
    "formulations/free_bound_tiny": Case(F, "qp.free_bound",
                                         ("must be >= 1.0, got 1e-300", "range [1.0, "),
                                         "free_bound = 1e-300", "free_bound = 100.0"),
    "formulations/primal_tol_huge": Case(F, "solver.primal_tol",
                                         ("got 1e+300", "range [1e-14, 0.1]"),
                                         "primal_tol = 1e300", "primal_tol = 1e-6"),
    "formulations/huge_integer": Case(F, "gains.kappa", (), HUGE, "2.0"),
    # ---------------------------------------------------------------- scenarios
    "scenarios/syntax_error": Case(S, None, ("TOML syntax error", "line 5"),
                                   '"rolling\n', '"rolling"\n'),
    "scenarios/missing_duration": Case(S, "duration", ("missing required field",),
                                       "dt = 0.01", "dt = 0.01\nduration = 20.0"),
    "scenarios/unknown_field": Case(S, "gait.cycle_time", ("unknown field",),
                                    "cycle_time = 3.5", "cycle = 3.5"),
    "scenarios/negative_dt": Case(S, "dt", ("must be > 0.0", "-0.01"),
                                  "dt = -0.01", "dt = 0.01"),
    "scenarios/nan_duration": Case(S, "duration", ("must be finite", "nan"),
                                   "duration = nan", "duration = 20.0"),
    "scenarios/wrong_type": Case(S, "gait.cycle", ("expected a number", "'slow'"),
                                 '"slow"', "3.5"),
    "scenarios/unknown_initial_mode": Case(S, "initial_mode",
                                           ("unknown value 'flying'", "rolling, walking"),
                                           '"flying"', '"walking"'),
    "scenarios/path_negative_radius": Case(S, "path.radius", ("must be > 0.0", "-2.5"),
                                           "radius = -2.5", "radius = 2.5"),
    "scenarios/path_inf_period": Case(S, "path.period", ("must be finite", "inf"),
                                      "period = inf", "period = 400.0"),
    "scenarios/path_zero_period": Case(S, "path.period", ("must be > 0.0", "0.0"),
                                       "period = 0.0", "period = 400.0"),
    "scenarios/path_bad_direction": Case(S, "path.direction",
                                         ("must be 1 (counter-clockwise) or -1 (clockwise)",
                                          "got 2"),
                                         "direction = 2", "direction = -1"),
    "scenarios/path_unknown_kind": Case(S, "path.kind",
                                        ("unknown value 'spiral'",
                                         "circle, line, polyline, figure_eight"),
                                        '"spiral"', '"circle"'),
    "scenarios/unknown_terrain_kind": Case(T, "terrain.kind",
                                           ("unknown value 'lava'",
                                            "flat, bumps, annulus_bumps, grid"),
                                           '"lava"', '"flat"'),
    "scenarios/bump_too_high": Case(T, "terrain.bumps[0].height", ("must be <= 0.2", "0.5"),
                                    "height = 0.5", "height = 0.08"),
    "scenarios/bad_grid_file": Case(T, "terrain.file",
                                    ("ragged.csv", "line 4 has 6 values"),
                                    'kind = "grid"\nfile = "../terrain/ragged.csv"',
                                    'kind = "flat"'),
    "scenarios/missing_grid_file": Case(T, "terrain.file", ("no_such_grid.csv",
                                                            "file not found"),
                                        'kind = "grid"\nfile = "no_such_grid.csv"',
                                        'kind = "flat"'),
    "scenarios/empty_gait_order": Case(S, "gait.order", ("the gait order is empty",),
                                       "order = []", 'order = ["leg1", "leg4", "leg2", "leg3"]'),
    "scenarios/repeated_gait_leg": Case(S, "gait.order", ("a leg appears twice",),
                                        '"leg1", "leg4", "leg1"', '"leg1", "leg4", "leg2"'),
    "scenarios/eps_above_a": Case(S, "switching.eps", ("exceeds a", "walking could never end"),
                                  "eps_deg = 4.0", "eps_deg = 1.5"),
    "scenarios/stuck_end_before_start": Case(S, "faults.stuck_joint.end",
                                             ("end 5.0 < start 10.0",),
                                             "end = 5.0", "end = 15.0"),
    "scenarios/solver_fault_rate": Case(S, "faults.solver.rate", ("must be <= 1.0", "1.5"),
                                        "rate = 1.5", "rate = 0.05"),
    "scenarios/negative_wheel_slip": Case(S, "faults.wheel_slip", ("must be >= 0.0", "-0.1"),
                                          "wheel_slip = -0.1", "wheel_slip = 0.1"),
    "scenarios/huge_integer_in_list": Case(S, "path.center[0]", (), HUGE, "0.0"),
    "scenarios/huge_switching_angle": Case(S, "switching.a_deg", (), "a_deg = 1e300",
                                           "a_deg = 3.0"),
    "scenarios/huge_bump_radius": Case(T, "terrain.bumps[0].radius", (), "radius = 2.2e299",
                                       "radius = 0.22"),
    "scenarios/grid_name_nul": Case(T, "terrain.file", (),
                                    'kind = "grid"\nfile = "grid\\u0000.csv"', 'kind = "flat"'),
    "scenarios/dt_tiny": Case(S, "dt", ("must be >= 1e-05, got 1e-12", "range [1e-05, 1.0] s"),
                              "dt = 1e-12", "dt = 0.01"),
    "scenarios/duration_not_multiple": Case(S, "duration", ("whole multiple of dt = 0.01 s",),
                                            "duration = 20.005", "duration = 20.0"),
    "scenarios/duration_below_dt": Case(S, "duration", ("at least one control period",),
                                        "duration = 0.004", "duration = 0.04"),
    "scenarios/body_height_huge": Case(S, "reference.body_height",
                                       ("got 1e+300", "range (0.0, 10.0] m"),
                                       "body_height = 1e300", "body_height = 0.32"),
    "scenarios/imu_noise_huge": Case(S, "faults.imu_noise_deg",
                                     ("got 1e+308", "range [0.0, 45.0] deg"),
                                     "imu_noise_deg = 1e308", "imu_noise_deg = 0.5"),
    "scenarios/name_escapes": Case(S, "name", ("invalid name '../../escaped'", "separator"),
                                   '"../../escaped"', '"escaped"'),
    "scenarios/unknown_stuck_joint": Case(S, "faults.stuck_joint.joint",
                                          ("unknown joint 'leg3/toe' of robot 'silo4'",),
                                          '"leg3/toe"', '"leg3/knee"'),
    "scenarios/unknown_robot": Case(S, "robot", ("unknown robot 'silo5'",
                                                 "hexapod, mobile_manipulator, rover, silo4"),
                                    '"silo5"', '"silo4"'),
    "scenarios/deep_nesting": Case(S, None, (), "[" * DEEP + "]" * DEEP, '"deep"'),
    # ---------------------------------------------------------------- partitions
    "partitions/syntax_error": Case(P, None, ("TOML syntax error", "Unclosed array"),
                                    '"*.knee"\n', '"*.knee"]\n'),
    "partitions/unknown_quantity": Case(P, "modes.rolling.desired[2]",
                                        ("pattern 'body.w' matches no quantity",),
                                        '"body.y", "body.w"', '"body.y", "body.roll"'),
    "partitions/unknown_leg": Case(P, "modes.rolling.unknown[5]",
                                   ("pattern 'leg5.end.wz' matches no quantity",),
                                   ', "leg5.end.wz"', ""),
    "partitions/quantity_in_two_sets": Case(P, "modes.rolling.desired",
                                            ("'body.x' used in both unknown and desired",),
                                            '"body.yaw", "body.x",', '"body.yaw",'),
    "partitions/quantity_twice_in_set": Case(P, "modes.rolling.desired",
                                             ("'body.y' used twice in desired",),
                                             '"body.pitch", "body.y"]', '"body.pitch"]'),
    "partitions/phase_twice": Case(P, "modes.walking.phases[4]",
                                   ("phase 'leg1' is listed twice",),
                                   '"leg3", "leg1"]', '"leg3", "none"]'),
    "partitions/two_rest_sets": Case(P, "modes.rolling.known", ('only one set may be "rest"',),
                                     'unknown = "rest"', f"unknown = {ROLLING_UNKNOWN}]"),
    "partitions/passive_actuated": Case(P, "modes.rolling.actuated",
                                        ("'leg1.ankle' is a passive joint",),
                                        ', "*.ankle"]', "]"),
    "partitions/missing_set": Case(P, "modes.walking.unknown", ("missing required field",),
                                   'known = "rest"',
                                   'unknown = ["body.z", "body.yaw", "{stance}.ankle", '
                                   '"{stance}.heel", "{stance}.sole", "{swing}.end.wx", '
                                   '"{swing}.end.wy", "{swing}.end.wz"]\nknown = "rest"'),
    "partitions/bad_phase": Case(P, "modes.walking.phases[3]",
                                 ("phase 'leg5' is not a leg name", "leg1, leg2, leg3, leg4"),
                                 '"leg5"', '"leg3"'),
    "partitions/no_modes": Case(P, "modes", ("no modes defined",), "[modes]\n",
                                "[modes.rolling]\nactuated = [\"*.hip\"]\nknown = \"rest\"\n"
                                "desired = []\nunknown = []\n"),
    "partitions/uncovered_quantities": Case(P, "modes.rolling.known",
                                            ("quantities in no set", "leg1.end.vx"),
                                            "known = []", 'known = "rest"'),
    "partitions/wrong_type": Case(P, "modes.rolling.actuated",
                                  ("expected a list of quantity patterns", "'*.hip'"),
                                  'actuated = "*.hip"', 'actuated = ["*.hip"]'),
    "partitions/unknown_field": Case(P, "robots", ("unknown field",),
                                     "robots = ", "robot = "),
}


def _path(key: str) -> Path:
    return BAD / f"{key}.toml"


def _load(kind: str, path: Path, model: KinematicsModel) -> Any:
    loaders: dict[str, Callable[[Path], Any]] = {
        "formulations": load_formulation,
        "scenarios": load_scenario,
        "partitions": lambda p: load_partitions(p, model),
    }
    return loaders[kind](path)


def _n_actuated(model: KinematicsModel) -> int:
    """n_a of SILO4's default partitions (the same in every mode and phase)."""
    sizes = {part.n_a for part in load_partitions(partitions_path("silo4"), model)}
    assert len(sizes) == 1
    return sizes.pop()


def _exercise(case: Case, kind: str, path: Path, model: KinematicsModel) -> Any:
    """Load ``path``; for ``K_act`` cases also size K_act for SILO4's actuated joints."""
    out = _load(kind, path, model)
    if case.stage == "K_act":
        n_a = _n_actuated(model)
        assert n_a == 12
        return out.K_matrix(n_a)
    return out


# ----------------------------------------------------------------------- corpus accounting
def test_corpus_files_match_the_table():
    for kind, minimum in OWN_DIRS.items():
        on_disk = sorted(p.stem for p in (BAD / kind).iterdir())
        assert all(p.suffix == ".toml" for p in (BAD / kind).iterdir())
        in_table = sorted(k.split("/")[1] for k in CASES if k.startswith(kind + "/"))
        assert on_disk == in_table, kind
        assert len(on_disk) >= minimum, kind


def _corpus_files() -> list[Path]:
    """Every malformed input of the corpus (the terrain generator script excluded)."""
    files = []
    for kind in (*OWN_DIRS, *OTHER_DIRS):
        files += [p for p in sorted((BAD / kind).iterdir()) if p.is_file() and p.suffix != ".py"]
    return files


def test_corpus_size_across_all_loaders():
    files = _corpus_files()
    per_dir = {kind: sum(1 for p in files if p.parent.name == kind)
               for kind in (*OWN_DIRS, *OTHER_DIRS)}
    assert len(files) >= MIN_CORPUS, per_dir
    assert all(n > 0 for n in per_dir.values()), per_dir


def test_readme_lists_every_file_with_its_defect():
    text = (BAD / "README.md").read_text(encoding="utf-8")
    rows = {}
    for m in re.finditer(r"^\|\s*`([^`]+)`\s*\|\s*(.+?)\s*\|\s*$", text, re.M):
        rows[m.group(1)] = m.group(2)
    listed = {f"{p.parent.name}/{p.name}" for p in _corpus_files()}
    assert listed <= set(rows), sorted(listed - set(rows))
    assert set(rows) <= listed, sorted(set(rows) - listed)
    assert all(len(defect) > 10 for defect in rows.values())
    for key, case in CASES.items():   # the error column agrees with the table above
        field = f"`{case.field}`" if case.field else "(whole file)"
        assert rows[key + ".toml"].endswith(f"| {case.error.__name__}, {field}"), key


# ----------------------------------------------------------------------- each bad file
@pytest.mark.parametrize("key", sorted(CASES))
def test_bad_file_raises_a_clear_error(key, silo4_model):
    case = CASES[key]
    kind = key.split("/")[0]
    path = _path(key)
    with pytest.raises(HybridQPError) as info:
        _exercise(case, kind, path, silo4_model)
    exc = info.value
    assert type(exc) is case.error, f"{type(exc).__name__}: {exc}"
    msg = str(exc)
    assert exc.source == str(path)
    assert msg.startswith(str(path) + ": ")
    assert exc.field == case.field
    if case.field is not None:
        assert msg.startswith(f"{path}: {case.field}: ")
    for word in case.words:
        assert word in msg
    assert "\n" not in msg    # the CLI prints it as one line


@pytest.mark.parametrize("key", sorted(CASES))
def test_repaired_file_loads(key, silo4_model, tmp_path):
    """Undoing the defect gives a valid file: the error above is the one intended."""
    case = CASES[key]
    kind = key.split("/")[0]
    text = _path(key).read_text(encoding="utf-8")
    assert text.count(case.defect) == 1, "the defect must be unambiguous"
    fixed = tmp_path / kind / _path(key).name
    fixed.parent.mkdir()
    fixed.write_text(text.replace(case.defect, case.repair), encoding="utf-8")
    assert _exercise(case, kind, fixed, silo4_model) is not None


# ----------------------------------------------------------------------- specific messages
def test_unknown_solver_error_lists_every_available_solver(silo4_model):
    avail = available_solvers()
    assert "qpsolvers:daqp" in avail
    with pytest.raises(FormulationError) as info:
        load_formulation(_path("formulations/unknown_solver"))
    listed = str(info.value).split("available: ", 1)[1].split(", ")
    assert listed == avail
    assert info.value.value == "qpsolvers:gurobi"


@pytest.mark.parametrize("key", ["formulations/K_act_wrong_size",
                                 "formulations/K_act_matrix_wrong_size"])
def test_K_act_size_is_checked_against_the_model(key, silo4_model):
    """The file alone is valid; the size error needs the partition's n_a (12 for SILO4)."""
    cfg = load_formulation(_path(key))
    with pytest.raises(FormulationError, match="objective.K_act"):
        cfg.K_matrix(_n_actuated(silo4_model))
    n_wrong = 8 if "matrix" not in key else 3
    assert cfg.K_matrix(n_wrong).shape == (n_wrong, n_wrong)


def test_grid_error_names_the_scenario_and_the_grid_file(silo4_model):
    path = _path("scenarios/bad_grid_file")
    with pytest.raises(TerrainError) as info:
        load_scenario(path)
    msg = str(info.value)
    grid = path.parent / "../terrain/ragged.csv"
    assert msg.startswith(f"{path}: terrain.file: {grid}: cannot parse CSV")
    assert grid.resolve() == (BAD / "terrain" / "ragged.csv").resolve()


def test_offending_value_is_kept_on_the_error(silo4_model):
    cases = {"formulations/negative_gain": -2.0, "scenarios/path_bad_direction": 2,
             "partitions/bad_phase": "leg5", "scenarios/unknown_terrain_kind": "lava"}
    for key, value in cases.items():
        with pytest.raises(ConfigError) as info:
            _load(key.split("/")[0], _path(key), silo4_model)
        assert info.value.value == value, key


# ----------------------------------------------------------------------- no false alarms
@pytest.mark.parametrize("text", ['formulation = "pinv"\n', 'formulation = "qp"\n'])
def test_minimal_formulation_loads_with_documented_defaults(text, tmp_path):
    """Every key but ``formulation`` is optional (module docstring of control/formulation.py):
    the validation behind the corpus must not reject a file for omitting one."""
    path = tmp_path / "minimal.toml"
    path.write_text(text)
    cfg = load_formulation(path)
    assert cfg.name == "minimal"
    assert (cfg.kappa, cfg.null_space_gain, cfg.k_to, cfg.K_act) == (8.0, 1.0, 1.0, 1.0)
    assert cfg.solver == "qpsolvers:daqp" and cfg.fallback == "pinv"
    assert cfg.K_matrix(3).tolist() == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def test_minimal_scenario_loads_with_documented_defaults(tmp_path):
    path = tmp_path / "minimal.toml"
    path.write_text("duration = 5.0\n")
    sc = load_scenario(path)
    assert (sc.name, sc.robot, sc.duration, sc.dt) == ("minimal", "silo4", 5.0, 0.01)
    assert sc.gait.order == ("leg1", "leg4", "leg2", "leg3")
    assert sc.path.radius == 2.5 and sc.path.period == 400.0
    assert sc.switching.eps == pytest.approx(0.3 * sc.switching.a)
