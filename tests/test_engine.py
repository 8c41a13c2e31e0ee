"""The generated engine against the reference (Pinocchio) engine, and the compile cache.

Both engines evaluate eq. (10) and the tip-over rates at the same states; the generated one
is built from the description's D-H rows (the symbolic twin), not from Pinocchio, so
agreement to 1e-12 checks each against an independent implementation.
"""

from __future__ import annotations

import dataclasses
import itertools
import json

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from control_problems import PHASES, random_problem

from hybrid_qp.control import load_formulation, make_controller
from hybrid_qp.control.formulation import parse_formulation
from hybrid_qp.engine import ENGINES, make_engine
from hybrid_qp.engine import compiled as compiled_mod
from hybrid_qp.engine.compiled import Buffered, compile_function
from hybrid_qp.engine.generated import GeneratedEngine
from hybrid_qp.exceptions import FormulationError, HybridQPError, StabilityError
from hybrid_qp.experiment import run_experiment
from hybrid_qp.kinematics import arm_rows, composite
from hybrid_qp.partition import PartitionedSystem, body_rate_transform
from hybrid_qp.sim.runner import resolve_partitions
from hybrid_qp.stability import stability_rates

TOL = 1e-12


@pytest.fixture(scope="module")
def silo4_gen(silo4_model):
    return make_engine(silo4_model, "generated")


def _states(model, n, seed, wide=False):
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(model.lower), model.lower, -np.pi)
    hi = np.where(np.isfinite(model.upper), model.upper, np.pi)
    for _ in range(n):
        if wide:  # anywhere in the limits, any attitude with |pitch| < 1.4
            qj = rng.uniform(lo, hi)
            rpy = rng.uniform(-np.pi, np.pi, 3)
            rpy[1] = rng.uniform(-1.4, 1.4)
        else:  # around the stance pose, moderate attitude
            qj = np.clip(model.q0 + rng.uniform(-0.3, 0.3, model.n_joints), lo, hi)
            rpy = rng.uniform(-0.4, 0.4, 3)
        yield qj, pin.rpy.rpyToMatrix(*rpy)


def _max_diff(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)))) if np.size(a) else 0.0


@pytest.mark.parametrize("partitions", ["default", "paper", "tipover"])
def test_system_equals_pinocchio_every_phase(silo4_model, silo4_gen, partitions):
    parts = resolve_partitions(partitions, "silo4", silo4_model)
    for qj, R in _states(silo4_model, 12, seed=hash(partitions) % 1000, wide=True):
        for part in parts:
            a = silo4_gen.system(part, qj, R)
            b = PartitionedSystem.build(silo4_model, part, qj, R)
            for x, y in ((a.M, b.M), (a.T_b, b.T_b), (a.A1, b.A1), (a.A2, b.A2),
                         (a.B1, b.B1), (a.B2, b.B2)):
                assert x.shape == y.shape
                assert _max_diff(x, y) < TOL, (part.mode, part.phase)
            assert np.array_equal(a.joints, b.joints) and a.legs == b.legs


def test_matrix_equals_pinocchio_rover(rover_model):
    """A robot with six wheeled legs, passive suspension joints and an arm."""
    gen = GeneratedEngine(rover_model)
    for qj, R in _states(rover_model, 10, seed=3, wide=True):
        M, T_b = gen.matrix(qj, R)
        comp = composite(rover_model, qj)
        T_ref = body_rate_transform(R)
        ar = arm_rows(rover_model, qj, R)  # the arm's eq. (9) rows, world-aligned
        nl, na = comp.F.shape[0], ar.H.shape[0]
        nq, nqa = comp.G.shape[1], ar.J.shape[1]
        M_ref = np.block([
            [comp.I @ T_ref, -comp.F, np.zeros((nl, na)), -comp.G, np.zeros((nl, nqa))],
            [ar.H @ T_ref, np.zeros((na, nl)), -np.eye(na), np.zeros((na, nq)), ar.J]])
        assert M.shape == M_ref.shape == (6 * 7, 6 + 6 * 7 + nq + 3)
        assert _max_diff(M, M_ref) < TOL and _max_diff(T_b, T_ref) < TOL
        P, c, up = gen.support_points(qj, R)
        assert _max_diff(c, rover_model.com(qj)) < TOL
        assert _max_diff(up, R.T @ np.array([0.0, 0.0, 1.0])) < TOL
        for k, li in enumerate(rover_model.legs):
            assert _max_diff(P[k], rover_model.frame_pose(li.end_frame, qj).translation) < TOL


