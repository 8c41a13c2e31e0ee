"""Ranges and names of every loader field, and messages that point at the file.

Each :class:`Case` takes a valid shipped file (a scenario, a formulation, the SILO4
description or partitions, a small bench file), replaces one text by an out-of-range or
malformed value and expects the loader to raise exactly ``error`` with a one-line message
``<file>: <dotted field>: ...`` that quotes the value and the range (``words``). Every case
runs twice: through its loader, and through ``hybrid_qp.cli.main`` in process (exit 2, one
line on stderr, nothing written outside ``tmp_path``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import pytest

from hybrid_qp.bench.config import load_bench
from hybrid_qp.cli import main as cli_main
from hybrid_qp.config import read_toml, resolve_named_file
from hybrid_qp.control.formulation import FORMULATIONS_DIR, load_formulation
from hybrid_qp.exceptions import (
    ConfigError,
    DescriptionError,
    FormulationError,
    PartitionError,
    ScenarioError,
    TerrainError,
)
from hybrid_qp.partition import load_partitions, partitions_path
from hybrid_qp.robot.description import load_description, robot_path, shipped_robots
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.sim.runner import Simulation
from hybrid_qp.sim.scenario import MAX_STEPS, SCENARIOS_DIR, load_scenario, planned_steps

REPO = Path(__file__).resolve().parents[1]
S, F, T, D, P = ScenarioError, FormulationError, TerrainError, DescriptionError, PartitionError
BENCH = 'name = "t"\nscenarios = ["short_bump"]\nformulations = ["paper_pinv"]\njobs = 1\n' \
        'repeat = 1\n'
QP_ROWS = ('name = "rows"\nformulation = "qp"\n[[qp.rows]]\nkind = "joint_position"\n'
           'margin = 0.0\n[[qp.rows]]\nkind = "tip_over"\nrecovery = 2.0\n')
BASES: dict[str, Path | str] = {
    "scenario": SCENARIOS_DIR / "short_bump.toml",
    "stuck": SCENARIOS_DIR / "faults" / "fault_stuck_joint.toml",
    "qp": FORMULATIONS_DIR / "qp_qpsolvers_daqp.toml",
    "pinv": FORMULATIONS_DIR / "paper_pinv.toml",
    "rows": QP_ROWS,
    "robot": robot_path("silo4"),
    "partitions": partitions_path("silo4"),
    "bench": BENCH,
}


@dataclass(frozen=True)
class Case:
    """One bad value.

    Attributes:
        base: Key of :data:`BASES`, the valid file the case edits.
        defect: Text of the base file replaced (its first occurrence).
        value: The replacement that makes the file invalid.
        error: The exact exception class expected.
        field: Dotted field the message names.
        words: Phrases the message must contain (the value, the range or the reason).
    """

    base: str
    defect: str
    value: str
    error: type[ConfigError]
    field: str
    words: tuple[str, ...]


DT_RANGE = "(range [1e-05, 1.0] s)"
CASES: dict[str, Case] = {
    # ------------------------------------------------------------------ scenario: run length
    "dt_tiny": Case("scenario", "dt = 0.01", "dt = 1e-12", S, "dt",
                    ("must be >= 1e-05, got 1e-12", DT_RANGE)),
    "dt_huge": Case("scenario", "dt = 0.01", "dt = 5.0", S, "dt",
                    ("must be <= 1.0, got 5.0", DT_RANGE)),
    "duration_below_dt": Case("scenario", "duration = 30.0", "duration = 0.004", S, "duration",
                              ("at least one control period dt = 0.01 s", "0.004")),
    "duration_not_multiple": Case("scenario", "duration = 30.0", "duration = 20.005", S,
                                  "duration", ("whole multiple of dt = 0.01 s", "20.005")),
    "duration_huge": Case("scenario", "duration = 30.0", "duration = 1e308", S, "duration",
                          ("more than 10000000 steps", "got 1e+308")),
    "duration_too_many_steps": Case("scenario", "duration = 30.0", "duration = 100000.01", S,
                                    "duration", ("more than 10000000 steps of dt = 0.01 s",
                                                 "range [0.01, 100000.0] s")),
    "duration_negative": Case("scenario", "duration = 30.0", "duration = -1.0", S, "duration",
                              ("must be > 0, got -1.0",)),
    # ------------------------------------------------------------------ scenario: path, gait
    "path_radius": Case("scenario", "radius = 2.5", "radius = 1e300", S, "path.radius",
                        ("got 1e+300", "(range (0.0, 1000.0] m)")),
    "path_period": Case("scenario", "period = 400.0", "period = 1e300", S, "path.period",
                        ("(range (0.0, 1000000.0] s)",)),
    "path_center": Case("scenario", "center = [0.0, 0.0]", "center = [1e6, 0.0]", S,
                        "path.center[0]", ("got 1000000.0", "(range [-10000.0, 10000.0] m)")),
    "path_start_angle": Case("scenario", "start_angle = -1.5707963267948966",
                             "start_angle = -100.0", S, "path.start_angle",
                             ("got -100.0", "(range [-6.283185307179586, 6.283185307179586] "
                                            "rad)")),
    "gait_cycle": Case("scenario", "cycle = 3.5", "cycle = 1e6", S, "gait.cycle",
                       ("(range (0.0, 600.0] s)",)),
    "gait_swing_height": Case("scenario", "cycle = 3.5", "cycle = 3.5\nswing_height = 5.0", S,
                              "gait.swing_height", ("got 5.0", "(range [0.0, 1.0] m)")),
    "gait_max_wait": Case("scenario", "cycle = 3.5", "cycle = 3.5\nmax_wait = 1e9", S,
                          "gait.max_wait", ("(range [0.0, 600.0] s)",)),
    "gait_unknown_leg": Case("scenario", "cycle = 3.5", 'cycle = 3.5\norder = ["leg1", "leg7"]',
                             S, "gait.order[1]", ("'leg7' is not a leg", "leg1, leg2")),
    "switching_a": Case("scenario", "a_deg = 3.0\neps_deg = 1.5", "a = 10.0", S, "switching.a",
                        ("got 10.0", "(range [0.0, 2.4674011002723395] rad^2)")),
    "switching_lookahead": Case("scenario", "a_deg = 3.0", "a_deg = 3.0\nlookahead = 1e300",
                                S, "switching.lookahead", ("(range [0.0, 100.0] m)",)),
    "body_height_huge": Case("scenario", "a_deg = 3.0", "a_deg = 3.0\n[reference]\n"
                             "body_height = 1e300", S, "reference.body_height",
                             ("got 1e+300", "(range (0.0, 10.0] m)")),
    "body_height_zero": Case("scenario", "a_deg = 3.0", "a_deg = 3.0\n[reference]\n"
                             "body_height = 0.0", S, "reference.body_height",
                             ("must be > 0.0, got 0.0",)),
    "k_lat": Case("scenario", "a_deg = 3.0", "a_deg = 3.0\n[reference]\nk_lat = 1e9", S,
                  "reference.k_lat", ("(range [0.0, 1000.0] 1/m)",)),
    # ------------------------------------------------------------------ scenario: faults
    "imu_noise": Case("scenario", "a_deg = 3.0", "a_deg = 3.0\n[faults]\nimu_noise_deg = 1e308",
                      S, "faults.imu_noise_deg", ("got 1e+308", "(range [0.0, 45.0] deg)")),
    "slip_noise": Case("scenario", "a_deg = 3.0", "a_deg = 3.0\n[faults]\nwheel_slip_noise = 5",
                       S, "faults.wheel_slip_noise", ("got 5.0", "(range [0.0, 1.0])")),
    "fault_seed": Case("scenario", "a_deg = 3.0", "a_deg = 3.0\n[faults]\nseed = 1099511627776",
                       S, "faults.seed", ("got 1099511627776", "(range [0, 4294967295])")),
    "stuck_start": Case("stuck", "start = 3.0", "start = 1e300", S, "faults.stuck_joint.start",
                        ("(range [0.0, 10000000.0] s)",)),
    "stuck_unknown_joint": Case("stuck", '"leg3/knee"', '"leg9/knee"', S,
                                "faults.stuck_joint.joint",
                                ("unknown joint 'leg9/knee' of robot 'silo4'", "leg1/shoulder")),
    # ------------------------------------------------------------------ scenario: names
    "unknown_robot": Case("scenario", 'robot = "silo4"', 'robot = "silo5"', S, "robot",
                          ("unknown robot 'silo5'; shipped robots: "
                           + ", ".join(shipped_robots()),)),
    "name_escapes": Case("scenario", 'name = "short_bump"', 'name = "../../escaped"', S, "name",
                         ("invalid name '../../escaped'", "path separator")),
    "name_empty": Case("scenario", 'name = "short_bump"', 'name = ""', S, "name",
                       ("must not be empty",)),
    "name_nul": Case("scenario", 'name = "short_bump"', 'name = "a\\u0000b"', S, "name",
                     ("NUL",)),
    "name_long": Case("scenario", 'name = "short_bump"', f'name = "{"n" * 200}"', S, "name",
                      ("200 characters long (at most 128)",)),
    "robot_path_nul": Case("scenario", 'robot = "silo4"', 'robot = "../r\\u0000.toml"', S,
                           "robot", ("contains a NUL character",)),
    "description_array": Case("scenario", 'name = "short_bump"',
                              'name = "short_bump"\ndescription = [' + "1, " * 999 + "1]", S,
                              "description", ("expected a string, got a list of 1000 items",)),
    "description_long": Case("scenario", 'name = "short_bump"',
                             f'name = "short_bump"\ndescription = "{"d" * 20000}"', S,
                             "description", ("20000 characters long (at most 10000)",)),
    # ------------------------------------------------------------------ scenario: terrain
    "bump_x": Case("scenario", "x = 0.50", "x = 1e300", T, "terrain.bumps[0].x",
                   ("(range [-10000.0, 10000.0] m)",)),
    "terrain_base": Case("scenario", "base = 0.0", "base = 1e300", T, "terrain.base",
                         ("got 1e+300", "(range [-10.0, 10.0] m)")),
    "map_error": Case("scenario", "base = 0.0", "base = 0.0\nmap_error = 1e300", T,
                      "terrain.map_error", ("(range [0.0, 1.0] m)",)),
    "map_error_wavelength": Case("scenario", "base = 0.0", "base = 0.0\nmap_error = "
                                 "{ amplitude = 0.01, wavelength = 1e300 }", T,
                                 "terrain.map_error.wavelength",
                                 ("(range (0.0, 10000.0] m)",)),
    "grid_height": Case("scenario", 'kind = "bumps"', 'kind = "grid"\nfile = "huge.csv"', T,
                        "terrain.file", ("huge.csv: heights: value 1e+300 at row 0, column 2 "
                                         "outside the range [-10.0, 10.0] m",)),
    # ------------------------------------------------------------------ formulations
    "kappa": Case("qp", "kappa = 8.0", "kappa = 1e300", F, "gains.kappa",
                  ("got 1e+300", "(range [0.0, 1000.0] 1/s)")),
    "null_space": Case("qp", "null_space = 1.0", "null_space = 1e9", F, "gains.null_space",
                       ("(range [0.0, 1000.0] 1/s)",)),
    "k_to": Case("qp", "k_to = 1.0", "k_to = 1e300", F, "objective.k_to",
                 ("(range [0.0, 1000000.0])",)),
    "K_act_entry": Case("qp", "K_act = 1.0", "K_act = [1.0, 1e300]", F, "objective.K_act[1]",
                        ("got 1e+300", "(range [0.0, 1000000.0])")),
    "margin_target": Case("qp", "K_act = 1.0", "K_act = 1.0\nmargin_target = 1.5", F,
                          "objective.margin_target", ("got 1.5", "(range [0.0, 1.0])")),
    "null_space_max_rate": Case("qp", "K_act = 1.0", "K_act = 1.0\nmax_rate = 0.0", F,
                                "objective.max_rate", ("(range (0.0, 100.0] rad/s or m/s)",)),
    "null_space_step": Case("qp", "K_act = 1.0", 'K_act = 1.0\nstep = "newton"', F,
                            "objective.step", ("'newton'", "gradient, margin_rate")),
    "damping": Case("pinv", "damping = 0.0", "damping = 1e200", F, "pinv.damping",
                    ("got 1e+200", "(range [0.0, 100.0])")),
    "free_bound": Case("qp", "limit_margin = 0.0", "limit_margin = 0.0\nfree_bound = 1e-300", F,
                       "qp.free_bound", ("must be >= 1.0, got 1e-300",
                                         "(range [1.0, 1000000.0] rad/s or m/s)")),
    "slack_weight": Case("qp", "slack_weight = 1e3", "slack_weight = 1e300", F,
                         "qp.slack_weight", ("(range (0.0, 1000000.0])",)),
    "slack_scale": Case("qp", "slack_weight = 1e3", "slack_weight = 1e3\n"
                        "slack_scale = 1e-9", F, "qp.slack_scale",
                        ("got 1e-09", "(range [0.001, 1000.0] rad/s or m/s)")),
    "tip_recovery": Case("qp", "lambda_min = 0.02", "lambda_min = 0.02\ntip_recovery = 1e300",
                         F, "qp.tip_recovery", ("(range [0.0, 1000.0] 1/s)",)),
    "limit_margin": Case("qp", "limit_margin = 0.0", "limit_margin = 5.0", F, "qp.limit_margin",
                         ("got 5.0", "(range [0.0, 1.0] rad or m)")),
    "primal_tol_huge": Case("qp", 'fallback = "pinv"', 'fallback = "pinv"\nprimal_tol = 1e300',
                            F, "solver.primal_tol", ("(range [1e-14, 0.1])",)),
    "primal_tol_tiny": Case("qp", 'fallback = "pinv"', 'fallback = "pinv"\nprimal_tol = 1e-300',
                            F, "solver.primal_tol", ("must be >= 1e-14, got 1e-300",)),
    "row_margin": Case("rows", "margin = 0.0", "margin = 3.0", F, "qp.rows[0].margin",
                       ("(range [0.0, 1.0] rad or m)",)),
    "row_recovery": Case("rows", "recovery = 2.0", "recovery = 1e9", F, "qp.rows[1].recovery",
                         ("(range [0.0, 1000.0] 1/s)",)),
    "formulation_name": Case("pinv", 'name = "paper_pinv"', 'name = "a/b"', F, "name",
                             ("invalid name 'a/b'", "path separator")),
    "formulation_partitions": Case("pinv", 'partitions = "default"', 'partitions = "mine"', F,
                                   "partitions",
                                   ("expected 'default' or 'paper' or 'tipover' or a path",)),
    # ------------------------------------------------------------------ robot description
    "body_mass": Case("robot", "mass = 20.0", "mass = 1e300", D, "body.mass",
                      ("(range (0.0, 10000.0] kg)",)),
    "body_size": Case("robot", "size = [0.60,", "size = [600.0,", D, "body.size[0]",
                      ("got 600.0", "(range [0.0, 10.0] m)")),
    "joint_velocity": Case("robot", "velocity = 90.0        #", "velocity = 1e9        #", D,
                           "templates.insect_leg.joints[0].velocity",
                           ("(range (0.0, 3600.0] deg/s)",)),
    "joint_limit": Case("robot", "lower = -45.0", "lower = -1000.0", D,
                        "templates.insect_leg.joints[0].lower",
                        ("got -1000.0", "(range [-720.0, 720.0] deg)")),
    "dh_length": Case("robot", "dh = [0.0, 0.0, 0.06, 90.0]", "dh = [0.0, 1e300, 0.06, 90.0]", D,
                      "templates.insect_leg.joints[0].dh[1]", ("(range [-10.0, 10.0] m)",)),
    "dh_angle": Case("robot", "dh = [0.0, 0.0, 0.06, 90.0]", "dh = [0.0, 0.0, 0.06, 900.0]", D,
                     "templates.insect_leg.joints[0].dh[3]",
                     ("got 900.0", "(range [-360.0, 360.0] deg)")),
    "link_mass": Case("robot", "mass = 0.5", "mass = 1e300", D,
                      "templates.insect_leg.joints[0].mass", ("(range [0.0, 1000.0] kg)",)),
    "wheel_radius": Case("robot", "radius = 0.06", "radius = 1e300", D,
                         "templates.insect_leg.end.radius", ("(range (0.0, 10.0] m)",)),
    "mount_xyz": Case("robot", "xyz = [0.25, 0.15, 0.0]", "xyz = [1e300, 0.15, 0.0]", D,
                      "limbs[0].mount.xyz[0]", ("(range [-10.0, 10.0] m)",)),
    "robot_name": Case("robot", 'name = "silo4"', 'name = ".."', D, "name",
                       ("invalid name '..'",)),
    # ------------------------------------------------------------------ partitions
    "phase_twice": Case("partitions", '"leg3", "none"]', '"leg3", "leg1"]', P,
                        "modes.walking.phases[4]", ("phase 'leg1' is listed twice",)),
    "phases_empty": Case("partitions", 'phases = ["leg1", "leg4", "leg2", "leg3", "none"]',
                         "phases = []", P, "modes.walking.phases", ("the list is empty",)),
    # ------------------------------------------------------------------ bench files
    "bench_repeat": Case("bench", "repeat = 1", "repeat = 100000000", S, "repeat",
                         ("(range [1, 10000])",)),
    "bench_size": Case("bench", '["paper_pinv"]\njobs = 1\nrepeat = 1',
                       '["paper_pinv", "qp_qpsolvers_daqp"]\njobs = 1\nrepeat = 6000', S, "repeat",
                       ("1 scenario(s) x 2 formulation(s) x repeat 6000 = 12000 runs; at most "
                        "10000",)),
    "bench_duration": Case("bench", "jobs = 1", "jobs = 1\nduration = 2.005", S, "duration",
                           ("whole multiple of dt = 0.01 s", "scenario 'short_bump'")),
    "bench_jobs": Case("bench", "jobs = 1", "jobs = 100000", S, "jobs", ("(range [1, 256])",)),
    "bench_name": Case("bench", 'name = "t"', 'name = ".."', S, "name", ("invalid name '..'",)),
    "bench_section": Case("bench", "jobs = 1", f'jobs = 1\nsection = "{"s" * 300}"', S,
                          "section", ("300 characters long (at most 200)",)),
    "bench_out_nul": Case("bench", "jobs = 1", 'jobs = 1\nout = "res\\u0000"', S, "out",
                          ("contains a NUL character",)),
    "bench_empty_scenario": Case("bench", '["short_bump"]', '[""]', S, "scenarios[0]",
                                 ("empty scenario name",)),
}

#: ``hybrid-qp`` arguments that load each kind of file (``{P}`` the file, ``{O}`` an output).
CLI_ARGS = {
    "scenario": ["run", "--scenario", "{P}", "--formulation", "paper_pinv", "--out", "{O}",
                 "--no-progress"],
    "formulation": ["run", "--scenario", "short_bump", "--formulation", "{P}", "--out", "{O}",
                    "--no-progress"],
    "robot": ["summary", "--robot", "{P}"],
    "partitions": ["analyze", "--partitions", "{P}"],
    "bench": ["bench", "{P}", "--out", "{O}", "--no-progress"],
}
KIND = {"scenario": "scenario", "stuck": "scenario", "qp": "formulation", "pinv": "formulation",
        "rows": "formulation", "robot": "robot", "partitions": "partitions", "bench": "bench"}


def _base_text(base: str) -> str:
    src = BASES[base]
    return src.read_text(encoding="utf-8") if isinstance(src, Path) else src


def _write(case: Case, tmp_path: Path) -> Path:
    """The bad file of ``case`` in ``tmp_path/in`` (and the grid it may name)."""
    text = _base_text(case.base)
    assert case.defect in text, "the case must edit the base file"
    d = tmp_path / "in"
    d.mkdir(exist_ok=True)
    (d / "huge.csv").write_text("0, 0, 1, 2, 3\n0, 0, 0, 1e300, 0\n1, 0, 0, 0, 0\n"
                                "2, 0, 0, 0, 0\n3, 0, 0, 0, 0\n", encoding="utf-8")
    path = d / f"{case.base}.toml"
    path.write_text(text.replace(case.defect, case.value, 1), encoding="utf-8")
    return path


def _load(kind: str, path: Path) -> object:
    loaders = {
        "scenario": load_scenario,
        "formulation": load_formulation,
        "robot": load_description,
        "partitions": lambda p: load_partitions(p, KinematicsModel(load_description("silo4"))),
        "bench": load_bench,
    }
    return loaders[kind](path)


_SKIP_DIRS = frozenset({".git", "__pycache__", ".hypothesis"})


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """``relative path -> (size, mtime_ns)`` of every file under ``root``; caches and virtual
    environments (a directory holding ``pyvenv.cfg``: CI's ``.venv`` in the clone, the PlaCo
    venv) are not walked: nothing writes there, and walking them took seconds per snapshot."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        dirnames[:] = [d for d in dirnames
                       if d not in _SKIP_DIRS and not (here / d / "pyvenv.cfg").exists()]
        for name in filenames:
            p = here / name
            if p.is_file():
                st = p.stat()
                out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def test_the_table_is_large_and_every_loader_is_covered():
    assert len(CASES) >= 60
    assert {KIND[c.base] for c in CASES.values()} == set(CLI_ARGS)


