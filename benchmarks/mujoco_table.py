"""Issue 13: both formulations on the kinematic plant and on MuJoCo, side by side.

Reads the metrics of ``hybrid-qp bench benchmarks/bench_mujoco.toml`` from
``benchmarks/results/mujoco/results.csv`` (committed) and writes two tables into
RESULTS.md (section ``mujoco``, between its markers): the headline metrics with each run's
status, and the validity checks with what only the physics plant measures (slip, torques,
normal forces); the kinematic plant's physics cells are "-" (not measured). From the run
directories (``benchmarks/results/mujoco/runs/``, not committed) it draws one figure per
scenario (``benchmarks/figures/mujoco_<scenario>.png``): the radial path error of the legs
in contact (the largest |error| of a row) and the body roll and pitch over time, kinematic
(solid) and MuJoCo (dashed), per formulation.

Usage::

    hybrid-qp bench benchmarks/bench_mujoco.toml --no-progress
    python benchmarks/mujoco_table.py --results-md benchmarks/RESULTS.md
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from paper_table import RESULTS, _number  # noqa: E402
from step_time import splice  # noqa: E402

SCENARIOS = (("short_bump", "mujoco_short_bump"), ("paper_circle", "mujoco_paper_circle"))
FORMULATIONS = ("paper_pinv", "qp_qpsolvers_daqp")
FIGURES = Path(__file__).parent / "figures"
COMMAND = ("hybrid-qp bench benchmarks/bench_mujoco.toml --no-progress && "
           "python benchmarks/mujoco_table.py --results-md benchmarks/RESULTS.md")


def _f(x: object, scale: float = 1.0, digits: int = 2) -> str:
    if not isinstance(x, (int, float)) or isinstance(x, bool) or not math.isfinite(x):
        return "-"
    return f"{x * scale:.{digits}f}"


def _i(x: object) -> str:
    return str(int(x)) if isinstance(x, (int, float)) and not isinstance(x, bool) else "-"


def read_metrics(scenario: str) -> dict[str, dict]:
    """``{formulation: metrics}`` of the bench's rows for ``scenario`` (the flat columns
    only: the per-leg / per-joint dotted columns are not tabled)."""
    out: dict[str, dict] = {}
    path = RESULTS / "mujoco" / "results.csv"
    if not path.exists():
        return out
    with open(path, newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if row["scenario"] == scenario and row.get("repeat", "1") == "1":
                out[row["formulation"]] = {k: _number(v) for k, v in row.items()
                                           if "." not in k}
    return out


def rows() -> list[tuple[str, str, str, dict]]:
    """``(scenario, plant, formulation, metrics)`` of every run of the bench."""
    out = []
    for kin, mj in SCENARIOS:
        for plant, name in (("kinematic", kin), ("MuJoCo", mj)):
            ms = read_metrics(name)
            for f in FORMULATIONS:
                if f in ms:
                    out.append((kin, plant, f, ms[f]))
    return out


def tables(runs: list[tuple[str, str, str, dict]]) -> str:
    head = ["| scenario | plant | formulation | status | simulated [s] | path error max / RMS "
            "[mm] | path fraction | max roll / pitch [deg] | min margin | tip-over events | "
            "walking [s] | mean cycle [s] | real-time factor |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for sc, plant, f, m in runs:
        head.append(
            f"| {sc} | {plant} | {f} | {m.get('status')} | {_f(m.get('duration_s'), 1, 1)} "
            f"/ {_f(m.get('planned_duration_s'), 1, 0)} | {_f(m.get('path_error_max_m'), 1e3, 1)}"
            f" / {_f(m.get('path_error_rms_m'), 1e3, 1)} | {_f(m.get('path_fraction'), 1, 3)} "
            f"| {_f(m.get('max_roll_deg'))} / {_f(m.get('max_pitch_deg'))} | "
            f"{_f(m.get('min_margin'), 1, 3)} | {_i(m.get('tip_over_events'))} | "
            f"{_f(m.get('time_walking_s'), 1, 1)} | {_f(m.get('mean_cycle_s'), 1, 2)} | "
            f"{_f(m.get('real_time_factor'), 1, 2)} |")
    val = ["| scenario | plant | formulation | penetration [mm] | hover [mm] | body jump "
           "[mm / deg] | rate / limit violation steps | fallback fraction | solver failures | "
           "slip max / median [mm/s] | torque peak / RMS [N m] | normal force max / mean [N] "
           "| rocking steps |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for sc, plant, f, m in runs:
        val.append(
            f"| {sc} | {plant} | {f} | {_f(m.get('max_penetration_m'), 1e3)} | "
            f"{_f(m.get('max_hover_m'), 1e3)} | {_f(m.get('max_body_jump_m'), 1e3)} / "
            f"{_f(m.get('max_body_jump_deg'), 1, 3)} | {_i(m.get('rate_violation_steps'))} / "
            f"{_i(m.get('limit_violation_steps'))} | {_f(m.get('fallback_fraction'), 1, 3)} | "
            f"{_i(m.get('solver_failures'))} | {_f(m.get('slip_max_mps'), 1e3, 1)} / "
            f"{_f(m.get('slip_median_mps'), 1e3, 2)} | {_f(m.get('torque_peak_Nm'), 1, 1)} / "
            f"{_f(m.get('torque_rms_Nm'), 1, 1)} | {_f(m.get('normal_force_max_N'), 1, 0)} / "
            f"{_f(m.get('normal_force_mean_N'), 1, 0)} | {_i(m.get('rocking_steps'))} |")
    return "\n".join(head) + "\n\n" + "\n".join(val)


def _path_error(run) -> np.ndarray:
    """(T,) the largest |radial path error| [m] of the legs in contact at each row."""
    from hybrid_qp.metrics import leg_circle_radius

    c = np.asarray(run.info["path"]["center"], dtype=float)
    err = np.full((run.n_steps, len(run.legs)), np.nan)
    for i, leg in enumerate(run.legs):
        r = leg_circle_radius(run, leg)
        e = np.abs(np.hypot(*(run.end[:, i, :2] - c).T) - r)
        err[:, i] = np.where(run.contact[:, i], e, np.nan)
    with warnings.catch_warnings():  # a row without a leg in contact is NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmax(err, axis=1)


def _run_dir(m: dict) -> Path:
    d = Path(str(m.get("run_dir") or ""))
    return d if d.is_absolute() else RESULTS / "mujoco" / d


def stops(runs: list[tuple[str, str, str, dict]]) -> str:
    """What each MuJoCo run that did not complete was doing when it stopped, beside its
    kinematic twin over the same window: the phase (the swing leg or the all-feet-down
    shift), the legs' normal forces at the last row, and the largest vertical body speed
    and joint-rate ratio (``rate_worst``) in the 0.5 s before the stop."""
    from hybrid_qp.rundir import load_run

    lines = []
    for sc, plant, f, m in runs:
        if plant != "MuJoCo" or m.get("status") == "completed":
            continue
        twin = next((mm for s, p, ff, mm in runs if s == sc and ff == f and p == "kinematic"),
                    None)
        d = _run_dir(m)
        if not (d / "timeseries.csv").exists() or twin is None:
            continue
        run, kin = load_run(d), load_run(_run_dir(twin))
        t_end = float(run.t[-1])
        ph = int(run.phase[-1])
        phase = ("rolling" if ph < 0 else "all feet down (shift)" if ph >= len(run.legs)
                 else f"swing of {run.legs[ph]}")
        fn = run.extra.get("normal_force")
        forces = ", ".join(f"{lg} {fn[-1, i]:.0f} N" for i, lg in enumerate(run.legs)) \
            if fn is not None else "-"

        def window(r, t_end: float = t_end) -> tuple[float, float]:
            k = np.flatnonzero((r.t > t_end - 0.5) & (r.t <= t_end))
            vz = np.abs(np.diff(r.base[:, 2]) / r.dt)
            rw = r.extra.get("rate_worst")
            return (float(np.max(vz[k[k > 0] - 1])) if k.size > 1 else math.nan,
                    float(np.max(rw[k])) if rw is not None and k.size else math.nan)

        vz_m, rw_m = window(run)
        vz_k, rw_k = window(kin)
        lines.append(f"- {sc} / {f} on MuJoCo: {m.get('status')} at t = {t_end:.2f} s during "
                     f"the {phase}, min margin {_f(m.get('min_margin'), 1, 3)}; last row's "
                     f"normal forces {forces}. In the 0.5 s before: largest vertical body "
                     f"speed {vz_m:.3f} m/s and joint-rate ratio {rw_m:.2f} (MuJoCo), "
                     f"{vz_k:.3f} m/s and {rw_k:.2f} (kinematic twin, same window).")
    return "\n".join(lines)


def figures(runs: list[tuple[str, str, str, dict]]) -> list[Path]:
    """One figure per scenario (module docstring); runs whose directory is missing are left
    out of it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hybrid_qp.rundir import load_run

    made = []
    for sc, _mj in SCENARIOS:
        fig, ax = plt.subplots(3, len(FORMULATIONS), figsize=(12, 8), sharex="col",
                               squeeze=False)
        drawn = False
        for col, f in enumerate(FORMULATIONS):
            for plant, m in ((p, m) for s, p, ff, m in runs if s == sc and ff == f):
                d = _run_dir(m)
                if not (d / "timeseries.csv").exists():
                    continue
                run = load_run(d)
                ls = "-" if plant == "kinematic" else "--"
                lab = f"{plant} ({m.get('status')})"
                ax[0, col].plot(run.t, 1e3 * _path_error(run), ls, lw=0.8, label=lab)
                ax[1, col].plot(run.t, np.degrees(run.rpy[:, 0]), ls, lw=0.8, label=lab)
                ax[2, col].plot(run.t, np.degrees(run.rpy[:, 1]), ls, lw=0.8, label=lab)
                drawn = True
            ax[0, col].set_title(f"{sc}: {f}")
            ax[0, col].set_ylabel("path error [mm]")
            ax[1, col].set_ylabel("roll [deg]")
            ax[2, col].set_ylabel("pitch [deg]")
            ax[2, col].set_xlabel("t [s]")
            for a in ax[:, col]:
                a.grid(alpha=0.3)
            ax[0, col].legend(fontsize=7)
        fig.tight_layout()
        if drawn:
            FIGURES.mkdir(exist_ok=True)
            out = FIGURES / f"mujoco_{sc}.png"
            fig.savefig(out, dpi=110)
            made.append(out)
        plt.close(fig)
    return made


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results-md", default=None, help="splice the tables into this file")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args(argv)
    runs = rows()
    if not runs:
        print("no runs: run `hybrid-qp bench benchmarks/bench_mujoco.toml` first")
        return 1
    made = [] if args.no_figures else figures(runs)
    why = stops(runs)
    md = (f"## Kinematic plant vs MuJoCo (issue 13)\n\n`{COMMAND}`\n\n" + tables(runs)
          + ("\n\nWhere the MuJoCo runs stopped:\n\n" + why if why else "")
          + "\n\n" + "".join(f"![{p.stem}](figures/{p.name})\n" for p in made))
    print(md)
    if args.results_md:
        splice(Path(args.results_md), "mujoco", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
