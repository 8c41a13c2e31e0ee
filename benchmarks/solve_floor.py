"""The solve floor of the QP control step: what a backend needs for this project's QPs.

Records the QPs that ``qp_direct_daqp_generated`` builds on the steps of one closed-loop run
(``short_bump``; the compiled step's data, ``QPController.generated_qp``) and times, on the
same problems in one run:

* ``daqp (from scratch)``: ``daqp.solve`` as :mod:`hybrid_qp.control.solvers.direct_interface`
  calls it without a hot start (equalities as immutable active rows, the variable bounds as
  simple bounds), the previous solution of the same mode/phase as ``primal_start``;
* ``daqp (hot workspace)``: one ``daqp.Model`` per mode/phase, ``update`` with the step's
  data and ``solve`` from the previous step's active set, as ``direct:daqp`` solves a step
  whose warm start is its previous solution;
* ``daqp (condensed)``: the same QP with its equalities eliminated numerically (``w = w_p +
  Z xi``, ``Z`` an orthonormal null-space basis of the equality rows from a QR outside the
  timing), bounds turned into general rows; the distance of its solution from the direct
  one is reported;
* ``proxsuite dense (warm)``: ``proxsuite.proxqp.dense.QP`` built once per problem shape,
  then ``update`` + ``solve`` warm-started from the previous result (eps_abs 1e-9).

Only the backend call is timed (medians in microseconds). This is the floor under the
step-time targets of issue 12 (QP step <= 50 us): whatever the step does around it, it cannot
be faster than its solve.

Usage::

    python benchmarks/solve_floor.py [--duration 8] [--results-md benchmarks/RESULTS.md]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from step_time import machine, record_problems, splice  # noqa: E402

from hybrid_qp.control import load_formulation, make_controller  # noqa: E402
from hybrid_qp.control.base import ControlProblem  # noqa: E402
from hybrid_qp.control.qp import QPController  # noqa: E402
from hybrid_qp.control.solvers import QPProblem  # noqa: E402
from hybrid_qp.engine import make_engine  # noqa: E402

_INF = 1e30


def record_qps(duration: float) -> list[tuple[QPProblem, str]]:
    """The generated step's QPs on ``duration`` s of short_bump, with their mode/phase."""
    sim, rec = record_problems("short_bump", duration)
    ctrl = make_controller(sim.model, load_formulation("qp_direct_daqp_generated"))
    assert isinstance(ctrl, QPController)
    engine = make_engine(sim.model, "generated")
    out = []
    for r in rec:
        system = engine.system(r["part"], r["qj"], r["R"])
        pb = ControlProblem(system, r["Y"], r["E"], r["qj"], r["R"], r["contact"], r["dt"],
                            r["t"])
        q = ctrl.generated_qp(pb)
        if q is not None:
            out.append((q.problem, f"{r['part'].mode}/{r['part'].phase}"))
        ctrl.step(pb)
    return out


def _daqp_arrays(p: QPProblem) -> tuple[np.ndarray, ...]:
    m_in = p.n_ineq
    A = np.vstack([p.G, p.A]) if m_in else p.A
    bu = np.concatenate([p.ub, p.h if m_in else np.zeros(0), p.b])
    bl = np.concatenate([p.lb, np.full(m_in, -_INF), np.full(p.n_eq, -_INF)])
    sense = np.zeros(p.n + m_in + p.n_eq, dtype=np.intc)
    sense[p.n + m_in:] = 5
    return A, np.clip(bu, -_INF, _INF), np.clip(bl, -_INF, _INF), sense


def time_daqp(qps: list[tuple[QPProblem, str]]) -> tuple[list[float], list[np.ndarray]]:
    import daqp

    times, xs, warm = [], [], {}
    for p, key in qps:
        A, bu, bl, sense = _daqp_arrays(p)
        w = warm.get(key)
        t0 = time.perf_counter()
        x, _, flag, _ = daqp.solve(p.P, p.q, A, bu, bl, sense, primal_start=w)
        times.append(time.perf_counter() - t0)
        if flag <= 0:
            raise RuntimeError(f"daqp exit flag {flag}")
        xs.append(np.asarray(x))
        warm[key] = xs[-1]
    return times, xs


def time_daqp_hot(qps: list[tuple[QPProblem, str]], ref: list[np.ndarray]
                  ) -> tuple[list[float], float, float]:
    """``daqp.Model`` per mode/phase (module docstring): times, the largest distance from
    the solutions from scratch ``ref``, the mean iteration count."""
    import daqp

    times, worst, iters, models = [], 0.0, [], {}
    for (p, key), x_ref in zip(qps, ref):
        A, bu, bl, sense = _daqp_arrays(p)
        t0 = time.perf_counter()
        m = models.get(key)
        if m is None:
            m = models[key] = daqp.Model()
            m.setup(p.P, p.q, A, bu, bl, sense.copy())
        else:
            m.update(H=p.P, f=p.q, A=A, bupper=bu, blower=bl)
        x, _, flag, info = m.solve()
        times.append(time.perf_counter() - t0)
        if flag <= 0:
            raise RuntimeError(f"daqp (hot) exit flag {flag}")
        worst = max(worst, float(np.max(np.abs(np.asarray(x) - x_ref))))
        iters.append(info["iterations"])
    return times, worst, float(np.mean(iters))


