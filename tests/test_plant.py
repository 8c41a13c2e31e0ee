"""Tests of hybrid_qp.sim.plant against independent references.

References: a brute-force disc/terrain gap (rim sampled and refined, no use of the plant's
fixed point), a second engine for the resting pose (scipy ``fsolve`` on that gap), closed
forms (straight line, Ackermann circle, tilt on a bump), the model's leg Jacobians for
consistent walking rates, and finite differences of the closure residuals.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
import pinocchio as pin
import pytest
from bench_scripts import bench_module
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import fsolve, minimize_scalar

from hybrid_qp.exceptions import ConfigError
from hybrid_qp.geometry import cross3
from hybrid_qp.robot import KinematicsModel
from hybrid_qp.sim.plant import (
    LIMIT_TOL,
    Measurement,
    Plant,
    PlantOptions,
    PlantState,
    support_margin,
)
from hybrid_qp.sim.plant.contact import disc_fixed_point
from hybrid_qp.sim.plant.support import candidate_triples
from hybrid_qp.sim.terrain import Bump, BumpTerrain, FlatTerrain
from hybrid_qp.tolerances import RATE_TOL

R_WHEEL = 0.06  # SILO4 wheel radius [m]
DT = 0.01


def bumps() -> BumpTerrain:
    """Bumps under and around SILO4's feet at the origin (heights 2-4 cm)."""
    return BumpTerrain([Bump(0.45, 0.45, 0.04, 0.35), Bump(-0.15, -0.5, 0.03, 0.3),
                        Bump(0.2, -0.1, 0.02, 0.4), Bump(-0.4, 0.5, 0.025, 0.25)])


TERRAINS = {"flat": FlatTerrain, "bumps": bumps}


def rpy_pose(xyz: Any, rpy: Any = (0.0, 0.0, 0.0)) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*np.asarray(rpy, dtype=float)),
                   np.asarray(xyz, dtype=float))


def forward_sign(model: KinematicsModel) -> dict[int, float]:
    """Per leg: +1 if the leg-end x axis points forward at q0, -1 if backward."""
    return {i: float(np.sign(model.T_B_E(li.limb.name, model.q0).rotation[0, 0]))
            for i, li in enumerate(model.legs)}


def forward_rates(model: KinematicsModel, omega: float) -> np.ndarray:
    """Wheel rates [rad/s] that roll every wheel forward at rim speed ``r * omega``."""
    qd = np.zeros(model.n_joints)
    for i, s in forward_sign(model).items():
        qd[model.legs[i].wheel] = s * omega
    return qd


def rim_gap(model: KinematicsModel, terrain: Any, leg: int, qj: np.ndarray, T: pin.SE3,
            r: float = R_WHEEL) -> float:
    """Min over the wheel rim of ``z - h(x, y)``: brute-force sampling then refinement."""
    F = model.frame_pose(model.legs[leg].carrier_frame, qj, T)
    hub, u, v = F.translation, F.rotation[:, 0], F.rotation[:, 1]

    def g(th: float | np.ndarray) -> Any:
        th = np.asarray(th, dtype=float)
        p = hub + r * (np.cos(th)[..., None] * u + np.sin(th)[..., None] * v)
        return p[..., 2] - np.asarray(terrain.height(p[..., 0], p[..., 1]))

    th = np.linspace(0.0, 2.0 * math.pi, 721)
    k = int(np.argmin(g(th)))
    step = th[1] - th[0]
    best = minimize_scalar(lambda x: float(g(x)), bounds=(th[k] - step, th[k] + step),
                           method="bounded", options={"xatol": 1e-12})
    return float(best.fun)


def foot_gap(model: KinematicsModel, terrain: Any, leg: int, qj: np.ndarray,
             T: pin.SE3) -> float:
    p = model.frame_pose(model.legs[leg].end_frame, qj, T).translation
    return float(p[2] - terrain.height(p[0], p[1]))


def walking_gap(model: KinematicsModel, terrain: Any, leg: int, qj: np.ndarray,
                T: pin.SE3) -> float:
    """The gap of a walking leg: its locked wheel's rim (radius > 0), else its leg-end."""
    r = float(model.legs[leg].limb.end.radius)
    return rim_gap(model, terrain, leg, qj, T, r) if r > 0.0 \
        else foot_gap(model, terrain, leg, qj, T)


def _with_point_feet(model: KinematicsModel, legs: tuple[str, ...]) -> KinematicsModel:
    """``model`` with the leg ends of ``legs`` of radius 0 (same kinematics): in walking they
    touch with their leg-end origin, a point foot."""
    d = model.description
    limbs = tuple(dataclasses.replace(lb, end=dataclasses.replace(lb.end, kind="foot",
                                                                   radius=0.0))
                  if lb.name in legs else lb for lb in d.limbs)
    return KinematicsModel(dataclasses.replace(d, limbs=limbs))


@pytest.fixture(scope="module")
def point_foot_model(silo4_model: KinematicsModel) -> KinematicsModel:
    """SILO4 with point feet: the plant's contact model before the locked wheel touched with
    its rim."""
    return _with_point_feet(silo4_model, ("leg1", "leg2", "leg3", "leg4"))


@pytest.fixture(scope="module")
def mixed_foot_model(silo4_model: KinematicsModel) -> KinematicsModel:
    """SILO4 with point feet on leg2 and leg4, wheels on leg1 and leg3."""
    return _with_point_feet(silo4_model, ("leg2", "leg4"))


# walking contact models: SILO4's locked wheels, point feet, both
FEET = ("rim", "point", "mixed")


def walking_model(request: Any, feet: str) -> KinematicsModel:
    return request.getfixturevalue({"rim": "silo4_model", "point": "point_foot_model",
                                    "mixed": "mixed_foot_model"}[feet])


def lifted(model: KinematicsModel, q: np.ndarray, leg: int, dz: float = 0.05) -> np.ndarray:
    """``q`` with leg ``leg``'s end raised by about ``dz`` [m] (its hip turned; leg-end z is
    up at q0), so that a leg out of stance is off the ground and does not touch down."""
    q = q.copy()
    name = model.legs[leg].limb.name
    hip = model.joint_names.index(f"{name}/hip")
    J = np.asarray(model.end_jacobian(name, q))
    q[hip] += dz / float(J[2, 6 + hip])
    return q


def consistent_rates(model: KinematicsModel, state: PlantState, v_B: np.ndarray) -> np.ndarray:
    """Active joint rates that keep every stance foot fixed (u_ei' = 0) under body twist v_B.

    For each stance leg the six chain joints (3 active, 3 passive) solve
    ``J_b v_B + J_q q' = 0`` (LOCAL leg-end Jacobian of the model); only the active part is
    commanded, the plant finds the passive part itself.
    """
    qd = np.zeros(model.n_joints)
    for i, li in enumerate(model.legs):
        if not state.stance[i]:
            continue
        J = model.end_jacobian(i, state.qj)
        chain = np.array(li.chain)
        rates = -np.linalg.solve(J[:, 6 + chain], J[:, :6] @ v_B)
        for k, c in enumerate(chain):
            if model.roles[c] == "active":
                qd[c] = rates[k]
    return qd


def yaw_of(T: pin.SE3) -> float:
    return float(pin.rpy.matrixToRpy(T.rotation)[2])


