"""Animation of a run directory: a 3-D view that follows the robot.

Each frame redraws, from the time series and the robot model (frames ``"<limb>/mount"``,
``"<limb>/<joint>"``, ``"<limb>/end"``): the body box, every limb as a polyline through its
joint frames, the wheels (a circle of the wheel radius about the hub, in the plane normal to
the axle, i.e. to z of the wheel's carrier frame) or feet, the leg-ends (filled when in
contact), the terrain around the robot, the desired wheel/foot circles and the body's track.

The terrain is the scenario's true terrain, rebuilt from ``run.json["terrain"]`` (the
scenario's ``[terrain]`` table) by :mod:`hybrid_qp.sim.terrain`; without it, flat ground
at ``z = 0``. It is drawn as a surface patch around the robot.

Output: ``.gif`` through :class:`matplotlib.animation.PillowWriter`, or ``.html`` (frames
embedded) through :class:`matplotlib.animation.HTMLWriter`. Frames are spread evenly over
the run, at most ``max_frames`` of them, played at ``fps``.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.animation import AbstractMovieWriter, HTMLWriter, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from hybrid_qp.atomic import write_atomic
from hybrid_qp.exceptions import ConfigError, HybridQPError, TerrainError
from hybrid_qp.metrics import leg_circle_radius
from hybrid_qp.report.files import HTML_MARK, MARK, check_output_file
from hybrid_qp.report.poses import base_pose, limb_points, load_run_model, model_joints
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.rundir import RUN_JSON, RunData, load_run
from hybrid_qp.sim.path import path_from_dict

__all__ = ["animate_run", "cli_animate", "terrain_height_function"]

VIEW_HALF = 0.8  # half-width of the followed view [m]
VIEW_HEIGHT = 0.8  # height of the view box [m]
DPI = 80


def terrain_height_function(run: RunData) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """``h(x, y)`` [m] of the run's true terrain, rebuilt from ``run.json["terrain"]``.

    The spec is the scenario's ``[terrain]`` table, read by
    :func:`hybrid_qp.sim.terrain.terrain_from_config` (generated bumps are regenerated
    from their seed; a grid file is resolved against the directory of
    ``run.json["scenario_file"]``, else the run directory). No spec: flat at ``z = 0``.

    Raises:
        TerrainError: the spec is malformed or its grid file is missing (naming
            ``run.json`` and the ``terrain`` field).
    """
    from hybrid_qp.config import Fields
    from hybrid_qp.sim.terrain import terrain_from_config

    spec: Any = run.info.get("terrain")
    if spec is None:
        return _flat(0.0)
    src = run.run_dir / RUN_JSON
    if not isinstance(spec, dict):
        raise TerrainError(f"expected an object, got {type(spec).__name__}", source=src,
                           field="terrain", value=spec)
    scenario_file = run.info.get("scenario_file")
    base_dir = (Path(scenario_file).parent
                if isinstance(scenario_file, str) and scenario_file not in ("", "<dict>")
                else run.run_dir)
    terrain = terrain_from_config(Fields(spec, src, "terrain", TerrainError), base_dir)

    def h(xq: np.ndarray, yq: np.ndarray) -> np.ndarray:
        return np.asarray(terrain.height(np.asarray(xq, float), np.asarray(yq, float)),
                          dtype=float)

    return h


def _flat(height: float) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    def h(xq: np.ndarray, yq: np.ndarray) -> np.ndarray:
        return np.full(np.broadcast(np.asarray(xq), np.asarray(yq)).shape, height)

    return h


def _box_faces(size: tuple[float, float, float], R: np.ndarray, p: np.ndarray) -> list:
    lx, ly, lz = (0.5 * s for s in size)
    c = np.array([[sx * lx, sy * ly, sz * lz] for sx in (-1, 1) for sy in (-1, 1)
                  for sz in (-1, 1)])
    w = c @ R.T + p
    idx = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [w[list(f)] for f in idx]


class _MarkedGifWriter(PillowWriter):
    """matplotlib's GIF writer, with hybrid_qp's mark as the GIF comment."""

    def finish(self) -> None:
        self._frames[0].save(self.outfile, save_all=True, append_images=self._frames[1:],
                             duration=int(1000 / self.fps), loop=0,
                             comment=f"{MARK} (hybrid-qp animate)".encode())


def _writer(out: Path, fps: int) -> AbstractMovieWriter:
    suffix = out.suffix.lower()
    if suffix == ".gif":
        return _MarkedGifWriter(fps=fps)
    if suffix in (".html", ".htm"):
        return HTMLWriter(fps=fps, embed_frames=True)
    raise ConfigError(f"unsupported output type {out.suffix!r}; use .gif or .html",
                      source="<cli>", field="--out", value=str(out))


def animate_run(run_dir: str | Path, out: str | Path | None = None, fps: int = 10,
                max_frames: int = 200, *, force: bool = False) -> Path:
    """Animate a run directory.

    Args:
        run_dir: The run directory.
        out: Output ``.gif`` or ``.html`` (default ``run_dir/animation.gif``).
        fps: Frames per second of the output, >= 1.
        max_frames: Upper bound on the number of frames, >= 1, spread evenly over the run.
        force: Replace an animation this program wrote earlier at ``out``
            (:mod:`~hybrid_qp.report.files`); any other file there is never replaced.

    Returns:
        The written file.

    Raises:
        ConfigError: bad arguments, a missing/corrupt run, a run without rows, or a robot
            that cannot be loaded.
    """
    if not isinstance(fps, int) or fps < 1:
        raise ConfigError(f"must be an integer >= 1, got {fps!r}", source="<cli>",
                          field="--fps", value=fps)
    if not isinstance(max_frames, int) or max_frames < 1:
        raise ConfigError(f"must be an integer >= 1, got {max_frames!r}", source="<cli>",
                          field="--max-frames", value=max_frames)
    run = load_run(run_dir)
    if run.n_steps == 0:
        raise ConfigError("no rows to animate", source=run.run_dir / "timeseries.csv")
    out_path = Path(out) if out is not None else run.run_dir / "animation.gif"
    writer = _writer(out_path, fps)
    check_output_file(out_path, "write the animation", force)
    model = load_run_model(run)
    qj = model_joints(run, model)
    h = terrain_height_function(run)
    size = model.description.body.size
    frames = np.unique(np.linspace(0, run.n_steps - 1, min(max_frames, run.n_steps))
                       .round().astype(int))

    path = run.info.get("path") if isinstance(run.info.get("path"), dict) else None
    circles: list[tuple[np.ndarray, str]] = []
    if path is not None and path.get("kind", "circle") != "circle":
        # a line, polyline or figure-eight (hybrid_qp.sim.path): its two side tracks
        try:
            track = path_from_dict(path)
        except HybridQPError:
            track = None
        b = path.get("track_width")
        if track is not None and isinstance(b, (int, float)):
            tt = np.linspace(0.0, float(run.t[-1]) if run.n_steps else 0.0, 1441)
            for lat, col in ((0.5 * b, "tab:blue"), (-0.5 * b, "tab:green")):
                xy = track.side_track(tt, lat)
                circles.append((np.column_stack([xy, h(xy[:, 0], xy[:, 1]) + 0.003]), col))
    elif path is not None and "center" in path and "radius" in path:
        c = np.asarray(path["center"], dtype=float)
        phi = np.linspace(0.0, 2.0 * math.pi, 1441)
        radii = sorted({round(r, 9) for r in (leg_circle_radius(run, leg) for leg in run.legs)
                        if r is not None})
        for r, col in zip((radii[0], radii[-1]) if radii else (), ("tab:blue", "tab:green")):
            xy = c + r * np.column_stack([np.cos(phi), np.sin(phi)])
            circles.append((np.column_stack([xy, h(xy[:, 0], xy[:, 1]) + 0.003]), col))

    fig = Figure(figsize=(6.4, 5.2), dpi=DPI)
    FigureCanvasAgg(fig)
    # Draw in call order (terrain first): mplot3d's depth sorting puts the terrain patch
    # over the legs.
    ax = fig.add_subplot(projection="3d", computed_zorder=False)
    g = np.linspace(-VIEW_HALF, VIEW_HALF, 19)
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output directory ({exc})", source=out_path) from None

    def write(tmp: Path) -> None:
        with writer.saving(fig, str(tmp), dpi=DPI):
            _draw_frames(writer, ax, frames, run, model, qj, h, size, circles, g)
        if tmp.suffix.lower() in (".html", ".htm"):
            with tmp.open("a", encoding="utf-8") as fh:
                fh.write("\n" + HTML_MARK + "\n")

    return write_atomic(out_path, write, suffix=out_path.suffix)


def _draw_frames(writer: AbstractMovieWriter, ax: Any, frames: np.ndarray, run: RunData,
                 model: KinematicsModel, qj: np.ndarray, h: Callable[..., Any],
                 size: Any, circles: list[tuple[np.ndarray, str]], g: np.ndarray) -> None:
    """Draw and grab every frame of ``frames`` (row indices of ``run``)."""
    for k in frames:
        T = base_pose(run, int(k))
        b = T.translation
        ax.cla()
        # terrain patch around the robot
        X, Y = np.meshgrid(b[0] + g, b[1] + g)
        Z = h(X, Y)
        z_ground = float(h(np.array(b[0]), np.array(b[1])))
        ax.plot_surface(X, Y, Z, cmap="terrain", alpha=0.6, linewidth=0,
                        antialiased=False, vmin=z_ground - 0.12, vmax=z_ground + 0.25)
        for cpts, col in circles:
            inside = np.all(np.abs(cpts[:, :2] - b[:2]) <= VIEW_HALF, axis=1)
            sel = np.where(inside[:, None], cpts, np.nan)
            ax.plot(sel[:, 0], sel[:, 1], sel[:, 2], color=col, lw=1.5)
        track = run.base[: k + 1]
        near = np.all(np.abs(track[:, :2] - b[:2]) <= VIEW_HALF, axis=1)
        tr = np.where(near[:, None], track, np.nan)
        ax.plot(tr[:, 0], tr[:, 1], tr[:, 2], color="k", lw=0.8, alpha=0.6)
        # body
        ax.add_collection3d(Poly3DCollection(_box_faces(size, T.rotation, b),
                                             facecolor="tab:gray", edgecolor="k",
                                             alpha=0.45, linewidths=0.6))
        # limbs, wheels, leg-ends
        pts = limb_points(model, qj[k], T)
        for li in model.limbs:
            p = pts[li.limb.name]
            ax.plot(p[:-1, 0], p[:-1, 1], p[:-1, 2], color="tab:blue", lw=2.0,
                    marker="o", ms=2.5)
            if li.limb.end.radius > 0:
                hub = model.data.oMf[li.carrier_frame]
                phi = np.linspace(0.0, 2.0 * math.pi, 33)
                R = hub.rotation
                ring = (hub.translation + li.limb.end.radius
                        * (np.outer(np.cos(phi), R[:, 0]) + np.outer(np.sin(phi), R[:, 1])))
                ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="0.15", lw=1.2)
            else:
                ax.plot(p[-2:, 0], p[-2:, 1], p[-2:, 2], color="tab:blue", lw=2.0)
            if li.limb.name in run.legs:
                j = run.legs.index(li.limb.name)
                on = bool(run.contact[k, j])
                e = run.end[k, j]
                ax.scatter([e[0]], [e[1]], [e[2]], s=22, color="tab:red",
                           facecolors="tab:red" if on else "none", depthshade=False)
            else:
                ax.scatter(*p[-1], s=14, color="tab:purple", depthshade=False)
        ax.set_xlim(b[0] - VIEW_HALF, b[0] + VIEW_HALF)
        ax.set_ylim(b[1] - VIEW_HALF, b[1] + VIEW_HALF)
        ax.set_zlim(z_ground - 0.15, z_ground - 0.15 + VIEW_HEIGHT)
        ax.set_box_aspect((2.0 * VIEW_HALF, 2.0 * VIEW_HALF, VIEW_HEIGHT), zoom=1.25)
        ax.view_init(elev=22.0, azim=math.degrees(float(run.rpy[k, 2])) + 210.0)
        ax.set_xlabel("x [m]", fontsize=7)
        ax.set_ylabel("y [m]", fontsize=7)
        ax.set_zlabel("z [m]", fontsize=7)
        ax.tick_params(labelsize=6)
        margin = run.margin[k]
        ax.set_title(f"{run.label}   t = {run.t[k]:7.2f} s   {run.mode[k]}"
                     + (f"   margin {margin:+.3f}" if np.isfinite(margin) else ""),
                     fontsize=9)
        writer.grab_frame()


def cli_animate(args: argparse.Namespace) -> int:
    """``hybrid-qp animate RUN_DIR [--out F] [--fps N] [--max-frames N]``."""
    path = animate_run(args.run, args.out, args.fps, args.max_frames, force=args.force)
    print(path)
    return 0