@pytest.mark.parametrize("key", sorted(CASES))
def test_loader_names_file_field_value_and_range(key, tmp_path):
    case = CASES[key]
    path = _write(case, tmp_path)
    with pytest.raises(ConfigError) as info:
        _load(KIND[case.base], path)
    exc = info.value
    msg = str(exc)
    assert type(exc) is case.error, msg
    assert (exc.source, exc.field) == (str(path), case.field), msg
    assert msg.startswith(f"{path}: {case.field}: "), msg
    for word in case.words:
        assert word in msg, msg
    assert "\n" not in msg and len(msg) < 1000


@pytest.mark.parametrize("key", sorted(CASES))
def test_cli_prints_one_line_exits_2_and_writes_nothing(key, tmp_path, capsys, monkeypatch):
    case = CASES[key]
    path = _write(case, tmp_path)
    kind = KIND[case.base]
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    out = tmp_path / "out"
    argv = [a.replace("{P}", str(path)).replace("{O}", str(out)) for a in CLI_ARGS[kind]]
    before_repo, before_tmp = _snapshot(REPO), _snapshot(tmp_path)
    rc = cli_main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"hybrid-qp {argv[0]}: error: {path}: {case.field}: "), err
    assert all(word in lines[0] for word in case.words), err
    assert _snapshot(REPO) == before_repo
    assert _snapshot(tmp_path) == before_tmp   # no run directory, no partial output
    assert not out.exists() and not any(work.iterdir())


