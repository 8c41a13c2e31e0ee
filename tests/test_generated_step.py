"""The generated control step (hybrid_qp.control.generated_step) against the Python path.

The compiled step inlines (10), (17), the tip-over rates, X0 and the rows' parameters from
the symbolic twin; the Python path evaluates them with Pinocchio and numpy. The QP data and
the pinv law's answer must agree to 1e-12 at random states of every mode/phase, at joint
limits, across a change of support order, and the steps the compiled path cannot take (a
rank-deficient A) must go to the SVD path with its status. Most tests run the functions in
CasADi's SX VM (the conftest sets HYBRID_QP_NO_COMPILE); one holds the VM and the compiled
library equal.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from control_problems import PHASES, random_problem

from hybrid_qp.control import load_formulation, make_controller
from hybrid_qp.control.base import ControlProblem
from hybrid_qp.control.generated_step import RANK_TOL, rows_generate
from hybrid_qp.control.qp import QPController
from hybrid_qp.control.rows import ConstraintRow
from hybrid_qp.engine import make_engine
from hybrid_qp.partition import PartitionedSystem
from hybrid_qp.sim.runner import resolve_partitions

TOL = 1e-12


def _gen(cfg):
    return dataclasses.replace(cfg, engine="generated")


def _diff(a, b):
    if a is None or b is None:
        assert a is None and b is None
        return 0.0
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape
    fin = np.isfinite(a)
    assert np.array_equal(fin, np.isfinite(b)) and np.array_equal(a[~fin], b[~fin])
    return float(np.max(np.abs(a[fin] - b[fin]), initial=0.0))


def _same_qp(ref, gen):
    for f in ("P", "q", "A", "b", "G", "h", "lb", "ub"):
        scale = max(1.0, float(np.max(np.abs(np.nan_to_num(getattr(ref, f), posinf=0,
                                                            neginf=0)), initial=0.0))) \
            if getattr(ref, f) is not None else 1.0
        assert _diff(getattr(ref, f), getattr(gen, f)) <= TOL * scale, f


@pytest.mark.parametrize("name", ["qp_qpsolvers_daqp", "qp_tipover_daqp",
                                  "qp_qpsolvers_daqp_q0"])
def test_qp_data_equal_every_phase(silo4_model, name):
    """H, c, A, b, G, h, lb, ub of the compiled step equal the Python path's to 1e-12."""
    cfg = load_formulation(name)
    ref = make_controller(silo4_model, cfg)
    gen = make_controller(silo4_model, _gen(cfg))
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    rng = np.random.default_rng(11)
    for mode, phase in PHASES:
        for _ in range(3):
            pb = random_problem(silo4_model, parts, rng, mode, phase)
            built, Y_cmd, obj = ref.build(pb)
            q = gen.generated_qp(pb)
            assert q is not None, (mode, phase)
            _same_qp(built.problem, q.problem)
            assert _diff(Y_cmd, q.Y_cmd) == 0.0
            assert q.extras["objective"] == pytest.approx(obj.f, rel=TOL, abs=TOL)
            assert q.extras["margin"] == pytest.approx(obj.margin, rel=TOL, abs=TOL)
            ns = built.null_space.extras()
            for k in ("null_space_norm", "tip_rate"):
                assert q.extras[k] == pytest.approx(ns[k], rel=1e-10, abs=TOL), k
            assert q.names.row_names == built.row_names


def test_qp_data_equal_at_and_beyond_joint_limits(silo4_model):
    """A joint on its limit and one past it (the bounds' empty-range rule of
    joint_position, lower above upper before clipping) give the same bounds."""
    cfg = load_formulation("qp_tipover_daqp")
    ref = make_controller(silo4_model, cfg)
    gen = make_controller(silo4_model, _gen(cfg))
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    rng = np.random.default_rng(5)
    m = silo4_model
    for mode, phase in PHASES:
        pb = random_problem(m, parts, rng, mode, phase)
        act = pb.system.joints_of(pb.system.part.act)
        q = pb.qj.copy()
        q[act[0]] = m.upper[act[0]]                   # on the upper limit
        q[act[1]] = m.lower[act[1]] - 0.05            # past the lower limit
        q[act[2]] = m.upper[act[2]] + 0.05            # past the upper limit
        sys = PartitionedSystem.build(m, pb.system.part, q, pb.R_world_B)
        pb = dataclasses.replace(pb, system=sys, qj=q)
        built = ref.build(pb)[0]
        g = gen.generated_qp(pb)
        assert g is not None
        _same_qp(built.problem, g.problem)
        lb, ub = built.problem.lb, built.problem.ub
        assert lb[1] > 0.0 and ub[2] < 0.0  # both move back inside


