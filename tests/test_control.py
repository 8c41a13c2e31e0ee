"""The two formulations over one partitioned equation: equivalence, limits, tip-over, decay.

Tolerance per backend for "QP == pinv law" (max |x_act difference|): 1e-7 for active-set and
direct solvers (daqp, quadprog, qpOASES, qrqp, HiGHS) and for interior-point / proximal solvers
run with tight tolerances (clarabel, piqp, proxqp); OSQP is first-order (ADMM): even with
eps = 1e-11 and polishing its solution is only as exact as the polish step's active-set guess,
so it gets 1e-6.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from control_problems import PHASES, qp_config, random_problem, silo4_partitions
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hybrid_qp.control import load_formulation, make_controller
from hybrid_qp.control.base import ControlProblem
from hybrid_qp.control.formulation import FORMULATIONS_DIR
from hybrid_qp.control.objective import actuated_joint_indices, evaluate_objective
from hybrid_qp.control.pinv import PinvController, pinv
from hybrid_qp.control.solvers import available_solvers
from hybrid_qp.partition import PartitionedSystem
from hybrid_qp.stability import stability_rates

TOL = {"qpsolvers:osqp": 1e-6, "casadi:osqp": 1e-6}


@pytest.fixture(scope="module")
def parts(silo4_model):
    return silo4_partitions(silo4_model)


@pytest.fixture(scope="module")
def pinv_ctrl(silo4_model):
    cfg = dataclasses.replace(load_formulation("paper_pinv"), unknown_estimate="current")
    return PinvController(silo4_model, cfg)


# ---------------------------------------------------------------- pseudo-inverse law
def test_pinv_solution_solves_eq_11_and_uses_the_null_space(silo4_model, parts, pinv_ctrl):
    rng = np.random.default_rng(1)
    for mode, phase in PHASES:
        pb = random_problem(silo4_model, parts, rng, mode, phase)
        X, Y_cmd, obj, cond, res, ns = pinv_ctrl.solve(pb)
        A, b = pb.system.A, pb.system.B @ Y_cmd
        assert res < 1e-10 and cond < 1e4
        # the null-space part is the projection of X0 = -k (grad, 0)
        A_p, _ = pinv(A)
        X0 = -pinv_ctrl.cfg.null_space_gain * np.concatenate(
            [obj.grad_act, np.zeros(pb.system.part.n_u)])
        np.testing.assert_allclose(X - A_p @ b, (np.eye(A.shape[1]) - A_p @ A) @ X0, atol=1e-12)
        np.testing.assert_allclose(ns.X0, X0, atol=1e-15)
        assert ns.norm == pytest.approx(np.linalg.norm(X - A_p @ b), rel=1e-9, abs=1e-15)
        # minimum |X - X0| among the solutions: X - X0 lies in the row space of A
        N = np.eye(A.shape[1]) - A_p @ A
        assert np.max(np.abs(N @ (X - X0))) < 1e-10


def test_eq_20_with_previous_unknowns_equals_eq_12_when_consistent(silo4_model, parts):
    """(19)-(20) with X_unk from the same configuration reproduce (12) (A1 full column rank)."""
    rng = np.random.default_rng(2)
    ctrl = make_controller(silo4_model, load_formulation("paper_pinv"))
    for mode, phase in PHASES:
        pb = random_problem(silo4_model, parts, rng, mode, phase)
        X, *_ = ctrl.solve(pb)
        ctrl.reset()
        r1 = ctrl.step(pb)   # no previous estimate: uses this step's
        r2 = ctrl.step(pb)   # previous estimate from the same configuration
        assert np.linalg.matrix_rank(pb.system.A1) == pb.system.part.n_a
        np.testing.assert_allclose(r1.x_act, X[:pb.system.part.n_a], atol=1e-12)
        np.testing.assert_allclose(r2.x_act, r1.x_act, atol=1e-10)


def test_command_maps_actuated_rates_and_wheel_spins(silo4_model, parts, pinv_ctrl):
    rng = np.random.default_rng(3)
    pb = random_problem(silo4_model, parts, rng, "rolling", "rolling")
    r = pinv_ctrl.step(pb)
    act = actuated_joint_indices(pb)
    np.testing.assert_allclose(r.qj_dot[act], r.x_act)
    zs = pb.system.z_slices
    for k, li in enumerate(silo4_model.legs):
        vx = r.z[zs.end_component(k, "vx")]
        assert pb.system.part.names[zs.end_component(k, "vx")] == f"{li.limb.name}.end.vx"
        assert r.qj_dot[li.wheel] == pytest.approx(vx / 0.06)
    passive = [i for i, role in enumerate(silo4_model.roles) if role == "passive"]
    assert np.all(r.qj_dot[passive] == 0.0)


# ---------------------------------------------------------------- QP == pinv
@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow],
          derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), k=st.integers(0, len(PHASES) - 1))
def test_qp_without_inequalities_equals_pinv_law_hypothesis(silo4_model, parts, seed, k):
    """200 random SILO4 configurations over both modes (every walking phase)."""
    mode, phase = PHASES[k]
    pb = random_problem(silo4_model, parts, np.random.default_rng(seed), mode, phase)
    ref = _pinv_ref(silo4_model).step(pb)
    qp = _qp_ctrl(silo4_model, "qpsolvers:daqp", False, False).step(pb)
    assert qp.status == "solved" and not qp.fallback
    assert np.max(np.abs(qp.x_act - ref.x_act)) < 1e-7
    assert np.max(np.abs(qp.x_unk - ref.x_unk)) < 1e-7


_CACHE: dict = {}


def _pinv_ref(model, damping=0.0):
    key = ("pinv", damping)
    if key not in _CACHE:
        cfg = dataclasses.replace(load_formulation("paper_pinv"), unknown_estimate="current",
                                  damping=damping)
        _CACHE[key] = PinvController(model, cfg)
    return _CACHE[key]


def _qp_ctrl(model, solver, inequalities, slack):
    key = (solver, inequalities, slack)
    if key not in _CACHE:
        _CACHE[key] = make_controller(model, qp_config(solver, inequalities=inequalities,
                                                       slack=slack))
    return _CACHE[key]


@pytest.mark.parametrize("solver", available_solvers())
def test_qp_without_inequalities_equals_pinv_every_backend(silo4_model, parts, solver):
    rng = np.random.default_rng(11)
    worst = 0.0
    n = 200 if solver not in ("casadi:osqp", "qpsolvers:osqp") else 60
    for i in range(n):
        mode, phase = PHASES[i % len(PHASES)]
        pb = random_problem(silo4_model, parts, rng, mode, phase)
        ref = _pinv_ref(silo4_model).step(pb)
        qp = _qp_ctrl(silo4_model, solver, False, False).step(pb)
        assert qp.status == "solved", (solver, qp.status, qp.extras)
        worst = max(worst, float(np.max(np.abs(qp.x_act - ref.x_act))))
    assert worst < TOL.get(solver, 1e-7), worst


@pytest.mark.parametrize("solver", ["qpsolvers:daqp", "qpsolvers:quadprog", "casadi:qpoases",
                                    "qpsolvers:proxqp"])
def test_qp_with_exact_slack_equals_pinv(silo4_model, parts, solver):
    """The L1 slack on the desired quantities is exact: s = 0 and QP == pinv when consistent."""
    rng = np.random.default_rng(5)
    cfg = qp_config(solver, inequalities=False, slack=True)
    ctrl = make_controller(silo4_model, cfg)
    for mode, phase in PHASES:
        pb = random_problem(silo4_model, parts, rng, mode, phase)
        a, b = ctrl.step(pb), _pinv_ref(silo4_model).step(pb)
        assert a.status == "solved" and a.extras["slack_max"] < 1e-6
        assert np.max(np.abs(a.x_act - b.x_act)) < TOL.get(solver, 1e-7)


@settings(max_examples=40, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), k=st.integers(0, len(PHASES) - 1))
def test_inactive_inequalities_leave_qp_equal_to_pinv(silo4_model, parts, seed, k):
    """All rows present (limits, velocity, passive, tip-over) but inactive at the solution."""
    from hypothesis import assume

    mode, phase = PHASES[k]
    pb = random_problem(silo4_model, parts, np.random.default_rng(seed), mode, phase,
                        spread=0.1, rate=0.01)
    ctrl = _qp_ctrl(silo4_model, "qpsolvers:daqp", True, False)
    built, _, _ = ctrl.build(pb)
    ref = _pinv_ref(silo4_model).step(pb)
    X = np.concatenate([ref.x_act, ref.x_unk])
    prob = built.problem
    gap = np.minimum(X - prob.lb[:len(X)], prob.ub[:len(X)] - X)
    assume(np.all(gap > 1e-3))
    if prob.G is not None:
        assume(np.all(prob.h - prob.G @ X > 1e-3))
    qp = ctrl.step(pb)
    assert qp.status == "solved" and qp.active == []
    assert np.max(np.abs(qp.x_act - ref.x_act)) < 1e-7


# ---------------------------------------------------------------- where the QP differs
def test_qp_respects_joint_limit_that_pinv_violates(silo4_model, parts):
    """Without the optimisation term (k = 0: its mid-range pull would keep the pinv law off
    the limits), the pinv law drives a joint past its limit and the QP does not."""
    m = silo4_model
    rng = np.random.default_rng(8)
    pinv_cfg = dataclasses.replace(load_formulation("paper_pinv"), null_space_gain=0.0,
                                   unknown_estimate="current")
    pinv_c = PinvController(m, pinv_cfg)
    pb = random_problem(m, parts, rng, "rolling", "rolling", spread=0.05, rate=0.05)
    ref = pinv_c.step(pb)
    act = actuated_joint_indices(pb)
    # place the fastest actuated joint so that the pinv rate carries it half a step past
    # its limit
    q = pb.qj.copy()
    k = int(np.argmax(np.abs(ref.x_act)))
    j, x = act[k], ref.x_act[k]
    q[j] = m.upper[j] - 0.5 * pb.dt * x if x > 0 else m.lower[j] - 0.5 * pb.dt * x
    pb = ControlProblem(PartitionedSystem.build(m, pb.system.part, q, pb.R_world_B),
                        pb.Y_rate, pb.E, q, pb.R_world_B, pb.contact_legs, pb.dt)
    ref = pinv_c.step(pb)
    q_pinv = q[act] + pb.dt * ref.x_act
    assert np.max(np.maximum(q_pinv - m.upper[act], m.lower[act] - q_pinv)) > 1e-4
    ctrl = make_controller(m, dataclasses.replace(load_formulation("qp_qpsolvers_daqp"),
                                                  null_space_gain=0.0))
    r = ctrl.step(pb)
    assert r.status == "solved"
    q_qp = q[act] + pb.dt * r.x_act
    assert np.all(q_qp <= m.upper[act] + 1e-9) and np.all(q_qp >= m.lower[act] - 1e-9)
    assert any(a.endswith((":upper", ":lower")) for a in r.active)
    assert np.max(np.abs(r.x_act - ref.x_act)) > 1e-3  # it found another motion


def _tip_problem(m, parts):
    """Walking, leg1 swinging, CoM on the diagonal (margin 0 at q0), body pushed outwards."""
    part = parts.get("walking", "leg1")
    q = m.q0.copy()
    sys = PartitionedSystem.build(m, part, q, np.eye(3))
    vals = {"body.x": 0.05, "body.y": 0.05}  # towards the lifted left-front corner
    Y = part.vector(vals, "Y")
    return ControlProblem(sys, Y, np.zeros_like(Y), q, np.eye(3), [1, 2, 3], 0.01)


def test_qp_tip_over_rows_hold_lambda_min_where_pinv_does_not(silo4_model, parts):
    """The CoM starts on an edge (lambda = 0 < lambda_min) and the body is pushed outwards:
    the pinv law tips further, the QP's row makes the edge recover towards lambda_min at the
    rate tip_recovery: lambda(t + dt) >= lambda + tip_recovery dt (lambda_min - lambda)."""
    m = silo4_model
    pb = _tip_problem(m, parts)
    cfg = load_formulation("qp_qpsolvers_daqp")
    lam_min, kr = cfg.qp.lambda_min, cfg.qp.tip_recovery
    ref = _pinv_ref(m).step(pb)
    qp = make_controller(m, cfg).step(pb)
    assert qp.status == "solved" and any(a.startswith("tip_over") for a in qp.active)
    rates = stability_rates(m, pb.qj, pb.R_world_B, pb.contact_legs)
    lam0 = rates.lambdas
    assert abs(np.min(lam0)) < 1e-9  # CoM on the diagonal of the remaining feet
    target = np.where(lam0 >= lam_min, lam_min, lam0 + kr * pb.dt * (lam_min - lam0))
    obj = evaluate_objective(m, pb, cfg.k_to, np.eye(pb.system.part.n_a))
    lin = lambda z: lam0 + pb.dt * (obj.D_z @ z)  # noqa: E731
    assert np.all(lin(qp.z) >= target - 1e-9)
    assert np.min(lin(ref.z)) < -1e-3
    # the true lambda after the step (integrated with the model) agrees to O(dt^2)
    for r, ok in ((qp, True), (ref, False)):
        V_B = pb.system.T_b @ r.z[:6]
        R1 = pb.R_world_B @ pin.exp3(V_B[3:] * pb.dt)
        q1 = pb.qj + pb.dt * _joint_rates(m, pb, r.z)
        lam1 = stability_rates(m, q1, R1, pb.contact_legs).lambdas
        assert (np.min(lam1) >= np.min(target) - 1e-4) == ok


def _joint_rates(m, pb, z):
    qd = np.zeros(m.n_joints)
    qd[pb.system.joints] = z[pb.system.z_slices.joints]
    return qd


# ---------------------------------------------------------------- feedback decay (18)-(22)
@pytest.mark.parametrize("formulation", ["paper_pinv", "qp_qpsolvers_daqp"])
def test_error_decays_as_exp_minus_kappa_t(silo4_model, parts, formulation):
    """Fixed configuration, a constant disturbance on the known rates (the plant's known
    quantities differ from the controller's by a constant), removed by the feedback."""
    m = silo4_model
    cfg = load_formulation(formulation)
    ctrl = make_controller(m, cfg)
    rng = np.random.default_rng(4)
    pb0 = random_problem(m, parts, rng, "rolling", "rolling", spread=0.05)
    sys, part = pb0.system, pb0.system.part
    dt, kappa = 0.01, cfg.kappa
    assert sorted(part.names_of(part.des)) == ["body.pitch", "body.roll", "body.x", "body.y",
                                               "body.yaw"]
    Y_rate = part.vector({"body.x": 0.03, "body.y": 0.01, "body.yaw": 0.004}, "Y")
    E = part.vector({"body.x": 0.05, "body.y": -0.04, "body.roll": 0.02, "body.pitch": -0.03,
                     "body.yaw": 0.03}, "Y")
    Ek = E[:part.n_d].copy()
    # the "true" system: same A, B; its known rates carry a constant disturbance d
    d = np.zeros(part.n_k)
    d[:3] = 1e-3
    M_unk = np.hstack([sys.A2, -sys.B1])
    hist = []
    for _ in range(600):
        E[:part.n_d] = Ek
        pb = ControlProblem(sys, Y_rate, E, pb0.qj, pb0.R_world_B, pb0.contact_legs, dt)
        r = ctrl.step(pb)
        rhs = sys.B2 @ (Y_rate[part.n_d:] + d) - sys.A1 @ r.x_act
        sol, *_ = np.linalg.lstsq(M_unk, rhs, rcond=None)
        y_des_true = sol[part.n_u:]
        Ek = Ek + dt * (Y_rate[:part.n_d] - y_des_true)
        hist.append(Ek.copy())
    H = np.array(hist)
    E_ss = H[-1]                       # the disturbance's steady offset, eq. (22)
    dev = np.linalg.norm(H - E_ss, axis=1)
    t = dt * np.arange(1, len(H) + 1)
    n_fit = 200                        # 2 s: e^-4 of the initial error
    rate = -np.polyfit(t[:n_fit], np.log(dev[:n_fit]), 1)[0]
    assert abs(rate - kappa) / kappa < 0.10, rate
    assert np.linalg.norm(E_ss) < 0.05 * np.linalg.norm(H[0])  # decays to a small value
    assert np.linalg.norm(E_ss) > 0   # the disturbance leaves an offset ~ |d| / kappa


# ---------------------------------------------------------------- singular configurations
def test_near_singular_configuration_gives_finite_rates_and_a_status(silo4_model, parts):
    m = silo4_model
    q = m.q0.copy()
    for li in m.legs:  # heel at 90 deg: ankle and sole axes align (wrist gimbal lock)
        q[li.joints[4]] = np.pi / 2 - 1e-9
    part = parts.get("walking", "leg1")
    sys = PartitionedSystem.build(m, part, q, np.eye(3))
    rng = np.random.default_rng(0)
    Y = rng.normal(size=part.n_d + part.n_k) * 0.05
    pb = ControlProblem(sys, Y, np.zeros_like(Y), q, np.eye(3), [1, 2, 3], 0.01)
    s = np.linalg.svd(sys.A, compute_uv=False)
    assert s[-1] / s[0] < 1e-8
    for name in ("paper_pinv", "qp_qpsolvers_daqp", "qp_equality_only", "qp_casadi_qpoases"):
        r = make_controller(m, load_formulation(name)).step(pb)
        assert np.all(np.isfinite(r.qj_dot)), name
        # either a success, or a failure that says so and names the command it used instead
        assert r.ok == (not r.fallback), (name, r.status, r.fallback)
        assert r.ok or (r.status.startswith("failed:") and r.fallback in ("pinv", "stop")), (
            name, r.status, r.fallback)
        if r.ok:
            assert r.eq_residual < 1e-6, (name, r.eq_residual)
    r = make_controller(m, load_formulation("paper_pinv")).step(pb)
    assert r.status == "solved:ill_conditioned"


# ---------------------------------------------------------------- formulation files
@pytest.mark.parametrize("path", sorted(FORMULATIONS_DIR.glob("*.toml")), ids=lambda p: p.stem)
def test_every_formulation_file_loads_and_runs_one_step(silo4_model, parts, path):
    cfg = load_formulation(path)
    if cfg.kind == "qp" and cfg.solver not in available_solvers():
        pytest.fail(f"{path.name} names an unavailable solver {cfg.solver}")
    ctrl = make_controller(silo4_model, cfg)
    pb = random_problem(silo4_model, parts, np.random.default_rng(0), "rolling", "rolling",
                        spread=0.05, rate=0.01)
    r = ctrl.step(pb)
    assert r.status == "solved" and not r.fallback, (path.name, r.status)
    assert np.all(np.isfinite(r.qj_dot))


def test_objective_gradient_matches_finite_differences(silo4_model, parts):
    m = silo4_model
    rng = np.random.default_rng(9)
    K = np.diag(rng.uniform(0.5, 2.0, 12))
    for mode, phase in PHASES:
        pb = random_problem(m, parts, rng, mode, phase)
        obj = evaluate_objective(m, pb, 1.3, K)
        act = actuated_joint_indices(pb)
        h = 1e-6
        for k, j in enumerate(act):
            def f(delta, j=j, pb=pb):
                q = pb.qj.copy()
                q[j] += delta
                p2 = ControlProblem(pb.system, pb.Y_rate, pb.E, q, pb.R_world_B,
                                    pb.contact_legs, pb.dt)
                return evaluate_objective(m, p2, 1.3, K).f
            fd = (f(h) - f(-h)) / (2 * h)
            assert abs(fd - obj.grad_act[k]) < 1e-6 * max(1.0, abs(fd))


def test_qp_bounds_the_wheel_command_that_pinv_exceeds(silo4_model, parts):
    """Rolling at 1 m/s asks each wheel ~16.7 rad/s, beyond its 600 deg/s: the wheel command
    (``end.vx / r``, made after the solve) is bounded by the ``joint_velocity`` wheel row."""
    m = silo4_model
    pb = random_problem(m, parts, np.random.default_rng(2), "rolling", "rolling", spread=0.05,
                        rate=0.0)
    Y = pb.system.part.vector({"body.x": 1.0}, "Y")
    pb = dataclasses.replace(pb, Y_rate=Y, E=np.zeros_like(Y))
    wheels = [li.wheel for li in m.legs]
    v = m.velocity[wheels]
    ref = _pinv_ref(m).step(pb)
    assert np.max(np.abs(ref.qj_dot[wheels]) / v) > 1.2
    r = make_controller(m, load_formulation("qp_qpsolvers_daqp")).step(pb)
    assert r.status == "solved"
    assert np.all(np.abs(r.qj_dot[wheels]) <= v + 1e-7)
    assert any("wheel" in a for a in r.active)