@pytest.mark.parametrize("robot", ["silo4", "rover"])
def test_stability_rates_equal_pinocchio_every_support(robot, silo4_model, rover_model):
    model = silo4_model if robot == "silo4" else rover_model
    gen = make_engine(model, "generated")
    n_legs = len(model.legs)
    supports = [s for m in range(3, n_legs + 1) for s in itertools.combinations(range(n_legs), m)]
    if robot == "rover":
        supports = supports[::4]  # 42 supports; every 4th keeps the compile count small
    for qj, R in _states(model, 6, seed=5):
        for legs in supports:
            try:
                ref = stability_rates(model, qj, R, legs)
            except StabilityError:
                with pytest.raises(StabilityError):
                    gen.stability_rates(qj, R, legs)
                continue
            got = gen.stability_rates(qj, R, legs)
            assert np.array_equal(got.tip.order, ref.tip.order)
            assert np.array_equal(got.edge_legs, ref.edge_legs)
            assert np.array_equal(got.legs, ref.legs)
            assert _max_diff(got.lambdas, ref.lambdas) < TOL
            assert _max_diff(got.D, ref.D) < TOL
            assert _max_diff(got.dLambda, ref.dLambda) < TOL
            assert abs(got.Lambda_to - ref.Lambda_to) < TOL and got.margin == min(got.lambdas)


def test_stability_rates_finite_differences(silo4_model, silo4_gen):
    """Joint columns of D are d lambda / d qj: central differences of the generated lambda."""
    qj, R = next(_states(silo4_model, 1, seed=11))
    legs = (0, 1, 3)
    D = silo4_gen.stability_rates(qj, R, legs).D
    h = 1e-6
    for j in range(silo4_model.n_joints):
        e = np.zeros(silo4_model.n_joints)
        e[j] = h
        fd = (silo4_gen.stability_rates(qj + e, R, legs).lambdas
              - silo4_gen.stability_rates(qj - e, R, legs).lambdas) / (2 * h)
        assert np.max(np.abs(fd - D[:, 6 + j])) < 1e-7


def test_bad_support_same_errors(silo4_model, silo4_gen):
    qj, R = silo4_model.q0, np.eye(3)
    for legs in ([0, 1], [0, 0, 1], [0, 1, 7]):
        with pytest.raises(StabilityError) as a:
            silo4_gen.stability_rates(qj, R, legs)
        with pytest.raises(StabilityError) as b:
            stability_rates(silo4_model, qj, R, legs)
        assert str(a.value) == str(b.value)


def test_state_cache_is_keyed_by_state(silo4_model, silo4_gen):
    """Two states evaluated alternately never return the other's values."""
    (q1, R1), (q2, R2) = list(_states(silo4_model, 2, seed=21))
    part = resolve_partitions("default", "silo4", silo4_model).get("walking", "leg2")
    for _ in range(2):
        for q, R in ((q1, R1), (q2, R2)):
            ref = PartitionedSystem.build(silo4_model, part, q, R)
            assert _max_diff(silo4_gen.system(part, q, R).M, ref.M) < TOL


def test_system_is_evaluated_on_first_read_at_the_state_it_was_asked_for(silo4_model,
                                                                        silo4_gen):
    """The generated engine's system defers its kinematics (a compiled control step never
    reads it) and evaluates it at the state of the call, even when the caller's arrays
    changed in between or the engine evaluated another state since."""
    (q1, R1), (q2, R2) = list(_states(silo4_model, 2, seed=22))
    part = resolve_partitions("default", "silo4", silo4_model).get("walking", "leg3")
    calls = []
    inner = silo4_gen._kin
    silo4_gen._kin = lambda *a: calls.append(1) or inner(*a)
    try:
        qa, Ra = q1.copy(), R1.copy()
        sys_a = silo4_gen.system(part, qa, Ra)
        assert calls == []  # nothing evaluated yet
        qa[:], Ra[:] = q2, R2  # the caller reuses its buffers
        silo4_gen.support_points(q2, R2)  # the engine's memo now holds another state
        ref = PartitionedSystem.build(silo4_model, part, q1, R1)
        assert _max_diff(sys_a.A, ref.A) < TOL and _max_diff(sys_a.T_b, ref.T_b) < TOL
        assert _max_diff(sys_a.M, ref.M) < TOL and len(calls) == 2  # q2, then q1 once
    finally:
        silo4_gen._kin = inner
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        sys_a.nope  # noqa: B018


@pytest.mark.parametrize("name", ["paper_pinv", "qp_qpsolvers_daqp", "qp_tipover_daqp"])
def test_controller_steps_equal_between_engines(silo4_model, name):
    """Every mode/phase: the same step from both engines (the QP to the solver's rounding)."""
    cfg = load_formulation(name)
    ref = make_controller(silo4_model, cfg)
    gen = make_controller(silo4_model, dataclasses.replace(cfg, engine="generated"))
    parts = resolve_partitions(cfg.partitions, "silo4", silo4_model)
    rng = np.random.default_rng(2)
    engine = make_engine(silo4_model, "generated")
    for mode, phase in PHASES:
        for _ in range(3):
            pb = random_problem(silo4_model, parts, rng, mode, phase)
            a = ref.step(pb)
            pb_gen = dataclasses.replace(pb, system=engine.system(pb.system.part, pb.qj,
                                                                  pb.R_world_B))
            b = gen.step(pb_gen)
            assert a.status == b.status and a.fallback == b.fallback
            # the QP's answer moved by up to ~1e-7 for inputs that differ at 1e-16 under the
            # former slack scaling rho = 1e3 / eps = 1e-4 (issue 15); with the quadratic weight
            # rho / s_ref (hybrid_qp/control/qp.py, "Scaling") 1e-12 holds
            tol = 1e-11 if cfg.kind == "pinv" else 1e-12
            assert _max_diff(a.qj_dot, b.qj_dot) < tol, (mode, phase)
            assert _max_diff(a.x_unk, b.x_unk) < tol
            assert a.active == b.active