# ---------------------------------------------------------------------------------------
# settle
# ---------------------------------------------------------------------------------------
def test_settle_flat_rolling_puts_all_wheels_down(silo4_model):
    m = silo4_model
    plant = Plant(m, FlatTerrain(0.1))
    guess = rpy_pose([1.0, -2.0, 0.0], [0.05, -0.04, 0.3])
    s = plant.settle(guess, m.q0, "rolling")
    nominal = -m.T_B_E("leg1", m.q0).translation[2]
    assert nominal == pytest.approx(0.3244950, abs=1e-6)
    roll, pitch, yaw = pin.rpy.matrixToRpy(s.T_world_B.rotation)
    assert abs(roll) < 1e-10 and abs(pitch) < 1e-10
    assert yaw == pytest.approx(0.3, abs=1e-10)
    np.testing.assert_allclose(s.T_world_B.translation, [1.0, -2.0, 0.1 + nominal], atol=1e-9)
    assert s.support == (True,) * 4 and s.stance == (True,) * 4
    for i in range(4):
        E = m.frame_pose(m.legs[i].end_frame, s.qj, s.T_world_B).translation
        np.testing.assert_allclose(s.wheel_contacts[i], E, atol=1e-9)  # flat: E is the contact
        assert abs(rim_gap(m, plant.terrain, i, s.qj, s.T_world_B)) < 1e-9
    assert all(F is None for F in s.footholds)
    assert plant.rolling_sign == (1.0, 1.0, 1.0, 1.0)  # SILO4: a x n agrees with x_E


@pytest.mark.parametrize("feet", FEET)
def test_settle_walking_plants_footholds_on_terrain(request, feet):
    m = walking_model(request, feet)
    terrain = bumps()
    plant = Plant(m, terrain)
    s = plant.settle(rpy_pose([0.0, 0.0, 0.3]), m.q0, "walking", stance=(True, True, False, True))
    assert s.stance == (True, True, False, True) and s.footholds[2] is None
    for i in (0, 1, 3):
        F = s.footholds[i]
        E = m.frame_pose(m.legs[i].end_frame, s.qj, s.T_world_B)
        np.testing.assert_allclose(F.translation, E.translation, atol=1e-9)
        np.testing.assert_allclose(F.rotation, E.rotation, atol=1e-12)
        if m.legs[i].limb.end.radius == 0.0:  # a point foot: its origin is on the terrain
            assert F.translation[2] == pytest.approx(terrain.height(*F.translation[:2]),
                                                     abs=1e-12)
            assert abs(foot_gap(m, terrain, i, s.qj, s.T_world_B)) < 1e-9
            assert s.wheel_contacts[i] is None
        else:  # the locked wheel's rim touches, at its contact point
            assert abs(rim_gap(m, terrain, i, s.qj, s.T_world_B)) < 1e-9
            c = s.wheel_contacts[i]
            assert c[2] == pytest.approx(terrain.height(c[0], c[1]), abs=1e-9)
            hub = m.frame_pose(m.legs[i].carrier_frame, s.qj, s.T_world_B).translation
            assert np.linalg.norm(c - hub) == pytest.approx(R_WHEEL, abs=1e-12)
    assert s.wheel_contacts[2] is None


# ---------------------------------------------------------------------------------------
# contact closure on random sequences
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("terrain_name", ["flat", "bumps"])
def test_rolling_random_commands_keep_wheels_on_terrain(silo4_model, terrain_name):
    m = silo4_model
    terrain = TERRAINS[terrain_name]()
    plant = Plant(m, terrain)
    s = plant.settle(rpy_pose([0.0, 0.0, 0.3]), m.q0, "rolling")
    rng = np.random.default_rng(7)
    active = np.array(m.roles) == "active"
    passive = np.array(m.roles) == "passive"
    q_passive = s.qj[passive].copy()
    for _ in range(120):
        qd = forward_rates(m, 2.0) + rng.normal(0.0, 0.3, m.n_joints) * (np.array(m.roles)
                                                                           == "wheel")
        qd[active] = rng.normal(0.0, 0.05, active.sum())
        res = plant.step(s, qd, DT)
        s = res.state
        assert res.converged and res.limit_violations == 0
        # a carrying wheel is on the ground within carry_tol (three of them exactly)
        assert res.height_error <= plant.options.carry_tol
        assert np.isfinite(s.qj).all() and np.isfinite(s.T_world_B.homogeneous).all()
        np.testing.assert_array_equal(s.qj[passive], q_passive)  # locked while rolling
        exact = 0
        for i in range(4):
            gap = rim_gap(m, terrain, i, s.qj, s.T_world_B)
            assert gap >= -1e-6  # no wheel penetrates
            if s.support[i]:
                assert abs(gap) <= plant.options.carry_tol + 1e-9
                exact += abs(gap) <= 1e-6
                assert s.wheel_contacts[i][2] == pytest.approx(
                    terrain.height(*s.wheel_contacts[i][:2]), abs=plant.options.carry_tol)
            else:
                assert gap > 1e-6 and m.legs[i].limb.name in res.lifted
        assert sum(s.support) >= 3  # unequal legs or bumps: a rigid robot rocks onto 3
        assert exact >= 3  # the hard triple touches exactly


@pytest.mark.parametrize("feet", FEET)
@pytest.mark.parametrize("terrain_name", ["flat", "bumps"])
def test_walking_random_commands_keep_feet_on_terrain(request, terrain_name, feet):
    m = walking_model(request, feet)
    terrain = TERRAINS[terrain_name]()
    plant = Plant(m, terrain)
    s = plant.settle(rpy_pose([0.0, 0.0, 0.3]), m.q0, "walking", stance=(True, True, True, False))
    rng = np.random.default_rng(11)
    active = np.array(m.roles) == "active"
    passive = np.array(m.roles) == "passive"
    lo, hi = m.lower[passive], m.upper[passive]
    stances = ([(True, True, True, False)] * 40 + [(True,) * 4] * 40
               + [(False, True, True, True)] * 40)
    for stance in stances:
        qd = np.zeros(m.n_joints)
        qd[active] = rng.normal(0.0, 0.05, active.sum())
        res = plant.step(s, qd, DT, stance=stance)
        s = res.state
        assert res.converged
        assert res.height_error <= plant.options.carry_tol
        assert np.isfinite(s.qj).all() and np.isfinite(s.T_world_B.homogeneous).all()
        assert np.all(s.qj[passive] >= lo - 1e-12) and np.all(s.qj[passive] <= hi + 1e-12)
        for i in range(4):
            gap = walking_gap(m, terrain, i, s.qj, s.T_world_B)
            assert gap >= -1e-6  # no leg end penetrates, in stance or not
            if not stance[i]:
                # a free foot is in the air, or the step pushed it down: it touched down
                # (blocked at the terrain, now in stance)
                touched = m.legs[i].limb.name in res.touched_down
                assert (s.footholds[i] is not None) == touched == s.stance[i]
                if not touched:
                    continue
            if s.support[i]:
                assert abs(gap) <= plant.options.carry_tol + 1e-9
                np.testing.assert_allclose(
                    s.footholds[i].translation,
                    m.frame_pose(m.legs[i].end_frame, s.qj, s.T_world_B).translation,
                    atol=plant.options.carry_tol)


# ---------------------------------------------------------------------------------------
# rolling: closed forms
# ---------------------------------------------------------------------------------------
def test_straight_line_on_flat_ground(silo4_model):
    m = silo4_model
    plant = Plant(m, FlatTerrain())
    s0 = plant.settle(rpy_pose([0.0, 0.0, 0.0], [0.0, 0.0, 0.4]), m.q0, "rolling")
    s = s0
    omega, n = 1.5, 200
    for _ in range(n):
        res = plant.step(s, forward_rates(m, omega), DT)
        assert res.contact_residual < 1e-12 and res.converged and res.iterations <= 3
        s = res.state
    theta = omega * n * DT
    d = s.T_world_B.translation - s0.T_world_B.translation
    heading = np.array([math.cos(0.4), math.sin(0.4), 0.0])
    assert d @ heading == pytest.approx(R_WHEEL * theta, abs=1e-9)
    np.testing.assert_allclose(d, R_WHEEL * theta * heading, atol=1e-9)
    np.testing.assert_allclose(s.T_world_B.rotation, s0.T_world_B.rotation, atol=1e-12)
    for i, sg in forward_sign(m).items():
        assert s.qj[m.legs[i].wheel] - s0.qj[m.legs[i].wheel] == pytest.approx(sg * theta)


