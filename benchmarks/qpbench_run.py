"""Run qpbenchmark on hybrid_qp's curated QP test set and write its report (issue 15 part 2).

    python benchmarks/qpbench_run.py [--out benchmarks/results/qpbench] [--solver NAME]
                                     [--settings NAME] [--author NAME] [--set PARQUET]
                                     [--results-md benchmarks/RESULTS.md]

Every qpsolvers backend qpbenchmark knows settings for (daqp, piqp, proxqp, clarabel,
quadprog, highs, osqp, ... whatever is installed) at each of qpbenchmark's settings
(default, low_accuracy, mid_accuracy, high_accuracy) on ``benchmarks/qpbench/
hybrid_qp_set.parquet`` (built by ``benchmarks/qpbench_set.py``), through qpbenchmark's own
``run`` and ``Report`` (success = found with primal residual, dual residual and duality gap
below the settings' tolerance, qpbenchmark's definition). Writes, atomically:

    OUT/hybrid_qp_set.csv   qpbenchmark's results (one row per problem, solver, settings)
    OUT/hybrid_qp_set.md    qpbenchmark's report
    OUT/summary.md          success rate [%] per solver and settings, the share of each
                            solver's high-accuracy answers within 1e-6 of the certified
                            reference ``x_ref`` (the set's column), HiGHS with its Hessian
                            regularisation lowered, and proxqp re-solved ``--repeats`` times
                            on the tip-over problems (issue 15's false PRIMAL_INFEASIBLE)

Results are recomputed from scratch on every call (no reuse of an earlier CSV).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import warnings
from importlib.metadata import version
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks" / "qpbench"))

from hybrid_qp.atomic import write_atomic, write_text_atomic  # noqa: E402

REF_TOL = 1e-6
"""A high-accuracy answer counts as the reference one within this max-norm distance."""


def summary(results_df, test_set, set_path: Path) -> str:  # noqa: ANN001
    """Markdown: success rates per solver and settings, and agreement with ``x_ref``."""
    import pandas as pd

    tol = test_set.tolerances
    rates = {}
    for settings in sorted(set(results_df["settings"])):
        d = results_df[results_df["settings"] == settings].fillna(value=np.nan)
        ok = (d["found"] & (d["primal_residual"] < tol[settings].primal)
              & (d["dual_residual"] < tol[settings].dual)
              & (d["duality_gap"] < tol[settings].gap))
        rates[settings] = (100.0 * ok.groupby(d["solver"]).mean()).round(1)
    table = pd.DataFrame(rates)
    ref = pd.read_parquet(set_path, columns=["name", "x_ref"])
    n = len(ref)
    lines = [f"Success rate [%] on {n} problems (qpbenchmark's criterion: found, and primal "
             "residual, dual residual and duality gap below the settings' tolerance; "
             "tolerances: default 1, low_accuracy 1e-3, mid_accuracy 1e-6, "
             "high_accuracy 1e-9):", "",
             "| solver | " + " | ".join(table.columns) + " |",
             "|---|" + "---:|" * len(table.columns)]
    for solver, row in table.sort_index().iterrows():
        lines.append(f"| {solver} | " + " | ".join(f"{v:.1f}" for v in row) + " |")
    return "\n".join(lines) + "\n"


def agreement(test_set, solvers: list[str], set_path: Path) -> str:  # noqa: ANN001
    """Markdown: per solver, share of high-accuracy solves within REF_TOL of ``x_ref``."""
    import pandas as pd
    import qpsolvers

    ref = pd.read_parquet(set_path, columns=["name", "x_ref"])
    x_ref = {r.name: np.asarray(r.x_ref) for r in ref.itertuples()}
    settings = test_set.solver_settings["high_accuracy"]
    lines = [f"High-accuracy answers within {REF_TOL:g} (max norm) of the certified "
             "reference solution [%]:", "", "| solver | agree | worst distance |",
             "|---|---:|---:|"]
    for solver in sorted(solvers):
        agree, worst, n = 0, 0.0, 0
        for problem in test_set:
            n += 1
            try:
                sol = qpsolvers.solve_problem(problem, solver, **settings[solver])
            except Exception:  # a backend error is a disagreement
                worst = np.inf
                continue
            if sol.found and sol.x is not None and np.all(np.isfinite(sol.x)):
                d = float(np.max(np.abs(sol.x - x_ref[problem.name])))
                worst = max(worst, d)
                agree += d <= REF_TOL
            else:
                worst = np.inf
        lines.append(f"| {solver} | {100.0 * agree / n:.1f} | {worst:.1e} |")
    return "\n".join(lines) + "\n"


def _kkt_ok(sol, tol: float) -> bool:  # noqa: ANN001
    return bool(sol.found and max(sol.primal_residual(), sol.dual_residual(),
                                  sol.duality_gap()) < tol)


def checks(test_set, set_path: Path, repeats: int) -> str:  # noqa: ANN001
    """Markdown: two follow-ups of issue 15 on the same problems.

    * HiGHS at high accuracy with its QP Hessian regularisation (default 1e-7, which
      qpbenchmark's settings leave on) lowered to 1e-12, as hybrid_qp's tight HiGHS options do
      (hybrid_qp/control/solvers/backends/highs.py);
    * proxqp's false PRIMAL_INFEASIBLE: every problem with an active tip-over row solved
      ``repeats`` times in this process at qpbenchmark's default and high-accuracy settings.
    """
    import pandas as pd
    import qpsolvers

    hi = test_set.tolerances["high_accuracy"]
    tol = max(hi.primal, hi.dual, hi.gap)
    opts = dict(test_set.solver_settings["high_accuracy"]["highs"])
    opts["qp_regularization_value"] = 1e-12
    problems = list(test_set)
    ok = sum(_kkt_ok(qpsolvers.solve_problem(p, "highs", **opts), tol) for p in problems)
    active = pd.read_parquet(set_path, columns=["name", "active"]).set_index("name")["active"]
    tip = [p for p in problems if "tip_over" in active[p.name]]
    lines = [f"HiGHS at high accuracy with `qp_regularization_value = 1e-12`: {ok} of "
             f"{len(problems)} problems ({100.0 * ok / len(problems):.1f} %).", "",
             f"proxqp on the {len(tip)} problems with an active tip-over row, each solved "
             f"{repeats} times in one process:", "",
             "| settings | solves | not found | statuses of the failures |", "|---|---:|---:|---|"]
    for settings in ("default", "high_accuracy"):
        o = test_set.solver_settings[settings]["proxqp"]
        fails: dict[str, int] = {}
        for p in tip:
            for _ in range(repeats):
                sol = qpsolvers.solve_problem(p, "proxqp", **o)
                if not sol.found:
                    info = sol.extras.get("info")
                    key = str(getattr(getattr(info, "status", None), "name", "unknown"))
                    fails[key] = fails.get(key, 0) + 1
        st = ", ".join(f"{k} {v}" for k, v in sorted(fails.items())) or "-"
        lines.append(f"| {settings} | {len(tip) * repeats} | {sum(fails.values())} | {st} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None,
                    help="results directory (default benchmarks/results/qpbench)")
    ap.add_argument("--solver", default=None, help="only this solver")
    ap.add_argument("--settings", default=None, help="only these settings")
    ap.add_argument("--author", default="hybrid_qp")
    ap.add_argument("--repeats", type=int, default=20,
                    help="proxqp re-solves per tip-over problem (the false-infeasible check)")
    ap.add_argument("--results-md", type=Path, default=None,
                    help="also splice the summary into this Markdown file (its "
                         "<!-- bench:qpbench:start/end --> block)")
    ap.add_argument("--set", type=Path, default=None,
                    help="another Parquet set of the same layout (default: the committed one)")
    args = ap.parse_args(argv)

    from hybrid_qp_set import PARQUET, HybridQpSet
    from qpbenchmark.report import Report
    from qpbenchmark.results import Results
    from qpbenchmark.run import run
    from qpsolvers.warnings import SparseConversionWarning

    set_path = args.set or PARQUET
    warnings.filterwarnings("ignore", category=SparseConversionWarning)  # dense by design
    test_set = HybridQpSet(set_path)
    out: Path = args.out or ROOT / "benchmarks" / "results" / "qpbench"
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="qpbench_run_") as tmp:
        csv = Path(tmp) / "hybrid_qp_set.csv"
        results = Results(csv, test_set)
        run(test_set, results, only_settings=args.settings, only_solver=args.solver,
            rerun=True)
        results.write()
        md = Path(tmp) / "hybrid_qp_set.md"
        Report(args.author, results).write(str(md))
        text = md.read_text(encoding="utf-8")
        write_text_atomic(out / "hybrid_qp_set.md", text)
        write_atomic(out / "hybrid_qp_set.csv",
                     lambda p: p.write_bytes(csv.read_bytes()), suffix=".csv")
        df = results.df
    solvers = sorted(set(df["solver"]))
    body = (summary(df, test_set, set_path) + "\n" + agreement(test_set, solvers, set_path)
            + "\n" + checks(test_set, set_path, args.repeats))
    cmd = "python benchmarks/qpbench_run.py" + "".join(
        f" --{k} {v}" for k, v in (("out", args.out), ("set", args.set),
                                   ("solver", args.solver), ("settings", args.settings)) if v)
    if args.results_md:
        cmd += f" --results-md {args.results_md}"
    machine = (f"Machine: {platform.platform()}; {os.cpu_count()} cores; qpbenchmark "
               f"{version('qpbenchmark')}, qpsolvers {version('qpsolvers')}; solver versions "
               f"in {'its ' if args.out else 'benchmarks/results/qpbench/'}hybrid_qp_set.md.")
    text = f"Command: `{cmd}`\n\n{machine}\n\n{body}"
    write_text_atomic(out / "summary.md", text)
    if args.results_md:
        from hybrid_qp.bench.report import splice_results_md

        splice_results_md(args.results_md, "qpbench",
                          "qpbenchmark on the curated set (benchmarks/qpbench/)", text)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
