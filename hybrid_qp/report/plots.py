"""The paper's Figs. 3-7 and run diagnostics, for one run or a comparison of runs.

Figures (PNG, 100 dpi; angles in degrees, lengths in metres, times in seconds):

* ``fig3_paths.png``: desired inner (blue) and outer (green) wheel/foot circles and the
  actual leg-end paths where the leg is in contact (red, or one colour per run), with the
  radial path error over time beside it.
* ``fig4_leg2_cycle.png``: the active joints of the robot file's ``figures.cycle_leg``
  (SILO4: leg 2, as in the paper) over its run's first complete walking cycle (definition
  in :mod:`hybrid_qp.metrics`), swing phases marked.
* ``fig5_cycle_traces.png``: top and side views of the body, the links' joint positions
  (recomputed from ``qj`` with the model) and the leg-ends over that cycle.
* ``fig6_leg4_joints.png``: the active joints of ``figures.joints_leg`` (SILO4: leg 4) over
  the whole run, walking shaded. (The file names keep the paper's figure names.)
* ``fig7_roll_pitch.png``: body roll and pitch over the whole run, walking shaded.
* ``margin.png``: tip-over margin ``min_i lambda_i`` and the force-angle measure.
* ``step_time.png``: control-step and solve wall times (log scale) against the period.

With several runs, each run has one colour and its legend is ``run.json["formulation"]``
(plus the directory name when two runs share a formulation). A figure that needs a walking
cycle (or a loadable robot model) is skipped with a message when no run has one.

Figures are built on :class:`matplotlib.figure.Figure` with the Agg canvas, never through
``pyplot``, so that no global backend is changed.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image, PngImagePlugin

from hybrid_qp.atomic import write_atomic
from hybrid_qp.exceptions import ConfigError, HybridQPError
from hybrid_qp.metrics import Cycle, leg_circle_radius, walking_cycles, walking_periods
from hybrid_qp.report.files import MARK, check_output_file
from hybrid_qp.report.poses import base_pose, limb_points, load_run_model, model_joints
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.rundir import RunData, load_run
from hybrid_qp.sim.path import path_from_dict

__all__ = ["make_figures", "cli_plots", "FIGURES", "RunModels", "run_colors", "run_labels",
           "decimate", "save_png"]

log = logging.getLogger(__name__)

DPI = 100
#: Colours for compared runs: no blue or green, which mark the desired circles.
COMPARE_COLORS = ("tab:red", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "black",
                  "tab:olive", "tab:gray", "tab:cyan")
DESIRED_INNER = "tab:blue"
DESIRED_OUTER = "tab:green"
MAX_POINTS = 2400  # per line after decimation (a 800 px wide axes)
MAX_TRACE_RUNS = 3  # runs drawn side by side in fig5


# --------------------------------------------------------------------------- helpers
def run_colors(n: int) -> list[str]:
    """Colour per run: red for a single run, :data:`COMPARE_COLORS` (cycled) otherwise."""
    return [COMPARE_COLORS[k % len(COMPARE_COLORS)] for k in range(n)]


def run_labels(runs: Sequence[RunData]) -> list[str]:
    """Legend labels: the formulation, with the directory name when it is not unique."""
    base = [r.label for r in runs]
    return [f"{b} ({r.run_dir.name})" if base.count(b) > 1 else b for b, r in zip(base, runs)]


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """Keep each bin's min and max sample (in time order) so that peaks survive.

    Args:
        t, y: ``(T,)`` series.
        max_points: Upper bound on the number of points kept.

    Returns:
        ``(t_kept, y_kept)``, unchanged when ``T <= max_points``.
    """
    T = len(t)
    if T <= max_points:
        return t, y
    n_bins = max(max_points // 2, 1)
    edges = np.linspace(0, T, n_bins + 1).astype(int)
    keep: list[int] = []
    for a, b in zip(edges[:-1], edges[1:]):
        seg = y[a:b]
        fin = np.isfinite(seg)
        if not fin.any():
            keep.append(a)  # keeps the gap visible
            continue
        vals = np.where(fin, seg, np.nan)
        keep.extend(sorted({a + int(np.nanargmin(vals)), a + int(np.nanargmax(vals))}))
    idx = np.asarray(keep, dtype=int)
    return t[idx], y[idx]


def _figure(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Figure, path: str | Path) -> Path:
    """Render ``fig`` at :data:`DPI` and save it as a 256-colour palette PNG.

    Line plots need few colours; the palette keeps files about three times smaller than
    matplotlib's RGBA output without visible loss.
    """
    fig.set_dpi(DPI)
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    img = Image.fromarray(np.asarray(canvas.buffer_rgba())).convert("RGB")
    info = PngImagePlugin.PngInfo()
    info.add_text("Software", f"{MARK} (hybrid-qp plots)")  # the mark: report/files.py
    pal = img.quantize(256, method=Image.Quantize.FASTOCTREE)
    return write_atomic(path, lambda tmp: pal.save(tmp, "PNG", optimize=True, pnginfo=info),
                        suffix=Path(path).suffix)


def _shade_walking(ax: Axes, run: RunData, color: str = "0.5", alpha: float = 0.15,
                   label: str | None = "walking") -> None:
    for a, b in walking_periods(run):
        ax.axvspan(run.interval_start(a), run.t[b - 1], color=color, alpha=alpha, lw=0,
                   label=label)
        label = None


def _active_columns(run: RunData, model: KinematicsModel, leg: str) -> list[tuple[int, str]]:
    """``(column in run.q, joint name)`` of the leg's active joints that were logged."""
    li = model.limb_index(leg)
    out = []
    for j in li.limb.joints_with_role("active"):
        name = f"{leg}/{j.name}"
        if name in run.joint_names:
            out.append((run.joint_names.index(name), j.name))
    return out


