"""The condensed QP (hybrid_qp.control.solvers.condensed, ``[solver] condense = true``).

The null-space basis and particular solution from the SX Householder QR are checked against
numpy (orthonormality, ``A_eq Z = 0``, ``w_p = pinv(A_eq) b``); the condensed step against the
direct daqp step on the full QP (qp_direct_daqp_generated) at random states of every
mode/phase: same X to 1e-8, same status, fallback, active rows, slack and eq_residual; a
rank-deficient step and an injected fault take the same way as the direct path's.
"""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest
from control_problems import PHASES, random_problem

from hybrid_qp.control import load_formulation, make_controller
from hybrid_qp.control.base import ControlProblem
from hybrid_qp.control.formulation import parse_formulation
from hybrid_qp.control.solvers.condensed import NO_BOUND, condense_sx
from hybrid_qp.exceptions import FormulationError
from hybrid_qp.partition import PartitionedSystem
from hybrid_qp.sim.runner import resolve_partitions

X_TOL = 1e-8


def _condense_numeric(H, c, A, b, G, h, lb, ub):
    syms = [ca.SX.sym(f"a{k}", *np.atleast_2d(x.T).T.shape)
            for k, x in enumerate((H, c, A, b, G, h, lb, ub))]
    outs, ratio = condense_sx(*syms)
    fn = ca.Function("cond", syms, outs + [ratio])
    return [np.array(v) for v in fn(H, c, A, b, G, h, lb, ub)]


@pytest.mark.parametrize("seed", range(5))
def test_householder_basis_against_numpy(seed):
    rng = np.random.default_rng(seed)
    n, ne, ni = 11, 5, 4
    M = rng.normal(size=(n, n))
    H, c = M @ M.T + np.eye(n), rng.normal(size=n)
    A, b = rng.normal(size=(ne, n)), rng.normal(size=ne)
    G, h = rng.normal(size=(ni, n)), rng.normal(size=ni)
    lb = np.where(rng.random(n) < 0.3, -np.inf, -1.0)
    ub = np.full(n, 2.0)
    Hr, fr, Art, up, lo, wp, Z, ratio = _condense_numeric(H, c, A, b, G, h, lb, ub)
    wp = wp[:, 0]
    assert Z.shape == (n, n - ne)
    assert np.abs(Z.T @ Z - np.eye(n - ne)).max() < 1e-13
    assert np.abs(A @ Z).max() < 1e-13
    assert np.abs(wp - np.linalg.pinv(A) @ b).max() < 1e-13
    assert np.abs(Hr - Z.T @ H @ Z).max() < 1e-12
    assert np.abs(fr[:, 0] - Z.T @ (H @ wp + c)).max() < 1e-12
    assert np.abs(Art.T - np.vstack([Z, G @ Z])).max() < 1e-13
    want_lo = np.concatenate([np.maximum(lb - wp, -NO_BOUND), np.full(ni, -NO_BOUND)])
    assert np.array_equal(lo[:, 0] == -NO_BOUND, want_lo == -NO_BOUND)
    assert np.abs(lo[:, 0] - want_lo)[want_lo > -NO_BOUND].max() < 1e-13
    assert np.abs(up[:, 0] - np.concatenate([ub - wp, h - G @ wp])).max() < 1e-13
    s = np.linalg.svd(A, compute_uv=False)
    assert 0.0 < ratio[0, 0] <= 1.0 and ratio[0, 0] >= s[-1] / s[0] / 10  # a rank measure


@pytest.mark.parametrize("seed", range(3))
def test_slack_pairs_basis_against_numpy(seed):
    """With (s+, s-) pairs (A_eq's s- columns = -its s+ columns) the basis is still an
    orthonormal basis of the null space and w_p the minimum-norm solution."""
    rng = np.random.default_rng(seed)
    n_x, p, ne = 7, 4, 8
    A_x, B = rng.normal(size=(ne, n_x)), rng.normal(size=(ne, p))
    A = np.hstack([A_x, -B, B])
    n = n_x + 2 * p
    b = rng.normal(size=ne)
    syms = [ca.SX.sym(f"a{k}", *s) for k, s in enumerate(
        [(n, n), (n, 1), (ne, n), (ne, 1), (0, n), (0, 1), (n, 1), (n, 1)])]
    outs, ratio = condense_sx(*syms, pairs=p)
    fn = ca.Function("cond", syms, outs + [ratio])
    res = [np.array(v) for v in fn(np.eye(n), np.zeros(n), A, b, np.zeros((0, n)),
                                   np.zeros(0), -np.ones(n), np.ones(n))]
    Z, wp = res[6], res[5][:, 0]
    assert Z.shape == (n, n - ne)
    assert np.abs(Z.T @ Z - np.eye(n - ne)).max() < 1e-13
    assert np.abs(A @ Z).max() < 1e-13
    assert np.abs(wp - np.linalg.pinv(A) @ b).max() < 1e-12
    assert 0.0 < res[7][0, 0] <= 1.0


def test_rank_deficient_rows_report_a_small_ratio():
    rng = np.random.default_rng(3)
    n = 8
    A = rng.normal(size=(3, n))
    A[2] = A[0] + A[1]  # rank 2
    out = _condense_numeric(np.eye(n), np.zeros(n), A, np.zeros(3), np.zeros((0, n)),
                            np.zeros(0), -np.ones(n), np.ones(n))
    assert out[-1][0, 0] ** 2 < 1e-8


