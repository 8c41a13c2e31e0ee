"""Run-directory reading (hybrid_qp.rundir) and per-run metrics (hybrid_qp.metrics).

The synthetic run of ``run_fixtures`` has known values: the body runs exactly on the
reference circle with the legs at q0, so the radial error of each leg-end in contact is a
closed form of its q0 position in B; the walking window (6, 14) s holds two complete cycles
of four 0.875 s swings; the other columns are set by simple rules.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from run_fixtures import (
    FAIL_AT,
    FAIL_EVERY,
    FALLBACK,
    HOVER,
    JUMP_AT,
    JUMP_M,
    JUMP_PEAK,
    JUMP_RAD,
    LIMIT_ROWS,
    LIMIT_WORST,
    MARGIN,
    PENETRATION,
    PERIOD,
    RADIUS,
    SLACK,
    SLACK_ROWS,
    edit_info,
    make_synthetic_run,
    set_cells,
    silo4,
    step_time,
)

from hybrid_qp.atomic import jsonable, write_json_atomic
from hybrid_qp.control.base import status_ok
from hybrid_qp.exceptions import ConfigError, HybridQPError
from hybrid_qp.metrics import (
    compute_metrics,
    walking_cycles,
    write_metrics,
)
from hybrid_qp.report.poses import base_pose, limb_points, load_run_model
from hybrid_qp.rundir import RunData, load_run
from hybrid_qp.sim.runner import run as run_simulation
from hybrid_qp.sim.scenario import load_scenario
from hybrid_qp.tolerances import LOGGED_LIMIT_TOL, RATE_TOL

DURATION, DT = 20.0, 0.01
N_ROWS = 2000  # steps k = 1..2000, t = k dt; data row i is step k = i + 1


@pytest.fixture(scope="module")
def synth(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_synthetic_run(tmp_path_factory.mktemp("synth"), DURATION, DT, (6.0, 14.0))


@pytest.fixture(scope="module")
def run(synth: Path) -> RunData:
    return load_run(synth)


@pytest.fixture(scope="module")
def metrics(run: RunData) -> dict:
    return compute_metrics(run)


# --------------------------------------------------------------------------- loading
def test_load_run_shapes_and_values(run: RunData) -> None:
    model = silo4()
    assert run.n_steps == N_ROWS
    assert not run.truncated
    np.testing.assert_allclose(run.t, np.arange(1, N_ROWS + 1) * DT, atol=1e-12)
    assert run.joint_names == model.joint_names
    assert run.q.shape == (N_ROWS, model.n_joints)
    assert run.legs == ["leg1", "leg2", "leg3", "leg4"]
    assert run.end.shape == (N_ROWS, 4, 3) and run.des.shape == (N_ROWS, 4, 2)
    assert run.contact.dtype == bool
    assert int(run.walking.sum()) == 800  # t in (6, 14]: steps 601..1400
    assert set(run.phase[run.walking].tolist()) == {0, 1, 2, 3, 4}
    assert set(run.phase[~run.walking].tolist()) == {-1}
    assert run.dt == DT
    # the rolling rows: every leg in contact
    assert run.contact[~run.walking].all()
    i = FAIL_AT - 1  # the data row of step FAIL_AT
    assert run.status[i] == "max_iter_reached" and run.fallback[i]
    assert run.fallback_name[i] == FALLBACK and run.fallback_name[0] == ""
    assert not run.fallback[0]


def test_quoted_status_with_comma_and_newline(tmp_path: Path) -> None:
    """csv.writer quotes a status such as an exception message; line numbers stay right."""
    rd = make_synthetic_run(tmp_path, 0.2, DT, None)
    set_cells(rd, "status", {3: "exception: ValueError: bad, very\nbad"})
    set_cells(rd, "base_y", {5: "oops"})
    with pytest.raises(ConfigError) as ei:
        load_run(rd)
    assert ei.value.field == "line 8, base_y"  # row 5 is on line 8: row 3 spans two lines
    set_cells(rd, "base_y", {5: "0.0"})
    r = load_run(rd)
    assert r.n_steps == 20 and r.status[3] == "exception: ValueError: bad, very\nbad"
    assert compute_metrics(r)["solver_failures"] == 1


def test_base_pose_and_limb_points_reproduce_logged_leg_ends(run: RunData) -> None:
    """FK from the logged base pose (rpy convention) and q gives the logged leg-ends."""
    model = load_run_model(run)
    for k in (0, 700, 1234, N_ROWS - 1):  # data rows
        T = base_pose(run, k)
        pts = limb_points(model, run.q[k], T)
        for i, leg in enumerate(run.legs):
            np.testing.assert_allclose(pts[leg][-1], run.end[k, i], atol=1e-9)
            mount = model.description.limb(leg).mount_xyz
            np.testing.assert_allclose(pts[leg][0], T.act(np.asarray(mount)), atol=1e-12)
        # mount, 6 chain joint frames (wheel spin excluded), end
        assert all(p.shape == (8, 3) for p in pts.values())


def test_truncated_last_line_is_dropped(tmp_path: Path) -> None:
    rd = make_synthetic_run(tmp_path, 2.0, DT, None)
    csv_path = rd / "timeseries.csv"
    text = csv_path.read_text()
    csv_path.write_text(text[:-40])  # cut inside the last row: no final newline
    r = load_run(rd)
    assert r.truncated and r.n_steps == 199
    # cut in the middle of the file, right inside a number
    lines = text.split("\n")
    cut = "\n".join(lines[:51]) + "\n" + lines[51][:17]
    csv_path.write_text(cut)
    r = load_run(rd)
    assert r.truncated and r.n_steps == 50
    np.testing.assert_allclose(r.t[-1], 0.50, atol=1e-12)
    m = compute_metrics(r)
    assert m["n_steps"] == 50 and m["truncated_csv"] is True
    assert m["duration_s"] == pytest.approx(0.50)  # 50 steps of 0.01 s
    assert m["fraction_completed"] == pytest.approx(0.50 / 2.0)  # of the planned 2 s


def test_header_only_and_crlf(tmp_path: Path) -> None:
    rd = make_synthetic_run(tmp_path, 1.0, DT, None)
    csv_path = rd / "timeseries.csv"
    lines = csv_path.read_text().split("\n")
    csv_path.write_text("\r\n".join(lines))  # csv.writer's default line ending
    assert load_run(rd).n_steps == 100
    csv_path.write_text(lines[0] + "\n")
    r = load_run(rd)
    assert r.n_steps == 0
    m = compute_metrics(r)
    assert m["n_steps"] == 0 and m["mean_cycle_s"] is None and m["max_roll_deg"] is None
    assert m["solver_failure_rate"] is None and m["circle_fraction"] is None


@pytest.mark.parametrize("case", ["no_dir", "no_run_json", "bad_json", "not_object", "no_csv",
                                  "empty_csv", "bad_number", "missing_column", "bad_mode",
                                  "short_row", "bad_contact"])
def test_corrupt_run_directories_raise_config_error(tmp_path: Path, case: str) -> None:
    rd = make_synthetic_run(tmp_path, 0.5, DT, None)
    csv_path = rd / "timeseries.csv"
    lines = csv_path.read_text().split("\n")
    header = lines[0].split(",")
    expect_file = csv_path
    expect_field = None
    if case == "no_dir":
        rd, expect_file = tmp_path / "nope", tmp_path / "nope"
    elif case == "no_run_json":
        (rd / "run.json").unlink()
        expect_file = rd / "run.json"
    elif case == "bad_json":
        (rd / "run.json").write_text("{")
        expect_file = rd / "run.json"
    elif case == "not_object":
        (rd / "run.json").write_text("[1, 2]")
        expect_file = rd / "run.json"
    elif case == "no_csv":
        csv_path.unlink()
    elif case == "empty_csv":
        csv_path.write_text("")
    elif case == "bad_number":
        set_cells(rd, "base_x", {10: "1.2.3"})
        expect_field = "line 12, base_x"
    elif case == "missing_column":
        i = header.index("pitch")
        csv_path.write_text("\n".join(",".join(f for j, f in enumerate(ln.split(","))
                                               if j != i) for ln in lines))
        expect_field = "pitch"
    elif case == "bad_mode":
        set_cells(rd, "mode", {3: "flying"})
        expect_field = "line 5, mode"
    elif case == "short_row":
        lines[7] = ",".join(lines[7].split(",")[:-3])
        csv_path.write_text("\n".join(lines))
        expect_field = "line 8"
    elif case == "bad_contact":
        set_cells(rd, "contact:leg3", {2: "maybe"})
        expect_field = "line 4, contact:leg3"
    with pytest.raises(ConfigError) as ei:
        load_run(rd)
    assert isinstance(ei.value, HybridQPError)
    assert ei.value.source == str(expect_file)
    if expect_field is not None:
        assert ei.value.field == expect_field


# --------------------------------------------------------------------------- metrics
def _leg_offsets() -> dict[str, tuple[float, float, str]]:
    """Fore/aft offset, |lateral| offset of each leg-end at q0 in B, and its side."""
    model = silo4()
    out = {}
    for i, li in enumerate(model.legs):
        p = model.T_B_E(i, model.q0).translation
        out[li.limb.name] = (float(p[0]), abs(float(p[1])), "left" if p[1] > 0 else "right")
    return out


@pytest.mark.parametrize("b", [0.89, 0.80])
def test_path_error_closed_form(tmp_path: Path, b: float) -> None:
    """Body on the circle, heading along the tangent, legs at q0: a leg-end at (x_f, +-y_l)
    in B lies at radius sqrt((R -+ y_l)^2 + x_f^2); its desired circle is R -+ b/2."""
    rd = make_synthetic_run(tmp_path, 10.0, DT, (2.0, 8.0), track_width=b)
    m = compute_metrics(load_run(rd))
    worst = 0.0
    for leg, (xf, yl, side) in _leg_offsets().items():
        s = 1.0 if side == "left" else -1.0
        expected = math.hypot(RADIUS - s * yl, xf) - (RADIUS - s * b / 2.0)
        e = m["path_error_per_leg"][leg]
        assert e["radius_m"] == pytest.approx(RADIUS - s * b / 2.0, abs=1e-12)
        assert e["mean_m"] == pytest.approx(expected, abs=1e-9)
        assert e["max_m"] == pytest.approx(abs(expected), abs=1e-9)
        assert e["rms_m"] == pytest.approx(abs(expected), abs=1e-9)
        worst = max(worst, abs(expected))
    assert m["path_error_max_m"] == pytest.approx(worst, abs=1e-9)
    if b == 0.80:
        # the leg-ends are 0.445 m from B, the circles 0.40 m from the reference: the
        # lateral offset alone is 4.5 cm (outside on the right, inside on the left)
        assert m["path_error_per_leg"]["leg2"]["mean_m"] > 0.045
        assert -0.045 < m["path_error_per_leg"]["leg1"]["mean_m"] < 0.0


def test_path_error_counts_only_contact_samples(run: RunData, metrics: dict) -> None:
    for i, leg in enumerate(run.legs):
        assert metrics["path_error_per_leg"][leg]["n_samples"] == int(run.contact[:, i].sum())
    # leg1 swings three times in the window (swings 0, 4, 8), the others twice: each
    # swing is 87 or 88 steps of 0.01 s
    n_out = {leg: N_ROWS - metrics["path_error_per_leg"][leg]["n_samples"] for leg in run.legs}
    assert 3 * 87 <= n_out["leg1"] <= 3 * 88
    assert all(2 * 87 <= n_out[leg] <= 2 * 88 for leg in ("leg2", "leg3", "leg4"))


def test_gait_metrics(run: RunData, metrics: dict) -> None:
    assert metrics["walking_cycles"] == 2
    assert metrics["mean_cycle_s"] == pytest.approx(3.5, abs=1e-9)
    assert metrics["min_cycle_s"] == pytest.approx(3.5, abs=1e-9)
    cycles = walking_cycles(run)
    assert [c.start for c in cycles] == pytest.approx([6.0, 9.5])
    # the gait order leg1, leg4, leg2, leg3 as indices into run.legs
    assert all(c.order == (0, 3, 1, 2) for c in cycles)
    assert metrics["time_walking_s"] == pytest.approx(8.0, abs=1e-9)
    assert metrics["time_rolling_s"] == pytest.approx(12.0, abs=1e-9)
    assert metrics["mode_switches"] == 2 and metrics["walking_periods"] == 1


def _handmade(phase: list[int], mode: list[str], dt: float = 0.5) -> RunData:
    T = len(phase)
    nan = np.full(T, np.nan)
    return RunData(run_dir=Path("."), info={"dt": dt}, t=np.arange(T) * dt,
                   mode=np.array(mode), phase=np.array(phase), base=np.zeros((T, 3)),
                   rpy=np.zeros((T, 3)), joint_names=[], q=np.zeros((T, 0)),
                   legs=["a", "b", "c"], contact=np.ones((T, 3), bool), end=np.zeros((T, 3, 3)),
                   des=np.zeros((T, 3, 2)), margin=nan, Lambda_to=nan, force_angle=nan,
                   status=np.array(["solved"] * T), solver=np.array([""] * T),
                   fallback=np.zeros(T, bool), fallback_name=np.array([""] * T),
                   step_time=nan, solve_time=nan,
                   eq_residual=nan, contact_residual=nan,
                   limit_violations=np.zeros(T, int), limit_worst=nan)


def test_walking_cycles_with_shift_phases_and_cut_cycles() -> None:
    """Three legs; phase 3 = all feet down (body shift)."""
    R, W = "rolling", "walking"
    phase = [-1, -1, 3, 3, 0, 0, 3, 2, 3, 1, 1, 3, 3, 0, 2, 1, 3, 0, 0, -1, 3, 1, 0, 2]
    mode = [R, R] + [W] * 17 + [R] + [W] * 4
    r = _handmade(phase, mode)
    cycles = walking_cycles(r)
    # row k is the step over (t[k] - 0.5, t[k]]. Cycle 1: rows 2..10 (shift, a, shift, c,
    # shift, b), from t = 0.5 to 5.0; b's touch-down is seen at row 11. Cycle 2: rows
    # 11..15 (shift, a, c, b); rows 16..18 hold an incomplete cycle; the last walking
    # period (rows 20..23) ends the series before c's touch-down is seen
    assert [(c.i0, c.i1) for c in cycles] == [(2, 11), (11, 16)]
    assert [(c.start, c.end) for c in cycles] == [(0.5, 5.0), (5.0, 7.5)]
    assert [c.duration for c in cycles] == [4.5, 2.5]
    assert cycles[0].order == (0, 2, 1) and cycles[1].order == (0, 2, 1)
    m = compute_metrics(r)
    assert m["walking_cycles"] == 2 and m["mean_cycle_s"] == pytest.approx(3.5)
    assert m["mode_switches"] == 3 and m["walking_periods"] == 2
    assert m["time_walking_s"] == pytest.approx(0.5 * (17 + 4))
    assert m["duration_s"] == pytest.approx(0.5 * 24)


def test_circle_fraction_and_timing(metrics: dict) -> None:
    # from the first logged state (t = dt) to the last (t = 20 s)
    assert metrics["circle_fraction"] == pytest.approx((DURATION - DT) / PERIOD, abs=1e-9)
    assert metrics["duration_s"] == pytest.approx(DURATION)
    assert metrics["fraction_completed"] == pytest.approx(1.0)
    assert metrics["real_time_factor"] == pytest.approx(5.0)
    assert metrics["real_time_factor_basis"] == "wall_time"
    # step_time = 1e-4 (1 + k mod 100), k = 1..2000: each value j 1e-4 (j = 1..100) occurs
    # 20 times; the 1000th and 1001st smallest are j = 50 and 51
    assert metrics["step_time_median_s"] == pytest.approx(50.5e-4, abs=1e-15)
    k = np.arange(1, N_ROWS + 1)
    assert metrics["step_time_p99_s"] == pytest.approx(np.percentile(step_time(k), 99))
    assert metrics["step_time_max_s"] == pytest.approx(1e-2)
    assert metrics["solve_time_median_s"] == pytest.approx(25.25e-4, abs=1e-15)


def test_attitude_metrics(tmp_path: Path, metrics: dict) -> None:
    assert metrics["max_roll_rad"] == 0.0 and metrics["max_roll_deg"] == 0.0
    assert metrics["max_pitch_deg"] == 0.0
    rd = make_synthetic_run(tmp_path, 3.0, DT, None, pitch_amplitude=0.05)
    m = compute_metrics(load_run(rd))
    # pitch = 0.05 sin(2 pi t / 5): its peak t = 1.25 s is a sample
    assert m["max_pitch_rad"] == pytest.approx(0.05, abs=1e-12)
    assert m["max_pitch_deg"] == pytest.approx(0.05 * 180.0 / math.pi, abs=1e-10)
    assert m["max_roll_rad"] == 0.0


def test_stability_solver_and_limit_metrics(metrics: dict) -> None:
    assert metrics["min_margin"] == MARGIN["swing"]
    assert metrics["t_min_margin_s"] == pytest.approx(6.01)  # the first walking step
    assert metrics["min_force_angle"] == 0.3
    assert metrics["tip_over_steps"] == 0 and metrics["first_tip_over_t_s"] is None
    n_fail = len([k for k in range(1, N_ROWS + 1) if k % FAIL_EVERY == FAIL_AT])
    assert n_fail == 5
    assert metrics["solver_failures"] == n_fail
    assert metrics["fallback_steps"] == n_fail
    assert metrics["fallback_counts"] == {FALLBACK: n_fail}
    assert metrics["solver_failure_rate"] == pytest.approx(n_fail / N_ROWS)
    assert metrics["status_counts"]["solved_inaccurate"] == 5  # counted as OK
    assert metrics["limit_violation_steps"] == LIMIT_ROWS[1] - LIMIT_ROWS[0]
    assert metrics["limit_worst_rad"] == LIMIT_WORST
    assert metrics["q_limit_violation_steps"] == 0 and metrics["q_limit_worst_rad"] == 0.0
    assert metrics["max_contact_residual_m"] == pytest.approx(3e-4)
    assert metrics["max_eq_residual"] == pytest.approx(1e-10)


def test_status_ok() -> None:
    for s in ("solved", "Solved_Inaccurate", "ok", " OK "):
        assert status_ok(s)
    for s in ("", "primal_infeasible", "max_iter_reached", "error", "unsolved"):
        assert not status_ok(s)


def test_tip_over_and_independent_limit_check(tmp_path: Path) -> None:
    rd = make_synthetic_run(tmp_path, 4.0, DT, None, tip_window=(1.5, 2.0), status="tip_over")
    knee_lower = silo4().description.limb("leg1").joints[2].lower
    set_cells(rd, "q:leg1/knee", {20: "-3.0", 21: "-3.0", 22: "-2.9"})
    m = compute_metrics(load_run(rd))
    assert m["tip_over_steps"] == 50 and m["tip_over_events"] == 1
    assert m["first_tip_over_t_s"] == pytest.approx(1.5)
    assert m["min_margin"] == MARGIN["tip"] and m["tipped_over"] is True
    assert m["q_limit_violation_steps"] == 3
    assert m["q_limit_worst_rad"] == pytest.approx(knee_lower + 3.0, abs=1e-12)
    # round-off on a limit (below LOGGED_LIMIT_TOL) is reported as the worst excess, not counted
    set_cells(rd, "q:leg1/knee", {20: repr(knee_lower - 5e-7), 21: "-2.0", 22: "-2.0"})
    m = compute_metrics(load_run(rd))
    assert m["q_limit_violation_steps"] == 0
    assert m["q_limit_worst_rad"] == pytest.approx(5e-7, abs=1e-12) and 5e-7 < LOGGED_LIMIT_TOL


def test_rate_saturation_metrics(tmp_path: Path, metrics: dict) -> None:
    assert metrics["rate_violation_steps"] == 0 and metrics["rate_violations_total"] == 0
    assert metrics["rate_worst_ratio"] == 0.0
    per_joint = metrics["rate_violation_steps_per_joint"]
    assert set(per_joint) == set(silo4().joint_names) and not any(per_joint.values())
    rd = make_synthetic_run(tmp_path / "sat", 4.0, DT, None)
    set_cells(rd, "rate_violations", {3: "2", 4: "1", 9: "1"})
    set_cells(rd, "rate_worst", {3: "2.500000", 4: "1.200000", 5: "0.999999", 9: "3.25"})
    set_cells(rd, "rate_saturated", {3: "leg1/hip leg2/knee", 4: "leg1/hip", 9: "leg1/wheel"})
    m = compute_metrics(load_run(rd))
    assert m["rate_violation_steps"] == 3 and m["rate_violations_total"] == 4
    assert m["rate_worst_ratio"] == 3.25
    counts = {k: v for k, v in m["rate_violation_steps_per_joint"].items() if v}
    assert counts == {"leg1/hip": 2, "leg2/knee": 1, "leg1/wheel": 1}
    # a run logged before the actuators saturated: the metrics are unknown, not 0
    p = rd / "timeseries.csv"
    with p.open(encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh))
    keep = [i for i, h in enumerate(rows[0]) if not h.startswith("rate_")]
    with p.open("w", encoding="utf-8", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows([[r[i] for i in keep] for r in rows])
    m = compute_metrics(load_run(rd))
    assert all(m[k] is None for k in ("rate_violation_steps", "rate_violations_total",
                                      "rate_worst_ratio", "rate_violation_steps_per_joint"))


def test_qp_holds_the_rate_limits_that_pinv_exceeds(tmp_path: Path) -> None:
    """short_bump, first 8 s, with swings planned for a foot speed (1.5 m/s) the 90 deg/s
    joints cannot give: the pinv law exceeds the limits in the first swing, the QP holds
    them (with its default foot speed neither exceeds them: tests/test_runner.py)."""
    sc = load_scenario("short_bump")
    fast = dataclasses.replace(sc, gait=dataclasses.replace(sc.gait, foot_speed=1.5))
    m = {}
    for f in ("paper_pinv", "qp_qpsolvers_daqp"):
        out = run_simulation(fast, f, tmp_path / f, duration=8.0, progress=False).out_dir
        m[f] = compute_metrics(load_run(out))
    assert m["qp_qpsolvers_daqp"]["rate_violation_steps"] == 0
    assert m["qp_qpsolvers_daqp"]["rate_worst_ratio"] == pytest.approx(1.0, abs=RATE_TOL)
    assert m["paper_pinv"]["rate_violation_steps"] > 0
    assert m["paper_pinv"]["rate_worst_ratio"] > 1.0 + RATE_TOL


def test_interrupted_run_uses_step_time_for_real_time_factor(tmp_path: Path) -> None:
    rd = make_synthetic_run(tmp_path, 2.0, DT, None, status="interrupted")
    edit_info(rd, wall_time=None, finished=None)
    m = compute_metrics(load_run(rd))
    total = float(step_time(np.arange(1, 201)).sum())
    assert m["real_time_factor_basis"] == "step_time"
    assert m["real_time_factor"] == pytest.approx(2.0 / total)
    assert m["status"] == "interrupted"


def test_leg_side_falls_back_to_geometry(tmp_path: Path) -> None:
    rd = make_synthetic_run(tmp_path, 1.0, DT, None)
    edit_info(rd, leg_sides=None)
    r = load_run(rd)
    assert [r.leg_side(leg) for leg in r.legs] == ["left", "right", "left", "right"]


def test_write_metrics_atomic_strict_json(synth: Path, metrics: dict) -> None:
    m = write_metrics(synth)
    text = (synth / "metrics.json").read_text()

    def reject(c: str) -> None:
        raise ValueError(c)

    data = json.loads(text, parse_constant=reject)  # no NaN / Infinity tokens
    assert data == jsonable(m) == jsonable(metrics)
    assert data["first_tip_over_t_s"] is None
    assert not [p for p in synth.iterdir() if p.name.endswith(".tmp")]


def test_write_json_atomic_converts_numpy_and_nan(tmp_path: Path) -> None:
    p = write_json_atomic(tmp_path / "x.json", {"a": np.float64(np.nan), "b": np.arange(3),
                                                "c": (np.int64(2), np.bool_(True)),
                                                "d": math.inf, "e": tmp_path})
    assert json.loads(p.read_text()) == {"a": None, "b": [0, 1, 2], "c": [2, True],
                                         "d": None, "e": str(tmp_path)}
    write_json_atomic(p, {"a": 1})  # replaces
    assert json.loads(p.read_text()) == {"a": 1}
    assert [q.name for q in tmp_path.iterdir()] == ["x.json"]


# --------------------------------------------------------------------------- validity
def test_validity_metrics_of_the_synthetic_run(run: RunData, metrics: dict) -> None:
    assert metrics["max_penetration_m"] == pytest.approx(PENETRATION, abs=1e-12)
    assert metrics["max_hover_m"] == pytest.approx(HOVER, abs=1e-12)
    assert metrics["max_body_jump_m"] == pytest.approx(JUMP_M * JUMP_PEAK, rel=1e-12)
    assert metrics["max_body_jump_rad"] == pytest.approx(JUMP_RAD * JUMP_PEAK, rel=1e-12)
    assert metrics["max_body_jump_deg"] == pytest.approx(math.degrees(JUMP_RAD * JUMP_PEAK))
    assert metrics["t_max_body_jump_s"] == pytest.approx(JUMP_AT * DT)
    n_fail = len(range(FAIL_AT, N_ROWS + 1, FAIL_EVERY))
    assert metrics["fallback_fraction"] == pytest.approx(n_fail / N_ROWS)
    assert metrics["slack_steps"] == SLACK_ROWS[1] - SLACK_ROWS[0]
    assert metrics["slack_max"] == SLACK
    # the body runs exactly along the circle for the planned duration
    assert metrics["path_fraction"] == pytest.approx(1.0, abs=1e-9)
    assert metrics["highest_terrain_m"] == {"left": 0.0, "right": 0.0}
    assert metrics["rate_violation_steps"] == 0 and metrics["rate_worst_ratio"] == 0.0


def test_hover_counts_carrying_legs_and_terrain_their_side(tmp_path: Path) -> None:
    rd = make_synthetic_run(tmp_path, 8.0, DT, (6.0, 8.0))
    run0 = load_run(rd)
    i1 = run0.legs.index("leg1")
    swing = int(np.flatnonzero(~run0.contact[:, i1])[0])  # leg1 (left) in swing
    stance = int(np.flatnonzero(run0.contact[:, i1])[0])
    set_cells(rd, "clearance:leg1", {swing: "0.5"})  # a lifted leg does not hover
    set_cells(rd, "terrain_z:leg1", {swing: "0.4", stance: "0.15"})  # only carrying counts
    set_cells(rd, "terrain_z:leg2", {stance: "0.12"})
    m = compute_metrics(load_run(rd))
    assert m["max_hover_m"] == pytest.approx(HOVER, abs=1e-12)  # not the swing leg's 0.5
    assert m["highest_terrain_m"] == {"left": 0.15, "right": 0.12}
    edit_info(rd, duration=16.0)  # half the planned distance covered
    assert compute_metrics(load_run(rd))["path_fraction"] == pytest.approx(0.5, abs=1e-9)


def test_validity_columns_not_logged_give_none(tmp_path: Path) -> None:
    rd = make_synthetic_run(tmp_path, 0.5, DT, None)
    p = rd / "timeseries.csv"
    rows = [r.split(",") for r in p.read_text(encoding="utf-8").splitlines()]
    keep = [k for k, h in enumerate(rows[0])
            if not h.startswith(("clearance:", "terrain_z:", "jump_", "slack_", "rate_"))]
    p.write_text("\n".join(",".join(r[k] for k in keep) for r in rows) + "\n",
                 encoding="utf-8")
    m = compute_metrics(load_run(rd))
    for key in ("max_penetration_m", "max_hover_m", "max_body_jump_m", "max_body_jump_rad",
                "slack_steps", "slack_max", "rate_violation_steps"):
        assert m[key] is None, key
    assert m["highest_terrain_m"] == {"left": None, "right": None}
    assert m["fallback_fraction"] == 0.0