# ------------------------------------------------------------------ planned_steps
@pytest.mark.parametrize("duration, dt, steps", [
    (20.0, 0.01, 2000), (0.01, 0.01, 1), (400.0, 0.01, 40000), (0.3, 0.1, 3),
    (1.0, 1e-5, 100000), (MAX_STEPS * 0.01, 0.01, MAX_STEPS), (7, 0.5, 14),
])
def test_planned_steps_counts_whole_steps(duration, dt, steps):
    assert planned_steps(duration, dt, "<cli>", "--duration") == steps


@pytest.mark.parametrize("duration, words", [
    (math.nan, "must be finite, got nan"), (math.inf, "must be finite, got inf"),
    (1e308, "more than 10000000 steps"), (0.0, "must be > 0"), (-2.0, "must be > 0"),
    (0.004, "at least one control period"), (2.005, "whole multiple of dt = 0.01 s"),
    ("2", "expected a number"), (True, "expected a number"),
])
def test_planned_steps_rejects_with_source_and_field(duration, words):
    with pytest.raises(ScenarioError) as info:
        planned_steps(duration, 0.01, "<cli>", "--duration")
    assert (info.value.source, info.value.field) == ("<cli>", "--duration")
    assert str(info.value).startswith("<cli>: --duration: ") and words in str(info.value)


