"""The paper's equations (5), (6), (8), (9) in kinematics.py: identities and structure."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hybrid_qp.kinematics import (
    adjoint,
    arm_end_form,
    arm_rows,
    composite,
    leg_equation,
    limb_end_form,
)
from hybrid_qp.partition import PartitionedSystem, parse_partitions
from hybrid_qp.robot import KinematicsModel
from hybrid_qp.robot.description import parse_description


def _skew(p):
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


@pytest.mark.parametrize("robot", ["silo4", "rover", "hexapod"])
def test_leg_equation_identities(robot, request, random_q):
    model = request.getfixturevalue(f"{robot}_model")
    rng = np.random.default_rng(1)
    for _ in range(20):
        qj = random_q(model, rng)
        for i, li in enumerate(model.limbs):
            e = leg_equation(model, i, qj)
            n = len(li.chain)
            assert e.F.shape == (6, 6) and e.H.shape == (6, 6)
            assert e.G.shape == (6, n) and e.J.shape == (6, n)
            assert e.joints == li.chain
            np.testing.assert_allclose(e.F @ e.H, np.eye(6), rtol=0, atol=1e-12)
            np.testing.assert_allclose(e.J, -e.H @ e.G, rtol=0, atol=1e-12)
            # F_i = Ad(T_B_Ei) (closed form) and Ad(T)^-1 = Ad(T^-1)
            T = model.T_B_E(i, qj)
            np.testing.assert_allclose(e.F, T.toActionMatrix(), rtol=0, atol=1e-12)
            np.testing.assert_allclose(e.H, T.inverse().toActionMatrix(), rtol=0, atol=1e-12)


def test_adjoint_closed_form():
    rng = np.random.default_rng(0)
    T = pin.exp6(pin.Motion(rng.normal(size=6)))
    A = adjoint(T.rotation, T.translation)
    np.testing.assert_allclose(A[:3, :3], T.rotation, atol=0)
    np.testing.assert_allclose(A[:3, 3:], _skew(T.translation) @ T.rotation, atol=1e-15)
    np.testing.assert_array_equal(A[3:, :3], np.zeros((3, 3)))
    # a twist (v, w) given in the moved frame maps to the reference frame
    v = rng.normal(size=6)
    np.testing.assert_allclose(A @ v, T.act(pin.Motion(v)).vector, atol=1e-14)


@pytest.mark.parametrize("robot", ["silo4", "rover", "hexapod"])
def test_composite_block_structure_and_eq6(robot, request, random_q):
    model = request.getfixturevalue(f"{robot}_model")
    rng = np.random.default_rng(2)
    qj = random_q(model, rng)
    c = composite(model, qj)
    ell = len(model.legs)
    nq = sum(len(li.chain) for li in model.legs)
    assert c.legs == tuple(li.limb.name for li in model.legs)
    assert c.I.shape == (6 * ell, 6) and c.F.shape == (6 * ell, 6 * ell)
    assert c.G.shape == (6 * ell, nq) and c.H.shape == c.F.shape and c.J.shape == c.G.shape
    np.testing.assert_array_equal(c.joints, np.concatenate([li.chain for li in model.legs]))
    col = 0
    for k, li in enumerate(model.legs):
        e = leg_equation(model, li, qj)
        n = len(li.chain)
        rows = slice(6 * k, 6 * k + 6)
        np.testing.assert_array_equal(c.I[rows], np.eye(6))
        np.testing.assert_array_equal(c.F[rows, rows], e.F)
        np.testing.assert_array_equal(c.H[rows, rows], e.H)
        np.testing.assert_array_equal(c.G[rows, col:col + n], e.G)
        np.testing.assert_array_equal(c.J[rows, col:col + n], e.J)
        off = np.ones(6 * ell, dtype=bool)
        off[rows] = False
        assert not c.F[off][:, rows].any() and not c.H[off][:, rows].any()
        offc = np.ones(nq, dtype=bool)
        offc[col:col + n] = False
        assert not c.G[rows][:, offc].any() and not c.J[rows][:, offc].any()
        col += n
    # (8) then (6): u_e' = H I u_b' + J q'  implies  I u_b' = F u_e' + G q'
    H, J = limb_end_form(model, qj)
    np.testing.assert_array_equal(H, c.H)
    for _ in range(10):
        u_b = rng.normal(size=6)
        qd = rng.normal(size=nq)
        u_e = H @ c.I @ u_b + J @ qd
        np.testing.assert_allclose(c.F @ u_e + c.G @ qd, c.I @ u_b, rtol=0, atol=1e-12)
    # a subset of legs (a walking phase with one swing leg)
    sub = composite(model, qj, model.legs[1:])
    assert sub.F.shape == (6 * (ell - 1), 6 * (ell - 1))
    np.testing.assert_array_equal(sub.F, c.F[6:, 6:])


def test_arm_end_form_eq9_on_the_rover_arm(rover_model, random_q):
    m = rover_model
    arm = m.arms[0]
    assert arm.limb.name == "arm" and len(arm.chain) == 3
    rng = np.random.default_rng(9)
    for _ in range(10):
        qj = random_q(m, rng)
        Hk, Jk = arm_end_form(m, "arm", qj)
        T_B_A = m.T_B_E("arm", qj)
        np.testing.assert_allclose(Hk, T_B_A.inverse().toActionMatrix(), rtol=0, atol=1e-12)
        assert Jk.shape == (6, 3)
        # u_ak' = H_k u_b' + J_k q_k' is the arm-end twist in the world: compare with the
        # world-frame twist of the arm-end frame (Pinocchio LOCAL_WORLD_ALIGNED) rotated in.
        u_b = rng.normal(size=6)
        qd = np.zeros(m.n_joints)
        qd[list(arm.chain)] = rng.normal(size=3)
        u_a = Hk @ u_b + Jk @ qd[list(arm.chain)]
        Jw = m.frame_jacobian("arm/end", qj, None, pin.LOCAL_WORLD_ALIGNED)
        tw = Jw @ np.concatenate([u_b, qd])
        R = T_B_A.rotation
        np.testing.assert_allclose(R @ u_a[:3], tw[:3], atol=1e-12)
        np.testing.assert_allclose(R @ u_a[3:], tw[3:], atol=1e-12)
        # yaw (vertical axis) and the two pitch joints (parallel axes, distinct lever arms)
        assert np.linalg.matrix_rank(Jk, tol=1e-9) == 3


def test_arm_end_form_is_identity_when_the_arm_end_is_at_B():
    """The paper's remark: H_k = I_6 when the arm-end frame coincides with B."""
    base = {
        "name": "probe",
        "body": {"mass": 1.0, "size": [0.1, 0.1, 0.1]},
        "limbs": [
            {"name": "leg", "kind": "leg", "mount": {"xyz": [0, 0, -0.1]},
             "joints": [{"name": "j", "role": "active", "dh": [0, 0, 0.1, 0], "lower": -1,
                         "upper": 1, "velocity": 1}],
             "end": {"kind": "foot"}},
            {"name": "arm", "kind": "arm", "mount": {"xyz": [0, 0, 0]},
             "joints": [{"name": "j", "role": "active", "dh": [0, 0, 0, 0], "lower": -1,
                         "upper": 1, "velocity": 1}],
             "end": {"kind": "hand"}},
        ],
    }
    m = KinematicsModel(parse_description(base))
    Hk, Jk = arm_end_form(m, "arm", np.zeros(2))
    np.testing.assert_allclose(Hk, np.eye(6), atol=1e-15)
    np.testing.assert_allclose(Jk[:, 0], [0, 0, 0, 0, 0, 1], atol=1e-15)
    Hk, _ = arm_end_form(m, "arm", np.array([0.0, 0.5]))
    assert np.abs(Hk - np.eye(6)).max() > 0.1


