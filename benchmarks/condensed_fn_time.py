"""Evaluation time of the compiled QP step function, full vs condensed, at random states.

For each of ``qp_direct_daqp_generated`` and ``qp_condensed_daqp_generated``: the compiled
function of one mode/phase (built or loaded from the compile cache), evaluated at random
states of that phase (``tests/control_problems.random_problem``); prints the median of the
evaluations, and the SX instruction count of ``condense_sx`` alone on symbolic dense data of
the short_bump walking shape (35 variables, 24 equalities, 4 rows, 9 slack pairs).

Usage::

    python benchmarks/condensed_fn_time.py [--mode rolling --phase rolling] [--n 2000]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from control_problems import random_problem  # noqa: E402

from hybrid_qp.control import load_formulation, make_controller  # noqa: E402
from hybrid_qp.control.solvers.condensed import condense_sx  # noqa: E402
from hybrid_qp.robot.description import load_description  # noqa: E402
from hybrid_qp.robot.model import KinematicsModel  # noqa: E402
from hybrid_qp.sim.runner import resolve_partitions  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", default="rolling")
    ap.add_argument("--phase", default="rolling")
    ap.add_argument("--n", type=int, default=2000)
    a = ap.parse_args(argv)
    m = KinematicsModel(load_description("silo4"))
    for name in ("qp_direct_daqp_generated", "qp_condensed_daqp_generated"):
        cfg = load_formulation(name)
        ctrl = make_controller(m, cfg)
        parts = resolve_partitions(cfg.partitions, "silo4", m)
        rng = np.random.default_rng(0)
        pb = random_problem(m, parts, rng, a.mode, a.phase)
        g = ctrl._generated_step(pb)
        Y = pb.Y_rate + cfg.kappa * pb.E
        g(pb.qj, pb.R_world_B, Y, g.dt_input(pb.dt))  # build / load
        fn = g.function(g.order)
        ts = []
        for _ in range(a.n):
            t0 = time.perf_counter()
            fn(pb.qj, pb.R_world_B, Y, g.dt_input(pb.dt))
            ts.append(time.perf_counter() - t0)
        print(f"{name}: {a.mode}/{a.phase} function call median {statistics.median(ts) * 1e6:.1f}"
              f" us over {a.n}; outputs {fn.fn.n_out()}")
    n, ne, ni = 35, 24, 4
    sx = [ca.SX.sym(k, *shape) for k, shape in (("H", (n, n)), ("c", (n, 1)), ("A", (ne, n)),
                                                 ("b", (ne, 1)), ("G", (ni, n)), ("h", (ni, 1)),
                                                 ("lb", (n, 1)), ("ub", (n, 1)))]
    outs, ratio = condense_sx(*sx, pairs=9)
    print("condense_sx SX instructions (dense 35 x 24 x 4, 9 pairs):",
          ca.Function("condense", sx, [*outs, ratio]).n_instructions())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