def time_condensed(qps: list[tuple[QPProblem, str]], ref: list[np.ndarray]
                   ) -> tuple[list[float], float, tuple[int, int]]:
    import daqp

    times, worst, shape = [], 0.0, (0, 0)
    for (p, _), x_ref in zip(qps, ref):
        Q, R = np.linalg.qr(p.A.T, mode="complete")
        r = p.A.shape[0]
        Z = Q[:, r:]
        w_p = Q[:, :r] @ np.linalg.solve(R[:r, :r].T, p.b)
        H = Z.T @ p.P @ Z
        c = Z.T @ (p.P @ w_p + p.q)
        fin = np.isfinite(p.lb) | np.isfinite(p.ub)
        G = np.vstack([p.G @ Z, Z[fin]]) if p.n_ineq else Z[fin]
        hu = np.concatenate([p.h - p.G @ w_p if p.n_ineq else np.zeros(0),
                             np.clip(p.ub[fin], -_INF, _INF) - w_p[fin]])
        hl = np.concatenate([np.full(p.n_ineq, -_INF), np.clip(p.lb[fin], -_INF, _INF)
                             - w_p[fin]])
        sense = np.zeros(G.shape[0], dtype=np.intc)
        t0 = time.perf_counter()
        xi, _, flag, _ = daqp.solve(H, c, G, hu, hl, sense)
        times.append(time.perf_counter() - t0)
        if flag <= 0:
            raise RuntimeError(f"daqp (condensed) exit flag {flag}")
        worst = max(worst, float(np.max(np.abs(w_p + Z @ np.asarray(xi) - x_ref))))
        shape = (H.shape[0], G.shape[0])
    return times, worst, shape


def time_proxsuite(qps: list[tuple[QPProblem, str]]) -> tuple[list[float], float]:
    import proxsuite

    times, iters, solvers = [], [], {}
    for p, _ in qps:
        lb = np.where(np.isfinite(p.lb), p.lb, -1e20)
        ub = np.where(np.isfinite(p.ub), p.ub, 1e20)
        lo = np.full(p.n_ineq, -1e20)
        key = (p.n, p.n_eq, p.n_ineq)
        t0 = time.perf_counter()
        qp = solvers.get(key)
        if qp is None:
            qp = proxsuite.proxqp.dense.QP(p.n, p.n_eq, p.n_ineq, True)
            qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = 1e-9, 0.0, False
            qp.init(p.P, p.q, p.A, p.b, p.G, lo, p.h, lb, ub)
            solvers[key] = qp
        else:
            qp.settings.initial_guess = \
                proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.update(p.P, p.q, p.A, p.b, p.G, lo, p.h, lb, ub, update_preconditioner=False)
        qp.solve()
        times.append(time.perf_counter() - t0)
        iters.append(qp.results.info.iter)
    return times, float(np.mean(iters))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=8.0)
    ap.add_argument("--results-md", default=None)
    args = ap.parse_args(argv)
    qps = record_qps(args.duration)
    t_d, xs = time_daqp(qps)
    t_h, worst_h, it_h = time_daqp_hot(qps, xs)
    t_c, worst, shape = time_condensed(qps, xs)
    t_p, it_p = time_proxsuite(qps)
    t_d2, _ = time_daqp(qps)  # again, after the others: the machine's drift within the run
    p0 = qps[0][0]
    med = lambda t: float(np.median(t) * 1e6)  # noqa: E731
    command = "python benchmarks/solve_floor.py " + " ".join(argv if argv is not None
                                                             else sys.argv[1:])
    md = "\n".join([
        f"Command: `{command}`  ", f"Machine: {machine()}  ",
        f"{len(qps)} QPs of `qp_direct_daqp_generated` on `short_bump` ({args.duration:g} s; "
        f"{p0.n} variables, {p0.n_eq} equalities, {p0.n_ineq} tip-over rows, bounds); only "
        "the backend call timed, medians in one run.", "",
        "| backend call | median [us] | note |", "|---|---:|---|",
        f"| daqp (from scratch), first pass | {med(t_d):.1f} | `daqp.solve`, warm primal "
        "start (as `direct:daqp` without a hot start) |",
        f"| daqp (hot workspace) | {med(t_h):.1f} | `daqp.Model` per mode/phase, `update` + "
        f"`solve` (as `direct:daqp`); {it_h:.2f} iterations on average; max distance from "
        f"the solutions from scratch {worst_h:.1e} |",
        f"| daqp (condensed) | {med(t_c):.1f} | equalities eliminated ({shape[0]} variables, "
        f"{shape[1]} rows); max distance from the direct solution {worst:.1e} |",
        f"| proxsuite dense (warm) | {med(t_p):.1f} | built once per shape, update + warm "
        f"start; {it_p:.1f} iterations on average |",
        f"| daqp (from scratch), second pass | {med(t_d2):.1f} | the same calls again, last |"])
    print(md)
    if args.results_md:
        splice(Path(args.results_md), "solve_floor", md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