class RunModels:
    """Kinematics models of the runs, loaded once each; failures become skip reasons."""

    def __init__(self, runs: Sequence[RunData]) -> None:
        self._runs = runs
        self._cache: dict[int, KinematicsModel | str] = {}

    def get(self, k: int) -> KinematicsModel | str:
        """The model of run ``k``, or why it cannot be loaded."""
        if k not in self._cache:
            try:
                self._cache[k] = load_run_model(self._runs[k])
            except HybridQPError as exc:
                self._cache[k] = str(exc)
        return self._cache[k]


def _first_cycle(run: RunData) -> Cycle | None:
    cyc = walking_cycles(run)
    return cyc[0] if cyc else None


@dataclass(frozen=True)
class _Drawable:
    """A run a figure can draw, with what the figure needs of it.

    Attributes:
        run, color, label: The run, its colour and legend label.
        model: Its kinematics model.
        cycle: Its first complete walking cycle (figures that need one), else None.
        leg: The leg drawn (figures of one leg's joints), else None.
        columns: ``(column in run.q, joint name)`` of that leg's active joints.
    """

    run: RunData
    color: str
    label: str
    model: KinematicsModel
    cycle: Cycle | None = None
    leg: str | None = None
    columns: tuple[tuple[int, str], ...] = ()

    @property
    def walking_cycle(self) -> Cycle:
        """:attr:`cycle` of a run kept by ``_drawable_runs(..., cycle=True)``."""
        if self.cycle is None:
            raise RuntimeError(f"{self.label}: kept without a walking cycle")
        return self.cycle