def test_single_wheel_sign_convention(silo4_model):
    """u_ei'[0] = r * wheel_rate: a positive rate moves a contact along its leg-end x axis."""
    m = silo4_model
    plant = Plant(m, FlatTerrain())
    s = plant.settle(pin.SE3.Identity(), m.q0, "rolling")
    for i, sg in forward_sign(m).items():
        qd = np.zeros(m.n_joints)
        qd[m.legs[i].wheel] = 1.0
        res = plant.step(s, qd, DT)
        dx = res.state.wheel_contacts[i][0] - s.wheel_contacts[i][0]
        assert np.sign(dx) == sg  # x_E forward on the left legs, backward on the right
        assert res.contact_residual > 1e-4  # one wheel alone cannot drive a rigid robot


def test_ackermann_circle(silo4_model):
    """Shoulders steered so every axle line meets the turn centre: the body follows the circle."""
    m = silo4_model
    plant = Plant(m, FlatTerrain())
    R, omega_body = 2.5, 0.02
    q = m.q0.copy()
    # The axle lies along the leg, which turns about the shoulder's vertical axis at the
    # mount (x_m, y_m), so the axle line always passes through the mount. Turning the
    # nominal axle (+y on the left, -y on the right) by psi about z makes that line meet
    # the turn centre (0, R) in B when tan(psi) = x_m / (R - y_m), on both sides.
    for li in m.legs:
        xm, ym = li.limb.mount_xyz[0], li.limb.mount_xyz[1]
        q[li.chain[0]] = math.atan(xm / (R - ym))
    assert q[m.legs[0].chain[0]] == pytest.approx(math.atan(0.25 / 2.35))
    s = plant.settle(pin.SE3.Identity(), q, "rolling")
    centre = np.array([0.0, R])
    qd = np.zeros(m.n_joints)
    for i, sg in forward_sign(m).items():
        li = m.legs[i]
        mount = np.array(li.limb.mount_xyz[:2])
        psi = q[li.chain[0]]
        rot = np.array([[math.cos(psi), -math.sin(psi)], [math.sin(psi), math.cos(psi)]])
        contact = mount + rot @ (m.T_B_E(i, m.q0).translation[:2] - mount)
        np.testing.assert_allclose(s.wheel_contacts[i][:2], contact, atol=1e-9)
        qd[li.wheel] = sg * omega_body * np.linalg.norm(contact - centre) / R_WHEEL
    n = 400
    radii = []
    for _ in range(n):
        res = plant.step(s, qd, DT)
        assert res.contact_residual < 1e-7
        s = res.state
        radii.append(np.linalg.norm(s.T_world_B.translation[:2] - centre))
    speed = omega_body * R
    assert yaw_of(s.T_world_B) / (n * DT) == pytest.approx(speed / R, rel=1e-3)
    np.testing.assert_allclose(radii, R, atol=1e-3)


def test_wheel_on_bump_tilts_body_as_hand_calculation(silo4_model):
    """Leg1's wheel on a 5 cm bump: the robot rests on a triangle, the diagonal neighbour lifts."""
    m = silo4_model
    H = 0.05
    E1 = m.T_B_E("leg1", m.q0).translation
    terrain = BumpTerrain([Bump(E1[0], E1[1], H, 0.45)])
    plant = Plant(m, terrain)
    s = plant.settle(rpy_pose([0.0, 0.0, 0.3]), m.q0, "rolling")
    lifted = [m.legs[i].limb.name for i in range(4) if not s.support[i]]
    assert lifted in (["leg2"], ["leg3"])  # the high diagonal leg1-leg4 carries
    assert s.support[0] and s.support[3]
    roll, pitch, yaw = pin.rpy.matrixToRpy(s.T_world_B.rotation)
    hub = m.frame_pose(m.legs[0].carrier_frame, m.q0).translation  # (0.25, 0.445, -0.2645)
    # hand calculation: wheels on flat ground touch r below their hub (axle horizontal for
    # pitch, cos(roll) for roll); leg1 touches the bump top at height H.
    if lifted == ["leg3"]:
        track = 2.0 * hub[1]
        phi = math.asin(H / track)
        z_hand = (R_WHEEL - hub[2]) * math.cos(phi) + hub[1] * math.sin(phi)
        assert roll == pytest.approx(phi, rel=0.01) and abs(pitch) < 1e-9
    else:
        base = 2.0 * hub[0]
        th = math.asin(H / base)
        z_hand = (R_WHEEL - hub[2]) * math.cos(th) + hub[0] * math.sin(th)
        assert pitch == pytest.approx(-th, rel=0.02) and abs(roll) < 1e-9
    assert s.T_world_B.translation[2] == pytest.approx(z_hand, abs=2e-4)
    k = int(np.flatnonzero(~np.array(s.support))[0])
    assert rim_gap(m, terrain, k, s.qj, s.T_world_B) == pytest.approx(H, rel=0.02)
    # second engine: fsolve on the brute-force rim gaps of the three carrying wheels
    carry = [i for i in range(4) if s.support[i]]

    def gaps(x: np.ndarray) -> list[float]:
        T = rpy_pose([0.0, 0.0, x[0]], [x[1], x[2], 0.0])
        return [rim_gap(m, terrain, i, m.q0, T) for i in carry]

    x = fsolve(gaps, [0.33, 0.0, 0.0], xtol=1e-13)
    assert np.max(np.abs(gaps(x))) < 1e-8
    assert s.T_world_B.translation[2] == pytest.approx(x[0], abs=1e-7)
    assert roll == pytest.approx(x[1], abs=1e-7) and pitch == pytest.approx(x[2], abs=1e-7)
    assert abs(yaw) < 1e-9 and np.allclose(s.T_world_B.translation[:2], 0.0, atol=1e-9)
    # a step with no command keeps it there; the lifted wheel is reported
    res = plant.step(s, np.zeros(m.n_joints), DT)
    assert res.lifted == tuple(lifted) and res.max_gap == pytest.approx(H, rel=0.03)
    assert res.contact_residual < 1e-12
    np.testing.assert_allclose(res.state.T_world_B.homogeneous, s.T_world_B.homogeneous,
                               atol=1e-12)


def test_rover_six_wheels_roll_straight(rover_model):
    m = rover_model
    r = m.legs[0].limb.end.radius
    plant = Plant(m, FlatTerrain())
    s0 = plant.settle(pin.SE3.Identity(), m.q0, "rolling")
    assert s0.support == (True,) * 6
    s = s0
    for _ in range(50):
        res = plant.step(s, forward_rates(m, 1.0), DT)
        assert res.height_error <= 1e-9 and res.contact_residual < 1e-12
        s = res.state
    d = s.T_world_B.translation - s0.T_world_B.translation
    np.testing.assert_allclose(d, [r * 0.5, 0.0, 0.0], atol=1e-9)


# ---------------------------------------------------------------------------------------
# walking
# ---------------------------------------------------------------------------------------
def test_swing_foot_passive_joints_spring_back_to_neutral(silo4_model):
    m = silo4_model
    plant = Plant(m, FlatTerrain(), PlantOptions(passive_relax=0.1))
    q = m.q0.copy()
    idx = [k for k in m.legs[1].joints if m.roles[k] == "passive"]
    q[idx] = [0.3, -0.2, 0.25]
    s = plant.settle(rpy_pose([0.0, 0.0, 0.3], [0.0, 0.0, 0.0]), lifted(m, q, 1), "walking",
                     stance=(True, False, True, True))
    w = s
    for _ in range(50):  # 0.5 s = 5 time constants with leg2 in the air
        w = plant.step(w, np.zeros(m.n_joints), DT, stance=(True, False, True, True)).state
    np.testing.assert_allclose(w.qj[idx], np.array([0.3, -0.2, 0.25]) * np.exp(-5.0),
                               rtol=1e-6)


