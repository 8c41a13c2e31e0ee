"""Stance-wheel rows at the contact (hybrid_qp/sim/stance_point.py): the twist shift against
the cross product, the offsets against the plant-side clearance point, and the moved rows
against the twist of the carrier point at the contact."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hybrid_qp.exceptions import ScenarioError
from hybrid_qp.partition import PartitionedSystem, load_partitions, partitions_path
from hybrid_qp.robot import KinematicsModel, load_description
from hybrid_qp.sim.plant.clearance import leg_clearance
from hybrid_qp.sim.scenario import parse_scenario
from hybrid_qp.sim.stance_point import contact_offsets, rows_at_contacts, twist_shift
from hybrid_qp.sim.terrain import Bump, BumpTerrain

RNG = np.random.default_rng(7)


def test_twist_shift_is_the_velocity_of_the_shifted_point():
    for _ in range(5):
        v, w, d = RNG.normal(size=3), RNG.normal(size=3), RNG.normal(size=3)
        u = twist_shift(d) @ np.concatenate([v, w])
        np.testing.assert_allclose(u[:3], v + np.cross(w, d), atol=1e-14)
        np.testing.assert_allclose(u[3:], w, atol=0)
        np.testing.assert_allclose(twist_shift(-d) @ twist_shift(d), np.eye(6), atol=1e-14)


@pytest.fixture(scope="module")
def centauro():
    model = KinematicsModel(load_description("centauro"))
    parts = load_partitions(partitions_path("centauro"), model)
    q = model.q0.copy()
    legs = [model.joint_names.index(f"{li.limb.name}/{j.name}") for li in model.legs
            for j in li.limb.joints if j.role != "wheel"]
    q[legs] += RNG.normal(scale=0.15, size=len(legs))  # carriers turned off q0
    T = pin.SE3(pin.rpy.rpyToMatrix(0.02, -0.03, 0.4), np.array([0.3, -2.9, 0.85]))
    terrain = BumpTerrain([Bump(0.5, -2.6, 0.06, 0.25)])
    return model, parts, q, T, terrain


def test_offsets_reach_the_disc_contact_the_plant_measures(centauro):
    model, _, q, T, terrain = centauro
    off = contact_offsets(model, terrain, q, T, [0, 1, 2, 3])
    assert sorted(off) == [0, 1, 2, 3]
    clear = leg_clearance(model, terrain, q, T)
    for i, li in enumerate(model.legs):
        E = model.frame_pose(li.end_frame, q, T)
        np.testing.assert_allclose(E.translation + E.rotation @ off[i], clear.point[i],
                                   atol=1e-9)
        assert np.linalg.norm(off[i]) > 1e-4  # the carriers are turned: c is off p
    assert contact_offsets(model, terrain, q, T, []) == {}


def test_moved_rows_give_the_twist_of_the_carrier_point_at_the_contact(centauro):
    model, parts, q, T, terrain = centauro
    part = parts.get("walking", "none")
    sys0 = PartitionedSystem.build(model, part, q, T.rotation)
    off = contact_offsets(model, terrain, q, T, [0, 1, 2, 3])
    sys1 = rows_at_contacts(sys0, off)
    zs = sys0.z_slices
    z = RNG.normal(size=sys0.M.shape[1])  # body rates, joint rates (end twists solved below)
    for i in range(len(model.legs)):
        rows, end = slice(6 * i, 6 * i + 6), zs.end(i)
        rest = np.ones(sys0.M.shape[1], dtype=bool)
        rest[end] = False
        u_p = np.linalg.solve(sys0.M[rows, end], -sys0.M[rows][:, rest] @ z[rest])
        u_c = np.linalg.solve(sys1.M[rows, end], -sys1.M[rows][:, rest] @ z[rest])
        np.testing.assert_allclose(u_c[:3], u_p[:3] + np.cross(u_p[3:], off[i]), atol=1e-10)
        np.testing.assert_allclose(u_c[3:], u_p[3:], atol=1e-10)
        np.testing.assert_array_equal(sys1.M[rows][:, rest], sys0.M[rows][:, rest])
    n = 6 * len(model.legs)
    np.testing.assert_array_equal(sys1.M[n:], sys0.M[n:])  # the arms' rows untouched
    assert rows_at_contacts(sys0, {}) is sys0


def test_stance_point_option():
    assert parse_scenario({"duration": 1.0}).stance_point == "leg_end"
    sc = parse_scenario({"duration": 1.0, "reference": {"stance_point": "contact"}})
    assert sc.stance_point == "contact"
    with pytest.raises(ScenarioError, match="stance_point"):
        parse_scenario({"duration": 1.0, "reference": {"stance_point": "rim"}})