def test_closed_loop_metrics_equal_between_engines(tmp_path):
    """short_bump (rolling onto the bump, the switch to walking): every metric to 1e-6."""
    out = {}
    for f in ("qp_qpsolvers_daqp", "qp_qpsolvers_daqp_generated"):
        run_experiment("short_bump", f, tmp_path / f, progress=False, duration=12.0)
        out[f] = json.loads((tmp_path / f / "metrics.json").read_text())
    a, b = out.values()
    assert a["status"] == b["status"]
    checked = 0
    for key, va in a.items():
        if any(s in key for s in ("time", "wall", "formulation", "real_time")):
            continue
        vb = b[key]
        if isinstance(va, (int, float)) and not isinstance(va, bool):
            assert vb == pytest.approx(va, rel=1e-6, abs=1e-6), key
            checked += 1
    assert checked > 20


def test_vm_and_compiled_agree(silo4_model, monkeypatch, tmp_path):
    monkeypatch.setenv("HYBRID_QP_NO_COMPILE", "1")
    vm = GeneratedEngine(silo4_model)
    assert vm._kin.fn.class_name() == "SXFunction"
    monkeypatch.delenv("HYBRID_QP_NO_COMPILE")
    native = GeneratedEngine(silo4_model)
    assert native._kin.fn.class_name() == "External"
    for qj, R in _states(silo4_model, 4, seed=8):
        assert _max_diff(vm.matrix(qj, R)[0], native.matrix(qj, R)[0]) < 1e-14
        a = vm.stability_rates(qj, R, (0, 1, 2, 3))
        b = native.stability_rates(qj, R, (0, 1, 2, 3))
        assert _max_diff(a.D, b.D) < 1e-14


def test_compile_cache(monkeypatch, tmp_path):
    monkeypatch.delenv("HYBRID_QP_NO_COMPILE", raising=False)  # conftest: VM
    monkeypatch.setenv("HYBRID_QP_CACHE", str(tmp_path / "cache"))
    x = ca.SX.sym("x", 2)
    f = ca.Function("hq_test_square", [x], [x * x + 1.0])
    g = compile_function(f, "test function")
    libs = sorted((tmp_path / "cache").glob("hq_test_square_*.so"))
    assert len(libs) == 1 and g.class_name() == "External"
    assert compile_function(f, "test function") is g  # loaded once per process
    assert not [p for p in (tmp_path / "cache").iterdir() if p.name.startswith(".build-")]
    h = ca.Function("hq_test_square", [x], [x * x + 2.0])  # another expression, another key
    compile_function(h, "test function")
    assert len(list((tmp_path / "cache").glob("hq_test_square_*.so"))) == 2
    out = Buffered(g)(np.array([2.0, 3.0]))[0]
    assert out.shape == (2, 1) and np.allclose(out[:, 0], [5.0, 10.0])


def test_compile_failure_names_the_compiler(monkeypatch, tmp_path):
    monkeypatch.delenv("HYBRID_QP_NO_COMPILE", raising=False)  # conftest: VM
    monkeypatch.setenv("HYBRID_QP_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "false")
    x = ca.SX.sym("x")
    with pytest.raises(HybridQPError, match="compiling the generated thing with .*false"):
        compile_function(ca.Function("hq_test_fail", [x], [x + 3.0]), "thing")


def test_no_compiler_runs_the_vm(monkeypatch, tmp_path):
    monkeypatch.delenv("HYBRID_QP_NO_COMPILE", raising=False)  # conftest: VM
    monkeypatch.setenv("HYBRID_QP_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "no-such-compiler-here")
    x = ca.SX.sym("x")
    f = ca.Function("hq_test_vm", [x], [x + 3.0])
    assert compiled_mod.compiler() is None and compile_function(f, "thing") is f
    assert not (tmp_path / "cache").exists()


def test_formulation_engine_field():
    base = {"name": "x", "formulation": "pinv"}
    assert parse_formulation(base).engine == "pinocchio"
    assert parse_formulation({**base, "engine": "generated"}).engine == "generated"
    with pytest.raises(FormulationError) as e:
        parse_formulation({**base, "engine": "casadi"})
    assert "engine" in str(e.value) and "casadi" in str(e.value)
    assert set(ENGINES) == {"pinocchio", "generated"}


def test_shipped_generated_formulations():
    for name, base in (("paper_pinv_generated", "paper_pinv"),
                       ("qp_qpsolvers_daqp_generated", "qp_qpsolvers_daqp")):
        a, b = load_formulation(name), load_formulation(base)
        assert a.engine == "generated" and b.engine == "pinocchio"
        assert dataclasses.replace(a, name=b.name, engine=b.engine, source=b.source) == b
