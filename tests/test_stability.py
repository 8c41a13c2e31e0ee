"""Tests of hybrid_qp.stability: eqs. (14)-(16), their gradients, and the force-angle measure."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hybrid_qp.exceptions import HybridQPError
from hybrid_qp.robot.description import load_description
from hybrid_qp.robot.model import KinematicsModel
from hybrid_qp.stability import (
    StabilityError,
    force_angle,
    paper_gravity,
    stability_rates,
    support_order,
    support_points,
    tip_over,
    tip_over_gradients,
    up_in_body,
)

UP = np.array([0.0, 0.0, 1.0])


def rect(a: float, b: float, h: float) -> np.ndarray:
    """Rectangle of half-sides a (x), b (y) at height -h, counter-clockwise from above."""
    return np.array([[a, b, -h], [-a, b, -h], [-a, -b, -h], [a, -b, -h]])


def Rx(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def Ry(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def random_support(rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """Convex support of m contacts on an uneven ellipse, CoM above it, a tilted up."""
    ang = np.linspace(0, 2 * np.pi, m, endpoint=False) + rng.uniform(-0.3, 0.3, m)
    P = np.stack([0.4 * np.cos(ang), 0.3 * np.sin(ang), -0.35 + 0.05 * rng.standard_normal(m)],
                 axis=1)
    c = np.array([0.03, -0.02, 0.0]) + 0.02 * rng.standard_normal(3)
    up = np.array([0.1, -0.15, 1.0]) + 0.05 * rng.standard_normal(3)
    return P, c, up / np.linalg.norm(up)


# ---------------------------------------------------------------------------- eq. (15)
@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.2, 0.0, 0.0), (0.0, -0.3, 0.0),
                                 (0.17, 0.09, 1.3), (-0.4, 0.25, -2.0)])
def test_up_in_body_formula_and_paper_relation(rpy: tuple[float, float, float]) -> None:
    a, b, y = rpy
    R = pin.rpy.rpyToMatrix(a, b, y)
    up = up_in_body(R)
    expected = np.array([-np.sin(b), np.sin(a) * np.cos(b), np.cos(a) * np.cos(b)])
    np.testing.assert_allclose(up, expected, atol=1e-15)
    # world vertical: R up_B = e_z
    np.testing.assert_allclose(R @ up, UP, atol=1e-15)
    # the printed eq. (15) = ours with negated angles = ours with negated x, y = Rx Ry e_z
    g = paper_gravity(a, b)
    np.testing.assert_allclose(g, up_in_body(pin.rpy.rpyToMatrix(-a, -b, 0.0)), atol=1e-15)
    np.testing.assert_allclose(g, np.diag([-1.0, -1.0, 1.0]) @ up, atol=1e-15)
    np.testing.assert_allclose(g, Rx(a) @ Ry(b) @ UP, atol=1e-15)
    # also accepts an SE3
    np.testing.assert_allclose(up_in_body(pin.SE3(R, np.ones(3))), up, atol=0)


def test_up_in_body_rejects_non_rotation() -> None:
    with pytest.raises(StabilityError, match="R_world_B"):
        up_in_body(2.0 * np.eye(3))
    with pytest.raises(StabilityError, match="R_world_B"):
        up_in_body(np.eye(2))


# ---------------------------------------------------------------------------- ordering
def test_order_counter_clockwise_and_start_index() -> None:
    P = rect(0.3, 0.2, 0.4)
    np.testing.assert_array_equal(support_order(P, UP), [0, 1, 2, 3])
    # given clockwise: returned order is counter-clockwise starting at contact 0
    np.testing.assert_array_equal(support_order(P[[0, 3, 2, 1]], UP), [0, 3, 2, 1])
    # seen from below, counter-clockwise about -z is clockwise about +z
    np.testing.assert_array_equal(support_order(P, -UP), [0, 3, 2, 1])
    t = tip_over(P[[2, 0, 3, 1]], np.zeros(3), UP)
    np.testing.assert_array_equal(t.order, [0, 2, 1, 3])
    np.testing.assert_array_equal(t.edge_legs, [[0, 2], [2, 1], [1, 3], [3, 0]])


# ---------------------------------------------------------------------------- closed forms
@pytest.mark.parametrize("h", [0.05, 0.3245, 1.0, 4.0])
def test_square_closed_form(h: float) -> None:
    a = 0.3
    t = tip_over(rect(a, a, h), np.zeros(3), UP)
    lam = a / np.sqrt(a * a + h * h)  # = sin(atan(a / h)), the tip-over angle
    np.testing.assert_allclose(t.lambdas, [lam] * 4, rtol=1e-14)
    assert t.margin == pytest.approx(lam, rel=1e-14)
    assert t.Lambda_to == pytest.approx(1.0 - lam**4, rel=1e-14)


def test_rectangle_closed_form_per_edge() -> None:
    a, b, h = 0.25, 0.445, 0.3245  # SILO4's contact rectangle at q0
    t = tip_over(rect(a, b, h), np.zeros(3), UP)
    # edges 0 (y = +b), 1 (x = -a), 2 (y = -b), 3 (x = +a)
    lb, la = b / np.hypot(b, h), a / np.hypot(a, h)
    np.testing.assert_allclose(t.lambdas, [lb, la, lb, la], rtol=1e-14)
    assert t.margin == pytest.approx(la, rel=1e-14)
    assert t.critical in (1, 3)


@pytest.mark.parametrize("lifted", [0, 1, 2, 3])
def test_lifted_foot_puts_com_on_the_diagonal(lifted: int) -> None:
    P = rect(0.25, 0.445, 0.3245)
    keep = [k for k in range(4) if k != lifted]
    t = tip_over(P[keep], np.zeros(3), UP)
    i = int(np.argmin(np.abs(t.lambdas)))
    assert abs(t.lambdas[i]) < 1e-15
    # that edge is the diagonal: its two contacts are opposite corners of the rectangle
    corners = {tuple(sorted(keep[k] for k in t.edge_legs[i]))}
    assert corners <= {(0, 2), (1, 3)}
    others = np.delete(t.lambdas, i)
    assert np.all(others > 0.5)


@pytest.mark.parametrize("x_c", [-0.1, 0.2, 0.3, 0.35, 0.6])
def test_inside_on_outside_closed_form(x_c: float) -> None:
    a, h = 0.3, 0.4
    t = tip_over(rect(a, a, h), np.array([x_c, 0.0, 0.0]), UP)
    lam_edge = (a - x_c) / np.hypot(a - x_c, h)  # edge x = +a is edge 3
    assert t.lambdas[3] == pytest.approx(lam_edge, abs=1e-15)
    assert np.sign(t.lambdas[3]) == np.sign(a - x_c)
    assert t.margin == pytest.approx(min(lam_edge, (a + x_c) / np.hypot(a + x_c, h),
                                         a / np.hypot(a, h)), abs=1e-15)


def test_product_of_two_negatives_fools_Lambda_to_but_not_margin() -> None:
    # CoM far outside a corner: two edges violated, the paper's product is positive
    t = tip_over(rect(0.3, 0.3, 0.4), np.array([0.9, 0.9, 0.0]), UP)
    assert np.sum(t.lambdas < 0) == 2
    assert np.prod(t.lambdas) > 0.0
    assert t.Lambda_to < 1.0  # looks "more stable" than a robot on the verge (Lambda_to = 1)
    assert t.margin < -0.5


def test_lambda_tends_to_one_as_height_vanishes() -> None:
    a = 0.3
    P = rect(a, 0.4, 1.0)
    gaps = []
    for h in [1e-1, 1e-2, 1e-3]:
        P[:, 2] = -h
        t = tip_over(P, np.array([0.05, -0.02, 0.0]), UP)
        assert np.all(t.lambdas > 0)
        gaps.append(1.0 - t.margin)
    assert gaps[0] > gaps[1] > gaps[2]
    # 1 - lambda ~ h^2 / (2 d^2), d the closest horizontal edge distance (0.25)
    assert gaps[2] == pytest.approx(1e-6 / (2 * 0.25**2), rel=1e-3)


@pytest.mark.parametrize("phi", [0.0, 0.2, 0.5, 0.6435011087932844, 0.9])
def test_tilting_up_towards_an_edge_decreases_its_lambda(phi: float) -> None:
    a, h = 0.3, 0.4
    theta0 = np.arctan2(a, h)  # 0.6435...: the tip-over angle about each edge
    up = np.array([-np.sin(phi), 0.0, np.cos(phi)])  # "down" leans towards the x = +a edge
    t = tip_over(rect(a, a, h), np.zeros(3), up)
    assert t.lambdas[3] == pytest.approx(np.sin(theta0 - phi), abs=1e-15)
    assert t.lambdas[1] == pytest.approx(np.sin(theta0 + phi), abs=1e-15)
    t_more = tip_over(rect(a, a, h), np.zeros(3), [-np.sin(phi + 0.01), 0.0,
                                                   np.cos(phi + 0.01)])
    assert t_more.lambdas[3] < t.lambdas[3]
    assert t_more.lambdas[1] > t.lambdas[1]  # theta0 + phi < pi / 2 here


def test_sign_is_signed_area_seen_from_above() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        P, _, up = random_support(rng, 4)
        c = rng.uniform(-0.6, 0.6, 3)
        c[2] = 0.1
        t = tip_over(P, c, up)
        Q = P[t.order] - c
        Qn = np.roll(Q, -1, axis=0)
        Qh = Q - np.outer(Q @ up, up)  # horizontal parts
        Qnh = Qn - np.outer(Qn @ up, up)
        area2 = np.cross(Qh, Qnh) @ up
        np.testing.assert_array_equal(np.sign(t.lambdas), np.sign(area2))
        cross = np.cross(Q, Qn)
        np.testing.assert_allclose(t.lambdas, area2 / np.linalg.norm(cross, axis=1),
                                   atol=1e-14)


# ---------------------------------------------------------------------------- invariances
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), m=st.integers(3, 6), shift=st.integers(0, 5))
def test_invariance_to_start_index_permutation_and_translation(seed: int, m: int,
                                                               shift: int) -> None:
    rng = np.random.default_rng(seed)
    P, c, up = random_support(rng, m)
    t = tip_over(P, c, up)
    # cyclic shift of the input: same edges, same values
    perm = np.roll(np.arange(m), shift % m)
    t2 = tip_over(P[perm], c, up)
    edge_val = {tuple(e): v for e, v in zip(t.edge_legs.tolist(), t.lambdas)}
    edge_val2 = {(int(perm[i]), int(perm[j])): v for (i, j), v in
                 zip(t2.edge_legs.tolist(), t2.lambdas)}
    assert edge_val.keys() == edge_val2.keys()
    for e, v in edge_val.items():
        assert edge_val2[e] == pytest.approx(v, abs=1e-15)
    # arbitrary permutation
    perm = rng.permutation(m)
    t3 = tip_over(P[perm], c, up)
    np.testing.assert_allclose(np.sort(t3.lambdas), np.sort(t.lambdas), atol=1e-15)
    assert t3.Lambda_to == pytest.approx(t.Lambda_to, abs=1e-14)
    # common translation
    d = rng.uniform(-5, 5, 3)
    t4 = tip_over(P + d, c + d, up)
    np.testing.assert_array_equal(t4.order, t.order)
    np.testing.assert_allclose(t4.lambdas, t.lambdas, atol=1e-12)
    # common rotation of contacts, CoM and up
    R = pin.rpy.rpyToMatrix(*rng.uniform(-1, 1, 3))
    t5 = tip_over(P @ R.T, R @ c, R @ up)
    np.testing.assert_allclose(np.sort(t5.lambdas), np.sort(t.lambdas), atol=1e-13)
    # scale of up does not matter
    np.testing.assert_allclose(tip_over(P, c, 3.0 * up).lambdas, t.lambdas, atol=1e-15)


# ---------------------------------------------------------------------------- gradients
def _central(f, x: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central differences of f: R^k -> R^p, returns (p, k)."""
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e.flat[k] = eps
        cols.append((np.atleast_1d(f(x + e)) - np.atleast_1d(f(x - e))) / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("m,seed", [(3, 0), (4, 1), (5, 2), (4, 7)])
def test_gradients_match_finite_differences(m: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    P, c, up = random_support(rng, m)
    gr = tip_over_gradients(P, c, up)
    np.testing.assert_allclose(gr.tip.lambdas, tip_over(P, c, up).lambdas, atol=0)
    fd_P = _central(lambda x: tip_over(x.reshape(m, 3), c, up).lambdas, P.ravel())
    np.testing.assert_allclose(gr.d_contacts.reshape(m, 3 * m), fd_P, atol=1e-6)
    fd_c = _central(lambda x: tip_over(P, x, up).lambdas, c)
    np.testing.assert_allclose(gr.d_com, fd_c, atol=1e-6)
    fd_u = _central(lambda x: tip_over(P, c, x).lambdas, up)
    np.testing.assert_allclose(gr.d_up, fd_u, atol=1e-6)
    np.testing.assert_allclose(gr.d_up @ up, 0.0, atol=1e-14)  # scale of up is irrelevant
    fd_L = _central(lambda x: tip_over(x.reshape(m, 3), c, up).Lambda_to, P.ravel())
    np.testing.assert_allclose(gr.dLambda_contacts.ravel(), fd_L[0], atol=1e-6)
    np.testing.assert_allclose(gr.dLambda_com,
                               _central(lambda x: tip_over(P, x, up).Lambda_to, c)[0],
                               atol=1e-6)
    np.testing.assert_allclose(gr.dLambda_up,
                               _central(lambda x: tip_over(P, c, x).Lambda_to, up)[0],
                               atol=1e-6)
    # each lambda depends on its edge's two contacts only
    for i in range(m):
        others = set(range(m)) - set(gr.tip.edge_legs[i].tolist())
        for k in others:
            np.testing.assert_array_equal(gr.d_contacts[i, k], 0.0)


def test_Lambda_gradient_with_a_zero_lambda() -> None:
    P = rect(0.25, 0.445, 0.3245)[[0, 1, 2]]  # CoM on the diagonal 2-0
    c = np.array([0.0, 0.0, 0.0])
    gr = tip_over_gradients(P, c, UP)
    assert abs(gr.tip.lambdas[2]) < 1e-15
    fd = _central(lambda x: tip_over(P, x, UP).Lambda_to, c)[0]
    np.testing.assert_allclose(gr.dLambda_com, fd, atol=1e-6)
    assert np.linalg.norm(gr.dLambda_com) > 0.1


# ---------------------------------------------------------------------------- SILO4 chain rule
@pytest.fixture(scope="module")
def silo4() -> KinematicsModel:
    return KinematicsModel(load_description("silo4"))


def _state_lambdas(model: KinematicsModel, qj: np.ndarray, T: pin.SE3,
                   legs: list[int]) -> tuple[np.ndarray, float]:
    P, c = support_points(model, qj, legs)
    t = tip_over(P, c, up_in_body(T.rotation))
    return t.lambdas, t.Lambda_to


@pytest.mark.parametrize("legs", [[0, 1, 2, 3], [0, 2, 3], [1, 2, 3], [0, 1, 3]])
def test_stability_rates_match_finite_differences_on_silo4(silo4: KinematicsModel,
                                                           legs: list[int]) -> None:
    model = silo4
    rng = np.random.default_rng(sum(legs) + len(legs))
    qj = model.q0 + rng.uniform(-0.15, 0.15, model.n_joints)
    T0 = pin.SE3(pin.rpy.rpyToMatrix(0.12, -0.07, 0.8), np.array([1.0, -2.0, 0.4]))
    r = stability_rates(model, qj, T0.rotation, legs)
    lam0, L0 = _state_lambdas(model, qj, T0, legs)
    np.testing.assert_allclose(r.lambdas, lam0, atol=0)
    assert r.Lambda_to == pytest.approx(L0, abs=0)
    np.testing.assert_array_equal(r.D[:, :3], 0.0)  # body linear velocity: no effect in B
    np.testing.assert_array_equal(r.dLambda[:3], 0.0)
    eps = 1e-5
    for trial in range(3):
        v_B = rng.standard_normal(6)
        qd = rng.standard_normal(model.n_joints)
        if trial == 0:
            qd[:] = 0.0  # pure body motion
        vals = []
        for s in (+eps, -eps):
            T = T0 * pin.exp6(pin.Motion(v_B * s))
            vals.append(_state_lambdas(model, qj + qd * s, T, legs))
        fd = (vals[0][0] - vals[1][0]) / (2 * eps)
        fd_L = (vals[0][1] - vals[1][1]) / (2 * eps)
        rate = r.D @ np.concatenate([v_B, qd])
        np.testing.assert_allclose(rate, fd, atol=1e-6)
        assert r.dLambda @ np.concatenate([v_B, qd]) == pytest.approx(fd_L, abs=1e-6)
        assert np.linalg.norm(fd) > 1e-2  # the check is not vacuous
    # joint columns = gradient w.r.t. joint positions (one joint at a time)
    for j in (0, 1, 2, 8, 16, 24):
        e = np.zeros(model.n_joints)
        e[j] = eps
        fd = (_state_lambdas(model, qj + e, T0, legs)[0]
              - _state_lambdas(model, qj - e, T0, legs)[0]) / (2 * eps)
        np.testing.assert_allclose(r.D[:, 6 + j], fd, atol=1e-6)
    # wheel spins move neither a contact (E_i sits on the carrier) nor the CoM (each wheel's
    # CoM is on its axle): their columns vanish
    for j, role in enumerate(model.roles):
        if role == "wheel":
            np.testing.assert_allclose(r.D[:, 6 + j], 0.0, atol=1e-12)
    # edges are named by leg index
    np.testing.assert_array_equal(r.edge_legs[:, 0], np.asarray(legs)[r.tip.order])


def test_silo4_lifted_leg_at_q0_sits_on_the_diagonal(silo4: KinematicsModel) -> None:
    # symmetric stance: lifting leg2 (right-front) leaves the CoM above the leg1-leg4 diagonal
    r = stability_rates(silo4, silo4.q0, np.eye(3), [0, 2, 3])
    i = int(np.argmin(np.abs(r.lambdas)))
    assert abs(r.lambdas[i]) < 1e-12
    assert set(r.edge_legs[i].tolist()) == {0, 3}
    assert abs(r.margin) < 1e-12
    # all four down: lambda = a / sqrt(a^2 + h^2) on the front/back edges (|x| = 0.25 m)
    r4 = stability_rates(silo4, silo4.q0, np.eye(3), [0, 1, 2, 3])
    P, c = support_points(silo4, silo4.q0, [0, 1, 2, 3])
    h = c[2] - P[0, 2]
    assert r4.margin == pytest.approx(0.25 / np.hypot(0.25, h), rel=1e-9)


# ---------------------------------------------------------------------------- errors
_P = rect(0.3, 0.3, 0.4)
_ON_EDGE = np.array([0.3, 0.0, -0.4])  # the CoM on the line of an edge


@pytest.mark.parametrize(("call", "argument", "message"), [
    (lambda m: tip_over(_P[:2], np.zeros(3), UP), "contacts_B", "m >= 3"),
    (lambda m: tip_over(_P, _P[1], UP), "contacts_B[1]", "coincides"),
    (lambda m: tip_over(_P, np.zeros(3), np.zeros(3)), "up_B", "up_B: zero vector"),
    (lambda m: tip_over(_P, [0.0, np.nan, 0.0], UP), "com_B", "com_B"),
    (lambda m: tip_over(_P, _ON_EDGE, UP), "com_B", "degenerate"),
    (lambda m: stability_rates(m, m.q0, np.eye(3), [0, 1]), "contact_legs", "contact_legs"),
    (lambda m: stability_rates(m, m.q0, np.eye(3), [0, 1, 4]), "contact_legs",
     "contact_legs"),
    (lambda m: stability_rates(m, m.q0[:5], np.eye(3), [0, 1, 2]), "qj", "qj"),
    (lambda m: up_in_body(2.0 * np.eye(3)), "R_world_B", "R_world_B: not a rotation"),
    (lambda m: force_angle(_P, np.zeros(3), UP, mass=0.0), "mass", "mass"),
    (lambda m: force_angle(_P, np.zeros(3), UP, mass=1.0, g=0.0), "g", "net force"),
    (lambda m: force_angle(_P, np.zeros(3), UP, mass=1.0, extra_force=[0.0, 0.0, 9.81]),
     "extra_force", "net force"),
    (lambda m: force_angle(_P, _ON_EDGE, UP, mass=1.0), "com_B", "tipover axis"),
])
def test_errors_name_the_argument(silo4: KinematicsModel, call, argument, message) -> None:
    with pytest.raises(StabilityError, match=message) as info:
        call(silo4)
    assert info.value.argument == argument


def test_errors_carry_the_value(silo4: KinematicsModel) -> None:
    with pytest.raises(StabilityError) as info:
        force_angle(_P, np.zeros(3), UP, mass=-2.0)
    assert info.value.value == -2.0
    with pytest.raises(StabilityError) as info:
        stability_rates(silo4, silo4.q0, np.eye(3), [0, 1])
    assert info.value.value == [0, 1]
    with pytest.raises(StabilityError) as info:
        tip_over(_P, _P[2], UP)
    np.testing.assert_array_equal(info.value.value, _P[2])


def test_errors_are_project_errors() -> None:
    from hybrid_qp import exceptions

    assert StabilityError is exceptions.StabilityError  # importable from both modules
    assert issubclass(StabilityError, HybridQPError)
    assert issubclass(StabilityError, ValueError)


# ---------------------------------------------------------------------------- force-angle
@pytest.mark.parametrize("h", [0.1, 0.3245, 1.5])
def test_force_angle_symmetric_closed_form(h: float) -> None:
    a, b, mass, g = 0.25, 0.445, 30.0, 9.81
    fa = force_angle(rect(a, b, h), np.zeros(3), UP, mass, g)
    ta, tb = np.arctan(a / h), np.arctan(b / h)
    np.testing.assert_allclose(fa.thetas, [tb, ta, tb, ta], rtol=1e-14)
    np.testing.assert_allclose(fa.betas, mass * g * fa.thetas, rtol=1e-14)
    assert fa.margin == pytest.approx(mass * g * ta, rel=1e-14)
    np.testing.assert_allclose(fa.f_r, [0.0, 0.0, -mass * g], atol=1e-12)


@pytest.mark.parametrize("x_c", [-0.1, 0.2, 0.3, 0.45])
def test_force_angle_inside_on_outside(x_c: float) -> None:
    a, h, mass = 0.3, 0.4, 10.0
    fa = force_angle(rect(a, a, h), np.array([x_c, 0.0, 0.0]), UP, mass)
    theta = np.arctan2(a - x_c, h)
    assert fa.thetas[3] == pytest.approx(theta, abs=1e-15)
    assert np.sign(fa.margin) == np.sign(a - x_c)
    assert fa.margin == pytest.approx(mass * 9.81 * min(theta, np.arctan2(a + x_c, h),
                                                        np.arctan2(a, h)), abs=1e-12)


def test_force_angle_zero_on_the_diagonal() -> None:
    P = rect(0.25, 0.445, 0.3245)[[0, 2, 3]]
    fa = force_angle(P, np.zeros(3), UP, 30.0)
    assert abs(fa.margin) < 1e-12
    assert np.sum(fa.betas > 1.0) == 2


def test_force_angle_extra_force_closed_form() -> None:
    # a push F towards the x = +a edge tilts the net force by atan(F / (m g))
    a, h, mass, g, F = 0.3, 0.4, 10.0, 9.81, 25.0
    fa = force_angle(rect(a, a, h), np.zeros(3), UP, mass, g, extra_force=[F, 0.0, 0.0])
    f = np.hypot(F, mass * g)
    assert fa.thetas[3] == pytest.approx(np.arctan2(a, h) - np.arctan2(F, mass * g), abs=1e-14)
    assert fa.thetas[1] == pytest.approx(np.arctan2(a, h) + np.arctan2(F, mass * g), abs=1e-14)
    assert fa.margin == pytest.approx(f * fa.thetas[3], rel=1e-14)
    # push hard enough and the robot tips about that edge
    fa2 = force_angle(rect(a, a, h), np.zeros(3), UP, mass, g, extra_force=[100.0, 0.0, 0.0])
    assert fa2.margin < 0 and np.argmin(fa2.betas) == 3


def test_force_angle_agrees_with_lambda_under_gravity() -> None:
    rng = np.random.default_rng(11)
    for m in (3, 4, 5):
        P, c, up = random_support(rng, m)
        t = tip_over(P, c, up)
        fa = force_angle(P, c, up, 5.0)
        np.testing.assert_array_equal(fa.order, t.order)
        a = P[np.roll(t.order, -1)] - P[t.order]
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        cos_eps = np.sqrt(1.0 - (a @ up) ** 2)  # |P_i up|
        np.testing.assert_allclose(t.lambdas, cos_eps * np.sin(fa.thetas), atol=1e-14)
        # planar support perpendicular to up: lambda_i = sin(theta_i) exactly
        Pf = P.copy()
        Pf[:, 2] = -0.35
        np.testing.assert_allclose(np.sin(force_angle(Pf, c, UP, 5.0).thetas),
                                   tip_over(Pf, c, UP).lambdas, atol=1e-14)