@pytest.mark.parametrize("terrain_name", ["flat", "bumps"])
def test_walking_three_feet_zero_rates_stay_still(silo4_model, terrain_name):
    m = silo4_model
    stance = (True, True, True, False)
    plant = Plant(m, TERRAINS[terrain_name]())
    s0 = plant.settle(rpy_pose([0.0, 0.0, 0.3]), lifted(m, m.q0, 3), "walking", stance=stance)
    s = s0
    for _ in range(10):
        res = plant.step(s, np.zeros(m.n_joints), DT)
        assert res.converged and res.contact_residual < 1e-12 and res.height_error < 1e-9
        s = res.state
    np.testing.assert_allclose(s.T_world_B.homogeneous, s0.T_world_B.homogeneous, atol=1e-12)
    np.testing.assert_allclose(s.qj, s0.qj, atol=1e-12)
    for i in range(3):
        np.testing.assert_allclose(s.footholds[i].homogeneous, s0.footholds[i].homogeneous,
                                   atol=1e-12)


@pytest.mark.parametrize("terrain_name", ["flat", "bumps"])
def test_walking_consistent_rates_translate_body(silo4_model, terrain_name):
    m = silo4_model
    plant = Plant(m, TERRAINS[terrain_name]())
    s0 = plant.settle(rpy_pose([0.0, 0.0, 0.3]), m.q0, "walking", stance=(True, False, True, True))
    v = np.array([0.02, -0.01, 0.005])  # body translation rate in W [m/s]
    s = s0
    n = 50
    for _ in range(n):
        v_B = np.concatenate([s.T_world_B.rotation.T @ v, np.zeros(3)])
        res = plant.step(s, consistent_rates(m, s, v_B), DT)
        assert res.converged and res.contact_residual < 1e-6 and res.height_error <= 1e-9
        s = res.state
    d = s.T_world_B.translation - s0.T_world_B.translation
    np.testing.assert_allclose(d, v * n * DT, atol=2e-6)  # Euler error O(dt^2) per step
    rot = pin.log3(s0.T_world_B.rotation.T @ s.T_world_B.rotation)
    assert np.linalg.norm(rot) < 2e-5
    for i in (0, 2, 3):  # the feet did not move
        np.testing.assert_allclose(s.footholds[i].translation, s0.footholds[i].translation,
                                   atol=1e-5)


def test_walking_passive_joints_stop_at_their_limits(silo4_model):
    """Pitching the body 0.8 rad/s over three planted feet needs more than the +-30 deg of
    the passive wrists: they clamp exactly at the limits and the feet then slip."""
    m = silo4_model
    plant = Plant(m, FlatTerrain())
    s = plant.settle(pin.SE3.Identity(), m.q0, "walking", stance=(True, True, True, False))
    passive = np.array(m.roles) == "passive"
    lo, hi = m.lower[passive], m.upper[passive]
    twist = np.array([0.0, 0.0, 0.0, 0.0, 0.8, 0.0])
    residuals = []
    for _ in range(90):
        res = plant.step(s, consistent_rates(m, s, twist), DT)
        s = res.state
        assert res.converged and res.height_error <= 1e-9
        assert np.all(s.qj[passive] >= lo) and np.all(s.qj[passive] <= hi)
        residuals.append(res.contact_residual)
    at_limit = np.isclose(s.qj[passive], lo, atol=1e-12) | np.isclose(s.qj[passive], hi,
                                                                       atol=1e-12)
    assert at_limit.sum() >= 4
    assert max(residuals[:30]) < 1e-5 < 1e-4 < residuals[-1]  # consistent until clamped


@pytest.mark.parametrize("feet", ["rim", "point"])
def test_walking_locked_wheel_rolls_on_its_rim(request, feet):
    """Pitching the body over three planted feet with the coaxial wrist joints (``sole``) at
    their upper limit: leg2's carrier turns with the leg about its axle by -0.03 rad, and
    its locked disc rolls on the rim (contact moved by ``r * angle``, the rim point that
    touched does not slip, no penetration). Point feet: the leg-end origin stays put, and
    the disc it belongs to is in the ground."""
    m = walking_model(request, feet)
    plant = Plant(m, FlatTerrain())
    q = m.q0.copy()
    sole = [m.joint_names.index(f"{li.limb.name}/sole") for li in m.legs]
    q[sole] = m.upper[sole]
    s0 = s = plant.settle(pin.SE3.Identity(), lifted(m, q, 3), "walking",
                          stance=(True, True, True, False))
    twist = np.array([0.0, 0.0, 0.0, 0.0, 0.3, 0.0])
    for _ in range(10):
        res = plant.step(s, consistent_rates(m, s, twist), DT)
        s = res.state
        assert res.converged and res.contact_residual < 5e-5 and res.height_error <= 1e-9
    C0 = m.frame_pose(m.legs[1].carrier_frame, s0.qj, s0.T_world_B)
    C1 = m.frame_pose(m.legs[1].carrier_frame, s.qj, s.T_world_B)
    angle = float(pin.log3(C0.rotation.T @ C1.rotation)[2])  # about the axle
    assert angle == pytest.approx(-0.03, abs=2e-3)
    assert s.qj[sole[1]] == m.upper[sole[1]]
    if feet == "rim":
        c0, c1 = s0.wheel_contacts[1], s.wheel_contacts[1]
        moved = float(np.linalg.norm(c1 - c0))
        assert moved == pytest.approx(R_WHEEL * abs(angle), abs=2e-4)
        m0 = C0.rotation.T @ (c0 - C0.translation)  # the rim point that touched
        assert np.linalg.norm((C1.rotation @ m0 + C1.translation - c0)[:2]) < 2e-4
        assert min(rim_gap(m, plant.terrain, i, s.qj, s.T_world_B) for i in range(3)) > -1e-9
    else:
        E0 = m.frame_pose(m.legs[1].end_frame, s0.qj, s0.T_world_B).translation
        E1 = m.frame_pose(m.legs[1].end_frame, s.qj, s.T_world_B).translation
        assert np.linalg.norm(E1 - E0) < 2e-4
        # same kinematics as SILO4: the touching leg-end origin is r (1 - cos 0.52) = 8 mm up
        # the rim, so SILO4's disc of radius R_WHEEL is 7 mm in the ground
        assert rim_gap(m, plant.terrain, 1, s.qj, s.T_world_B, R_WHEEL) < -5e-3


@settings(max_examples=15, deadline=None)
@given(field=st.lists(st.tuples(st.floats(-0.6, 0.6), st.floats(-0.7, 0.7),
                                st.floats(0.0, 0.08), st.floats(0.15, 0.5)), max_size=4),
       seed=st.integers(0, 2**16), down=st.floats(0.05, 0.3))
def test_a_swing_foot_pushed_down_touches_down_and_never_penetrates(silo4_model, field, seed,
                                                                   down):
    """Random terrains: leg4, out of stance 3 cm up, is driven down (hip) at ``down`` m/s
    until 3 cm past the ground it started above
    with random commands on the other legs; no leg end ever goes into the ground (rim
    clearance >= -1e-6 m): the plant blocks the swing foot at the terrain, where it touches
    down and joins the stance."""
    m = silo4_model
    terrain = BumpTerrain([Bump(*b) for b in field]) if field else FlatTerrain()
    plant = Plant(m, terrain)
    stance = (True, True, True, False)
    s = plant.settle(rpy_pose([0.0, 0.0, 0.3]), lifted(m, m.q0, 3, 0.03), "walking",
                     stance=stance)
    if not all(s.support[:3]):  # the random field left a settle without its three feet
        return
    rng = np.random.default_rng(seed)
    active = np.array(m.roles) == "active"
    hip = m.joint_names.index("leg4/hip")
    touched = False
    gap0 = rim_gap(m, terrain, 3, s.qj, s.T_world_B)  # 3 cm, more when the body settles tilted
    # a random bump under the lifted foot can leave it in the ground before any step (the
    # example field=[(0.25, 0.5, 0.078125, 0.5)]: gap0 = -4.8 cm): not the case under test
    assume(gap0 > 0.0)
    for _ in range(int((gap0 + 0.03) / (down * DT)) + 20):  # 3 cm past the ground: it meets it
        qd = np.zeros(m.n_joints)
        qd[active] = rng.normal(0.0, 0.03, active.sum())
        J = np.asarray(m.end_jacobian("leg4", s.qj))
        qd[hip] = -down / float(J[2, 6 + hip])
        res = plant.step(s, qd, DT, stance=stance)
        s = res.state
        touched |= "leg4" in res.touched_down
        for i in range(4):
            assert rim_gap(m, terrain, i, s.qj, s.T_world_B) >= -1e-6
    assert touched


