"""benchmarks/qpbench_set.py: the certification of reference solutions, the curation, and the
committed set (benchmarks/qpbench/hybrid_qp_set.parquet) read back through qpbenchmark.

Reference for the KKT check: the residuals are recomputed here from the QP data with numpy
(stationarity ``P x + q + A'y + G'z + z_box``, feasibility, sign and complementarity of the
multipliers), independently of qpsolvers' ``Solution`` methods the script certifies with.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from bench_scripts import BENCH, bench_module
from control_problems import PHASES, random_problem, silo4_partitions

from hybrid_qp.control import load_formulation, make_controller
from hybrid_qp.control.base import ControlProblem
from hybrid_qp.partition import PartitionedSystem

CERT = 1e-9


@pytest.fixture(scope="module")
def qs():
    return bench_module("qpbench_set")


def _kkt(P, q, G, h, A, b, lb, ub, x, y, z, z_box) -> float:
    """Largest KKT violation of ``(x, y, z, z_box)`` (qpsolvers' sign convention)."""
    r = P @ x + q + A.T @ y + z_box + (G.T @ z if G is not None else 0.0)
    out = [np.max(np.abs(r)), np.max(np.abs(A @ x - b)),
           np.max(np.maximum(lb - x, 0)), np.max(np.maximum(x - ub, 0))]
    zl, zu = np.minimum(z_box, 0), np.maximum(z_box, 0)
    fin_l, fin_u = np.isfinite(lb), np.isfinite(ub)
    out += [np.max(np.abs(zl[fin_l] * (x - lb)[fin_l]), initial=0),
            np.max(np.abs(zu[fin_u] * (ub - x)[fin_u]), initial=0),
            np.max(np.abs(zl[~fin_l]), initial=0), np.max(np.abs(zu[~fin_u]), initial=0)]
    if G is not None:
        out += [np.max(np.maximum(G @ x - h, 0)), np.max(np.maximum(-z, 0)),
                np.max(np.abs(z * (G @ x - h)))]
    return float(max(out))


def _tip_problem(m, parts):
    """Walking, leg1 swinging, CoM on the diagonal, body pushed outwards (tip-over active)."""
    part = parts.get("walking", "leg1")
    q = m.q0.copy()
    sys_ = PartitionedSystem.build(m, part, q, np.eye(3))
    Y = part.vector({"body.x": 0.05, "body.y": 0.05}, "Y")
    return ControlProblem(sys_, Y, np.zeros_like(Y), q, np.eye(3), [1, 2, 3], 0.01)


def test_reference_solutions_are_certified(silo4_model, qs):
    parts = silo4_partitions(silo4_model)
    rng = np.random.default_rng(4)
    ctrl = make_controller(silo4_model, load_formulation("qp_qpsolvers_daqp"))
    pbs = [random_problem(silo4_model, parts, rng, *PHASES[k]) for k in (0, 2, 5)]
    pbs.append(_tip_problem(silo4_model, parts))
    tip_active = False
    for pb in pbs:
        p = ctrl.build(pb)[0].problem
        name, sol, (rp, rd, gap) = qs.certify(p)
        assert max(rp, rd, gap) < CERT, (name, rp, rd, gap)
        assert _kkt(p.P, p.q, p.G, p.h, p.A, p.b, p.lb, p.ub, sol.x, sol.y, sol.z,
                    sol.z_box) < 1e-8
        if p.G is not None:
            np.testing.assert_allclose(np.linalg.norm(p.G, axis=1), 1.0, atol=1e-12)
            tip_active |= bool(np.any(p.G @ sol.x - p.h > -1e-7))
    assert tip_active  # the tip problem's row is active at the reference


def test_curate_keeps_the_first_step_of_each_pattern_balanced(qs):
    def rec(source, step, mode, active, slack=0.0, found=True):
        return qs.Recorded(source, "s", "f", step, step * 0.01, mode, "p", None, "daqp", found,
                           "solved", active, slack)

    steps = [rec(0, 1, "rolling", []), rec(0, 2, "rolling", []),
             rec(0, 3, "rolling", ["tip_over:edge1"]), rec(0, 4, "rolling", [], slack=1e-3),
             rec(1, 1, "walking", []), rec(1, 5, "walking", [], found=False)]
    kept = qs.curate(steps, 2, 50)
    assert [(r.source, r.step) for r in kept] == [(0, 1), (0, 3), (0, 4), (1, 1), (1, 5)]
    few = qs.curate(steps, 2, 2)  # round robin over the sources, richest pattern first
    assert sorted((r.source, r.step) for r in few) == [(0, 3), (1, 5)]


def test_committed_set_is_certified_named_and_scaled():
    pd = pytest.importorskip("pandas")
    pytest.importorskip("qpbenchmark")
    path = BENCH / "qpbench" / "hybrid_qp_set.parquet"
    df = pd.read_parquet(path)
    assert 20 <= len(df) <= 50 and df["name"].is_unique
    HybridQpSet = bench_module("hybrid_qp_set", BENCH / "qpbench").HybridQpSet
    problems = {p.name: p for p in HybridQpSet()}
    assert set(problems) == set(df["name"])
    assert {"rolling", "walking"} <= set(df["mode"])
    assert len(set(df["scenario"])) >= 3 and len(set(df["formulation"])) >= 2
    assert any("tip_over" in a for a in df["active"]) and all(df["commit"].str.len() >= 40)
    for row in df.itertuples():
        p = problems[row.name]
        assert max(row.ref_primal, row.ref_dual, row.ref_gap) < CERT
        assert isinstance(json.loads(row.active), list)
        assert _kkt(p.P, p.q, p.G, p.h, p.A, p.b, p.lb, p.ub, row.x_ref, row.y_ref,
                    row.z_ref, row.z_box_ref) < 1e-8, row.name
        if p.G is not None:
            np.testing.assert_allclose(np.linalg.norm(p.G, axis=1), 1.0, atol=1e-12)
