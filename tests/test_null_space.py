"""The null-space step X0 (hybrid_qp/control/null_space.py) and where it acts: tip_walk."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from bench_scripts import BENCH, bench_module
from control_problems import random_problem

from hybrid_qp.control import load_formulation, make_controller
from hybrid_qp.control.null_space import null_space_step
from hybrid_qp.control.objective import evaluate_objective
from hybrid_qp.control.pinv import pinv
from hybrid_qp.experiment import run_experiment
from hybrid_qp.partition import load_partitions, partitions_path
from hybrid_qp.sim.scenario import load_scenario

TIP_PHASES = [("walking", "leg1"), ("walking", "leg3"), ("walking", "none")]


@pytest.fixture(scope="module")
def tip_parts(silo4_model):
    p = partitions_path("silo4")
    return load_partitions(p.with_name("silo4.tipover.partitions.toml"), silo4_model)


def _step(model, pb, kind, k_to=1.0, gain=1.0, target=0.9, max_rate=1e6):
    obj = evaluate_objective(model, pb, k_to, np.eye(pb.system.part.n_a))
    A = pb.system.A
    return obj, null_space_step(obj, A, pinv(A)[0], pb.system.part.n_a,
                                np.asarray(pb.system.part.X), kind=kind, gain=gain, k_to=k_to,
                                margin_target=target, max_rate=max_rate)


@pytest.mark.parametrize("mode, phase", TIP_PHASES)
def test_margin_rate_step_raises_the_critical_edge_at_the_stated_rate(silo4_model, tip_parts,
                                                                      mode, phase):
    """To first order d lambda_c / dt = k_to k (target - lambda_c) from the tip-over part,
    which lies in the null space of A (the rate rows D_z are checked against finite
    differences in test_stability.py)."""
    rng = np.random.default_rng(5)
    for k_to, gain in ((1.0, 1.0), (0.3, 2.0), (3.0, 0.5)):
        pb = random_problem(silo4_model, tip_parts, rng, mode, phase, spread=0.2)
        obj, ns = _step(silo4_model, pb, "margin_rate", k_to, gain)
        _, ns_off = _step(silo4_model, pb, "margin_rate", 0.0, gain)
        X_to = ns.X0 - ns_off.X0              # the tip-over part alone
        deficit = 0.9 - obj.margin
        assert deficit > 0
        np.testing.assert_allclose(pb.system.A @ X_to, 0.0, atol=1e-10)
        assert ns.tip_rate == pytest.approx(k_to * gain * deficit, rel=1e-9)
        D_c = obj.D_z[int(np.argmin(obj.lambdas)), np.asarray(pb.system.part.X)]
        assert float(D_c @ X_to) == pytest.approx(k_to * gain * deficit, rel=1e-9)
        assert ns.tip_norm == pytest.approx(np.linalg.norm(X_to), rel=1e-12)


def test_margin_rate_step_is_capped_and_silent_without_a_deficit(silo4_model, tip_parts):
    pb = random_problem(silo4_model, tip_parts, np.random.default_rng(6), "walking", "leg2",
                        spread=0.2)
    _, capped = _step(silo4_model, pb, "margin_rate", 10.0, 3.0, max_rate=0.05)
    _, off = _step(silo4_model, pb, "margin_rate", 0.0, 3.0)
    assert np.max(np.abs(capped.X0 - off.X0)) == pytest.approx(0.05, rel=1e-12)
    _, none = _step(silo4_model, pb, "margin_rate", 1.0, 3.0, target=0.0)  # margin > 0
    assert none.tip_rate == 0.0 and none.tip_norm == 0.0
    np.testing.assert_array_equal(none.X0, off.X0)


def test_gradient_step_is_the_papers(silo4_model, tip_parts):
    """``"gradient"``: X0 = -k (df/dX_act, 0) (eq. 13)."""
    pb = random_problem(silo4_model, tip_parts, np.random.default_rng(7), "walking", "leg4")
    obj, ns = _step(silo4_model, pb, "gradient", 1.0, 2.0)
    n_a = pb.system.part.n_a
    np.testing.assert_allclose(ns.X0[:n_a], -2.0 * obj.grad_act, atol=0)
    assert not np.any(ns.X0[n_a:]) and np.isnan(ns.tip_norm)


def test_tipover_partitions_leave_the_body_shift_to_the_null_space(silo4_model, tip_parts):
    """Null space 3 in walking (body x, y, z with the legs), 1 with the default sets."""
    for mode, phase in TIP_PHASES:
        pb = random_problem(silo4_model, tip_parts, np.random.default_rng(8), mode, phase,
                            spread=0.1)
        A = pb.system.A
        assert A.shape[1] - np.linalg.matrix_rank(A) == 3
        assert {"body.x", "body.y"} <= set(pb.system.part.names_of(pb.system.part.unk))


# ---------------------------------------------------------------- where it matters: tip_walk
@pytest.fixture(scope="module")
def tip_runs(tmp_path_factory):
    """tip_walk, 6 s (the first swings), with the optimisation off and on, pinv and QP."""
    out = tmp_path_factory.mktemp("tip")
    sc = dataclasses.replace(load_scenario("tip_walk"), duration=6.0)
    runs = {}
    for name in ("pinv_tipover", "qp_tipover_daqp"):
        cfg = load_formulation(name)
        for k_to in (0.0, 1.0):
            runs[(name, k_to)] = run_experiment(sc, dataclasses.replace(cfg, k_to=k_to),
                                                out / f"{name}-{k_to:g}", progress=False)
    return runs


def test_without_the_optimisation_pinv_tips_and_with_it_stays_above_lambda_min(tip_runs):
    off = tip_runs[("pinv_tipover", 0.0)].metrics
    on = tip_runs[("pinv_tipover", 1.0)].metrics
    assert off["min_margin"] < 0.0 and off["tip_over_events"] > 0
    assert "tip_over_events" in off["violations"]
    assert on["min_margin"] > 0.02 and on["tip_over_events"] == 0
    assert on["min_margin"] - off["min_margin"] >= 0.02
    assert on["status"] == "completed"
    # the tip-over part of the null-space step acts
    assert on["null_space_tip_norm_max"] > 0.05 and off["null_space_tip_norm_max"] == 0.0


def test_qp_with_tip_over_rows_stays_above_lambda_min(tip_runs):
    on = tip_runs[("qp_tipover_daqp", 1.0)].metrics
    assert on["status"] == "completed" and on["min_margin"] > 0.02
    # the rows alone (k_to = 0) hold the margin near lambda_min (linearised, recovering at
    # tip_recovery), where the pinv law without the optimisation tips
    rows_only = tip_runs[("qp_tipover_daqp", 0.0)].metrics
    assert rows_only["min_margin"] > 0.015 and rows_only["tip_over_events"] == 0


@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_shipped_formulations_keep_the_papers_step(formulation):
    cfg = load_formulation(formulation)
    assert cfg.null_space_step == "gradient" and cfg.partitions == "default"


def test_the_qp_logs_the_null_space_step(silo4_model, tip_parts):
    ctrl = make_controller(silo4_model, load_formulation("qp_tipover_daqp"))
    pb = random_problem(silo4_model, tip_parts, np.random.default_rng(9), "walking", "leg1",
                        spread=0.1)
    r = ctrl.step(pb)
    assert r.status == "solved" and r.extras["null_space_norm"] > 0
    assert np.isfinite(r.extras["null_space_tip_norm"])


def test_ablation_formulations_are_the_base_files_with_k_to_and_the_gain_varied():
    """benchmarks/ablation/ (make_tip_ablation.py) is up to date, each file loads as its base
    with only name, k_to, null_space and step changed, and bench_tip runs every one."""

    from hybrid_qp.bench.config import load_bench

    mk = bench_module("make_tip_ablation")
    assert mk.main(["--check"]) == 0
    names = []
    for base in mk.BASES:
        ref = load_formulation(base)
        for k_to, k_ns, step in mk.variants():
            name = mk.variant_name(base, k_to, k_ns, step)
            cfg = load_formulation(BENCH / "ablation" / f"{name}.toml")
            assert (cfg.name, cfg.k_to, cfg.null_space_gain, cfg.null_space_step) == (
                name, k_to, k_ns, step)
            same = dataclasses.replace(cfg, name=ref.name, k_to=ref.k_to, source=ref.source,
                                       null_space_gain=ref.null_space_gain,
                                       null_space_step=ref.null_space_step)
            assert same == ref
            names.append(name)
    assert {0.0, 0.3, 1.0, 3.0, 10.0} <= {v[0] for v in mk.variants()}
    for bench in ("bench_tip.toml", "bench_tip_circle.toml", "bench_tip_seeds.toml"):
        runs = load_bench(BENCH / bench).runs()
        assert sorted({r.formulation for r in runs}) == sorted(names)


def test_posture_reference_q0_relaxes_towards_q0(silo4_model):
    """[objective] posture: the posture gradient of (17) is 2 K (q_act - ref) with ref the
    joints' mid-range (default) or q0; a bad value is an error naming the field."""
    from hybrid_qp.control.formulation import parse_formulation
    from hybrid_qp.control.objective import actuated_joint_indices, posture_reference
    from hybrid_qp.exceptions import FormulationError

    parts = load_partitions(partitions_path("silo4"), silo4_model)
    pb = random_problem(silo4_model, parts, np.random.default_rng(3), "rolling", "rolling")
    act = actuated_joint_indices(pb)
    K = np.diag(np.linspace(0.5, 2.0, pb.system.part.n_a))
    mid = evaluate_objective(silo4_model, pb, 1.0, K)
    q0 = evaluate_objective(silo4_model, pb, 1.0, K, posture="q0")
    lo, hi = silo4_model.lower[act], silo4_model.upper[act]
    np.testing.assert_allclose(mid.grad_posture, 2 * K @ (pb.qj[act] - (lo + hi) / 2),
                               atol=1e-12)
    np.testing.assert_allclose(q0.grad_posture, 2 * K @ (pb.qj[act] - silo4_model.q0[act]),
                               atol=1e-12)
    assert posture_reference(silo4_model, "mid_range") is silo4_model.mid
    assert load_formulation("qp_qpsolvers_daqp").posture == "mid_range"
    assert load_formulation("qp_qpsolvers_daqp_q0").posture == "q0"
    with pytest.raises(FormulationError, match="posture"):
        parse_formulation({"name": "x", "formulation": "qp", "objective": {"posture": "zero"}})
