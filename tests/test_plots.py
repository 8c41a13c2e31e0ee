"""Figures of hybrid_qp.report.plots on synthetic run directories."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from run_fixtures import make_synthetic_run

import hybrid_qp
from hybrid_qp.cli import main
from hybrid_qp.exceptions import ConfigError, OutputError
from hybrid_qp.report.files import is_own_output
from hybrid_qp.report.plots import FIGURES, RunModels, decimate, make_figures, run_labels
from hybrid_qp.rundir import load_run

ALL = list(FIGURES)
NEED_CYCLE = ["fig4_leg2_cycle.png", "fig5_cycle_traces.png"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("plots")
    a = make_synthetic_run(d, 16.0, 0.01, (6.0, 14.0), pitch_amplitude=0.03)
    b = make_synthetic_run(d, 16.0, 0.01, (3.0, 11.0), name="qp", formulation="qp_osqp",
                           track_width=0.8)
    return a, b


def _check_png(p: Path) -> None:
    assert p.exists()
    size = p.stat().st_size
    assert 5_000 < size < 150_000, (p.name, size)
    img = np.asarray(Image.open(p).convert("L"), dtype=float)
    assert min(img.shape) > 300 and max(img.shape) > 500
    assert img.std() > 8.0, p.name  # not a blank canvas
    assert (img < 128).mean() > 0.002, p.name  # some dark ink: lines, labels


@pytest.fixture(scope="module")
def single(runs: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
           ) -> tuple[list[Path], list[str]]:
    skipped: list[str] = []
    paths = make_figures([runs[0]], tmp_path_factory.mktemp("single"), skipped)
    return paths, skipped


@pytest.fixture(scope="module")
def comparison(runs: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    return make_figures(list(runs), tmp_path_factory.mktemp("cmp"))


def test_single_run_writes_every_figure(single: tuple[list[Path], list[str]]) -> None:
    paths, skipped = single
    assert [p.name for p in paths] == ALL
    assert skipped == []
    for p in paths:
        _check_png(p)


def test_comparison_writes_every_figure(comparison: list[Path],
                                       single: tuple[list[Path], list[str]]) -> None:
    paths = comparison
    assert [p.name for p in paths] == ALL
    for p in paths:
        _check_png(p)
    # comparison and single-run figures differ (second run drawn in another colour)
    a = np.asarray(Image.open(paths[0]).convert("RGB"), dtype=int)
    b = np.asarray(Image.open(single[0][0]).convert("RGB"), dtype=int)
    assert a.shape != b.shape or np.abs(a - b).sum() > 0


def test_figures_needing_a_cycle_are_skipped(tmp_path: Path) -> None:
    rd = make_synthetic_run(tmp_path, 5.0, 0.01, None)
    skipped: list[str] = []
    paths = make_figures([rd], tmp_path / "out", skipped)
    assert [p.name for p in paths] == [f for f in ALL if f not in NEED_CYCLE]
    assert len(skipped) == 2
    assert all("no complete walking cycle" in s for s in skipped)
    assert {s.split(":")[0] for s in skipped} == {f"skipped {f}" for f in NEED_CYCLE}


def test_run_labels_disambiguate(runs: tuple[Path, Path], tmp_path: Path) -> None:
    a, b = load_run(runs[0]), load_run(runs[1])
    assert run_labels([a, b]) == ["synthetic", "qp_osqp"]
    assert run_labels([a, a]) == ["synthetic (run)", "synthetic (run)"]


def test_decimate_keeps_extremes_and_order() -> None:
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 100.0, 50_001)
    y = rng.normal(size=t.size)
    y[12_345] = 9.0
    y[40_000] = -9.0
    y[100:200] = np.nan
    td, yd = decimate(t, y, 1000)
    assert len(td) <= 1000
    assert np.all(np.diff(td) > 0)
    assert np.nanmax(yd) == 9.0 and np.nanmin(yd) == -9.0
    assert np.isin(td, t).all()
    short_t, short_y = decimate(t[:10], y[:10], 1000)
    assert np.array_equal(short_t, t[:10])
    assert np.array_equal(short_y, y[:10], equal_nan=True)


def test_cli_plots(runs: tuple[Path, Path], tmp_path: Path,
                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "cli"
    assert main(["plots", str(runs[0]), "--out", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    assert [Path(p).name for p in printed] == ALL
    assert main(["plots", str(tmp_path / "missing"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "run directory not found" in err and "missing" in err


def test_make_figures_needs_a_run(tmp_path: Path) -> None:
    with pytest.raises(ConfigError):
        make_figures([], tmp_path)


def _has_colour(p: Path, rgb: tuple[int, int, int], tol: int = 14, min_px: int = 200) -> bool:
    img = np.asarray(Image.open(p).convert("RGB"), dtype=int)
    close = np.all(np.abs(img - np.asarray(rgb)) <= tol, axis=2)
    return int(close.sum()) >= min_px


TAB = {"blue": (31, 119, 180), "green": (44, 160, 44), "red": (214, 39, 40),
       "purple": (148, 103, 189)}


def test_fig3_colours(comparison: list[Path], single: tuple[list[Path], list[str]]) -> None:
    """Desired inner circle blue, outer green, actual paths red (one run) or per run."""
    fig3 = single[0][0]
    assert fig3.name == "fig3_paths.png"
    for c in ("blue", "green", "red"):
        assert _has_colour(fig3, TAB[c]), c
    assert not _has_colour(fig3, TAB["purple"])
    cmp3 = comparison[0]
    assert _has_colour(cmp3, TAB["red"]) and _has_colour(cmp3, TAB["purple"])


def test_figure_legs_come_from_the_robot_file(tmp_path: Path) -> None:
    """Figs. 4 and 6 draw the robot file's ``figures`` legs (SILO4: leg2 and leg4)."""
    rd = make_synthetic_run(tmp_path, 16.0, 0.01, (6.0, 14.0))

    def titles(run_dir: Path) -> tuple[str, str]:
        runs = [load_run(run_dir)]
        models = RunModels(runs)
        return tuple(FIGURES[name](runs, ["tab:red"], ["r"], models).axes[0].get_title()
                     for name in ("fig4_leg2_cycle.png", "fig6_leg4_joints.png"))

    fig4, fig6 = titles(rd)
    assert fig4.startswith("leg2 active joints") and fig6.startswith("leg4 active joints")
    silo4 = (Path(hybrid_qp.__file__).parent / "robot" / "robots" / "silo4.toml").read_text()
    robot = tmp_path / "robot.toml"
    robot.write_text(silo4.replace('cycle_leg = "leg2"', 'cycle_leg = "leg3"')
                     .replace('joints_leg = "leg4"', 'joints_leg = "leg1"'))
    info = json.loads((rd / "run.json").read_text())
    (rd / "run.json").write_text(json.dumps({**info, "robot": str(robot)}))
    fig4, fig6 = titles(rd)
    assert fig4.startswith("leg3 active joints") and fig6.startswith("leg1 active joints")