def _pair(model):
    cfg_d = load_formulation("qp_direct_daqp_generated")
    cfg_c = load_formulation("qp_condensed_daqp_generated")
    assert cfg_c.condense and not cfg_d.condense
    assert dataclasses.replace(cfg_c, condense=False, name=cfg_d.name,
                               source=cfg_d.source) == cfg_d
    return cfg_d, make_controller(model, cfg_d), make_controller(model, cfg_c)


def _same_step(a, b):
    assert (a.status, a.fallback, a.solver) == (b.status, b.fallback, b.solver)
    X_a = np.concatenate([a.x_act, a.x_unk])
    X_b = np.concatenate([b.x_act, b.x_unk])
    assert np.max(np.abs(X_a - X_b)) < X_TOL
    assert np.max(np.abs(a.qj_dot - b.qj_dot)) < X_TOL
    assert a.active == b.active
    assert abs(a.extras["slack_max"] - b.extras["slack_max"]) < X_TOL
    assert a.extras["solver_status"] == b.extras["solver_status"]
    # eq_residual is |A X - b| on (10) without the slack: equal, not small, when slack acts
    assert abs(a.eq_residual - b.eq_residual) < X_TOL


def test_condensed_steps_equal_direct_every_phase(silo4_model):
    """Random states of every mode/phase, a sequence per phase (warm starts): the condensed
    step is the direct step."""
    cfg, direct, cond = _pair(silo4_model)
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    rng = np.random.default_rng(21)
    n_condensed = 0
    for mode, phase in PHASES:
        for _ in range(6):
            pb = random_problem(silo4_model, parts, rng, mode, phase)
            q = cond.generated_qp(pb)
            assert q is not None and q.condensed is not None, (mode, phase)
            n_condensed += 1
            a, b = direct.step(pb), cond.step(pb)
            assert a.status == "solved", (mode, phase, a.status)
            _same_step(a, b)
    assert n_condensed == 6 * len(PHASES)


def test_active_rows_slack_and_infeasible_steps(silo4_model):
    """Steps on their rows and slacks (rate 0.05), and infeasible ones (rate 0.5: the known
    rates are not slacked): still the direct step, the same failure and fallback."""
    cfg, direct, cond = _pair(silo4_model)
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    rng = np.random.default_rng(5)
    seen_active = seen_slack = seen_failed = 0
    for rate in (0.05, 0.5):
        for mode, phase in PHASES:
            for _ in range(3):
                pb = random_problem(silo4_model, parts, rng, mode, phase, rate=rate)
                a, b = direct.step(pb), cond.step(pb)
                _same_step(a, b)
                seen_active += bool(a.active)
                seen_slack += a.extras["slack_max"] > 1e-6
                seen_failed += a.status.startswith("failed:") and a.fallback == "pinv"
    assert seen_active and seen_slack and seen_failed  # the cases were exercised


def test_rank_deficient_step_takes_the_svd_path(silo4_model):
    """At the wrist gimbal lock the compiled step hands back (pinv fallback path), as the
    direct formulation does."""
    m = silo4_model
    q = m.q0.copy()
    for li in m.legs:
        q[li.joints[4]] = np.pi / 2 - 1e-9
    part = resolve_partitions("default", "silo4", m).get("walking", "leg1")
    sys = PartitionedSystem.build(m, part, q, np.eye(3))
    Y = np.random.default_rng(0).normal(size=part.n_d + part.n_k) * 0.05
    pb = ControlProblem(sys, Y, np.zeros_like(Y), q, np.eye(3), [1, 2, 3], 0.01)
    _, direct, cond = _pair(m)
    assert cond.generated_qp(pb) is None
    a, b = direct.step(pb), cond.step(pb)
    assert (a.status, a.fallback) == (b.status, b.fallback)
    assert np.max(np.abs(a.qj_dot - b.qj_dot)) < 1e-6


@pytest.mark.parametrize("kind", ["nan", "fail"])
def test_faults_take_the_formulations_fallback(silo4_model, kind):
    cfg, direct, cond = _pair(silo4_model)
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    pb = random_problem(silo4_model, parts, np.random.default_rng(2), "walking", "leg2")
    out = []
    for ctrl in (direct, cond):
        calls = []
        ctrl.set_fault(lambda calls=calls: calls.append(1) or kind)
        r = ctrl.step(pb)
        assert len(calls) == 1
        out.append(r)
    assert (out[0].status, out[0].fallback) == (out[1].status, out[1].fallback)
    assert out[1].fallback == "pinv" and out[1].status.startswith("failed:")
    assert np.max(np.abs(out[0].qj_dot - out[1].qj_dot)) < 1e-12


@pytest.mark.parametrize("changes", [{"engine": "pinocchio"},
                                     {"solver": {"name": "qpsolvers:daqp", "condense": True}},
                                     {"formulation": "pinv"}])
def test_condense_needs_generated_direct_daqp(changes):
    data = {"name": "x", "formulation": "qp", "engine": "generated",
            "solver": {"name": "direct:daqp", "condense": True}}
    data.update(changes)
    with pytest.raises(FormulationError, match="condense"):
        parse_formulation(data)
