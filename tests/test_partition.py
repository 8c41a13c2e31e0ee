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


ARM_TASKED = {
    "actuated": ["*.shoulder", "*.hip", "*.knee", "arm.j?"],
    "desired": ["body.x", "body.y", "body.yaw", "body.roll", "body.pitch", "arm.end.*"],
    "unknown": ["body.z", "*.end.vx", "*.end.wx", "*.end.wy"],
    "known": "rest",
}


def test_arm_quantities_parse_and_take_the_sets_they_are_given(mm_model):
    names = quantity_names(mm_model)
    arm_end = [end_quantity("arm", c) for c in END_COMPONENTS]
    arm_j = [f"arm.j{k}" for k in range(1, 7)]
    assert names[6 + 24:6 + 30] == arm_end and names[-6:] == arm_j
    part = parse_partitions({"modes": {"rolling": ARM_TASKED}}, mm_model).get("rolling")
    assert part.names_of(part.des)[-6:] == arm_end
    assert part.names_of(part.act)[-6:] == arm_j
    # a glob limb part names legs only: *.end.vx took no arm quantity
    assert "arm.end.vx" not in part.names_of(part.unk)


def test_an_arm_no_pattern_names_is_held_with_its_end_unknown(mm_model, rover_model):
    for m in (mm_model, rover_model):
        part = parse_partitions({"modes": {"rolling": dict(
            ARM_TASKED, actuated=["*.shoulder", "*.hip", "*.knee"] if m is mm_model
            else ["*.steer"], desired=["body.x", "body.y", "body.yaw"],
            unknown=["body.z", "body.roll", "body.pitch", "*.end.vx", "*.end.wx", "*.end.wy",
                     *(["*.swing"] if m is rover_model else [])])}}, m).get("rolling")
        arm = m.arms[0].limb.name
        assert set(part.names_of(part.unk)) >= {end_quantity(arm, c) for c in END_COMPONENTS}
        joints = {f"{arm}.{m.joints[k].name}" for k in m.arms[0].chain}
        assert joints <= set(part.names_of(part.kno))
        # with "rest" on unknown, the default still holds the arm's joints known
        p2 = parse_partitions({"modes": {"r": {"actuated": part.names_of(part.act),
                                                "desired": [], "known": ["body.*"],
                                                "unknown": "rest"}}}, m).get("r")
        assert joints <= set(p2.names_of(p2.kno))


def test_arm_pattern_errors_name_the_field(mm_model):
    with pytest.raises(PartitionError) as info:
        parse_partitions({"modes": {"rolling": dict(ARM_TASKED, actuated=[
            "*.shoulder", "*.hip", "*.knee", "arm.*"])}}, mm_model, "mm.toml")
    assert "arm.end.vx" in str(info.value)  # arm.* matches the end twist too: not a joint
    with pytest.raises(PartitionError, match=r"arm\.end\.wz, arm\.<joint>"):
        parse_partitions({"modes": {"rolling": dict(ARM_TASKED, desired=["arm.end.vq"])}},
                         mm_model, "mm.toml")


def test_shipped_mobile_manipulator_partitions_rank(mm_model):
    parts = load_partitions(partitions_path("mobile_manipulator"), mm_model)
    (row,) = analyze(mm_model, parts)
    # 4 legs + 1 arm: 30 rows, consistent, the arm's rows exactly determined
    assert (row["rows"], row["rank_A"], row["rank_AB"]) == (30, 30, 30)
    assert row["n_a"] == 12 + 6 and row["nullity"] == 1


def test_analyze_reads_the_robots_own_partitions_and_variants_only(tmp_path, capsys):
    """`hybrid-qp analyze --robot DIR/solo.toml` reads solo.partitions.toml and
    solo.<variant>.partitions.toml, never a neighbour's (solo12.partitions.toml)."""
    from hybrid_qp.cli import main
    from hybrid_qp.robot.description import robot_path

    src = robot_path("solo12")
    text = (src.with_name("solo12.partitions.toml")).read_text()
    for name in ("solo", "solo12"):
        (tmp_path / f"{name}.toml").write_text(src.read_text().replace(
            'name = "solo12"', f'name = "{name}"'))
        (tmp_path / f"{name}.partitions.toml").write_text(text)
    (tmp_path / "solo.stiff.partitions.toml").write_text(text)
    assert main(["analyze", "--robot", str(tmp_path / "solo.toml")]) == 0
    heads = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("# ")]
    assert [h.split()[1] for h in heads] == ["solo.partitions.toml",
                                             "solo.stiff.partitions.toml"]
