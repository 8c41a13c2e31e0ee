"""KinematicsModel (robot/model.py) against finite differences on SE(3).

The base is perturbed on the manifold, ``T_W_B exp(h e_k)`` (a body twist in B, Pinocchio
LOCAL), every joint by ``q + h e_k``; leg-end twists in E_i are central differences of
``log6(T_W_E(x)^-1 T_W_E(x + h d))`` with ``T_W_E = T_W_B T_B_E``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hybrid_qp.exceptions import DescriptionError
from hybrid_qp.kinematics import leg_equation

H = 1e-5  # central-difference step [m, rad]; truncation ~H^2, rounding ~1e-16/H


def _random_pose(rng: np.random.Generator) -> pin.SE3:
    return pin.exp6(pin.Motion(rng.normal(size=6)))


def _end_poses(model, qj, T_W_B):
    model.update(qj, T_W_B)
    return [pin.SE3(model.data.oMf[li.end_frame]) for li in model.limbs]


def _fd_end_twists(model, qj, T_W_B, v_B, qj_dot):
    """Central-difference leg-end twists (in E_i) along the direction (v_B, qj_dot)."""
    E0 = _end_poses(model, qj, T_W_B)
    plus = _end_poses(model, qj + H * qj_dot, T_W_B * pin.exp6(pin.Motion(H * v_B)))
    minus = _end_poses(model, qj - H * qj_dot, T_W_B * pin.exp6(pin.Motion(-H * v_B)))
    return [(pin.log6(e0.actInv(p)).vector - pin.log6(e0.actInv(m)).vector) / (2 * H)
            for e0, p, m in zip(E0, plus, minus)]


def _fd_end_jacobians(model, qj, T_W_B):
    """(6, 6 + n_joints) per limb, columns (v_B, qj_dot) as in end_jacobian."""
    n = 6 + model.n_joints
    cols = []
    for k in range(n):
        d = np.zeros(n)
        d[k] = 1.0
        cols.append(_fd_end_twists(model, qj, T_W_B, d[:6], d[6:]))
    return [np.column_stack([c[i] for c in cols]) for i in range(len(model.limbs))]


@pytest.mark.parametrize("robot", ["silo4", "rover", "hexapod"])
def test_end_jacobian_and_eq5_match_finite_differences(robot, request, random_q):
    model = request.getfixturevalue(f"{robot}_model")
    rng = np.random.default_rng(7)
    for _ in range(3):
        qj = random_q(model, rng)
        T = _random_pose(rng)
        Jfd = _fd_end_jacobians(model, qj, T)
        for i, li in enumerate(model.limbs):
            J = model.end_jacobian(i, qj)  # LOCAL: the base pose T does not enter
            np.testing.assert_allclose(J, Jfd[i], rtol=0, atol=1e-6)
            # joints of other limbs and the wheel spin do not move E_i
            others = [k for k in range(model.n_joints) if k not in li.chain]
            assert np.abs(Jfd[i][:, 6 + np.array(others)]).max() < 1e-8
            e = leg_equation(model, i, qj)
            Jb_fd, Jq_fd = Jfd[i][:, :6], Jfd[i][:, 6 + np.array(li.chain)]
            # eq. (5): F_i = (d u_e / d u_b)^-1, G_i = -F_i (d u_e / d q_i)
            np.testing.assert_allclose(e.F @ Jb_fd, np.eye(6), rtol=0, atol=1e-6)
            np.testing.assert_allclose(e.G, -e.F @ Jq_fd, rtol=0, atol=1e-6)


@pytest.mark.parametrize("robot", ["silo4", "rover", "hexapod"])
def test_fundamental_equation_along_random_motions(robot, request, random_q):
    """u_b' = F_i u_ei' + G_i q_i' for a finite-difference u_ei' of a random motion."""
    model = request.getfixturevalue(f"{robot}_model")
    rng = np.random.default_rng(11)
    for _ in range(5):
        qj = random_q(model, rng)
        T = _random_pose(rng)
        v_B = rng.normal(size=6)
        qj_dot = rng.normal(size=model.n_joints)
        u_e = _fd_end_twists(model, qj, T, v_B, qj_dot)
        for i, li in enumerate(model.limbs):
            e = leg_equation(model, i, qj)
            u_b = e.F @ u_e[i] + e.G @ qj_dot[list(li.chain)]
            np.testing.assert_allclose(u_b, v_B, rtol=0, atol=1e-6)


@pytest.mark.parametrize("robot", ["silo4", "rover", "hexapod"])
def test_com_and_its_jacobian(robot, request, random_q):
    model = request.getfixturevalue(f"{robot}_model")
    rng = np.random.default_rng(5)
    qj = random_q(model, rng)
    T = _random_pose(rng)
    # CoM = mass-weighted mean of the body CoM and every link CoM (given in its D-H frame).
    d = model.description
    total = d.body.mass * T.act(np.asarray(d.body.com))
    for j, name in zip(model.joints, model.joint_names):
        total += j.mass * model.frame_pose(name, qj, T).act(np.asarray(j.com))
    np.testing.assert_allclose(model.com(qj, T), total / d.total_mass, rtol=0, atol=1e-12)
    # Jacobian by central differences, base on SE(3)
    Jc = model.com_jacobian(qj, T)
    assert Jc.shape == (3, 6 + model.n_joints)
    for k in range(6 + model.n_joints):
        dv = np.zeros(6 + model.n_joints)
        dv[k] = H
        Tp = T * pin.exp6(pin.Motion(dv[:6]))
        Tm = T * pin.exp6(pin.Motion(-dv[:6]))
        col = (model.com(qj + dv[6:], Tp) - model.com(qj - dv[6:], Tm)) / (2 * H)
        np.testing.assert_allclose(Jc[:, k], col, rtol=0, atol=1e-6)


def test_integrate_base_closed_forms(silo4_model):
    m = silo4_model
    rng = np.random.default_rng(2)
    T0 = _random_pose(rng)
    # planar arc: forward speed vx and yaw rate wz give a circle of radius vx / wz
    vx, wz, t = 0.3, 0.4, 2.5
    T1 = m.integrate_base(T0, np.array([vx, 0, 0, 0, 0, wz]), t)
    rel = T0.actInv(T1)
    R = vx / wz
    np.testing.assert_allclose(rel.translation,
                               [R * np.sin(wz * t), R * (1 - np.cos(wz * t)), 0.0], atol=1e-12)
    np.testing.assert_allclose(pin.rpy.matrixToRpy(rel.rotation), [0, 0, wz * t], atol=1e-12)
    # screw about the body z axis: a helix
    T2 = m.integrate_base(T0, np.array([0, 0, 0.2, 0, 0, 1.0]), 0.5)
    rel = T0.actInv(T2)
    np.testing.assert_allclose(rel.translation, [0, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(pin.rpy.matrixToRpy(rel.rotation), [0, 0, 0.5], atol=1e-12)
    # agrees with Pinocchio's configuration-space integration of the free-flyer
    v_B = rng.normal(size=6)
    qj = m.q0
    q1 = pin.integrate(m.model, m.full_q(qj, T0), m.full_v(v_B * 0.1, np.zeros(m.n_joints)))
    T3 = m.integrate_base(T0, v_B, 0.1)
    np.testing.assert_allclose(pin.XYZQUATToSE3(q1[:7]).homogeneous, T3.homogeneous,
                               atol=1e-12)
    np.testing.assert_allclose(q1[7:], m.full_q(qj)[7:], atol=0)
    # the body twist is the derivative of the pose
    np.testing.assert_allclose(pin.log6(T0.actInv(m.integrate_base(T0, v_B, 1e-3))).vector,
                               v_B * 1e-3, atol=1e-14)


def test_full_and_split_vectors_round_trip(rover_model, random_q):
    m = rover_model
    rng = np.random.default_rng(4)
    v_B, qd = rng.normal(size=6), rng.normal(size=m.n_joints)
    v = m.full_v(v_B, qd)
    assert v.shape == (m.model.nv,)
    b, j = m.split_v(v)
    np.testing.assert_array_equal(b, v_B)
    np.testing.assert_array_equal(j, qd)
    qj = random_q(m, rng)
    T = _random_pose(rng)
    q = m.full_q(qj, T)
    np.testing.assert_allclose(pin.XYZQUATToSE3(q[:7]).homogeneous, T.homogeneous, atol=1e-15)
    assert m.model.nq == 7 + m.n_joints


@pytest.mark.parametrize("robot", ["silo4", "rover", "hexapod"])
def test_limb_index_by_name_and_unknown_limb(robot, request):
    m = request.getfixturevalue(f"{robot}_model")
    for k, li in enumerate(m.limbs):
        assert m.limb_index(li.limb.name) is m.limbs[k]
    with pytest.raises(DescriptionError, match="no limb named 'nope'") as info:
        m.limb_index("nope")
    err = info.value
    assert (err.field, err.value, err.source) == ("limbs", "nope", m.description.source)
    assert all(li.limb.name in str(err) for li in m.limbs)  # the message lists the limbs


def test_wheel_and_foot_carriers(rover_model, silo4_model):
    """The leg-end rides on the wheel's carrier (the frame before the wheel joint)."""
    for m in (rover_model, silo4_model):
        for li in m.limbs:
            carrier = m.model.frames[li.carrier_frame]
            end = m.model.frames[li.end_frame]
            assert end.parentJoint == carrier.parentJoint
            if li.wheel is not None:  # the carrier joint is the one before the wheel
                wheel_jid = m.model.getJointId(f"{li.limb.name}/{m.joints[li.wheel].name}")
                assert m.model.parents[wheel_jid] == carrier.parentJoint


@pytest.mark.parametrize("robot", ["silo4", "rover", "hexapod"])
def test_frame_positions_are_the_frame_poses_origins(robot, request, random_q):
    model = request.getfixturevalue(f"{robot}_model")
    rng = np.random.default_rng(11)
    frames = [li.end_frame for li in model.limbs]
    for _ in range(20):
        qj = random_q(model, rng)
        T = _random_pose(rng)
        for T_W_B in (T, None):
            got = model.frame_positions(frames, qj, T_W_B)
            want = [model.frame_pose(f, qj, T_W_B).translation for f in frames]
            for g, w in zip(got, want):
                np.testing.assert_array_equal(g, w)  # the same arithmetic, to the bit
            model.frame_positions(frames, random_q(model, rng), T_W_B)
            for g, w in zip(got, want):  # not views of the model's cache
                np.testing.assert_array_equal(g, w)