def test_figures_never_replace_a_file_hybrid_qp_did_not_write(runs: tuple[Path, Path],
                                                              tmp_path: Path) -> None:
    out = tmp_path / "figs"
    out.mkdir()
    foreign = out / "fig7_roll_pitch.png"
    Image.new("RGB", (4, 4)).save(foreign, "PNG")  # a user's PNG of a figure's name
    before = foreign.read_bytes()
    for force in (False, True):
        with pytest.raises(OutputError, match="not written by hybrid_qp"):
            make_figures([runs[0]], out, force=force)
    assert foreign.read_bytes() == before
    assert sorted(p.name for p in out.iterdir()) == ["fig7_roll_pitch.png"]  # nothing written


def test_own_figures_are_marked_and_replaced_only_with_force(runs: tuple[Path, Path],
                                                             tmp_path: Path) -> None:
    out = tmp_path / "figs"
    paths = make_figures([runs[0]], out)
    assert paths and all(is_own_output(p) for p in paths)
    with pytest.raises(OutputError, match="pass --force"):
        make_figures([runs[0]], out)
    again = make_figures([runs[0]], out, force=True)
    assert [p.name for p in again] == [p.name for p in paths]
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary left
    assert main(["plots", str(runs[0]), "--out", str(out)]) == 2  # the CLI: one line, exit 2
    assert main(["plots", str(runs[0]), "--out", str(out), "--force"]) == 0