def _drawable_runs(runs: Sequence[RunData], colors: list[str], labels: list[str],
                   models: RunModels, *, cycle: bool = False, rows: bool = False,
                   leg: Literal["cycle_leg", "joints_leg"] | None = None
                   ) -> tuple[list[_Drawable], list[str]]:
    """The runs a figure can draw, and a skip reason for each other run.

    Args:
        runs, colors, labels, models: As given to a :data:`FIGURES` builder.
        cycle: The figure needs a complete walking cycle.
        rows: The figure needs at least one row.
        leg: The figure draws one leg's active joints: the attribute of the robot file's
            :class:`~hybrid_qp.robot.description.FigureLegs` naming the leg.
    """
    usable: list[_Drawable] = []
    reasons: list[str] = []
    for k, (run, col, lab) in enumerate(zip(runs, colors, labels)):
        cyc = _first_cycle(run) if cycle else None
        model = models.get(k)
        if cycle and cyc is None:
            reasons.append(f"{lab}: no complete walking cycle")
        elif isinstance(model, str):
            reasons.append(f"{lab}: {model}")
        elif rows and run.n_steps == 0:
            reasons.append(f"{lab}: no rows")
        elif leg is None:
            usable.append(_Drawable(run, col, lab, model, cyc))
        else:
            name = getattr(model.description.figures, leg)
            cols = _active_columns(run, model, name)
            if cols:
                usable.append(_Drawable(run, col, lab, model, cyc, name, tuple(cols)))
            else:
                reasons.append(f"{lab}: no active joint of {name} logged")
    return usable, reasons


def _joint_axes(usable: Sequence[_Drawable], width: float, row_height: float
                ) -> tuple[Figure, np.ndarray]:
    """A figure with one axes per drawn joint (the most any run has) sharing the time axis;
    ``width`` and ``row_height`` in inches."""
    n_j = max(len(u.columns) for u in usable)
    fig = _figure(width, row_height * n_j + 0.6)
    return fig, np.atleast_1d(fig.subplots(n_j, 1, sharex=True))


# --------------------------------------------------------------------------- figures
def _other_path(run: RunData) -> tuple[Any, float] | None:
    """A run's path that is not a circle (rebuilt from run.json, hybrid_qp.sim.path) and
    half its track width; None for a circle or a path that does not rebuild."""
    p = run.info.get("path")
    if not isinstance(p, dict) or p.get("kind", "circle") == "circle":
        return None
    try:
        track = path_from_dict(p)
    except HybridQPError:
        return None
    b = p.get("track_width")
    return track, (0.5 * float(b) if isinstance(b, (int, float)) else 0.0)


