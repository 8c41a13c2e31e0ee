"""The QP's scaling (hybrid_qp/control/qp.py, "Scaling"): unit inequality rows, a slack cost
whose unconstrained minimum is at ``-s_ref``, and what it buys: daqp's equality residual at
round-off.

References: the row norms and the slack's unconstrained minimum ``-c_i / H_ii`` are read off
the built numeric QP (numpy, not the CasADi expressions that made it); the residual is
``max |A x - b|`` of daqp's solution called through qpsolvers directly.

The contrast case ``slack_scale = 1e7`` is the former fixed ``eps = 1e-4`` (``rho / eps`` with
``rho = 1e3``): measured on these 18 problems 9.9e-9, against 4.6e-15 with ``s_ref = 1``
(issue 15 measured ~5e-9 on short_bump's exported QPs). The thresholds 1e-12 and 1e-10 sit
three decades from either.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import qpsolvers
from control_problems import PHASES, random_problem, silo4_partitions

from hybrid_qp.control import load_formulation, make_controller


@pytest.fixture(scope="module")
def problems(silo4_model):
    parts = silo4_partitions(silo4_model)
    rng = np.random.default_rng(0)
    return [random_problem(silo4_model, parts, rng, mode, phase)
            for mode, phase in PHASES for _ in range(3)]


def _built(model, slack_scale: float, problems):
    cfg = load_formulation("qp_qpsolvers_daqp")
    cfg = dataclasses.replace(cfg, qp=dataclasses.replace(cfg.qp, slack_scale=slack_scale))
    ctrl = make_controller(model, cfg)
    return cfg, [ctrl.build(pb)[0] for pb in problems]


def test_inequality_rows_are_unit_and_slack_minimum_is_minus_s_ref(silo4_model, problems):
    cfg, built = _built(silo4_model, 0.5, problems)
    rho = cfg.qp.slack_weight
    n_rows = 0
    for b in built:
        p = b.problem
        if p.G is not None:
            np.testing.assert_allclose(np.linalg.norm(p.G, axis=1), 1.0, rtol=0, atol=1e-12)
            n_rows += p.G.shape[0]
        s = slice(b.n_X, b.n_X + 2 * b.n_s)
        assert b.n_s > 0
        np.testing.assert_allclose(p.q[s], rho, rtol=1e-15)
        np.testing.assert_allclose(np.diag(p.P)[s], rho / 0.5, rtol=1e-15)
        np.testing.assert_allclose(-p.q[s] / np.diag(p.P)[s], -0.5, rtol=1e-15)
    assert n_rows >= 3 * 12  # the walking phases' tip-over rows were checked


@pytest.mark.parametrize(("slack_scale", "bound"), [(1.0, 1e-12), (1e7, None)])
def test_daqp_equality_residual_at_round_off(silo4_model, problems, slack_scale, bound):
    _, built = _built(silo4_model, slack_scale, problems)
    worst = 0.0
    for b in built:
        p = b.problem
        x = qpsolvers.solve_qp(p.P, p.q, p.G, p.h, p.A, p.b, p.lb, p.ub, solver="daqp")
        assert x is not None
        worst = max(worst, float(np.max(np.abs(p.A @ x - p.b))))
    if bound is not None:
        assert worst < bound, worst
    else:  # the former scaling: rounding at the slacks' -1e7 minimum shows
        assert worst > 1e-10, worst