@pytest.mark.parametrize("feet", FEET)
def test_walking_inconsistent_rates_slip_but_stay_on_terrain(request, feet):
    m = walking_model(request, feet)
    terrain = bumps()
    plant = Plant(m, terrain)
    s = plant.settle(rpy_pose([0.0, 0.0, 0.3]), lifted(m, m.q0, 3), "walking",
                     stance=(True, True, True, False))
    rng = np.random.default_rng(5)
    active = np.array(m.roles) == "active"
    residuals = []
    for _ in range(30):
        qd = np.zeros(m.n_joints)
        qd[active] = rng.normal(0.0, 0.1, active.sum())
        res = plant.step(s, qd, DT)
        s = res.state
        residuals.append(res.contact_residual)
        assert res.converged and res.height_error <= 1e-6
        for i in range(3):
            assert abs(walking_gap(m, terrain, i, s.qj, s.T_world_B)) <= 1e-6
    assert min(residuals) > 1e-7 and max(residuals) > 1e-5


# ---------------------------------------------------------------------------------------
# limits and faults
# ---------------------------------------------------------------------------------------
def test_joint_limit_saturation_is_counted(silo4_model):
    m = silo4_model
    plant = Plant(m, FlatTerrain())
    hip, knee, ankle = (m.joint_names.index(n) for n in ("leg1/hip", "leg2/knee", "leg3/ankle"))
    q = m.q0.copy()
    q[hip] = m.upper[hip] - 0.005
    q[knee] = m.lower[knee] + 0.002
    s = plant.settle(pin.SE3.Identity(), q, "rolling")
    qd = np.zeros(m.n_joints)
    qd[hip], qd[knee] = 1.5, -1.0   # within the 90 deg/s rate limit; exceed by 0.01, 0.008 rad
    qd[ankle] = 100.0               # passive: ignored, never counted
    res = plant.step(s, qd, DT)
    assert res.limit_violations == 2
    assert res.limit_worst == pytest.approx(0.01, abs=1e-12)
    assert res.state.qj[hip] == m.upper[hip] and res.state.qj[knee] == m.lower[knee]
    assert res.state.qj[ankle] == s.qj[ankle]
    assert res.rate_violations == 0
    res2 = plant.step(res.state, np.zeros(m.n_joints), DT)
    assert res2.limit_violations == 0 and res2.limit_worst == 0.0


@pytest.mark.parametrize("mode", ["rolling", "walking"])
def test_joint_rates_saturate_at_their_velocity_limits(silo4_model, mode):
    m = silo4_model
    plant = Plant(m, FlatTerrain())
    s = plant.settle(pin.SE3.Identity(), m.q0, mode)
    j = {n: m.joint_names.index(n) for n in ("leg1/hip", "leg2/knee", "leg3/shoulder",
                                             "leg4/hip", "leg1/ankle", "leg2/wheel")}
    v = m.velocity
    qd = np.zeros(m.n_joints)
    qd[j["leg1/hip"]] = 3.0 * v[j["leg1/hip"]]                  # saturated at +v
    qd[j["leg2/knee"]] = -2.0 * v[j["leg2/knee"]]               # saturated at -v
    qd[j["leg3/shoulder"]] = 0.5 * v[j["leg3/shoulder"]]        # within: as commanded
    qd[j["leg4/hip"]] = (1.0 + 0.5 * RATE_TOL) * v[j["leg4/hip"]]  # round-off: as commanded
    qd[j["leg1/ankle"]] = 10.0 * v[j["leg1/ankle"]]             # passive: never commanded
    qd[j["leg2/wheel"]] = 1.5 * v[j["leg2/wheel"]]              # commanded only in rolling
    res = plant.step(s, qd, DT)
    q1 = res.state.qj
    assert q1[j["leg1/hip"]] == s.qj[j["leg1/hip"]] + v[j["leg1/hip"]] * DT
    assert q1[j["leg2/knee"]] == s.qj[j["leg2/knee"]] - v[j["leg2/knee"]] * DT
    for n in ("leg3/shoulder", "leg4/hip"):
        assert q1[j[n]] == s.qj[j[n]] + qd[j[n]] * DT  # bit-identical
    assert res.state.qj_dot[j["leg1/hip"]] == pytest.approx(v[j["leg1/hip"]], rel=1e-9)
    saturated = ["leg1/hip", "leg2/knee"]
    if mode == "rolling":
        assert q1[j["leg2/wheel"]] == s.qj[j["leg2/wheel"]] + v[j["leg2/wheel"]] * DT
        saturated.append("leg2/wheel")
    else:
        assert q1[j["leg2/wheel"]] == s.qj[j["leg2/wheel"]]  # locked: the foot
    assert res.rate_saturated == tuple(n for n in m.joint_names if n in saturated)
    assert res.rate_violations == len(saturated)
    assert res.rate_worst == pytest.approx(3.0, rel=1e-12)
    assert res.limit_violations == 0
    # commands within the limits: executed bit for bit, nothing counted
    qd_ok = np.where(np.abs(qd) > v * (1.0 + RATE_TOL), 0.5 * v, qd)
    res_ok = plant.step(s, qd_ok, DT)
    active = np.array(m.roles) == "active"
    np.testing.assert_array_equal(res_ok.state.qj[active], s.qj[active] + qd_ok[active] * DT)
    assert res_ok.rate_violations == 0 and res_ok.rate_saturated == ()
    assert res_ok.rate_worst == pytest.approx(1.0 + 0.5 * RATE_TOL, rel=1e-12)


@pytest.mark.parametrize("faults", [True, False])
def test_stuck_joint_ignores_its_command_in_window(silo4_model, faults):
    m = silo4_model
    opts = PlantOptions(stuck_joint="leg1/knee", stuck_start=0.045, stuck_end=0.095,
                        faults=faults)
    plant = Plant(m, FlatTerrain(), opts)
    k = m.joint_names.index("leg1/knee")
    s = plant.settle(pin.SE3.Identity(), m.q0, "rolling")
    qd = np.zeros(m.n_joints)
    qd[k] = 0.1
    moves = []
    for _ in range(20):
        res = plant.step(s, qd, DT)
        moves.append(res.state.qj[k] - s.qj[k])
        s = res.state
    moved = np.abs(np.array(moves)) > 0.0
    expected = np.ones(20, dtype=bool)
    if faults:
        expected[5:10] = False  # steps starting at t = 0.05 .. 0.09
    np.testing.assert_array_equal(moved, expected)
    assert s.qj[k] == pytest.approx(m.q0[k] + 0.1 * DT * expected.sum())


def test_wheel_slip_reduces_travel(silo4_model):
    m = silo4_model
    travel = {}
    for slip in (0.0, 0.25):
        plant = Plant(m, FlatTerrain(), PlantOptions(wheel_slip=slip))
        s0 = plant.settle(pin.SE3.Identity(), m.q0, "rolling")
        s = s0
        for _ in range(100):
            s = plant.step(s, forward_rates(m, 1.0), DT).state
        travel[slip] = s.T_world_B.translation[0] - s0.T_world_B.translation[0]
        assert abs(s.qj[m.legs[0].wheel] - s0.qj[m.legs[0].wheel] - 1.0) < 1e-12
    assert travel[0.0] == pytest.approx(R_WHEEL * 1.0, abs=1e-9)
    assert travel[0.25] == pytest.approx(0.75 * R_WHEEL * 1.0, abs=1e-9)
    # noisy slip: reproducible with a seed, off with faults=False
    runs = []
    for seed in (3, 3, 4):
        plant = Plant(m, FlatTerrain(), PlantOptions(wheel_slip=0.2, wheel_slip_noise=0.05,
                                                    slip_seed=seed))
        s = plant.settle(pin.SE3.Identity(), m.q0, "rolling")
        for _ in range(50):
            s = plant.step(s, forward_rates(m, 1.0), DT).state
        runs.append(s.T_world_B.translation.copy())
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])
    assert runs[0][0] == pytest.approx(0.8 * R_WHEEL * 0.5, rel=0.05)
    plant = Plant(m, FlatTerrain(), PlantOptions(wheel_slip=0.5, faults=False))
    s0 = plant.settle(pin.SE3.Identity(), m.q0, "rolling")
    s = plant.step(s0, forward_rates(m, 1.0), DT).state
    assert s.T_world_B.translation[0] == pytest.approx(R_WHEEL * DT, abs=1e-12)