def test_silo4_leg_ends_at_q0(silo4_model):
    """silo4.toml's notes: contacts 0.3245 m below B, track b = 0.89 m, E_i z up."""
    m = silo4_model
    notes = m.description.notes
    assert "0.3245" in notes["nominal_height"] and "0.89" in notes["track_width"]
    P = np.array([m.T_B_E(i, m.q0).translation for i in range(4)])
    # closed form: 0.25 sin 20 - 0.30 - 0.05 - 0.06 and 0.15 + 0.06 + 0.25 cos 20
    z = 0.25 * np.sin(np.radians(20)) - 0.41
    y = 0.21 + 0.25 * np.cos(np.radians(20))
    np.testing.assert_allclose(P[:, 2], z, atol=1e-12)
    assert abs(z + 0.3245) < 1e-5
    np.testing.assert_allclose(P, [[0.25, y, z], [0.25, -y, z], [-0.25, y, z], [-0.25, -y, z]],
                               atol=1e-12)
    assert abs(2 * y - 0.89) < 1e-3
    for i, name in enumerate(["leg1", "leg2", "leg3", "leg4"]):
        R = m.T_B_E(name, m.q0).rotation
        left = i in (0, 2)
        np.testing.assert_allclose(R[:, 2], [0, 0, 1], atol=1e-12)  # z up
        np.testing.assert_allclose(R[:, 1], [0, 1 if left else -1, 0], atol=1e-12)  # axle out
        np.testing.assert_allclose(R[:, 0], [1 if left else -1, 0, 0], atol=1e-12)