@pytest.mark.parametrize("name", ["paper_pinv", "pinv_tipover"])
@pytest.mark.parametrize("estimate", ["previous", "current"])
def test_pinv_steps_equal_every_phase(silo4_model, name, estimate):
    """The law (12), (19)-(20) compiled equals the SVD path's to 1e-12, two steps per
    phase (the second uses the previous unknown estimate)."""
    cfg = dataclasses.replace(load_formulation(name), unknown_estimate=estimate)
    ref = make_controller(silo4_model, cfg)
    gen = make_controller(silo4_model, _gen(cfg))
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    rng = np.random.default_rng(3)
    for mode, phase in PHASES:
        for _ in range(2):
            pb = random_problem(silo4_model, parts, rng, mode, phase)
            a, b = ref.step(pb), gen.step(pb)
            assert (a.status, a.fallback) == (b.status, b.fallback) == ("solved", "")
            for f in ("qj_dot", "x_act", "x_unk", "z", "body_twist"):
                assert _diff(getattr(a, f), getattr(b, f)) < TOL, (mode, phase, f)
            assert abs(a.eq_residual - b.eq_residual) < TOL
            for k in ("objective", "margin", "Lambda_to", "null_space_norm", "tip_rate"):
                assert b.extras[k] == pytest.approx(a.extras[k], rel=1e-10, abs=TOL), k
            assert "pivot_ratio" in b.extras and b.extras["pivot_ratio"] > RANK_TOL


def test_pinv_damped_equal(silo4_model):
    cfg = dataclasses.replace(load_formulation("paper_pinv"), damping=0.05)
    ref, gen = make_controller(silo4_model, cfg), make_controller(silo4_model, _gen(cfg))
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    rng = np.random.default_rng(8)
    for mode, phase in PHASES[:3]:
        for _ in range(2):
            pb = random_problem(silo4_model, parts, rng, mode, phase)
            assert _diff(ref.step(pb).qj_dot, gen.step(pb).qj_dot) < TOL


def _flipped(pb: ControlProblem, model) -> ControlProblem:
    """The same problem with the body upside down: the support's counter-clockwise order
    about the world vertical reverses."""
    R = pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0) @ pb.R_world_B
    return dataclasses.replace(pb, R_world_B=R,
                               system=PartitionedSystem.build(model, pb.system.part, pb.qj, R))