def _fig3_paths(runs: Sequence[RunData], colors: list[str], labels: list[str],
                models: RunModels) -> Figure | str:
    fig = _figure(12.0, 5.4)
    ax, ax_err = fig.subplots(1, 2, width_ratios=(1.1, 1.0))
    ref = runs[0]
    path = ref.info.get("path") if isinstance(ref.info.get("path"), dict) else None
    phi = np.linspace(0.0, 2.0 * math.pi, 721)
    other = _other_path(ref)
    if other is not None:   # a line, polyline or figure-eight: the path and its side tracks
        track, half = other
        tt = np.linspace(0.0, float(ref.t[-1]) if ref.n_steps else 0.0, 2001)
        xy = track.point(tt)
        ax.plot(xy[:, 0], xy[:, 1], color="0.6", lw=0.8, ls="--",
                label=f"reference {track.kind}")
        for lat, col, name in ((half, DESIRED_INNER, "left"), (-half, DESIRED_OUTER, "right")):
            if half:
                sxy = track.side_track(tt, lat)
                ax.plot(sxy[:, 0], sxy[:, 1], color=col, lw=1.4, label=f"desired {name} track")
    elif path is not None and "center" in path and "radius" in path:
        cx, cy = (float(v) for v in path["center"])
        r = float(path["radius"])
        ax.plot(cx + r * np.cos(phi), cy + r * np.sin(phi), color="0.6", lw=0.8, ls="--",
                label=f"reference r = {r:.2f} m")
        radii = sorted({round(v, 9) for v in (leg_circle_radius(ref, leg) for leg in ref.legs)
                        if v is not None})
        for rad, col, name in zip((radii[0], radii[-1]) if radii else (),
                                  (DESIRED_INNER, DESIRED_OUTER), ("inner", "outer")):
            ax.plot(cx + rad * np.cos(phi), cy + rad * np.sin(phi), color=col, lw=1.4,
                    label=f"desired {name} r = {rad:.3f} m")
    pts: list[np.ndarray] = []
    styles = ("-", "--", "-.", ":")
    for run, col, lab in zip(runs, colors, labels):
        for i, leg in enumerate(run.legs):
            xy = np.where(run.contact[:, i, None], run.end[:, i, :2], np.nan)
            ax.plot(xy[:, 0], xy[:, 1], color=col, lw=1.0, label=lab if i == 0 else None)
            pts.append(xy[np.all(np.isfinite(xy), axis=1)])
            r_leg = leg_circle_radius(run, leg)
            p = run.info.get("path", {})
            run_other = _other_path(run)
            side = run.leg_side(leg)
            if run_other is not None and side is not None and run.contact[:, i].any():
                lat = run_other[1] if side == "left" else -run_other[1]
                err = np.full(run.n_steps, np.nan)
                m = run.contact[:, i] & np.all(np.isfinite(run.end[:, i, :2]), axis=1)
                err[m] = run_other[0].lateral_errors(run.end[m, i, :2], lat, float(run.t[m][0]))
                tt, ee = decimate(run.t, 100.0 * err)
                ax_err.plot(tt, ee, color=col, lw=0.9, ls=styles[i % len(styles)],
                            label=f"{lab} {leg}" if len(runs) > 1 else leg)
            elif r_leg is not None and isinstance(p, dict):
                c = np.asarray(p["center"], dtype=float)
                err = np.hypot(*(run.end[:, i, :2] - c).T) - r_leg
                err = np.where(run.contact[:, i], err, np.nan)
                tt, ee = decimate(run.t, 100.0 * err)
                ax_err.plot(tt, ee, color=col, lw=0.9, ls=styles[i % len(styles)],
                            label=f"{lab} {leg}" if len(runs) > 1 else leg)
    allp = np.concatenate(pts) if pts else np.zeros((0, 2))
    if allp.size:
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        pad = max(0.3, 0.05 * float(np.max(hi - lo)))
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("wheel/foot paths (in contact)")
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    ax_err.axhline(0.0, color="0.3", lw=0.6)
    ax_err.set_xlabel("t [s]")
    circle = _other_path(ref) is None
    ax_err.set_ylabel("radial path error [cm]" if circle else "lateral path error [cm]")
    ax_err.set_title("distance from the leg's desired circle" if circle
                     else "offset to the left of the leg's side track")
    ax_err.legend(fontsize=7, ncols=2)
    ax_err.grid(alpha=0.3)
    return fig


def _fig4_leg_cycle(runs: Sequence[RunData], colors: list[str], labels: list[str],
                     models: RunModels) -> Figure | str:
    usable, reasons = _drawable_runs(runs, colors, labels, models, cycle=True, leg="cycle_leg")
    if not usable:
        return "; ".join(reasons)
    fig, axes = _joint_axes(usable, 8.0, 2.2)
    run0, cyc0, leg0 = usable[0].run, usable[0].walking_cycle, usable[0].leg
    for v, s, e in _swings(run0, cyc0):
        t0, t1 = run0.interval_start(s) - cyc0.start, run0.t[e - 1] - cyc0.start
        for ax in axes:
            if run0.legs[v] == leg0:
                ax.axvspan(t0, t1, color="0.85", lw=0)
            for tb in (t0, t1):
                ax.axvline(tb, color="0.5", lw=0.6, ls=":")
        axes[0].text(0.5 * (t0 + t1), 1.0, f"{run0.legs[v]} swing",
                     transform=axes[0].get_xaxis_transform(), ha="center", va="bottom",
                     fontsize=7)
    for u in usable:
        run, cyc = u.run, u.walking_cycle
        sl = slice(max(cyc.i0 - 1, 0), cyc.i1)  # the states from cycle start to end
        for r, (c, jname) in enumerate(u.columns):
            axes[r].plot(run.t[sl] - cyc.start, np.degrees(run.q[sl, c]), color=u.color,
                         lw=1.3, label=f"{u.label} ({cyc.duration:.2f} s)")
            axes[r].set_ylabel(f"{jname} [deg]")
    axes[0].set_title(f"{leg0} active joints over the first walking cycle"
                      + (f" of {usable[0].label}" if len(usable) == 1 else ""), pad=14)
    axes[-1].set_xlabel("time since cycle start [s]")
    axes[0].legend(fontsize=7, loc="lower right")
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig


def _swings(run: RunData, cyc: Cycle) -> list[tuple[int, int, int]]:
    """Swing segments ``(leg index, i0, i1)`` inside a cycle."""
    out = []
    ph = run.phase
    k = cyc.i0
    while k < cyc.i1:
        e = k
        while e < cyc.i1 and ph[e] == ph[k]:
            e += 1
        if 0 <= ph[k] < len(run.legs):
            out.append((int(ph[k]), k, e))
        k = e
    return out


def _fig5_cycle_traces(runs: Sequence[RunData], colors: list[str], labels: list[str],
                       models: RunModels) -> Figure | str:
    usable, reasons = _drawable_runs(runs, colors, labels, models, cycle=True)
    if not usable:
        return "; ".join(reasons)
    if len(usable) > MAX_TRACE_RUNS:
        log.info("fig5: drawing the first %d of %d runs", MAX_TRACE_RUNS, len(usable))
        usable = usable[:MAX_TRACE_RUNS]
    n = len(usable)
    fig = _figure(4.4 * n + 0.4, 7.6)
    axes = np.asarray(fig.subplots(2, n, squeeze=False, height_ratios=(1.6, 1.0)))
    for c, u in enumerate(usable):
        run, col, lab, cyc, model = u.run, u.color, u.label, u.walking_cycle, u.model
        ax_top, ax_side = axes[0, c], axes[1, c]
        qj = model_joints(run, model)
        rows = np.arange(max(cyc.i0 - 1, 0), cyc.i1)  # the states from cycle start to end
        rows = rows[np.unique(np.linspace(0, len(rows) - 1, min(len(rows), 400)).astype(int))]
        pts: dict[str, list[np.ndarray]] = {li.limb.name: [] for li in model.legs}
        for k in rows:
            lp = limb_points(model, qj[k], base_pose(run, k))
            for name in pts:
                pts[name].append(lp[name])
        P = {name: np.asarray(v) for name, v in pts.items()}  # (m, n_frames, 3)
        yaw0 = float(run.rpy[rows[0], 2])
        o = run.base[rows[0]]
        fwd = np.array([math.cos(yaw0), math.sin(yaw0)])

        def along(xy: np.ndarray, o: np.ndarray = o, fwd: np.ndarray = fwd) -> np.ndarray:
            return (xy[..., :2] - o[:2]) @ fwd

        body = run.base[rows]
        ax_top.plot(body[:, 0], body[:, 1], color="k", lw=2.0, label="body")
        ax_side.plot(along(body), body[:, 2], color="k", lw=2.0, label="body")
        for li_k, (name, p) in enumerate(P.items()):
            for f in range(1, p.shape[1] - 1):  # joint frames of the links
                ax_top.plot(p[:, f, 0], p[:, f, 1], color="0.55", lw=0.6,
                            label="link joints" if li_k == 0 and f == 1 else None)
                ax_side.plot(along(p[:, f]), p[:, f, 2], color="0.55", lw=0.6)
            ax_top.plot(p[:, -1, 0], p[:, -1, 1], color=col, lw=1.4,
                        label="feet" if li_k == 0 else None)
            ax_side.plot(along(p[:, -1]), p[:, -1, 2], color=col, lw=1.4)
            ax_top.annotate(name, p[0, -1, :2], fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        # stick figures at the cycle's start, middle and end
        snaps = [int(rows[0]), (int(rows[0]) + cyc.i1 - 1) // 2, cyc.i1 - 1]
        for a_k, k in enumerate(snaps):
            alpha = 0.25 + 0.6 * a_k / max(len(snaps) - 1, 1)
            lp = limb_points(model, qj[k], base_pose(run, k))
            for name in P:
                ax_top.plot(lp[name][:, 0], lp[name][:, 1], color="tab:blue", lw=1.0,
                            alpha=alpha, marker=".", ms=3)
                ax_side.plot(along(lp[name]), lp[name][:, 2], color="tab:blue", lw=1.0,
                             alpha=alpha, marker=".", ms=3)
            mounts = np.array([lp[name][0] for name in P])
            order = np.argsort(np.arctan2(*(mounts[:, :2] - run.base[k, :2]).T[::-1]))
            ring = mounts[np.append(order, order[0])]
            ax_top.plot(ring[:, 0], ring[:, 1], color="tab:blue", lw=1.2, alpha=alpha)
        ax_top.set_aspect("equal", adjustable="datalim")
        ax_top.set_title(f"{lab}: one walking cycle, t = {cyc.start:.2f}-{cyc.end:.2f} s",
                         fontsize=9)
        ax_top.set_xlabel("x [m]")
        ax_top.set_ylabel("y [m]")
        ax_top.legend(fontsize=7, loc="best")
        ax_side.set_aspect("equal", adjustable="datalim")
        ax_side.set_xlabel("along the heading at cycle start [m]")
        ax_side.set_ylabel("z [m]")
        ax_side.set_title("side view", fontsize=9)
        for ax in (ax_top, ax_side):
            ax.grid(alpha=0.3)
    return fig


def _fig6_leg_joints(runs: Sequence[RunData], colors: list[str], labels: list[str],
                     models: RunModels) -> Figure | str:
    usable, reasons = _drawable_runs(runs, colors, labels, models, rows=True, leg="joints_leg")
    if not usable:
        return "; ".join(reasons)
    fig, axes = _joint_axes(usable, 10.0, 2.0)
    one = len(usable) == 1
    for u in usable:
        for r, (c, jname) in enumerate(u.columns):
            _shade_walking(axes[r], u.run, color="0.5" if one else u.color,
                           alpha=0.15 if one else 0.08,
                           label="walking" if one else f"{u.label} walking")
            tt, yy = decimate(u.run.t, np.degrees(u.run.q[:, c]))
            axes[r].plot(tt, yy, color=u.color, lw=0.9, label=u.label)
            axes[r].set_ylabel(f"{jname} [deg]")
    axes[0].set_title(f"{usable[0].leg} active joints over the whole run")
    axes[0].legend(fontsize=7, loc="best")
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    return fig


def _fig_series(specs: list[tuple[str, Callable[[RunData], np.ndarray], str]], title: str,
                shade: bool = True, log_y: bool = False,
                hlines: Callable[[RunData], list[tuple[float, str, str]]] | None = None
                ) -> Callable[..., Figure | str]:
    """A figure with one axes per ``(ylabel, series(run), legend suffix)``."""

    def build(runs: Sequence[RunData], colors: list[str], labels: list[str],
              models: RunModels) -> Figure | str:
        if all(r.n_steps == 0 for r in runs):
            return "no rows in any run"
        fig = _figure(10.0, 2.4 * len(specs) + 0.6)
        axes = np.atleast_1d(fig.subplots(len(specs), 1, sharex=True))
        drew = False
        for a, (ylabel, series, suffix) in enumerate(specs):
            ax = axes[a]
            for run, col, lab in zip(runs, colors, labels):
                if run.n_steps == 0:
                    continue
                if shade:
                    one = len(runs) == 1
                    _shade_walking(ax, run, color="0.5" if one else col,
                                   alpha=0.15 if one else 0.08,
                                   label=None if a else ("walking" if one else f"{lab} walking"))
                y = np.asarray(series(run), dtype=float)
                if log_y:
                    y = np.where(y > 0, y, np.nan)
                if not np.isfinite(y).any():
                    continue
                tt, yy = decimate(run.t, y)
                ax.plot(tt, yy, color=col, lw=0.8, label=lab + suffix)
                drew = True
            if hlines is not None and runs[0].n_steps:
                for val, style, text in hlines(runs[0]):
                    if a == 0 or text.endswith("*"):
                        ax.axhline(val, color="0.2", ls=style, lw=0.8, label=text.rstrip("*"))
            ax.set_ylabel(ylabel)
            if log_y:
                ax.set_yscale("log")
            ax.grid(alpha=0.3, which="both" if log_y else "major")
            ax.legend(fontsize=7, loc="best")
        if not drew:
            return "no finite values to plot"
        axes[0].set_title(title)
        axes[-1].set_xlabel("t [s]")
        return fig

    return build


def _dt_line(run: RunData) -> list[tuple[float, str, str]]:
    dt = run.dt
    return [(dt, "--", f"control period {dt:g} s*")] if math.isfinite(dt) else []


FIGURES: dict[str, Callable[..., Figure | str]] = {
    "fig3_paths.png": _fig3_paths,
    "fig4_leg2_cycle.png": _fig4_leg_cycle,
    "fig5_cycle_traces.png": _fig5_cycle_traces,
    "fig6_leg4_joints.png": _fig6_leg_joints,
    "fig7_roll_pitch.png": _fig_series(
        [("roll [deg]", lambda r: np.degrees(r.rpy[:, 0]), ""),
         ("pitch [deg]", lambda r: np.degrees(r.rpy[:, 1]), "")],
        "body roll and pitch"),
    "margin.png": _fig_series(
        [("tip-over margin min λ_i", lambda r: r.margin, ""),
         ("force-angle measure", lambda r: r.force_angle, "")],
        "stability margins", hlines=lambda r: [(0.0, ":", "tip-over*")]),
    "step_time.png": _fig_series(
        [("control step [s]", lambda r: r.step_time, ""),
         ("solve (QP or pinv) [s]", lambda r: r.solve_time, "")],
        "wall time per control step", shade=False, log_y=True, hlines=_dt_line),
}
"""File name -> builder ``(runs, colors, labels, models) -> Figure | skip reason``."""


# --------------------------------------------------------------------------- entry points
def make_figures(run_dirs: Sequence[str | Path], out_dir: str | Path,
                 skipped: list[str] | None = None, *, force: bool = False) -> list[Path]:
    """Write every figure of :data:`FIGURES` for one run or a comparison of runs.

    Args:
        run_dirs: One or more run directories.
        out_dir: Output directory (created if needed).
        skipped: If given, a message per skipped figure is appended to it (they are also
            logged at WARNING level).
        force: Replace figures this program wrote earlier (:mod:`~hybrid_qp.report.files`);
            a file of a figure's name that it did not write is never replaced.

    Returns:
        The PNG files written, in :data:`FIGURES` order.

    Raises:
        ConfigError: no run given, or a run directory is missing or corrupt.
        OutputError: a figure's file exists and is not ours, or is ours without ``force``
            (checked for every figure before any is written).
    """
    if not run_dirs:
        raise ConfigError("no run directory given", source="<cli>", field="runs")
    runs = [load_run(d) for d in run_dirs]
    out = Path(out_dir)
    for fname in FIGURES:
        check_output_file(out / fname, "write the figure", force)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"cannot create output directory ({exc})", source=out) from None
    colors = ["tab:red"] if len(runs) == 1 else run_colors(len(runs))
    labels = run_labels(runs)
    models = RunModels(runs)
    written: list[Path] = []
    for fname, build in FIGURES.items():
        fig = build(runs, colors, labels, models)
        if isinstance(fig, str):
            msg = f"skipped {fname}: {fig}"
            log.warning(msg)
            if skipped is not None:
                skipped.append(msg)
            continue
        written.append(save_png(fig, out / fname))
    return written


def cli_plots(args: argparse.Namespace) -> int:
    """``hybrid-qp plots RUN... --out DIR``: write the figures and list them."""
    skipped: list[str] = []
    paths = make_figures(args.runs, args.out, skipped, force=args.force)
    for p in paths:
        print(p)
    for msg in skipped:
        print(msg)
    return 0