def test_the_shipped_durations_are_whole_multiples_of_dt():
    for path in sorted(SCENARIOS_DIR.rglob("*.toml")):
        sc = load_scenario(path)
        assert planned_steps(sc.duration, sc.dt, path, "duration") * sc.dt == \
            pytest.approx(sc.duration)


# ------------------------------------------------------------------ files and names
def test_a_bom_is_accepted(tmp_path):
    for src in (SCENARIOS_DIR / "short_bump.toml", FORMULATIONS_DIR / "paper_pinv.toml"):
        path = tmp_path / src.name
        path.write_bytes(b"\xef\xbb\xbf" + src.read_bytes())
        assert read_toml(path) == read_toml(src)
    assert load_scenario(tmp_path / "short_bump.toml").name == "short_bump"


def test_a_bom_in_a_grid_csv_is_accepted(tmp_path):
    text = (tmp_path / "g.csv")
    text.write_bytes(b"\xef\xbb\xbf" + b"0, 0, 1, 2, 3\n0, 0, 0, 0, 0\n1, 0, 0.1, 0, 0\n"
                     b"2, 0, 0, 0, 0\n3, 0, 0, 0, 0\n")
    (tmp_path / "s.toml").write_text('duration = 1.0\n[terrain]\nkind = "grid"\n'
                                     'file = "g.csv"\n', encoding="utf-8")
    assert load_scenario(tmp_path / "s.toml").terrain.true.height(1.0, 1.0) == \
        pytest.approx(0.1)


