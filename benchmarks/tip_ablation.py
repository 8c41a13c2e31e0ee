"""The tip-over ablation's table and figure, from a bench of the ablation's formulations.

Reads ``benchmarks/results/<bench>/runs/<scenario>-<formulation>-r1/`` (written by
``hybrid-qp bench benchmarks/bench_<bench>.toml``, ``<bench>`` one of ``tip``, ``tip_circle``,
``tip_seeds``; the formulations are those of
``benchmarks/make_tip_ablation.py``) and writes, per formulation variant over the bench's
scenarios: the runs' statuses, the min and mean tip-over margin (on the plant's carrying
contacts), the time with the margin below ``lambda_min`` (0.02), tip-over events, the largest
roll / pitch, the largest path error and the largest tip-over part of the null-space step.
With several scenarios the min / max are over all of them, the mean and the time summed or
averaged as the header says. The figure (``benchmarks/figures/<bench>_ablation.png``): min
and mean margin against ``k_to`` for both formulations.

Usage::

    python benchmarks/tip_ablation.py --bench tip [--results-md benchmarks/RESULTS.md]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from make_tip_ablation import BASES, variant_name, variants  # noqa: E402
from step_time import splice  # noqa: E402

from hybrid_qp.bench.config import load_bench, run_dir_name  # noqa: E402
from hybrid_qp.metrics import MARGIN_REPORT  # noqa: E402
from hybrid_qp.report.files import check_output_file  # noqa: E402
from hybrid_qp.report.plots import _figure, save_png  # noqa: E402

HERE = Path(__file__).parent


def _metrics(run_dir: Path) -> dict | None:
    p = run_dir / "metrics.json"
    return json.loads(p.read_text()) if p.exists() else None


def collect(bench: str) -> tuple[list[str], dict[str, list[dict | None]]]:
    """(scenario names, {formulation variant: [metrics per scenario, None if missing]})."""
    cfg = load_bench(HERE / f"bench_{bench}.toml")
    scen = [s[0] for s in cfg.scenarios]
    runs = cfg.out / "runs"
    out: dict[str, list[dict | None]] = {}
    for base in BASES:
        for v in variants():
            name = variant_name(base, *v)
            out[name] = [_metrics(runs / run_dir_name(s, name, 1)) for s in scen]
    return scen, out


def _fmt(x: float | None, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def table(scen: list[str], data: dict[str, list[dict | None]]) -> str:
    n = len(scen)
    lines = [f"| formulation | k_to | null_space | step | statuses ({n} run{'s' * (n > 1)}) "
             f"| min margin | mean margin | time < {MARGIN_REPORT:g} [s] | tip-over events "
             "| max roll / pitch [deg] | max path error [cm] "
             "| max 2-norm of the tip-over step X_to |",
             "|---|---:|---:|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for base in BASES:
        for k_to, k_ns, step in variants():
            name = variant_name(base, k_to, k_ns, step)
            ms = [m for m in data[name] if m is not None]
            if not ms:
                lines.append(f"| {name} | {k_to:g} | {k_ns:g} | {step} | not run | | | | | | "
                             "| |")
                continue
            statuses: dict[str, int] = {}
            for m in ms:
                statuses[m["status"]] = statuses.get(m["status"], 0) + 1
            st = ", ".join(f"{k} x{v}" if n > 1 else k for k, v in sorted(statuses.items()))
            if len(ms) < n:
                st += f" ({n - len(ms)} not run)"

            def vals(key: str, ms: list[dict] = ms) -> list[float]:
                return [float(m[key]) for m in ms if m.get(key) is not None]

            mn, mean = vals("min_margin"), vals("mean_margin")
            tb, ev = vals("time_below_margin_s"), vals("tip_over_events")
            roll, pitch = vals("max_roll_deg"), vals("max_pitch_deg")
            pe, tip = vals("path_error_max_m"), vals("null_space_tip_norm_max")
            lines.append(
                f"| {name} | {k_to:g} | {k_ns:g} | {step} | {st} "
                f"| {_fmt(min(mn) if mn else None, '.3f')} "
                f"| {_fmt(float(np.mean(mean)) if mean else None, '.3f')} "
                f"| {_fmt(sum(tb) if tb else None, '.2f')} | {int(sum(ev)) if ev else 'n/a'} "
                f"| {_fmt(max(roll) if roll else None, '.2f')} / "
                f"{_fmt(max(pitch) if pitch else None, '.2f')} "
                f"| {_fmt(100 * max(pe) if pe else None, '.2f')} "
                f"| {_fmt(max(tip) if tip else None, '.3f')} |")
    return "\n".join(lines)


def figure(bench: str, scen: list[str], data: dict[str, list[dict | None]], path: Path,
           force: bool) -> Path | None:
    """Min and mean margin against k_to (the margin_rate sweep at null_space = 1)."""
    check_output_file(path, "write the ablation figure", force)
    sweep = [(k, g, s) for k, g, s in variants() if g == 1.0 and s == "margin_rate"]
    ks = np.array([k for k, _, _ in sweep])
    x = np.arange(len(ks), dtype=float)  # evenly spaced: 0, 0.3, 1, 3, 10
    fig = _figure(7.0, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    for base, color in zip(BASES, ("tab:blue", "tab:orange")):
        mins, means = [], []
        for v in sweep:
            ms = [m for m in data[variant_name(base, *v)] if m is not None]
            mins.append(min(m["min_margin"] for m in ms) if ms else np.nan)
            means.append(float(np.mean([m["mean_margin"] for m in ms])) if ms else np.nan)
        ax.plot(x, mins, "o-", color=color, label=f"{base}: min margin")
        ax.plot(x, means, "s--", color=color, alpha=0.6, label=f"{base}: mean margin")
    ax.axhline(MARGIN_REPORT, color="k", lw=0.8, ls=":", label=f"lambda_min = {MARGIN_REPORT:g}")
    ax.axhline(0.0, color="r", lw=0.8)
    ax.set_xticks(x, ["0" if k == 0 else f"{k:g}" for k in ks])
    ax.set_xlabel("k_to (null_space = 1/s, margin_rate step)")
    ax.set_ylabel("tip-over margin (min lambda_i)")
    ax.set_title(f"{bench}: " + (scen[0] if len(scen) == 1 else f"{len(scen)} scenarios"))
    ax.legend(fontsize=7, loc="best")
    ax.grid(alpha=0.3)
    return save_png(fig, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bench", default="tip", help="tip, tip_circle or tip_seeds")
    ap.add_argument("--results-md", default=None)
    ap.add_argument("--figure", default=None,
                    help="default benchmarks/figures/<bench>_ablation.png")
    ap.add_argument("--force", action="store_true", help="replace an own figure")
    args = ap.parse_args(argv)
    scen, data = collect(args.bench)
    fig_path = Path(args.figure) if args.figure else HERE / "figures" / f"{args.bench}_ablation.png"
    figure(args.bench, scen, data, fig_path, args.force)
    cmd = (f"`hybrid-qp bench benchmarks/bench_{args.bench}.toml`, then `python "
           f"benchmarks/tip_ablation.py --bench {args.bench} --results-md benchmarks/RESULTS.md"
           " --force`")
    body = (f"{cmd} (scenarios: {', '.join(scen)})\n\n{table(scen, data)}\n\n"
            f"![tip-over ablation](figures/{fig_path.name})")
    print(body)
    if args.results_md:
        splice(Path(args.results_md), f"ablation:{args.bench}", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