def test_imu_noise_only_changes_the_measurement(silo4_model):
    m = silo4_model
    terrain = bumps()
    sigma = 0.01
    noisy = Plant(m, terrain, PlantOptions(imu_noise=sigma, imu_seed=3))
    clean = Plant(m, terrain)
    s = noisy.settle(rpy_pose([0.1, 0.0, 0.3]), m.q0, "rolling")
    s_clean = clean.settle(rpy_pose([0.1, 0.0, 0.3]), m.q0, "rolling")
    np.testing.assert_array_equal(s.T_world_B.homogeneous, s_clean.T_world_B.homogeneous)
    true_rpy = pin.rpy.matrixToRpy(s.T_world_B.rotation)
    meas = [noisy.measure(s) for _ in range(2000)]
    assert all(isinstance(x, Measurement) for x in meas[:3])
    d = np.array([[x.roll - true_rpy[0], x.pitch - true_rpy[1], x.yaw - true_rpy[2]]
                  for x in meas])
    assert np.all(np.abs(d[:, 2]) < 1e-12)  # yaw is not perturbed
    assert np.abs(d[:, :2].mean(axis=0)).max() < 4 * sigma / math.sqrt(len(meas))
    np.testing.assert_allclose(d[:, :2].std(axis=0), sigma, rtol=0.08)
    x = meas[0]
    np.testing.assert_allclose(x.T_world_B.rotation, pin.rpy.rpyToMatrix(x.roll, x.pitch, x.yaw),
                               atol=1e-12)
    np.testing.assert_array_equal(x.T_world_B.translation, s.T_world_B.translation)
    np.testing.assert_array_equal(x.qj, s.qj)
    assert x.stance == s.stance and x.t == s.t and x.mode == s.mode
    # stepping with a noisy IMU gives the same true states
    a, b = s, s_clean
    for _ in range(5):
        noisy.measure(a)
        a = noisy.step(a, forward_rates(m, 1.0), DT).state
        b = clean.step(b, forward_rates(m, 1.0), DT).state
    np.testing.assert_array_equal(a.T_world_B.homogeneous, b.T_world_B.homogeneous)
    off = Plant(m, terrain, PlantOptions(imu_noise=sigma, faults=False)).measure(s)
    assert (off.roll, off.pitch, off.yaw) == pytest.approx(tuple(true_rpy), abs=1e-15)


# ---------------------------------------------------------------------------------------
# mode and stance changes, failures
# ---------------------------------------------------------------------------------------
def test_mode_and_stance_changes(silo4_model):
    m = silo4_model
    # passive joints held during the swing, so that lowering the foot retraces its path
    plant = Plant(m, FlatTerrain(), PlantOptions(passive_relax=0.0))
    s = plant.settle(rpy_pose([0.0, 0.0, 0.3], [0.0, 0.0, 0.2]), m.q0, "rolling")
    wheels = [li.wheel for li in m.legs]
    passive = np.array(m.roles) == "passive"
    # rolling -> walking: footholds at the leg-end frames, wheels locked, the discs still
    # touching at the same points
    res = plant.step(s, forward_rates(m, 3.0), DT, mode="walking")
    w = res.state
    assert w.mode == "walking"
    np.testing.assert_array_equal(w.qj[wheels], s.qj[wheels])
    for i in range(4):
        E = m.frame_pose(m.legs[i].end_frame, s.qj, s.T_world_B)
        np.testing.assert_allclose(w.footholds[i].homogeneous, E.homogeneous, atol=1e-9)
        np.testing.assert_allclose(w.wheel_contacts[i], s.wheel_contacts[i], atol=1e-9)
    np.testing.assert_allclose(w.T_world_B.homogeneous, s.T_world_B.homogeneous, atol=1e-9)
    # four feet: shift the body 2 cm towards leg3 (left back), into the triangle of legs
    # 1, 3, 4, with consistent rates (as a crawl gait does before lifting leg2)
    v = np.array([-0.1, 0.1, 0.0])
    p0 = w.T_world_B.translation.copy()
    for _ in range(20):
        v_B = np.concatenate([w.T_world_B.rotation.T @ v / math.sqrt(2.0), np.zeros(3)])
        res = plant.step(w, consistent_rates(m, w, v_B), DT)
        assert res.converged and res.contact_residual < 1e-6 and res.lifted == ()
        w = res.state
    np.testing.assert_allclose(w.T_world_B.translation - p0, 0.2 * v / math.sqrt(2.0),
                               atol=5e-5)  # Euler error of the joint rates at 0.1 m/s
    # swing leg2: foothold released, its joints follow the command, its foot lifts
    hip2 = m.joint_names.index("leg2/hip")
    qd = np.zeros(m.n_joints)
    qd[hip2] = 0.5
    for _ in range(10):
        res = plant.step(w, qd, DT, stance=(True, False, True, True))
        w = res.state
        assert res.converged and res.contact_residual < 1e-9
    assert w.footholds[1] is None and w.wheel_contacts[1] is None
    assert w.stance == (True, False, True, True)
    assert w.qj[hip2] == pytest.approx(s.qj[hip2] + 0.05, abs=0.02)
    E2 = m.frame_pose(m.legs[1].end_frame, w.qj, w.T_world_B)
    assert E2.translation[2] > 0.01
    # entering stance: planted at the current leg-end pose, its contact the lowest point of
    # its disc; that wheel is above the ground, so it stays lifted while the others carry
    res = plant.step(w, np.zeros(m.n_joints), DT, stance=(True,) * 4)
    np.testing.assert_allclose(res.state.T_world_B.homogeneous, w.T_world_B.homogeneous,
                               atol=1e-12)
    F = res.state.footholds[1]
    np.testing.assert_allclose(F.homogeneous, E2.homogeneous, atol=1e-9)
    gap2 = rim_gap(m, plant.terrain, 1, w.qj, w.T_world_B)
    assert 0.01 < gap2 <= E2.translation[2] + 1e-12
    assert res.state.wheel_contacts[1][2] == pytest.approx(gap2, abs=1e-9)
    assert res.lifted == ("leg2",) and res.max_gap == pytest.approx(gap2, abs=1e-9)
    # lower it back: it touches again and carries
    w = res.state
    for _ in range(10):
        qd[hip2] = -0.5
        res = plant.step(w, qd, DT)
        w = res.state
    assert res.lifted == () and w.support == (True,) * 4
    # walking -> rolling: footholds dropped, passive joints locked where they are
    res = plant.step(w, forward_rates(m, 1.0), DT, mode="rolling")
    r = res.state
    assert all(F is None for F in r.footholds) and all(c is not None for c in r.wheel_contacts)
    np.testing.assert_array_equal(r.qj[passive], w.qj[passive])
    assert res.converged and res.height_error <= 1e-6


def _wound(model: KinematicsModel) -> np.ndarray:
    """q0 with every wrist turned (the coaxial ``sole`` joint rolls the leg-end origin 0.25
    rad up the rim: it sits r (1 - cos 0.25) = 1.9 mm above the disc's lowest point)."""
    q = model.q0.copy()
    for li in model.legs:
        for name, v in (("ankle", 0.25), ("heel", -0.15), ("sole", 0.25)):
            q[model.joint_names.index(f"{li.limb.name}/{name}")] = v
    return q


