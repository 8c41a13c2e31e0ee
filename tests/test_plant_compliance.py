"""Compliant passive joints (description ``compliant``, sim/plant): the rover's suspension.

The rover declares its six swing joints compliant while rolling, so the plant solves them
and every wheel conforms to the ground; SILO4 declares its wrists compliant only while
walking (the default), so its rolling stays rigid (the 3-wheel support triples).
Acceptance (issue 10, item 5): a rover crossing a 10 cm bump keeps all six wheels in contact
in >= 95 % of the steps; the same rover with rigid swings does not.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib

import numpy as np
import pinocchio as pin
import pytest

from hybrid_qp.exceptions import DescriptionError
from hybrid_qp.robot import KinematicsModel
from hybrid_qp.robot.description import (
    DEFAULT_COMPLIANT,
    RobotDescription,
    load_description,
    parse_description,
    robot_path,
)
from hybrid_qp.sim.plant import Plant, PlantOptions
from hybrid_qp.sim.plant.clearance import leg_clearance
from hybrid_qp.sim.terrain import Bump, BumpTerrain, FlatTerrain

DT = 0.02           # [s]
WHEEL_RATE = math.radians(90.0)  # [rad/s]: the rover's wheel velocity limit (0.10 m/s at the rim)
BUMP_H, BUMP_R = 0.10, 0.35      # [m]: a 10 cm triweight bump, max slope 1.72 H / R = 0.49
BUMP_X, TRACK_Y = 0.75, 0.20     # [m]: its centre, on the left wheel track (y = +b/2)
CONTACT_TOL = 2e-3  # [m]: a wheel whose disc is within 2 mm of the ground is in contact


def with_compliance(desc: RobotDescription, modes: tuple[str, ...]) -> RobotDescription:
    """``desc`` with every passive joint compliant in ``modes``."""
    def joint(j):  # type: ignore[no-untyped-def]
        return dataclasses.replace(j, compliant=modes) if j.role == "passive" else j
    return dataclasses.replace(desc, limbs=tuple(
        dataclasses.replace(lb, joints=tuple(joint(j) for j in lb.joints)) for lb in desc.limbs))


def forward_rates(model: KinematicsModel, omega: float) -> np.ndarray:
    """Wheel rates [rad/s] rolling every wheel forward at rim speed ``r * omega``."""
    qd = np.zeros(model.n_joints)
    for li in model.legs:
        qd[li.wheel] = float(np.sign(model.T_B_E(li.limb.name, model.q0).rotation[0, 0])) * omega
    return qd


def cross_bump(model: KinematicsModel) -> dict[str, float]:
    """Drive straight over the bump until the rear wheels are past it; per-step figures."""
    terrain = BumpTerrain([Bump(BUMP_X, TRACK_Y, BUMP_H, BUMP_R)])
    plant = Plant(model, terrain)
    s = plant.settle(pin.SE3.Identity(), model.q0, "rolling")
    assert s.support == (True,) * 6
    r = model.legs[0].limb.end.radius
    rear_x = min(float(model.T_B_E(li.limb.name, model.q0).translation[0]) for li in model.legs)
    travel = BUMP_X + BUMP_R + r - rear_x  # the rear wheels leave the bump
    n = math.ceil(travel / (r * WHEEL_RATE * DT))
    qd = forward_rates(model, WHEEL_RATE)
    swing = np.array([k for k, role in enumerate(model.roles) if role == "passive"])
    all_support = all_gap = 0
    worst_penetration = 0.0
    for _ in range(n):
        res = plant.step(s, qd, DT)
        s = res.state
        assert res.converged or res.height_error <= plant.options.touch_tol
        assert np.all(s.qj[swing] >= model.lower[swing] - 1e-12)
        assert np.all(s.qj[swing] <= model.upper[swing] + 1e-12)
        gap = leg_clearance(model, terrain, s.qj, s.T_world_B).clearance
        worst_penetration = max(worst_penetration, float(-np.min(gap)))
        all_support += all(s.support)
        all_gap += bool(np.all(np.abs(gap) <= CONTACT_TOL))
    # every wheel crossed the bump: the body is past it
    assert float(s.T_world_B.translation[0]) + rear_x > BUMP_X + BUMP_R
    return {"support": all_support / n, "gap": all_gap / n, "penetration": worst_penetration,
            "steps": n}


@pytest.fixture(scope="module")
def crossings(rover_model) -> dict[str, dict[str, float]]:
    rigid = KinematicsModel(with_compliance(rover_model.description, ("walking",)))
    return {"compliant": cross_bump(rover_model), "rigid": cross_bump(rigid)}


def test_rover_keeps_six_wheels_on_a_10cm_bump(crossings):
    c = crossings["compliant"]
    assert c["steps"] > 500
    assert c["support"] >= 0.95  # the plant's carrying legs
    assert c["gap"] >= 0.95      # measured independently: every disc within 2 mm
    assert c["penetration"] <= CONTACT_TOL


def test_rigid_rover_lifts_wheels_on_the_same_bump(crossings):
    """With the swings declared rigid the triples leave wheels hovering: the test can fail."""
    c, r = crossings["compliant"], crossings["rigid"]
    assert r["support"] < 0.95 and r["gap"] < 0.95
    assert r["support"] < c["support"] - 0.3


def test_shipped_declarations(rover_model, silo4_model):
    for j in rover_model.joints:
        if j.role == "passive":
            assert j.compliant == ("rolling", "walking") and j.compliant_in("rolling")
        else:
            assert j.compliant == () and not j.compliant_in("walking")
    for j in silo4_model.joints:
        assert j.compliant == (DEFAULT_COMPLIANT if j.role == "passive" else ())
        assert not j.compliant_in("rolling")
    # the default (no field) is SILO4's behaviour: walking only
    data = tomllib.loads(robot_path("silo4").read_text(encoding="utf-8"))
    for j in data["templates"]["insect_leg"]["joints"]:
        j.pop("compliant", None)
    assert parse_description(data, robot_path("silo4")) == silo4_model.description


def test_silo4_rolling_stays_rigid(silo4_model):
    """SILO4 declares no rolling compliance: no passive unknowns while rolling."""
    plant = Plant(silo4_model, FlatTerrain())
    st = plant.contacts.stance([0, 1, 2, 3], "rolling", "test")
    assert all(p.size == 0 for p in st.passive)
    assert plant.closure.prepare(silo4_model.q0, st, (True,) * 4).n == 6
    st = plant.contacts.stance([0, 1, 2, 3], "walking", "test")
    assert all(p.size == 3 for p in st.passive)


def test_rover_wheel_hangs_at_its_stop_over_a_dip(rover_model):
    """A dip deeper than the middle wheel's travel: that wheel lifts, its swing at the stop;
    the other five stay down."""
    m = rover_model
    terrain = BumpTerrain([Bump(0.0, TRACK_Y, -0.15, 0.22)])
    plant = Plant(m, terrain)
    s = plant.settle(pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.18])), m.q0, "rolling")
    lm = plant.leg_names.index("lm")
    assert s.support == tuple(i != lm for i in range(6))
    gap = leg_clearance(m, terrain, s.qj, s.T_world_B).clearance
    assert gap[lm] > 0.01 and np.all(np.abs(np.delete(gap, lm)) <= 1e-6)
    k = m.legs[lm].chain[0]
    assert s.qj[k] in (m.lower[k], m.upper[k])
    res = plant.step(s, np.zeros(m.n_joints), DT)
    assert res.converged and res.lifted == ("lm",) and res.max_gap > 0.0


def test_rover_lifted_leg_swing_springs_back_while_rolling(rover_model):
    """A leg out of stance: its rolling-compliant swing relaxes to q0 (passive_relax)."""
    m = rover_model
    plant = Plant(m, FlatTerrain())
    lm = plant.leg_names.index("lm")
    k = m.legs[lm].chain[0]
    q = m.q0.copy()
    q[k] = 0.3
    stance = tuple(i != lm for i in range(6))
    s = plant.settle(pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.18])), q, "rolling", stance)
    assert s.support == stance and s.qj[k] == 0.3
    for _ in range(50):
        s = plant.step(s, np.zeros(m.n_joints), DT).state
    a = math.exp(-50 * DT / plant.options.passive_relax)
    assert s.qj[k] == pytest.approx(0.3 * a, rel=1e-9)
    assert all(s.support[i] for i in range(6) if i != lm)


@pytest.mark.parametrize("soft", [True, False])
def test_compliant_wheel_jacobians_match_finite_differences(rover_model, soft):
    m = rover_model
    terrain = BumpTerrain([Bump(0.3, 0.2, 0.05, 0.4), Bump(-0.2, -0.2, 0.03, 0.3)])
    # converged wheel contact points: on these slopes the default 4 fixed-point passes leave
    # ~1e-12 m of gap noise, which the central difference (h = 1e-6) turns into ~1e-6
    plant = Plant(m, terrain, PlantOptions(contact_iter=50))
    rng = np.random.default_rng(4)
    s = plant.settle(pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.18])), m.q0, "rolling")
    q = s.qj + 0.05 * (np.array(m.roles) != "wheel") * rng.standard_normal(m.n_joints)
    q = np.clip(q, m.lower, m.upper)
    st = plant.contacts.stance(list(range(6)), "rolling", "test")
    plant.contacts.targets(s, st, "rolling")
    st.adv = np.column_stack([rng.uniform(0.0, 0.01, 6), np.zeros(6)])
    pr = plant.closure.prepare(q, st, (soft,) * 6)
    assert pr.n == 12 and pr.ms == (12 if soft else 0) + 6
    T = s.T_world_B * pin.exp6(0.01 * rng.standard_normal(6))
    ev = plant.closure.evaluate(T, q, st, pr, jac=True)
    h = 1e-6
    for c in range(pr.n):
        dx = np.zeros(pr.n)
        dx[c] = h
        vals = []
        for sgn in (1.0, -1.0):
            qp = q.copy()
            qp[pr.free_idx] += sgn * dx[6:]
            e = plant.closure.evaluate(T * pin.exp6(sgn * dx[:6]), qp, st, pr, jac=False)
            vals.append(np.concatenate([e.gap, e.res]))
        fd = (vals[0] - vals[1]) / (2 * h)
        np.testing.assert_allclose(np.concatenate([ev.C[:, c], ev.A[:, c]]), fd, atol=2e-7,
                                   err_msg=f"column {c}")


# ---------------------------------------------------------------------------------------
# malformed declarations
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("joint, value, field, words", [
    (0, ["rolling", "crawling"], "limbs[0].joints[0].compliant[1]",
     "unknown mode 'crawling'; modes: rolling, walking"),
    (0, ["rolling", "rolling"], "limbs[0].joints[0].compliant", "a mode appears twice"),
    (0, "rolling", "limbs[0].joints[0].compliant", "expected a list of strings"),
    (1, ["rolling"], "limbs[0].joints[1].compliant",
     "only a passive joint can be compliant; this joint's role is 'active'"),
])
def test_bad_compliant_is_refused_naming_the_field(joint, value, field, words):
    path = robot_path("rover")
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    data["limbs"][0]["joints"][joint]["compliant"] = value
    with pytest.raises(DescriptionError) as info:
        parse_description(data, path)
    assert info.value.field == field
    assert str(info.value).startswith(f"{path}: {field}: ") and words in str(info.value)


def test_rover_description_round_trips(rover_model):
    assert load_description("rover") == rover_model.description
