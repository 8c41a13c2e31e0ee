"""Animation of a run (hybrid_qp.report.animate) and its terrain reader."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image
from run_fixtures import edit_info, make_synthetic_run

from hybrid_qp.cli import main
from hybrid_qp.exceptions import ConfigError, OutputError, TerrainError
from hybrid_qp.report.animate import animate_run, terrain_height_function
from hybrid_qp.report.files import is_own_output
from hybrid_qp.rundir import load_run

BUMPS = [{"x": 0.4, "y": 0.2, "height": 0.15, "radius": 0.5},
         {"x": 1.2, "y": 0.9, "height": -0.05, "radius": 0.3}]


def _triweight(x: Any, y: Any, base: float = 0.02) -> Any:
    """Closed form of the bumps: ``base + sum H (1 - d^2/R^2)^3`` for ``d < R``."""
    out = np.full(np.broadcast(x, y).shape, base)
    for bp in BUMPS:
        u = 1.0 - ((x - bp["x"]) ** 2 + (y - bp["y"]) ** 2) / bp["radius"] ** 2
        out = out + bp["height"] * np.where(u > 0, u, 0.0) ** 3
    return out


@pytest.fixture(scope="module")
def bumpy(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_synthetic_run(tmp_path_factory.mktemp("anim"), 10.0, 0.01, (2.0, 8.0),
                              terrain={"kind": "bumps", "base": 0.02, "bumps": BUMPS})


def test_gif_has_the_requested_frames(bumpy: Path) -> None:
    out = animate_run(bumpy, fps=5, max_frames=4)
    assert out == bumpy / "animation.gif" and out.stat().st_size > 5_000
    with Image.open(out) as im:
        n_frames = getattr(im, "n_frames", 1)
        assert n_frames == 4
        frames = []
        for k in range(n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("L"), dtype=float))
    assert all(f.std() > 8.0 for f in frames)  # not blank
    # the robot walks and the title clock runs: consecutive frames differ
    assert all(np.abs(a - b).mean() > 0.1 for a, b in zip(frames, frames[1:]))


def test_html_output_and_cli(bumpy: Path, tmp_path: Path,
                             capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "a.html"
    assert main(["animate", str(bumpy), "--out", str(out), "--fps", "4",
                 "--max-frames", "2"]) == 0
    assert capsys.readouterr().out.strip() == str(out)
    text = out.read_text()
    assert "<script" in text and text.count("data:image/png;base64") == 2  # embedded frames


@pytest.mark.parametrize("kwargs, field", [({"fps": 0}, "--fps"),
                                            ({"max_frames": 0}, "--max-frames"),
                                            ({"out": "x.mp4"}, "--out")])
def test_bad_arguments(bumpy: Path, tmp_path: Path, kwargs: dict, field: str) -> None:
    if "out" in kwargs:
        kwargs = {"out": tmp_path / kwargs["out"]}
    with pytest.raises(ConfigError) as ei:
        animate_run(bumpy, **kwargs)
    assert ei.value.field == field


def test_terrain_is_rebuilt_from_the_scenario_table(bumpy: Path) -> None:
    run = load_run(bumpy)
    h = terrain_height_function(run)
    rng = np.random.default_rng(7)
    xq, yq = rng.uniform(-0.5, 2.0, 200), rng.uniform(-0.5, 1.5, 200)
    np.testing.assert_allclose(h(xq, yq), _triweight(xq, yq), atol=1e-12)
    assert float(h(np.array(0.4), np.array(0.2))) == pytest.approx(0.17)
    run.info["terrain"] = {"kind": "flat", "base": 0.25}
    assert np.all(terrain_height_function(run)(np.zeros(3), np.ones(3)) == 0.25)
    run.info.pop("terrain")
    assert terrain_height_function(run)(np.array(1.0), np.array(2.0)) == 0.0


def test_grid_terrain_file_next_to_the_scenario(bumpy: Path, tmp_path: Path) -> None:
    """A grid terrain's file is resolved against run.json's scenario_file directory."""
    xs, ys = np.linspace(-1.0, 3.0, 9), np.linspace(-1.0, 2.0, 7)
    XX, YY = np.meshgrid(xs, ys)
    Z = 0.03 * XX - 0.02 * YY + 0.1  # a plane: the cubic spline reproduces it
    np.savez(tmp_path / "g.npz", xs=xs, ys=ys, Z=Z)
    run = load_run(bumpy)
    run.info["terrain"] = {"kind": "grid", "file": "g.npz"}
    run.info["scenario_file"] = str(tmp_path / "scenario.toml")
    h = terrain_height_function(run)
    assert float(h(np.array(1.3), np.array(0.7))) == pytest.approx(0.03 * 1.3 - 0.02 * 0.7 + 0.1)
    run.info["scenario_file"] = str(tmp_path / "elsewhere" / "scenario.toml")
    with pytest.raises(TerrainError) as ei:
        terrain_height_function(run)
    assert ei.value.field == "terrain.file"


@pytest.mark.parametrize("spec, field", [
    ({"kind": "hills"}, "terrain.kind"),
    ({"kind": "flat", "base": "low"}, "terrain.base"),
    ({"kind": "flat", "height": 0.0}, "terrain.height"),
    ([1, 2], "terrain"),
])
def test_bad_terrain_specs(bumpy: Path, spec: object, field: str) -> None:
    run = load_run(bumpy)
    run.info["terrain"] = spec
    with pytest.raises(TerrainError) as ei:
        terrain_height_function(run)
    assert ei.value.field == field and ei.value.source.endswith("run.json")


def test_unknown_robot_is_a_config_error(tmp_path: Path) -> None:
    rd = make_synthetic_run(tmp_path, 0.2, 0.01, None)
    edit_info(rd, robot="no_such_robot")
    with pytest.raises(ConfigError) as ei:
        animate_run(rd, max_frames=2)
    assert ei.value.field == "robot" and "no_such_robot" in str(ei.value)


def test_animations_never_replace_a_file_hybrid_qp_did_not_write(bumpy: Path,
                                                                 tmp_path: Path) -> None:
    foreign = tmp_path / "mine.gif"
    Image.new("RGB", (4, 4)).save(foreign, "GIF")
    before = foreign.read_bytes()
    for force in (False, True):
        with pytest.raises(OutputError, match="not written by hybrid_qp"):
            animate_run(bumpy, foreign, max_frames=2, force=force)
    assert foreign.read_bytes() == before
    own = animate_run(bumpy, tmp_path / "a.gif", max_frames=2)
    assert is_own_output(own)
    with pytest.raises(OutputError, match="pass --force"):
        animate_run(bumpy, own, max_frames=2)
    assert animate_run(bumpy, own, max_frames=3, force=True) == own
    with Image.open(own) as im:
        assert getattr(im, "n_frames", 1) == 3
    html = animate_run(bumpy, tmp_path / "a.html", max_frames=2)
    assert is_own_output(html)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.html", "mine.gif"]