def _moved(a: PlantState, b: PlantState) -> tuple[float, float]:
    """Body translation [m] and rotation [rad] from state ``a`` to state ``b``."""
    return (float(np.linalg.norm(b.T_world_B.translation - a.T_world_B.translation)),
            float(np.linalg.norm(pin.log3(a.T_world_B.rotation.T @ b.T_world_B.rotation))))


@pytest.mark.parametrize("terrain_name", ["flat", "bumps"])
def test_mode_switch_does_not_move_the_body(silo4_model, point_foot_model, terrain_name):
    """Issue 10: a mode switch with no joint command moves the body < 0.5 mm, both ways.

    The locked wheel keeps touching with its rim (the rolling contact). The point-foot model
    (the leg-end origin touches in walking, as the plant had it before) moves the same
    states by more than 0.5 mm (1.3 mm on flat ground, 1.8-1.9 mm and 0.12 deg on the
    bumps): with the wrists turned the leg-end origin is not the disc's lowest point."""
    m = silo4_model
    terrain = TERRAINS[terrain_name]()
    plant, point = Plant(m, terrain), Plant(point_foot_model, terrain)
    zero = np.zeros(m.n_joints)
    guess = rpy_pose([0.0, 0.0, 0.3], [0.0, 0.0, 0.3])
    s = plant.settle(guess, _wound(m), "rolling")
    for _ in range(5):
        s = plant.step(s, forward_rates(m, 2.0), DT).state
    # rolling -> walking
    res = plant.step(s, zero, DT, mode="walking")
    d, a = _moved(s, res.state)
    assert res.converged and res.state.mode == "walking" and res.height_error <= 1e-9
    assert d < 0.5e-3 and a < 1e-5
    assert d < 1e-9 and a < 1e-9  # the previous configuration already closes the contacts
    assert _moved(s, point.step(s, zero, DT, mode="walking").state)[0] > 1e-3
    w = res.state
    for _ in range(3):
        w = plant.step(w, zero, DT).state
    # walking -> rolling
    res = plant.step(w, zero, DT, mode="rolling")
    d, a = _moved(w, res.state)
    assert res.converged and res.state.mode == "rolling" and res.height_error <= 1e-9
    assert d < 0.5e-3 and a < 1e-5
    assert d < 1e-9 and a < 1e-9
    # the old geometry: the point feet of a walking state on the ground, then the discs
    wp = point.settle(guess, _wound(m), "walking")
    assert _moved(wp, plant.step(wp, zero, DT, mode="rolling").state)[0] > 1e-3


class _HoleTerrain:
    """Flat, but undefined (NaN) beyond x = 0.27: a terrain the plant cannot resolve on."""

    def height(self, x: Any, y: Any) -> Any:
        x = np.asarray(x, dtype=float)
        return np.where(x > 0.27, np.nan, 0.0 * x) + 0.0 * np.asarray(y, dtype=float)

    def gradient(self, x: Any, y: Any) -> Any:
        h = self.height(x, y)
        return h * 0.0, h * 0.0

    def normal(self, x: Any, y: Any) -> np.ndarray:
        gx, gy = self.gradient(x, y)
        n = np.stack([-np.asarray(gx), -np.asarray(gy), np.ones_like(np.asarray(gx))], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


def test_failed_closure_never_lets_nan_in(silo4_model):
    m = silo4_model
    plant = Plant(m, _HoleTerrain())
    s = plant.settle(pin.SE3.Identity(), m.q0, "rolling")
    failed = None
    for _ in range(60):
        res = plant.step(s, forward_rates(m, 5.0), DT)
        assert np.isfinite(res.state.T_world_B.homogeneous).all()
        assert np.isfinite(res.state.qj).all()
        assert all(c is None or np.isfinite(c).all() for c in res.state.wheel_contacts)
        if not res.converged:
            failed = (s, res)
            break
        s = res.state
    assert failed is not None
    prev, res = failed
    np.testing.assert_array_equal(res.state.T_world_B.homogeneous, prev.T_world_B.homogeneous)
    assert res.state.t == pytest.approx(prev.t + DT)
    # too few iterations: not converged, still finite
    tight = Plant(m, bumps(), PlantOptions(max_iter=1))
    s = tight.settle(rpy_pose([0.0, 0.0, 0.3]), m.q0, "walking", stance=(True, True, True, False))
    qd = np.zeros(m.n_joints)
    qd[np.array(m.roles) == "active"] = 0.5
    res = tight.step(s, qd, DT)
    assert not res.converged
    assert np.isfinite(res.state.T_world_B.homogeneous).all() and np.isfinite(res.state.qj).all()


# ---------------------------------------------------------------------------------------
# closure Jacobians vs finite differences
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("mode, feet", [("rolling", "rim"), ("walking", "rim"),
                                        ("walking", "point"), ("walking", "mixed")])
def test_closure_jacobians_match_finite_differences(request, mode, feet):
    m = walking_model(request, feet)
    terrain = bumps()
    plant = Plant(m, terrain)
    rng = np.random.default_rng(2)
    s = plant.settle(rpy_pose([0.05, -0.02, 0.3], [0.03, -0.02, 0.4]), m.q0, mode)
    q = s.qj + 0.05 * (np.array(m.roles) != "wheel") * rng.standard_normal(m.n_joints)
    st = plant.contacts.stance([0, 1, 2, 3], mode, "test")
    plant.contacts.targets(s, st, mode)
    if mode == "rolling":
        st.adv = np.column_stack([rng.uniform(0.0, 0.01, 4), np.zeros(4)])
    soft = (True,) * 4
    pr = plant.closure.prepare(q, st, soft)
    T = s.T_world_B * pin.exp6(0.01 * rng.standard_normal(6))
    ev = plant.closure.evaluate(T, q, st, pr, jac=True)
    n = pr.n
    assert n == (6 if mode == "rolling" else 18)
    h = 1e-6
    for c in range(n):
        dx = np.zeros(n)
        dx[c] = h
        vals = []
        for sgn in (1.0, -1.0):
            Tp = T * pin.exp6(sgn * dx[:6])
            qp = q.copy()
            qp[pr.free_idx] += sgn * dx[6:]
            e = plant.closure.evaluate(Tp, qp, st, pr, jac=False)
            vals.append(np.concatenate([e.gap, e.res]))
        fd = (vals[0] - vals[1]) / (2 * h)
        np.testing.assert_allclose(np.concatenate([ev.C[:, c], ev.A[:, c]]), fd, atol=2e-7,
                                   err_msg=f"column {c}")


# ---------------------------------------------------------------------------------------
# small pieces and input errors
# ---------------------------------------------------------------------------------------
def test_support_margin_closed_forms():
    sq = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0], [0.2, 0.1]])
    assert support_margin(sq, np.array([0.0, 0.0])) == pytest.approx(1.0)
    assert support_margin(sq, np.array([0.5, 0.0])) == pytest.approx(0.5)
    assert support_margin(sq, np.array([1.5, 0.0])) == pytest.approx(-0.5)
    tri = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]])
    assert support_margin(tri, np.array([1.0, 1.0])) == pytest.approx(0.0, abs=1e-15)
    assert support_margin(tri[:2], np.array([1.0, 0.0])) == -math.inf


def test_candidate_triples_order():
    # a 2 x 1 rectangle: every triple has area 1; contact 3 did not carry
    pts = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.0]])
    assert candidate_triples(pts[:3], set()) == [(0, 1, 2)]
    order = candidate_triples(pts, {0, 1, 2})
    assert order[0] == (0, 1, 2) and sorted(order) == [(0, 1, 2), (0, 1, 3), (0, 2, 3),
                                                       (1, 2, 3)]
    # a thin triangle comes after the larger ones of its group
    pts[3] = [1.0, 0.01]
    order = candidate_triples(pts, {0, 1, 2, 3})
    assert order[-1] == (0, 1, 3) and order[0] == (0, 1, 2)