@pytest.mark.parametrize("name", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_support_order_change_switches_function(silo4_model, name):
    cfg = load_formulation(name)
    ref, gen = make_controller(silo4_model, cfg), make_controller(silo4_model, _gen(cfg))
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    rng = np.random.default_rng(4)
    pb = random_problem(silo4_model, parts, rng, "walking", "leg1", spread=0.05, rate=0.01)
    engine = make_engine(silo4_model, "generated")
    orders = []
    for p in (pb, _flipped(pb, silo4_model), pb):
        a, b = ref.step(p), gen.step(p)
        assert a.status == b.status and a.extras["margin"] == pytest.approx(
            b.extras["margin"], abs=TOL)
        tol = TOL if cfg.kind == "pinv" else 1e-6
        assert _diff(a.qj_dot, b.qj_dot) < tol
        orders.append(tuple(engine.stability_rates(p.qj, p.R_world_B,
                                                   p.contact_legs).tip.order))
    assert orders[0] != orders[1] and orders[0] == orders[2]
    (g,) = gen._gen.values()
    assert len(g._fns) == 2  # one function per order, both kept


def test_rank_deficient_step_takes_the_svd_path(silo4_model):
    """At the wrist gimbal lock A loses rank: the compiled step hands the step back and the
    SVD path reports it (pinv: solved:ill_conditioned), for both formulations."""
    m = silo4_model
    q = m.q0.copy()
    for li in m.legs:
        q[li.joints[4]] = np.pi / 2 - 1e-9
    parts = resolve_partitions("default", "silo4", m)
    part = parts.get("walking", "leg1")
    sys = PartitionedSystem.build(m, part, q, np.eye(3))
    Y = np.random.default_rng(0).normal(size=part.n_d + part.n_k) * 0.05
    pb = ControlProblem(sys, Y, np.zeros_like(Y), q, np.eye(3), [1, 2, 3], 0.01)
    status = {}
    for name in ("paper_pinv", "qp_qpsolvers_daqp"):
        cfg = load_formulation(name)
        a = make_controller(m, cfg).step(pb)
        gen = make_controller(m, _gen(cfg))
        b = gen.step(pb)
        assert (a.status, a.fallback) == (b.status, b.fallback), name
        assert _diff(a.qj_dot, b.qj_dot) < (TOL if cfg.kind == "pinv" else 1e-6)
        if isinstance(gen, QPController):
            assert gen.generated_qp(pb) is None
        else:
            assert "cond_A" in b.extras and "pivot_ratio" not in b.extras  # the SVD path's
        status[name] = b.status
    assert status["paper_pinv"] == "solved:ill_conditioned"


@pytest.mark.parametrize("kind", ["nan", "fail"])
def test_faults_on_the_generated_path(silo4_model, kind):
    """The fault hook is called once per step and gives the reference path's outcome."""
    cfg = load_formulation("paper_pinv")
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    pb = random_problem(silo4_model, parts, np.random.default_rng(1), "rolling", "rolling")
    out = []
    for c in (cfg, _gen(cfg)):
        ctrl = make_controller(silo4_model, c)
        calls = []
        ctrl.set_fault(lambda calls=calls: calls.append(1) or kind)
        r = ctrl.step(pb)
        assert len(calls) == 1
        out.append((r.status, r.fallback, r.qj_dot))
    assert out[0][:2] == out[1][:2] and out[0][1] == "stop"
    assert _diff(out[0][2], out[1][2]) == 0.0


def test_rows_without_symbolic_parameters_keep_the_python_path(silo4_model):
    class Plain(ConstraintRow):
        @classmethod
        def from_options(cls, f):  # pragma: no cover - not loaded from a file here
            return cls()

        def numeric(self, ctx):  # pragma: no cover
            raise NotImplementedError

        def symbolic(self, X, p, layout):  # pragma: no cover
            raise NotImplementedError

    ctrl = make_controller(silo4_model, _gen(load_formulation("qp_qpsolvers_daqp")))
    assert rows_generate(ctrl.rows)
    assert not rows_generate([*ctrl.rows, Plain()])


NAMES_VM_COMPILED = ("paper_pinv", "qp_qpsolvers_daqp", "qp_equality_only")


def test_vm_and_compiled_step_agree(silo4_model, monkeypatch):
    """The compiled library and the SX VM give the same step as the Python path (one phase;
    both laws; qp_equality_only has unbounded actuated columns: infinite bounds through the
    compiled active-row thresholds)."""
    parts = resolve_partitions("default", "silo4", silo4_model)
    pb = random_problem(silo4_model, parts, np.random.default_rng(6), "walking", "leg2")
    results = {}
    for compiled in (False, True):
        if compiled:
            monkeypatch.delenv("HYBRID_QP_NO_COMPILE", raising=False)
        else:
            monkeypatch.setenv("HYBRID_QP_NO_COMPILE", "1")
        for name in NAMES_VM_COMPILED:
            ctrl = make_controller(silo4_model, _gen(load_formulation(name)))
            results[(name, compiled)] = ctrl.step(pb)
            (g,) = ctrl._gen.values()
            (fn,) = g._fns.values()
            assert fn.fn.class_name() == ("External" if compiled else "SXFunction")
    for name in NAMES_VM_COMPILED:
        ref = make_controller(silo4_model, load_formulation(name)).step(pb)
        a, b = results[(name, False)], results[(name, True)]
        assert _diff(a.qj_dot, b.qj_dot) < TOL
        assert ref.active == a.active == b.active, name
        assert _diff(ref.qj_dot, b.qj_dot) < (TOL if name == "paper_pinv" else 1e-6)


@pytest.mark.parametrize("name", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_arm_rows_equal_on_the_mobile_manipulator(mm_model, name):
    """With an arm in (10) (its eq. (9) rows, joints actuated, end twist desired) the
    compiled step equals the Python path to 1e-12: the QP's data, or the pinv law's step."""
    cfg = load_formulation(name)
    ref = make_controller(mm_model, cfg)
    gen = make_controller(mm_model, _gen(cfg))
    parts = resolve_partitions(cfg.partitions, "mobile_manipulator", mm_model)
    part = parts.get("rolling")
    assert any(n.startswith("arm.end.") for n in part.names_of(part.des))
    rng = np.random.default_rng(21)
    for _ in range(3):
        pb = random_problem(mm_model, parts, rng, "rolling", "rolling")
        if name == "paper_pinv":
            a, b = ref.step(pb), gen.step(pb)
            assert (a.status, a.fallback) == (b.status, b.fallback) == ("solved", "")
            assert "pivot_ratio" in b.extras  # the compiled step, not a hand-back
            for f in ("qj_dot", "x_act", "x_unk", "z", "body_twist"):
                assert _diff(getattr(a, f), getattr(b, f)) < TOL, f
        else:
            built = ref.build(pb)[0]
            q = gen.generated_qp(pb)
            assert q is not None
            _same_qp(built.problem, q.problem)
