"""The sweep's summary table and figure, from ``benchmarks/results/sweep/results.csv``.

``hybrid-qp bench benchmarks/bench_sweep.toml --engine ray`` writes one row per run (10 terrain
seeds x 5 formulations x 2 gains kappa); this script groups them by formulation and kappa
(the ``overrides`` column of each row: ``formulation.gains.kappa=...``) and writes

- a Markdown table: per group, the runs and their statuses, the median and the worst of the
  maximum path error and of the minimum tip-over margin; each worst value names the run
  behind it (seed and status), each median the statuses of the runs it is taken over (all
  runs of the group with the metric, whatever their status: the status column says which);
- ``benchmarks/figures/sweep_distribution.png``: the distribution of both metrics per
  formulation (one box per kappa, every run a dot, a cross for a run not ``completed``).

Usage::

    python benchmarks/sweep_table.py [--results-md benchmarks/RESULTS.md]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from step_time import splice  # noqa: E402

from hybrid_qp.bench import read_results  # noqa: E402

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results" / "sweep" / "results.csv"
FIGURE = HERE / "figures" / "sweep_distribution.png"
FORMULATIONS = ("paper_pinv", "pinv_tipover", "qp_qpsolvers_daqp", "qp_qpsolvers_piqp",
                "qp_tipover_daqp")
"""The bench file's formulations, in its order (the table's and the figure's)."""
COMMAND = ("`hybrid-qp bench benchmarks/bench_sweep.toml --engine ray`, then "
           "`python benchmarks/sweep_table.py --results-md benchmarks/RESULTS.md`")


def _overrides(row: dict[str, str]) -> dict[str, str]:
    return dict(p.split("=", 1) for p in row.get("overrides", "").split(";") if "=" in p)


def _num(row: dict[str, str], key: str) -> float | None:
    try:
        v = float(row.get(key, ""))
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def groups(rows: list[dict[str, str]]) -> dict[tuple[str, float], list[dict[str, str]]]:
    """Rows by (base formulation, kappa), in :data:`FORMULATIONS` order, then kappa; each
    group's rows by seed."""
    out: dict[tuple[str, float], list[dict[str, str]]] = {}
    for r in rows:
        ov = _overrides(r)
        kappa = float(ov["formulation.gains.kappa"])
        base = r["formulation"].removesuffix(f"_kappa{kappa:g}")
        out.setdefault((base, kappa), []).append(r)
    order = {fo: i for i, fo in enumerate(FORMULATIONS)}
    return {k: sorted(out[k], key=lambda r: int(_overrides(r)["scenario.terrain.seed"]))
            for k in sorted(out, key=lambda k: (order.get(k[0], len(order)), k[0], k[1]))}


def _statuses(rows: list[dict[str, str]]) -> str:
    c = Counter(r["status"] for r in rows)
    return ", ".join(f"{n} {s}" for s, n in sorted(c.items(), key=lambda x: (-x[1], x[0])))


def _worst(rows: list[dict[str, str]], key: str, sign: float, scale: float,
           spec: str) -> tuple[str, str]:
    """(median, worst with its run) of ``key`` over ``rows`` (worst: max if sign > 0)."""
    have = [(v, r) for r in rows if (v := _num(r, key)) is not None]
    if not have:
        return "n/a", "n/a"
    med = statistics.median(v for v, _ in have)
    v, r = max(have, key=lambda x: sign * x[0])
    seed = _overrides(r).get("scenario.terrain.seed", "?")
    return (format(med * scale, spec),
            f"{format(v * scale, spec)} (seed {seed}, {r['status']})")


def table(rows: list[dict[str, str]]) -> str:
    lines = ["| formulation | kappa [1/s] | runs | statuses | median max path error [cm] | "
             "worst max path error [cm] (run) | median min margin | worst min margin (run) |",
             "|---|---:|---:|---|---:|---|---:|---|"]
    for (base, kappa), rs in groups(rows).items():
        pe = _worst(rs, "path_error_max_m", +1.0, 100.0, ".2f")
        mg = _worst(rs, "min_margin", -1.0, 1.0, ".3f")
        lines.append(f"| {base} | {kappa:g} | {len(rs)} | {_statuses(rs)} | {pe[0]} | {pe[1]} "
                     f"| {mg[0]} | {mg[1]} |")
    return "\n".join(lines)


def figure(rows: list[dict[str, str]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = groups(rows)
    bases = list(dict.fromkeys(b for b, _ in g))
    kappas = sorted({k for _, k in g})
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    for ax, (key, scale, label) in zip(axes, [
            ("path_error_max_m", 100.0, "max path error per run [cm]"),
            ("min_margin", 1.0, "min tip-over margin per run")], strict=True):
        for j, kappa in enumerate(kappas):
            pos, data = [], []
            for i, base in enumerate(bases):
                rs = g.get((base, kappa), [])
                vals = [(v * scale, r["status"]) for r in rs if (v := _num(r, key)) is not None]
                x = i + (j - (len(kappas) - 1) / 2) * 0.35
                pos.append(x)
                data.append([v for v, _ in vals])
                for k, (v, st) in enumerate(vals):
                    jitter = (k / max(len(vals) - 1, 1) - 0.5) * 0.12
                    ax.plot(x + jitter, v, "o" if st == "completed" else "x",
                            color=f"C{j}", ms=4, alpha=0.8)
            ax.boxplot(data, positions=pos, widths=0.28, showfliers=False,
                       medianprops={"color": f"C{j}"})
            ax.plot([], [], "o", color=f"C{j}", label=f"kappa = {kappa:g} 1/s")
        ax.plot([], [], "x", color="gray", label="run not 'completed'")
        ax.set_xticks(range(len(bases)), bases, rotation=20, ha="right", fontsize=8)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3)
    axes[1].legend(fontsize=8)
    fig.suptitle("bench_sweep: paper_circle (20 s from 295 deg), terrain seeds 0-9 "
                 "(hybrid_qp, benchmarks/sweep_table.py)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)  # atomic: a reader never sees half a figure


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", default=str(RESULTS))
    ap.add_argument("--figure", default=str(FIGURE))
    ap.add_argument("--results-md", default=None)
    args = ap.parse_args(argv)
    rows = read_results(args.results)
    if not rows:
        print(f"{args.results}: no rows (run the sweep first: {COMMAND})", file=sys.stderr)
        return 2
    figure(rows, Path(args.figure))
    n = Counter(r["status"] for r in rows)
    body = "\n".join([
        f"Command: {COMMAND}", "",
        f"{len(rows)} runs: {_statuses(rows)}. Statuses as in hybrid_qp/validity.py; the "
        "per-run table (every run, its status, all metrics) is "
        "`benchmarks/results/sweep/summary.md`, the rows `benchmarks/results/sweep/results.csv`.",
        "", table(rows), "",
        f"![sweep distribution](figures/{Path(args.figure).name})"])
    print(body)
    if args.results_md:
        splice(Path(args.results_md), "sweep_table", body)
    return 0 if sum(n.values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