@pytest.mark.parametrize("mode", ["rolling", "walking"])
def test_copy_steps_like_the_original(silo4_model, mode):
    """The normals a step keeps for the next one are held on the state: stepping from a copy
    gives the same numbers, bit for bit, as stepping from the state the plant returned."""
    m = silo4_model
    qd = forward_rates(m, 2.0) if mode == "rolling" \
        else np.where(np.array(m.roles) == "active", 0.1, 0.0)
    plants = [Plant(m, bumps()), Plant(m, bumps())]
    states = [p.settle(rpy_pose([0.0, 0.0, 0.3], [0.0, 0.0, 0.2]), m.q0, mode) for p in plants]
    for _ in range(3):
        states = [plants[0].step(states[0], qd, DT).state,
                  plants[1].step(states[1].copy(), qd, DT).state]
        assert states[0].normals is not None
    np.testing.assert_array_equal(states[0].T_world_B.homogeneous,
                                  states[1].T_world_B.homogeneous)
    np.testing.assert_array_equal(states[0].qj, states[1].qj)


def test_state_copy_is_deep(silo4_model):
    m = silo4_model
    plant = Plant(m, FlatTerrain())
    s = plant.settle(pin.SE3.Identity(), m.q0, "walking")
    c = s.copy()
    c.qj[0] = 5.0
    c.T_world_B.translation = np.array([9.0, 9.0, 9.0])
    c.footholds[0].translation = np.array([7.0, 7.0, 7.0])
    assert s.qj[0] == m.q0[0] and s.T_world_B.translation[0] == 0.0
    assert s.footholds[0].translation[0] != 7.0


@pytest.mark.parametrize("kwargs, field", [
    ({"wheel_slip": 1.0}, "wheel_slip"), ({"wheel_slip": -0.1}, "wheel_slip"),
    ({"hard_tol": 0.0}, "hard_tol"), ({"imu_noise": -1.0}, "imu_noise"),
    ({"max_iter": 0}, "max_iter"), ({"damping": math.nan}, "damping"),
    ({"stuck_start": 1.0, "stuck_end": 0.5}, "stuck_end"), ({"faults": 1}, "faults"),
    ({"stuck_joint": 3}, "stuck_joint"), ({"contact_iter": 2.0}, "contact_iter"),
    ({"stuck_start": math.inf}, "stuck_start"), ({"w_rot": "0.1"}, "w_rot"),
])
def test_bad_options_raise_config_error(kwargs, field):
    with pytest.raises(ConfigError) as exc:
        PlantOptions(**kwargs)
    assert exc.value.field == field and exc.value.source == "PlantOptions"
    assert exc.value.value == kwargs[field] or math.isnan(kwargs[field])
    assert f"PlantOptions: {field}: " in str(exc.value) and repr(kwargs[field]) in str(exc.value)


def test_options_accept_numpy_scalars_and_an_endless_stuck_window():
    o = PlantOptions(max_iter=np.int64(5), hard_tol=np.float64(1e-8), faults=np.bool_(False),
                     stuck_joint="leg1/knee", stuck_start=2.0)
    assert o.max_iter == 5 and o.stuck_end == math.inf and LIMIT_TOL == 1e-9


def test_bad_arguments_raise_config_error(silo4_model):
    m = silo4_model
    with pytest.raises(ConfigError, match="unknown joint 'leg9/knee'"):
        Plant(m, FlatTerrain(), PlantOptions(stuck_joint="leg9/knee"))
    plant = Plant(m, FlatTerrain())
    s = plant.settle(pin.SE3.Identity(), m.q0, "rolling")
    z = np.zeros(m.n_joints)
    bad_nan = z.copy()
    bad_nan[3] = math.nan
    cases = [
        (lambda: plant.step(s, np.zeros(5), DT), "qj_dot_cmd"),
        (lambda: plant.step(s, bad_nan, DT), "qj_dot_cmd[3]"),
        (lambda: plant.step(s, z, 0.0), "dt"),
        (lambda: plant.step(s, z, DT, mode="flying"), "mode"),
        (lambda: plant.step(s, z, DT, stance=(True, False)), "stance"),
        (lambda: plant.step("state", z, DT), "state"),
        (lambda: plant.settle(np.eye(4), m.q0, "rolling"), "T_world_B"),
        (lambda: plant.settle(pin.SE3.Identity(), m.q0[:3], "rolling"), "qj"),
        (lambda: plant.measure(None), "state"),
    ]
    for call, field in cases:
        with pytest.raises(ConfigError) as exc:
            call()
        assert exc.value.field == field


class _ArraysOnly:
    """A terrain without a float view: disc_fixed_point takes its array path."""

    def __init__(self, terrain: BumpTerrain) -> None:
        self.terrain = terrain

    def height(self, x: Any, y: Any) -> Any:
        return self.terrain.height(x, y)

    def gradient(self, x: Any, y: Any) -> Any:
        return self.terrain.gradient(x, y)

    def normal(self, x: Any, y: Any) -> Any:
        return self.terrain.normal(x, y)


@pytest.mark.parametrize("strided", [False, True])
def test_disc_fixed_point_floats_equal_the_arrays(strided):
    """The fixed point on floats (a terrain with a local view) gives the array path's
    points, normals and convergence bit for bit, for axles given as rows or as the z
    columns of rotations (einsum sums the two layouts in different orders)."""
    terrain = bumps()
    ref = _ArraysOnly(terrain)
    rng = np.random.default_rng(11)
    for _ in range(300):
        k = int(rng.integers(1, 5))
        hubs = np.column_stack([rng.uniform(-0.6, 0.7, (k, 2)), rng.uniform(0.0, 0.2, k)])
        Rs = np.array([pin.rpy.rpyToMatrix(*rng.uniform(-0.4, 0.4, 3))
                       @ pin.rpy.rpyToMatrix(math.pi / 2, 0.0, 0.0) for _ in range(k)])
        axles = Rs[:, :, 2] if strided else np.ascontiguousarray(Rs[:, :, 2])
        radii = rng.uniform(0.03, 0.1, k)
        n0 = terrain.normal(hubs[:, 0], hubs[:, 1])
        iters = int(rng.integers(1, 6))
        c, n, done = disc_fixed_point(terrain, hubs, axles, radii, n0, iters)
        c_ref, n_ref, done_ref = disc_fixed_point(ref, hubs, axles, radii, n0, iters)
        assert done == done_ref
        assert np.array_equal(c, c_ref) and np.array_equal(n, n_ref)


@pytest.mark.parametrize("sa,sb", [((3,), (3,)), ((4, 3), (4, 3)), ((1, 3), (2, 3)),
                                   ((3,), (2, 3)), ((4, 3), (1, 3)), ((8, 3), (8, 3)),
                                   ((2, 4, 3), (2, 4, 3)), ((0, 3), (0, 3))])
def test_cross3_equals_numpy(sa, sb):
    rng = np.random.default_rng(5)
    a, b = rng.standard_normal(sa), rng.standard_normal(sb)
    out = cross3(a, b)
    assert out.shape == np.cross(a, b).shape and np.array_equal(out, np.cross(a, b))


def test_plant_step_benchmark_replays_its_recording(tmp_path, capsys):
    """benchmarks/plant_step_time.py: a short recording, saved and replayed, reproduces
    every recorded step exactly (the before/after check of a plant change)."""
    bench = bench_module("plant_step_time")
    rec = tmp_path / "rec.pkl"
    assert bench.main(["--scenario", "short_bump:0.3", "--rounds", "1", "--save", str(rec)]) == 0
    assert bench.main(["--load", str(rec), "--rounds", "1"]) == 0
    out = capsys.readouterr().out
    assert out.count("short_bump: 30 plant steps") == 2
    assert out.count("max difference from the recording: state 0, with diagnostics 0") == 2
