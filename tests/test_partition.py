"""Partitions (eq. 10-11): quantity names, the M z = 0 identity, validation, rank analysis."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hybrid_qp.exceptions import PartitionError
from hybrid_qp.kinematics import composite
from hybrid_qp.partition import (
    BODY_COORDS,
    BODY_QUANTITIES,
    END_COMPONENTS,
    PartitionedSystem,
    analyze,
    body_quantity,
    body_rate_transform,
    end_quantity,
    euler_rate_matrix,
    joint_quantity,
    load_partitions,
    parse_partitions,
    partitions_path,
    quantity_names,
)

BASE = {
    "actuated": ["*.shoulder", "*.hip", "*.knee"],
    "desired": ["body.x", "body.y"],
    "unknown": ["body.z", "body.roll", "body.pitch", "body.yaw"],
    "known": "rest",
}


def _parts(model, **changes):
    mode = dict(BASE, **changes)
    return parse_partitions({"modes": {"rolling": mode}}, model, "test.toml")


def test_quantity_names(silo4_model):
    names = quantity_names(silo4_model)
    assert len(names) == 6 + 4 * 6 + 4 * 6
    assert names[:6] == ["body.x", "body.y", "body.z", "body.roll", "body.pitch", "body.yaw"]
    assert names[6:12] == [f"leg1.end.{c}" for c in ("vx", "vy", "vz", "wx", "wy", "wz")]
    assert "leg4.sole" in names and "leg1.wheel" not in names


@pytest.mark.parametrize("robot", ["silo4_model", "rover_model"])
def test_z_slices_and_name_functions_agree_with_quantity_names(robot, request):
    m = request.getfixturevalue(robot)
    names = quantity_names(m)
    legs = [li.limb.name for li in m.legs]
    joints = ["*." + m.joints[k].name for li in m.legs for k in li.chain
              if m.joints[k].role == "active"]
    part = parse_partitions({"modes": {"m": {"actuated": sorted(set(joints)), "desired": [],
                                             "unknown": [], "known": "rest"}}}, m).get("m")
    sys = PartitionedSystem.build(m, part, m.q0, np.eye(3))
    zs = sys.z_slices
    assert names[zs.body] == list(BODY_QUANTITIES) == [body_quantity(c) for c in BODY_COORDS]
    for k, leg in enumerate(legs):
        assert names[zs.end(k)] == [end_quantity(leg, c) for c in END_COMPONENTS]
        assert names[zs.end_component(k, "wz")] == end_quantity(leg, "wz")
    for a, li in enumerate(m.arms):  # the arms' blocks follow the legs'
        assert names[zs.arm_end(a)] == [end_quantity(li.limb.name, c) for c in END_COMPONENTS]
    chain = [joint_quantity(li.limb.name, m.joints[k].name)
             for li in [*m.legs, *m.arms] for k in li.chain]
    assert names[zs.joints] == chain and zs.joints.stop == len(names) == sys.M.shape[1]
    assert sys.M.shape[0] == 6 * (len(m.legs) + len(m.arms))
    # joints_of maps joint quantities back to the model's joint vector
    assert [f"{m.joint_names[j].split('/')[0]}.{m.joints[j].name}"
            for j in sys.joints_of(part.act)] == [names[i] for i in part.act]
    assert all(sys.is_joint(i) for i in part.act)
    assert not any(sys.is_joint(i) for i in range(zs.joints.start))


def test_euler_rate_matrix_against_finite_differences():
    rng = np.random.default_rng(3)
    for _ in range(20):
        rpy = rng.uniform(-0.6, 0.6, 3)
        rpy_dot = rng.normal(size=3)
        h = 1e-6
        R0 = pin.rpy.rpyToMatrix(*(rpy - h * rpy_dot))
        R1 = pin.rpy.rpyToMatrix(*(rpy + h * rpy_dot))
        R = pin.rpy.rpyToMatrix(*rpy)
        w_B = pin.log3(R0.T @ R1) / (2 * h)  # body angular velocity
        np.testing.assert_allclose(euler_rate_matrix(rpy[0], rpy[1]) @ rpy_dot, w_B,
                                   atol=1e-7)
        T = body_rate_transform(R)
        v_W = rng.normal(size=3)
        np.testing.assert_allclose(T[:3, :3] @ v_W, R.T @ v_W)


def test_M_z_is_zero_on_consistent_motion(silo4_model, random_q):
    """z built from (8) for a random body motion satisfies M z = 0 (eq. 6 rearranged)."""
    m = silo4_model
    parts = load_partitions(partitions_path("silo4"), m)
    part = parts.get("rolling")
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = random_q(m, rng)
        R = pin.rpy.rpyToMatrix(*rng.uniform(-0.4, 0.4, 3))
        sys = PartitionedSystem.build(m, part, q, R)
        comp = composite(m, q)
        xi = rng.normal(size=6)
        qdot = rng.normal(size=comp.G.shape[1])
        u_b = sys.T_b @ xi
        u_e = comp.H @ comp.I @ u_b + comp.J @ qdot
        z = np.concatenate([xi, u_e, qdot])
        assert np.max(np.abs(sys.M @ z)) < 1e-12
        X, Y = z[part.X], z[part.Y]
        assert sys.residual(X, Y) < 1e-12
        np.testing.assert_allclose(sys.A1 @ X[:part.n_a] + sys.A2 @ X[part.n_a:],
                                   sys.B1 @ Y[:part.n_d] + sys.B2 @ Y[part.n_d:], atol=1e-12)


def test_every_quantity_in_exactly_one_set(silo4_model):
    parts = load_partitions(partitions_path("silo4"), silo4_model)
    n = len(quantity_names(silo4_model))
    for part in parts:
        allidx = np.concatenate([part.act, part.unk, part.des, part.kno])
        assert sorted(allidx.tolist()) == list(range(n))


def test_walking_phases_expand_swing_and_stance(silo4_model):
    parts = load_partitions(partitions_path("silo4"), silo4_model)
    p = parts.get("walking", "leg4")
    assert p.swing == "leg4" and p.stance == ("leg1", "leg2", "leg3")
    des = p.names_of(p.des)
    assert "leg4.end.vz" in des and "leg1.end.vz" not in des
    unk = p.names_of(p.unk)
    assert "leg1.ankle" in unk and "leg4.ankle" not in unk
    none = parts.get("walking", "none")
    assert none.swing is None and not any("end.v" in n for n in none.names_of(none.des))


def test_default_partitions_are_underdetermined_with_full_row_rank(silo4_model):
    rows = analyze(silo4_model, load_partitions(partitions_path("silo4"), silo4_model))
    assert len(rows) == 6
    for r in rows:
        assert r["rank_A"] == r["rows"] == 24
        assert r["rank_AB"] == 24
        assert r["nullity"] == r["n_a"] + r["n_u"] - 24 == 1
        assert r["kind"] == "under-determined"
        assert 1.0 < r["cond_A"] < 1e3


def test_paper_rolling_partition_is_overdetermined(silo4_model):
    p = partitions_path("silo4")
    paper = load_partitions(p.with_name("silo4.paper.partitions.toml"), silo4_model)
    rows = {(r["mode"], r["phase"]): r for r in analyze(silo4_model, paper)}
    roll = rows[("rolling", "rolling")]
    assert (roll["n_a"], roll["n_u"], roll["n_d"]) == (12, 4, 2)
    assert roll["rank_A"] == 16 and roll["rank_AB"] == 24 and roll["nullity"] == 0
    assert roll["kind"].startswith("over-determined")
    walk = rows[("walking", "leg1")]
    assert walk["nullity"] == 6 and walk["rank_AB"] == walk["rank_A"] == 24


@pytest.mark.parametrize("changes, field, words", [
    ({"unknown": ["body.z", "body.rol"]}, "unknown[1]", "matches no quantity"),
    ({"unknown": ["body.z", "body.x"]}, "desired", "in both unknown and desired"),
    ({"desired": ["body.x", "body.x"]}, "desired", "twice"),
    ({"actuated": ["*.shoulder", "leg1.ankle"]}, "actuated", "passive joint"),
    ({"actuated": ["body.x"], "desired": ["body.y"]}, "actuated", "not a joint"),
    ({"unknown": "rest"}, "known", "only one set"),
    ({"known": ["leg1.end.vx"]}, "known", "in no set"),
    ({"known": 3}, "known", "expected a list"),
])
def test_bad_partitions_name_the_field(silo4_model, changes, field, words):
    with pytest.raises(PartitionError) as exc:
        _parts(silo4_model, **changes)
    msg = str(exc.value)
    assert "test.toml" in msg and f"modes.rolling.{field}" in msg and words in msg


def test_bad_phase_and_missing_set(silo4_model):
    with pytest.raises(PartitionError, match="phases\\[0\\].*not a leg name"):
        parse_partitions({"modes": {"walking": dict(BASE, phases=["leg9"])}}, silo4_model)
    bad = dict(BASE)
    del bad["desired"]
    with pytest.raises(PartitionError, match="desired: missing required field"):
        parse_partitions({"modes": {"rolling": bad}}, silo4_model)
    with pytest.raises(PartitionError, match="no partition for mode 'flying'"):
        _parts(silo4_model).get("flying")


def test_walking_phases_without_none_get_the_stated_default(silo4_model, tmp_path):
    """The paper's walking sets list only swing phases: phase none comes from the same
    template (every leg in stance, {swing} patterns matching nothing); an unphased mode
    gets no such phase."""
    paper = partitions_path("silo4").with_name("silo4.paper.partitions.toml")
    parts = load_partitions(paper, silo4_model)
    none = parts.get("walking", "none")
    leg1 = parts.get("walking", "leg1")
    assert none.swing is None and none.stance == ("leg1", "leg2", "leg3", "leg4")
    assert none.n_d == 0 and leg1.n_d == 3  # the paper desires only the swing foot
    assert set(none.names_of(none.act)) == set(leg1.names_of(leg1.act))
    assert ("rolling", "none") not in parts.phases
    f = tmp_path / "p.toml"
    f.write_text('[modes.walking]\nphases = ["leg1", "none"]\nactuated = ["*.shoulder", '
                 '"*.hip", "*.knee"]\ndesired = ["{swing}.end.vx"]\nunknown = ["body.*"]\n'
                 'known = "rest"\n')
    assert sorted(p for _, p in load_partitions(f, silo4_model).phases) == ["leg1", "none"]