@pytest.mark.parametrize("spec, words", [
    ("", "empty scenario name; available: "), ("   ", "empty scenario name"),
    ("a\0b", "contains a NUL character"), (".", "'.' is a directory, not a scenario file"),
    ("..", "'..' is a directory"), ("no_such", "unknown scenario 'no_such'"),
    ("n" * 300, "(File name too long)"), ("n" * 5000, "5000 characters long (at most 4096)"),
])
def test_resolver_reports_empty_nul_and_directory_names(spec, words):
    with pytest.raises(ScenarioError) as info:
        resolve_named_file(spec, [SCENARIOS_DIR], "scenario", ["short_bump"], ScenarioError)
    assert (info.value.source, info.value.field) == ("<cli>", "scenario")
    assert words in str(info.value)


@pytest.mark.parametrize("flag", ["--scenario", "--formulation"])
def test_cli_empty_name_is_an_empty_name(flag, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    before = _snapshot(REPO)
    rc = cli_main(["run", flag, "", "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    kind = flag.removeprefix("--")
    assert rc == 2 and err.splitlines() == [
        err.splitlines()[0]] and f"<cli>: {kind}: empty {kind} name; available: " in err
    assert "is a directory" not in err
    assert _snapshot(REPO) == before and not any(tmp_path.iterdir())


def test_names_that_look_like_paths_are_not_looked_up_in_the_shipped_dirs():
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario("faults/../short_bump")


def test_relative_partitions_resolve_against_the_formulation_file(tmp_path):
    sub = tmp_path / "mine"
    sub.mkdir()
    (sub / "parts.toml").write_text(partitions_path("silo4").read_text(encoding="utf-8"),
                                    encoding="utf-8")
    text = (FORMULATIONS_DIR / "paper_pinv.toml").read_text(encoding="utf-8")
    (sub / "f.toml").write_text(text.replace('partitions = "default"',
                                             'partitions = "parts.toml"'), encoding="utf-8")
    cfg = load_formulation(sub / "f.toml")
    assert cfg.partitions == str(sub / "parts.toml")
    sim = Simulation(load_scenario("short_bump"), cfg)
    assert sim.partitions.source == str(sub / "parts.toml")


# ------------------------------------------------------------------ checks at Simulation
def _partitions_formulation(tmp_path: Path, edit: tuple[str, str]) -> Path:
    parts = partitions_path("silo4").read_text(encoding="utf-8")
    assert edit[0] in parts
    (tmp_path / "parts.toml").write_text(parts.replace(*edit), encoding="utf-8")
    text = (FORMULATIONS_DIR / "paper_pinv.toml").read_text(encoding="utf-8")
    path = tmp_path / "f.toml"
    path.write_text(text.replace('partitions = "default"', 'partitions = "parts.toml"'),
                    encoding="utf-8")
    return path


def test_a_missing_walking_phase_is_found_before_the_run(tmp_path, capsys, monkeypatch):
    f = _partitions_formulation(tmp_path, ('"leg2", "leg3", "none"]', '"leg2", "none"]'))
    with pytest.raises(PartitionError) as info:
        Simulation(load_scenario("short_bump"), load_formulation(f))
    exc = info.value
    assert (exc.source, exc.field) == (str(tmp_path / "parts.toml"), "modes.walking")
    assert "no partition for mode 'walking' phase 'leg3'" in str(exc)
    assert "short_bump.toml reaches" in str(exc)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    rc = cli_main(["run", "--scenario", "short_bump", "--formulation", str(f), "--out",
                   str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1 and "modes.walking" in err
    assert not out.exists()


def test_a_run_that_never_walks_needs_no_walking_partition(tmp_path):
    parts = partitions_path("silo4").read_text(encoding="utf-8")
    rolling_only = parts[:parts.index("[modes.walking]")]
    f = _partitions_formulation(tmp_path, (parts, rolling_only))
    text = (SCENARIOS_DIR / "short_bump.toml").read_text(encoding="utf-8")
    (tmp_path / "s.toml").write_text(text + "enabled = false\n", encoding="utf-8")
    assert Simulation(load_scenario(tmp_path / "s.toml"), load_formulation(f)).partitions.modes \
        == ["rolling"]
    with pytest.raises(PartitionError, match="phase 'leg1'"):
        Simulation(load_scenario("short_bump"), load_formulation(f))


def test_simulation_names_the_scenario_for_robot_and_stuck_joint():
    import dataclasses

    sc = load_scenario("fault_stuck_joint")
    fc = load_formulation("paper_pinv")
    bad = dataclasses.replace(sc, faults=dataclasses.replace(sc.faults, stuck_joint="leg3/toe"))
    with pytest.raises(ScenarioError) as info:
        Simulation(bad, fc)
    assert (info.value.source, info.value.field) == (sc.source, "faults.stuck_joint.joint")
    with pytest.raises(ScenarioError) as info:
        Simulation(dataclasses.replace(sc, robot="no_such_robot"), fc)
    assert (info.value.source, info.value.field) == (sc.source, "robot")
    assert ("unknown robot 'no_such_robot'; shipped robots: " + ", ".join(shipped_robots())
            in str(info.value))