def test_rover_leg_ends_at_q0(rover_model):
    """rover.toml: contacts 0.18 m below B, half track 0.20 m, x at +-0.25 m and 0."""
    m = rover_model
    expect = {"lf": (0.25, 0.2), "lm": (0.0, 0.2), "lr": (-0.25, 0.2),
              "rf": (0.25, -0.2), "rm": (0.0, -0.2), "rr": (-0.25, -0.2)}
    for name, (x, y) in expect.items():
        T = m.T_B_E(name, m.q0)
        np.testing.assert_allclose(T.translation, [x, y, -0.18], atol=1e-12)
        s = 1.0 if y > 0 else -1.0
        np.testing.assert_allclose(T.rotation, np.diag([s, s, 1.0]), atol=1e-12)
        # wheel hub = carrier origin, one radius above the contact point
        hub = m.frame_pose(f"{name}/carrier", m.q0).translation
        np.testing.assert_allclose(hub, [x, y, -0.18 + 0.065], atol=1e-12)
        # the axle (carrier z) points out of the body
        np.testing.assert_allclose(m.frame_pose(f"{name}/carrier", m.q0).rotation[:, 2],
                                   [0, s, 0], atol=1e-12)
    assert m.total_mass == pytest.approx(15.0, abs=1e-12)
    assert [j.role for j in m.limb_index("lm").limb.joints] == ["passive", "locked", "wheel"]
    assert [j.role for j in m.limb_index("arm").limb.joints] == ["active"] * 3


@pytest.mark.parametrize("robot", ["rover_model", "mm_model"])
def test_arm_rows_against_finite_differences_of_the_arm_end_pose(robot, request, random_q):
    """Eq. (9) world-aligned (arm_rows), and the arm rows of (10) built from it, against
    central differences of the arm-end pose in W while the body moves on SE(3) with a body
    twist and the arm joints move: an independent reference (poses only, no Jacobian)."""
    m = request.getfixturevalue(robot)
    rng = np.random.default_rng(17)
    h = 1e-6
    arm = m.arms[0]
    ch = list(arm.chain)
    for _ in range(8):
        qj = random_q(m, rng)
        T = pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-0.4, 0.4, 3)), rng.normal(size=3))
        v_B = rng.normal(size=6)
        qd = np.zeros(m.n_joints)
        qd[ch] = rng.normal(size=len(ch))

        def pose(s, T=T, qj=qj, v_B=v_B, qd=qd):
            return m.frame_pose(arm.end_frame, qj + s * qd, m.integrate_base(T, v_B, s))

        P1, P0 = pose(h), pose(-h)
        v_fd = (P1.translation - P0.translation) / (2 * h)
        w_fd = pin.log3(P1.rotation @ P0.rotation.T) / (2 * h)
        ar = arm_rows(m, qj, T.rotation)
        u_aW = ar.H[:6] @ v_B + ar.J[:6] @ qd[ar.joints]
        np.testing.assert_allclose(u_aW, np.concatenate([v_fd, w_fd]), atol=1e-7)
        # the arm rows of M z = 0 with z = (xi_b, ..., u_aW, ..., q')
        parts = parse_partitions({"modes": {"m": {
            "actuated": [f"{arm.limb.name}.{m.joints[k].name}" for k in ch
                         if m.joints[k].role == "active"],
            "desired": [], "unknown": [], "known": "rest"}}}, m)
        sys = PartitionedSystem.build(m, parts.get("m"), qj, T.rotation)
        zs = sys.z_slices
        z = np.zeros(sys.M.shape[1])
        z[zs.body] = np.linalg.solve(sys.T_b, v_B)           # world / Euler-angle rates
        z[zs.arm_end(0)] = np.concatenate([v_fd, w_fd])
        z[zs.joints] = qd[sys.joints]
        rows = slice(6 * len(m.legs), 6 * len(m.legs) + 6)
        assert np.max(np.abs(sys.M[rows] @ z)) < 1e-6
